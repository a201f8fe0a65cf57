"""A blended motion sequence in a demo run: its programmed path, what the demo saves about it next to its
:class:`~industrial_motion.viz.report.MotionRecord` and the arrays of the figure "TCP speed along the
sequence: blended vs stopped at every junction".

Pure core (numpy, dataclasses; no rospy). SI units: m, m/s, s, rad.

- :class:`ProgrammedPath`: the LIN lines and CIRC arcs of the items between their goals; its
  :meth:`~ProgrammedPath.distance` leaves out the blend spheres (inside them the TCP leaves the programmed
  path by design, bounded by the radius: :class:`BlendResult`), so a sequence is judged like a LIN outside
  them;
- :class:`SequenceRecord`: the same items planned with every blend_radius 0 (plan only, never executed) and,
  per blend, what the planner measured on the blended trajectory (PlanSequence's answer);
- :func:`sequence_speeds`: the TCP speed of the blended plan, of the stopped plan and of the measured run,
  on the plan's time axis, with the blends' time spans.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from industrial_motion.errors import InvalidInput
from industrial_motion.model.kinematics import fk, fk_batch
from industrial_motion.model.kinematics.jacobian import jacobian_batch
from industrial_motion.planning.cartesian import LineSegment, circle_about_centre, circle_through
from industrial_motion.planning.generators import AuxMode, MotionType
from industrial_motion.planning.sequence_check import BLEND_RTOL

#: Motion type of a sequence of LIN / CIRC items only: its TCP path is judged like a LIN's.
SEQUENCE = "SEQUENCE"
#: Motion type of a sequence with a PTP item: judged by its joint following error, like a PTP.
SEQUENCE_WITH_PTP = "SEQUENCE+PTP"
#: rad, a joint that moved less than this from its first setpoint has not started the motion.
MOTION_START_TOLERANCE = 1e-7
#: s, the measured speed is kept from this long before the plan's start (the wait between the goal and the
#: first moving setpoint is left out) to the end of the motion's window: a run that host stalls paused ends
#: after the plan, and the figure shows it come to rest there.
MEASURED_MARGIN = 0.25
#: Points of each drawn LIN / CIRC of the programmed path.
PATH_POLYLINE_POINTS = 500


def sequence_motion_type(item_types):
    """:data:`SEQUENCE` when every one of ``item_types`` ("PTP" / "LIN" / "CIRC") is a LIN or CIRC, else
    :data:`SEQUENCE_WITH_PTP`."""
    kinds = [str(k).upper() for k in item_types]
    if not kinds:
        raise InvalidInput("item_types is empty: a sequence has at least one item")
    return SEQUENCE if all(k in ("LIN", "CIRC") for k in kinds) else SEQUENCE_WITH_PTP


def arc_distance(arc, points):
    """Distance (M,) m of ``points`` (M, 3) from the arc (a planning.cartesian.CircularArc) itself: the radial
    and plane offset where the point's central angle lies on the arc, else the distance to the nearer end."""
    p = np.atleast_2d(np.asarray(points, float))
    frame = arc.base_T_arc[:3, :3]
    x, y, z = ((p - arc.centre) @ frame).T          # in the arc frame: x1 at the start, y1 the plane normal
    phi = np.mod(np.arctan2(z, x), 2.0 * np.pi)      # central angle from the start, in the sweep's sense
    on_arc = np.hypot(y, np.hypot(x, z) - arc.radius)
    start, goal = arc.position_at(np.array([0.0, 1.0]))
    to_end = np.minimum(np.linalg.norm(p - start, axis=1), np.linalg.norm(p - goal, axis=1))
    return np.where(phi <= arc.angle, on_arc, to_end)


@dataclass(frozen=True)
class PathSegment:
    """One item of the programmed path: ``kind`` "line" (LIN), "arc" (CIRC) or "none" (PTP: no Cartesian
    shape); ``start``, ``goal`` (3,) m; ``interim`` (3,) m, a point of the arc (arc only)."""

    kind: str
    start: np.ndarray
    goal: np.ndarray
    interim: Optional[np.ndarray] = None

    def __post_init__(self):
        name = type(self).__name__
        if self.kind not in ("line", "arc", "none"):
            raise InvalidInput(f"{name}.kind={self.kind!r}, must be 'line', 'arc' or 'none'")
        if self.kind == "arc" and self.interim is None:
            raise InvalidInput(f"{name}.kind='arc' needs the interim point")

    def distance(self, points):
        """(M,) m distance of ``points`` (M, 3) from the line segment / arc (NaN for 'none')."""
        s, g = np.asarray(self.start, float), np.asarray(self.goal, float)
        if self.kind == "line":
            return LineSegment(s, g, float(np.linalg.norm(g - s))).distance(points)
        if self.kind == "arc":
            return arc_distance(circle_through(s, np.asarray(self.interim, float), g), points)
        return np.full(len(np.atleast_2d(points)), np.nan)

    def polyline(self, points=PATH_POLYLINE_POINTS):
        """(points, 3) m samples of the line / arc (empty for 'none')."""
        s, g = np.asarray(self.start, float), np.asarray(self.goal, float)
        u = np.linspace(0.0, 1.0, points)
        if self.kind == "line":
            return s + u[:, None] * (g - s)
        if self.kind == "arc":
            return circle_through(s, np.asarray(self.interim, float), g).position_at(u)
        return np.zeros((0, 3))

    def as_json(self):
        return {"kind": self.kind, "start": np.asarray(self.start, float).tolist(),
                "goal": np.asarray(self.goal, float).tolist(),
                "interim": None if self.interim is None else np.asarray(self.interim, float).tolist()}

    @staticmethod
    def from_json(d):
        return PathSegment(d["kind"], np.array(d["start"], float), np.array(d["goal"], float),
                           None if d["interim"] is None else np.array(d["interim"], float))


@dataclass(frozen=True)
class ProgrammedPath:
    """The programmed TCP path of a sequence: one :class:`PathSegment` per item (each starts at the previous
    goal) and the blend radius at each junction (the goal of every item but the last; 0 = a stop).

    It answers the interface of :class:`~industrial_motion.viz.report.IdealGeometry` the series and the
    report use (``kind``, ``start``, ``goal``, ``distance``, ``polyline``, ``describe``); ``kind`` is
    "sequence".
    """

    segments: Tuple[PathSegment, ...]
    radii: Tuple[float, ...]
    item_types: Tuple[str, ...]

    kind = "sequence"

    def __post_init__(self):
        if not self.segments:
            raise InvalidInput("ProgrammedPath.segments is empty: a sequence has at least one item")
        if len(self.radii) != len(self.segments) - 1 or len(self.item_types) != len(self.segments):
            raise InvalidInput(f"ProgrammedPath: {len(self.segments)} segments need {len(self.segments) - 1} "
                               f"radii and {len(self.segments)} item_types, got {len(self.radii)} and "
                               f"{len(self.item_types)}")
        if not all(np.isfinite(r) and r >= 0.0 for r in self.radii):
            raise InvalidInput(f"ProgrammedPath.radii = {list(self.radii)} must be finite and >= 0 m")

    @property
    def start(self):
        return self.segments[0].start

    @property
    def goal(self):
        return self.segments[-1].goal

    @property
    def interim(self):
        return None

    @property
    def junctions(self):
        """(J, 3) m, the goal of every item but the last."""
        return np.array([np.asarray(s.goal, float) for s in self.segments[:-1]]).reshape(-1, 3)

    def distance(self, positions):
        """(M,) m distance of TCP ``positions`` (M, 3) from the nearest LIN / CIRC of the path; NaN inside a
        blend sphere (radius > 0 about its junction) and everywhere when an item is a PTP (its TCP path is
        not programmed)."""
        p = np.atleast_2d(np.asarray(positions, float))
        if any(s.kind == "none" for s in self.segments):
            return np.full(len(p), np.nan)
        d = np.min(np.stack([s.distance(p) for s in self.segments]), axis=0)
        for centre, radius in zip(self.junctions, self.radii):
            if radius > 0.0:
                d[np.linalg.norm(p - centre, axis=1) < radius] = np.nan
        return d

    def polyline(self, points=PATH_POLYLINE_POINTS):
        """(K, 3) m samples of every LIN / CIRC, in item order (corners not rounded)."""
        return np.vstack([s.polyline(points) for s in self.segments])

    def describe(self):
        """"4 items (LIN, LIN, CIRC, LIN), blends 20 / 20 / 20 mm"."""
        blends = [r for r in self.radii if r > 0.0]
        text = f"{len(self.segments)} items ({', '.join(self.item_types)})"
        return text + (", blends " + " / ".join(f"{r * 1e3:g}" for r in blends) + " mm" if blends else ", no blends")

    def as_json(self):
        return {"kind": self.kind, "segments": [s.as_json() for s in self.segments],
                "radii": [float(r) for r in self.radii], "item_types": list(self.item_types)}

    @staticmethod
    def from_json(d):
        return ProgrammedPath(tuple(PathSegment.from_json(s) for s in d["segments"]),
                              tuple(float(r) for r in d["radii"]), tuple(d["item_types"]))


def programmed_path(model, items):
    """:class:`ProgrammedPath` of core SequenceItems (planning.sequence; the first one's ``start_position``
    is the start, rad): LIN goal poses, CIRC interim / centre points (a centre gives the arc's midpoint as
    its interim), PTP joint goals through the FK of ``model``."""
    if not items or items[0].request.start_position is None:
        raise InvalidInput("items: the first SequenceItem needs request.start_position (rad)")
    previous = fk(model, np.asarray(items[0].request.start_position, float))[:3, 3]
    segments, types = [], []
    for k, item in enumerate(items):
        r = item.request
        goal = fk(model, np.asarray(r.goal_position, float))[:3, 3] if r.goal_position is not None else \
            np.asarray(r.base_M_goal, float)[:3, 3]
        kind = MotionType(r.motion_type).name
        if kind == "CIRC":
            if r.aux_point is None:
                raise InvalidInput(f"items[{k}] (CIRC).request.aux_point is missing: a CIRC needs its interim "
                                   "or centre point (m)")
            aux = np.asarray(r.aux_point, float)
            interim = aux if r.aux_mode == AuxMode.INTERIM else \
                circle_about_centre(previous, aux, goal).position_at(np.array([0.5]))[0]
            segments.append(PathSegment("arc", previous, goal, interim))
        else:
            segments.append(PathSegment("line" if kind == "LIN" else "none", previous, goal))
        types.append(kind)
        previous = goal
    return ProgrammedPath(tuple(segments), tuple(float(i.blend_radius) for i in items[:-1]), tuple(types))


@dataclass(frozen=True)
class BlendResult:
    """One blend as the planner measured it on the blended trajectory (PlanSequence's answer).

    Attributes
    ----------
    radius : m; max_distance : m, largest TCP distance from the junction inside the blend
    min_speed : m/s, slowest TCP speed inside the blend
    programmed_speed : m/s, the smaller commanded speed of its LIN / CIRC neighbours (NaN: not defined,
        a PTP neighbour)
    """

    radius: float
    max_distance: float
    min_speed: float
    programmed_speed: float = float("nan")

    @property
    def distance_ratio(self):
        """max_distance / radius (at most 1 + BLEND_RTOL when the blend kept inside its sphere)."""
        return self.max_distance / self.radius

    @property
    def speed_ratio(self):
        """min_speed / programmed_speed (NaN without a programmed speed)."""
        p = self.programmed_speed
        return self.min_speed / p if np.isfinite(p) and p > 0.0 else float("nan")

    @property
    def inside_sphere(self):
        """True when the TCP kept within the radius (relative slack BLEND_RTOL, planning.sequence_check)."""
        return bool(self.max_distance <= self.radius * (1.0 + BLEND_RTOL))


@dataclass(frozen=True)
class SequenceRecord:
    """What the demo saves about a blended sequence beyond its MotionRecord.

    Attributes
    ----------
    stopped_times : (S,) s; stopped_positions, stopped_velocities : (S, n) rad, rad/s — the same items
        planned with every blend_radius 0 (plan only)
    stopped_duration : s, of that plan
    blends : tuple of BlendResult, in junction order
    max_path_deviation : m, the planner's largest TCP distance from the programmed LIN / CIRC outside the
        blends (on its own samples)
    """

    stopped_times: np.ndarray
    stopped_positions: np.ndarray
    stopped_velocities: np.ndarray
    stopped_duration: float
    blends: Tuple[BlendResult, ...]
    max_path_deviation: float

    def as_json(self):
        """The scalars (the arrays are saved beside them)."""
        return {"stopped_duration": float(self.stopped_duration), "max_path_deviation": float(self.max_path_deviation),
                "blends": [[b.radius, b.max_distance, b.min_speed, b.programmed_speed] for b in self.blends]}

    @staticmethod
    def from_json(d, stopped_times, stopped_positions, stopped_velocities):
        return SequenceRecord(np.asarray(stopped_times, float), np.asarray(stopped_positions, float),
                              np.asarray(stopped_velocities, float), float(d["stopped_duration"]),
                              tuple(BlendResult(*(float(x) for x in b)) for b in d["blends"]),
                              float(d["max_path_deviation"]))


def blend_spans(times, tcp_positions, junctions, radii):
    """(start, end) s of each blend (radius > 0) on a sampled TCP path: the first run of consecutive samples
    strictly inside the sphere of the radius about its junction, each searched after the previous blend's
    (the path visits the junctions in order). A blend the samples never enter is left out.

    Parameters
    ----------
    times : (M,) s; tcp_positions : (M, 3) m; junctions : (J, 3) m; radii : (J,) m
    """
    t = np.asarray(times, float).reshape(-1)
    p = np.asarray(tcp_positions, float).reshape(-1, 3)
    if len(t) != len(p):
        raise InvalidInput(f"times has {len(t)} samples, tcp_positions {len(p)}: they must match")
    centres = np.asarray(junctions, float).reshape(-1, 3)
    if len(centres) != len(radii):
        raise InvalidInput(f"junctions has {len(centres)} points, radii {len(radii)}: they must match")
    spans, begin = [], 0
    for centre, radius in zip(centres, radii):
        if radius <= 0.0:
            continue
        inside = np.flatnonzero(np.linalg.norm(p[begin:] - centre, axis=1) < radius) + begin
        if inside.size == 0:
            continue
        breaks = np.flatnonzero(np.diff(inside) > 1)
        last = inside[breaks[0]] if breaks.size else inside[-1]
        spans.append((float(t[inside[0]]), float(t[last])))
        begin = last + 1
    return spans


def tcp_speed_of_joints(model, positions, velocities):
    """TCP speed (M,) m/s of joint positions (M, n) rad moving at velocities (M, n) rad/s: |J_v(q) q̇|."""
    q, qd = np.atleast_2d(np.asarray(positions, float)), np.atleast_2d(np.asarray(velocities, float))
    if q.shape != qd.shape:
        raise InvalidInput(f"positions {q.shape} and velocities {qd.shape} must have the same shape (M, n)")
    jac = jacobian_batch(model, q)[:, :3]
    return np.linalg.norm(np.einsum("mij,mj->mi", jac, qd), axis=1)


def tcp_speed_of_positions(times, tcp_positions):
    """(t, speed): TCP speed in m/s of measured positions (M, 3) m at ``times`` (M,) s, by differences
    (numpy.gradient: central inside, one-sided at the ends); samples at a repeated time are dropped."""
    t = np.asarray(times, float).reshape(-1)
    p = np.asarray(tcp_positions, float).reshape(-1, 3)
    if len(t) != len(p):
        raise InvalidInput(f"times has {len(t)} samples, tcp_positions {len(p)}: they must match")
    if np.any(np.diff(t) < 0.0):
        raise InvalidInput("times must not decrease")
    keep = np.concatenate([[True], np.diff(t) > 0.0]) if len(t) else np.zeros(0, bool)
    t, p = t[keep], p[keep]
    if len(t) < 2:
        return t, np.zeros(len(t))
    return t, np.linalg.norm(np.gradient(p, t, axis=0), axis=1)


def first_motion_time(times, positions, tolerance=MOTION_START_TOLERANCE):
    """Time (s) of the last sample before the first one where a joint has left ``positions[0]`` by more than
    ``tolerance`` rad (the start of the motion); NaN when nothing moves."""
    q = np.atleast_2d(np.asarray(positions, float))
    t = np.asarray(times, float).reshape(-1)
    moved = np.flatnonzero(np.max(np.abs(q - q[0]), axis=1) > tolerance) if len(q) else np.zeros(0, int)
    return float(t[max(moved[0] - 1, 0)]) if moved.size else float("nan")


@dataclass(frozen=True)
class SequenceSpeeds:
    """The arrays of the figure "TCP speed along the sequence: blended vs stopped at every junction" (s, m/s).

    t_blended, speed_blended : the blended plan; t_stopped, speed_stopped : the stopped plan;
    spans : (start, end) s of the blends on the blended plan; t_measured, speed_measured : the executed run
    (the measured positions' TCP in wall time, shifted so its setpoints start moving when the plan does, from
    MEASURED_MARGIN before the plan's start to the end of the motion's window; empty when nothing was measured); programmed_speed : m/s, the largest commanded TCP speed (NaN: none)
    """

    t_blended: np.ndarray
    speed_blended: np.ndarray
    t_stopped: np.ndarray
    speed_stopped: np.ndarray
    spans: tuple
    t_measured: np.ndarray
    speed_measured: np.ndarray
    programmed_speed: float


def sequence_speeds(model, record, series):
    """:class:`SequenceSpeeds` of a sequence's MotionRecord (``record.sequence`` set) and its MotionSeries."""
    seq = record.sequence
    if seq is None:
        raise InvalidInput(f"record {record.name!r} has no sequence: not a blended sequence")
    tcp = fk_batch(model, record.planned_positions)[:, :3, 3]
    spans = blend_spans(record.planned_times, tcp, record.ideal.junctions, record.ideal.radii)
    t_measured, speed_measured = np.zeros(0), np.zeros(0)
    if series.has_samples:
        shift = first_motion_time(series.t_set, series.q_set) - first_motion_time(record.planned_times,
                                                                                   record.planned_positions)
        if np.isfinite(shift):
            t_measured, speed_measured = tcp_speed_of_positions(series.t - shift, series.p_actual)
            t_plan = np.asarray(record.planned_times, float)
            shown = t_measured >= t_plan[0] - MEASURED_MARGIN
            t_measured, speed_measured = t_measured[shown], speed_measured[shown]
    speeds = [b.programmed_speed for b in seq.blends if np.isfinite(b.programmed_speed)]
    return SequenceSpeeds(np.asarray(record.planned_times, float),
                          tcp_speed_of_joints(model, record.planned_positions, record.planned_velocities),
                          np.asarray(seq.stopped_times, float),
                          tcp_speed_of_joints(model, seq.stopped_positions, seq.stopped_velocities), tuple(spans),
                          t_measured, speed_measured, max(speeds) if speeds else float("nan"))


def cycle_time_saving(blended_duration, stopped_duration):
    """(s, fraction) the blends save: stopped - blended, and that over stopped (NaN when not finite / > 0)."""
    saved = float(stopped_duration) - float(blended_duration)
    ok = np.isfinite(saved) and np.isfinite(stopped_duration) and stopped_duration > 0.0
    return (saved, saved / float(stopped_duration)) if ok else (float("nan"), float("nan"))


__all__ = ["SEQUENCE", "SEQUENCE_WITH_PTP", "sequence_motion_type", "arc_distance", "PathSegment", "ProgrammedPath",
           "programmed_path", "BlendResult", "SequenceRecord", "blend_spans", "tcp_speed_of_joints",
           "tcp_speed_of_positions", "first_motion_time", "SequenceSpeeds", "sequence_speeds", "cycle_time_saving"]
