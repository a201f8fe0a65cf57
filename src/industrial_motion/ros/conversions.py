"""Conversions between ROS messages and the core dataclasses (the only place that knows both).

Message field names follow trajectory_msgs, geometry_msgs, sensor_msgs and this package's
msg/SetpointChunk.msg, msg/HardwareStatus.msg, action/FollowJointTrajectory.action.
"""
import numpy as np
import rospy
from geometry_msgs.msg import Point, Pose, PoseArray, Quaternion
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg
from trajectory_msgs.msg import JointTrajectoryPoint

from industrial_motion.execution.goal import GoalPoint, JointToleranceSpec, SetpointRows, TrajectoryGoal
from industrial_motion.errors import InvalidInput
from industrial_motion.hardware.interface import HardwareStatusData, JointStateData, SetpointChunkData
from industrial_motion.model.rotations import matrix_from_quaternion, quaternion_from_matrix
from industrial_motion.msg import HardwareStatus, SetpointChunk
from industrial_motion.timing.trajectory import JointTrajectory

def matrix_from_pose(pose):
    """(4, 4) homogeneous matrix of a geometry_msgs/Pose (m)."""
    m = np.eye(4)
    o = pose.orientation
    m[:3, :3] = matrix_from_quaternion((o.x, o.y, o.z, o.w))
    m[:3, 3] = (pose.position.x, pose.position.y, pose.position.z)
    if not np.all(np.isfinite(m)):
        raise InvalidInput(f"pose position ({pose.position.x}, {pose.position.y}, {pose.position.z}) is not finite")
    return m


def pose_from_matrix(a_M_b):
    """geometry_msgs/Pose of a (4, 4) homogeneous matrix."""
    a_M_b = np.asarray(a_M_b, dtype=float)
    q = quaternion_from_matrix(a_M_b[:3, :3])
    return Pose(Point(*a_M_b[:3, 3]), Quaternion(*q))


def pose_array_from_matrices(poses, frame_id):
    """geometry_msgs/PoseArray of (N, 4, 4) poses."""
    msg = PoseArray()
    msg.header.frame_id = frame_id
    msg.poses = [pose_from_matrix(p) for p in poses]
    return msg


# ---------------------------------------------------------------------------- trajectories
def trajectory_to_msg(traj: JointTrajectory, stamp=None):
    """trajectory_msgs/JointTrajectory of a core JointTrajectory (header.stamp 0 = start now)."""
    msg = JointTrajectoryMsg()
    msg.header.stamp = stamp if stamp is not None else rospy.Time(0)
    msg.joint_names = list(traj.joint_names)
    ns = np.round(np.asarray(traj.times, dtype=float) * 1e9).astype(np.int64)
    secs, nsecs = np.divmod(ns, 1_000_000_000)
    msg.points = [JointTrajectoryPoint(positions=p, velocities=v, accelerations=a, time_from_start=rospy.Duration(s, n))
                  for s, n, p, v, a in zip(secs.tolist(), nsecs.tolist(), traj.positions.tolist(),
                                           traj.velocities.tolist(), traj.accelerations.tolist())]
    return msg


def trajectory_from_msg(msg):
    """Core JointTrajectory of a trajectory_msgs/JointTrajectory with pos/vel/acc on every point.

    Raises
    ------
    InvalidInput
        When a point lacks velocities/accelerations or the sizes/times are inconsistent.
    """
    n = len(msg.joint_names)
    k = len(msg.points)
    pos, vel, acc = np.zeros((k, n)), np.zeros((k, n)), np.zeros((k, n))
    for i, pt in enumerate(msg.points):
        for name, src, dst in (("positions", pt.positions, pos), ("velocities", pt.velocities, vel),
                               ("accelerations", pt.accelerations, acc)):
            if len(src) != n:
                raise InvalidInput(f"trajectory.points[{i}].{name} has {len(src)} values, expected {n}")
            dst[i] = src
    times = np.array([pt.time_from_start.to_sec() for pt in msg.points])
    return JointTrajectory(tuple(msg.joint_names), times, pos, vel, acc)


def goal_from_msg(goal, start_time):
    """Core TrajectoryGoal of a FollowJointTrajectoryGoal (or of a bare JointTrajectory message).

    Parameters
    ----------
    goal : FollowJointTrajectoryGoal or trajectory_msgs/JointTrajectory
    start_time : float or None, s on the controller clock: header.stamp converted by the caller
        (None when header.stamp is 0 = now).
    """
    traj = goal.trajectory if hasattr(goal, "trajectory") else goal
    points = tuple(GoalPoint(pt.time_from_start.to_sec(), tuple(pt.positions), tuple(pt.velocities),
                             tuple(pt.accelerations)) for pt in traj.points)

    def tolerances(items):
        return tuple(JointToleranceSpec(t.name, t.position, t.velocity, t.acceleration) for t in items)

    if hasattr(goal, "trajectory"):
        return TrajectoryGoal(tuple(traj.joint_names), points, start_time, tolerances(goal.path_tolerance),
                              tolerances(goal.goal_tolerance), goal.goal_time_tolerance.to_sec())
    return TrajectoryGoal(tuple(traj.joint_names), points, start_time)


def point_msg(position, velocity=None, acceleration=None, time_from_start=0.0):
    """trajectory_msgs/JointTrajectoryPoint of (n,) arrays."""
    return JointTrajectoryPoint(positions=list(position), velocities=[] if velocity is None else list(velocity),
                                accelerations=[] if acceleration is None else list(acceleration),
                                time_from_start=rospy.Duration.from_sec(time_from_start))


# ---------------------------------------------------------------------------- bridge
def chunk_to_msg(rows: SetpointRows, joint_names, period, stamp=None):
    """msg/SetpointChunk of controller rows (positions, velocities, accelerations row-major)."""
    msg = SetpointChunk()
    msg.header.stamp = stamp if stamp is not None else rospy.Time.now()
    msg.trajectory_id = int(rows.trajectory_id)
    msg.first_cycle = int(rows.first_cycle)
    msg.period = float(period)
    msg.joint_names = list(joint_names)
    msg.num_cycles = int(rows.positions.shape[0])
    msg.positions = rows.positions.ravel().tolist()
    msg.velocities = rows.velocities.ravel().tolist()
    msg.accelerations = rows.accelerations.ravel().tolist()
    return msg


def chunk_from_msg(msg) -> SetpointChunkData:
    """SetpointChunkData of a msg/SetpointChunk.

    Raises
    ------
    InvalidInput
        When the flat arrays do not have num_cycles x len(joint_names) values.
    """
    n = len(msg.joint_names)
    m = int(msg.num_cycles)

    def rows(name, flat, optional):
        if optional and len(flat) == 0:
            return None
        if len(flat) != m * n:
            raise InvalidInput(f"SetpointChunk.{name} has {len(flat)} values, expected num_cycles x "
                               f"len(joint_names) = {m} x {n}")
        return np.asarray(flat, dtype=float).reshape(m, n)

    return SetpointChunkData(int(msg.trajectory_id), int(msg.first_cycle), float(msg.period),
                             tuple(msg.joint_names), rows("positions", msg.positions, False),
                             rows("velocities", msg.velocities, True),
                             rows("accelerations", msg.accelerations, True))


def status_to_msg(status: HardwareStatusData):
    """msg/HardwareStatus of a HardwareStatusData (header.stamp = status.stamp)."""
    msg = HardwareStatus()
    msg.header.stamp = rospy.Time.from_sec(status.stamp)
    for name in ("hardware", "cycle", "period", "buffer_depth", "trajectory_id", "moving", "underrun",
                 "underrun_count", "fault", "fault_message", "lost_frames", "deadline_misses",
                 "cycle_period_mean", "cycle_period_p99", "cycle_period_max", "cycle_jitter_max",
                 "cycle_offset", "delivery_margin_min", "delivery_margin_last", "gaps_over_2ms", "gaps_over_10ms",
                 "longest_gap"):
        setattr(msg, name, getattr(status, name))
    msg.joint_names = list(status.joint_names)
    msg.position = [float(v) for v in status.position]
    msg.drive_states = list(status.drive_states)
    msg.drive_error_codes = [int(c) for c in status.drive_error_codes]
    msg.slave_al_states = bytes(int(c) for c in status.slave_al_states)
    msg.slave_al_status_codes = [int(c) for c in status.slave_al_status_codes]
    msg.started_trajectory_ids = [int(c) for c in status.started_trajectory_ids]
    msg.started_first_cycles = [int(c) for c in status.started_first_cycles]
    msg.started_cycles = [int(c) for c in status.started_cycles]
    return msg


def joint_state_to_msg(state: JointStateData):
    """sensor_msgs/JointState of measured JointStateData."""
    msg = JointState()
    msg.header.stamp = rospy.Time.from_sec(state.stamp)
    msg.name = list(state.joint_names)
    msg.position = state.position.tolist()
    msg.velocity = state.velocity.tolist()
    msg.effort = state.effort.tolist()
    return msg


def ordered_positions(msg, joint_names, field="joint_states"):
    """(n,) positions and velocities of ``joint_names`` from a sensor_msgs/JointState.

    ``velocity`` may be empty (zeros are returned); ``position`` must have one value per name.
    ``field`` names the message in error messages (e.g. "start_state").

    Raises
    ------
    InvalidInput
        When a joint is missing, a name repeats, or position/velocity do not have one value per name.
    """
    names = list(msg.name)
    if len(msg.position) != len(names):
        raise InvalidInput(f"{field}.position has {len(msg.position)} values for {len(names)} names {names}")
    if len(msg.velocity) not in (0, len(names)):
        raise InvalidInput(f"{field}.velocity has {len(msg.velocity)} values for {len(names)} names "
                           f"(give one per name or none)")
    index = {}
    for i, name in enumerate(names):
        if name in index:
            raise InvalidInput(f"{field}.name[{i}] '{name}' repeats {field}.name[{index[name]}]")
        index[name] = i
    missing = [name for name in joint_names if name not in index]
    if missing:
        raise InvalidInput(f"{field} lacks joints {missing} (has {names})")
    idx = [index[name] for name in joint_names]
    q = np.asarray(msg.position, dtype=float)[idx]
    qd = np.asarray(msg.velocity, dtype=float)[idx] if len(msg.velocity) else np.zeros(len(idx))
    return q, qd


def status_positions(status, joint_names):
    """(n,) positions of ``joint_names`` that a msg/HardwareStatus reports measured in its ``cycle`` (rad), or
    None when it carries none (``position`` empty: hardware that does not report them) or lacks a joint."""
    names = list(status.joint_names)
    if not len(status.position) or len(status.position) != len(names) or any(n not in names for n in joint_names):
        return None
    return np.asarray(status.position, dtype=float)[[names.index(n) for n in joint_names]]
