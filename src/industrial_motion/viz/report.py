"""Numbers of a demo run (paper §V): per-motion path deviation, following error, durations, result codes,
bus cycle statistics, and the tolerances they are judged against; the documents (``report.md``, a
self-contained ``report.html``, the summary.json entries) are :mod:`industrial_motion.viz.report_document`.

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

import json
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from industrial_motion.ethercat.config import DEFAULT_BUS_TIMEOUT
from industrial_motion.planning.cartesian import LineSegment, circle_through
from industrial_motion.errors import FollowJointTrajectoryErrorCode, InvalidInput, MoveItErrorCode
from industrial_motion.viz.sequence_report import BlendResult, PathSegment, ProgrammedPath, SequenceRecord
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
class IdealGeometry(PathSegment):
    """Commanded Cartesian geometry of a single motion: the fields and checks of
    :class:`~industrial_motion.viz.sequence_report.PathSegment` (``kind`` "line", "arc" or "none";
    ``start``, ``goal``, ``interim`` (3,) m), measured against the whole line / circle of the motion.
    """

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
    name : str; motion_type : "PTP", "LIN", "CIRC" or a sequence's (viz.sequence_report.SEQUENCE, ...)
    ideal : IdealGeometry, or the ProgrammedPath of a sequence
    planned_times : (K,) s from the start of the motion; planned_positions : (K, n) rad
    cartesian_path : (P, 3) m, planned TCP path of the planner (PlanMotion.cartesian_path)
    t_start, t_end : float, s, ROS time the goal was sent / the result arrived (NaN if not executed)
    result_code : int or None, FollowJointTrajectory result (None = not executed)
    result_string : str
    plan_error_code : int, PlanMotion.error_code (MoveItErrorCodes)
    plan_message : str; planning_time : s; planned_duration : s; tcp_speed : m/s (0 = PTP)
    joint_names : n names; planned_velocities, planned_accelerations : (K, n) rad/s, rad/s^2
    sequence : SequenceRecord of a blended sequence (its stopped plan, its blends), else None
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
    sequence: Optional[SequenceRecord] = None

    @property
    def executed(self):
        """True when the trajectory server accepted the goal and the robot may have moved."""
        return (self.result_code is not None and int(self.result_code) not in REJECTED_RESULTS
                and np.isfinite(self.t_start) and np.isfinite(self.t_end) and self.t_end > self.t_start)


_RECORD_ARRAYS = ("planned_times", "planned_positions", "planned_velocities", "planned_accelerations",
                  "cartesian_path")
#: Arrays of a SequenceRecord (the stopped plan), saved next to the record's.
_SEQUENCE_ARRAYS = ("stopped_times", "stopped_positions", "stopped_velocities")
_RECORD_SCALARS = ("name", "motion_type", "t_start", "t_end", "result_code", "result_string", "plan_error_code",
                   "plan_message", "planning_time", "planned_duration", "tcp_speed")


def save_motion_record(path, record: MotionRecord):
    """Write ``record`` to ``path`` (.npz: arrays, and a JSON header with the scalars and the geometry)."""
    meta = {k: getattr(record, k) for k in _RECORD_SCALARS}
    meta["joint_names"] = list(record.joint_names)
    g = record.ideal
    meta["ideal"] = g.as_json() if isinstance(g, ProgrammedPath) else {
        "kind": g.kind, "start": np.asarray(g.start, float).tolist(), "goal": np.asarray(g.goal, float).tolist(),
        "interim": None if g.interim is None else np.asarray(g.interim, float).tolist()}
    arrays = {k: np.asarray(getattr(record, k), float) for k in _RECORD_ARRAYS if getattr(record, k) is not None}
    if record.sequence is not None:
        meta["sequence"] = record.sequence.as_json()
        arrays.update({k: np.asarray(getattr(record.sequence, k), float) for k in _SEQUENCE_ARRAYS})
    np.savez(path, meta=np.array(json.dumps(meta)), **arrays)
    return path


def load_motion_record(path) -> MotionRecord:
    """Read a record written by :func:`save_motion_record`."""
    with np.load(path, allow_pickle=False) as z:
        meta = json.loads(str(z["meta"]))
        arrays = {k: z[k] for k in _RECORD_ARRAYS if k in z.files}
        stopped = [z[k] if k in z.files else np.zeros(0) for k in _SEQUENCE_ARRAYS]
    g = meta.pop("ideal")
    ideal = ProgrammedPath.from_json(g) if g["kind"] == ProgrammedPath.kind else \
        IdealGeometry(g["kind"], np.array(g["start"]), np.array(g["goal"]),
                      None if g["interim"] is None else np.array(g["interim"]))
    sequence = meta.pop("sequence", None)
    meta["sequence"] = None if sequence is None else SequenceRecord.from_json(sequence, *stopped)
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
    blends: Tuple[BlendResult, ...] = ()  # of a sequence: what each blend did (viz.sequence_report)
    stopped_duration: float = float("nan")  # s, of a sequence: the same items planned stopped at every junction

    @property
    def succeeded(self):
        return self.result_code == FollowJointTrajectoryErrorCode.SUCCESSFUL

    @property
    def is_cartesian(self):
        """True for a LIN / CIRC (:data:`CARTESIAN_MOTION_TYPES`): its TCP path is judged."""
        return self.motion_type.upper() in CARTESIAN_MOTION_TYPES


#: Name of the TCP tracking check (Tolerances.checks, summary.json).
TCP_TRACKING = "TCP tracking error"


def blend_check_name(k):
    """Name of the check of blend ``k`` (1-based) of a sequence: its largest TCP distance from the junction
    against its radius (Tolerances.checks, summary.json)."""
    return f"blend {k} TCP distance from its junction"
#: Names of the bus checks that count events (Tolerances.bus_checks): none is allowed.
BUS_FAULTS, BUS_UNDERRUNS = "faults", "setpoint underruns"
#: Name of the bus check of the longest measured cycle period against the bus timeout.
LONGEST_PERIOD = "longest cycle period"
#: Name of the bus check of the longest time without valid process data (HardwareStatus.longest_gap): a
#: cycle counter that holds while the exchanges go on at 1 ms (lost frames) shows there, not in the periods.
LONGEST_GAP = "longest gap without valid data"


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
        and are judged for its type (the TCP tracking error only for a LIN / CIRC / sequence of them:
        :meth:`not_judged`); a sequence's every blend: its largest TCP distance from the junction (m) within its
        radius (relative slack planning.sequence_check.BLEND_RTOL)."""
        out = {}
        for key, value, bound in (("planned deviation", m.planned_deviation_max, self.planned_deviation),
                                  ("executed deviation", m.executed_deviation_max, self.executed_deviation),
                                  (TCP_TRACKING, m.tcp_tracking_max if m.is_cartesian else np.nan,
                                   self.executed_deviation),
                                  ("following error", series_max(m.following_error_max), self.following_error)):
            if np.isfinite(value):
                out[key] = (float(value), bound, bool(value <= bound))
        for k, b in enumerate(m.blends, start=1):
            out[blend_check_name(k)] = (b.max_distance, b.radius, b.inside_sphere)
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
        if np.isfinite(c.longest_gap):
            out[LONGEST_GAP] = (c.longest_gap, self.bus_timeout, bool(c.longest_gap <= self.bus_timeout))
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
                planning_time=record.planning_time, tcp_speed=record.tcp_speed, peak_jerk=jerk,
                blends=() if record.sequence is None else record.sequence.blends,
                stopped_duration=nan if record.sequence is None else record.sequence.stopped_duration)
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
    longest_gap: float = float("nan")   # s, longest time without valid process data (NaN: not recorded)

    @property
    def measured_periods(self) -> int:
        """Number of measured cycle periods (K)."""
        return int(len(self.periods))


def cycle_report(hardware, period, cycle, periods, deadline_misses, lost_frames, underrun_count, faults=(),
                 missing_periods=0, longest_gap=None) -> CycleReport:
    """:class:`CycleReport` of a run.

    Parameters
    ----------
    hardware : str; period : float, s nominal
    cycle, deadline_misses, lost_frames, underrun_count : (S,) int, the hardware/status series
    periods : (K,) s, every measured cycle period of the run (hardware/cycle_periods), may be empty
    faults : distinct fault messages; missing_periods : int, periods absent from the recording
    longest_gap : (S,) s, HardwareStatus.longest_gap series (its largest value is reported), or None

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
                       underruns=rise(underrun_count), faults=tuple(faults),
                       longest_gap=float(np.nanmax(longest_gap)) if longest_gap is not None and len(longest_gap)
                       and np.any(np.isfinite(longest_gap)) else float("nan"))


# --------------------------------------------------------------------------------------------- documents
__all__ = ["IdealGeometry", "MotionRecord", "save_motion_record", "load_motion_record", "MotionMetrics", "CycleReport",
           "motion_metrics", "cycle_report", "DEADLINE_MISS_FACTOR", "result_name", "Tolerances", "tolerances_for",
           "mark", "TCP_TRACKING", "blend_check_name", "BUS_FAULTS", "BUS_UNDERRUNS", "LONGEST_PERIOD", "LONGEST_GAP", "JERK_LIMIT_SLACK",
           "PLAN_NAMES"]
