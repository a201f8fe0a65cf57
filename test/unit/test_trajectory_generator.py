"""PTP / LIN / CIRC generators (template method): plans end at the goal, follow the geometry, errors carry codes."""
import numpy as np
import pytest

from industrial_motion.planning.cartesian import LineSegment, circle_through
from industrial_motion.planning.collision import CollisionScene
from industrial_motion.errors import MotionError, MoveItErrorCode
from industrial_motion.model.kinematics import fk, fk_batch
from industrial_motion.planning.ompl_planner import StartOutOfLimits
from industrial_motion.model.robot import load_robot_by_name
from industrial_motion.timing.spline import QuinticSegments
from industrial_motion.timing.trajectory import sample_at_period
from industrial_motion.planning.generators import (AuxMode, InvalidMotionRequest, MotionRequest, MotionType,
                                                    PlannerConfig, make_generators)

Q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.0])


@pytest.fixture(scope="module")
def setup():
    model = load_robot_by_name("irb120")
    scene = CollisionScene(model)
    return model, make_generators(model, scene, PlannerConfig())


def executed_tcp(model, plan):
    """TCP positions of the quintic fine interpolation of the plan at 1 kHz (what the server plays)."""
    samples = sample_at_period(QuinticSegments.from_waypoints(plan.trajectory), 0.001)
    return fk_batch(model, samples.positions)[:, :3, 3], samples


def test_lin_plan_ends_at_the_goal_and_its_fine_interpolation_stays_on_the_line(setup):
    model, gens = setup
    start = fk(model, Q0)
    goal = start.copy()
    goal[:3, 3] += [0.05, 0.15, -0.1]
    plan = gens[MotionType.LIN].generate(MotionRequest(MotionType.LIN, Q0, base_M_goal=goal, tcp_speed=0.3))
    np.testing.assert_allclose(plan.trajectory.positions[0], Q0, atol=1e-12)
    end = fk(model, plan.trajectory.positions[-1])
    np.testing.assert_allclose(end, goal, atol=1e-6)
    tcp, samples = executed_tcp(model, plan)
    line = LineSegment(start[:3, 3], goal[:3, 3], float(np.linalg.norm(goal[:3, 3] - start[:3, 3])))
    assert np.max(line.distance(tcp)) < 1e-4
    # TCP speed never above the commanded 0.3 m/s (+ interpolation overshoot) and reached in the cruise.
    speed = np.linalg.norm(np.diff(tcp, axis=0), axis=1) / 0.001
    assert 0.29 < np.max(speed) < 0.3 * 1.01
    assert plan.duration == pytest.approx(plan.trajectory.times[-1])
    assert np.all(np.abs(samples.velocities) <= model.max_velocity * 1.02)


def test_circ_plan_follows_the_arc_through_the_interim_point(setup):
    model, gens = setup
    start = fk(model, Q0)
    goal = start.copy()
    goal[:3, 3] += [0.0, -0.15, 0.1]
    interim = start[:3, 3] + [0.0, -0.05, 0.1]
    plan = gens[MotionType.CIRC].generate(MotionRequest(MotionType.CIRC, Q0, base_M_goal=goal, aux_point=interim,
                                                        aux_mode=AuxMode.INTERIM, tcp_speed=0.3))
    tcp, _ = executed_tcp(model, plan)
    arc = circle_through(start[:3, 3], interim, goal[:3, 3])
    assert np.max(arc.distance(tcp)) < 1e-4
    np.testing.assert_allclose(fk(model, plan.trajectory.positions[-1]), goal, atol=1e-6)
    # The interim point is on the executed path.
    assert np.min(np.linalg.norm(tcp - interim, axis=1)) < 1e-3


def test_ptp_joint_goal_is_reached_within_joint_limits(setup):
    model, gens = setup
    goal_q = np.array([0.5, 0.3, -0.2, 0.3, 0.8, 0.2])
    plan = gens[MotionType.PTP].generate(MotionRequest(MotionType.PTP, Q0, goal_position=goal_q,
                                                       velocity_scaling=0.5))
    np.testing.assert_allclose(plan.trajectory.positions[-1], goal_q, atol=1e-9)
    _, samples = executed_tcp(model, plan)
    assert np.all(np.abs(samples.velocities) <= 0.5 * model.max_velocity * 1.02)
    assert len(plan.tcp_poses) == len(plan.trajectory.times)


def test_ptp_to_the_start_state_is_a_one_point_plan(setup):
    _, gens = setup
    plan = gens[MotionType.PTP].generate(MotionRequest(MotionType.PTP, Q0, goal_position=Q0.copy()))
    assert len(plan.trajectory.times) == 1 and plan.duration == 0.0


@pytest.mark.parametrize("request_fields, error, code, words", [
    (dict(motion_type=MotionType.CIRC, goal_position=np.array([0.1, 0, 0, 0, 0.5, 0])), InvalidMotionRequest,
     MoveItErrorCode.INVALID_GOAL_CONSTRAINTS, "circ_aux_point"),
    (dict(motion_type=MotionType.LIN, goal_position=np.array([0.1, 0, 0, 0, 0.5, 0]), velocity_scaling=1.5),
     InvalidMotionRequest, MoveItErrorCode.INVALID_GOAL_CONSTRAINTS, "velocity_scaling = 1.5"),
    (dict(motion_type=MotionType.LIN, goal_position=np.array([0.1, 0, 0, 0, 0.5, 0]), tcp_speed=-1.0),
     InvalidMotionRequest, MoveItErrorCode.INVALID_GOAL_CONSTRAINTS, "tcp_speed"),
    (dict(motion_type=MotionType.LIN), InvalidMotionRequest, MoveItErrorCode.INVALID_GOAL_CONSTRAINTS,
     "exactly one goal"),
    (dict(motion_type=MotionType.PTP, start_position=np.array([5.0, 0, 0, 0, 0, 0]),
          goal_position=np.zeros(6)), StartOutOfLimits, MoveItErrorCode.INVALID_ROBOT_STATE, "joint_1 = 5"),
])
def test_invalid_requests_are_rejected_before_planning_with_their_code(setup, request_fields, error, code, words):
    _, gens = setup
    fields = dict(start_position=Q0)
    fields.update(request_fields)
    with pytest.raises(error) as info:
        gens[fields["motion_type"]].generate(MotionRequest(**fields))
    assert info.value.code == code and words in str(info.value)


def test_lin_out_of_reach_fails_with_no_ik_solution(setup):
    model, gens = setup
    goal = fk(model, Q0)
    goal[:3, 3] = [1.5, 0.0, 0.5]
    with pytest.raises(MotionError) as info:
        gens[MotionType.LIN].generate(MotionRequest(MotionType.LIN, Q0, base_M_goal=goal))
    assert info.value.code == MoveItErrorCode.NO_IK_SOLUTION


def test_ptp_to_a_pose_goal_ends_at_that_pose(setup):
    model, gens = setup
    goal_q = np.array([0.4, 0.2, 0.1, -0.3, 0.7, 0.5])
    goal = fk(model, goal_q)
    plan = gens[MotionType.PTP].generate(MotionRequest(MotionType.PTP, Q0, base_M_goal=goal))
    np.testing.assert_allclose(fk(model, plan.trajectory.positions[-1]), goal, atol=1e-6)


def test_a_requested_planner_that_was_not_needed_is_named_in_the_detail(setup):
    # A collision-free direct joint segment is taken as it is: the requested sampling planner never runs.
    model, gens = setup
    plan = gens[MotionType.PTP].generate(MotionRequest(MotionType.PTP, Q0, goal_position=Q0 + 0.2,
                                                       planner_id="RRTstar"))
    assert "planner straight (the direct joint segment is collision-free: planner_id 'RRTstar' was not run)" \
        in plan.detail
