"""Motion sequences: PTP / LIN / CIRC items that flow through their junctions (Pilz motion sequences).

A sequence is a list of :class:`SequenceItem`: a :class:`~industrial_motion.planning.generators.MotionRequest`
plus ``blend_radius`` (m). Radius 0 stops at the item's goal; a radius r > 0 lets the TCP leave the item's path
where it enters the sphere of radius r about the goal and join the next item's path where it leaves that
sphere, along a C2 curve (:mod:`industrial_motion.planning.blend`): a quintic Bézier in Cartesian space between
two LIN / CIRC, in joint space when a PTP is on either side. Pilz's rules hold: the last radius is 0, radii are
>= 0, two radii on one item must not overlap (:class:`OverlappingBlendRadii` names both items) and a radius
larger than either neighbouring path allows is :class:`BlendRadiusTooLarge` naming the item.

Planning (:class:`SequencePlanner`) goes item by item along the motion: the part of each item outside the
blend spheres, then the blend, each solved by IK on the branch of the configuration where it starts
(``joint_path``: one branch, 0.01 mm path tolerance, joint limits, singularities, collisions). The pieces
between two stops form one joint path, timed once (``timing.parameterize.time_parameterize``) under the joint limits and
a TCP speed limit per piece (:class:`PieceSpeedConstraint`), so a blend is slowed only by its curvature and the
limits. :mod:`industrial_motion.planning.sequence_check` measures the guarantees on the 1 kHz result.

Every error raised for an item carries ``item`` (its index) and a message starting ``items[k] (LIN): ...``;
codes are those of single motions (errors.py) and, for the sequence rules, INVALID_MOTION_PLAN as Pilz's.
"""
import dataclasses
import time
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np

from industrial_motion.errors import InvalidInput, JointLimitViolation, MotionError, MoveItErrorCode, PathInvalid
from industrial_motion.model import rotations
from industrial_motion.model.kinematics import fk, fk_batch, solve_ik
from industrial_motion.planning.blend import (CartesianBlend, JointBlend, PathPiece, bezier5, curve_frame, cut_parameter,
                                              densify_polyline, sphere_reach)
from industrial_motion.planning.generators import (DEFAULT_SCALING, MotionRequest, MotionType, PlannerConfig,
                                                    make_generators)
from industrial_motion.planning.joint_path import BranchChange, PathInCollision, joint_path
from industrial_motion.planning.plan_summary import sequence_warnings
from industrial_motion.planning.sequence_check import PieceSpeedConstraint, SequenceGuarantees, measure, require, speed_bound
from industrial_motion.model.kinematics.jacobian import jacobian_batch
from industrial_motion.timing.parameterize import time_parameterize
from industrial_motion.timing.trajectory import JointTrajectory, TrajectorySamples

#: Joint step of the PTP polyline search for its sphere crossings, rad.
CROSSING_STEP = 0.005
#: Bisection steps locating a PTP crossing of a sphere (interval CROSSING_STEP / 2**40).
CROSSING_BISECTIONS = 40
#: Parameter speed of a joint-space blend as a multiple of |q_B - q_A|, shrunk by SHRINK while outside the sphere.
JOINT_BLEND_SPEED = 1.0
SHRINK = 0.8
SHRINK_STEPS = 12
#: A joint-space blend's TCP is checked against its sphere on this many times its samples.
JOINT_BLEND_CHECK_FACTOR = 8
#: Joint distance (rad) between a joint-space blend's ends below which the next item turns back on the previous one.
REVERSAL_GAP = 1e-9
#: A PTP vertex nearer a blend's entry / exit than this fraction of its other segment is left out (collision-checked):
#: so short a knot interval made the path spline's third derivative peak 140x its neighbours' (a random program).
MIN_PTP_SEGMENT_FRACTION = 0.05


class SequenceError(InvalidInput):
    """A sequence breaks a rule of blending (Pilz's sequence exceptions map to INVALID_MOTION_PLAN)."""

    code = MoveItErrorCode.INVALID_MOTION_PLAN


class EmptySequence(SequenceError):
    """The sequence has no item."""


class NegativeBlendRadius(SequenceError):
    """A blend_radius is < 0 or not finite."""


class LastBlendRadiusNotZero(SequenceError):
    """The last item's blend_radius is not 0 (the sequence must stop at its end)."""


class BlendRadiusTooLarge(SequenceError):
    """The path before or after a junction does not leave the blend sphere."""


class OverlappingBlendRadii(SequenceError):
    """The spheres at both ends of one item overlap on its path (Pilz's OverlappingBlendRadiiException)."""


class BlendFailed(PathInvalid):
    """No blend curve joins the two paths inside the sphere."""


class BlendJointLimit(JointLimitViolation):
    """A joint-space blend curve leaves the joint position limits."""


@dataclass(frozen=True)
class SequenceItem:
    """One motion of a sequence (moveit_msgs/MotionSequenceItem: req + blend_radius).

    Attributes
    ----------
    request : MotionRequest — ``start_position`` is used for the first item only (the others start at the
        previous goal, as Pilz requires their start state empty)
    blend_radius : float, m — 0 stops at the goal
    """

    request: MotionRequest
    blend_radius: float = 0.0


@dataclass
class Piece:
    """A part of the sequence's joint path: an item outside its blend spheres, or a blend.

    Attributes
    ----------
    label : str — "items[2] (LIN)" or "blend items[1] (LIN)-items[2] (CIRC)"
    item : int — index of the item (of the first item of a blend)
    blend : bool
    positions : (K, n) rad; poses : (K, 4, 4) — ideal (Cartesian) or FK (joint-space) TCP poses
    speed_limit : float, m/s — TCP speed limit of the timing (inf for a PTP and a joint-space blend: joint
        limits only, as a PTP; the LIN / CIRC after it still starts at most at its speed)
    distance : callable or None — distance (M,) m of TCP points (M, 3) from the programmed path (LIN / CIRC)
    junction : (3,) m and radius : m — of a blend
    programmed_speed : float, m/s — of a blend, the smaller commanded speed of its LIN / CIRC neighbours
    branch : int or None — analytic IK branch of a Cartesian piece
    speed_bound : float, m/s — of a blend, when the planner measures it: the smallest TCP speed over the blend's
        waypoints of the maximum velocity curve of its timing (curvature, joint and Cartesian limits, commanded
        speed), the most any timing could keep through it (NaN when not measured)
    """

    label: str
    item: int
    blend: bool
    positions: np.ndarray
    poses: np.ndarray
    speed_limit: float
    distance: Optional[object] = None
    junction: Optional[np.ndarray] = None
    radius: float = 0.0
    branch: Optional[int] = None
    speed_bound: float = float("nan")
    programmed_speed: float = float("nan")


def item_label(k, request):
    """``items[k] (LIN)``: how messages name an item."""
    return f"items[{k}] ({MotionType(request.motion_type).name})"


def named(error, label, item):
    """``error`` with its message prefixed by ``label`` and ``item`` attached (same type, same code)."""
    error.args = (f"{label}: {error}",) + tuple(error.args[1:])
    error.item = item
    return error


def check_radii(items):
    """The rules that need no geometry: at least one item, radii finite and >= 0, the last one 0."""
    if not items:
        raise EmptySequence("the sequence has no item")
    for k, item in enumerate(items):
        r = float(item.blend_radius)
        if not np.isfinite(r) or r < 0.0:
            raise named(NegativeBlendRadius(f"blend_radius = {r} m must be finite and >= 0"),
                        item_label(k, item.request), k)
    last = len(items) - 1
    if float(items[last].blend_radius) != 0.0:
        raise named(LastBlendRadiusNotZero(f"blend_radius = {items[last].blend_radius} m must be 0 on the last item "
                                           f"(the sequence stops at its end)"), item_label(last, items[last].request),
                    last)


@dataclass
class _Item:
    """An item during planning: its request (start filled in), geometry and cuts."""

    index: int
    label: str
    request: MotionRequest
    radius: float
    speed: float                       # m/s TCP speed limit (inf for PTP)
    path: Optional[object] = None      # CartesianPath (LIN / CIRC)
    waypoints: Optional[np.ndarray] = None  # (K, n) PTP polyline
    entry: Optional[object] = None     # u (Cartesian) or (q, segment, tangent) (PTP) where the motion joins
    exit: Optional[object] = None      # where the motion leaves
    goal_pose: Optional[np.ndarray] = None  # (4, 4) PTP goal pose

    @property
    def cartesian(self):
        return self.path is not None

    @property
    def goal_point(self):
        return (self.path.curve.position_at(1.0)[0] if self.cartesian
                else self.goal_pose[:3, 3])


class SequenceGeometry:
    """Builds the pieces of a sequence in motion order (module docstring). One instance per plan."""

    def __init__(self, model, scene, config: PlannerConfig, generators):
        self.model, self.scene, self.config, self.generators = model, scene, config, generators

    # ------------------------------------------------------------------ items
    def prepare(self, k, item, q_start):
        """Validate item k from ``q_start`` and compute its path (Cartesian) or OMPL polyline (PTP)."""
        request = dataclasses.replace(item.request, start_position=np.asarray(q_start, dtype=float))
        label = item_label(k, request)
        generator = self.generators[MotionType(request.motion_type)]
        try:
            info = generator.prepare(request)
            if request.motion_type == MotionType.PTP:
                waypoints = generator.joint_waypoints(request, info)
                if len(waypoints) < 2:
                    raise InvalidInput("the PTP goal is the start configuration (nothing to move)")
                return _Item(k, label, request, float(item.blend_radius), np.inf, waypoints=waypoints,
                             goal_pose=fk(self.model, waypoints[-1]))
            speed = min(float(request.tcp_speed) or self.config.default_tcp_speed,  # capped: plan_summary
                        self.model.cartesian_limits.max_trans_vel)
            path = generator.cartesian_path(request, info)
            return _Item(k, label, request, float(item.blend_radius), speed, path=path)
        except MotionError as err:
            raise named(err, label, k) from None

    def cut(self, item, radius, at_end, owner=None):
        """Where ``item`` crosses the sphere of ``radius`` about its goal (``at_end``) or start; None if r = 0.
        ``owner``: the label of the item whose blend_radius it is, when not ``item``'s own."""
        if radius == 0.0:
            return None
        if item.cartesian:
            u, reach = cut_parameter(item.path, radius, at_end), sphere_reach(item.path)
        else:
            u, reach = self._ptp_cut(item.waypoints, radius, at_end)
        if u is None:
            where = "goal" if at_end else "start"
            raise named(BlendRadiusTooLarge(
                f"blend radius {radius} m{'' if owner is None else ' of ' + owner}: the path does not leave the "
                f"sphere of {radius} m about its {where}, it "
                f"reaches {reach:.4g} m from it at most (make the radius smaller than that)"), item.label, item.index)
        return u

    def _ptp_cut(self, Q, radius, at_end):
        """((q, segment, tangent) where the PTP TCP crosses the sphere about its end (start), or None; the
        farthest TCP distance from that end, m)."""
        Q = Q[::-1] if at_end else Q
        centre = fk(self.model, Q[0])[:3, 3]
        dense, seg = densify_polyline(Q, CROSSING_STEP)
        dist = np.linalg.norm(fk_batch(self.model, dense)[:, :3, 3] - centre, axis=1)
        outside = np.flatnonzero(dist >= radius)
        if outside.size == 0:
            return None, float(dist.max())
        i = int(outside[0])
        lo, hi = dense[i - 1], dense[i]  # inside .. outside
        for _ in range(CROSSING_BISECTIONS):
            mid = 0.5 * (lo + hi)
            if np.linalg.norm(fk(self.model, mid)[:3, 3] - centre) >= radius:
                hi = mid
            else:
                lo = mid
        segment = int(seg[i - 1])
        tangent = Q[segment + 1] - Q[segment]
        tangent = tangent / np.linalg.norm(tangent)
        if at_end:  # back to motion order: segment index of the original polyline, tangent along the motion
            return (hi, len(Q) - 2 - segment, -tangent), float(dist.max())
        return (hi, segment, tangent), float(dist.max())

    # ------------------------------------------------------------------ pieces
    def cartesian_piece(self, item, u0, u1, q_start, label=None):
        """The part [u0, u1] of a LIN / CIRC solved by IK from ``q_start``."""
        piece = PathPiece.of(item.path, u0, u1, self.config.max_step, self.config.max_angle_step)
        label = label or item.label
        try:
            jp = joint_path(self.model, piece, q_start, self.scene)
        except MotionError as err:
            raise named(err, label, item.index) from None
        return Piece(label, item.index, False, jp.positions, jp.poses, item.speed, piece.distance,
                     branch=jp.branch)

    def joint_tangent(self, item, u, q):
        """Unit joint-space direction (n,) of a LIN / CIRC at ``u`` (configuration ``q``): J(q)⁻¹ [dp/du; ω/du]."""
        path = item.path
        _, tangent, _ = curve_frame(path, u)
        rotation = path.orientation.at(u)[0] @ path.orientation.rotvec
        twist = np.concatenate([tangent * path.length, rotation])
        return _unit(np.linalg.solve(jacobian_batch(self.model, q[None])[0], twist))

    def junction_configuration(self, item, q_near):
        """IK of a LIN / CIRC goal nearest to ``q_near`` (a configuration on the path near its end): the start
        of the next item's programmed path, which a blend leaves before reaching."""
        try:
            return solve_ik(self.model, item.path.pose_at(1.0)[0], q_near)
        except MotionError as err:
            raise named(err, item.label, item.index) from None

    def ptp_piece(self, item):
        """The PTP polyline between its entry and exit crossings."""
        Q = item.waypoints
        first, last = 0, len(Q) - 1
        rows = []
        if item.entry is not None:
            q_in, seg_in, _ = item.entry
            rows.append(q_in)
            first = seg_in + 1
        if item.exit is not None:
            q_out, seg_out, _ = item.exit
            if item.entry is not None and (seg_out < seg_in or (seg_out == seg_in and np.dot(
                    q_out - item.entry[0], Q[seg_out + 1] - Q[seg_out]) <= 0.0)):
                return None
            middle = Q[first:seg_out + 1]
            rows.extend(middle)
            rows.append(q_out)
        else:
            rows.extend(Q[first:last + 1])
        positions = self._without_short_ends(_distinct(np.array(rows)), item.entry is not None, item.exit is not None)
        return Piece(item.label, item.index, False, positions, fk_batch(self.model, positions), np.inf)

    def _without_short_ends(self, Q, entry, exit_):
        """Q without the vertex next to the entry (exit) point where that first (last) segment is shorter than
        MIN_PTP_SEGMENT_FRACTION of the next (previous) one, unless the shortened polyline collides."""
        keep = np.ones(len(Q), dtype=bool)
        step = np.linalg.norm(np.diff(Q, axis=0), axis=1)
        if entry and len(Q) > 2 and step[0] < MIN_PTP_SEGMENT_FRACTION * step[1]:
            keep[1] = False
        if exit_ and len(Q) > 2 and step[-1] < MIN_PTP_SEGMENT_FRACTION * step[-2]:
            keep[-2] = False
        if keep.all() or (self.scene is not None and self.scene.path_collision(Q[keep]) is not None):
            return Q
        return Q[keep]

    def cartesian_blend(self, a, b, q_start):
        """The Bézier blend from item ``a`` (exit) to item ``b`` (entry), solved by IK from ``q_start``."""
        label = f"blend {a.label}-{b.label}"
        if np.linalg.norm(a.path.curve.position_at(a.exit)[0] - b.path.curve.position_at(b.entry)[0]) <= 1e-9:  # m
            raise named(BlendFailed(f"{b.label} turns back along {a.label}: both cross the sphere at one point, and a "
                                    f"blend cannot reverse without stopping (give {a.label} blend_radius 0)"),
                        label, a.index)
        blend = CartesianBlend.between(a.path, b.path, a.exit, b.entry, a.radius, self.config.max_step,
                                       self.config.max_angle_step)
        if blend is None:
            raise named(BlendFailed(f"no quintic blend of radius {a.radius} m stays inside its sphere"), label,
                        a.index)
        try:
            jp = joint_path(self.model, blend, q_start, self.scene)
        except MotionError as err:
            raise named(err, label, a.index) from None
        return Piece(label, a.index, True, jp.positions, jp.poses, min(a.speed, b.speed),
                     junction=blend.junction, radius=a.radius, branch=jp.branch, programmed_speed=min(a.speed, b.speed))

    def joint_blend(self, a, b, q_a, tangent_a, q_b, tangent_b):
        """The joint-space blend between ``q_a`` (leaving item a) and ``q_b`` (joining item b)."""
        label = f"blend {a.label}-{b.label}"
        junction = a.goal_point
        gap = float(np.linalg.norm(q_b - q_a))
        speed = JOINT_BLEND_SPEED * gap
        if gap <= REVERSAL_GAP:  # b retraces a: the blend would be one point, the path a cusp
            raise named(BlendFailed(f"{b.label} turns back along the joint path of {a.label}: both cross the sphere "
                                    f"at the same joint position, and a joint-space blend cannot reverse without "
                                    f"stopping (give {a.label} blend_radius 0)"), label, a.index)
        for _ in range(SHRINK_STEPS):
            blend = JointBlend.between(q_a, tangent_a, q_b, tangent_b, speed, self.config.max_angle_step / 4.0)
            poses = fk_batch(self.model, blend.positions)
            # checked between the samples too: there the TCP bulged out by up to 18 µm of a 57 mm radius (measured)
            dense = bezier5(blend.control, np.linspace(0.0, 1.0, JOINT_BLEND_CHECK_FACTOR * len(blend.positions)))
            far = np.max(np.linalg.norm(fk_batch(self.model, dense)[:, :3, 3] - junction, axis=1))
            if far <= a.radius * (1.0 + 1e-9):
                break
            speed *= SHRINK
        else:
            raise named(BlendFailed(f"no joint-space blend of radius {a.radius} m keeps the TCP inside its sphere"),
                        label, a.index)
        self._check_joint_blend(blend.positions, label, a.index)
        return Piece(label, a.index, True, blend.positions, poses, np.inf, junction=junction, radius=a.radius,
                     programmed_speed=min(a.speed, b.speed))

    def _check_joint_blend(self, Q, label, index):
        model = self.model
        over = np.maximum(Q - model.upper, model.lower - Q)
        if np.any(over > 0.0):
            k, j = np.unravel_index(int(np.argmax(over)), over.shape)
            side, bound = ("upper", model.upper[j]) if Q[k, j] > model.upper[j] else ("lower", model.lower[j])
            raise named(BlendJointLimit(f"{model.joint_names[j]} reaches {Q[k, j]:.6f} rad on the joint-space "
                                        f"blend curve, beyond its {side} limit {bound:.6f} rad"), label, index)
        hit = self.scene.path_collision(Q) if self.scene is not None else None
        if hit is not None:
            raise named(PathInCollision(f"the joint-space blend curve collides at its segment {hit.segment}"),
                        label, index)


def _distinct(Q, tolerance=1e-9):
    """Q without rows equal to their predecessor (within ``tolerance`` rad)."""
    keep = np.concatenate([[True], np.linalg.norm(np.diff(Q, axis=0), axis=1) > tolerance])
    return Q[keep]


@dataclass(frozen=True)
class SequencePlan:
    """A timed motion sequence.

    Attributes
    ----------
    trajectory : JointTrajectory — samples every ``PlannerConfig.output_period`` s (stops included)
    tcp_poses : (M, 4, 4) array — TCP pose of each sample
    guarantees : SequenceGuarantees — measured on ``trajectory`` (sequence_check)
    pieces : tuple of Piece — the joint path in motion order
    piece_of_sample : (M,) int array — index in ``pieces`` of each trajectory sample
    stops : int — junctions with radius 0 (the trajectory comes to rest there)
    planning_time, duration : float, s
    warnings : tuple of str — a capped speed, a scaling shared by blended items (plan_summary.sequence_warnings)
    """

    trajectory: JointTrajectory
    tcp_poses: np.ndarray
    guarantees: SequenceGuarantees
    pieces: Tuple[Piece, ...]
    piece_of_sample: np.ndarray
    stops: int
    planning_time: float
    duration: float
    warnings: Tuple[str, ...] = ()

    @property
    def detail(self):
        g = self.guarantees
        return (f"{len(self.pieces)} pieces, {len(g.blends)} blends (max TCP distance / radius "
                f"{g.max_blend_ratio:.4f}), {self.stops} stops, max TCP deviation outside blends "
                f"{g.max_outside_deviation * 1e3:.4f} mm")


class SequencePlanner:
    """Plans :class:`SequenceItem` lists (module docstring).

    Parameters
    ----------
    model : RobotModel
    scene : CollisionScene
    config : PlannerConfig
    measure_speed_bounds : bool — also compute each blend's ``Piece.speed_bound`` (for the benchmark)
    """

    def __init__(self, model, scene, config: PlannerConfig = PlannerConfig(), measure_speed_bounds=False):
        self.model, self.scene, self.config = model, scene, config
        self.measure_speed_bounds = measure_speed_bounds
        self.generators = make_generators(model, scene, config)

    def plan(self, items: List[SequenceItem]) -> SequencePlan:
        """Plan, time and check a sequence.

        Raises
        ------
        MotionError
            Any subclass, its message naming the item (``items[k] (LIN): ...``) or the blend; ``item`` its index.
        """
        t_begin = time.perf_counter()
        check_radii(items)
        groups = self._pieces(items)
        parts = [self._time(items, group) for group in groups]
        samples, piece_index, pieces, scale = _concatenate(parts)
        tcp_poses, limits = fk_batch(self.model, samples.positions), self.model.limits
        guarantees = measure(self.model, samples, piece_index, pieces, limits.max_velocity,
                             limits.max_acceleration, scale, tcp_poses)
        require(guarantees)
        trajectory = JointTrajectory(self.model.joint_names, samples.t, samples.positions, samples.velocities,
                                     samples.accelerations)
        notes = sequence_warnings(self.model, [item_label(k, i.request) for k, i in enumerate(items)],
                                  [i.request for i in items], [sorted({p.item for p in g}) for g in groups],
                                  self.config.default_tcp_speed, DEFAULT_SCALING)
        return SequencePlan(trajectory, tcp_poses, guarantees, tuple(pieces), piece_index, len(groups) - 1,
                            time.perf_counter() - t_begin, float(samples.t[-1]), tuple(notes))

    def _pieces(self, items):
        """The pieces in motion order, split into groups at the stops (radius 0)."""
        geo = SequenceGeometry(self.model, self.scene, self.config, self.generators)
        q = q_junction = items[0].request.start_position
        groups, group, prev = [], [], None
        for k, item in enumerate(items):
            cur = geo.prepare(k, item, q_junction)
            q = cur.request.start_position if prev is None or prev.radius == 0.0 else q
            cur.entry = geo.cut(cur, prev.radius if prev is not None else 0.0, at_end=False,
                                owner=prev.label if prev is not None else None)
            cur.exit = geo.cut(cur, cur.radius, at_end=True)
            if prev is not None and prev.radius > 0.0:
                group.append(self._blend(geo, prev, cur, group[-1].positions, q_junction))
                _check_branch(group)
                q = group[-1].positions[-1]
            group.append(self._main_piece(geo, prev, cur, q))
            _check_branch(group)
            q = group[-1].positions[-1]
            if cur.radius == 0.0:
                groups.append(group)
                group, q_junction = [], q
            elif cur.cartesian:
                q_junction = geo.junction_configuration(cur, q)
            else:
                q_junction = cur.waypoints[-1]
            prev = cur
        return groups

    def _main_piece(self, geo, prev, cur, q):
        """The part of ``cur`` outside its blend spheres, from ``q``; OverlappingBlendRadii if there is none."""
        u0 = 0.0 if cur.entry is None else cur.entry
        u1 = 1.0 if cur.exit is None else cur.exit
        piece = (geo.ptp_piece(cur) if not cur.cartesian else
                 None if u0 >= u1 else geo.cartesian_piece(cur, u0, u1, q))
        if piece is None:
            at = (f": it leaves the start's sphere {u0 * cur.path.length:.4g} m along its {cur.path.length:.4g} m, "
                  f"after entering the goal's at {u1 * cur.path.length:.4g} m" if cur.cartesian else "")
            raise named(OverlappingBlendRadii(
                f"the blend spheres at both ends of {cur.label} overlap on its path (radius {prev.radius} m at its "
                f"start, the blend with {prev.label}, and {cur.radius} m at its goal){at}: make them smaller"),
                f"{prev.label} and {cur.label}", cur.index)
        return piece

    def _blend(self, geo, a, b, before, q_junction):
        """The blend from item ``a`` (its piece's waypoints ``before``) into item ``b`` (starts at ``q_junction``)."""
        if a.cartesian and b.cartesian:
            return geo.cartesian_blend(a, b, before[-1])
        if a.cartesian:
            q_a = before[-1]
            tangent_a = geo.joint_tangent(a, a.exit, q_a)
        else:
            q_a, _, tangent_a = a.exit
        if b.cartesian:
            q_b = geo.cartesian_piece(b, 0.0, b.entry, q_junction).positions[-1]
            tangent_b = geo.joint_tangent(b, b.entry, q_b)
        else:
            q_b, _, tangent_b = b.entry
        return geo.joint_blend(a, b, q_a, tangent_a, q_b, tangent_b)

    def _time(self, items, group):
        """Time one group (stop to stop) once: (samples, piece index per sample, pieces, (vs, acs))."""
        members = sorted({piece.item for piece in group} | {group[-1].item})
        vs = min(_scaling(items[k].request.velocity_scaling) for k in members)
        acs = min(_scaling(items[k].request.acceleration_scaling) for k in members)
        positions, poses, owner = _stack(group)
        length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1))])
        angle = np.concatenate([[0.0], np.cumsum(rotations.relative_angle(poses[:-1, :3, :3], poses[1:, :3, :3]))])
        speeds = np.array([group[p].speed_limit for p in owner[1:]])
        constraint = (None if np.all(np.isinf(speeds)) else
                      PieceSpeedConstraint(length, angle, speeds, self.model.cartesian_limits))
        timed = time_parameterize(positions, self.model, vs, acs, cartesian=constraint,
                                  jerk_limited=self.config.jerk_limited)
        if self.measure_speed_bounds:
            for p in {p for p, piece in enumerate(group) if piece.blend}:
                group[p].speed_bound = speed_bound(self.model, timed, timed.path.knots[owner == p])
        samples = timed.trajectory.samples_every(self.config.output_period)
        s = timed.trajectory.path_state(samples.t)[0]
        interval = np.clip(np.searchsorted(timed.path.knots, s, side="right") - 1, 0, len(owner) - 2)
        return samples, owner[interval + 1], group, (vs, acs)


def _check_branch(group):
    """BranchChange if the last piece of ``group`` is solved on another analytic IK branch than the LIN / CIRC
    pieces and blends before it (back to the last PTP or joint-space blend, which may change the branch)."""
    last = group[-1]
    if last.branch is None:
        return
    for piece in reversed(group[:-1]):
        if piece.branch is None:
            return
        if piece.branch != last.branch:
            raise named(BranchChange(f"solved on IK branch {last.branch}, {piece.label} on branch {piece.branch}: "
                                     f"a branch change is not allowed between LIN / CIRC and their blends"),
                        last.label, last.item)


def _unit(v):
    return v / np.linalg.norm(v)


def _scaling(value):
    """A request scaling, 0 = DEFAULT_SCALING (PlanMotion.srv); the generators validated it."""
    return float(value) or DEFAULT_SCALING


def _stack(group):
    """Joint waypoints (K, n), TCP poses (K, 4, 4) and the piece index of each waypoint of a group (a piece
    starting where the previous one ended drops its first row)."""
    positions, poses, owner = [group[0].positions[:1]], [group[0].poses[:1]], [np.zeros(1, dtype=int)]
    for p, piece in enumerate(group):
        first = int(np.linalg.norm(piece.positions[0] - positions[-1][-1]) <= 1e-9)
        positions.append(piece.positions[first:])
        poses.append(piece.poses[first:])
        owner.append(np.full(len(piece.positions) - first, p))
    return np.vstack(positions), np.concatenate(poses), np.concatenate(owner)


def _concatenate(parts):
    """One sample list from the timed groups, each starting when the previous stopped."""
    t, q, qd, qdd, jerk, index, pieces, scale = [], [], [], [], [], [], [], []
    offset = 0.0
    for samples, owner, group, scalings in parts:
        first = 0 if not t else 1  # the stop is the last sample of the previous group
        t.append(samples.t[first:] - samples.t[0] + offset)
        for out, values in ((q, samples.positions), (qd, samples.velocities), (qdd, samples.accelerations),
                            (jerk, samples.jerks)):
            out.append(values[first:])
        index.append(owner[first:] + len(pieces))
        scale.append(np.tile(scalings, (len(samples.t) - first, 1)))
        pieces.extend(group)
        offset = t[-1][-1]
    samples = TrajectorySamples(np.concatenate(t), np.vstack(q), np.vstack(qd), np.vstack(qdd), np.vstack(jerk))
    return samples, np.concatenate(index), pieces, np.vstack(scale)
