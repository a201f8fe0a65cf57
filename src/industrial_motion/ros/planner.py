"""ROS glue of the motion_planner node: PlanMotion / ApplyScene services, markers, execution.

* ``~plan_motion`` (srv/PlanMotion.srv): the request becomes a core
  :class:`~industrial_motion.planning.generators.MotionRequest` (start state from
  ``joint_states`` when empty; goal pose / aux point transformed from a robot link frame to the
  base frame with the FK of the start state), the generator of its motion type plans it, and
  with ``execute: true`` the trajectory is sent to ``arm_controller/follow_joint_trajectory``;
  the service returns once the goal is accepted (or rejected: CONTROL_FAILED).
* ``~apply_scene`` (srv/ApplyScene.srv): add/replace/remove obstacles.
* ``~markers`` (visualization_msgs/MarkerArray, latched): the last planned TCP path and the scene.
Every core error becomes a response through :mod:`industrial_motion.ros.error_codes`.
"""
import threading

import actionlib
import numpy as np
import rospy
from actionlib_msgs.msg import GoalStatus
from sensor_msgs.msg import JointState
from visualization_msgs.msg import MarkerArray

from industrial_motion.planning.collision import CollisionScene, Obstacle
from industrial_motion.ros.names import DEFAULT_ACTION_NS
from industrial_motion.errors import InvalidInput, MotionError, MoveItErrorCode
from industrial_motion.model.kinematics import fk, link_poses
from industrial_motion.msg import FollowJointTrajectoryAction, FollowJointTrajectoryGoal
from industrial_motion.ros.conversions import (matrix_from_pose, ordered_positions, pose_array_from_matrices,
                                               trajectory_to_msg)
from industrial_motion.ros.error_codes import plan_error
from industrial_motion.ros.markers import line_strip_marker, obstacle_markers
from industrial_motion.srv import ApplyScene, ApplySceneResponse, PlanMotion, PlanMotionResponse
from industrial_motion.planning.generators import (AuxMode, InvalidMotionRequest, MotionRequest, MotionType,
                                                    make_generators)

#: |norm - 1| of goal_pose.pose.orientation above which its normalisation is reported as a warning.
QUATERNION_NORM_TOLERANCE = 1e-6
#: s, how long ``execute`` waits for the action server to accept the goal.
ACCEPT_TIMEOUT = 2.0
#: s, how long ``execute`` waits for the action server to appear.
SERVER_WAIT_TIMEOUT = 5.0
#: m, line width of the planned TCP path marker.
TCP_PATH_MARKER_WIDTH = 0.003
#: RGBA of the planned TCP path marker.
TCP_PATH_MARKER_COLOR = (0.1, 0.8, 0.2, 1.0)
#: RGBA of the obstacle markers.
OBSTACLE_MARKER_COLOR = (0.6, 0.6, 0.65, 0.8)


class FrameUnknown(MotionError):
    """The goal frame is neither the base frame nor a link of the robot."""

    code = MoveItErrorCode.FRAME_TRANSFORM_FAILURE


class StartStateUnavailable(MotionError):
    """No start state in the request and none received on joint_states."""

    code = MoveItErrorCode.INVALID_ROBOT_STATE


class ExecutionRejected(MotionError):
    """The trajectory server rejected the planned trajectory or did not answer."""

    code = MoveItErrorCode.CONTROL_FAILED


class PlannerNode:
    """The motion_planner node."""

    def __init__(self, model, scene: CollisionScene, config, action_ns=DEFAULT_ACTION_NS):
        self.model = model
        self.scene = scene
        self.generators = make_generators(model, scene, config)
        self._lock = threading.Lock()
        self._joint_state = None
        self._last_path = None
        self._action_ns = action_ns
        self._client = None
        # joint_states arrives at >= 250 Hz and is needed only per request: keep the raw bytes
        # (rospy.AnyMsg) and deserialize the latest on demand, so the planning thread does not
        # compete for the GIL with 500 deserializations per second.
        self._js_sub = rospy.Subscriber("joint_states", rospy.AnyMsg, self._on_joint_state, queue_size=1)
        self._marker_pub = rospy.Publisher("~markers", MarkerArray, queue_size=1, latch=True)
        self._plan_srv = rospy.Service("~plan_motion", PlanMotion, self._on_plan)
        self._scene_srv = rospy.Service("~apply_scene", ApplyScene, self._on_apply_scene)
        self._publish_markers()

    @property
    def lock(self):
        """Held while planning or changing the scene (the ~plan_sequence service plans under it too)."""
        return self._lock

    def show_path(self, tcp_poses):
        """Publish ``tcp_poses`` (K, 4, 4) as the last planned TCP path marker."""
        self._last_path = tcp_poses
        self._publish_markers()

    def _on_joint_state(self, raw):
        self._joint_state = raw

    def _current_joint_state(self):
        raw = self._joint_state
        return None if raw is None else JointState().deserialize(raw._buff)

    # ------------------------------------------------------------------ request parsing
    def _start_position(self, start_state):
        if len(start_state.name) == 0:
            start_state = self._current_joint_state()
            if start_state is None:
                raise StartStateUnavailable("start_state is empty and nothing was received on joint_states")
            field = "joint_states"
        else:
            field = "start_state"
        try:
            q, _ = ordered_positions(start_state, self.model.joint_names, field)
        except InvalidInput as exc:
            raise StartStateUnavailable(str(exc)) from None
        return q

    def _base_M_frame(self, frame_id, q_start):
        base = self.model.base_link
        if frame_id in ("", base, "/" + base):
            return np.eye(4)
        name = frame_id.lstrip("/")
        if name in self.model.link_names:
            return link_poses(self.model, q_start)[self.model.link_names.index(name)]
        raise FrameUnknown(f"goal_pose.header.frame_id '{frame_id}' is neither the base frame '{base}' nor a link "
                           f"of the robot {list(self.model.link_names)}")

    def _goal_position(self, req, q_start):
        names = list(req.goal_joint_names) or list(self.model.joint_names)
        values = list(req.goal_joint_positions)
        if len(names) != len(values):
            raise InvalidMotionRequest(f"goal_joint_positions has {len(values)} values for {len(names)} "
                                       f"goal_joint_names")
        q = q_start.copy()
        for i, name in enumerate(names):
            if name not in self.model.joint_names:
                raise InvalidMotionRequest(f"goal_joint_names[{i}] '{name}' is not a joint of the planning group "
                                        f"{list(self.model.joint_names)}")
            if names.index(name) != i:
                raise InvalidMotionRequest(f"goal_joint_names[{i}] '{name}' is a duplicate")
            q[self.model.joint_names.index(name)] = values[i]
        return q

    @staticmethod
    def _goal_pose_matrix(pose, warnings, keep_orientation):
        """(4, 4) of goal_pose.pose; a non-unit quaternion is normalised with a warning, norm 0 rejected
        (the orientation is not read with keep_orientation)."""
        if keep_orientation:
            base_M_goal = np.eye(4)
            base_M_goal[:3, 3] = (pose.position.x, pose.position.y, pose.position.z)
            if not np.all(np.isfinite(base_M_goal)):
                raise InvalidMotionRequest(f"goal_pose.pose.position {base_M_goal[:3, 3].tolist()} is not finite")
            return base_M_goal
        o = pose.orientation
        norm = float(np.linalg.norm([o.x, o.y, o.z, o.w]))
        try:
            base_M_goal = matrix_from_pose(pose)
        except InvalidInput as exc:
            raise InvalidMotionRequest(f"goal_pose.pose: {exc}") from None
        if abs(norm - 1.0) > QUATERNION_NORM_TOLERANCE:
            warnings.append(f"goal_pose.pose.orientation ({o.x:g}, {o.y:g}, {o.z:g}, {o.w:g}) has norm {norm:.6g}: "
                            f"normalised")
        return base_M_goal

    def _relative_goal(self, req, q0, warnings):
        """Base-frame goal of relative_position / keep_orientation (srv/PlanMotion.srv)."""
        base_M_start = fk(self.model, q0)
        base_M_frame = self._base_M_frame(req.goal_pose.header.frame_id, q0)
        frame_M_goal = self._goal_pose_matrix(req.goal_pose.pose, warnings, req.keep_orientation)
        base_M_goal = base_M_frame @ frame_M_goal
        if req.relative_position:
            base_M_goal[:3, 3] = base_M_start[:3, 3] + base_M_frame[:3, :3] @ frame_M_goal[:3, 3]
        if req.keep_orientation:
            base_M_goal[:3, :3] = base_M_start[:3, :3]
        return base_M_goal

    def motion_request(self, req, warnings=None):
        """Core MotionRequest of a PlanMotion request (raises MotionError subclasses).

        ``warnings`` (a list) receives what was changed to make the request usable (srv rule).
        """
        warnings = [] if warnings is None else warnings
        if req.motion_type not in (MotionType.PTP, MotionType.LIN, MotionType.CIRC):
            raise InvalidMotionRequest(f"motion_type = {req.motion_type} must be PTP 0, LIN 1 or CIRC 2")
        if req.circ_aux_mode not in (req.AUX_NONE, req.AUX_INTERIM, req.AUX_CENTER):
            raise InvalidMotionRequest(f"circ_aux_mode = {req.circ_aux_mode} must be AUX_NONE 0, AUX_INTERIM 1 or "
                                       f"AUX_CENTER 2")
        q0 = self._start_position(req.start_state)
        goal_q, base_M_goal, aux, aux_mode = None, None, None, AuxMode.INTERIM
        if len(req.goal_joint_positions):
            goal_q = self._goal_position(req, q0)
        elif req.relative_position or req.keep_orientation:
            base_M_goal = self._relative_goal(req, q0, warnings)
        else:
            base_M_frame = self._base_M_frame(req.goal_pose.header.frame_id, q0)
            base_M_goal = base_M_frame @ self._goal_pose_matrix(req.goal_pose.pose, warnings, False)
        if req.circ_aux_mode != req.AUX_NONE:
            base_M_frame = self._base_M_frame(req.goal_pose.header.frame_id, q0)
            p = req.circ_aux_point
            if req.relative_position:  # an offset in the frame's axes from the start TCP position
                aux = fk(self.model, q0)[:3, 3] + base_M_frame[:3, :3] @ np.array([p.x, p.y, p.z])
            else:
                aux = (base_M_frame @ np.array([p.x, p.y, p.z, 1.0]))[:3]
            aux_mode = AuxMode(req.circ_aux_mode)
        return MotionRequest(MotionType(req.motion_type), q0, goal_q, base_M_goal, aux, aux_mode,
                             req.tcp_speed, req.velocity_scaling, req.acceleration_scaling, req.planner_id,
                             req.planning_time)

    # ------------------------------------------------------------------ services
    def _on_plan(self, req):
        res = PlanMotionResponse()
        try:
            warnings = []
            with self._lock:
                request = self.motion_request(req, warnings)
                plan = self.generators[request.motion_type].generate(request)
            trajectory = trajectory_to_msg(plan.trajectory)
            if not req.summary_only:
                res.trajectory = trajectory
                res.cartesian_path = pose_array_from_matrices(plan.tcp_poses, self.model.base_link)
            res.warnings = warnings + list(plan.warnings)
            res.planning_time = plan.planning_time
            res.trajectory_duration = plan.duration
            res.trajectory_points = len(trajectory.points)
            res.path_length = plan.path_length
            res.max_tcp_speed = plan.max_tcp_speed
            self._last_path = plan.tcp_poses
            self._publish_markers()
            for line in res.warnings:
                rospy.logwarn("plan_motion: %s", line)
            if req.execute and len(trajectory.points) > 1:
                self.execute(trajectory)
            res.error_code = MoveItErrorCode.SUCCESS
            res.error_message = plan.detail
        except MotionError as exc:
            res.error_code, res.error_message = plan_error(exc)
            rospy.logwarn("plan_motion failed (%d): %s", res.error_code, res.error_message)
        return res

    def execute(self, trajectory_msg):
        """Send a trajectory to the action server; return once accepted (ExecutionRejected otherwise)."""
        if self._client is None:
            self._client = actionlib.SimpleActionClient(self._action_ns, FollowJointTrajectoryAction)
        if not self._client.wait_for_server(rospy.Duration(SERVER_WAIT_TIMEOUT)):
            raise ExecutionRejected(f"action server {self._action_ns} not available within {SERVER_WAIT_TIMEOUT} s")
        goal = FollowJointTrajectoryGoal(trajectory=trajectory_msg)
        self._client.send_goal(goal)
        deadline = rospy.get_time() + ACCEPT_TIMEOUT
        while not rospy.is_shutdown():
            state = self._client.get_state()
            if state in (GoalStatus.ACTIVE, GoalStatus.SUCCEEDED, GoalStatus.PREEMPTED, GoalStatus.ABORTED):
                return
            if state == GoalStatus.REJECTED:
                result = self._client.get_result()
                raise ExecutionRejected(f"{self._action_ns} rejected the trajectory "
                                        f"({result.error_code if result else '?'}): "
                                        f"{result.error_string if result else self._client.get_goal_status_text()}")
            if rospy.get_time() > deadline:
                raise ExecutionRejected(f"{self._action_ns} did not accept the goal within {ACCEPT_TIMEOUT} s")
            rospy.sleep(0.001)

    def _on_apply_scene(self, req):
        res = ApplySceneResponse()
        try:
            with self._lock:
                if req.operation == req.ADD:
                    obstacle = Obstacle(req.name, req.shape, tuple(req.size), matrix_from_pose(req.pose),
                                        tuple(req.allowed_links))
                    self.scene.add_obstacle(obstacle)
                elif req.operation == req.REMOVE:
                    self.scene.remove_obstacle(req.name)
                else:
                    raise InvalidInput(f"operation = {req.operation} must be ADD 0 or REMOVE 1")
            res.success = True
            res.message = ""
        except InvalidInput as exc:
            res.success = False
            res.message = str(exc)
        res.obstacles = [o.name for o in self.scene.obstacles]
        self._publish_markers()
        return res

    # ------------------------------------------------------------------ markers
    def _publish_markers(self):
        """Publish the scene obstacles (ns "scene/<name>") and the last planned TCP path (ns "tcp_path")."""
        frame = self.model.base_link
        markers = obstacle_markers(self.scene.obstacles, frame, OBSTACLE_MARKER_COLOR, name_in_ns=True)
        if self._last_path is not None:
            markers.markers.append(line_strip_marker(np.asarray(self._last_path)[:, :3, 3], frame, "tcp_path", 0,
                                                     TCP_PATH_MARKER_WIDTH, TCP_PATH_MARKER_COLOR))
        self._marker_pub.publish(markers)
