#!/usr/bin/env python3
"""`rostopic echo -n 1` of every topic the stack publishes (test/topic_echo.test) prints a message and
exits 0, as a user runs it. A LIN is planned and executed while the echoes wait, so the topics that
carry only motions (action feedback/result, setpoints) publish too."""
import os
import subprocess
import sys
import unittest

import rosgraph
import rospy
import rostest

from industrial_motion.errors import MoveItErrorCode
from industrial_motion.srv import PlanMotion, PlanMotionRequest

#: s, one `rostopic echo` (process start-up on a loaded machine + the first message).
ECHO_TIMEOUT = 300.0
#: s, the whole stack up (every node advertised its topics) on a loaded machine.
STARTUP_TIMEOUT = 120.0
#: Topics the stack must publish (more may be published; every one is echoed).
EXPECTED = ("/tf", "/tf_static", "/joint_states", "/hardware/status", "/hardware/setpoints", "/diagnostics",
            "/motion_planner/markers", "/arm_controller/follow_joint_trajectory/status",
            "/arm_controller/follow_joint_trajectory/feedback", "/arm_controller/follow_joint_trajectory/result",
            "/trajectory_server/state", "/rosout")


class TopicEcho(unittest.TestCase):

    def test_every_published_topic_echoes_one_message(self):
        rospy.init_node("topic_echo_test", anonymous=True)
        rospy.wait_for_service("motion_planner/plan_motion", timeout=120.0)
        rospy.wait_for_message("joint_states", rospy.AnyMsg, timeout=60.0)
        # Every node advertises its topics when it is up (the trajectory server after its hardware is
        # found): wait for the expected ones, with a generous timeout, rather than for a few of them.
        deadline = rospy.get_time() + STARTUP_TIMEOUT
        while True:
            publishers, _, _ = rosgraph.Master("/topic_echo_test").getSystemState()
            topics = sorted(t for t, nodes in publishers if any(n != rospy.get_name() for n in nodes))
            missing = [name for name in EXPECTED if name not in topics]
            if not missing or rospy.get_time() > deadline:
                break
            rospy.sleep(0.2)
        self.assertEqual(missing, [], f"not published within {STARTUP_TIMEOUT:g} s; published: {topics}")
        echoes = {t: subprocess.Popen(["rostopic", "echo", "-n", "1", "--noarr", t], stdout=subprocess.PIPE,
                                      stderr=subprocess.PIPE, text=True, env=dict(os.environ)) for t in topics}
        # Wait until every echo has subscribed or already exited (it got its message and unsubscribed),
        # then move the robot (feedback, result, setpoints).
        master = rosgraph.Master("/topic_echo_test")
        deadline = rospy.get_time() + ECHO_TIMEOUT
        while rospy.get_time() < deadline:
            subscribed = {t for t, nodes in master.getSystemState()[1] if any("rostopic" in n for n in nodes)}
            exited = {t for t, proc in echoes.items() if proc.poll() is not None}
            if set(topics) <= subscribed | exited:
                break
            rospy.sleep(0.2)
        req = PlanMotionRequest(motion_type=PlanMotionRequest.LIN, relative_position=True, keep_orientation=True,
                                tcp_speed=0.1, execute=True)
        req.goal_pose.pose.position.z = -0.03
        res = rospy.ServiceProxy("motion_planner/plan_motion", PlanMotion)(req)
        self.assertEqual(res.error_code, MoveItErrorCode.SUCCESS, res.error_message)
        failed = []
        for topic, proc in echoes.items():
            try:
                out, err = proc.communicate(timeout=ECHO_TIMEOUT)
            except subprocess.TimeoutExpired:
                proc.kill()
                out, err = proc.communicate()
                failed.append(f"{topic}: no message within {ECHO_TIMEOUT:g} s {err.strip()}")
                continue
            if proc.returncode != 0 or not out.strip():
                failed.append(f"{topic}: exit {proc.returncode}: {err.strip()[-300:]}")
        self.assertEqual(failed, [])


if __name__ == "__main__":
    rostest.rosrun("industrial_motion", "topic_echo", TopicEcho, sys.argv)
