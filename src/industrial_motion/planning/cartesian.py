"""Coarse interpolation of Cartesian LIN and CIRC paths (paper §III.A-B, Eq. 1-7, corrected, see docs/paper.md).

A path is a curve for the tool centre point (a :class:`LineSegment` or a :class:`CircularArc`) plus an
orientation interpolated by slerp from the start to the goal orientation, both driven by one path
parameter ``u`` in [0, 1]. Position and orientation are synchronised: at ``u`` the TCP has covered the
fraction ``u`` of the arc length *and* of the rotation angle, so both arrive together (like Pilz's
LIN/CIRC generators). Waypoints are evaluated directly at ``u_i = i / N`` (for the arc: at the
central angle ``i Δθ``), never by a recurrence, so no rounding error accumulates (docs/paper.md, Eq. 7).

All poses are homogeneous (4, 4) arrays ``base_M_tip`` in the base frame, lengths in m, angles in rad.
The continuous curve stays available on the returned :class:`CartesianPath` (``pose_at(u)``), which is
what ``industrial_motion.planning.joint_path`` uses to insert exact intermediate waypoints when it refines the joint
path.
"""
from dataclasses import dataclass, field
from typing import Optional, Union

import numpy as np
from scipy.spatial.transform import Rotation

from industrial_motion.errors import InvalidInput

COINCIDENT_TOLERANCE = 1e-7  # m: two positions closer than this are the same point
ROTATION_TOLERANCE = 1e-7  # rad: two orientations closer than this are the same orientation
COLLINEAR_TOLERANCE = 1e-8  # m^2: |(P2 - P1) x (P3 - P1)| below this means the three points are collinear
CENTRE_DISTANCE_TOLERANCE = 1e-5  # m: |P_start - O| and |P_goal - O| may differ by this much (= path tolerance)
ORTHONORMAL_TOLERANCE = 1e-6  # max |R^T R - I| accepted for a rotation part of a pose
DEFAULT_MAX_ANGLE_STEP = np.deg2rad(1.0)  # rad: orientation step of a waypoint when none is given
FULL_CIRCLE = 2.0 * np.pi  # rad


class CoincidentPoints(InvalidInput):
    """Two points that must be distinct coincide (start = goal of a LIN, or of an arc)."""


class CollinearPoints(InvalidInput):
    """The three points of a CIRC lie on one line, so they define no circle."""


class CentreNotEquidistant(InvalidInput):
    """In centre mode, the start and the goal are not at the same distance from the centre."""


class AmbiguousCircle(InvalidInput):
    """The points admit more than one circle (start = goal with an interim point, or a half circle by centre)."""


class InvalidStep(InvalidInput):
    """A step (length, angle, velocity or period) is <= 0, NaN or infinite."""


# ----------------------------------------------------------------------------------------------
# validation


def _check_pose(name, pose):
    pose = np.asarray(pose, dtype=float)
    if pose.shape != (4, 4):
        raise InvalidInput(f"{name} must be a (4, 4) homogeneous transform, got shape {pose.shape}")
    if not np.all(np.isfinite(pose)):
        raise InvalidInput(f"{name} contains NaN or inf: {pose.tolist()}")
    rot = pose[:3, :3]
    err = np.max(np.abs(rot.T @ rot - np.eye(3)))
    if err > ORTHONORMAL_TOLERANCE or np.linalg.det(rot) <= 0.0:
        raise InvalidInput(
            f"{name} rotation is not a proper rotation: max |R^T R - I| = {err:.3g} "
            f"(limit {ORTHONORMAL_TOLERANCE:g}), det = {np.linalg.det(rot):.6g}")
    return pose


def _check_point(name, point):
    point = np.asarray(point, dtype=float)
    if point.shape != (3,):
        raise InvalidInput(f"{name} must be a (3,) position in m, got shape {point.shape}")
    if not np.all(np.isfinite(point)):
        raise InvalidInput(f"{name} contains NaN or inf: {point.tolist()}")
    return point


def _check_positive(name, value, unit):
    if value is None:
        return None
    value = float(value)
    if not np.isfinite(value) or value <= 0.0:
        raise InvalidStep(f"{name} must be a finite value > 0 {unit}, got {value}")
    return value


def _linear_step(max_step, velocity, period):
    """Step length ΔL in m: ``max_step``, or ΔL = v·Δt (paper, before Eq. 2); the smaller if both are given."""
    max_step = _check_positive("max_step", max_step, "m")
    velocity = _check_positive("velocity", velocity, "m/s")
    period = _check_positive("period", period, "s")
    if (velocity is None) != (period is None):
        raise InvalidStep(
            f"velocity and period must be given together (ΔL = v·Δt), got velocity={velocity}, period={period}")
    steps = [x for x in (max_step, None if velocity is None else velocity * period) if x is not None]
    if not steps:
        raise InvalidStep("no step given: pass max_step (m) or velocity (m/s) and period (s)")
    return min(steps)


def segment_count(extent, step):
    """Number of segments N for an extent covered in steps of at most ``step`` (paper Eq. 2 and 6, corrected).

    Printed: ``N = Ent(L / (ΔL + 1))`` (Eq. 2) and ``N = Ent((θ1 + θ2) / (Δθ + 1))`` (Eq. 6).
    Corrected (docs/paper.md): ``N = Ent(L / ΔL) + 1`` and ``N = Ent((θ1 + θ2) / Δθ) + 1``, so the realised
    step ``L / N`` never exceeds ΔL; the path then has N + 1 points, i = 0..N, both ends included.

    Parameters
    ----------
    extent : float
        Length L in m (line) or central angle θ1 + θ2 in rad (arc), >= 0.
    step : float
        Maximum step ΔL in m or Δθ in rad, > 0.

    Returns
    -------
    int
        N >= 1.
    """
    return int(np.floor(extent / step)) + 1


# ----------------------------------------------------------------------------------------------
# geometry


@dataclass(frozen=True)
class OrientationSlerp:
    """Spherical linear interpolation between two orientations, ``R(u) = R0 · exp(u · log(R0^T R1))``.

    Attributes
    ----------
    start : (3, 3) array
        Orientation at u = 0.
    rotvec : (3,) array, rad
        Rotation vector (axis · angle) of ``R0^T R1``, expressed in the start frame.
    angle : float, rad
        Total rotation angle ``|rotvec|`` in [0, π].
    """

    start: np.ndarray
    rotvec: np.ndarray
    angle: float

    @classmethod
    def between(cls, base_R_start, base_R_goal):
        rotvec = Rotation.from_matrix(np.asarray(base_R_start).T @ np.asarray(base_R_goal)).as_rotvec()
        return cls(np.array(base_R_start, dtype=float), rotvec, float(np.linalg.norm(rotvec)))

    def at(self, u):
        """Orientations at parameters ``u`` (M,) -> (M, 3, 3)."""
        u = np.atleast_1d(np.asarray(u, dtype=float))
        return self.start @ Rotation.from_rotvec(u[:, None] * self.rotvec).as_matrix()


@dataclass(frozen=True)
class LineSegment:
    """Straight line from ``start`` to ``goal`` (paper Eq. 1, 3): ``P(u) = P0 + u (Pe - P0)``.

    Attributes
    ----------
    start, goal : (3,) arrays, m
    length : float, m
        L of Eq. 1.
    """

    start: np.ndarray
    goal: np.ndarray
    length: float

    def position_at(self, u):
        """Positions at ``u`` (M,) -> (M, 3), m (paper Eq. 3 with u = i / N)."""
        u = np.atleast_1d(np.asarray(u, dtype=float))
        return self.start + u[:, None] * (self.goal - self.start)

    def distance(self, points):
        """Distance in m of each of ``points`` (M, 3) from the segment."""
        points = np.atleast_2d(points)
        if self.length == 0.0:
            return np.linalg.norm(points - self.start, axis=1)
        d = (self.goal - self.start) / self.length
        t = np.clip((points - self.start) @ d, 0.0, self.length)
        return np.linalg.norm(points - (self.start + t[:, None] * d), axis=1)


@dataclass(frozen=True)
class CircularArc:
    """Circular arc of centre O, radius R, swept in the plane x1 z1 of the local frame (paper Eq. 4-7).

    The local frame ``base_T_arc`` of Eq. 5 has its origin ``p`` at the centre O1, x1 = ``n`` pointing at
    the start, z1 = ``a`` the direction of motion at the start, and y1 = ``o = a × n`` normal to the arc
    plane (so the sweep from x1 toward z1 of Eq. 7 is a rotation about −o). A point at central angle φ is

    .. math:: P(φ) = T \\, [R \\cos φ, \\; 0, \\; R \\sin φ, \\; 1]^T

    which is Eq. 7 evaluated at φ = iΔθ directly instead of by the recurrence
    ``x_{i+1} = x_i cos Δθ − z_i sin Δθ, z_{i+1} = z_i cos Δθ + x_i sin Δθ`` (docs/paper.md: no drift).

    Attributes
    ----------
    centre : (3,) array, m
        O1 = p of Eq. 5.
    radius : float, m
        R of Eq. 4.
    base_T_arc : (4, 4) array
        T of Eq. 5, columns n, o, a, p.
    angle : float, rad
        Swept central angle θ1 + θ2 (in (0, 2π]).
    interim_angle : float or None, rad
        θ1, the central angle from the start to the interim point (interim mode only).
    """

    centre: np.ndarray
    radius: float
    base_T_arc: np.ndarray
    angle: float
    interim_angle: Optional[float] = None

    @property
    def length(self):
        """Arc length R (θ1 + θ2) in m."""
        return self.radius * self.angle

    @property
    def normal(self):
        """Unit axis (3,) about which the arc turns by the right-hand rule (−o)."""
        return -self.base_T_arc[:3, 1]

    def position_at(self, u):
        """Positions at ``u`` (M,) -> (M, 3), m: central angle φ = u (θ1 + θ2), Eq. 5 and 7 (direct)."""
        phi = np.atleast_1d(np.asarray(u, dtype=float)) * self.angle
        local = np.stack([self.radius * np.cos(phi), np.zeros_like(phi), self.radius * np.sin(phi)], axis=1)
        return local @ self.base_T_arc[:3, :3].T + self.base_T_arc[:3, 3]

    def distance(self, points):
        """Distance in m of each of ``points`` (M, 3) from the full circle (plane offset and radial error)."""
        rel = np.atleast_2d(points) - self.centre
        off_plane = rel @ self.base_T_arc[:3, 1]
        in_plane = np.linalg.norm(rel - off_plane[:, None] * self.base_T_arc[:3, 1], axis=1)
        return np.hypot(off_plane, in_plane - self.radius)


def _arc_frame(centre, start, normal):
    """T of paper Eq. 5 from the centre, the start point and the unit turning axis (right-hand rule)."""
    n = (start - centre) / np.linalg.norm(start - centre)
    a = np.cross(normal, n)
    a /= np.linalg.norm(a)
    o = np.cross(a, n)
    frame = np.eye(4)
    frame[:3, 0], frame[:3, 1], frame[:3, 2], frame[:3, 3] = n, o, a, centre
    return frame


def _ccw_angle(r_from, r_to, normal):
    """Angle in [0, 2π) turning ``r_from`` into ``r_to`` about ``normal`` (right-hand rule)."""
    ang = np.arctan2(np.dot(np.cross(r_from, r_to), normal), np.dot(r_from, r_to))
    return float(ang % FULL_CIRCLE)


def circle_through(p1, p2, p3):
    """Arc from ``p1`` through ``p2`` to ``p3`` (paper §III.B, Eq. 4-5).

    The centre O1 is the intersection of the perpendicular bisectors of P1P2 and P2P3 in the plane of
    the three points, computed in closed form as the circumcentre
    ``O1 = P1 + ((|u|² v − |v|² u) × (u × v)) / (2 |u × v|²)`` with ``u = P2 − P1``, ``v = P3 − P1``.
    θ1 and θ2 are the central angles P1→P2 and P2→P3 in the turning sense of (u × v).

    Raises
    ------
    CoincidentPoints
        Two of the points closer than COINCIDENT_TOLERANCE (P1 = P3 is reported as AmbiguousCircle).
    AmbiguousCircle
        P1 = P3: the start, interim and goal admit infinitely many circles.
    CollinearPoints
        ``|u × v| < COLLINEAR_TOLERANCE`` (m²).
    """
    p1, p2, p3 = (_check_point(n, p) for n, p in (("start", p1), ("interim", p2), ("goal", p3)))
    if np.linalg.norm(p3 - p1) < COINCIDENT_TOLERANCE:
        raise AmbiguousCircle(
            f"CIRC start {p1.tolist()} = goal {p3.tolist()} (|goal - start| = {np.linalg.norm(p3 - p1):.3g} m "
            f"< {COINCIDENT_TOLERANCE:g} m) with an interim point is ambiguous: infinitely many circles pass "
            f"through two points; for a full circle give the centre, the axis and the angle")
    for (na, a), (nb, b) in ((("start", p1), ("interim", p2)), (("interim", p2), ("goal", p3))):
        if np.linalg.norm(b - a) < COINCIDENT_TOLERANCE:
            raise CoincidentPoints(
                f"CIRC {na} {a.tolist()} and {nb} {b.tolist()} coincide: distance {np.linalg.norm(b - a):.3g} m "
                f"< {COINCIDENT_TOLERANCE:g} m")
    u, v = p2 - p1, p3 - p1
    w = np.cross(u, v)
    cross_norm = np.linalg.norm(w)
    if cross_norm < COLLINEAR_TOLERANCE:
        raise CollinearPoints(
            f"CIRC start {p1.tolist()}, interim {p2.tolist()} and goal {p3.tolist()} are collinear: "
            f"|(interim - start) x (goal - start)| = {cross_norm:.3g} m^2 < {COLLINEAR_TOLERANCE:g} m^2")
    centre = p1 + np.cross(np.dot(u, u) * v - np.dot(v, v) * u, w) / (2.0 * cross_norm ** 2)
    normal = w / cross_norm
    radius = float(np.linalg.norm(p1 - centre))  # Eq. 4
    theta1 = _ccw_angle(p1 - centre, p2 - centre, normal)
    theta2 = _ccw_angle(p2 - centre, p3 - centre, normal)
    return CircularArc(centre, radius, _arc_frame(centre, p1, normal), theta1 + theta2, theta1)


def circle_about_centre(p_start, centre, p_goal=None, axis=None, angle=None):
    """Arc about a given centre: the shorter arc to ``p_goal``, or ``angle`` about ``axis`` (full circles).

    Centre mode (``p_goal``): the plane is that of start, centre and goal, the arc the shorter one
    (angle < π). Angle mode (``axis``, ``angle``): the start turns by ``angle`` (0 < angle <= 2π, or a
    negative angle for the opposite sense) about ``axis`` through the centre; the axis must be
    perpendicular to the radius.

    Raises
    ------
    CoincidentPoints
        Start at the centre (radius 0).
    CentreNotEquidistant
        ``| |P_start − O| − |P_goal − O| | > CENTRE_DISTANCE_TOLERANCE``.
    AmbiguousCircle
        Centre mode with goal = start or goal diametrically opposite (the plane is undefined).
    InvalidInput
        Neither or both of goal and axis/angle; axis not perpendicular to the radius; angle 0 or > 2π.
    """
    p_start = _check_point("start", p_start)
    centre = _check_point("centre", centre)
    radius = float(np.linalg.norm(p_start - centre))
    if radius < COINCIDENT_TOLERANCE:
        raise CoincidentPoints(
            f"CIRC start {p_start.tolist()} and centre {centre.tolist()} coincide: radius {radius:.3g} m "
            f"< {COINCIDENT_TOLERANCE:g} m")
    if p_goal is not None:
        if axis is not None or angle is not None:
            raise InvalidInput("CIRC by centre takes either a goal point or an axis and an angle, not both")
        return _shorter_arc_to_goal(p_start, centre, radius, _check_point("goal", p_goal))
    if axis is None or angle is None:
        raise InvalidInput("CIRC by centre needs a goal point, or an axis and an angle")
    return _arc_by_axis_angle(p_start, centre, radius, _check_point("axis", axis), float(angle))


def _shorter_arc_to_goal(p_start, centre, radius, p_goal):
    """Centre mode of :func:`circle_about_centre`: the shorter arc (< π) from p_start to p_goal (m) about centre.

    Raises CentreNotEquidistant or AmbiguousCircle (goal = start, or goal diametrically opposite).
    """
    r_start, r_goal = p_start - centre, p_goal - centre
    goal_radius = float(np.linalg.norm(r_goal))
    if abs(goal_radius - radius) > CENTRE_DISTANCE_TOLERANCE:
        raise CentreNotEquidistant(
            f"CIRC centre {centre.tolist()} is not equidistant from start and goal: |start - centre| = "
            f"{radius:.9g} m, |goal - centre| = {goal_radius:.9g} m, difference "
            f"{abs(goal_radius - radius):.3g} m > {CENTRE_DISTANCE_TOLERANCE:g} m")
    w = np.cross(r_start, r_goal)
    if np.linalg.norm(p_goal - p_start) < COINCIDENT_TOLERANCE:
        raise AmbiguousCircle(
            f"CIRC by centre with goal {p_goal.tolist()} = start {p_start.tolist()} is ambiguous: the plane "
            f"and sense of the full circle are undefined; give an axis and an angle")
    if np.linalg.norm(w) < COLLINEAR_TOLERANCE:
        raise AmbiguousCircle(
            f"CIRC start {p_start.tolist()}, centre {centre.tolist()} and goal {p_goal.tolist()} are "
            f"collinear (|(start - centre) x (goal - centre)| = {np.linalg.norm(w):.3g} m^2 < "
            f"{COLLINEAR_TOLERANCE:g} m^2): a half circle by centre has no defined plane; give an interim point")
    normal = w / np.linalg.norm(w)
    return CircularArc(centre, radius, _arc_frame(centre, p_start, normal), _ccw_angle(r_start, r_goal, normal))


def _arc_by_axis_angle(p_start, centre, radius, axis, angle):
    """Angle mode of :func:`circle_about_centre`: p_start (m) turned by ``angle`` (rad, 0 < |angle| <= 2π)
    about ``axis`` through centre; the axis must be perpendicular to the radius (InvalidInput)."""
    r_start = p_start - centre
    if not np.isfinite(angle) or abs(angle) < ROTATION_TOLERANCE or abs(angle) > FULL_CIRCLE + ROTATION_TOLERANCE:
        raise InvalidInput(f"CIRC angle must be finite with 0 < |angle| <= 2π rad, got {angle}")
    axis_norm = np.linalg.norm(axis)
    if axis_norm < COINCIDENT_TOLERANCE:
        raise InvalidInput(f"CIRC axis {axis.tolist()} has zero length")
    normal = axis / axis_norm * np.sign(angle)
    off = abs(np.dot(normal, r_start)) / radius
    if off > ORTHONORMAL_TOLERANCE:
        raise InvalidInput(
            f"CIRC axis {axis.tolist()} is not perpendicular to the radius {r_start.tolist()}: "
            f"|cos| = {off:.3g} > {ORTHONORMAL_TOLERANCE:g}")
    return CircularArc(centre, radius, _arc_frame(centre, p_start, normal), min(abs(angle), FULL_CIRCLE))


# ----------------------------------------------------------------------------------------------
# paths


@dataclass(frozen=True)
class CartesianPath:
    """Waypoints of a LIN or CIRC motion and the continuous curve they sample.

    Attributes
    ----------
    kind : str
        "LIN" or "CIRC".
    curve : LineSegment or CircularArc
        Position of the TCP as a function of u.
    orientation : OrientationSlerp
        Orientation of the TCP as a function of u.
    u : (K,) array
        Path parameter of each waypoint, u_i = i / N, from 0 to 1.
    poses : (K, 4, 4) array
        ``base_M_tip`` of each waypoint (K = N + 1).
    s : (K,) array, m
        Cartesian arc length of each waypoint from the start, ``u · length``.
    angle : (K,) array, rad
        Rotation angle of each waypoint from the start orientation, ``u · orientation.angle``.
    """

    kind: str
    curve: Union[LineSegment, CircularArc]
    orientation: OrientationSlerp
    u: np.ndarray
    poses: np.ndarray
    s: np.ndarray = field(repr=False)
    angle: np.ndarray = field(repr=False)

    @property
    def length(self):
        """Arc length of the TCP curve in m."""
        return self.curve.length

    @property
    def rotation(self):
        """Total rotation angle in rad."""
        return self.orientation.angle

    def pose_at(self, u):
        """Ideal poses at path parameters ``u`` (M,) -> (M, 4, 4) (exact, not interpolated between waypoints)."""
        u = np.atleast_1d(np.asarray(u, dtype=float))
        poses = np.zeros((u.size, 4, 4))
        poses[:, :3, :3] = self.orientation.at(u)
        poses[:, :3, 3] = self.curve.position_at(u)
        poses[:, 3, 3] = 1.0
        return poses


def _build(kind, curve, slerp, n_segments):
    u = np.arange(n_segments + 1) / n_segments
    u[-1] = 1.0
    path = CartesianPath(kind, curve, slerp, u, np.empty((0, 4, 4)), u * curve.length, u * slerp.angle)
    poses = path.pose_at(u)
    poses[0, :3, 3] = curve.position_at(0.0)[0]
    object.__setattr__(path, "poses", poses)
    return path


def line_waypoints(base_M_start, base_M_goal, max_step=None, *, velocity=None, period=None,
                   max_angle_step=DEFAULT_MAX_ANGLE_STEP):
    """Waypoints of a LIN from ``base_M_start`` to ``base_M_goal`` (paper Eq. 1-3, Eq. 2 corrected, see docs/paper.md).

    L = |Pe − P0| (Eq. 1). The step is ΔL = ``max_step``, or ΔL = v·Δt from ``velocity`` and ``period``
    (the smaller if both are given). The segment count is the larger of the corrected Eq. 2
    ``N = Ent(L / ΔL) + 1`` (printed ``Ent(L / (ΔL + 1))``) and its orientation analogue
    ``Ent(φ / Δφ) + 1`` with φ the rotation angle between the two orientations, so neither the position
    step nor the rotation step exceeds its maximum. Waypoint i sits at u = i / N: position by Eq. 3,
    orientation by slerp at the same u, so both arrive together. A pure re-orientation (L = 0, φ > 0)
    is a valid LIN stepped by ``max_angle_step`` only.

    Parameters
    ----------
    base_M_start, base_M_goal : (4, 4) arrays
        Start and goal poses of the TCP in the base frame.
    max_step : float, optional
        Maximum distance between consecutive waypoints ΔL, m.
    velocity, period : float, optional
        TCP velocity v in m/s and interpolation period Δt in s; ΔL = v·Δt.
    max_angle_step : float, optional
        Maximum rotation between consecutive waypoints, rad (default 1°).

    Returns
    -------
    CartesianPath
        ``kind = "LIN"``, N + 1 waypoints, both end poses exact.

    Raises
    ------
    InvalidStep
        A step, velocity or period <= 0, NaN or inf, or no step given.
    CoincidentPoints
        Start and goal have the same position (L < COINCIDENT_TOLERANCE) and orientation.
    InvalidInput
        A pose is not a finite proper rigid transform.
    """
    base_M_start = _check_pose("start pose", base_M_start)
    base_M_goal = _check_pose("goal pose", base_M_goal)
    max_angle_step = _check_positive("max_angle_step", max_angle_step, "rad")
    slerp = OrientationSlerp.between(base_M_start[:3, :3], base_M_goal[:3, :3])
    p0, pe = base_M_start[:3, 3], base_M_goal[:3, 3]
    length = float(np.linalg.norm(pe - p0))  # Eq. 1
    if length < COINCIDENT_TOLERANCE and slerp.angle < ROTATION_TOLERANCE:
        raise CoincidentPoints(
            f"LIN start and goal coincide: distance {length:.3g} m < {COINCIDENT_TOLERANCE:g} m and rotation "
            f"{slerp.angle:.3g} rad < {ROTATION_TOLERANCE:g} rad")
    if length < COINCIDENT_TOLERANCE:
        # pure re-orientation: no position step needed, keep the start point fixed.
        _check_positive("max_step", max_step, "m")
        curve = LineSegment(p0.copy(), p0.copy(), 0.0)
        n_segments = segment_count(slerp.angle, max_angle_step)
    else:
        step = _linear_step(max_step, velocity, period)
        curve = LineSegment(p0.copy(), pe.copy(), length)
        n_segments = max(segment_count(length, step), segment_count(slerp.angle, max_angle_step))
    path = _build("LIN", curve, slerp, n_segments)
    path.poses[-1] = base_M_goal
    path.poses[0] = base_M_start
    return path


def arc_waypoints(base_M_start, base_M_goal=None, max_step=None, *, interim=None, centre=None, axis=None,
                  angle=None, velocity=None, period=None, max_angle_step=DEFAULT_MAX_ANGLE_STEP):
    """Waypoints of a CIRC (paper Eq. 4-7, Eq. 6 corrected, see docs/paper.md, Eq. 7 evaluated directly).

    Modes (exactly one of ``interim`` / ``centre``):

    - interim: the arc from the start through ``interim`` to the goal (:func:`circle_through`);
    - centre with a goal: the shorter arc about ``centre`` (:func:`circle_about_centre`);
    - centre with ``axis`` and ``angle``: the start turns by ``angle`` about ``axis`` through the centre,
      up to a full circle (2π); ``base_M_goal`` is then optional and gives only the end orientation (its
      position must be the arc end).

    The central step is Δθ = ΔL / R with ΔL from ``max_step`` or v·Δt. The segment count is the larger of
    the corrected Eq. 6 ``N = Ent((θ1 + θ2) / Δθ) + 1`` (printed ``Ent((θ1 + θ2) / (Δθ + 1))``) and
    ``Ent(φ / Δφ) + 1`` for the orientation change φ; waypoint i is at the central angle i (θ1 + θ2) / N
    (direct Eq. 7, transformed to the base by T of Eq. 5) with the slerp orientation at the same fraction.
    The interim orientation is not used (as in Pilz CIRC): the orientation goes from start to goal.

    Parameters
    ----------
    base_M_start : (4, 4) array
    base_M_goal : (4, 4) array or None
    max_step : float, optional
        Maximum distance between consecutive waypoints along the arc, m.
    interim, centre, axis : (3,) arrays, optional
        Interim point (m), centre point (m), turning axis (unit-less, right-hand rule).
    angle : float, optional
        Swept angle in rad (angle mode), 0 < |angle| <= 2π.
    velocity, period : float, optional
        ΔL = v·Δt.
    max_angle_step : float, optional
        Maximum rotation of the orientation between waypoints, rad.

    Returns
    -------
    CartesianPath
        ``kind = "CIRC"``; ``curve`` is the :class:`CircularArc`.

    Raises
    ------
    CoincidentPoints, CollinearPoints, CentreNotEquidistant, AmbiguousCircle, InvalidStep, InvalidInput
    """
    base_M_start = _check_pose("start pose", base_M_start)
    if base_M_goal is not None:
        base_M_goal = _check_pose("goal pose", base_M_goal)
    step = _linear_step(max_step, velocity, period)
    max_angle_step = _check_positive("max_angle_step", max_angle_step, "rad")
    arc = _requested_arc(base_M_start, base_M_goal, interim, centre, axis, angle)
    base_R_goal = base_M_start[:3, :3] if base_M_goal is None else base_M_goal[:3, :3]
    slerp = OrientationSlerp.between(base_M_start[:3, :3], base_R_goal)
    n_segments = max(segment_count(arc.angle, step / arc.radius), segment_count(slerp.angle, max_angle_step))
    path = _build("CIRC", arc, slerp, n_segments)
    # Start pose exact; the end position is the arc end (= the goal to rounding in interim mode, and within
    # CENTRE_DISTANCE_TOLERANCE radially in centre mode), the end orientation exactly the goal's.
    path.poses[0] = base_M_start
    path.poses[-1, :3, :3] = base_R_goal
    if interim is not None:
        path.poses[-1, :3, 3] = base_M_goal[:3, 3]
    return path


def _requested_arc(base_M_start, base_M_goal, interim, centre, axis, angle):
    """The CircularArc of the mode :func:`arc_waypoints` was given (interim / centre + goal / centre + axis, angle).

    In angle mode a given goal pose must sit at the arc end, within CENTRE_DISTANCE_TOLERANCE (m).
    """
    if (interim is None) == (centre is None):
        raise InvalidInput("CIRC needs exactly one of an interim point or a centre point")
    p_start = base_M_start[:3, 3]
    if interim is not None:
        if axis is not None or angle is not None:
            raise InvalidInput("CIRC with an interim point takes no axis or angle")
        if base_M_goal is None:
            raise InvalidInput("CIRC with an interim point needs a goal pose")
        return circle_through(p_start, interim, base_M_goal[:3, 3])
    if angle is None and axis is None:
        if base_M_goal is None:
            raise InvalidInput("CIRC by centre needs a goal pose, or an axis and an angle")
        return circle_about_centre(p_start, centre, p_goal=base_M_goal[:3, 3])
    arc = circle_about_centre(p_start, centre, axis=axis, angle=angle)
    if base_M_goal is not None:
        end = arc.position_at(1.0)[0]
        miss = float(np.linalg.norm(base_M_goal[:3, 3] - end))
        if miss > CENTRE_DISTANCE_TOLERANCE:
            raise InvalidInput(
                f"CIRC goal position {base_M_goal[:3, 3].tolist()} is not the end {end.tolist()} of the arc "
                f"of angle {angle} rad: distance {miss:.3g} m > {CENTRE_DISTANCE_TOLERANCE:g} m")
    return arc
