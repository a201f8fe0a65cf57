#!/usr/bin/env python3
"""Killing trajectory_server (SIGKILL) mid-motion: sim_hardware's buffer runs dry, it stops every joint
within its acceleration limit (measured on the actual joint_states) and reports the underrun."""
import os
import signal
import sys
import unittest
import xmlrpc.client

import numpy as np
import rosgraph
import rospy
import rostest
from trajectory_msgs.msg import JointTrajectoryPoint

from industrial_motion.msg import FollowJointTrajectoryGoal

from stack_fixture import StackFixture, wait_for as _wait_for

#: Relative tolerance on the joint acceleration limits for the *measured* stop: the buffer commands
#: exactly the limit; the 40 Hz drive loop adds its transient on top of the commanded ramp.
MEASURED_ACCELERATION_TOLERANCE = 0.15
#: s, measured joint accelerations are velocity differences over this window (joint_states at 500 Hz).
ACCELERATION_WINDOW = 0.01

#: s, generous bound of every wait on an event (the event itself ends the wait).
EVENT_TIMEOUT = 20.0

fixture = None


def wait_for(predicate, timeout=EVENT_TIMEOUT):
    """:func:`stack_fixture.wait_for` with this test's event timeout."""
    return _wait_for(predicate, timeout)


class HardwareStop(unittest.TestCase):

    def test_killing_trajectory_server_mid_motion_stops_the_joints_within_limits(self):
        names = fixture.model.joint_names
        q0 = fixture.q()
        delta = np.array([1.2, 0.5, -0.4, 0.8, -0.5, 1.0])
        goal = FollowJointTrajectoryGoal()
        goal.trajectory.joint_names = list(names)
        goal.trajectory.points = [JointTrajectoryPoint(positions=list(q0 + delta), velocities=[0.0] * 6,
                                                       time_from_start=rospy.Duration(2.0))]
        underruns_before = fixture.status.underrun_count
        fixture.client.send_goal(goal)
        # Kill at speed: once a joint moves faster than 0.3 rad/s (mid-motion of the 2 s goal).
        self.assertTrue(wait_for(lambda: np.max(np.abs(fixture.joints.latest()[2])) > 0.3), "never moving")
        master = rosgraph.Master("/hardware_stop_test")
        uri = master.lookupNode("/trajectory_server")
        _, _, pid = xmlrpc.client.ServerProxy(uri).getPid("/hardware_stop_test")
        t_kill = rospy.get_time()
        os.kill(pid, signal.SIGKILL)
        self.assertTrue(wait_for(lambda: fixture.status.underrun_count == underruns_before + 1
                                 and not fixture.status.moving), "no underrun stop")
        self.assertTrue(fixture.wait_at_rest(), "not at rest after the underrun stop")
        t, q, qd = fixture.joints.since(t_kill)
        status = fixture.status
        self.assertTrue(status.underrun)
        self.assertEqual(status.underrun_count, underruns_before + 1)
        self.assertFalse(status.moving)
        # The setpoints already queued (lookahead) are played first, then the underrun stop.
        # joint_states repeats a state when the sim cycle thread was descheduled: one sample per stamp.
        t, first = np.unique(t, return_index=True)
        qd = qd[first]
        later = np.searchsorted(t, t + ACCELERATION_WINDOW)
        valid = later < len(t)
        acc = np.abs(qd[later[valid]] - qd[valid]) / (t[later[valid]] - t[valid])[:, None]
        ratio = np.max(acc / fixture.model.max_acceleration, axis=0)
        rospy.loginfo("stop after SIGKILL: peak measured |a| / a_max per joint %s; at rest after %.3f s",
                      np.round(ratio, 3).tolist(), t[np.argmax(np.all(np.abs(qd) < 1e-3, axis=1))] - t_kill)
        self.assertLessEqual(np.max(ratio), 1.0 + MEASURED_ACCELERATION_TOLERANCE)


if __name__ == "__main__":
    fixture = StackFixture("hardware_stop_test")
    rostest.rosrun("industrial_motion", "hardware_stop", HardwareStop, sys.argv)
