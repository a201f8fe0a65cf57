"""ROS glue of the trajectory server (scripts/trajectory_server): actionlib <-> TrajectoryExecutor.

* Action ``arm_controller/follow_joint_trajectory`` (action/FollowJointTrajectory.action),
  topic ``~command`` (trajectory_msgs/JointTrajectory, fire-and-forget), ``~speed_scaling``
  (std_msgs/Float64, 0..1), ``~state`` (msg/JointTrajectoryControllerState) at ``~state_rate``.
* Bus cycles: the hardware stamps ``hardware/status`` with the nominal time of its cycle, so the
  current cycle is ``status.cycle + (now - status.stamp) / period``. The bus cycle is the one
  clock of execution: the starts the hardware reports (``started_*``) map it to the rows played,
  and its delivery margin sets the lead of a replacement.
* A goal is converted and validated before the clock is read (a long goal cannot cut off its
  own start); the executor reads the clock again after building it.
* Setpoints go out as msg/SetpointChunk on ``hardware/setpoints``: a chunk right after every
  change (new goal, cancel, scaling), otherwise one chunk per ``chunk_duration`` that keeps
  ``lookahead`` queued.
* A hardware underrun or fault aborts the active goal; once the hardware is at rest the
  executor restarts from the measured position.
* Threads: actionlib's goal/cancel callbacks, the topic callbacks and the supervision loop share
  the node's lock. Lock order: actionlib's lock, then the node's; a holder of the node's lock never
  calls a goal handle: acceptance, results and feedback are made by :class:`GoalAnswers`'
  thread in the order queued.
"""
import threading
import time
import traceback

import actionlib
import numpy as np
import rospy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory as JointTrajectoryMsg

from industrial_motion.execution.executor import TrajectoryExecutor
from industrial_motion.execution.goal import GoalStatus
from industrial_motion.ros.names import DEFAULT_ACTION_NS
from industrial_motion.errors import FollowJointTrajectoryErrorCode as Code
from industrial_motion.errors import InvalidInput, TrajectoryRejected
from industrial_motion.msg import (FollowJointTrajectoryAction, FollowJointTrajectoryFeedback, HardwareStatus,
                                   JointTrajectoryControllerState, SetpointChunk)
from industrial_motion.ros.conversions import (chunk_to_msg, goal_from_msg, ordered_positions, point_msg,
                                               status_positions)
from industrial_motion.ros.error_codes import outcome_result, trajectory_result
from industrial_motion.ros.goal_answers import GoalAnswers

#: Hz, supervision loop (tolerance checks, chunk refill, outcomes).
SUPERVISION_RATE = 200.0
#: s, how long to wait for the hardware's first status and joint state at start-up.
HARDWARE_WAIT_TIMEOUT = 30.0
#: s, how long a goal waits for a hardware/status without fault when the latest one reports a fault (a
#: reset may have cleared it a moment ago: statuses come at 100 Hz), and the poll period of that wait.
STATUS_WAIT = 0.5
STATUS_POLL = 0.001
#: Result code used when the hardware stopped the motion (underrun, drive fault): the robot left
#: the commanded path, the closest control_msgs code.
HARDWARE_STOP_RESULT_CODE = Code.PATH_TOLERANCE_VIOLATED
#: cycles: guard against floating-point drift when a time is rounded down to its bus cycle.
CYCLE_ROUNDING_EPS = 1e-6


class CycleClock:
    """Current bus cycle estimated from the latest hardware/status (thread-safe)."""

    def __init__(self):
        self._lock = threading.Lock()
        self._ref = None  # (cycle, stamp s, period s)

    def update(self, status):
        """Take the reference (cycle, stamp, period) of a msg/HardwareStatus."""
        with self._lock:
            self._ref = (int(status.cycle), status.header.stamp.to_sec(), float(status.period))

    @property
    def ready(self):
        return self._ref is not None

    @property
    def period(self):
        return self._ref[2]

    def cycle_at(self, t):
        """Bus cycle at ROS time ``t`` (s)."""
        with self._lock:
            c, stamp, period = self._ref
        return c + int(np.floor((t - stamp) / period + CYCLE_ROUNDING_EPS))

    def time_of(self, cycle):
        """ROS time (s) of ``cycle``."""
        with self._lock:
            c, stamp, period = self._ref
        return stamp + (cycle - c) * period

    def now(self):
        """Bus cycle at the current ROS time."""
        return self.cycle_at(rospy.get_time())


class TrajectoryServer:
    """The node: owns the executor, the action server and the topics."""

    def __init__(self, model, config, action_ns=DEFAULT_ACTION_NS, state_rate=50.0):
        self.model = model
        self.joint_names = tuple(model.joint_names)
        self.config = config
        self.clock = CycleClock()
        self._lock = threading.RLock()
        self._joint_state = None
        self._status = None
        self._handles = {}  # goal id -> actionlib ServerGoalHandle
        self._answers = GoalAnswers()  # every goal-handle call (the lock order rule)
        self._recovering = False
        self._fault_handled = False
        self._status_sub = rospy.Subscriber("hardware/status", HardwareStatus, self._on_status, queue_size=5)
        self._js_sub = rospy.Subscriber("joint_states", JointState, self._on_joint_state, queue_size=5,
                                        tcp_nodelay=True)
        self._chunk_pub = rospy.Publisher("hardware/setpoints", SetpointChunk, queue_size=20, tcp_nodelay=True)
        self._state_pub = rospy.Publisher("~state", JointTrajectoryControllerState, queue_size=5)
        self._wait_for_hardware()
        q, _ = ordered_positions(self._joint_state, self.joint_names)
        self._handled_underruns = self._status.underrun_count
        # Goal ids from the wall clock (ms): unique across restarts of the server on one hardware.
        executor = TrajectoryExecutor(self.joint_names, model.limits, config, self.clock.now(), q,
                                      first_goal_id=int(time.time() * 1000))
        with self._lock:
            self.executor = executor
            # A hardware that already delayed starts (a restarted server): take its offset, then hold.
            self._take_hardware_report(self._status)
            executor.reset(self.clock.now(), q)
        self._send_rows()
        self._server = actionlib.ActionServer(action_ns, FollowJointTrajectoryAction, self._on_goal,
                                              self._on_cancel, auto_start=False)
        self._command_sub = rospy.Subscriber("~command", JointTrajectoryMsg, self._on_command, queue_size=1)
        self._scaling_sub = rospy.Subscriber("~speed_scaling", Float64, self._on_scaling, queue_size=1)
        self._server.start()
        self._state_period = 1.0 / state_rate
        self._next_state_time = 0.0

    # ------------------------------------------------------------------ inputs
    def _wait_for_hardware(self):
        deadline = rospy.get_time() + HARDWARE_WAIT_TIMEOUT
        while not rospy.is_shutdown() and (not self.clock.ready or self._joint_state is None):
            if rospy.get_time() > deadline:
                raise RuntimeError("trajectory_server: no hardware/status and joint_states within "
                                   f"{HARDWARE_WAIT_TIMEOUT} s")
            rospy.sleep(0.01)

    def _on_status(self, msg):
        self.clock.update(msg)
        self._status = msg
        executor = getattr(self, "executor", None)
        if executor is not None:
            with self._lock:
                self._take_hardware_report(msg)

    def _take_hardware_report(self, status):
        """Starts and delivery margin of a msg/HardwareStatus into the executor (lock held)."""
        for tid, first, played in zip(status.started_trajectory_ids, status.started_first_cycles,
                                      status.started_cycles):
            self.executor.note_start(tid, first, played)
        self.executor.note_cycle_offset(status.cycle, status.cycle_offset)
        self.executor.note_delivery_margin(status.delivery_margin_min)

    def _status_without_fault(self, wait):
        """The latest hardware/status once it reports no fault, or after ``wait`` s."""
        deadline = time.monotonic() + wait
        while self._status.fault and time.monotonic() < deadline:
            time.sleep(STATUS_POLL)
        return self._status

    def _on_joint_state(self, msg):
        self._joint_state = msg

    def _start_time(self, header):
        """Controller-clock start time of a goal (None for header.stamp 0): the stream cycle of the stamp."""
        if header.stamp.is_zero():
            return None
        return self.executor.clock.stream_now(self.clock.cycle_at(header.stamp.to_sec())) * self.executor.period

    def _validated(self, trajectory_goal):
        """Convert and validate a goal or JointTrajectory message (no lock, no clock read).

        Raises TrajectoryRejected also while the hardware is stopped on a fault (it refuses setpoints
        until it is reset; joint_trajectory_controller likewise rejects goals while not running).
        """
        status = self._status
        if status.fault:  # a reset may have cleared it a moment ago: give the statuses in flight time
            status = self._status_without_fault(STATUS_WAIT)
        if status.fault:
            raise TrajectoryRejected(f"hardware ({status.hardware}) is stopped on a fault: {status.fault_message}; "
                                     "nothing moves until it is reset (its ~reset service, e.g. rosservice call /ethercat_master/reset)",
                                     Code.INVALID_GOAL)
        header = trajectory_goal.trajectory.header if hasattr(trajectory_goal, "trajectory") else trajectory_goal.header
        return self.executor.validate(goal_from_msg(trajectory_goal, self._start_time(header)))

    def _on_goal(self, handle):
        """actionlib goal callback (actionlib's lock held: see :mod:`.goal_answers` on the lock order)."""
        goal = handle.get_goal()
        try:
            validated = self._validated(goal)
            self.executor.start(validated, self.clock.now, self._lock, on_commit=lambda gid: self._accept(gid, handle))
        except TrajectoryRejected as exc:
            rospy.logwarn("follow_joint_trajectory goal rejected (%d): %s", exc.result_code, exc)
            handle.set_rejected(trajectory_result(exc), str(exc))
            return
        except Exception as exc:  # noqa: BLE001 -- a goal is always answered, a bug included
            rospy.logerr("follow_joint_trajectory goal: internal error:\n%s", traceback.format_exc())
            error = TrajectoryRejected(f"trajectory_server internal error ({type(exc).__name__}: {exc}); "
                                       "nothing changed", Code.INVALID_GOAL)
            handle.set_rejected(trajectory_result(error), str(error))
            return
        with self._lock:
            self._send_rows()  # the acceptance is made once this callback returns (actionlib's lock)
            self._report_outcomes()

    def _accept(self, gid, handle):
        """The goal took over in the executor (lock held): its acceptance is queued before any result."""
        self._handles[gid] = handle
        self._answers.call(handle.set_accepted)

    def _on_cancel(self, handle):
        """actionlib cancel callback (actionlib's lock held)."""
        with self._lock:
            for gid, h in list(self._handles.items()):
                if h == handle:
                    self.executor.cancel(gid, self.clock.now())
                    self._send_rows()
            self._report_outcomes()

    def _on_command(self, msg):
        try:
            validated = self._validated(msg)
            self.executor.start(validated, self.clock.now, self._lock)
        except TrajectoryRejected as exc:
            rospy.logwarn("~command trajectory rejected (%d): %s", exc.result_code, exc)
            return
        with self._lock:
            self._send_rows()
            self._report_outcomes()

    def _on_scaling(self, msg):
        with self._lock:
            try:
                self.executor.set_speed_scaling(msg.data, self.clock.now())
            except InvalidInput as exc:
                rospy.logwarn("~speed_scaling ignored: %s", exc)
                return
            self._send_rows()

    # ------------------------------------------------------------------ outputs
    def _send_rows(self):
        rows = self.executor.setpoint_rows(self.clock.now())
        if rows is not None:
            self._chunk_pub.publish(chunk_to_msg(rows, self.joint_names, self.executor.period))

    def _report_outcomes(self):
        """Queue the results of finished goals (lock held; the calls are made by :class:`GoalAnswers`)."""
        for outcome in self.executor.take_outcomes():
            handle = self._handles.pop(outcome.goal_id, None)
            if handle is None:
                continue
            result = outcome_result(outcome)
            if outcome.status is GoalStatus.SUCCEEDED:
                self._answers.call(handle.set_succeeded, result, outcome.error_string)
            elif outcome.status is GoalStatus.ABORTED:
                self._answers.call(handle.set_aborted, result, outcome.error_string)
            else:
                self._answers.call(handle.set_canceled, result, outcome.error_string)

    def _supervise(self):
        js, status = self._joint_state, self._status
        q, qd = ordered_positions(js, self.joint_names)
        # One time base: hardware/status reports the positions measured in its cycle, so the tolerances are
        # checked against the trajectory at that very cycle. A joint_states stamp has no cycle: mapping it
        # through the last status at the nominal period runs ahead while the bus holds its cycle counter (a
        # stall, lost frames) and put the set tens of ms ahead of the robot (a false path-tolerance abort).
        measured = status_positions(status, self.joint_names)
        if measured is not None:
            q, measured_cycle = measured, int(status.cycle)
        else:
            measured_cycle = self.clock.cycle_at(js.header.stamp.to_sec())
        with self._lock:
            new_underrun = status.underrun and status.underrun_count != self._handled_underruns
            if new_underrun or (status.fault and not self._fault_handled):
                if not self._recovering:
                    why = status.fault_message if status.fault else "setpoint buffer underrun"
                    rospy.logwarn("trajectory_server: hardware stopped the motion (%s); restarting from the "
                                  "measured position once at rest", why)
                    self.executor.abort(self.clock.now(), HARDWARE_STOP_RESULT_CODE,
                                        f"hardware ({status.hardware}) stopped the motion: {why}")
                    self._recovering = True
                if not status.moving:
                    # Restart from where the hardware stopped (its buffer holds there).
                    self.executor.reset(self.clock.now(), q)
                    self._recovering = False
                    self._handled_underruns = status.underrun_count
                    self._fault_handled = status.fault
            if not status.fault:
                if self._fault_handled and not status.moving:
                    # the hardware was reset (its drives re-enabled holding where they are): hold the
                    # measured position from now on, not the one read while the drives still stopped
                    self.executor.reset(self.clock.now(), q)
                self._fault_handled = False
            state = self.executor.update(measured_cycle, q, qd)
            self._send_rows()
            self._report_outcomes()
        now = rospy.get_time()
        if now >= self._next_state_time:
            self._next_state_time = now + self._state_period
            self._publish_state(state, js.header.stamp)

    def _publish_state(self, state, stamp):
        msg = JointTrajectoryControllerState()
        msg.header.stamp = stamp
        msg.joint_names = list(self.joint_names)
        msg.desired = point_msg(state.desired_position, state.desired_velocity, state.desired_acceleration)
        msg.actual = point_msg(state.actual_position, state.actual_velocity)
        msg.error = point_msg(state.position_error, state.velocity_error)
        self._state_pub.publish(msg)
        with self._lock:
            handle = self._handles.get(self.executor.active_goal_id)
        if handle is not None:
            fb = FollowJointTrajectoryFeedback(header=msg.header, joint_names=msg.joint_names, desired=msg.desired,
                                               actual=msg.actual, error=msg.error)
            self._answers.call(handle.publish_feedback, fb)

    def spin(self):
        """Supervise at SUPERVISION_RATE until shutdown."""
        rate = rospy.Rate(SUPERVISION_RATE)
        while not rospy.is_shutdown():
            try:
                self._supervise()
            except Exception:  # noqa: BLE001 -- supervision must outlive a bug in one cycle, and say it
                rospy.logerr_throttle(1.0, "trajectory_server: supervision cycle failed:\n%s", traceback.format_exc())
            try:
                rate.sleep()
            except rospy.ROSInterruptException:
                break
