#!/usr/bin/env python3
"""A trajectory through trajectory_server -> bridge -> ethercat_master -> virtual drives, then a
drive fault during a goal: the goal aborts naming the slave, the other joints hold, a goal sent
while faulted is rejected naming the fault, ~reset recovers and a new goal executes; a 100 ms gap of the
process data mid-motion delays the motion and never aborts it. Ground truth for "hold" and the final position: joint_states
of the master (actual positions read from the drives' 0x6064)."""
import sys
import threading
import unittest

import actionlib
import numpy as np
import rospy
import rostest
from actionlib_msgs.msg import GoalStatus
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from industrial_motion.ros.names import DEFAULT_ACTION_NS
from industrial_motion.msg import FollowJointTrajectoryAction, FollowJointTrajectoryGoal, HardwareStatus
from industrial_motion.srv import InjectFault

JOINTS = [f"joint_{k}" for k in range(1, 7)]
ACTION = DEFAULT_ACTION_NS
FINAL_TOLERANCE = 2e-3   # rad; the server's goal tolerance is 0.01 rad
HOLD_TOLERANCE = 1e-5    # rad, two joint_states of a holding joint 0.3 s apart
FAULT_SLAVE = 3


class Recorder:
    def __init__(self):
        self.lock = threading.Lock()
        self.q = None
        self.status = None
        rospy.Subscriber("joint_states", JointState, self._on_joints, queue_size=50)
        rospy.Subscriber("hardware/status", HardwareStatus, self._on_status, queue_size=10)

    def _on_joints(self, msg):
        index = [msg.name.index(j) for j in JOINTS]
        with self.lock:
            self.q = np.asarray(msg.position)[index]

    def _on_status(self, msg):
        with self.lock:
            self.status = msg

    def position(self):
        with self.lock:
            return None if self.q is None else self.q.copy()

    def wait(self, predicate, timeout):
        deadline = rospy.get_time() + timeout
        while rospy.get_time() < deadline and not rospy.is_shutdown():
            if predicate():
                return True
            rospy.sleep(0.01)
        return predicate()


class EthercatExecution(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("ethercat_execution_test")
        cls.rec = Recorder()
        cls.client = actionlib.SimpleActionClient(ACTION, FollowJointTrajectoryAction)
        assert cls.client.wait_for_server(rospy.Duration(60.0)), "no action server"
        assert cls.rec.wait(lambda: cls.rec.status is not None and cls.rec.position() is not None and
                            all(s == "OPERATION_ENABLED" for s in cls.rec.status.drive_states), 60.0), \
            "master not operational"
        rospy.wait_for_service("virtual_drives/inject_fault", 30.0)
        rospy.wait_for_service("ethercat_master/reset", 30.0)
        cls.inject = rospy.ServiceProxy("virtual_drives/inject_fault", InjectFault)
        cls.reset = rospy.ServiceProxy("ethercat_master/reset", Trigger)
        # the drives' bus runs in a process of its own (no rospy): nothing misses frames at start-up
        assert not cls.rec.status.fault, f"fault before the first goal: {cls.rec.status.fault_message}"

    def goal(self, target, duration):
        traj = JointTrajectory(joint_names=JOINTS)
        traj.points = [JointTrajectoryPoint(positions=list(target), velocities=[0.0] * 6, accelerations=[0.0] * 6,
                                            time_from_start=rospy.Duration(duration))]
        return FollowJointTrajectoryGoal(trajectory=traj)

    def execute(self, delta, duration):
        start = self.rec.position()
        target = start + np.asarray(delta)
        self.client.send_goal(self.goal(target, duration))
        return target

    def test_1_trajectory_reaches_the_goal_on_the_virtual_drives(self):
        target = self.execute([0.3, -0.2, 0.25, -0.4, 0.3, 0.5], 2.0)
        self.assertTrue(self.client.wait_for_result(rospy.Duration(10.0)))
        result = self.client.get_result()
        self.assertEqual(result.error_code, 0, result.error_string)
        rospy.sleep(0.2)
        np.testing.assert_allclose(self.rec.position(), target, atol=FINAL_TOLERANCE)
        self.assertFalse(self.rec.status.fault)

    def test_2_drive_fault_aborts_naming_the_slave_others_hold_reset_recovers(self):
        target = self.execute([-0.4, 0.3, -0.3, 0.4, -0.3, -0.5], 3.0)
        rospy.sleep(1.0)  # mid-motion
        self.assertTrue(self.inject(kind="drive_fault", slave=FAULT_SLAVE, value=0.0, error_code=0x2310).success)
        self.assertTrue(self.client.wait_for_result(rospy.Duration(10.0)))
        result = self.client.get_result()
        self.assertNotEqual(result.error_code, 0)
        self.assertIn(f"slave {FAULT_SLAVE} 'j{FAULT_SLAVE}_drive'", result.error_string)
        # the result and hardware/status come on two connections: wait for the status to say it too
        self.assertTrue(self.rec.wait(lambda: self.rec.status.fault and "0x603F = 0x2310" in self.rec.status.fault_message,
                                      5.0), self.rec.status)
        rospy.sleep(0.5)
        held = self.rec.position()
        rospy.sleep(0.3)
        others = [k for k in range(6) if k != FAULT_SLAVE - 1]
        np.testing.assert_allclose(self.rec.position()[others], held[others], atol=HOLD_TOLERANCE)
        self.assertTrue(np.all(np.abs(held - target) > 1e-3), "the faulted goal must not have completed")
        # a goal sent while the hardware is faulted is rejected at once, naming the fault; nothing moves
        self.execute([0.1, 0.0, 0.0, 0.0, 0.0, 0.0], 1.0)
        self.assertTrue(self.client.wait_for_result(rospy.Duration(10.0)))
        self.assertEqual(self.client.get_state(), GoalStatus.REJECTED)
        result = self.client.get_result()
        self.assertEqual(result.error_code, -1, result.error_string)
        self.assertIn("stopped on a fault", result.error_string)
        self.assertIn("0x2310", result.error_string)
        np.testing.assert_allclose(self.rec.position()[others], held[others], atol=HOLD_TOLERANCE)
        response = self.reset()
        self.assertTrue(response.success, response.message)
        self.assertTrue(self.rec.wait(lambda: not self.rec.status.fault and
                                      all(s == "OPERATION_ENABLED" for s in self.rec.status.drive_states), 5.0))
        # a new goal executes after the reset
        target = self.execute([0.2, 0.2, 0.2, 0.2, 0.2, 0.2], 1.5)
        self.assertTrue(self.client.wait_for_result(rospy.Duration(10.0)))
        result = self.client.get_result()
        self.assertEqual(result.error_code, 0, result.error_string)
        rospy.sleep(0.2)
        np.testing.assert_allclose(self.rec.position(), target, atol=FINAL_TOLERANCE)

    def test_3_a_gap_in_the_process_data_mid_motion_delays_the_motion_and_never_aborts_it(self):
        """A 100 ms link outage (timed by the virtual drives themselves) while joint_6 moves at 1.4 rad/s: the
        bus cycle counter (the clock of execution) holds, the motion resumes where it stopped and ends
        SUCCESSFUL. The server checks the positions hardware/status reports with their cycle; read through
        joint_states stamps and the nominal period it saw the set up to 100 ms (0.14 rad) ahead and aborted."""
        self.assertFalse(self.rec.status.fault, self.rec.status.fault_message)
        target = self.execute([0.0, 0.0, 0.0, 0.0, 0.0, 1.5], 2.0)
        rospy.sleep(1.0)   # about the peak speed of the quintic
        lost_before = self.rec.status.lost_frames
        self.assertTrue(self.inject(kind="silence", slave=0, value=0.1, error_code=0).success)
        self.assertTrue(self.client.wait_for_result(rospy.Duration(15.0)))
        result = self.client.get_result()
        self.assertEqual(result.error_code, 0, result.error_string)
        self.assertGreater(self.rec.status.lost_frames, lost_before + 50)   # the gap happened
        self.assertGreaterEqual(self.rec.status.longest_gap, 0.09)
        self.assertFalse(self.rec.status.fault, self.rec.status.fault_message)
        rospy.sleep(0.2)
        np.testing.assert_allclose(self.rec.position(), target, atol=FINAL_TOLERANCE)

if __name__ == "__main__":
    rostest.rosrun("industrial_motion", "ethercat_execution", EthercatExecution, sys.argv)
