"""``~plan_sequence`` of the motion_planner node (srv/PlanSequence.srv, after moveit_msgs/MotionSequenceRequest).

Each ``MotionSequenceItem`` becomes a core :class:`~industrial_motion.planning.sequence.SequenceItem` through
the same conversion as a PlanMotion request (:meth:`PlannerNode.motion_request`: joint goals by name, goal
pose and aux point from a robot link frame with the FK of the sequence's start state);
:class:`~industrial_motion.planning.sequence.SequencePlanner` plans it, and with ``execute: true`` the one
trajectory of the sequence goes to the same FollowJointTrajectory server as single motions. Errors become
a MoveIt error code and a message naming the item and field (``items[2] (LIN): ...``).
"""
import rospy

from industrial_motion.errors import MotionError, MoveItErrorCode
from industrial_motion.planning.sequence import SequenceItem, SequencePlanner, named
from industrial_motion.ros.conversions import pose_array_from_matrices, trajectory_to_msg
from industrial_motion.ros.error_codes import plan_error
from industrial_motion.srv import PlanSequence, PlanSequenceResponse
from sensor_msgs.msg import JointState


class _ItemRequest:
    """A MotionSequenceItem read as a PlanMotion request: its fields plus the sequence's start state."""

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
            res.max_path_deviation = g.max_outside_deviation
            self.node.show_path(plan.tcp_poses)
            if req.execute:
                self.node.execute(res.trajectory)
            res.error_code = MoveItErrorCode.SUCCESS
            res.error_message = plan.detail
        except MotionError as exc:
            res.error_code, res.error_message = plan_error(exc)
            rospy.logwarn("plan_sequence failed (%d): %s", res.error_code, res.error_message)
        return res

