"""Geometry of a motion sequence: the parts of LIN / CIRC paths kept outside the blend spheres and the
curves that join them inside (quintic Bézier, C2 in position).

A blend at the junction ``J`` (goal of one item, start of the next) of radius ``r`` leaves the first path
where it crosses the sphere ``|p - J| = r`` for the last time and joins the next where it crosses it for the
first time (:func:`cut_parameter`). Between the two crossings the TCP follows a quintic Bézier curve

.. math:: B(t) = \\sum_{k=0}^{5} \\binom{5}{k} (1 - t)^{5-k} t^k P_k, \\quad t \\in [0, 1]

whose end points, first and second derivatives equal those of the two paths (position, unit tangent T and
curvature vector κ with respect to arc length, scaled by the speed ``d`` of the parameter):
``P1 = P0 + d T_A / 5``, ``P2 = 2 P1 - P0 + d² κ_A / 20`` (and symmetrically at the end), so the
whole TCP curve is C2 (:class:`CartesianBlend`). For two lines the control points lie in the triangle
``A J B`` when ``d <= 2.5 r``, hence the curve inside the sphere (convex hull property); for arcs the
sphere is checked on samples and ``d`` shrunk until it holds.

The orientation inside the blend goes from the first path's orientation to the next one's by slerp on a
quintic smoothstep ``w(t) = 10t³ - 15t⁴ + 6t⁵`` between the two paths' own orientation laws (each
continued through the junction), so the angular rate is continuous too.

Every curve here is reparameterized by arc length (``u`` = fraction of the length) so that
``industrial_motion.planning.joint_path.joint_path`` can solve IK along it like along a LIN / CIRC.
Lengths in m, angles in rad, poses (4, 4) ``base_M_tcp``.
"""
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from industrial_motion.planning.cartesian import CartesianPath, CircularArc, segment_count
from industrial_motion.planning.joint_path import DEFAULT_POSITION_TOLERANCE

#: Samples of a Bézier curve for its arc-length table and sphere check.
CURVE_SAMPLES = 1025
#: Initial Bézier parameter speed d as a multiple of the blend radius (<= 2.5 keeps line blends in the sphere).
SPEED_FACTOR = 2.0
#: d is multiplied by this while a blend leaves its sphere, at most SHRINK_STEPS times.
SHRINK = 0.8
SHRINK_STEPS = 12
#: A blend is sampled with at least this many segments, however short: the cubic spline of the timing must
#: follow its turn, not cut it (3 samples of a 10 mm PTP-LIN blend put the next LIN 0.19 mm off, measured).
BLEND_SEGMENTS = 32
#: m: the sphere test accepts this round-off.
SPHERE_TOLERANCE = 1e-9
#: Every CURVE_SAMPLES_STRIDE-th sample of the arc-length table carries the blend's orientation and curvature
#: for its sampling (the orientation law is smooth: its angle on 129 samples is within 1.1e-4 relative of the
#: angle on all 1025, measured on 294 random blends; it sets only the sample count).
CURVE_SAMPLES_STRIDE = 8
#: Fraction of the chord tolerance that a segment's sagitta κ Δs² / 8 may take; the rest is left to the
#: joint-space interpolation between the IK solutions (joint_path checks the midpoints of both).
SAGITTA_FRACTION = 0.5
#: The sagitta may ask for at most this many times the samples per metre of the uniform sampling (``max_step``,
#: at least BLEND_SEGMENTS): at a near-cusp it asked for a 0.02 mm step between two of 2 mm, and the path spline
#: through so uneven knots slowed the blend to rest (a random program). Beyond it the joint path's refinement
#: inserts where it must; 4 measured best against 2 and no cap (157 random programs: 403.7 s in all against
#: 404.3 s and 403.8 s, and no blend below 1 % of its programmed speed).
MAX_DENSITY_RATIO = 4.0

def bezier5(control, t, order=0):
    """Quintic Bézier (or its derivative of ``order`` 0..2) at ``t`` (M,) for control points (6, d) -> (M, d)."""
    pts = _derivative_control(control, order)
    return _bernstein(np.atleast_1d(np.asarray(t, dtype=float)), pts.shape[0] - 1) @ pts


def _derivative_control(control, order):
    """Control points (6 - order, d) of the ``order``-th derivative of a quintic Bézier with ``control`` (6, d)."""
    pts = np.asarray(control, dtype=float)
    for degree in range(5, 5 - order, -1):
        pts = degree * np.diff(pts, axis=0)
    return pts


def _bernstein(t, degree):
    """Bernstein basis (M, degree + 1) at ``t`` (M,)."""
    t = t[:, None]
    k = np.arange(degree + 1)
    binom = np.array([math.comb(degree, i) for i in k], dtype=float)
    return binom[None] * t ** k[None] * (1.0 - t) ** (degree - k)[None]


#: The arc-length table's Bézier parameters and their Bernstein bases of degree 5, 4, 3 (position, first and
#: second derivative), computed once.
TABLE_T = np.linspace(0.0, 1.0, CURVE_SAMPLES)
_TABLE_BASIS = {degree: _bernstein(TABLE_T, degree) for degree in (3, 4, 5)}
for _shared in (TABLE_T, *_TABLE_BASIS.values()):
    _shared.setflags(write=False)


def _bezier5_on_table(control, order=0, rows=slice(None)):
    """:func:`bezier5` at ``TABLE_T[rows]``, on the precomputed bases."""
    pts = _derivative_control(control, order)
    return _TABLE_BASIS[5 - order][rows] @ pts


def densify_polyline(Q, step):
    """Points (M, n) along the polyline Q (K, n) with steps of at most ``step`` in every coordinate, and the
    segment index of each point."""
    rows, seg = [Q[:1]], [np.zeros(1, dtype=int)]
    for k in range(len(Q) - 1):
        n = max(1, int(np.ceil(np.max(np.abs(Q[k + 1] - Q[k])) / step)))
        f = np.arange(1, n + 1)[:, None] / n
        rows.append(Q[k] + f * (Q[k + 1] - Q[k]))
        seg.append(np.full(n, k))
    return np.vstack(rows), np.concatenate(seg)


def smoothstep5(t):
    """``10t³ - 15t⁴ + 6t⁵``: 0 -> 1 with zero first and second derivatives at both ends."""
    t = np.asarray(t, dtype=float)
    return t ** 3 * (10.0 - 15.0 * t + 6.0 * t * t)


def curve_frame(path, u):
    """Position (3,), unit tangent (3,) and curvature vector (3,) (1/m) of a LIN / CIRC path at ``u``."""
    curve = path.curve
    p = curve.position_at(u)[0]
    if isinstance(curve, CircularArc):
        phi = u * curve.angle
        frame = curve.base_T_arc[:3, :3]
        tangent = frame @ np.array([-np.sin(phi), 0.0, np.cos(phi)])
        return p, tangent, -(p - curve.centre) / curve.radius ** 2
    return p, (curve.goal - curve.start) / curve.length, np.zeros(3)


def cut_parameter(path, radius, at_end):
    """Path parameter where a LIN / CIRC crosses the sphere of ``radius`` about its end (or start).

    Returns None when the path does not leave the sphere before its other end (radius too large: at least
    :func:`sphere_reach`).
    """
    if radius >= sphere_reach(path):
        return None
    curve = path.curve
    fraction = (2.0 * np.arcsin(radius / (2.0 * curve.radius)) / curve.angle if isinstance(curve, CircularArc)
                else radius / curve.length)
    if fraction >= 1.0:  # round-off just below the reach
        return None
    return 1.0 - fraction if at_end else fraction


def sphere_reach(path):
    """Farthest distance (m) of a LIN / CIRC path from its end, which is its farthest from its start too: a
    blend sphere about either end must be smaller for the path to leave it."""
    curve = path.curve
    if isinstance(curve, CircularArc):
        return float(2.0 * curve.radius * np.sin(min(curve.angle, np.pi) / 2.0))
    return float(curve.length)


def _sampled(piece, max_step, max_angle_step, minimum=1):
    """Fill ``u`` and ``poses`` of a piece: uniform in u with steps of at most max_step / max_angle_step and at
    least ``minimum`` segments."""
    n = max(segment_count(piece.length, max_step), segment_count(piece.rotation, max_angle_step), minimum)
    u = np.linspace(0.0, 1.0, n + 1)
    object.__setattr__(piece, "u", u)
    object.__setattr__(piece, "poses", piece.pose_at(u))
    return piece


@dataclass(frozen=True)
class PathPiece:
    """The part ``[u0, u1]`` of a LIN / CIRC path, reparameterized to ``u`` in [0, 1] (for ``joint_path``).

    Attributes
    ----------
    path : CartesianPath
    u0, u1 : float — parameters of the piece on ``path``
    u : (K,) array, poses : (K, 4, 4) — waypoints of the piece
    """

    path: CartesianPath
    u0: float
    u1: float
    u: np.ndarray = field(default=None, repr=False)
    poses: np.ndarray = field(default=None, repr=False)

    @classmethod
    def of(cls, path, u0, u1, max_step, max_angle_step, chord_tolerance=DEFAULT_POSITION_TOLERANCE):
        """The piece sampled with steps of at most ``max_step`` (m) and ``max_angle_step`` (rad); on a CIRC of
        radius R also at most ``sqrt(8 SAGITTA_FRACTION chord_tolerance R)``, the chord whose sagitta is that
        fraction of ``chord_tolerance`` (m; default the TCP tolerance joint_path solves the pieces to)."""
        curve = path.curve
        if isinstance(curve, CircularArc):
            max_step = min(max_step, math.sqrt(8.0 * SAGITTA_FRACTION * chord_tolerance * curve.radius))
        return _sampled(cls(path, float(u0), float(u1)), max_step, max_angle_step)

    @property
    def kind(self):
        return self.path.kind

    @property
    def length(self):
        return (self.u1 - self.u0) * self.path.length

    @property
    def rotation(self):
        return (self.u1 - self.u0) * self.path.rotation

    def pose_at(self, u):
        return self.path.pose_at(self.u0 + np.atleast_1d(np.asarray(u, dtype=float)) * (self.u1 - self.u0))

    def distance(self, points):
        """Distance (M,) in m of points (M, 3) from the programmed curve (the whole line / circle)."""
        return self.path.curve.distance(points)


@dataclass(frozen=True)
class CartesianBlend:
    """The quintic Bézier blend between two LIN / CIRC paths (module docstring).

    Attributes
    ----------
    first, second : CartesianPath — the paths before and after the junction
    u_exit, u_entry : float — where the blend leaves ``first`` and joins ``second``
    junction : (3,) array, m — the programmed corner (goal of ``first``)
    radius : float, m
    control : (6, 3) array, m — Bézier control points
    speed : float, m — the parameter speed d (|B'| at both ends)
    """

    first: CartesianPath
    second: CartesianPath
    u_exit: float
    u_entry: float
    junction: np.ndarray
    radius: float
    control: np.ndarray
    speed: float
    length: float = 0.0
    rotation: float = 0.0
    _table: tuple = field(default=None, repr=False)
    u: np.ndarray = field(default=None, repr=False)
    poses: np.ndarray = field(default=None, repr=False)

    kind = "BLEND"

    @classmethod
    def between(cls, first, second, u_exit, u_entry, radius, max_step, max_angle_step,
                chord_tolerance=DEFAULT_POSITION_TOLERANCE):
        """The blend leaving ``first`` at ``u_exit`` and joining ``second`` at ``u_entry``, inside the sphere,
        sampled for IK with segments of at most ``max_step`` (m), ``max_angle_step`` (rad) and a sagitta within
        SAGITTA_FRACTION of ``chord_tolerance`` (m; default the TCP tolerance joint_path solves the pieces to).

        Returns None if no parameter speed keeps the curve inside the sphere of ``radius``.
        """
        pa, ta, ka = curve_frame(first, u_exit)
        pb, tb, kb = curve_frame(second, u_entry)
        junction = first.curve.position_at(1.0)[0]
        d = SPEED_FACTOR * radius
        for _ in range(SHRINK_STEPS):
            p1, p4 = pa + d * ta / 5.0, pb - d * tb / 5.0
            control = np.stack([pa, p1, 2.0 * p1 - pa + d * d * ka / 20.0,
                                2.0 * p4 - pb + d * d * kb / 20.0, p4, pb])
            points = _bezier5_on_table(control)
            if np.max(np.linalg.norm(points - junction, axis=1)) <= radius + SPHERE_TOLERANCE:
                break
            d *= SHRINK
        else:
            return None
        t = TABLE_T
        speed = np.linalg.norm(_bezier5_on_table(control, 1), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(t))])
        blend = cls(first, second, float(u_exit), float(u_entry), junction, float(radius), control, float(d),
                    float(arc[-1]), 0.0, (t, arc))
        coarse = slice(None, None, CURVE_SAMPLES_STRIDE)
        rot = blend._orientation(t[coarse])
        turn = Rotation.from_matrix(np.swapaxes(rot[:-1], 1, 2) @ rot[1:]).magnitude()
        object.__setattr__(blend, "rotation", float(np.sum(turn)))
        return blend._sample_adaptively(coarse, arc[coarse], turn, max_step, max_angle_step, chord_tolerance)

    def _sample_adaptively(self, rows, arc, turn, max_step, max_angle_step, chord_tolerance):
        """The blend with ``u`` and ``poses`` set: at least BLEND_SEGMENTS segments, each within ``max_step``
        (m) of arc, ``max_angle_step`` (rad) of turn and a sagitta ``κ Δs² / 8`` of SAGITTA_FRACTION ×
        ``chord_tolerance`` (m; the curvature κ peaks mid-blend, so the segments are shorter there), the last
        bound only down to 1 / MAX_DENSITY_RATIO of the uniform step.

        The count of steps per metre each bound needs (the uniform ``max(1 / max_step, BLEND_SEGMENTS / length)``,
        (dθ/ds) / max_angle_step, and sqrt(κ / (8 SAGITTA_FRACTION chord_tolerance)) up to MAX_DENSITY_RATIO times
        the uniform one) is integrated along the arc-length table (its ``rows``,
        ``arc`` there, ``turn`` between them) and the samples equidistribute the largest of them: the IK
        midpoints then rarely need the joint path's refinement (12 insertions per blend on average before)."""
        first, second = _bezier5_on_table(self.control, 1, rows), _bezier5_on_table(self.control, 2, rows)
        speed = np.linalg.norm(first, axis=1)
        curvature = np.linalg.norm(np.cross(first, second), axis=1) / speed ** 3
        ds = np.diff(arc)
        floor = max(1.0 / max_step, BLEND_SEGMENTS / self.length)
        density = np.maximum.reduce([
            np.full(ds.shape, floor),
            turn / np.maximum(ds, 1e-300) / max_angle_step,
            np.minimum(np.sqrt(np.maximum(curvature[:-1], curvature[1:]) / (8.0 * SAGITTA_FRACTION * chord_tolerance)),
                       MAX_DENSITY_RATIO * floor)])
        steps = np.concatenate([[0.0], np.cumsum(density * ds)])
        n = max(int(np.ceil(steps[-1])), BLEND_SEGMENTS)
        u = np.interp(np.linspace(0.0, steps[-1], n + 1), steps, arc) / self.length
        u[0], u[-1] = 0.0, 1.0
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "poses", self.pose_at(u))
        return self

    def _orientation(self, t):
        """Orientations (M, 3, 3) at Bézier parameters t: slerp by smoothstep between the two paths' laws."""
        rate_a = self.speed / self.first.length
        rate_b = self.speed / self.second.length
        ra = self.first.orientation.at(self.u_exit + t * rate_a)
        rb = self.second.orientation.at(self.u_entry - (1.0 - t) * rate_b)
        rel = Rotation.from_matrix(np.swapaxes(ra, 1, 2) @ rb).as_rotvec()
        return ra @ Rotation.from_rotvec(smoothstep5(t)[:, None] * rel).as_matrix()

    def parameter(self, u):
        """Bézier parameter t of the arc-length fractions ``u`` (M,)."""
        t, arc = self._table
        return np.interp(np.atleast_1d(np.asarray(u, dtype=float)) * self.length, arc, t)

    def pose_at(self, u):
        t = self.parameter(u)
        poses = np.zeros((t.size, 4, 4))
        poses[:, :3, :3] = self._orientation(t)
        poses[:, :3, 3] = bezier5(self.control, t)
        poses[:, 3, 3] = 1.0
        return poses


@dataclass(frozen=True)
class JointBlend:
    """A quintic Bézier in joint space between a PTP and its neighbour (zero second derivative at the ends).

    Attributes
    ----------
    control : (6, n) array, rad
    positions : (K, n) array, rad — samples, joint step <= the requested step
    """

    control: np.ndarray
    positions: np.ndarray

    @classmethod
    def between(cls, q_a, tangent_a, q_b, tangent_b, speed, max_joint_step):
        """From ``q_a`` leaving along unit ``tangent_a`` to ``q_b`` arriving along unit ``tangent_b``."""
        p1, p4 = q_a + speed * tangent_a / 5.0, q_b - speed * tangent_b / 5.0
        control = np.stack([q_a, p1, q_a + 2.0 * speed * tangent_a / 5.0,
                            q_b - 2.0 * speed * tangent_b / 5.0, p4, q_b])
        polygon = float(np.sum(np.linalg.norm(np.diff(control, axis=0), axis=1)))
        t = np.linspace(0.0, 1.0, max(segment_count(polygon, max_joint_step), BLEND_SEGMENTS) + 1)
        return cls(control, bezier5(control, t))
