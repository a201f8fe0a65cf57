"""Numbers and documents of a demo run (paper §V): per-motion path deviation, following error,
durations, result codes, bus cycle statistics; ``report.md`` and a self-contained ``report.html``.

Pure core: numpy arrays and dataclasses in, files out (no rospy, no message types).

Every number is the maximum of a series of :mod:`industrial_motion.viz.series` (the arrays the
plots draw), over the motion's window [goal sent, result received]:

- *planned* deviation of a LIN / CIRC: max distance of the TCP of the played 1 kHz setpoints from
  the ideal line segment (paper Eq. 1-3) or circle (Eq. 4-7) through the commanded points;
- *executed* deviation: the same for the TCP of the measured positions (hardware/status ``position``,
  else ``joint_states``: :attr:`industrial_motion.ros.bag_reader.DemoBag.actual`);
- *TCP tracking error*: max |FK(q_actual(t)) - FK(q_set(t))| at the measurements (the set of their cycle);
- *following error* per joint: max |q_actual(t) - q_set(t)| (rad);
- *peak jerk* per joint: max |d(acceleration)/dt| of the planned trajectory (rad/s^3).

:class:`Tolerances` holds the bound each number is judged against (the pass/fail marks). A PTP is
judged by its joint following error, a LIN / CIRC also by its TCP path (deviation and tracking error);
the bus by faults, underruns and the longest cycle period against the bus timeout, while deadline
misses and late / lost frames (host stalls the bus survives) are counted and shown, never judged.
"""
from __future__ import annotations

import base64
import html
import json
import os
from dataclasses import dataclass
from typing import Optional, Sequence, Tuple

import numpy as np

from industrial_motion.ethercat.config import DEFAULT_BUS_TIMEOUT
from industrial_motion.planning.cartesian import LineSegment, circle_through
from industrial_motion.errors import FollowJointTrajectoryErrorCode, InvalidInput, MoveItErrorCode
from industrial_motion.viz.series import CARTESIAN_MOTION_TYPES, motion_series, series_max

IDEAL_POLYLINE_POINTS = 2000    # points of the drawn ideal arc: chord error R (1 - cos(θ / 2 / 1999)), 0.02 µm at R = 0.1 m, θ = π
RAD_TO_DEG = 180.0 / np.pi

RESULT_NAMES = {v: k for k, v in vars(FollowJointTrajectoryErrorCode).items() if isinstance(v, int)}
PLAN_NAMES = {v: k for k, v in vars(MoveItErrorCode).items() if isinstance(v, int)}
#: Result codes of goals the server rejected before executing anything.
REJECTED_RESULTS = (FollowJointTrajectoryErrorCode.INVALID_GOAL, FollowJointTrajectoryErrorCode.INVALID_JOINTS,
                    FollowJointTrajectoryErrorCode.OLD_HEADER_TIMESTAMP)


def result_name(code):
    """Name of a FollowJointTrajectory result code (``None`` = not executed)."""
    if code is None:
        return "NOT_EXECUTED"
    return RESULT_NAMES.get(int(code), f"UNKNOWN({int(code)})")


@dataclass(frozen=True)
class IdealGeometry:
    """Commanded Cartesian geometry of a motion.

    Attributes
    ----------
    kind : "line", "arc" or "none" (PTP: joint-space motion, no Cartesian shape)
    start, goal : (3,) m, TCP positions at the start and the goal
    interim : (3,) m, the CIRC interim point (arc only)
    """

    kind: str
    start: np.ndarray
    goal: np.ndarray
    interim: Optional[np.ndarray] = None

    def __post_init__(self):
        if self.kind not in ("line", "arc", "none"):
            raise InvalidInput(f"IdealGeometry.kind={self.kind!r}, must be 'line', 'arc' or 'none'")
        if self.kind == "arc" and self.interim is None:
            raise InvalidInput("IdealGeometry.kind='arc' needs the interim point")

    def curve(self):
        """The LineSegment / CircularArc of industrial_motion.planning.cartesian (None for 'none')."""
        s, g = np.asarray(self.start, float), np.asarray(self.goal, float)
        if self.kind == "line":
            return LineSegment(s, g, float(np.linalg.norm(g - s)))
        if self.kind == "arc":
            return circle_through(s, np.asarray(self.interim, float), g)
        return None

    def polyline(self, points=IDEAL_POLYLINE_POINTS):
        """(points, 3) m samples of the ideal curve (empty for 'none')."""
        c = self.curve()
        return np.zeros((0, 3)) if c is None else c.position_at(np.linspace(0.0, 1.0, points))

    def distance(self, positions):
        """(M,) m distance of TCP ``positions`` (M, 3) from the ideal curve (NaN for 'none')."""
        c = self.curve()
        p = np.atleast_2d(positions)
        return np.full(len(p), np.nan) if c is None else np.asarray(c.distance(p))

    def describe(self):
        """One line with the geometry: line length, or arc centre / radius / angle."""
        c = self.curve()
        if self.kind == "line":
            return f"line {c.length * 1e3:.1f} mm"
        if self.kind == "arc":
            ctr = np.round(c.centre * 1e3, 1).tolist()
            return f"arc centre {ctr} mm, radius {c.radius * 1e3:.1f} mm, angle {np.rad2deg(c.angle):.1f} deg"
        return "joint space"


@dataclass(frozen=True)
class MotionRecord:
    """What the demo node saved about one motion.

    Attributes
    ----------
    name : str; motion_type : "PTP", "LIN" or "CIRC"
    ideal : IdealGeometry
    planned_times : (K,) s from the start of the motion; planned_positions : (K, n) rad
    cartesian_path : (P, 3) m, planned TCP path of the planner (PlanMotion.cartesian_path)
    t_start, t_end : float, s, ROS time the goal was sent / the result arrived (NaN if not executed)
    result_code : int or None, FollowJointTrajectory result (None = not executed)
    result_string : str
    plan_error_code : int, PlanMotion.error_code (MoveItErrorCodes)
    plan_message : str; planning_time : s; planned_duration : s; tcp_speed : m/s (0 = PTP)
    joint_names : n names; planned_velocities, planned_accelerations : (K, n) rad/s, rad/s^2
    """

    name: str
    motion_type: str
    ideal: IdealGeometry
    planned_times: np.ndarray
    planned_positions: np.ndarray
    cartesian_path: np.ndarray
    t_start: float
    t_end: float
    result_code: Optional[int]
    result_string: str
    plan_error_code: int
    plan_message: str
    planning_time: float
    planned_duration: float
    tcp_speed: float = 0.0
    joint_names: Tuple[str, ...] = ()
    planned_velocities: Optional[np.ndarray] = None      # (K, n) rad/s
    planned_accelerations: Optional[np.ndarray] = None   # (K, n) rad/s^2

    @property
    def executed(self):
        """True when the trajectory server accepted the goal and the robot may have moved."""
        return (self.result_code is not None and int(self.result_code) not in REJECTED_RESULTS
                and np.isfinite(self.t_start) and np.isfinite(self.t_end) and self.t_end > self.t_start)


_RECORD_ARRAYS = ("planned_times", "planned_positions", "planned_velocities", "planned_accelerations",
                  "cartesian_path")
_RECORD_SCALARS = ("name", "motion_type", "t_start", "t_end", "result_code", "result_string", "plan_error_code",
                   "plan_message", "planning_time", "planned_duration", "tcp_speed")


def save_motion_record(path, record: MotionRecord):
    """Write ``record`` to ``path`` (.npz: arrays, and a JSON header with the scalars and the geometry)."""
    meta = {k: getattr(record, k) for k in _RECORD_SCALARS}
    meta["joint_names"] = list(record.joint_names)
    g = record.ideal
    meta["ideal"] = {"kind": g.kind, "start": np.asarray(g.start, float).tolist(),
                     "goal": np.asarray(g.goal, float).tolist(),
                     "interim": None if g.interim is None else np.asarray(g.interim, float).tolist()}
    arrays = {k: np.asarray(getattr(record, k), float) for k in _RECORD_ARRAYS if getattr(record, k) is not None}
    np.savez(path, meta=np.array(json.dumps(meta)), **arrays)
    return path


def load_motion_record(path) -> MotionRecord:
    """Read a record written by :func:`save_motion_record`."""
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        arrays = {k: z[k] for k in _RECORD_ARRAYS if k in z.files}
    g = meta.pop("ideal")
    ideal = IdealGeometry(g["kind"], np.array(g["start"]), np.array(g["goal"]),
                          None if g["interim"] is None else np.array(g["interim"]))
    names = tuple(meta.pop("joint_names"))
    for k in ("t_start", "t_end"):
        meta[k] = float("nan") if meta[k] is None else float(meta[k])
    return MotionRecord(ideal=ideal, joint_names=names, **meta, **{k: arrays.get(k) for k in _RECORD_ARRAYS})


@dataclass(frozen=True)
class MotionMetrics:
    """Measured numbers of one motion (SI: m, rad, s; NaN where they do not apply)."""

    name: str
    motion_type: str
    geometry: str
    result_code: Optional[int]
    result_string: str
    plan_error_code: int
    planned_duration: float
    executed_duration: float
    planning_time: float
    tcp_speed: float
    planned_deviation_max: float
    executed_deviation_max: float
    tcp_tracking_max: float
    following_error_max: np.ndarray      # (n,) rad
    setpoints: int
    joint_states: int
    peak_jerk: np.ndarray = None         # (n,) rad/s^3, planned trajectory (NaN when it has no accelerations)

    @property
    def succeeded(self):
        return self.result_code == FollowJointTrajectoryErrorCode.SUCCESSFUL

    @property
    def is_cartesian(self):
        """True for a LIN / CIRC (:data:`CARTESIAN_MOTION_TYPES`): its TCP path is judged."""
        return self.motion_type.upper() in CARTESIAN_MOTION_TYPES


#: Name of the TCP tracking check (Tolerances.checks, summary.json).
TCP_TRACKING = "TCP tracking error"
#: Names of the bus checks that count events (Tolerances.bus_checks): none is allowed.
BUS_FAULTS, BUS_UNDERRUNS = "faults", "setpoint underruns"
#: Name of the bus check of the longest measured cycle period against the bus timeout.
LONGEST_PERIOD = "longest cycle period"


@dataclass(frozen=True)
class Tolerances:
    """The bounds the report and the figures judge a run against (SI units).

    Attributes
    ----------
    following_error : rad, per joint: the trajectory server's default path tolerance
        (config/controller.yaml ``path_tolerance``)
    planned_deviation : m, setpoint TCP vs. the ideal line / arc: the planner's Cartesian position
        tolerance (planning.joint_path.DEFAULT_POSITION_TOLERANCE)
    executed_deviation : m, measured TCP vs. the ideal line / arc; and the TCP tracking error of LIN /
        CIRC motions (a PTP is judged by its joint following error): the demo's acceptance bound (1 mm)
    max_jerk : (n,) rad/s^3, the robot's jerk limits (config/robot.yaml ``max_jerk``), or None
    bus_timeout : s, the longest measured bus cycle period allowed: the EtherCAT master's
        ``bus_timeout`` (config/ethercat.yaml), the time without valid process data after which the
        bus is down. Shorter gaps (deadline misses, late or lost frames: host stalls) are survived:
        counted and shown, never a failure by themselves.
    """

    following_error: float = 0.1
    planned_deviation: float = 1e-5
    executed_deviation: float = 1e-3
    max_jerk: Optional[np.ndarray] = None
    bus_timeout: float = DEFAULT_BUS_TIMEOUT

    def checks(self, m: "MotionMetrics"):
        """{quantity: (value, bound, passed)} for the numbers of ``m`` that have data (NaN ones are left out)
        and are judged for its type (the TCP tracking error only for a LIN / CIRC: :meth:`not_judged`)."""
        out = {}
        for key, value, bound in (("planned deviation", m.planned_deviation_max, self.planned_deviation),
                                  ("executed deviation", m.executed_deviation_max, self.executed_deviation),
                                  (TCP_TRACKING, m.tcp_tracking_max if m.is_cartesian else np.nan,
                                   self.executed_deviation),
                                  ("following error", series_max(m.following_error_max), self.following_error)):
            if np.isfinite(value):
                out[key] = (float(value), bound, bool(value <= bound))
        if self.max_jerk is not None and m.peak_jerk is not None and np.all(np.isfinite(m.peak_jerk)):
            ratio = np.asarray(m.peak_jerk) / np.asarray(self.max_jerk)
            out["peak jerk / limit"] = (float(ratio.max()), 1.0, bool(ratio.max() <= 1.0 + JERK_LIMIT_SLACK))
        return out

    @staticmethod
    def not_judged(m: "MotionMetrics"):
        """Names of the numbers of ``m`` that are measured and shown but not judged: the TCP tracking
        error of a PTP (judged by its joint following error instead)."""
        return (TCP_TRACKING,) if not m.is_cartesian and np.isfinite(m.tcp_tracking_max) else ()

    def passed(self, m: "MotionMetrics"):
        """True when ``m`` was SUCCESSFUL and every one of its :meth:`checks` passed."""
        return m.succeeded and all(ok for _, _, ok in self.checks(m).values())

    def bus_checks(self, c: "CycleReport"):
        """{quantity: (value, bound, passed)} of the bus: faults (bus or drive: distinct fault messages),
        setpoint underruns (count) and the longest measured cycle period (s) against :attr:`bus_timeout`
        (left out when no period was measured). Deadline misses and late / lost frames are not judged."""
        out = {BUS_FAULTS: (len(c.faults), 0, not c.faults), BUS_UNDERRUNS: (c.underruns, 0, c.underruns == 0)}
        if np.isfinite(c.period_max):
            out[LONGEST_PERIOD] = (c.period_max, self.bus_timeout, bool(c.period_max <= self.bus_timeout))
        return out

    def bus_passed(self, c: "CycleReport"):
        """True when every one of the :meth:`bus_checks` of ``c`` passed."""
        return all(ok for _, _, ok in self.bus_checks(c).values())


#: Relative slack on the jerk limit: the finite-difference jerk of a jerk-limited plan sits on the limit.
JERK_LIMIT_SLACK = 0.02


def tolerances_for(model, controller_config=None, ethercat_config=None):
    """:class:`Tolerances` of ``model`` (its max_jerk), the controller's path tolerance (dict of
    config/controller.yaml) and the bus timeout (dict of config/ethercat.yaml); None = the defaults."""
    path_tol = float((controller_config or {}).get("path_tolerance", Tolerances.following_error))
    bus_timeout = float((ethercat_config or {}).get("bus_timeout", Tolerances.bus_timeout))
    jerk = np.asarray(model.limits.max_jerk, float)
    return Tolerances(following_error=path_tol, max_jerk=jerk if np.all(np.isfinite(jerk)) else None,
                      bus_timeout=bus_timeout)


def mark(passed):
    """The pass/fail mark of the report and the figures."""
    return "PASS" if passed else "FAIL"


def motion_metrics(model, record: MotionRecord, t_set, q_set, t_actual, q_actual, series=None) -> MotionMetrics:
    """Numbers of one motion from the whole run's set and actual streams.

    Parameters
    ----------
    model : RobotModel
    record : MotionRecord
    t_set : (M,) s, q_set : (M, n) rad — played setpoints of the whole run (bag_reader)
    t_actual : (K,) s, q_actual : (K, n) rad — joint_states of the whole run
    series : the motion's MotionSeries when already computed (the plots' data), else computed here

    Returns
    -------
    MotionMetrics: the maxima of the series; NaN when the motion was not executed or no sample
    falls in its time window [t_start, t_end].
    """
    if series is None:
        series = motion_series(model, record, result_name(record.result_code), t_set, q_set, t_actual, q_actual)
    n = len(model.joint_names)
    nan = float("nan")
    jerk = series_max(series.planned_jerk) if series.planned_jerk.size else np.full(n, nan)
    base = dict(name=record.name, motion_type=record.motion_type, geometry=record.ideal.describe(),
                result_code=record.result_code, result_string=record.result_string,
                plan_error_code=record.plan_error_code, planned_duration=record.planned_duration,
                planning_time=record.planning_time, tcp_speed=record.tcp_speed, peak_jerk=jerk)
    if not record.executed:
        return MotionMetrics(**base, executed_duration=nan, planned_deviation_max=nan, executed_deviation_max=nan,
                             tcp_tracking_max=nan, following_error_max=np.full(n, nan), setpoints=0, joint_states=0)
    return MotionMetrics(**base, executed_duration=float(record.t_end - record.t_start),
                         planned_deviation_max=series_max(series.set_deviation),
                         executed_deviation_max=series_max(series.actual_deviation),
                         tcp_tracking_max=series_max(series.tcp_error),
                         following_error_max=series_max(series.following_error) if len(series.t) else np.full(n, nan),
                         setpoints=len(series.t_set), joint_states=len(series.t))


#: A cycle whose measured start-to-start period exceeds this multiple of the nominal period is a
#: deadline miss in the report (the next cycle started later than one whole period after its deadline).
DEADLINE_MISS_FACTOR = 2.0


@dataclass(frozen=True)
class CycleReport:
    """Bus cycle statistics of the run.

    The period statistics come from every measured cycle period (``hardware/cycle_periods``,
    msg/CyclePeriods); the counters from ``hardware/status``.

    Attributes
    ----------
    hardware : "sim" or "ethercat"; period : s nominal
    cycles : int, bus cycles between the first and the last status
    periods : (K,) s, measured start-to-start period of each cycle of the recording
    missing_periods : int, cycles of the recording whose period was not published (ring buffer overflow)
    period_mean, period_p50, period_p99, period_p999, period_max : s, of ``periods`` (NaN when empty)
    jitter_max : s, max |period - nominal| over ``periods`` (NaN when empty)
    deadline_misses : int, periods > :data:`DEADLINE_MISS_FACTOR` x nominal
    hardware_deadline_misses : int, increase of HardwareStatus.deadline_misses over the run (the
        hardware's own criterion: the sim counts periods > 2 x nominal and resynchronisations, the
        EtherCAT master cycles that started more than half a period late)
    lost_frames, underruns : int, increase over the run
    faults : tuple of str, distinct fault messages
    """

    hardware: str
    period: float
    cycles: int
    periods: np.ndarray
    missing_periods: int
    period_mean: float
    period_p50: float
    period_p99: float
    period_p999: float
    period_max: float
    jitter_max: float
    deadline_misses: int
    hardware_deadline_misses: int
    lost_frames: int
    underruns: int
    faults: Tuple[str, ...] = ()

    @property
    def measured_periods(self) -> int:
        """Number of measured cycle periods (K)."""
        return int(len(self.periods))


def cycle_report(hardware, period, cycle, periods, deadline_misses, lost_frames, underrun_count, faults=(),
                 missing_periods=0) -> CycleReport:
    """:class:`CycleReport` of a run.

    Parameters
    ----------
    hardware : str; period : float, s nominal
    cycle, deadline_misses, lost_frames, underrun_count : (S,) int, the hardware/status series
    periods : (K,) s, every measured cycle period of the run (hardware/cycle_periods), may be empty
    faults : distinct fault messages; missing_periods : int, periods absent from the recording

    Raises
    ------
    InvalidInput
        Empty status series, a non-positive nominal period, or non-finite / non-positive periods.
    """
    cycle = np.asarray(cycle, dtype=np.int64)
    if len(cycle) == 0:
        raise InvalidInput("hardware/status series is empty: no cycle statistics")
    if not (np.isfinite(period) and period > 0.0):
        raise InvalidInput(f"nominal period {period} s must be finite and > 0")
    p = np.asarray(periods, dtype=float).reshape(-1)
    if not np.all(np.isfinite(p) & (p > 0.0)):
        bad = p[~(np.isfinite(p) & (p > 0.0))]
        raise InvalidInput(f"cycle periods must be finite and > 0 s, got {bad[:5].tolist()}")

    def rise(a):
        a = np.asarray(a, dtype=np.int64)
        return int(a[-1] - a[0])

    if len(p):
        p50, p99, p999 = (float(x) for x in np.percentile(p, [50.0, 99.0, 99.9]))
        mean, pmax, jitter = float(p.mean()), float(p.max()), float(np.max(np.abs(p - period)))
    else:
        mean = p50 = p99 = p999 = pmax = jitter = float("nan")
    return CycleReport(hardware=str(hardware), period=float(period), cycles=int(cycle[-1] - cycle[0]), periods=p,
                       missing_periods=int(missing_periods), period_mean=mean, period_p50=p50, period_p99=p99,
                       period_p999=p999, period_max=pmax, jitter_max=jitter,
                       deadline_misses=int(np.count_nonzero(p > DEADLINE_MISS_FACTOR * period)),
                       hardware_deadline_misses=rise(deadline_misses), lost_frames=rise(lost_frames),
                       underruns=rise(underrun_count), faults=tuple(faults))


# --------------------------------------------------------------------------------------------- documents
def _um(x):
    return "n/a" if not np.isfinite(x) else f"{x * 1e6:.3f}"


def _s(x):
    return "n/a" if not np.isfinite(x) else f"{x:.3f}"


#: Marks a number that is shown but not judged (Tolerances.not_judged); the footnote says why.
NOT_JUDGED_MARK = "†"
NOT_JUDGED_NOTE = (f"{NOT_JUDGED_MARK} Shown in parentheses, not judged: a PTP is judged by its joint following "
                   "error; its TCP lags the set TCP by the servo lag along the joint path (several mm at speed). "
                   "The TCP tracking error is judged for LIN / CIRC only.")


def _check_value(quantity, x):
    """A checked value or bound as the report writes it: the jerk ratio bare, rad, counts, ms, else mm."""
    if quantity.startswith("peak jerk"):
        return f"{x:.2f}"
    if quantity == "following error":
        return f"{x:.4g} rad"
    if quantity in (BUS_FAULTS, BUS_UNDERRUNS):
        return f"{int(x)}"
    if quantity == LONGEST_PERIOD:
        return f"{x * 1e3:.4g} ms"
    return f"{x * 1e3:.4g} mm"


def check_failures(checks):
    """["<quantity> <value> > <bound>", ...] of the failed checks of Tolerances.checks or bus_checks."""
    return [f"{k} {_check_value(k, v)} > {_check_value(k, b)}" for k, (v, b, ok) in checks.items() if not ok]


def verdict_text(checks):
    """"PASS" or "FAIL: <quantity> <value> > <bound>; ..." of Tolerances.checks or Tolerances.bus_checks."""
    failures = check_failures(checks)
    return mark(False) + ": " + "; ".join(failures) if failures else mark(True)


def _motion_rows(metrics: Sequence[MotionMetrics], tolerances=None):
    header = ["motion", "type", "geometry", "result", "checks", "planned [s]", "executed [s]", "planning [ms]",
              "planned dev. [µm]", "executed dev. [µm]", "TCP tracking error [µm]", "max following error [mdeg]",
              "peak jerk [rad/s³]"]
    tolerances = tolerances or Tolerances()
    rows = []
    for m in metrics:
        fe = "n/a" if not np.all(np.isfinite(m.following_error_max)) else \
            " / ".join(f"{e * RAD_TO_DEG * 1e3:.2f}" for e in m.following_error_max)
        jerk = "n/a" if m.peak_jerk is None or not np.all(np.isfinite(m.peak_jerk)) else \
            " / ".join(f"{j:.0f}" for j in m.peak_jerk)
        tracking = _um(m.tcp_tracking_max)
        if TCP_TRACKING in tolerances.not_judged(m):
            tracking = f"({tracking}){NOT_JUDGED_MARK}"
        result = f"{result_name(m.result_code)} ({m.result_code})" if m.result_code is not None else \
            f"plan {PLAN_NAMES.get(m.plan_error_code, m.plan_error_code)} ({m.plan_error_code})"
        checks = verdict_text(tolerances.checks(m)) if m.succeeded else mark(False) + ": " + result
        rows.append([m.name, m.motion_type + (f" @ {m.tcp_speed * 1e3:.0f} mm/s" if m.tcp_speed > 0 else ""),
                     m.geometry, result, checks, _s(m.planned_duration), _s(m.executed_duration),
                     f"{m.planning_time * 1e3:.1f}", _um(m.planned_deviation_max), _um(m.executed_deviation_max),
                     tracking, fe, jerk])
    return header, rows


def _tolerance_rows(t: Tolerances, joint_names=None):
    jerk = "none" if t.max_jerk is None else " / ".join(f"{j:.1f}" for j in t.max_jerk) + " rad/s³" + (
        f" ({' / '.join(joint_names)})" if joint_names else "")
    return [("following error, per joint (trajectory server path tolerance)",
             f"{t.following_error:.4g} rad = {np.rad2deg(t.following_error):.2f}°"),
            ("planned deviation from the ideal line / arc (planner tolerance)", f"{t.planned_deviation * 1e6:.1f} µm"),
            ("executed deviation from the ideal line / arc and TCP tracking error of LIN / CIRC (demo acceptance; "
             "a PTP is judged by its joint following error)", f"{t.executed_deviation * 1e3:.1f} mm"),
            (f"peak jerk of the plan (robot limit, +{JERK_LIMIT_SLACK:.0%} for finite differences)", jerk),
            ("bus: faults (bus or drive) and setpoint underruns", "0"),
            ("bus: longest cycle period (bus_timeout of config/ethercat.yaml: no valid process data for longer "
             "is a bus fault)", f"{t.bus_timeout * 1e3:.0f} ms"),
            (f"bus: deadline misses (period > {DEADLINE_MISS_FACTOR:g} × nominal), lost frames",
             "counted, not judged (host stalls are survived)")]


def _cycle_rows(c: CycleReport):
    def us(x):
        return "n/a" if not np.isfinite(x) else f"{x * 1e6:.2f} µs"

    return [("hardware", c.hardware), ("nominal period", f"{c.period * 1e6:.0f} µs"),
            ("bus cycles counted (hardware/status: cycles with valid process data, the clock of execution)",
             str(c.cycles)),
            ("measured cycle periods (hardware/cycle_periods: every exchange the loop ran, a lost frame's too)",
             str(c.measured_periods)),
            ("periods not recorded (gaps)", str(c.missing_periods)),
            ("period mean", us(c.period_mean)), ("period p50", us(c.period_p50)), ("period p99", us(c.period_p99)),
            ("period p99.9", us(c.period_p999)), ("period max", us(c.period_max)),
            ("jitter max |period − nominal|", us(c.jitter_max)),
            (f"deadline misses (period > {DEADLINE_MISS_FACTOR:g} × nominal)", str(c.deadline_misses)),
            ("deadline misses reported by the hardware (its own criterion)", str(c.hardware_deadline_misses)),
            ("lost frames", str(c.lost_frames)), ("setpoint underruns", str(c.underruns)),
            ("faults", "; ".join(c.faults) or "none")]


def _json_number(x):
    """``x`` as a JSON number (a count stays an integer), None when it is None or not finite (n/a)."""
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
        return int(x)
    return None if x is None or not np.isfinite(x) else float(x)


def _json_checks(checks):
    """Tolerances.checks / bus_checks as JSON: {quantity: {"value", "bound", "passed"}}."""
    return {k: {"value": _json_number(v), "bound": _json_number(b), "passed": ok} for k, (v, b, ok) in checks.items()}


def motion_summary(m: MotionMetrics, tolerances: Tolerances):
    """summary.json entry of one motion: its numbers (SI: m, rad, s; None = n/a); ``checks``, the checks
    applied to it with their pass/fail; ``not_judged``, the numbers shown but not judged for its type;
    ``passed``, SUCCESSFUL and every check passed."""
    return {"name": m.name, "motion_type": m.motion_type, "result_code": m.result_code,
            "result": result_name(m.result_code), "plan_error_code": m.plan_error_code,
            "planned_duration": _json_number(m.planned_duration),
            "executed_duration": _json_number(m.executed_duration),
            "planned_deviation_max": _json_number(m.planned_deviation_max),
            "executed_deviation_max": _json_number(m.executed_deviation_max),
            "tcp_tracking_max": _json_number(m.tcp_tracking_max),
            "following_error_max": [_json_number(e) for e in m.following_error_max],
            "peak_jerk": [_json_number(j) for j in m.peak_jerk],
            "checks": _json_checks(tolerances.checks(m)), "not_judged": list(tolerances.not_judged(m)),
            "passed": tolerances.passed(m)}


def cycle_summary(c: CycleReport, tolerances: Tolerances):
    """summary.json entry of the bus: the statistics (s) and counters of ``c``; ``checks``, the bus checks
    with their pass/fail; ``passed``; ``failures``, "<quantity> <value> > <bound>" of each failed check;
    ``verdict``, the report's "PASS" / "FAIL: <failures>"."""
    checks = tolerances.bus_checks(c)
    return {"hardware": c.hardware, "period": c.period, "cycles": c.cycles, "measured_periods": c.measured_periods,
            "missing_periods": c.missing_periods, "period_mean": _json_number(c.period_mean),
            "period_p50": _json_number(c.period_p50), "period_p99": _json_number(c.period_p99),
            "period_p999": _json_number(c.period_p999), "period_max": _json_number(c.period_max),
            "jitter_max": _json_number(c.jitter_max), "deadline_misses": c.deadline_misses,
            "hardware_deadline_misses": c.hardware_deadline_misses, "lost_frames": c.lost_frames,
            "underruns": c.underruns, "faults": list(c.faults), "checks": _json_checks(checks),
            "passed": tolerances.bus_passed(c), "failures": check_failures(checks), "verdict": verdict_text(checks)}


def _md_table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(x).replace("|", "\\|") for x in r) + " |" for r in rows]
    return "\n".join(lines)


def write_report(directory, metrics: Sequence[MotionMetrics], cycles: CycleReport, images=(), title="Demo report",
                 facts=(), joint_names=None, skipped=(), tolerances=None):
    """Write ``report.md`` and ``report.html`` (images base64-embedded) into ``directory``.

    Parameters
    ----------
    directory : str
    metrics : MotionMetrics of every motion, in execution order
    cycles : CycleReport
    images : sequence of (caption, PNG path); the Markdown links them relative to ``directory``
    facts : sequence of (label, value) lines for the run (date, hardware, robot, bag, ...)
    joint_names : names for the following-error column header
    skipped : names of the motions not attempted (after a failure); they count as not successful
    tolerances : Tolerances the "checks" column and the tolerance table use (defaults when None)

    Returns
    -------
    (md_path, html_path)
    """
    os.makedirs(directory, exist_ok=True)
    content = _report_content(metrics, cycles, title, facts, joint_names, skipped, tolerances or Tolerances())
    md_path = os.path.join(directory, "report.md")
    with open(md_path, "w") as f:
        f.write(_markdown(content, images, directory))
    html_path = os.path.join(directory, "report.html")
    with open(html_path, "w") as f:
        f.write(_html(content, images))
    return md_path, html_path


@dataclass(frozen=True)
class _ReportContent:
    """What the Markdown and the HTML report both show: the tables as (header, rows), the summary line."""

    title: str
    facts: tuple
    summary: str
    all_ok: bool
    motions: tuple
    notes: tuple            # paragraphs under the motions table
    tolerances: tuple
    bus_verdict: str        # verdict_text of the bus checks
    cycles: tuple


def _report_content(metrics, cycles, title, facts, joint_names, skipped, tolerances):
    """The tables and lines of :func:`write_report`, checked against ``tolerances``."""
    header, rows = _motion_rows(metrics, tolerances)
    if joint_names:
        header[-2] = f"max following error [mdeg] ({' / '.join(joint_names)})"
    ok = sum(1 for m in metrics if m.succeeded)
    bus_verdict = verdict_text(tolerances.bus_checks(cycles))
    summary = f"{ok} of {len(metrics) + len(skipped)} motions SUCCESSFUL" + (
        f" (skipped after a failure: {', '.join(skipped)})" if skipped else "") + f"; bus cycle: {bus_verdict}"
    explanation = (
        "Every number is the maximum of a line in the figures below, over the motion's window (goal sent .. "
        "result). Planned deviation: FK of the played 1 kHz setpoints vs. the ideal line / arc; executed "
        "deviation: FK of the measured positions vs. the same; TCP tracking error: |TCP actual − TCP set| in "
        "the same cycle; following error: |q_actual − q_set| per measurement (hardware/status reports each position "
        "with its cycle: compared with the setpoint row of that cycle); peak jerk: of the "
        "planned trajectory, per joint. Bus-cycle statistics and histogram: every start-to-start cycle period the "
        "hardware measured during the recording (hardware/cycle_periods), deadline miss = period > "
        f"{DEADLINE_MISS_FACTOR:g} × nominal (counted, not judged: a host stall the bus survives).")
    footnotes = (NOT_JUDGED_NOTE,) if any(tolerances.not_judged(m) for m in metrics) else ()
    return _ReportContent(
        title=title, facts=tuple(facts), summary=summary,
        all_ok=ok == len(metrics) and not skipped and tolerances.bus_passed(cycles),
        motions=(header, rows), notes=footnotes + (explanation,),
        tolerances=(["quantity", "bound"], _tolerance_rows(tolerances, joint_names)),
        bus_verdict=bus_verdict,
        cycles=(["quantity", "value"], _cycle_rows(cycles)))


def _markdown(c: _ReportContent, images, directory):
    """report.md: the facts, the three tables and the figures linked relative to ``directory``."""
    md = [f"# {c.title}", ""]
    md += [f"- **{k}**: {v}" for k, v in c.facts]
    md += [f"- **result**: {c.summary}", "", "## Motions", "", _md_table(*c.motions), ""]
    for paragraph in c.notes:
        md += [paragraph, ""]
    md += ["## Tolerances", "", _md_table(*c.tolerances), "",
           f"## Bus cycle: {c.bus_verdict}", "", _md_table(*c.cycles), "",
           "## Figures", ""]
    for caption, path in images:
        md += [f"### {caption}", "", f"![{caption}]({os.path.relpath(path, directory)})", ""]
    return "\n".join(md)


def _html_table(head, body):
    esc = html.escape
    out = ["<table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in head) + "</tr>"]
    out += ["<tr>" + "".join(f"<td>{esc(str(x))}</td>" for x in r) + "</tr>" for r in body]
    return "\n".join(out + ["</table>"])


def _html(c: _ReportContent, images):
    """report.html: the content of :func:`_markdown` with the figures base64-embedded."""
    esc = html.escape
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>" + esc(c.title) + "</title>",
             "<style>body{font-family:sans-serif;max-width:1300px;margin:auto;padding:1em}"
             "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:4px 8px;"
             "font-size:13px}th{background:#f1f3f5}img{max-width:100%;border:1px solid #dee2e6}"
             ".fail{color:#c92a2a}</style></head><body>", f"<h1>{esc(c.title)}</h1><ul>"]
    parts += [f"<li><b>{esc(k)}</b>: {esc(str(v))}</li>" for k, v in c.facts]
    cls = "" if c.all_ok else " class='fail'"
    bus_cls = "" if c.bus_verdict == mark(True) else " class='fail'"
    parts += [f"<li{cls}><b>result</b>: {esc(c.summary)}</li></ul>", "<h2>Motions</h2>", _html_table(*c.motions),
              *(f"<p>{esc(paragraph)}</p>" for paragraph in c.notes), "<h2>Tolerances</h2>",
              _html_table(*c.tolerances), f"<h2{bus_cls}>Bus cycle: {esc(c.bus_verdict)}</h2>",
              _html_table(*c.cycles),
              "<h2>Figures</h2>"]
    for caption, path in images:
        with open(path, "rb") as f:
            data = base64.b64encode(f.read()).decode("ascii")
        parts.append(f"<h3>{esc(caption)}</h3><img alt='{esc(caption)}' src='data:image/png;base64,{data}'>")
    parts.append("</body></html>")
    return "\n".join(parts)


__all__ = ["IdealGeometry", "MotionRecord", "save_motion_record", "load_motion_record", "MotionMetrics", "CycleReport",
           "motion_metrics", "cycle_report", "DEADLINE_MISS_FACTOR", "write_report", "result_name",
           "Tolerances", "tolerances_for", "mark", "check_failures", "verdict_text", "motion_summary", "cycle_summary",
           "TCP_TRACKING", "NOT_JUDGED_MARK"]
