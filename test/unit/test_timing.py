"""Time parameterization under joint and Cartesian limits, and the stop along the path.

Oracles: the analytic trapezoid of a straight joint path, the 1-D bang-bang lower bound of every
joint, TOPP-RA (toppra 0.6.10) on the same spline path, and the robot's Jacobian / FK (independent of
the timing code) for TCP speed and straightness."""
import os
import sys

import numpy as np
import pytest
import scipy.interpolate
from hypothesis import HealthCheck, example, given, settings
from hypothesis import strategies as st
import toppra  # the oracle: a broken install must fail the test, never skip it
import toppra.algorithm
import toppra.constraint

from industrial_motion.errors import InvalidInput, TimingError
from industrial_motion.model.limits import JointLimits
from industrial_motion.timing.constraints import CartesianConstraint
from industrial_motion.timing.grid import BoundaryStateOffPath, UnreachableSpeed, stranded_interval, times_from
from industrial_motion.timing.path import GeometricPath
from industrial_motion.timing.stop import stop_along_path
from industrial_motion.timing.parameterize import time_parameterize
from industrial_motion.timing.trajectory import LIMIT_CHECK_RTOL, check_limits, sample_at_period

PERIOD = 1e-3  # s
VMAX = np.array([4.36332, 4.36332, 4.36332, 5.58505, 5.58505, 7.33038])
AMAX = np.array([21.8166, 21.8166, 21.8166, 27.9253, 27.9253, 36.6519])
LIMITS = JointLimits(VMAX, AMAX)


def bang_bang_time(distance, vmax, amax):
    """Shortest rest-to-rest time of a double integrator over ``distance`` within vmax, amax."""
    distance = np.abs(distance)
    t_tri = 2.0 * np.sqrt(distance / amax)
    t_trap = distance / vmax + vmax / amax
    return np.where(distance <= vmax ** 2 / amax, t_tri, t_trap)


def assert_within_limits(traj, vmax, amax):
    samples = sample_at_period(traj, PERIOD)
    check = check_limits(samples, vmax, amax)
    assert check.ok, check
    return samples


# ------------------------------------------------------------------------------------ joint limits

def test_straight_joint_path_takes_the_analytic_trapezoid_time():
    q0 = np.zeros(6)
    q1 = np.array([1.5, -0.7, 0.3, 2.0, -1.0, 0.5])
    tp = time_parameterize(np.vstack([q0, q1]), LIMITS)
    d = q1 - q0
    L = np.linalg.norm(d)
    # along the line q = q0 + s d/L: path speed limit min v_j L/|d_j|, path acceleration min a_j L/|d_j|
    with np.errstate(divide="ignore"):
        vs = np.min(VMAX * L / np.abs(d))
        as_ = np.min(AMAX * L / np.abs(d))
    expected = float(bang_bang_time(L, vs, as_))
    assert tp.duration == pytest.approx(expected, rel=2e-3)
    assert tp.duration >= expected * (1 - 1e-9)
    s = assert_within_limits(tp.trajectory, VMAX, AMAX)
    np.testing.assert_allclose(s.positions[-1], q1, atol=1e-12)
    np.testing.assert_allclose(s.velocities[[0, -1]], 0.0, atol=1e-12)


def random_path(seed, k=None, n=6):
    rng = np.random.default_rng(seed)
    k = k or int(rng.integers(3, 10))
    return np.vstack([np.zeros(n), np.cumsum(rng.normal(0.0, 0.4, (k - 1, n)), axis=0)])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
# a 1-joint reversal near the end whose greedy forward pass stopped one interval before the goal
@example(seed=16885, k=7, n=1, vscale=0.25, ascale=1.0, lim_seed=150)
# a 2-joint path whose tightening did not converge for the same reason (limits exceeded by 4e-5)
@example(seed=640978536, k=8, n=2, vscale=0.05, ascale=1.0, lim_seed=380)
# a speed ratio at its limit on both ends of an interval and peaking at τ ≈ 0.885 between them
@example(seed=30, k=7, n=5, vscale=1.0, ascale=1.0, lim_seed=0)
# a stop whose braking tightening did not converge ("path speed 0.440364 rad/s at s = 1.326 rad
# exceeds the largest feasible 0.439692")
@example(seed=21413, k=9, n=1, vscale=0.453125, ascale=0.453125, lim_seed=366)
@given(seed=st.integers(0, 2 ** 31 - 1), k=st.integers(2, 9), n=st.integers(1, 6),
       vscale=st.floats(0.05, 1.0), ascale=st.floats(0.05, 1.0),
       lim_seed=st.integers(0, 1000))
def test_random_paths_are_never_sampled_beyond_a_limit_nor_faster_than_each_joint_allows(
        seed, k, n, vscale, ascale, lim_seed):
    q = random_path(seed, k, n)
    rng = np.random.default_rng(lim_seed)
    limits = JointLimits(rng.uniform(0.5, 8.0, n), rng.uniform(2.0, 40.0, n))
    tp = time_parameterize(q, limits, velocity_scaling=vscale, acceleration_scaling=ascale)
    vmax, amax = limits.max_velocity * vscale, limits.max_acceleration * ascale
    assert_within_limits(tp.trajectory, vmax, amax)
    lower_bound = bang_bang_time(q[-1] - q[0], vmax, amax).max()
    assert tp.duration >= lower_bound * (1 - 1e-9)
    np.testing.assert_allclose(tp.trajectory.sample(tp.duration + 1.0).positions[0], q[-1], atol=1e-12)
    # a stop at any instant stays within the limits, on the path, and ends at rest before the end
    t_stop = float(np.random.default_rng(seed).uniform(0.0, tp.duration))
    stop = stop_along_path(tp, t_stop)
    s = assert_within_limits(stop, vmax, amax)
    np.testing.assert_allclose(s.velocities[-1], 0.0, atol=1e-12)
    assert stop.end_time <= tp.trajectory.end_time + 1e-9
    s_path = stop.path_state(s.t)[0]
    np.testing.assert_allclose(tp.path(s_path), s.positions, atol=1e-12)


def _random_limits(lim_seed, n):
    rng = np.random.default_rng(lim_seed)
    return JointLimits(rng.uniform(0.5, 8.0, n), rng.uniform(2.0, 40.0, n))


@pytest.mark.parametrize("q, limits, vscale, ascale", [
    # hypothesis' falsifying example: the spline reverses 0.03 rad before the goal
    (random_path(16885, 7, 1), _random_limits(150, 1), 0.25, 1.0),
    (np.array([[0.0], [1.0], [0.2], [0.9]]), JointLimits(np.array([0.5]), np.array([2.0])), 1.0, 1.0),
    (np.array([[0.0], [1.0], [0.2], [0.9]]), JointLimits(np.array([4.0]), np.array([30.0])), 0.1, 1.0),
    (np.array([[0.0], [1.0], [0.0]]), JointLimits(np.array([2.0]), np.array([10.0])), 1.0, 1.0),
    (np.array([[0.0], [1.0], [0.99]]), JointLimits(np.array([0.5]), np.array([40.0])), 1.0, 1.0),
], ids=["hypothesis-16885", "up-down-up", "up-down-up-slow", "there-and-back", "reversal-at-the-goal"])
def test_one_joint_path_that_reverses_reaches_the_goal_stopping_at_every_reversal(q, limits, vscale, ascale):
    tp = time_parameterize(q, limits, velocity_scaling=vscale, acceleration_scaling=ascale)
    vmax, amax = limits.max_velocity * vscale, limits.max_acceleration * ascale
    assert np.isfinite(tp.duration)
    s = assert_within_limits(tp.trajectory, vmax, amax)
    np.testing.assert_allclose(s.positions[-1], q[-1], atol=1e-12)
    np.testing.assert_allclose(s.velocities[[0, -1]], 0.0, atol=1e-12)
    # oracle: the joint is at rest at every extremum of the spline q(s), so the motion takes at least
    # the sum of the rest-to-rest bang-bang times of its monotone pieces
    dq = tp.path.spline.derivative()
    reversals = scipy.interpolate.PPoly(dq.c[:, :, 0], dq.x).roots(extrapolate=False)
    assert reversals.size >= 1
    ends = tp.path(np.concatenate([[0.0], reversals, [tp.path.length]]))[:, 0]
    lower_bound = bang_bang_time(np.diff(ends), vmax[0], amax[0]).sum()
    assert tp.duration >= lower_bound * (1 - 1e-9)
    # and the joint velocity changes sign only there
    crossings = np.nonzero(np.diff(np.sign(s.velocities[:, 0][np.abs(s.velocities[:, 0]) > 1e-9])))[0]
    assert crossings.size <= reversals.size


def test_waypoints_sampled_at_the_servo_period_replay_exactly_through_quintic_segments():
    from industrial_motion.timing.spline import QuinticSegments
    tp = time_parameterize(random_path(17, k=6), LIMITS)
    wp = tp.sampled_waypoints(PERIOD)
    assert wp.times[-1] == pytest.approx(tp.duration, abs=PERIOD)
    replay = sample_at_period(QuinticSegments.from_waypoints(wp), PERIOD)
    direct = sample_at_period(tp.trajectory, PERIOD)
    np.testing.assert_allclose(replay.positions[:len(direct.t)], direct.positions, atol=1e-12)
    assert check_limits(replay, VMAX, AMAX).ok


def test_duration_is_within_one_percent_of_toppra_on_the_same_spline():
    for seed in range(5):
        q = random_path(seed, k=8)
        tp = time_parameterize(q, LIMITS)
        path = toppra.SplineInterpolator(tp.path.knots, q)
        inst = toppra.algorithm.TOPPRA(
            [toppra.constraint.JointVelocityConstraint(np.vstack([-VMAX, VMAX]).T),
             toppra.constraint.JointAccelerationConstraint(np.vstack([-AMAX, AMAX]).T)], path)
        reference = inst.compute_trajectory().duration
        # TOPP-RA collocates at grid points only (and so overshoots slightly); ours is exact
        assert 0.98 * reference <= tp.duration <= 1.01 * reference, (seed, tp.duration, reference)


def test_velocity_and_acceleration_scaling_bound_the_sampled_motion():
    q = random_path(11, k=6)
    full = time_parameterize(q, LIMITS)
    slow = time_parameterize(q, LIMITS, velocity_scaling=0.3, acceleration_scaling=0.5)
    s = assert_within_limits(slow.trajectory, 0.3 * VMAX, 0.5 * AMAX)
    assert slow.duration > full.duration
    assert np.max(np.abs(s.velocities) / VMAX) <= 0.3 * (1 + LIMIT_CHECK_RTOL)


def test_timed_waypoints_are_the_input_waypoints_on_the_continuous_trajectory():
    q = random_path(12, k=7)
    tp = time_parameterize(q, LIMITS)
    wp = tp.waypoints
    np.testing.assert_array_equal(wp.positions, q)
    assert wp.times[0] == 0.0 and wp.times[-1] == pytest.approx(tp.duration)
    assert np.all(np.diff(wp.times) > 0)
    s = tp.trajectory.sample(wp.times)
    np.testing.assert_allclose(s.positions, q, atol=1e-12)
    np.testing.assert_allclose(s.velocities, wp.velocities, atol=1e-9)
    assert wp.joint_names == tuple(f"joint_{j + 1}" for j in range(6))


def test_continuous_trajectory_derivatives_agree_with_finite_differences():
    tp = time_parameterize(random_path(13, k=6), LIMITS)
    traj = tp.trajectory
    h = 1e-6
    t = np.linspace(0.01, tp.duration - 0.01, 301)
    t = t[np.min(np.abs(t[:, None] - traj.times[None, :]), axis=1) > 3 * h]  # acceleration steps at grid points
    s, sp, sm = traj.sample(t), traj.sample(t + h), traj.sample(t - h)
    np.testing.assert_allclose(s.velocities, (sp.positions - sm.positions) / (2 * h), atol=1e-6)
    np.testing.assert_allclose(s.accelerations, (sp.velocities - sm.velocities) / (2 * h), atol=1e-4)
    np.testing.assert_allclose(s.jerks, (sp.accelerations - sm.accelerations) / (2 * h), rtol=1e-3, atol=1e-1)


def test_path_spline_is_c2_through_the_waypoints():
    q = random_path(14, k=8)
    path = GeometricPath(q)
    np.testing.assert_allclose(path(path.knots), q, atol=1e-12)
    inner = path.knots[1:-1]
    for order in (1, 2):
        left, right = path(inner - 1e-9, order), path(inner + 1e-9, order)
        np.testing.assert_allclose(left, right, atol=1e-6)


# ------------------------------------------------------------------------ start / end velocity

def test_non_zero_start_velocity_is_matched_exactly_and_limits_hold():
    q = random_path(15, k=6)
    base = time_parameterize(q, LIMITS)
    state = base.trajectory.sample(0.2 * base.duration)
    s_now = base.trajectory.path_state(np.array([0.2 * base.duration]))[0][0]
    k = int(np.searchsorted(base.path.knots, s_now, side="right"))
    rest = np.vstack([state.positions[0], q[k:]])
    # a new path from the current position, entered at 30 % of the current velocity (a slower
    # replacement); the spline is clamped tangent to that velocity
    v0 = 0.3 * state.velocities[0]
    tp = time_parameterize(rest, LIMITS, start_velocity=v0)
    s0 = tp.trajectory.sample(0.0)
    np.testing.assert_allclose(s0.positions[0], state.positions[0], atol=1e-15)
    np.testing.assert_allclose(s0.velocities[0], v0, atol=1e-12)
    assert_within_limits(tp.trajectory, VMAX, AMAX)
    np.testing.assert_allclose(tp.trajectory.end_state.velocity, 0.0, atol=1e-12)


def test_start_acceleration_along_the_path_is_imposed_on_the_first_interval():
    q = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]])
    lim = JointLimits(np.array([2.0, 2.0]), np.array([4.0, 4.0]))
    tp = time_parameterize(q, lim, start_velocity=[0.5, 0.0], start_acceleration=[-1.0, 0.0])
    s = tp.trajectory.sample(1e-6)
    np.testing.assert_allclose(s.accelerations[0], [-1.0, 0.0], atol=1e-9)
    assert_within_limits(tp.trajectory, lim.max_velocity, lim.max_acceleration)


def test_non_zero_end_velocity_is_reached():
    q = random_path(16, k=5)
    direction = q[-1] - q[-2]
    v_end = 0.3 * direction / np.linalg.norm(direction)
    tp = time_parameterize(q, LIMITS, end_velocity=v_end)
    np.testing.assert_allclose(tp.trajectory.end_state.velocity, v_end, rtol=1e-6, atol=1e-9)
    assert_within_limits(tp.trajectory, VMAX, AMAX)


def test_start_speed_that_cannot_stop_before_the_end_is_rejected_naming_it():
    q = np.array([[0.0, 0.0], [0.01, 0.0]])
    lim = JointLimits(np.array([2.0, 2.0]), np.array([4.0, 4.0]))
    # from 1.5 rad/s a 4 rad/s^2 joint needs 0.28 rad to stop; the path is 0.01 rad long
    with pytest.raises(UnreachableSpeed, match="start speed: path speed 1.5"):
        time_parameterize(q, lim, start_velocity=[1.5, 0.0])


def test_end_speed_beyond_the_limit_is_rejected():
    q = np.array([[0.0, 0.0], [1.0, 0.0]])
    lim = JointLimits(np.array([2.0, 2.0]), np.array([4.0, 4.0]))
    with pytest.raises(UnreachableSpeed, match="end speed"):
        time_parameterize(q, lim, end_velocity=[3.0, 0.0])
    with pytest.raises(UnreachableSpeed, match="end speed"):
        # 1.9 rad/s is within the velocity limit but not reachable within 0.1 rad at 4 rad/s^2
        time_parameterize(np.array([[0.0, 0.0], [0.1, 0.0]]), lim, end_velocity=[1.9, 0.0])


def test_start_velocity_against_the_path_is_rejected():
    q = np.array([[0.0, 0.0], [1.0, 0.0]])
    with pytest.raises(BoundaryStateOffPath, match="start_velocity"):
        time_parameterize(q, JointLimits(np.ones(2), np.ones(2)), start_velocity=[-0.1, 0.0])


# ---------------------------------------------------------------------------------------- errors

@pytest.mark.parametrize("kwargs, error, match", [
    (dict(waypoints=np.array([[0.0, np.nan], [1.0, 1.0]])), InvalidInput, r"waypoints\[0, 1\] = nan"),
    (dict(waypoints=np.array([[0.0, 0.0]])), InvalidInput, "at least 2"),
    (dict(waypoints=np.array([[0.0, 0.0], [0.0, 0.0], [1.0, 0.0]])), InvalidInput,
     r"waypoints\[0\] and waypoints\[1\] coincide"),
    (dict(limits=lambda: JointLimits(np.array([1.0, 0.0]), np.ones(2))), InvalidInput, r"max_velocity\[1\] = 0.0 must be > 0"),
    (dict(limits=lambda: JointLimits(np.ones(2), np.array([-1.0, 1.0]))), InvalidInput, r"max_acceleration\[0\] = -1.0"),
    (dict(limits=JointLimits(np.ones(3), np.ones(3))), InvalidInput, "2 joints"),
    (dict(velocity_scaling=0.0), InvalidInput, r"velocity_scaling = 0.0 must lie in \(0, 1\]"),
    (dict(acceleration_scaling=1.01), InvalidInput, "acceleration_scaling = 1.01"),
    (dict(start_velocity=[0.1, 0.0, 0.0]), InvalidInput, "start_velocity has shape"),
    (dict(start_velocity=[np.inf, 0.0]), InvalidInput, "start_velocity"),
])
def test_invalid_input_raises_a_typed_error_naming_the_value(kwargs, error, match):
    args = dict(waypoints=np.array([[0.0, 0.0], [1.0, 0.5]]), limits=JointLimits(np.ones(2), np.ones(2)))
    args.update(kwargs)
    waypoints, limits = args.pop("waypoints"), args.pop("limits")
    with pytest.raises(error, match=match):  # bad limits are refused where they are built
        time_parameterize(waypoints, limits() if callable(limits) else limits, **args)


@pytest.mark.parametrize("kwargs, match", [
    (dict(max_speed=0.0), "max_speed = 0.0"),
    (dict(max_trans_acc=-1.0), "max_trans_acc = -1.0"),
    (dict(max_rot_vel=np.nan), "max_rot_vel = nan"),
    (dict(tcp_path_length=[0.0, 0.2, 0.1]), r"tcp_path_length\[2\] = 0.1 < tcp_path_length\[1\] = 0.2"),
])
def test_cartesian_constraint_rejects_bad_limits_naming_them(kwargs, match):
    args = dict(tcp_path_length=[0.0, 0.1, 0.2], max_speed=0.5, max_trans_vel=1.0, max_trans_acc=2.0,
                max_trans_dec=2.0, max_rot_vel=1.0)
    args.update(kwargs)
    with pytest.raises(InvalidInput, match=match):
        CartesianConstraint(**args)


def test_cartesian_constraint_of_another_path_length_is_rejected():
    cart = CartesianConstraint([0.0, 0.1, 0.2], 0.5, 1.0, 2.0, 2.0, 1.0)
    with pytest.raises(InvalidInput, match="3 values for a path of 2 waypoints"):
        time_parameterize(np.array([[0.0, 0.0], [1.0, 0.0]]), JointLimits(np.ones(2), np.ones(2)), cartesian=cart)


def test_timing_errors_carry_the_invalid_motion_plan_code():
    from industrial_motion.errors import MoveItErrorCode
    assert issubclass(UnreachableSpeed, TimingError) and UnreachableSpeed.code == MoveItErrorCode.INVALID_MOTION_PLAN


# ---------------------------------------------------------------------- Cartesian, real robot

@pytest.fixture(scope="module")
def robot():
    from industrial_motion.model.robot import load_robot, robot_paths
    return load_robot(*robot_paths())


@pytest.fixture(scope="module")
def lin(robot):
    """A 500 mm LIN of the IRB 120 along -y at x = 0.35 m, z = 0.40 m (joint path of path.py)."""
    from fixtures import irb120_lin
    return irb120_lin(robot)


def tcp_twist(robot, samples):
    from industrial_motion.model.kinematics.jacobian import jacobian_batch
    return np.einsum("kij,kj->ki", jacobian_batch(robot, samples.positions), samples.velocities)


@pytest.mark.parametrize("v", [0.1, 0.25, 0.5, 1.0])
def test_lin_cruises_at_exactly_the_commanded_speed(robot, lin, v):
    jp, _, _ = lin
    cart = CartesianConstraint.from_joint_path(jp, v, robot.cartesian_limits, robot)
    tp = time_parameterize(jp.positions, robot, cartesian=cart)
    s = assert_within_limits(tp.trajectory, robot.max_velocity, robot.max_acceleration)
    speed = np.linalg.norm(tcp_twist(robot, s)[:, :3], axis=1)
    assert speed.max() <= v * (1 + 1e-3)
    cruise = speed[(s.t > 0.35 * tp.duration) & (s.t < 0.65 * tp.duration)]
    np.testing.assert_allclose(cruise, v, rtol=1e-3)
    # the path is long enough to reach v, and the time is no longer than length / v + accel/decel phases
    assert tp.duration >= 0.5 / v


# (at 1.0 m/s the joint limits bind on this 0.15 m radius arc, so the TCP cannot cruise at v there)
@pytest.mark.parametrize("v", [0.1, 0.25, 0.5])
def test_circ_cruises_at_the_commanded_speed_along_the_arc(robot, v):
    from industrial_motion.planning.cartesian import arc_waypoints
    from industrial_motion.model.kinematics import fk, fk_batch, solve_ik
    from industrial_motion.planning.joint_path import joint_path
    q_seed = np.array([0.0, 0.2, 0.3, 0.0, 0.9, 0.0])
    start = fk(robot, q_seed)
    start[:3, 3] = [0.40, 0.15, 0.35]
    q0 = solve_ik(robot, start, q_seed)
    centre = np.array([0.40, 0.0, 0.35])
    jp = joint_path(robot, arc_waypoints(start, centre=centre, axis=np.array([0, 0, -1.0]), angle=np.pi,
                                         max_step=0.005), q0)
    tp = time_parameterize(jp.positions, robot, cartesian=CartesianConstraint.from_joint_path(
        jp, v, robot.cartesian_limits, robot))
    s = assert_within_limits(tp.trajectory, robot.max_velocity, robot.max_acceleration)
    speed = np.linalg.norm(tcp_twist(robot, s)[:, :3], axis=1)
    assert speed.max() <= v * (1 + 1e-3)
    cruise = speed[(s.t > 0.3 * tp.duration) & (s.t < 0.7 * tp.duration)]
    np.testing.assert_allclose(cruise, v, rtol=1e-3)
    radius = np.linalg.norm(fk_batch(robot, s.positions)[:, :3, 3] - centre, axis=1)
    np.testing.assert_allclose(radius, 0.15, atol=1e-5)


def test_lin_tcp_acceleration_and_rotation_speed_stay_within_cartesian_limits(robot, lin):
    from industrial_motion.model.robot import CartesianLimits
    jp, _, _ = lin
    limits = CartesianLimits(max_trans_vel=6.2, max_trans_acc=1.5, max_trans_dec=0.8, max_rot_vel=5.0)
    cart = CartesianConstraint.from_limits(jp.s, 1.0, limits, jp.angle)
    tp = time_parameterize(jp.positions, robot, cartesian=cart)
    s = sample_at_period(tp.trajectory, PERIOD)
    speed = np.linalg.norm(tcp_twist(robot, s)[:, :3], axis=1)
    tangential = np.diff(speed) / np.diff(s.t)
    assert tangential.max() <= 1.5 * (1 + 1e-3)
    assert tangential.min() >= -0.8 * (1 + 1e-3)
    assert tangential.max() >= 1.5 * 0.99 and tangential.min() <= -0.8 * 0.99  # they bind
    # a LIN with a rotation: rotation speed bound
    from industrial_motion.planning.cartesian import line_waypoints
    from industrial_motion.planning.joint_path import joint_path
    from scipy.spatial.transform import Rotation
    _, start, _ = lin
    goal = start.copy()
    goal[:3, 3] += [0.0, -0.1, 0.0]
    goal[:3, :3] = start[:3, :3] @ Rotation.from_euler("z", 1.0).as_matrix()
    jr = joint_path(robot, line_waypoints(start, goal, max_step=0.005), jp.positions[0])
    slow_rot = CartesianLimits(max_trans_vel=6.2, max_trans_acc=28.0, max_trans_dec=28.0, max_rot_vel=0.5)
    tp = time_parameterize(jr.positions, robot, cartesian=CartesianConstraint.from_limits(
        jr.s, 2.0, slow_rot, jr.angle))
    s = sample_at_period(tp.trajectory, PERIOD)
    omega = np.linalg.norm(tcp_twist(robot, s)[:, 3:], axis=1)
    assert omega.max() <= 0.5 * (1 + 1e-3)
    assert omega.max() >= 0.5 * 0.999


def test_stop_along_path_ends_at_rest_on_the_line_within_limits(robot, lin):
    from industrial_motion.model.kinematics import fk_batch
    jp, start, goal = lin
    cart = CartesianConstraint.from_limits(jp.s, 1.0, robot.cartesian_limits, jp.angle)
    tp = time_parameterize(jp.positions, robot, cartesian=cart)
    t_stop = 0.5 * tp.duration
    stop = stop_along_path(tp, t_stop)
    before = tp.trajectory.sample(t_stop)
    at = stop.sample(t_stop)
    np.testing.assert_allclose(at.positions, before.positions, atol=1e-12)
    np.testing.assert_allclose(at.velocities, before.velocities, atol=1e-12)
    s = assert_within_limits(stop, robot.max_velocity, robot.max_acceleration)
    np.testing.assert_allclose(s.velocities[-1], 0.0, atol=1e-12)
    assert stop.end_time < tp.trajectory.end_time
    p = fk_batch(robot, s.positions)[:, :3, 3]
    axis = (goal[:3, 3] - start[:3, 3]) / np.linalg.norm(goal[:3, 3] - start[:3, 3])
    rel = p - start[:3, 3]
    off_line = np.linalg.norm(rel - np.outer(rel @ axis, axis), axis=1)
    assert off_line.max() <= 1e-5  # the path tolerance of path.py (0.01 mm)
    # TCP deceleration within max_trans_dec, stop not slower than braking at max_trans_dec allows
    speed = np.linalg.norm(tcp_twist(robot, s)[:, :3], axis=1)
    assert np.min(np.diff(speed) / np.diff(s.t)) >= -robot.cartesian_limits.max_trans_dec * (1 + 1e-3)
    # fastest stop: at every instant of the stop a joint acceleration limit is (nearly) active,
    # bang-bang braking; exactly active at the grid's collocation points, within 2 % between them
    active = np.max(np.abs(s.accelerations) / robot.max_acceleration, axis=1)
    assert np.all(active[1:-1] >= 0.98), active.min()
    # holds its end after the stop
    late = stop.sample(stop.end_time + 1.0)
    np.testing.assert_allclose(late.positions, s.positions[-1:], atol=1e-12)
    np.testing.assert_array_equal(late.velocities, 0.0)


def test_stop_of_a_joint_path_is_the_fastest_within_joint_limits():
    q = np.array([[0.0, 0.0], [3.0, 0.0]])
    lim = JointLimits(np.array([2.0, 2.0]), np.array([4.0, 4.0]))
    tp = time_parameterize(q, lim)
    t = 0.5 * tp.duration  # cruising at 2 rad/s
    stop = stop_along_path(tp, t)
    assert stop.duration == pytest.approx(2.0 / 4.0, rel=2e-3)
    s = assert_within_limits(stop, lim.max_velocity, lim.max_acceleration)
    travelled = s.positions[-1, 0] - tp.trajectory.sample(t).positions[0, 0]
    assert travelled == pytest.approx(2.0 ** 2 / (2 * 4.0), rel=5e-3)


def test_stop_after_the_end_or_at_rest_holds():
    q = np.array([[0.0, 0.0], [1.0, 0.5]])
    tp = time_parameterize(q, JointLimits(np.ones(2), np.ones(2)))
    for t in (0.0, tp.duration + 1.0):
        stop = stop_along_path(tp, t)
        s = stop.sample([t, t + 1.0])
        np.testing.assert_array_equal(s.velocities, 0.0)
    np.testing.assert_allclose(stop_along_path(tp, tp.duration + 1.0).sample(0.0).positions[0], q[-1])


def test_velocity_scaling_scales_max_trans_vel_but_not_the_commanded_speed(robot, lin):
    from industrial_motion.model.robot import CartesianLimits
    jp, _, _ = lin
    limits = CartesianLimits(max_trans_vel=0.8, max_trans_acc=28.0, max_trans_dec=28.0, max_rot_vel=5.0)
    # scaled max_trans_vel 0.5 * 0.8 = 0.4 m/s binds below the commanded 1.0 m/s (the scaled joint
    # limits alone would allow about 0.67 m/s on this line)
    tp = time_parameterize(jp.positions, robot, velocity_scaling=0.5,
                           cartesian=CartesianConstraint.from_limits(jp.s, 1.0, limits, jp.angle))
    speed = np.linalg.norm(tcp_twist(robot, sample_at_period(tp.trajectory, PERIOD))[:, :3], axis=1)
    assert speed.max() == pytest.approx(0.4, rel=1e-3)
    # commanded 0.3 m/s is below the scaled 0.4 m/s: it binds unscaled
    tp = time_parameterize(jp.positions, robot, velocity_scaling=0.5,
                           cartesian=CartesianConstraint.from_limits(jp.s, 0.3, limits, jp.angle))
    speed = np.linalg.norm(tcp_twist(robot, sample_at_period(tp.trajectory, PERIOD))[:, :3], axis=1)
    assert speed.max() == pytest.approx(0.3, rel=1e-3)


def test_cartesian_constraint_from_poses_measures_path_length_and_rotation(lin):
    from industrial_motion.model.robot import CartesianLimits
    jp, _, _ = lin
    limits = CartesianLimits(max_trans_vel=2.0, max_trans_acc=28.0, max_trans_dec=28.0, max_rot_vel=5.0)
    cart = CartesianConstraint.from_poses(jp.poses, 0.5, limits)
    np.testing.assert_allclose(cart.tcp_path_length, jp.s - jp.s[0], atol=1e-9)
    np.testing.assert_allclose(cart.rotation_angle, jp.angle - jp.angle[0], atol=1e-6)
    assert cart.speed_limit == 0.5


# ---------------------------------------------------------------------- jerk-limited timing

JMAX = AMAX / 0.04
JERK_LIMITS = JointLimits(VMAX, AMAX, max_jerk=JMAX)


def assert_jerk_limited(traj, vmax, amax, jmax, period=PERIOD):
    """v / a / j within the limits at every sample, acceleration continuous (steps ≤ j·period), rest
    at both ends, and a quintic through the samples peaking within the limits between them."""
    from industrial_motion.timing.spline import QuinticSegments, peak_magnitudes
    s = sample_at_period(traj, period)
    tol = 1.0 + LIMIT_CHECK_RTOL
    assert np.all(np.abs(s.velocities) <= vmax * tol)
    assert np.all(np.abs(s.accelerations) <= amax * tol)
    assert np.all(np.abs(s.jerks) <= jmax * tol)
    steps = np.abs(np.diff(s.accelerations, axis=0))
    assert np.all(steps <= jmax * np.diff(s.t)[:, None] * tol)
    np.testing.assert_allclose(s.velocities[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(s.accelerations[[0, -1]], 0.0, atol=1e-9)
    w = s.whole_periods(period)  # the piece to an end sampled after the last cycle is never played
    quintic = QuinticSegments.from_arrays(w.t, w.positions, w.velocities, w.accelerations)
    for order, limit in ((1, vmax), (2, amax), (3, jmax)):
        assert np.all(peak_magnitudes(quintic, order) <= limit * tol), order
    return s


@pytest.mark.parametrize("seed", [0, 1, 2, 7])
def test_jerk_limited_random_paths_stay_within_v_a_j_with_continuous_acceleration(seed):
    q = random_path(seed, k=7)
    fast = time_parameterize(q, JERK_LIMITS)
    tp = time_parameterize(q, JERK_LIMITS, jerk_limited=True)
    s = assert_jerk_limited(tp.trajectory, VMAX, AMAX, JMAX)
    np.testing.assert_allclose(s.positions[-1], q[-1], atol=1e-9)
    # on the path: every sample is a point of the geometric path
    s_path = tp.trajectory.path_state(s.t)[0]
    np.testing.assert_allclose(tp.path(s_path), s.positions, atol=1e-12)
    # never faster than the acceleration-only optimum, and not much slower
    assert fast.duration <= tp.duration <= 1.25 * fast.duration
    np.testing.assert_allclose(tp.waypoints.positions, q, atol=1e-6)


def test_stranded_interval_finds_rest_at_both_ends_of_an_interval():
    # path speeds 0, 2, 2e-9, 0 rad/s: the last interval starts a rounding error above rest and ends at rest
    assert stranded_interval(np.array([0.0, 4.0, 4e-18, 0.0])) == 2
    assert stranded_interval(np.array([0.0, 4.0, 1.0, 0.0])) is None
    assert stranded_interval(np.array([0.0, 4.0, 0.0, 4.0, 0.0])) is None  # a stop at a grid point: one end moves
    with pytest.raises(UnreachableSpeed, match="grid interval 2"):
        times_from(np.array([0.0, 1.0, 2.0, 3.0]), np.array([0.0, 4.0, 4e-18, 0.0]))


def test_jerk_limited_timing_of_a_path_whose_tightened_grid_strands_the_motion():
    # seed 62 of test/bench/timing_robustness_bench.py (91 waypoints, IRB 120): the second tightening
    # round's solve ended one interval early at ṡ² = 6.7e-15 and its duration was 7.65e6 s (a 57 GiB
    # sample array, MemoryError); the stranded grid is now refined like any other that strands a motion
    sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bench"))
    from timing_robustness_bench import MODEL, random_walk
    q = random_walk(np.random.default_rng(62), MODEL.limits)
    fast = time_parameterize(q, MODEL)
    tp = time_parameterize(q, MODEL, jerk_limited=True)
    assert fast.duration <= tp.duration <= 2.0 * fast.duration, (fast.duration, tp.duration)
    assert_jerk_limited(tp.trajectory, MODEL.limits.max_velocity, MODEL.limits.max_acceleration,
                        MODEL.limits.max_jerk)


@pytest.mark.parametrize("tail", [1e-9, 1e-7, 1e-6])
def test_the_fine_interpolation_check_ignores_the_end_sampled_a_moment_after_the_last_cycle(robot, tail):
    # A duration ``tail`` s past a whole number of bus periods: the end, sampled after the last cycle,
    # made a last quintic piece of ``tail`` s, whose end states' rounding read as a jerk thousands of
    # times the limit, and the fine-interpolation check stretched the motion (3328x for 1e-9 s; a 2.2 s
    # PTP of the demo became 73 s, 1 of 300 OMPL paths). The server never plays that piece.
    from industrial_motion.timing.jerk import _fine_interpolation_stretch
    lim = robot.limits
    q = np.array([[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], [0.5, -0.3, 0.4, 0.2, -0.6, 0.8]])
    traj = time_parameterize(q, robot, jerk_limited=True).trajectory
    stretch = (np.ceil(traj.duration / 1e-3) * 1e-3 + tail) / (traj.duration / traj.stretch)
    out = _fine_interpolation_stretch(traj.with_stretch(stretch), lim.max_velocity, lim.max_acceleration,
                                      lim.max_jerk)
    assert out.stretch <= stretch * 1.01, (stretch, out.stretch)
    assert_jerk_limited(out, lim.max_velocity, lim.max_acceleration, lim.max_jerk)


def test_jerk_limited_timing_is_rest_to_rest_and_needs_jerk_limits():
    q = random_path(3, k=4)
    with pytest.raises(InvalidInput, match="rest to rest"):
        time_parameterize(q, JERK_LIMITS, start_velocity=np.full(6, 0.01), jerk_limited=True)
    with pytest.raises(InvalidInput, match="max_jerk"):
        time_parameterize(q, LIMITS, jerk_limited=True)


def test_stop_of_a_jerk_limited_motion_ends_at_rest_on_the_path_within_limits():
    q = random_path(5, k=6)
    tp = time_parameterize(q, JERK_LIMITS, jerk_limited=True)
    for t in np.linspace(0.0, tp.duration, 7):
        stop = stop_along_path(tp, t)
        s = assert_within_limits(stop, VMAX, AMAX)
        np.testing.assert_allclose(s.velocities[-1], 0.0, atol=1e-12)
        np.testing.assert_allclose(tp.path(stop.path_state(s.t)[0]), s.positions, atol=1e-12)
        np.testing.assert_allclose(s.positions[0], tp.trajectory.sample(t).positions[0], atol=1e-9)


# (at 1.0 m/s the 0.5 m line is mostly ramps: the jerk-limited ones leave no cruise at mid-path)
@pytest.mark.parametrize("v", [0.1, 0.25, 0.5])
def test_jerk_limited_lin_cruises_at_the_commanded_speed(robot, lin, v):
    jp, _, _ = lin
    cart = CartesianConstraint.from_joint_path(jp, v, robot.cartesian_limits, robot)
    tp = time_parameterize(jp.positions, robot, cartesian=cart, jerk_limited=True)
    limits = robot.limits
    s = assert_jerk_limited(tp.trajectory, limits.max_velocity, limits.max_acceleration, limits.max_jerk)
    speed = np.linalg.norm(tcp_twist(robot, s)[:, :3], axis=1)
    assert speed.max() <= v * (1 + 1e-3)
    cruise = speed[(s.t > 0.35 * tp.duration) & (s.t < 0.65 * tp.duration)]
    np.testing.assert_allclose(cruise, v, rtol=1e-3)


@pytest.mark.parametrize("seed", [0, 3])
def test_warm_started_solves_equal_a_solve_from_scratch_as_interval_scales_fall(seed):
    """FastestTiming (the jerk-limited timing's rounds) reuses the previous solve's rows, controllable sets,
    forward pass and verification; each result is the one solve_fastest finds from scratch."""
    from industrial_motion.timing.constraints import JointAccelerationConstraint, JointVelocityConstraint
    from industrial_motion.timing.grid import make_grid
    from industrial_motion.timing.topp import FastestTiming, solve_fastest
    q = random_path(seed, k=9)
    path = GeometricPath(q)
    constraints = [JointVelocityConstraint(VMAX), JointAccelerationConstraint(AMAX)]
    grid = make_grid(path.knots, 200)[0]
    warm = FastestTiming(path, constraints, grid)
    rng = np.random.default_rng(seed)
    scale = None
    for _ in range(4):
        got, cold = warm.solve(scale), solve_fastest(path, constraints, grid, scale=scale)
        np.testing.assert_array_equal(got.x, cold.x)
        np.testing.assert_array_equal(got.u, cold.u)
        np.testing.assert_array_equal(got.scale, cold.scale)
        # the next round tightens a random stretch of intervals, as a window of the moving average does
        factor = np.ones(grid.shape[0] - 1)
        lo = int(rng.integers(0, grid.shape[0] - 40))
        factor[lo:lo + int(rng.integers(5, 40))] = rng.uniform(0.5, 0.99)
        scale = got.scale * factor


def test_a_narrow_jerk_peak_between_the_rounds_samples_is_tightened_locally_not_by_a_uniform_stretch():
    """A waypoint 0.2 mrad after another makes a knot interval whose q''' peaks far above its neighbours',
    a peak narrower than the 1 ms samples of the tightening rounds; the 0.25 ms verification finds it, and
    rounds of its own take it on there (the final uniform stretch alone paid for one such peak with 5x the
    duration of a 3 s sequence; here 7.5x the path without the extra waypoint, now 1.45x: the spline's q‴ peak is
    real, and ṡ must fall by its cube root where it lies)."""
    q = random_path(5, k=6)
    d = q[3] - q[2]
    near = np.insert(q, 3, q[2] + 2e-4 * d / np.linalg.norm(d), axis=0)
    plain = time_parameterize(q, JERK_LIMITS, jerk_limited=True)
    tp = time_parameterize(near, JERK_LIMITS, jerk_limited=True)
    assert_jerk_limited(tp.trajectory, VMAX, AMAX, JMAX)
    assert tp.duration <= 1.6 * plain.duration
