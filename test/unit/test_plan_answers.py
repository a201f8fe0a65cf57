"""The planner's answers to requests it cannot honour as given: malformed fields are rejected with their
code and a message naming the field; speeds the limits cap are planned slower with a warning that
states the achieved peak (the rule of srv/PlanMotion.srv, planning/plan_summary.py)."""
import numpy as np
import pytest
from sensor_msgs.msg import JointState

from industrial_motion.errors import InvalidInput, MoveItErrorCode
from industrial_motion.model.kinematics import fk, fk_batch
from industrial_motion.model.robot import load_robot_by_name
from industrial_motion.planning.collision import CollisionScene
from industrial_motion.planning.generators import (AuxMode, InvalidMotionRequest, MotionRequest, MotionType,
                                                    PlannerConfig, make_generators)
from industrial_motion.ros.conversions import ordered_positions

Q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.0])


@pytest.fixture(scope="module")
def setup():
    model = load_robot_by_name("irb120")
    return model, make_generators(model, CollisionScene(model), PlannerConfig())


def lin(gens, model, offset, speed, velocity_scaling=0.0):
    goal = fk(model, Q0)
    goal[:3, 3] += offset
    return gens[MotionType.LIN].generate(MotionRequest(MotionType.LIN, Q0, base_M_goal=goal, tcp_speed=speed,
                                                       velocity_scaling=velocity_scaling))


def measured_peak_speed(model, plan):
    p = fk_batch(model, plan.trajectory.positions)[:, :3, 3]
    return np.max(np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(plan.trajectory.times))


def test_a_lin_within_the_limits_has_no_warning_and_reports_its_length_and_speed(setup):
    model, gens = setup
    plan = lin(gens, model, [0.0, 0.2, 0.0], 0.3)
    assert plan.warnings == ()
    assert plan.path_length == pytest.approx(0.2, rel=1e-3)
    assert plan.max_tcp_speed == pytest.approx(0.3, rel=0.01)


def test_a_speed_above_the_cartesian_limit_is_capped_and_the_joint_that_caps_it_is_named(setup):
    model, gens = setup
    plan = lin(gens, model, [0.0, 0.25, -0.1], 10.0, velocity_scaling=0.1)
    vmax = model.cartesian_limits.max_trans_vel
    assert any(f"above cartesian_limits.max_trans_vel {vmax:g} m/s: capped to {vmax:g}" in w for w in plan.warnings)
    # At 10 % of their velocity limits the joints cannot carry the TCP at 6.2 m/s on this line: the binding
    # joint is named and the achieved peak stated (the one measured here from the trajectory).
    cap = [w for w in plan.warnings if w.startswith("TCP speed limited by joint_")]
    assert len(cap) == 1, plan.warnings
    assert f"achieved peak {plan.max_tcp_speed:.4g} m/s" in cap[0]
    assert plan.max_tcp_speed == pytest.approx(measured_peak_speed(model, plan), rel=1e-9)
    assert plan.max_tcp_speed < vmax


def test_a_line_too_short_for_its_speed_says_so_with_the_achieved_peak(setup):
    model, gens = setup
    plan = lin(gens, model, [0.0, 0.004, 0.0], 1.0)
    assert len(plan.warnings) == 1, plan.warnings
    assert "acceleration and jerk limits (joint or Cartesian) over the 0.004 m path" in plan.warnings[0]
    assert plan.max_tcp_speed < 0.99


def test_ptp_has_no_speed_rule_but_reports_its_peak_tcp_speed(setup):
    model, gens = setup
    plan = gens[MotionType.PTP].generate(MotionRequest(MotionType.PTP, Q0,
                                                       goal_position=np.array([0.5, 0.3, -0.2, 0.3, 0.8, 0.2])))
    assert plan.warnings == ()
    assert plan.max_tcp_speed == pytest.approx(measured_peak_speed(model, plan), rel=1e-9)
    assert plan.path_length > 0.1


def test_circ_without_an_auxiliary_point_is_rejected_as_absent(setup):
    model, gens = setup
    goal = fk(model, Q0)
    goal[:3, 3] += [0.0, -0.15, 0.1]
    with pytest.raises(InvalidMotionRequest) as info:
        gens[MotionType.CIRC].generate(MotionRequest(MotionType.CIRC, Q0, base_M_goal=goal))
    assert info.value.code == MoveItErrorCode.INVALID_GOAL_CONSTRAINTS
    assert "needs an auxiliary point and none was given" in str(info.value)


@pytest.mark.parametrize("motion", [MotionType.PTP, MotionType.LIN])
def test_an_auxiliary_point_on_a_ptp_or_lin_is_rejected(setup, motion):
    model, gens = setup
    with pytest.raises(InvalidMotionRequest, match=f"circ_aux_point is given for a {motion.name} motion"):
        gens[motion].generate(MotionRequest(motion, Q0, base_M_goal=fk(model, Q0 + 0.1),
                                            aux_point=np.zeros(3), aux_mode=AuxMode.INTERIM))


def test_a_joint_state_with_fewer_positions_than_names_is_rejected_naming_the_field():
    msg = JointState(name=[f"joint_{i}" for i in range(1, 7)], position=[0.0] * 5)
    with pytest.raises(InvalidInput, match=r"start_state.position has 5 values for 6 names"):
        ordered_positions(msg, msg.name, "start_state")


def test_a_joint_state_with_a_repeated_name_is_rejected():
    msg = JointState(name=["joint_1", "joint_1"], position=[0.0, 0.1])
    with pytest.raises(InvalidInput, match=r"start_state.name\[1\] 'joint_1' repeats start_state.name\[0\]"):
        ordered_positions(msg, ["joint_1"], "start_state")


def test_a_joint_state_without_velocities_gives_zero_velocities():
    msg = JointState(name=["joint_2", "joint_1"], position=[0.2, 0.1])
    q, qd = ordered_positions(msg, ["joint_1", "joint_2"])
    assert q.tolist() == [0.1, 0.2] and qd.tolist() == [0.0, 0.0]
