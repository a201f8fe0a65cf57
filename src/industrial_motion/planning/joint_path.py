"""Joint path from a Cartesian LIN / CIRC path: IK along the path with branch continuity, and the checks
that make the joint path follow the Cartesian one exactly (paper §III.C, corrected, see docs/paper.md: every
Cartesian waypoint is solved by IK, as MoveIt's Cartesian path does).

For a :class:`~industrial_motion.planning.cartesian.CartesianPath` and a start configuration, :func:`joint_path`

1. solves IK at every waypoint, seeded by the previous solution: with the analytic solver, every waypoint is
   solved on the analytic branch of the start configuration (one branch for the whole path; a waypoint
   reachable only on another branch fails the path with its index, :class:`BranchChange`); otherwise KDL,
   seeded by the previous waypoint; joint values are unwrapped (2π) continuously from the start;
2. checks joint limits at every waypoint (:class:`PathJointLimit`);
3. checks singularities: a waypoint whose Yoshikawa manipulability falls below ``min_manipulability`` fails
   with its index and the nearest singular pattern (wrist, elbow, shoulder) (:class:`SingularPath`);
4. checks joint jumps: between waypoints i and i+1 the joint step cannot exceed what the Cartesian step
   allows to first order, ``|Δq_j| <= JUMP_BOUND_FACTOR · |row_j(J⁻¹(q_i))| · |Δx|`` with Δx = [Δp; Δφ] the
   6-D step (m, rad): since ``Δq = J⁻¹ Δx + O(|Δx|²)``, Cauchy-Schwarz bounds each joint's first-order step
   by the norm of its row of J⁻¹ times |Δx| (the factor 2 allows for the second-order terms) (:class:`JointJump`);
5. refines: the joint path is interpolated linearly between waypoints; at each segment midpoint the TCP
   pose ``fk((q_i + q_{i+1}) / 2)`` is compared with the ideal pose at the mid path parameter; segments
   whose deviation exceeds the path tolerance (default 0.01 mm and 0.01°) get the exact ideal midpoint
   inserted (solved by IK on the same branch), recursively, until every midpoint meets the tolerance
   (:class:`DeviationNotMet` after ``max_subdivision_depth`` halvings). This is what makes the LIN/CIRC
   exact between waypoints, unlike sampling by time only (moveit2 issue 3292);
6. checks collisions at every waypoint and along every segment at the scene's motion resolution
   (:class:`PathInCollision`).

The result, :class:`JointPath`, carries the joint waypoints (K, n), their ideal Cartesian poses and the
Cartesian arc length ``s`` (and rotation angle) of each waypoint: what the time parameterization needs
(TCP velocity along the path is ``jacobian(model, q) @ q̇``, see :meth:`JointPath.jacobians`).
"""
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from industrial_motion.errors import (InCollision, InvalidInput, JointLimitViolation, MoveItErrorCode, PathInvalid,
                                      UnreachablePose)
from industrial_motion.model import rotations
from industrial_motion.model.kinematics import fk, fk_batch, solve_ik
from industrial_motion.model.kinematics.pose import pose_errors
from industrial_motion.model.kinematics.jacobian import jacobian_batch, singularity

DEFAULT_POSITION_TOLERANCE = 1e-5  # m (0.01 mm): TCP position deviation allowed between waypoints
DEFAULT_ORIENTATION_TOLERANCE = np.deg2rad(0.01)  # rad (0.01°): TCP orientation deviation allowed
START_POSE_TOLERANCE = 1e-6  # m and rad: fk(q_start) must match the first path pose this closely
JUMP_BOUND_FACTOR = 2.0  # allowance over the first-order joint-step bound |row_j(J⁻¹)| |Δx| for second-order terms
# default singularity threshold, fraction of the reference manipulability; on the IRB 120 it is reached
# 0.26-0.38 deg from the wrist singularity (measured at q2, q3 = (0, 0), (0.3, 0.2), (0.7, 0.1) rad)
MIN_MANIPULABILITY_RATIO = 0.02
MAX_SUBDIVISION_DEPTH = 12  # a segment is halved at most this often (step / 4096)
KDL_TIMEOUT = 0.05  # s: KDL budget per waypoint


class BranchChange(PathInvalid):
    """A waypoint has no IK solution on the start configuration's analytic branch."""


class JointJump(PathInvalid):
    """A joint moves more between two waypoints than the Cartesian step allows."""


class SingularPath(PathInvalid):
    """A waypoint is (near) singular: manipulability below the threshold."""


class DeviationNotMet(PathInvalid):
    """Refinement did not bring the TCP deviation within the path tolerance."""


class PathJointLimit(JointLimitViolation):
    """A waypoint's joint value is outside the position limits."""


class PathInCollision(InCollision):
    """A waypoint or a segment of the joint path collides."""

    code = MoveItErrorCode.INVALID_MOTION_PLAN


class PathUnreachable(UnreachablePose):
    """A waypoint has no IK solution at all."""


@dataclass(frozen=True)
class JointPathOptions:
    """Tolerances and thresholds of :func:`joint_path`.

    Attributes
    ----------
    position_tolerance : float, m
        Max TCP position deviation between waypoints (default 1e-5 m = 0.01 mm).
    orientation_tolerance : float, rad
        Max TCP orientation deviation between waypoints (default 0.01°).
    min_manipulability : float or None
        Yoshikawa manipulability below which a waypoint is singular; None (default):
        ``MIN_MANIPULABILITY_RATIO`` × the robot's reference manipulability (``model.derived.reference_manipulability``).
    jump_factor : float
        JUMP_BOUND_FACTOR (default 2).
    max_subdivision_depth : int
        Default 12.
    ik : str
        "auto" (analytic if the robot supports it, else KDL), "analytic" or "kdl".
    collision_resolution : float or None, rad
        Max joint step of the segment collision checks; None: the scene's ``motion_resolution``.
    """

    position_tolerance: float = DEFAULT_POSITION_TOLERANCE
    orientation_tolerance: float = DEFAULT_ORIENTATION_TOLERANCE
    min_manipulability: Optional[float] = None
    jump_factor: float = JUMP_BOUND_FACTOR
    max_subdivision_depth: int = MAX_SUBDIVISION_DEPTH
    ik: str = "auto"
    collision_resolution: Optional[float] = None


@dataclass(frozen=True)
class JointPath:
    """Joint waypoints of a Cartesian path, ready for time parameterization.

    Attributes
    ----------
    kind : str
        "LIN" or "CIRC".
    joint_names : tuple of str
    positions : (K, n) array, rad
        Joint waypoints, ``positions[0]`` = the start configuration.
    poses : (K, 4, 4) array
        Ideal ``base_M_tip`` of each waypoint (on the line / arc; ``fk(positions[k])`` equals it to IK precision).
    u : (K,) array
        Path parameter of each waypoint in [0, 1] (refinement inserts non-uniform values).
    s : (K,) array, m
        Cartesian arc length of each waypoint from the start (``u`` × path length).
    angle : (K,) array, rad
        Rotation angle of each waypoint from the start orientation (``u`` × total rotation).
    length : float, m
    rotation : float, rad
    branch : int or None
        Analytic IK branch of the whole path (None with KDL).
    max_position_deviation : float, m
        Largest midpoint TCP position deviation of the linear joint interpolation.
    max_orientation_deviation : float, rad
    min_manipulability : float
        Smallest manipulability along the waypoints.
    inserted : int
        Waypoints added by the refinement.
    """

    kind: str
    joint_names: tuple
    positions: np.ndarray
    poses: np.ndarray = field(repr=False)
    u: np.ndarray = field(repr=False)
    s: np.ndarray = field(repr=False)
    angle: np.ndarray = field(repr=False)
    length: float
    rotation: float
    branch: Optional[int]
    max_position_deviation: float
    max_orientation_deviation: float
    min_manipulability: float
    inserted: int

    def jacobians(self, model):
        """(K, 6, n) Jacobians at the waypoints: TCP twist [v; w] = J(q) q̇ (m/s, rad/s)."""
        return jacobian_batch(model, self.positions)


# ----------------------------------------------------------------------------------------------


def _twist_steps(poses):
    """6-D steps [Δp; Δφ] (K-1, 6) between consecutive poses, Δφ the rotation vector in the base frame."""
    dp = np.diff(poses[:, :3, 3], axis=0)
    r0 = poses[:-1, :3, :3]
    local = rotations.relative_rotvec(r0, poses[1:, :3, :3])
    return np.hstack([dp, (r0 @ local[:, :, None])[:, :, 0]])


class _IkAlongPath:
    """IK of waypoints on one branch (analytic) or seeded by the previous solution (KDL)."""

    def __init__(self, model, q_start, mode):
        self.model = model
        self.analytic = None
        self.branch = None
        if mode not in ("auto", "analytic", "kdl"):
            raise InvalidInput(f"ik must be 'auto', 'analytic' or 'kdl', got '{mode}'")
        self._kdl = None
        if mode == "kdl":
            self._kdl = model.derived.kdl().ik
        else:
            self.analytic = model.derived.analytic_ik
            if self.analytic is not None:
                self.branch = int(self.analytic.branch_of(q_start))
            elif mode == "analytic":
                raise InvalidInput(f"robot '{model.name}' has no analytic IK (ortho-parallel arm with spherical wrist)")

    def _limit_joint_text(self, history):
        """Which joint leaves its limits, from the last solved configurations (rows of ``history``)."""
        last = history[-1]
        step = history[-1] - history[-2] if len(history) > 1 else np.zeros_like(last)
        predicted = last + step
        over = np.maximum(predicted - self.model.upper, self.model.lower - predicted)
        j = int(np.argmax(over)) if np.any(over > 0) else int(np.argmin(np.minimum(
            self.model.upper - last, last - self.model.lower)))
        side, limit = (("upper", self.model.upper[j]) if abs(self.model.upper[j] - last[j]) <=
                       abs(last[j] - self.model.lower[j]) else ("lower", self.model.lower[j]))
        return (f"{self.model.joint_names[j]} = {last[j]:.6f} rad at the previous waypoint, moving to its "
                f"{side} limit {limit:.6f} rad")

    def solve(self, poses, seeds, indices):
        """Joint solutions (M, n) of poses (M, 4, 4), ``indices`` (M,) waypoint labels for the messages.

        ``seeds`` (n,): a chain, the seed of the first pose, each solution seeding the next (and unwrapped
        continuously from it); ``seeds`` (M, n): each pose seeded (and unwrapped to within π of) its own row.
        """
        seeds = np.asarray(seeds, dtype=float)
        chained = seeds.ndim == 1
        Q = self._solve_numeric(poses, seeds, indices) if self.analytic is None else \
            self._solve_analytic(poses, seeds, indices)
        if chained:
            return _unwrap(Q, seeds)
        return Q + 2.0 * np.pi * np.round((seeds - Q) / (2.0 * np.pi))

    def _solve_numeric(self, poses, seeds, indices):
        """KDL (ik="kdl") or solve_ik per waypoint, chained or per-row seeded; (M, n) rad, not unwrapped."""
        chained = seeds.ndim == 1
        out, seed = [], seeds if chained else None
        for k, (pose, index) in enumerate(zip(poses, indices)):
            seed_k = seed if chained else seeds[k]
            if self._kdl is not None:
                q = self._kdl.solve(pose, seed_k, KDL_TIMEOUT).q
                if q is None:
                    raise _failure(PathUnreachable(f"waypoint {index}: KDL found no IK solution within the "
                                                   f"joint limits from the previous waypoint"), k, out)
            else:
                try:
                    q = solve_ik(self.model, pose, seed_k)
                except UnreachablePose as err:
                    raise _failure(PathUnreachable(f"waypoint {index}: no IK solution ({err})"), k, out) from None
            q = np.asarray(q, dtype=float)
            out.append(q)
            seed = q
        return np.stack(out)

    def _solve_analytic(self, poses, seeds, indices):
        """Every waypoint on the start branch in one batch; (M, n) rad, not unwrapped."""
        chained = seeds.ndim == 1
        reference = np.broadcast_to(seeds, (len(poses), len(seeds) if chained else seeds.shape[1]))
        q, valid = self.analytic.solve_batch(poses, reference)
        q, valid = np.asarray(q, dtype=float), np.asarray(valid, dtype=bool)
        branches = np.asarray(self.analytic.branch)
        slots = np.flatnonzero(branches == self.branch)  # the branch's 2π-equivalent slots
        valid_b = valid[:, slots]
        missing = np.isnan(q[:, slots[0]]).any(axis=1)
        failed = missing | ~valid_b.any(axis=1)
        Q = q[np.arange(len(q)), slots[np.argmax(valid_b, axis=1)]]  # a valid slot per waypoint
        if failed.any():
            k = int(np.argmax(failed))
            solved = _unwrap(Q[:k], seeds) if chained else Q[:0]
            others = sorted(set(branches[valid[k]].tolist()) - {self.branch})
            if missing[k] and not others:
                raise _failure(PathUnreachable(
                    f"waypoint {indices[k]}: position {np.round(poses[k, :3, 3], 6).tolist()} m has no IK "
                    f"solution on any branch"), k, solved)
            if missing[k]:
                raise _failure(BranchChange(
                    f"waypoint {indices[k]}: no IK solution on the start branch {self.branch}; the pose is "
                    f"reachable only on branches {others}, a branch change is not allowed within a LIN/CIRC"),
                    k, solved)
            previous = solved if chained else seeds[k:k + 1]
            history = np.vstack([seeds[None] if chained else seeds[k:k + 1], previous])
            joint_text = self._limit_joint_text(history)
            if others:
                raise _failure(BranchChange(
                    f"waypoint {indices[k]}: the start branch {self.branch} leaves the joint limits ({joint_text}); "
                    f"the pose is within the limits only on branches {others}, a branch change is not allowed "
                    f"within a LIN/CIRC"), k, solved)
            raise _failure(PathJointLimit(
                f"waypoint {indices[k]}: no IK solution within the joint limits on the start branch "
                f"{self.branch} ({joint_text})"), k, solved)
        return Q


class _Labels:
    """Waypoint labels for messages, formatted on access: refinement inserts fractional labels (i + t)."""

    def __init__(self, values):
        self._values = np.asarray(values, dtype=float)

    def __getitem__(self, k):
        return f"{self._values[k]:g}"

    def __len__(self):
        return len(self._values)


def _failure(error, position, solved):
    """Attach the position in the batch and the solutions before it to an IK failure."""
    error.position = position
    error.solved = solved
    return error


def _unwrap(Q, q_seed):
    """Joint values shifted by multiples of 2π so each row is within π of the previous, from q_seed."""
    full = np.unwrap(np.vstack([q_seed, Q]), axis=0)
    return full[1:]


def _check_limits(model, Q, index):
    """Q (K, n) rad clipped onto the limits (RobotModel.clip_to_limits); PathJointLimit names the waypoint."""
    return model.clip_to_limits(Q, PathJointLimit, lambda k: f"waypoint {index[k]}:")


def _manipulability(jac):
    """Yoshikawa manipulability sqrt(det(J J^T)) of Jacobians (K, 6, n): |det J| for the square 6R case."""
    if jac.shape[1] == jac.shape[2]:
        return np.abs(np.linalg.det(jac))
    return np.sqrt(np.clip(np.linalg.det(jac @ np.swapaxes(jac, 1, 2)), 0.0, None))


def _check_singular(model, Q, index, threshold, w):
    bad = np.flatnonzero(w < threshold)
    if bad.size:
        k = int(bad[0])
        raise SingularPath(f"waypoint {index[k]}: manipulability {w[k]:.3g} < {threshold:.3g}; "
                           f"{_nearest_pattern(model, Q[k])}")
    return w


def _nearest_pattern(model, q):
    """Text naming the singular pattern nearest to q and its measures."""
    report = singularity(model, q)
    measures = {}
    if report.wrist_sin is not None:
        measures["wrist"] = (report.wrist_sin, f"sin(angle(axis 4, axis 6)) = {report.wrist_sin:.3g}")
    scale = model.derived.arm_length
    if report.elbow_distance is not None:
        measures["elbow"] = (report.elbow_distance / scale,
                             f"elbow point {report.elbow_distance * 1e3:.3g} mm from the plane of axes 2, 3")
    if report.shoulder_distance is not None:
        measures["shoulder"] = (report.shoulder_distance / scale,
                                f"wrist centre {report.shoulder_distance * 1e3:.3g} mm from the shoulder cylinder")
    if not measures:
        return f"near a singularity (smallest singular value {report.sigma_min:.3g}; no named pattern for this arm)"
    nearest = min(measures, key=lambda k: measures[k][0])
    return f"nearest singular pattern: {nearest} ({measures[nearest][1]})"


def _check_jumps(model, Q, poses, index, factor, jac):
    """Joint steps against the first-order bound of the Cartesian step (module docstring, step 4).

    ``Δq = J⁺ Δx + O(|Δx|²)``, so by Cauchy-Schwarz ``|Δq_j| <= |row_j(J⁺)| |Δx| + O(|Δx|²)`` with J⁺ the
    (pseudo-)inverse at the earlier waypoint; a step beyond ``factor`` times that bound is a jump.
    """
    dq = np.abs(np.diff(Q, axis=0))
    dx = np.linalg.norm(_twist_steps(poses), axis=1)
    j = jac[:-1]
    inverse = np.linalg.inv(j) if j.shape[1] == j.shape[2] else np.linalg.pinv(j)
    row_norm = np.linalg.norm(inverse, axis=2)  # (K-1, n): |row_j(J⁺)|, rad per unit twist
    bound = factor * row_norm * dx[:, None]
    excess = dq - bound
    if np.any(excess > 0):
        k, i = np.unravel_index(int(np.argmax(excess)), excess.shape)
        raise JointJump(
            f"waypoint {index[k]} -> {index[k + 1]}: {model.joint_names[i]} moves {dq[k, i]:.6f} rad, more than "
            f"the bound {bound[k, i]:.6f} rad = {factor:g} * |dx| {dx[k]:.3g} * |row of J^-1| {row_norm[k, i]:.3g}")


def joint_path(model, cartesian_path, q_start, scene=None, options=JointPathOptions()):
    """Checked joint path following ``cartesian_path`` from ``q_start`` (see the module docstring).

    Parameters
    ----------
    model : RobotModel
    cartesian_path : CartesianPath
        From :func:`~industrial_motion.planning.cartesian.line_waypoints` or
        :func:`~industrial_motion.planning.cartesian.arc_waypoints`; its first pose must be ``fk(q_start)``.
    q_start : (n,) array, rad
    scene : CollisionScene, optional
        If given, every waypoint and segment is checked for collisions.
    options : JointPathOptions

    Returns
    -------
    JointPath

    Raises
    ------
    InvalidInput
        ``fk(q_start)`` differs from the path's first pose by more than START_POSE_TOLERANCE.
    PathUnreachable, BranchChange, PathJointLimit, SingularPath, JointJump, DeviationNotMet, PathInCollision
        Each message names the waypoint index (and the joint, the value and the bound where applicable).
    """
    q_start = _check_start(model, cartesian_path, q_start)
    threshold = (options.min_manipulability if options.min_manipulability is not None
                 else MIN_MANIPULABILITY_RATIO * model.derived.reference_manipulability)
    ik = _IkAlongPath(model, q_start, options.ik)
    poses0 = cartesian_path.poses
    index = np.arange(len(poses0))
    Q = _solve_waypoints(model, ik, poses0, q_start, index, threshold)
    w = _check_waypoints(model, Q, poses0, index, threshold, options.jump_factor)
    refined = _refine(model, cartesian_path, ik, Q, options)
    text_labels = _Labels(refined.labels)
    if refined.inserted:
        w = _check_waypoints(model, refined.Q, refined.poses, text_labels, threshold, options.jump_factor)
    if scene is not None:
        _check_collisions(scene, refined.Q, text_labels, options.collision_resolution)
    u = refined.u
    return JointPath(
        kind=cartesian_path.kind, joint_names=tuple(model.joint_names), positions=refined.Q, poses=refined.poses,
        u=u, s=u * cartesian_path.length, angle=u * cartesian_path.rotation, length=float(cartesian_path.length),
        rotation=float(cartesian_path.rotation), branch=ik.branch,
        max_position_deviation=float(refined.dev_p.max(initial=0.0)),
        max_orientation_deviation=float(refined.dev_r.max(initial=0.0)),
        min_manipulability=float(w.min()), inserted=refined.inserted)


def _check_start(model, cartesian_path, q_start):
    """q_start (n,) rad, checked: within the limits and ``fk(q_start)`` on the path's first pose.

    Raises InvalidInput when the start pose differs by more than START_POSE_TOLERANCE (m / rad).
    """
    q_start = model.check_configuration(q_start, "q_start")
    dp, dr = pose_errors(fk(model, q_start)[None], cartesian_path.poses[:1])
    if dp[0] > START_POSE_TOLERANCE or dr[0] > START_POSE_TOLERANCE:
        raise InvalidInput(f"the path starts {dp[0]:.3g} m / {dr[0]:.3g} rad away from fk(q_start) "
                           f"(limit {START_POSE_TOLERANCE:g} m / rad)")
    _check_limits(model, q_start[None], ["start"])
    return q_start


def _solve_waypoints(model, ik, poses, q_start, index, threshold):
    """Joint waypoints (K, n) rad of every path pose, clipped onto the limits (module docstring, steps 1-2).

    A path that runs into a singularity loses its branch there: when IK fails, the waypoints
    solved before the failure are checked for a singularity first (SingularPath), then the IK
    failure is raised.
    """
    try:
        Q = np.vstack([q_start, ik.solve(poses[1:], q_start, index[1:])])
    except (BranchChange, PathUnreachable, PathJointLimit) as failure:
        solved = np.vstack([q_start] + [np.asarray(failure.solved, float).reshape(-1, len(q_start))])
        _check_singular(model, solved, index, threshold, _manipulability(jacobian_batch(model, solved)))
        raise
    return _check_limits(model, Q, index)


def _check_waypoints(model, Q, poses, labels, threshold, jump_factor):
    """Singularity and joint-jump checks of the waypoints Q (module docstring, steps 3-4): manipulability (K,)."""
    jac = jacobian_batch(model, Q)
    w = _manipulability(jac)
    _check_singular(model, Q, labels, threshold, w)
    _check_jumps(model, Q, poses, labels, jump_factor, jac)
    return w


@dataclass(frozen=True)
class _RefinedPath:
    """Waypoints after refinement: Q (K, n) rad, u (K,), ideal poses (K, 4, 4), labels (K,) (inserted
    points i + t), the number inserted, and the last midpoint deviations dev_p (m) and dev_r (rad)."""

    Q: np.ndarray
    u: np.ndarray
    poses: np.ndarray
    labels: np.ndarray
    inserted: int
    dev_p: np.ndarray
    dev_r: np.ndarray


def _refine(model, cartesian_path, ik, Q, options):
    """Insert the ideal midpoint of every segment whose TCP deviation exceeds the tolerance (step 5).

    Repeated until every midpoint ``fk((q_i + q_{i+1}) / 2)`` meets ``options.position_tolerance`` (m)
    and ``orientation_tolerance`` (rad); DeviationNotMet after ``max_subdivision_depth`` halvings.
    """
    u, poses, inserted = cartesian_path.u.copy(), cartesian_path.poses.copy(), 0
    labels = np.arange(len(poses)).astype(float)
    for depth in range(options.max_subdivision_depth + 1):
        q_mid = 0.5 * (Q[:-1] + Q[1:])
        u_mid = 0.5 * (u[:-1] + u[1:])
        ideal = cartesian_path.pose_at(u_mid)
        dev_p, dev_r = pose_errors(fk_batch(model, q_mid), ideal)
        bad = np.flatnonzero((dev_p > options.position_tolerance) | (dev_r > options.orientation_tolerance))
        if bad.size == 0:
            break
        if depth == options.max_subdivision_depth:
            k = int(bad[0])
            raise DeviationNotMet(
                f"segment after waypoint {labels[k]:g}: TCP deviation {dev_p[k] * 1e3:.4g} mm / "
                f"{np.rad2deg(dev_r[k]):.4g} deg still above {options.position_tolerance * 1e3:g} mm / "
                f"{np.rad2deg(options.orientation_tolerance):g} deg after {depth} subdivisions")
        mid_labels = 0.5 * (labels[bad] + labels[bad + 1])
        q_new = ik.solve(ideal[bad], Q[bad], _Labels(mid_labels))
        q_new = _check_limits(model, q_new, _Labels(mid_labels))
        at = bad + 1
        Q = np.insert(Q, at, q_new, axis=0)
        u = np.insert(u, at, u_mid[bad])
        poses = np.insert(poses, at, ideal[bad], axis=0)
        labels = np.insert(labels, at, mid_labels)
        inserted += bad.size
    return _RefinedPath(Q, u, poses, labels, inserted, dev_p, dev_r)


def _check_collisions(scene, Q, labels, resolution):
    """Waypoints and the segments between them at the motion resolution, in one batch (module docstring, step 6).

    The first colliding state along the path is reported: a waypoint, or a state inside a segment.
    """
    hit = scene.path_collision(Q, resolution)
    if hit is None:
        return
    pairs = ", ".join(f"{c.body1}-{c.body2}" for c in scene.contacts(hit.q_collision))
    if hit.fraction == 0.0 or hit.fraction == 1.0:
        k = hit.segment + int(hit.fraction == 1.0)
        raise PathInCollision(f"waypoint {labels[k]} is in collision: {pairs}")
    raise PathInCollision(f"segment waypoint {labels[hit.segment]} -> {labels[hit.segment + 1]} is in collision at "
                          f"fraction {hit.fraction:.3f}: {pairs}")
