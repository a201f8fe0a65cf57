"""Message <-> core conversions and the one error mapping (message classes only, no ROS master)."""
import dataclasses
import numpy as np
import pytest
import rospy

from industrial_motion.execution.goal import SetpointRows
from industrial_motion.errors import FollowJointTrajectoryErrorCode, MoveItErrorCode, TrajectoryRejected, UnreachablePose
from industrial_motion.hardware.interface import HardwareStatusData
from industrial_motion.msg import FollowJointTrajectoryGoal, JointTolerance
from industrial_motion.model.rotations import rpy_matrix
from industrial_motion.ros.conversions import (chunk_from_msg, chunk_to_msg, goal_from_msg, matrix_from_pose,
                                               pose_from_matrix, status_to_msg,
                                               trajectory_from_msg, trajectory_to_msg)
from industrial_motion.ros.error_codes import plan_error, trajectory_result
from industrial_motion.timing.trajectory import JointTrajectory
from trajectory_msgs.msg import JointTrajectoryPoint


def _elementary(axis, angle):
    """Rotation about a coordinate axis, written out (the oracle: no library code)."""
    c, s = np.cos(angle), np.sin(angle)
    return {"x": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _rodrigues(axis, angle):
    """Rotation matrix of a unit axis and an angle (Rodrigues' formula), and its quaternion (x, y, z, w)."""
    u = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    r = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    return r, np.append(u * np.sin(angle / 2), np.cos(angle / 2))


@pytest.mark.parametrize("rpy", [(0, 0, 0), (np.pi, 0, 0), (0.3, -1.2, 2.9), (np.pi, 0.0, np.pi / 2), (0, np.pi, 0)])
def test_urdf_rpy_is_fixed_axis_x_then_y_then_z(rpy):
    roll, pitch, yaw = rpy
    expected = _elementary("z", yaw) @ _elementary("y", pitch) @ _elementary("x", roll)
    np.testing.assert_allclose(rpy_matrix(*rpy), expected, atol=1e-12)


@pytest.mark.parametrize("axis, angle", [((0, 0, 1), 0.0), ((1, 0, 0), np.pi), ((0.3, -0.5, 0.8), 2.9),
                                         ((1, 1, 0), np.pi / 2), ((0, 1, 0), 1e-7), ((-0.2, 0.1, 0.9), 3.1)])
def test_pose_message_carries_the_quaternion_x_y_z_w_of_the_matrix(axis, angle):
    r, q = _rodrigues(axis, angle)
    m = np.eye(4)
    m[:3, :3] = r
    m[:3, 3] = [0.1, -0.2, 0.3]
    pose = pose_from_matrix(m)
    got = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w])
    sign = 1.0 if got @ q >= 0 else -1.0  # q and -q are the same rotation
    np.testing.assert_allclose(sign * got, q, atol=1e-12)
    assert (pose.position.x, pose.position.y, pose.position.z) == (0.1, -0.2, 0.3)
    np.testing.assert_allclose(matrix_from_pose(pose), m, atol=1e-12)


def test_a_non_unit_quaternion_in_a_pose_message_is_normalised():
    r, q = _rodrigues((0.3, -0.5, 0.8), 1.1)
    pose = pose_from_matrix(np.eye(4))
    pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w = 2.5 * q
    np.testing.assert_allclose(matrix_from_pose(pose)[:3, :3], r, atol=1e-12)


def test_zero_quaternion_is_rejected():
    pose = pose_from_matrix(np.eye(4))
    pose.orientation.w = 0.0
    with pytest.raises(ValueError, match="quaternion"):
        matrix_from_pose(pose)


def test_trajectory_round_trip():
    t = np.array([0.0, 0.5, 1.25])
    p, v, a = np.arange(6.).reshape(3, 2), np.ones((3, 2)), -np.ones((3, 2))
    traj = JointTrajectory(("a", "b"), t, p, v, a)
    back = trajectory_from_msg(trajectory_to_msg(traj))
    for x, y in ((back.times, t), (back.positions, p), (back.velocities, v), (back.accelerations, a)):
        np.testing.assert_allclose(x, y)
    assert back.joint_names == ("a", "b")


def test_goal_keeps_malformed_points_for_the_controller_to_reject():
    goal = FollowJointTrajectoryGoal()
    goal.trajectory.joint_names = ["a", "b"]
    goal.trajectory.points = [JointTrajectoryPoint(positions=[1.0], time_from_start=rospy.Duration(1.0))]
    goal.path_tolerance = [JointTolerance(name="a", position=0.2)]
    goal.goal_time_tolerance = rospy.Duration(0.3)
    core = goal_from_msg(goal, None)
    assert core.points[0].positions == (1.0,) and core.points[0].velocities == ()
    assert core.path_tolerance[0].position == 0.2 and core.goal_time_tolerance == pytest.approx(0.3)


def test_chunk_round_trip_row_major():
    rows = SetpointRows(7, 1234, np.arange(12.).reshape(4, 3), np.ones((4, 3)), np.zeros((4, 3)))
    msg = chunk_to_msg(rows, ("x", "y", "z"), 0.001, stamp=rospy.Time(1))
    back = chunk_from_msg(msg)
    assert (back.trajectory_id, back.first_cycle, back.period, back.joint_names) == (7, 1234, 0.001, ("x", "y", "z"))
    np.testing.assert_array_equal(back.positions, rows.positions)
    msg.velocities = msg.velocities[:-1]
    with pytest.raises(ValueError, match="velocities has 11 values"):
        chunk_from_msg(msg)


def test_status_message_carries_every_field():
    st = HardwareStatusData(stamp=12.5, hardware="sim", cycle=99, period=0.001, buffer_depth=5, underrun=True,
                            underrun_count=2, joint_names=("a",), drive_states=("OPERATION_ENABLED",),
                            drive_error_codes=(0,), slave_al_states=(8,), slave_al_status_codes=(0,))
    msg = status_to_msg(st)
    assert (msg.cycle, msg.buffer_depth, msg.underrun, msg.underrun_count) == (99, 5, True, 2)
    assert msg.header.stamp.to_sec() == pytest.approx(12.5) and list(msg.slave_al_states) == [8]


def test_status_message_has_every_dataclass_field_with_its_value():
    st = HardwareStatusData(stamp=1.0, hardware="ethercat", cycle=7, cycle_offset=-3, started_trajectory_ids=(4, 5),
                            started_first_cycles=(100, 200), started_cycles=(103, 260), delivery_margin_min=-60,
                            delivery_margin_last=290, gaps_over_2ms=11, gaps_over_10ms=2, longest_gap=0.0215,
                            joint_names=("a", "b"), position=(0.25, -1.5))
    msg = status_to_msg(st)
    for f in dataclasses.fields(HardwareStatusData):
        if f.name == "stamp":
            continue
        value = getattr(msg, f.name)
        expected = getattr(st, f.name)
        if isinstance(expected, tuple):
            assert list(value) == list(expected), f.name
        else:
            assert value == expected, f.name


def test_error_mapping_uses_the_codes_the_exceptions_carry():
    code, text = plan_error(UnreachablePose("waypoint 3 has no IK solution"))
    assert code == MoveItErrorCode.NO_IK_SOLUTION and "waypoint 3" in text
    result = trajectory_result(TrajectoryRejected("joint_names[0] 'x'", FollowJointTrajectoryErrorCode.INVALID_JOINTS))
    assert result.error_code == FollowJointTrajectoryErrorCode.INVALID_JOINTS and "'x'" in result.error_string


def test_status_positions_are_reordered_to_the_joint_names_and_absent_when_not_reported():
    from industrial_motion.ros.conversions import status_positions

    msg = status_to_msg(HardwareStatusData(stamp=1.0, hardware="ethercat", cycle=7, joint_names=("b", "a"),
                                           position=(2.0, 1.0)))
    np.testing.assert_array_equal(status_positions(msg, ["a", "b"]), [1.0, 2.0])
    assert status_positions(msg, ["a", "c"]) is None                       # a joint it does not report
    assert status_positions(status_to_msg(HardwareStatusData(joint_names=("a",))), ["a"]) is None  # no positions
