"""The measured time series of each motion of a run: one set of arrays both the report's numbers
and the plots are computed from, so a number in report.md is the maximum of a line in a figure.

Pure core (numpy, dataclasses). Everything is windowed to one motion, ``[t_start, t_end]`` of its
MotionRecord (goal sent .. result received), and timed from the motion's start, so plots can lay
the motions side by side without the idle time between them.

Definitions (SI: s, rad, m; base frame):

- ``q_ref``: the played 1 kHz setpoints linearly interpolated at the measurement stamps (with the
  measurements hardware/status reports and its piecewise cycle clock, a stamp is a knot of the clock:
  ``q_ref`` is then the setpoint row of the measurement's own cycle);
- ``following_error = q_actual - q_ref`` per joint;
- ``tcp_error = |FK(q_actual) - FK(q_ref)|``, the TCP tracking error at the same instant;
- ``set_deviation`` / ``actual_deviation``: distance of the set / actual TCP from the ideal line
  (paper Eq. 1-3) or arc (Eq. 4-7) of a LIN / CIRC (NaN arrays for a PTP);
- ``planned_jerk``: d(acceleration)/dt of the planned trajectory (central differences), rad/s^3.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from industrial_motion.model.kinematics import fk_batch
from industrial_motion.viz.sequence_report import SEQUENCE

#: Motion types whose TCP path is their contract: judged by the TCP tracking error (and the deviation
#: from their ideal line / arc; a sequence of LIN / CIRC items outside its blend spheres). A PTP's contract
#: is its joint path (the following error); its TCP lags the set TCP by the servo lag at speed, several mm
#: on any position-loop drive.
CARTESIAN_MOTION_TYPES = ("LIN", "CIRC", SEQUENCE)


@dataclass(frozen=True)
class MotionSeries:
    """Set and actual values of one motion, timed from its start (see the module docstring).

    Attributes
    ----------
    name, motion_type : str; result : str, the result name; succeeded : bool
    duration : s, t_end - t_start (0 when not executed)
    t_set : (M,) s; q_set : (M, n) rad; p_set : (M, 3) m — setpoints played in the window
    t : (K,) s — measurement stamps in the window (inside the setpoint span)
    q_actual, q_ref, following_error : (K, n) rad; p_actual, p_ref : (K, 3) m; tcp_error : (K,) m
    set_deviation : (M,) m; actual_deviation : (K,) m (NaN for a PTP)
    planned_t : (P,) s; planned_jerk : (P, n) rad/s^3 (empty when the plan has no accelerations)
    """

    name: str
    motion_type: str
    result: str
    succeeded: bool
    duration: float
    t_set: np.ndarray
    q_set: np.ndarray
    p_set: np.ndarray
    t: np.ndarray
    q_actual: np.ndarray
    q_ref: np.ndarray
    following_error: np.ndarray
    p_actual: np.ndarray
    p_ref: np.ndarray
    tcp_error: np.ndarray
    set_deviation: np.ndarray
    actual_deviation: np.ndarray
    planned_t: np.ndarray
    planned_jerk: np.ndarray

    @property
    def has_samples(self):
        """True when setpoints and joint_states fall in the motion's window."""
        return len(self.t_set) > 0 and len(self.t) > 0

    @property
    def is_cartesian(self):
        """True for a LIN / CIRC (:data:`CARTESIAN_MOTION_TYPES`): its TCP tracking error is judged."""
        return str(self.motion_type).upper() in CARTESIAN_MOTION_TYPES


def interpolate_set(t_set, q_set, t):
    """Set positions (M, n) at times ``t`` (M,), linear between 1 kHz setpoints (held outside)."""
    t_set, q_set = np.asarray(t_set, float), np.asarray(q_set, float)
    return np.stack([np.interp(t, t_set, q_set[:, i]) for i in range(q_set.shape[1])], axis=1)


def planned_jerk(times, accelerations):
    """(P, n) rad/s^3: d(acceleration)/dt of a planned trajectory (numpy.gradient, second order inside)."""
    t = np.asarray(times, float)
    if accelerations is None or len(t) < 3:
        return np.zeros((0, 0))
    return np.gradient(np.asarray(accelerations, float), t, axis=0)


def motion_series(model, record, result, t_set, q_set, t_actual, q_actual) -> MotionSeries:
    """The :class:`MotionSeries` of ``record`` (viz.report.MotionRecord) from the whole run's streams.

    Parameters
    ----------
    model : RobotModel; result : str, the result's name
    t_set : (S,) s, q_set : (S, n) rad — played setpoints of the run (ros.bag_reader)
    t_actual : (J,) s, q_actual : (J, n) rad — joint_states of the run
    """
    n = len(model.joint_names)
    t_set, q_set = np.asarray(t_set, float), np.asarray(q_set, float).reshape(-1, n)
    t_actual, q_actual = np.asarray(t_actual, float), np.asarray(q_actual, float).reshape(-1, n)
    jerk = planned_jerk(record.planned_times, record.planned_accelerations)
    planned_t = np.asarray(record.planned_times, float) if len(jerk) else np.zeros(0)
    empty = dict(t_set=np.zeros(0), q_set=np.zeros((0, n)), p_set=np.zeros((0, 3)), t=np.zeros(0),
                 q_actual=np.zeros((0, n)), q_ref=np.zeros((0, n)), following_error=np.zeros((0, n)),
                 p_actual=np.zeros((0, 3)), p_ref=np.zeros((0, 3)), tcp_error=np.zeros(0),
                 set_deviation=np.zeros(0), actual_deviation=np.zeros(0))
    head = dict(name=record.name, motion_type=record.motion_type, result=result,
                succeeded=result == "SUCCESSFUL", planned_t=planned_t, planned_jerk=jerk)
    if not record.executed or len(t_set) < 2:
        return MotionSeries(duration=0.0, **head, **empty)
    t0, t1 = record.t_start, record.t_end
    ws = (t_set >= t0) & (t_set <= t1)
    wa = (t_actual >= max(t0, t_set[0])) & (t_actual <= min(t1, t_set[-1]))
    if not np.any(ws) or not np.any(wa):
        return MotionSeries(duration=float(t1 - t0), **head, **empty)
    qs, qa = q_set[ws], q_actual[wa]
    q_ref = interpolate_set(t_set, q_set, t_actual[wa])
    p_set = fk_batch(model, qs)[:, :3, 3]
    p_act = fk_batch(model, qa)[:, :3, 3]
    p_ref = fk_batch(model, q_ref)[:, :3, 3]
    return MotionSeries(duration=float(t1 - t0), **head, t_set=t_set[ws] - t0, q_set=qs, p_set=p_set,
                        t=t_actual[wa] - t0, q_actual=qa, q_ref=q_ref, following_error=qa - q_ref,
                        p_actual=p_act, p_ref=p_ref, tcp_error=np.linalg.norm(p_act - p_ref, axis=1),
                        set_deviation=record.ideal.distance(p_set), actual_deviation=record.ideal.distance(p_act))


def series_max(x, axis=0):
    """max |x| along ``axis``; NaN for an empty or all-NaN array (no data is not zero error)."""
    a = np.abs(np.asarray(x, float))
    if a.size == 0 or a.shape[axis] == 0:
        shape = a.shape[:axis] + a.shape[axis + 1:]
        return np.full(shape, np.nan) if shape else float("nan")
    with np.errstate(all="ignore"):
        out = np.where(np.all(np.isnan(a), axis=axis), np.nan, np.nanmax(np.where(np.isnan(a), -np.inf, a),
                                                                          axis=axis))
    return float(out) if np.ndim(out) == 0 else out


__all__ = ["MotionSeries", "motion_series", "interpolate_set", "planned_jerk", "series_max"]
