#!/usr/bin/env python3
"""trajectory_server through a real actionlib client on sim_hardware: every rejection code, replacement
mid-motion, cancel mid-LIN, empty-trajectory stop, future start stamp, online speed scaling, a burst
of goals, cancels and commands.

Continuity is checked on the played setpoint stream rebuilt from hardware/setpoints (bridge rule)."""
import sys
import unittest

import actionlib
import numpy as np
import rospy
import rostest
from actionlib_msgs.msg import GoalStatus
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from industrial_motion.planning.cartesian import LineSegment
from industrial_motion.errors import FollowJointTrajectoryErrorCode as Code
from industrial_motion.errors import MoveItErrorCode
from industrial_motion.model.kinematics import fk
from industrial_motion.msg import FollowJointTrajectoryAction, FollowJointTrajectoryGoal
from industrial_motion.planning.tcp_deviation import tcp_deviation

from stack_fixture import ACTION, StackFixture, wait_for as _wait_for

#: Relative tolerance on the joint acceleration limits for the streamed setpoints (controller.yaml
#: acceleration_limit_tolerance, the limit check's tolerance on accepted goals).
ACCELERATION_TOLERANCE = 0.05
#: m, TCP distance from the line during and after a cancelled LIN.
CANCEL_LINE_TOLERANCE = 0.5e-3
START = [0.0, 0.0, 0.0, 0.0, 0.5, 0.0]
#: goals sent in the burst of the concurrency test.
BURST_GOALS = 40

fixture = None


def point(t, positions, velocities=()):
    return JointTrajectoryPoint(positions=list(positions), velocities=list(velocities),
                                time_from_start=rospy.Duration.from_sec(t))


def goal_of(names, points, stamp=None):
    g = FollowJointTrajectoryGoal()
    g.trajectory.joint_names = list(names)
    g.trajectory.points = points
    if stamp is not None:
        g.trajectory.header.stamp = stamp
    return g


#: s, generous bound of every wait on an event (the event itself ends the wait).
EVENT_TIMEOUT = 20.0


def wait_for(predicate, timeout=EVENT_TIMEOUT):
    """:func:`stack_fixture.wait_for` with this test's event timeout."""
    return _wait_for(predicate, timeout)


def stream_now():
    """Current cycle of the setpoint stream: the bus cycle minus the hardware's cycle offset (rows of
    a chunk are played at first_cycle + cycle_offset)."""
    return fixture.cycle_now() - fixture.status.cycle_offset


def played_offset(trajectory_id):
    """Bus cycle - stream cycle at which the hardware played the trajectory (HardwareStatus.started_*)."""
    status = fixture.status
    i = list(status.started_trajectory_ids).index(trajectory_id)
    return status.started_cycles[i] - status.started_first_cycles[i]


def cancel_unless_done(handle):
    """Cancel an actionlib ClientGoalHandle unless its result came already: rospy's actionlib moves a
    DONE goal back to WAITING_FOR_CANCEL_ACK on cancel() and then waits for a result that never
    comes again (C++ actionlib ignores such a cancel)."""
    with handle.comm_state_machine.mutex:
        if handle.get_comm_state() != actionlib.CommState.DONE:
            handle.cancel()


class TrajectoryServer(unittest.TestCase):

    def new_client(self):
        c = actionlib.SimpleActionClient(ACTION, FollowJointTrajectoryAction)
        self.assertTrue(c.wait_for_server(rospy.Duration(10)))
        return c

    def run_goal(self, goal, timeout=20.0):
        fixture.client.send_goal(goal)
        self.assertTrue(fixture.client.wait_for_result(rospy.Duration(timeout)))
        return fixture.client.get_state(), fixture.client.get_result()

    def go_to(self, q, duration=1.5):
        state, result = self.run_goal(goal_of(fixture.model.joint_names, [point(duration, q, [0.0] * 6)]))
        self.assertEqual(state, GoalStatus.SUCCEEDED, result.error_string)
        self.assertTrue(fixture.wait_at_rest())

    def assert_stream_within_limits(self, c0, c1):
        cycles, p, v, _ = fixture.stream.played(c0, c1)
        self.assertGreater(len(cycles), 100)
        self.assertTrue(np.all(np.diff(cycles) == 1), "the stream has gaps")
        dt = fixture.stream.period
        amax = fixture.model.max_acceleration * (1 + ACCELERATION_TOLERANCE)
        dv = np.abs(np.diff(v, axis=0)) / dt
        acc = np.abs(np.diff(p, n=2, axis=0)) / dt ** 2
        worst_v = np.max(dv / amax)
        worst_a = np.max(acc / amax)
        k = int(np.argmax(np.max(acc / amax, axis=1)))
        rospy.loginfo("stream cycles %d..%d: max |dv/dt| %.3f, max |d2p/dt2| %.3f of the limit (x%.2f) at cycle %d "
                      "(trajectory ids %s)", c0, c1, worst_v, worst_a, 1 + ACCELERATION_TOLERANCE, cycles[k + 1],
                      fixture.stream.played(cycles[k] - 2, cycles[k] + 4)[3].tolist())
        self.assertLessEqual(worst_v, 1.0)
        self.assertLessEqual(worst_a, 1.0)
        # Position steps consistent with the velocities (no jump hidden in the positions).
        np.testing.assert_allclose(np.diff(p, axis=0) / dt, 0.5 * (v[1:] + v[:-1]), atol=np.max(amax) * dt)
        return cycles, p, v

    # ------------------------------------------------------------------ rejections
    def test_every_rejection_code_from_a_real_action_client(self):
        names = list(fixture.model.joint_names)
        q = list(fixture.q())
        past = rospy.Time.from_sec(rospy.get_time() - 10.0)
        limit = fixture.model.upper[2]
        cases = [
            ("unknown joint", goal_of(names[:5] + ["elbow"], [point(1.0, q)]), Code.INVALID_JOINTS,
             "joint_names[5] 'elbow'"),
            ("duplicate joint", goal_of(names[:5] + [names[0]], [point(1.0, q)]), Code.INVALID_JOINTS, "duplicates"),
            ("non-increasing times", goal_of(names, [point(1.0, q), point(1.0, q)]), Code.INVALID_GOAL,
             "points[1].time_from_start"),
            ("NaN", goal_of(names, [point(1.0, q[:2] + [float("nan")] + q[3:])]), Code.INVALID_GOAL,
             "points[0].positions[2] (joint_3) = nan"),
            ("size mismatch", goal_of(names, [point(1.0, q[:5])]), Code.INVALID_GOAL, "points[0].positions has 5"),
            ("beyond a joint limit", goal_of(names, [point(2.0, q[:2] + [limit + 0.05] + q[3:])]), Code.INVALID_GOAL,
             "joint_3 position"),
            ("too fast", goal_of(names, [point(0.1, [q[0] + 1.5] + q[1:])]), Code.INVALID_GOAL, "joint_1 velocity"),
            ("old stamp", goal_of(names, [point(1.0, q)], stamp=past), Code.OLD_HEADER_TIMESTAMP, "header.stamp"),
        ]
        for label, goal, code, text in cases:
            with self.subTest(label):
                state, result = self.run_goal(goal, timeout=5.0)
                self.assertEqual(state, GoalStatus.REJECTED, label)
                self.assertEqual(result.error_code, code, result.error_string)
                self.assertIn(text, result.error_string)
        # The limit rejection names the time of the bad sample.
        state, result = self.run_goal(cases[5][1], timeout=5.0)
        self.assertRegex(result.error_string, r"t = [0-9.]+ s")
        # Nothing moved.
        self.assertTrue(fixture.wait_at_rest(hold=0.2))
        np.testing.assert_allclose(fixture.q(), q, atol=1e-6)

    # ------------------------------------------------------------------ replacement
    def test_replacement_mid_motion_keeps_the_setpoint_stream_within_limits(self):
        self.go_to(START)
        names = fixture.model.joint_names
        first = self.new_client()
        a = np.array(START)
        b = a + [1.0, 0.4, -0.3, 0.5, -0.3, 0.6]
        c0 = stream_now()
        first.send_goal(goal_of(names, [point(0.8, 0.5 * (a + b)), point(1.6, b)]))
        rospy.sleep(0.6)
        target = a + [-0.4, 0.2, 0.1, -0.5, 0.2, -0.4]
        state, result = self.run_goal(goal_of(names, [point(1.0, 0.5 * (a + target) + [0.2, 0, 0, 0, 0, 0]),
                                                      point(2.0, target)]))
        self.assertEqual(state, GoalStatus.SUCCEEDED, result.error_string)
        self.assertTrue(first.wait_for_result(rospy.Duration(1.0)))
        self.assertEqual(first.get_state(), GoalStatus.PREEMPTED)
        self.assertTrue(fixture.wait_at_rest())
        self.assert_stream_within_limits(c0, stream_now())
        np.testing.assert_allclose(fixture.q(), target, atol=1e-3)

    def test_future_stamp_delays_the_start(self):
        self.go_to(START)
        names = fixture.model.joint_names
        stamp = rospy.Time.from_sec(rospy.get_time() + 0.5)
        c0 = stream_now()
        goal = goal_of(names, [point(0.0, START), point(1.0, np.add(START, 0.3))], stamp=stamp)
        state, result = self.run_goal(goal)
        self.assertEqual(state, GoalStatus.SUCCEEDED, result.error_string)
        cycles, p, v, ids = fixture.stream.played(c0, stream_now())
        k = np.argmax(np.any(np.abs(v) > 1e-9, axis=1))
        first_move = cycles[k] + played_offset(ids[k])  # the bus cycle the hardware played it at
        t_first = fixture.status.header.stamp.to_sec() + (first_move - fixture.status.cycle) * fixture.stream.period
        rospy.loginfo("first moving setpoint %.4f s after the stamp", t_first - stamp.to_sec())
        # one time base: the motion never starts before its stamp (to 3 ms of the stamp -> cycle mapping);
        # a chunk that reaches the hardware late may only delay it (the hardware reports that start)
        self.assertGreaterEqual(t_first, stamp.to_sec() - 0.003)
        self.assertLess(t_first, stamp.to_sec() + 0.5, "started later than any delivery delay explains")

    # ------------------------------------------------------------------ stops
    def test_cancel_mid_lin_stops_within_limits_on_the_line(self):
        self.go_to(START)
        plan = fixture.wait_planner()
        start = fk(fixture.model, fixture.q())
        goal = start.copy()
        goal[:3, 3] += [0.0, 0.2, -0.1]
        res = plan(fixture.lin_request(goal, 0.5, execute=False))
        self.assertEqual(res.error_code, MoveItErrorCode.SUCCESS, res.error_message)
        c0 = stream_now()
        t0 = rospy.get_time()
        fixture.client.send_goal(FollowJointTrajectoryGoal(trajectory=res.trajectory))
        rospy.sleep(0.45 * res.trajectory_duration)
        fixture.client.cancel_goal()
        self.assertTrue(fixture.client.wait_for_result(rospy.Duration(5)))
        self.assertEqual(fixture.client.get_state(), GoalStatus.PREEMPTED)
        self.assertTrue(fixture.wait_at_rest())
        _, q, _ = fixture.joints.since(t0)
        line = LineSegment(start[:3, 3], goal[:3, 3], float(np.linalg.norm(goal[:3, 3] - start[:3, 3])))
        dev = tcp_deviation(fixture.model, q, line.distance, goal)
        rospy.loginfo("cancelled LIN: TCP max %.4f mm from the line, stopped %.1f mm before the goal",
                      dev.max * 1e3, dev.final_position_error * 1e3)
        self.assertLess(dev.max, CANCEL_LINE_TOLERANCE)
        self.assertGreater(dev.final_position_error, 0.02)  # stopped before the end
        self.assert_stream_within_limits(c0, stream_now())

    def test_empty_trajectory_stops_the_motion_and_succeeds(self):
        self.go_to(START)
        names = fixture.model.joint_names
        first = self.new_client()
        c0 = stream_now()
        first.send_goal(goal_of(names, [point(1.5, np.add(START, [1.0, 0, 0, 0, 0, 0]), [0.0] * 6)]))
        rospy.sleep(0.5)
        state, result = self.run_goal(goal_of([], []))
        self.assertEqual(state, GoalStatus.SUCCEEDED, result.error_string)
        self.assertTrue(first.wait_for_result(rospy.Duration(1.0)))
        self.assertEqual(first.get_state(), GoalStatus.PREEMPTED)
        self.assertTrue(fixture.wait_at_rest())
        self.assertLess(fixture.q()[0], START[0] + 0.95)
        self.assert_stream_within_limits(c0, stream_now())

    # ------------------------------------------------------------------ speed scaling
    def test_speed_scaling_slows_the_running_trajectory_without_a_velocity_jump(self):
        self.go_to(START)
        names = fixture.model.joint_names
        pub = rospy.Publisher("trajectory_server/speed_scaling", Float64, queue_size=1, latch=True)
        self.assertTrue(wait_for(lambda: pub.get_num_connections() > 0), "speed_scaling not connected")
        c0 = stream_now()
        fixture.client.send_goal(goal_of(names, [point(1.0, np.add(START, [0.8, 0.3, 0, 0, 0, 0]), [0.0] * 6)]))
        # Slow down once the motion is under way (joint_1 faster than 0.2 rad/s).
        self.assertTrue(wait_for(lambda: abs(fixture.joints.latest()[2][0]) > 0.2), "never moving")
        pub.publish(Float64(0.4))
        self.assertTrue(fixture.client.wait_for_result(rospy.Duration(10)))
        pub.publish(Float64(1.0))
        self.assertEqual(fixture.client.get_state(), GoalStatus.SUCCEEDED)
        cycles, p, v = self.assert_stream_within_limits(c0, stream_now())
        moving = cycles[np.any(np.abs(v) > 1e-9, axis=1)]
        duration = (moving[-1] - moving[0] + 1) * fixture.stream.period
        rospy.loginfo("1.0 s trajectory slowed to speed scaling 0.4 mid-motion played in %.3f s", duration)
        # Slowed after at most half the motion (joint_1 peaks at 1.5 rad/s at 0.5 s): >= 0.5 + 0.5 / 0.4 s.
        self.assertGreater(duration, 1.5)

    # ------------------------------------------------------------------ concurrency
    def test_goals_cancels_and_commands_in_a_burst_each_get_one_answer(self):
        """Goals that replace each other every 20-60 ms, cancels and ~command trajectories between them:
        every goal reaches a terminal state, the last one succeeds and the server still answers.

        (The goal callback runs under actionlib's lock and takes the server's; an answer made while
        holding the server's lock deadlocked the server here.)"""
        self.go_to(START)
        names = fixture.model.joint_names
        client = actionlib.ActionClient(ACTION, FollowJointTrajectoryAction)
        self.assertTrue(client.wait_for_server(rospy.Duration(10)))
        pub = rospy.Publisher("trajectory_server/command", JointTrajectory, queue_size=10)
        self.assertTrue(wait_for(lambda: pub.get_num_connections() > 0), "command not connected")
        handles = []
        for i in range(BURST_GOALS):
            target = np.add(START, 0.05 * np.sin(i + np.arange(6)))
            handles.append(client.send_goal(goal_of(names, [point(0.3, target)])))
            if i % 4 == 1:
                cancel_unless_done(handles[-2])
            if i % 5 == 2:
                pub.publish(JointTrajectory(joint_names=list(names), points=[point(0.3, START)]))
            rospy.sleep(0.02 * (1 + i % 3))
        self.assertTrue(wait_for(lambda: all(h.get_comm_state() == actionlib.CommState.DONE for h in handles)),
                        "goals never answered (index, comm state, status): "
                        f"{[(i, h.get_comm_state(), h.get_goal_status()) for i, h in enumerate(handles) if h.get_comm_state() != actionlib.CommState.DONE]}")
        states = [h.get_goal_status() for h in handles]
        self.assertEqual(states[-1], GoalStatus.SUCCEEDED, handles[-1].get_goal_status_text())
        self.assertTrue(set(states[:-1]) <= {GoalStatus.PREEMPTED, GoalStatus.RECALLED, GoalStatus.SUCCEEDED},
                        states)
        self.assertTrue(fixture.wait_at_rest())
        self.go_to(START)

    # ------------------------------------------------------------------ topics
    def test_command_topic_moves_without_an_action_and_feedback_is_published_for_goals(self):
        self.go_to(START)
        names = fixture.model.joint_names
        pub = rospy.Publisher("trajectory_server/command", JointTrajectory, queue_size=1)
        self.assertTrue(wait_for(lambda: pub.get_num_connections() > 0), "command not connected")
        target = np.add(START, [0.2, -0.1, 0.1, 0.0, 0.1, -0.2])
        msg = JointTrajectory(joint_names=list(names), points=[point(0.8, target)])
        pub.publish(msg)
        self.assertTrue(wait_for(lambda: np.max(np.abs(fixture.q() - target)) < 1e-3), "target not reached")
        self.assertTrue(fixture.wait_at_rest())
        np.testing.assert_allclose(fixture.q(), target, atol=1e-3)
        feedback = []
        fixture.client.send_goal(goal_of(names, [point(0.8, START)]), feedback_cb=feedback.append)
        self.assertTrue(fixture.client.wait_for_result(rospy.Duration(5)))
        self.assertEqual(fixture.client.get_state(), GoalStatus.SUCCEEDED)
        self.assertGreater(len(feedback), 20)  # ~50 Hz over 0.8 s
        fb = feedback[len(feedback) // 2]
        self.assertEqual(list(fb.joint_names), list(names))
        np.testing.assert_allclose(np.subtract(fb.desired.positions, fb.actual.positions), fb.error.positions,
                                   atol=1e-12)


if __name__ == "__main__":
    fixture = StackFixture("trajectory_server_test")
    rostest.rosrun("industrial_motion", "trajectory_server_semantics", TrajectoryServer, sys.argv)
