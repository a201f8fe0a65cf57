"""The ROS side of the ``move`` tool (``industrial_motion.ros.move_cli`` parses): one PlanMotion request (or
one PlanSequence request of a YAML program), the FollowJointTrajectory goal, the recorded joint_states and
the measured TCP path error.

The request carries relative goals and kept orientations as PlanMotion's ``relative_position`` /
``keep_orientation``, so nothing geometric is computed before the plan is asked for; the robot model
and the kinematics are imported and built in a thread while the motion runs (needed only for the
path error afterwards).
"""
import sys
import threading

import rospy
from sensor_msgs.msg import JointState

from industrial_motion.errors import FollowJointTrajectoryErrorCode, MoveItErrorCode
from industrial_motion.ros.names import DEFAULT_ACTION_NS
from industrial_motion.srv import PlanMotion, PlanMotionRequest

#: s, how long to wait for the planner service, the action server and joint_states.
STACK_WAIT_TIMEOUT = 10.0
#: s, joint_states still recorded after the result arrives (the last measured states of the motion).
RECORD_TAIL = 0.05
#: PlanMotion codes that mean the request itself is wrong (exit status 2): INVALID_GOAL_CONSTRAINTS,
#: FRAME_TRANSFORM_FAILURE.
USAGE_CODES = (MoveItErrorCode.INVALID_GOAL_CONSTRAINTS, MoveItErrorCode.FRAME_TRANSFORM_FAILURE)
PLANNER_SERVICE = "motion_planner/plan_motion"
SEQUENCE_SERVICE = "motion_planner/plan_sequence"
#: rad, a program's ``start`` farther than this from the measured joints (any joint) gets a PTP there first.
START_TOLERANCE = 1e-3

PLAN_NAMES = {v: k for k, v in vars(MoveItErrorCode).items() if isinstance(v, int)}
RESULT_NAMES = {v: k for k, v in vars(FollowJointTrajectoryErrorCode).items() if isinstance(v, int)}
#: Most vertices of the planned TCP path the executed path is compared with (PTP, or a CIRC in a link frame).
MAX_POLYLINE_VERTICES = 400


def quaternion_from_rpy(roll, pitch, yaw):
    """(x, y, z, w) of URDF rpy (fixed axes X, Y, Z: R = Rz(yaw) Ry(pitch) Rx(roll)), without scipy."""
    import math

    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy)


def plan_request(args):
    """PlanMotionRequest of parsed ``move`` arguments (start state: the current joint_states)."""
    req = PlanMotionRequest()
    req.motion_type = {"ptp": req.PTP, "lin": req.LIN, "circ": req.CIRC}[args.motion]
    if getattr(args, "joints", None) is not None:
        req.goal_joint_positions = args.joints
    else:
        req.goal_pose.header.frame_id = args.frame
        p = req.goal_pose.pose
        p.position.x, p.position.y, p.position.z = args.xyz
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = quaternion_from_rpy(*(args.rpy or (0, 0, 0)))
        req.relative_position = args.relative
        req.keep_orientation = args.rpy is None
    if args.motion == "circ":
        interim = args.interim is not None
        req.circ_aux_mode = req.AUX_INTERIM if interim else req.AUX_CENTER
        req.circ_aux_point.x, req.circ_aux_point.y, req.circ_aux_point.z = args.interim if interim else args.center
    req.tcp_speed = getattr(args, "speed", 0.0)
    req.velocity_scaling = args.velocity_scaling
    req.acceleration_scaling = args.acceleration_scaling
    req.planner_id = getattr(args, "planner", "")
    req.planning_time = getattr(args, "planning_time", 0.0)
    return req


class _Analysis(threading.Thread):
    """Imports numpy + the kinematics and builds the robot model while the motion runs."""

    def __init__(self):
        super().__init__(daemon=True)
        self.model = None
        self.error = None

    def run(self):
        try:
            from industrial_motion.ros.params import robot_from_params
            self.model = robot_from_params()
            import industrial_motion.planning.tcp_deviation  # noqa: F401  (imported here, off the critical path)
        except Exception as exc:  # reported with the path error, never hides the motion's result
            self.error = exc


class MoveRunner:
    """One ROS node for every motion of a ``move`` invocation."""

    def __init__(self):
        self._plan = None

    @staticmethod
    def connect():
        """Start the node; False (after one line) when no ROS master answers (init_node would wait forever)."""
        import rosgraph

        if not rosgraph.is_master_online():
            print(f"move: no ROS master at {rosgraph.get_master_uri()}: start the stack first "
                  f"(roslaunch industrial_motion bringup.launch)")
            return False
        rospy.init_node("move", anonymous=True)
        return True

    def _planner(self):
        if self._plan is None:
            try:
                rospy.wait_for_service(PLANNER_SERVICE, timeout=STACK_WAIT_TIMEOUT)
            except rospy.ROSException:
                return None
            self._plan = rospy.ServiceProxy(PLANNER_SERVICE, PlanMotion, persistent=True)
        return self._plan

    def run(self, args):
        """Plan and execute one motion; returns the exit status (0, 1 or 2)."""
        analysis = _Analysis()
        analysis.start()
        plan = self._planner()
        if plan is None:
            print(f"move: {PLANNER_SERVICE} not available within {STACK_WAIT_TIMEOUT:g} s: is bringup.launch running?")
            return 1
        res = plan(plan_request(args))
        if getattr(args, "joints", None) is not None:  # the request field is what the user typed as --joints
            res.error_message = res.error_message.replace("goal_joint_positions", "--joints (goal_joint_positions)")
        status = plan_failure_status(res)
        if status is not None:
            return status
        print(f"plan: SUCCESS, {res.trajectory_points} points, duration {res.trajectory_duration:.3f} s, "
              f"path {res.path_length * 1e3:.1f} mm, peak TCP speed {res.max_tcp_speed:.3f} m/s, "
              f"planning time {res.planning_time * 1e3:.1f} ms ({res.error_message})")
        for line in res.warnings:
            print(f"warning: {line}")
        if args.plan_only or res.trajectory_points < 2:
            return 0

        def model_of():
            analysis.join()
            return analysis.model, analysis.error
        return self._execute(args, res, model_of)

    def _execute(self, args, res, model_of):
        """Send ``res.trajectory`` as a FollowJointTrajectory goal, wait for the result, print it and the path
        error (``model_of()`` -> (robot model or None, why not)); returns the exit status."""
        import actionlib
        from actionlib_msgs.msg import GoalStatus
        from industrial_motion.msg import FollowJointTrajectoryAction, FollowJointTrajectoryGoal

        client = actionlib.SimpleActionClient(DEFAULT_ACTION_NS, FollowJointTrajectoryAction)
        if not client.wait_for_server(rospy.Duration(STACK_WAIT_TIMEOUT)):
            print(f"result: {DEFAULT_ACTION_NS} not available within {STACK_WAIT_TIMEOUT:g} s")
            return 1
        recorder = _Recorder(res.trajectory.joint_names)
        t_send = rospy.get_time()
        client.send_goal(FollowJointTrajectoryGoal(trajectory=res.trajectory))
        if not client.wait_for_result(rospy.Duration(args.timeout)):
            client.cancel_goal()  # the motion must not go on without the one who asked for it
            print(f"result: no result within {args.timeout:g} s; goal cancelled")
            return 1
        t_done = rospy.get_time()
        rospy.sleep(RECORD_TAIL)
        q_recorded = recorder.stop()
        result = client.get_result()
        print(f"result: {RESULT_NAMES.get(result.error_code, '?')} ({result.error_code}) {result.error_string}".rstrip())
        if client.get_state() == GoalStatus.REJECTED:  # nothing was executed: no duration, no path error
            print("the trajectory server rejected the goal: nothing moved")
            return 1
        print(f"duration: {t_done - t_send:.3f} s executed (planned {res.trajectory_duration:.3f} s)")
        model, error = model_of()
        if model is None:
            print(f"path error: not measured (robot model: {error})")
        else:
            print_path_error(args, res, model, q_recorded)
        return 0 if result.error_code == FollowJointTrajectoryErrorCode.SUCCESSFUL else 1


    def run_program(self, program, args, to_start=None):
        """Plan a YAML program (shape checked by move_cli.program_file) as one motion sequence through
        ``motion_planner/plan_sequence`` and execute its one trajectory; returns the exit status.
        ``to_start(start)``: the parsed ``move ptp --joints <start>`` (move_cli builds it), run first when
        the robot is not at the program's start."""
        from industrial_motion.planning.program import ProgramError, program_items
        from industrial_motion.ros.params import robot_from_params
        from industrial_motion.ros.sequence_service import sequence_request
        from industrial_motion.srv import PlanSequence

        model = robot_from_params()
        q_now = _measured_positions(model.joint_names)
        if q_now is None:
            print(f"move: no joint_states within {STACK_WAIT_TIMEOUT:g} s: is bringup.launch running?")
            return 1
        try:
            items = program_items(program, model, q_now)   # every value checked before anything moves
        except ProgramError as exc:
            sys.stderr.write(f"move: error: program {args.file}: {exc}\n")
            return 2
        try:
            rospy.wait_for_service(SEQUENCE_SERVICE, timeout=STACK_WAIT_TIMEOUT)
        except rospy.ROSException:
            print(f"move: {SEQUENCE_SERVICE} not available within {STACK_WAIT_TIMEOUT:g} s: is bringup.launch running?")
            return 1
        def plan(items):
            return rospy.ServiceProxy(SEQUENCE_SERVICE, PlanSequence)(
                sequence_request(items, model.joint_names, model.base_link))

        if self._needs_start_ptp(program, q_now, args):
            # planned from the program's start first: a program that cannot be planned never moves the robot
            status = plan_failure_status(plan(items))
            if status is not None:
                print("move: the program cannot be planned from its start: the robot was not moved")
                return status
        if program.get("start") is not None:
            status, q_now = self._to_program_start(program["start"], q_now, model.joint_names, args, to_start)
            if status is not None:
                return status
            if not args.plan_only:
                items = program_items(dict(program, start=q_now.tolist()), model)   # from where the robot stands
        print(f"== sequence of {len(items)} item{'' if len(items) == 1 else 's'}: " + ", ".join(
            i.request.motion_type.name + (f" (blend {i.blend_radius * 1e3:g} mm)" if i.blend_radius else "")
            for i in items), flush=True)
        res = plan(items)
        status = plan_failure_status(res)
        if status is not None:
            return status
        stopped = None
        if len(res.blend_radius):  # the same items stopped at every junction: is blending faster?
            from industrial_motion.planning.sequence import SequenceItem
            stopped = plan([SequenceItem(i.request, 0.0) for i in items])
        print_sequence_plan(res, len(items), stopped)
        if args.plan_only:
            return 0
        args.motion, args.frame = "program", ""
        return self._execute(args, res, lambda: (model, None))

    @staticmethod
    def _needs_start_ptp(program, q_now, args):
        """True when the program has a ``start`` farther than START_TOLERANCE from the joints ``q_now``
        and the program is to be executed (a PTP goes there first)."""
        import numpy as np

        start = program.get("start")
        return (start is not None and not args.plan_only
                and float(np.max(np.abs(np.asarray(start, dtype=float) - q_now))) > START_TOLERANCE)

    def _to_program_start(self, start, q_now, joint_names, args, to_start):
        """(exit status or None to go on, joints then measured): a PTP to the program's ``start`` when the
        robot is farther than START_TOLERANCE from it (with --plan-only only a note: nothing moves)."""
        import numpy as np

        if np.max(np.abs(np.asarray(start, dtype=float) - q_now)) <= START_TOLERANCE:
            return None, q_now
        if args.plan_only:
            print(f"planned from the program's start {list(start)}; the robot is elsewhere (not moved)")
            return None, q_now
        print(f"== PTP to the program's start {list(start)}", flush=True)
        status = self.run(to_start(start))
        if status != 0:
            return status, q_now
        q_now = _measured_positions(joint_names)
        return (None, q_now) if q_now is not None else (1, None)


def _measured_positions(joint_names):
    """The next joint_states message's positions in ``joint_names`` order (numpy array, rad), None when none
    comes within STACK_WAIT_TIMEOUT."""
    import numpy as np
    from industrial_motion.ros.conversions import ordered_positions

    try:
        msg = rospy.wait_for_message("joint_states", JointState, timeout=STACK_WAIT_TIMEOUT)
    except rospy.ROSException:
        return None
    return np.asarray(ordered_positions(msg, list(joint_names))[0], dtype=float)


def plan_failure_status(res):
    """None when a PlanMotion / PlanSequence answer succeeded; else its exit status after one line: 2 (on
    stderr) for a request the planner refuses as malformed (USAGE_CODES), 1 for a plan that failed."""
    if res.error_code == MoveItErrorCode.SUCCESS:
        return None
    name = PLAN_NAMES.get(res.error_code, "?")
    if res.error_code in USAGE_CODES:
        sys.stderr.write(f"move: error: {name} ({res.error_code}): {res.error_message}\n")
        return 2
    print(f"plan: {name} ({res.error_code}): {res.error_message}")
    return 1


def print_sequence_plan(res, n_items, stopped=None):
    """Print a PlanSequence answer: duration, stops and, per blend, how far the TCP came from its junction
    (against the radius) and its slowest speed there; the largest deviation from the programmed path; its
    warnings; and the duration of ``stopped`` (the answer for the same items stopped at every junction)."""
    print(f"plan: SUCCESS, {n_items} item{'' if n_items == 1 else 's'}, {len(res.trajectory.points)} points, duration "
          f"{res.trajectory_duration:.3f} s, {res.stops} stop{'' if res.stops == 1 else 's'}, {len(res.blend_radius)} blend{'' if len(res.blend_radius) == 1 else 's'}, max deviation "
          f"outside the blends {res.max_path_deviation * 1e6:.2f} um, planning time {res.planning_time * 1e3:.1f} ms")
    for line in getattr(res, "warnings", []):
        print(f"warning: {line}")
    for line in blend_lines(res):
        print(line)
    line = stopped_line(res, stopped)
    if line:
        print(line)


#: Where stopping at every junction is faster than blending, the blends whose slowest TCP speed is below this
#: fraction of the programmed speed are named as the likely cause (jerk-limited timing at sharp corners and
#: small radii, docs/sequences.md).
SLOW_BLEND_FRACTION = 0.2


def blend_lines(res):
    """One line per blend of a PlanSequence answer: its largest TCP distance from the junction against the
    radius and its slowest TCP speed against the programmed speed (when the answer has it and it is finite)."""
    lines = []
    for k, (d, r, v, p) in enumerate(zip(res.blend_max_distance, res.blend_radius, res.blend_min_tcp_speed,
                                         _programmed(res)), 1):
        vs = f" ({v / p:.0%} of the programmed {p:.3f} m/s)" if p == p and p > 0.0 else ""
        lines.append(f"blend {k}: radius {r * 1e3:.1f} mm, TCP at most {d * 1e3:.2f} mm from the junction, "
                     f"slowest TCP speed {v:.3f} m/s{vs}")
    return lines


def _programmed(res):
    return list(res.blend_programmed_tcp_speed) or [float("nan")] * len(res.blend_radius)


def stopped_line(res, stopped):
    """The blended duration of a PlanSequence answer against ``stopped`` (the same items stopped at every
    junction; None: not planned, no line) and, where stopping is faster, why: a scaling the answer warns is
    shared by blended items, else the blends below SLOW_BLEND_FRACTION of their programmed speed."""
    from industrial_motion.planning.plan_summary import SHARED_SCALING

    if stopped is None:
        return None
    if stopped.error_code != MoveItErrorCode.SUCCESS:
        return (f"stopped at every junction: not planned ({PLAN_NAMES.get(stopped.error_code, '?')}: "
                f"{stopped.error_message})")
    blended, stop = res.trajectory_duration, stopped.trajectory_duration
    if blended <= stop:
        return f"stopped at every junction: {stop:.3f} s; blending saves {stop - blended:.3f} s ({(stop - blended) / stop:.0%})"
    line = f"stopped at every junction: {stop:.3f} s, faster than blended by {blended - stop:.3f} s"
    if any(SHARED_SCALING in w for w in getattr(res, "warnings", [])):
        return line + ": blended items run at the smallest scaling among them (the warning above)"
    slow = [str(k) for k, (v, p) in enumerate(zip(res.blend_min_tcp_speed, _programmed(res)), 1)
            if p == p and p > 0.0 and v < SLOW_BLEND_FRACTION * p]
    if slow:
        line += (f": blend{'s' if len(slow) > 1 else ''} {', '.join(slow)} stay{'' if len(slow) > 1 else 's'} below "
                 f"{SLOW_BLEND_FRACTION:.0%} of the programmed speed (a larger radius keeps more speed; blend_radius 0 "
                 f"stops there instead)")
    return line


class _Recorder:
    """joint_states (in trajectory joint order) from now until :meth:`stop`."""

    def __init__(self, joint_names):
        from industrial_motion.ros.conversions import ordered_positions

        self._names, self._order = list(joint_names), ordered_positions
        self._lock = threading.Lock()
        self._rows = []
        self._sub = rospy.Subscriber("joint_states", JointState, self._on_state, queue_size=100)

    def _on_state(self, msg):
        q, _ = self._order(msg, self._names)
        with self._lock:
            self._rows.append(q)

    def stop(self):
        import numpy as np

        self._sub.unregister()
        with self._lock:
            return np.array(self._rows)


def print_path_error(args, res, model, q_recorded):
    """Print the executed TCP path's distance from the ideal line / arc (PTP: the planned TCP path) and the
    final pose error, from the FK of the recorded joint states."""
    import numpy as np
    from industrial_motion.planning.cartesian import LineSegment, circle_about_centre, circle_through
    from industrial_motion.planning.tcp_deviation import polyline_distance, tcp_deviation
    from industrial_motion.ros.conversions import matrix_from_pose

    poses = res.cartesian_path.poses
    base_M_start, base_M_goal = matrix_from_pose(poses[0]), matrix_from_pose(poses[-1])
    p0, p1 = base_M_start[:3, 3], base_M_goal[:3, 3]
    in_base = args.frame in ("", model.base_link)
    if args.motion == "lin":
        distance, ideal = LineSegment(p0, p1, float(np.linalg.norm(p1 - p0))).distance, "line"
    elif args.motion == "circ" and in_base:
        aux = np.asarray(args.interim if args.interim is not None else args.center) + (p0 if args.relative else 0.0)
        arc = circle_through(p0, aux, p1) if args.interim is not None else circle_about_centre(p0, aux, p1)
        distance, ideal = arc.distance, "arc"
    else:
        step = max(1, len(poses) // MAX_POLYLINE_VERTICES)
        vertices = np.array([[p.position.x, p.position.y, p.position.z] for p in poses[::step] + [poses[-1]]])
        distance, ideal = (lambda pts: polyline_distance(pts, vertices)), "planned TCP path"
    dev = tcp_deviation(model, q_recorded, distance, base_M_goal)
    print(f"path error: max {dev.max * 1e3:.3f} mm, mean {dev.mean * 1e3:.3f} mm from the {ideal} "
          f"({dev.samples} joint states)")
    print(f"final pose error: {dev.final_position_error * 1e3:.3f} mm, "
          f"{np.rad2deg(dev.final_orientation_error):.4f} deg")
