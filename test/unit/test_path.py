"""Cartesian path -> checked joint path (IK along the path, branch, limits, singularity, jumps, deviation, collisions)."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from industrial_motion.planning.cartesian import arc_waypoints, line_waypoints
from industrial_motion.planning.collision import CollisionScene, Obstacle
from industrial_motion.errors import InvalidInput
from industrial_motion.model.kinematics import fk, fk_batch, jacobian
from industrial_motion.model.kinematics.kdl import fk_kdl
from industrial_motion.planning.joint_path import (
    DEFAULT_ORIENTATION_TOLERANCE, DEFAULT_POSITION_TOLERANCE, BranchChange, DeviationNotMet, JointJump,
    JointPathOptions, PathInCollision, PathJointLimit, PathUnreachable, SingularPath, joint_path)
from industrial_motion.model.robot import load_robot, robot_paths

Q_A = np.array([0.3, 0.3, 0.2, 0.4, 0.8, 0.2])


@pytest.fixture(scope="module")
def model():
    return load_robot(*robot_paths("irb120"))


def shifted(pose, dp, rotvec=(0, 0, 0)):
    out = pose.copy()
    out[:3, 3] += dp
    out[:3, :3] = Rotation.from_rotvec(rotvec).as_matrix() @ out[:3, :3]
    return out


def line_distance(points, a, b):
    d = (b - a) / np.linalg.norm(b - a)
    rel = points - a
    return np.linalg.norm(rel - np.outer(rel @ d, d), axis=1)


def test_joint_path_fields_follow_the_cartesian_path(model):
    start = fk(model, Q_A)
    cart = line_waypoints(start, shifted(start, [-0.1, 0.2, -0.05], [0, 0, 0.3]), max_step=0.001)
    path = joint_path(model, cart, Q_A)
    np.testing.assert_array_equal(path.positions[0], Q_A)
    assert path.positions.shape == (len(path.u), 6) and path.joint_names == model.joint_names
    # every waypoint reaches its pose (KDL FK as the independent oracle)
    for q, pose in zip(path.positions[::25], path.poses[::25]):
        np.testing.assert_allclose(fk_kdl(model, q), pose, atol=1e-9)
    np.testing.assert_allclose(path.s, path.u * cart.length, atol=1e-15)
    assert np.all(np.diff(path.s) > 0) and abs(path.s[-1] - np.linalg.norm([-0.1, 0.2, -0.05])) < 1e-12
    np.testing.assert_allclose(path.angle[-1], 0.3, atol=1e-12)
    assert path.branch == model.derived.analytic_ik.branch_of(Q_A)
    assert path.max_position_deviation <= DEFAULT_POSITION_TOLERANCE
    jac = path.jacobians(model)
    np.testing.assert_allclose(jac[7], jacobian(model, path.positions[7]), atol=1e-12)
    # TCP velocity along the path from the Jacobian: J dq/ds ~ unit tangent of the line
    ds = path.s[11] - path.s[9]
    v = jac[10][:3] @ (path.positions[11] - path.positions[9]) / ds
    np.testing.assert_allclose(v, np.array([-0.1, 0.2, -0.05]) / np.linalg.norm([-0.1, 0.2, -0.05]), atol=1e-4)


def test_refined_lin_meets_tolerance_at_1000_random_intermediate_points(model):
    start = fk(model, Q_A)
    goal = shifted(start, [-0.1, 0.3, -0.1], [0.2, -0.3, 0.4])
    cart = line_waypoints(start, goal, max_step=0.1, max_angle_step=0.3)  # coarse: refinement must act
    path = joint_path(model, cart, Q_A)
    assert path.inserted > 0
    rng = np.random.default_rng(11)
    t = rng.uniform(0, len(path.u) - 1, size=1000)
    k = np.floor(t).astype(int)
    frac = (t - k)[:, None]
    q = path.positions[k] + frac * (path.positions[k + 1] - path.positions[k])
    poses = fk_batch(model, q)
    # position: distance from the ideal line (geometric oracle)
    dist = line_distance(poses[:, :3, 3], start[:3, 3], goal[:3, 3])
    assert dist.max() <= DEFAULT_POSITION_TOLERANCE, dist.max()
    # orientation: scipy Slerp at the same path parameter
    u = path.u[k] + frac[:, 0] * (path.u[k + 1] - path.u[k])
    ideal = Slerp([0, 1], Rotation.from_matrix([start[:3, :3], goal[:3, :3]]))(u)
    err = (ideal.inv() * Rotation.from_matrix(poses[:, :3, :3])).magnitude()
    assert err.max() <= DEFAULT_ORIENTATION_TOLERANCE, np.rad2deg(err.max())
    # without the refinement the coarse joint interpolation leaves the line by far more
    coarse = 0.5 * (path.positions[:1] + path.positions[-1:])
    assert line_distance(fk_batch(model, coarse)[:, :3, 3], start[:3, 3], goal[:3, 3])[0] > 100 * DEFAULT_POSITION_TOLERANCE


def test_circ_joint_path_stays_on_the_circle(model):
    start = fk(model, Q_A)
    centre = start[:3, 3] + [0.0, 0.1, 0.0]
    cart = arc_waypoints(start, None, max_step=0.02, centre=centre, axis=[0, 0, 1], angle=np.pi)
    path = joint_path(model, cart, Q_A)
    rng = np.random.default_rng(5)
    t = rng.uniform(0, len(path.u) - 1, size=1000)
    k = np.floor(t).astype(int)
    q = path.positions[k] + (t - k)[:, None] * (path.positions[k + 1] - path.positions[k])
    p = fk_batch(model, q)[:, :3, 3]
    radial = np.hypot(p[:, 0] - centre[0], p[:, 1] - centre[1]) - 0.1
    assert np.max(np.hypot(radial, p[:, 2] - centre[2])) <= DEFAULT_POSITION_TOLERANCE
    wp = fk_batch(model, path.positions)[:, :3, 3]
    assert np.max(np.abs(np.linalg.norm(wp - centre, axis=1) - 0.1)) < 1e-9
    np.testing.assert_allclose(path.s[-1], np.pi * 0.1, rtol=1e-12)


def test_path_through_wrist_singularity_is_rejected_with_index_and_pattern(model):
    q_singular = np.array([0, 0.3, 0.2, 0, 0.0, 0])
    p = fk(model, q_singular)
    a, b = shifted(p, [0, 0, 0.05]), shifted(p, [0, 0, -0.05])
    q0 = model.derived.analytic_ik.nearest(a, np.array([0, 0.3, 0.2, 0, 0.2, 0]))
    with pytest.raises(SingularPath, match=r"waypoint (49|50|51): manipulability .* < .*; nearest singular pattern: wrist"):
        joint_path(model, line_waypoints(a, b, max_step=0.001), q0)


def test_elbow_singularity_named_as_elbow(model):
    # arm stretched: joint 3 at the angle aligning axis 2, axis 3 and the wrist centre
    ik = model.derived.analytic_ik
    psi3 = ik.geometry.psi3
    q = np.array([0.0, 0.2, 0.0, 0.0, 0.7, 0.0])
    q[2] = ik.geometry.axis3_sign * psi3  # the elbow root where both q3 solutions merge
    p = fk(model, q)
    threshold = 0.02 * model.derived.reference_manipulability
    from industrial_motion.model.kinematics import manipulability
    assert manipulability(model, q) < threshold
    q_start = q.copy()
    q_start[2] -= 0.2 * ik.geometry.axis3_sign
    start = fk(model, q_start)
    with pytest.raises(SingularPath, match="nearest singular pattern: elbow"):
        joint_path(model, line_waypoints(start, p, max_step=0.001), q_start)


def test_branch_change_required_by_joint_limit_is_a_failure_with_index(model):
    qa, qb = np.array([0, 0.3, 0.2, 1.5, 0.8, 0]), np.array([0, 0.3, 0.2, 2.95, 0.8, 0])
    with pytest.raises(BranchChange, match=r"waypoint \d+: the start branch 0 leaves the joint limits \(joint_4 = "
                                           r".* moving to its upper limit 2.792530 rad\); the pose is within the "
                                           r"limits only on branches \[1\], a branch change is not allowed"):
        joint_path(model, line_waypoints(fk(model, qa), fk(model, qb), max_step=0.001), qa)


def test_joint_limit_on_the_path_is_reported_with_joint_and_limit(model):
    qa, qb = np.array([0, 0.2, 0.1, 0, 1.9, 0]), np.array([0, 0.2, 0.1, 0, 2.25, 0])
    with pytest.raises(PathJointLimit, match=r"waypoint 15: no IK solution within the joint limits on the start "
                                             r"branch 0 \(joint_5 = 2.09\d+ rad .* upper limit 2.094400 rad\)"):
        joint_path(model, line_waypoints(fk(model, qa), fk(model, qb), max_step=0.001), qa)


def test_start_beyond_limits_is_rejected(model):
    q = np.array([0, 0.2, 0.1, 0, 2.2, 0])
    with pytest.raises(PathJointLimit, match=r"waypoint start: joint_5 = 2.200000 rad is beyond its upper limit"):
        joint_path(model, line_waypoints(fk(model, q), shifted(fk(model, q), [0, 0.01, 0]), max_step=0.001), q)


def test_unreachable_waypoint_is_reported_with_index(model):
    q = np.array([0, 0.3, 0.2, 0, 0.8, 0])
    start = fk(model, q)
    with pytest.raises(PathUnreachable, match=r"waypoint 176: position .* m has no IK solution on any branch"):
        joint_path(model, line_waypoints(start, shifted(start, [0.6, 0, 0]), max_step=0.001), q)


def test_jump_bound_is_derived_from_the_jacobian(model):
    start = fk(model, Q_A)
    cart = line_waypoints(start, shifted(start, [-0.1, 0.2, -0.05]), max_step=0.001)
    path = joint_path(model, cart, Q_A)  # passes with the default factor 2
    # first-order oracle: |dq_j| <= |row_j(J^-1)| |dx| (Cauchy-Schwarz) holds to second order along a regular path
    twist = np.hstack([np.diff(path.poses[:, :3, 3], axis=0), np.zeros((len(path.u) - 1, 3))])
    inv = np.linalg.inv(np.stack([jacobian(model, q) for q in path.positions[:-1]]))
    bound = np.linalg.norm(inv, axis=2) * np.linalg.norm(twist, axis=1)[:, None]
    assert np.all(np.abs(np.diff(path.positions, axis=0)) <= 1.01 * bound)
    with pytest.raises(JointJump, match=r"waypoint \d+ -> \d+: joint_\d moves .* rad, more than the bound .* rad = "
                                        r"0.001 \* \|dx\| .* \* \|row of J\^-1\| "):
        joint_path(model, cart, Q_A, options=JointPathOptions(jump_factor=1e-3))


def test_joint_jump_of_a_numeric_ik_flip_is_caught():
    """UR5 (KDL IK): a pose sequence that makes KDL flip to another solution is caught as a jump."""
    ur5 = load_robot(*robot_paths("ur5"))
    q = np.array([0.3, -1.2, 1.4, -1.0, -1.5, 0.2])
    start = fk(ur5, q)
    path = joint_path(ur5, line_waypoints(start, shifted(start, [0.05, 0.1, 0.0]), max_step=0.002), q)
    assert path.branch is None and path.max_position_deviation <= DEFAULT_POSITION_TOLERANCE
    from industrial_motion.planning import joint_path as path_module

    class Flipping(path_module._IkAlongPath):
        def solve(self, poses, seeds, indices):
            Q = super().solve(poses, seeds, indices)
            if np.ndim(seeds) == 1 and len(Q) > 20:
                Q[20:, 0] += 2 * np.pi / 3  # a different solution from waypoint 21 on
            return Q

    original = path_module._IkAlongPath
    path_module._IkAlongPath = Flipping
    try:
        with pytest.raises((JointJump, PathJointLimit), match=r"waypoint 20 -> 21: shoulder_pan_joint moves 2.09"):
            joint_path(ur5, line_waypoints(start, shifted(start, [0.05, 0.1, 0.0]), max_step=0.002), q)
    finally:
        path_module._IkAlongPath = original


def test_deviation_not_met_when_subdivision_is_not_allowed(model):
    start = fk(model, Q_A)
    cart = line_waypoints(start, shifted(start, [-0.1, 0.3, -0.1]), max_step=0.1)
    with pytest.raises(DeviationNotMet, match=r"segment after waypoint 0: TCP deviation .* mm / .* deg still above "
                                              r"0.01 mm / 0.01 deg after 0 subdivisions"):
        joint_path(model, cart, Q_A, options=JointPathOptions(max_subdivision_depth=0))


def test_path_start_must_match_fk_of_start(model):
    start = fk(model, Q_A)
    cart = line_waypoints(shifted(start, [0.001, 0, 0]), shifted(start, [0.1, 0, 0]), max_step=0.001)
    with pytest.raises(InvalidInput, match=r"the path starts 0.001 m / 0 rad away from fk\(q_start\) \(limit 1e-06 m / rad\)"):
        joint_path(model, cart, Q_A)
    with pytest.raises(InvalidInput, match="ik must be 'auto', 'analytic' or 'kdl', got 'x'"):
        joint_path(model, line_waypoints(start, shifted(start, [0.1, 0, 0]), max_step=0.001), Q_A,
                   options=JointPathOptions(ik="x"))


def test_kdl_and_analytic_paths_agree(model):
    start = fk(model, Q_A)
    cart = line_waypoints(start, shifted(start, [0.0, 0.1, 0.05], [0, 0.2, 0]), max_step=0.005)
    analytic = joint_path(model, cart, Q_A)
    kdl = joint_path(model, cart, Q_A, options=JointPathOptions(ik="kdl"))
    assert len(kdl.u) == len(analytic.u)
    np.testing.assert_allclose(kdl.positions, analytic.positions, atol=1e-8)


def test_collision_on_the_path_names_waypoint_and_bodies(model):
    start = fk(model, Q_A)
    goal = shifted(start, [0.0, 0.2, 0.0])
    scene = CollisionScene.from_config(model)
    joint_path(model, line_waypoints(start, goal, max_step=0.001), Q_A, scene=scene)
    mid = 0.5 * (start[:3, 3] + goal[:3, 3])
    block = np.eye(4)
    block[:3, 3] = mid
    scene.add_obstacle(Obstacle("block", "sphere", (0.02,), block))
    with pytest.raises(PathInCollision, match=r"waypoint \d+ is in collision: link_6-block"):
        joint_path(model, line_waypoints(start, goal, max_step=0.001), Q_A, scene=scene)


def test_segment_between_free_waypoints_is_checked_at_the_collision_resolution(model):
    """A 0.05 mm pin 19.8 mm beside the flange axis, halfway between two waypoints 9.1 mm apart: both
    waypoints are free (the flange of radius 20 mm is 20.3 mm away), the segment between them is not."""
    start = fk(model, Q_A)
    tool_axis = start[:3, 2]
    direction = np.array([0.0, 1.0, 0.0]) - tool_axis[1] * tool_axis  # across the flange axis
    direction /= np.linalg.norm(direction)
    goal = shifted(start, 0.1 * direction)
    cart = line_waypoints(start, goal, max_step=0.01)
    side = np.cross(tool_axis, direction)
    pin = np.eye(4)
    pin[:3, 3] = 0.5 * (cart.poses[5, :3, 3] + cart.poses[6, :3, 3]) + 0.0198 * side - 0.01 * tool_axis
    scene = CollisionScene(model)
    scene.add_obstacle(Obstacle("pin", "sphere", (0.00005,), pin))
    loose = dict(position_tolerance=1e-3, orientation_tolerance=1e-2)  # 1 mm / 0.57 deg: no refinement points
    free = joint_path(model, cart, Q_A, options=JointPathOptions(**loose))  # no scene: the waypoints themselves
    assert free.inserted == 0 and not scene.in_collision_batch(free.positions).any()
    with pytest.raises(PathInCollision, match=r"segment waypoint 5 -> 6 is in collision at fraction 0.\d+: link_6-pin"):
        joint_path(model, cart, Q_A, scene=scene, options=JointPathOptions(collision_resolution=1e-4, **loose))


def test_ik_mode_and_unreachable_messages_of_the_numeric_solvers(model):
    ur5 = load_robot(*robot_paths("ur5"))
    q = np.array([0.3, -1.2, 1.4, -1.0, -1.5, 0.2])
    start = fk(ur5, q)
    with pytest.raises(InvalidInput, match="robot 'ur5' has no analytic IK"):
        joint_path(ur5, line_waypoints(start, shifted(start, [0.01, 0, 0]), max_step=0.001), q,
                   options=JointPathOptions(ik="analytic"))
    with pytest.raises(PathUnreachable, match=r"waypoint \d+: no IK solution \(KDL .* found no solution"):
        joint_path(ur5, line_waypoints(start, shifted(start, [1.5, 0, 0]), max_step=0.01), q)
    start = fk(model, Q_A)
    with pytest.raises(PathUnreachable, match=r"waypoint \d+: KDL found no IK solution within the joint limits from "
                                              r"the previous waypoint"):
        joint_path(model, line_waypoints(start, shifted(start, [0.8, 0, 0]), max_step=0.01), Q_A,
                   options=JointPathOptions(ik="kdl"))


def test_missing_solution_on_the_start_branch_only_is_a_branch_change(model, monkeypatch):
    real = model.derived.analytic_ik
    branch = real.branch_of(Q_A)

    class OneBranchLost:
        branch = real.branch

        def branch_of(self, q):
            return real.branch_of(q)

        def solve_batch(self, poses, reference=None):
            q, valid = real.solve_batch(poses, reference)
            q, valid = q.copy(), valid.copy()
            lost = real.branch == branch
            q[3:, lost] = np.nan
            valid[3:, lost] = False
            valid[3:, ~lost] = True  # pretend another branch covers the pose
            return q, valid

    monkeypatch.setattr(model.derived, "analytic_ik", OneBranchLost())
    start = fk(model, Q_A)
    with pytest.raises(BranchChange, match=rf"waypoint 4: no IK solution on the start branch {branch}; the pose is "
                                           r"reachable only on branches \[.*\], a branch change is not allowed"):
        joint_path(model, line_waypoints(start, shifted(start, [0.0, 0.01, 0]), max_step=0.001), Q_A)


def test_pure_reorientation_lin_keeps_the_tcp_in_place(model):
    start = fk(model, Q_A)
    cart = line_waypoints(start, shifted(start, [0, 0, 0], [0.0, 0.0, 0.5]), max_step=0.001)
    path = joint_path(model, cart, Q_A)
    assert np.all(path.s == 0.0) and path.length == 0.0
    np.testing.assert_allclose(path.angle, path.u * 0.5, atol=1e-12)
    rng = np.random.default_rng(3)
    t = rng.uniform(0, len(path.u) - 1, size=500)
    k = np.floor(t).astype(int)
    q = path.positions[k] + (t - k)[:, None] * (path.positions[k + 1] - path.positions[k])
    moved = np.linalg.norm(fk_batch(model, q)[:, :3, 3] - start[:3, 3], axis=1)
    assert moved.max() <= DEFAULT_POSITION_TOLERANCE
