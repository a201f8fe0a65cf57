"""``~plan_sequence`` of the motion_planner node (srv/PlanSequence.srv, after moveit_msgs/MotionSequenceRequest).

Each ``MotionSequenceItem`` becomes a core :class:`~industrial_motion.planning.sequence.SequenceItem` through
the same conversion as a PlanMotion request (:meth:`PlannerNode.motion_request`: joint goals by name, goal
pose and aux point from a robot link frame with the FK of the sequence's start state);
:class:`~industrial_motion.planning.sequence.SequencePlanner` plans it, and with ``execute: true`` the one
trajectory of the sequence goes to the same FollowJointTrajectory server as single motions. Errors become
a MoveIt error code and a message naming the item and field (``items[2] (LIN): ...``).
"""
import numpy as np
import rospy

from industrial_motion.errors import MotionError, MoveItErrorCode
from industrial_motion.planning.sequence import SequenceItem, SequencePlanner, named
from industrial_motion.msg import MotionSequenceItem
from industrial_motion.ros.conversions import pose_array_from_matrices, pose_from_matrix, trajectory_to_msg
from industrial_motion.ros.error_codes import plan_error
from industrial_motion.srv import PlanSequence, PlanSequenceRequest, PlanSequenceResponse
from sensor_msgs.msg import JointState


def sequence_request(items, joint_names, base_link, execute=False):
    """PlanSequenceRequest of core SequenceItems (e.g. from ``planning.program.load_program``): poses and aux
    points in ``base_link``; the first item's start_position, if any, becomes the start state."""
    req = PlanSequenceRequest(execute=execute)
    first = items[0].request.start_position if items else None
    if first is not None:
        req.start_state = JointState(name=list(joint_names), position=[float(v) for v in first])
    for item in items:
        r = item.request
        aux_mode = int(r.aux_mode) if r.aux_point is not None else MotionSequenceItem.AUX_NONE
        msg = MotionSequenceItem(motion_type=int(r.motion_type), circ_aux_mode=aux_mode, tcp_speed=r.tcp_speed,
                                 velocity_scaling=r.velocity_scaling, acceleration_scaling=r.acceleration_scaling,
                                 planner_id=r.planner_id, planning_time=r.planning_time,
                                 blend_radius=float(item.blend_radius))
        if r.goal_position is not None:
            msg.goal_joint_names = list(joint_names)
            msg.goal_joint_positions = [float(v) for v in r.goal_position]
        else:
            msg.goal_pose.header.frame_id = base_link
            msg.goal_pose.pose = pose_from_matrix(r.base_M_goal)
        if r.aux_point is not None:
            msg.circ_aux_point.x, msg.circ_aux_point.y, msg.circ_aux_point.z = (float(v) for v in r.aux_point)
        req.items.append(msg)
    return req


class _ItemRequest:
    """A MotionSequenceItem read as a PlanMotion request: its fields plus the sequence's start state.

    Sequence items are absolute goals: PlanMotion's relative_position / keep_orientation are False.
    """

    relative_position = False
    keep_orientation = False

    def __init__(self, item, start_state):
        self._item = item
        self.start_state = start_state

    def __getattr__(self, name):
        return getattr(self._item, name)


class SequenceService:
    """Registers ``~plan_sequence`` next to the services of ``node`` (a :class:`PlannerNode`).

    Parameters
    ----------
    node : PlannerNode — request conversion, the planning lock, markers and execution
    model, scene, config : as the node's generators
    """

    def __init__(self, node, model, scene, config):
        self.node = node
        self.model = model
        self.planner = SequencePlanner(model, scene, config)
        self._srv = rospy.Service("~plan_sequence", PlanSequence, self._on_plan)

    def sequence_items(self, req):
        """Core SequenceItems of a PlanSequence request (raises MotionError naming the item)."""
        items = []
        start_state = req.start_state
        for k, item in enumerate(req.items):
            try:
                request = self.node.motion_request(_ItemRequest(item, start_state))
            except MotionError as err:
                raise named(err, f"items[{k}]", k) from None
            if k == 0:  # later items start at the previous goal: read the start state once
                start_state = JointState(name=list(self.model.joint_names), position=list(request.start_position))
            items.append(SequenceItem(request, item.blend_radius))
        return items

    def _on_plan(self, req):
        res = PlanSequenceResponse()
        try:
            with self.node.lock:
                items = self.sequence_items(req)
                plan = self.planner.plan(items)
            res.sequence_start = JointState(name=list(self.model.joint_names),
                                            position=list(items[0].request.start_position))
            res.trajectory = trajectory_to_msg(plan.trajectory)
            res.cartesian_path = pose_array_from_matrices(plan.tcp_poses, self.model.base_link)
            res.planning_time = plan.planning_time
            res.trajectory_duration = plan.duration
            res.stops = plan.stops
            g = plan.guarantees
            res.blend_max_distance = [b.max_distance for b in g.blends]
            res.blend_radius = [b.radius for b in g.blends]
            res.blend_min_tcp_speed = [b.min_speed for b in g.blends]
            res.blend_programmed_tcp_speed = [b.programmed_speed if np.isfinite(b.programmed_speed) else float("nan")
                                              for b in g.blends]
            res.max_path_deviation = g.max_outside_deviation
            res.warnings = list(plan.warnings)
            self.node.show_path(plan.tcp_poses)
            if req.execute:
                self.node.execute(res.trajectory)
            res.error_code = MoveItErrorCode.SUCCESS
            res.error_message = plan.detail
        except MotionError as exc:
            res.error_code, res.error_message = plan_error(exc)
            rospy.logwarn("plan_sequence failed (%d): %s", res.error_code, res.error_message)
        return res

