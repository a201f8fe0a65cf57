#!/usr/bin/env python3
"""PlanMotion answers of the running motion_planner (test/plan_motion.test): every malformed request is a
response with its MoveIt code and a message naming the field (never a service exception), the speed
rule of srv/PlanMotion.srv shows in `warnings` and `max_tcp_speed`, and `summary_only` leaves out the
1 kHz points. The README's `rosservice call` example is run as pasted."""
import os
import subprocess
import sys
import unittest

import numpy as np
import rospy
import rostest
import yaml

from industrial_motion.errors import MoveItErrorCode
from industrial_motion.model.kinematics import fk
from industrial_motion.ros.conversions import matrix_from_pose, pose_from_matrix
from industrial_motion.ros.params import robot_from_params
from industrial_motion.srv import PlanMotion, PlanMotionRequest
from sensor_msgs.msg import JointState

Q0 = [0.0, 0.0, 0.0, 0.0, 0.5, 0.0]
REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
#: s, a rosservice call (process start + one LIN plan).
ROSSERVICE_TIMEOUT = 60.0


class PlanMotionAnswers(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        rospy.init_node("plan_motion_test", anonymous=True)
        rospy.wait_for_service("motion_planner/plan_motion", timeout=60.0)
        cls.plan = rospy.ServiceProxy("motion_planner/plan_motion", PlanMotion)
        cls.model = robot_from_params()
        rospy.wait_for_message("joint_states", JointState, timeout=30.0)

    def request(self, motion_type, offset=(0.0, 0.1, 0.0), **fields):
        req = PlanMotionRequest(motion_type=motion_type, **fields)
        if not len(req.start_state.name):
            req.start_state = JointState(name=list(self.model.joint_names), position=Q0)
        goal = fk(self.model, np.array(Q0))
        goal[:3, 3] += offset
        req.goal_pose.header.frame_id = self.model.base_link
        req.goal_pose.pose = pose_from_matrix(goal)
        return req

    def test_start_state_with_5_positions_for_6_names_is_rejected_naming_the_field(self):
        req = self.request(PlanMotionRequest.LIN,
                           start_state=JointState(name=list(self.model.joint_names), position=Q0[:5]))
        res = self.plan(req)
        self.assertEqual(res.error_code, MoveItErrorCode.INVALID_ROBOT_STATE, res.error_message)
        self.assertIn("start_state.position has 5 values for 6 names", res.error_message)

    def test_circ_without_an_auxiliary_point_is_rejected_as_absent(self):
        res = self.plan(self.request(PlanMotionRequest.CIRC))
        self.assertEqual(res.error_code, MoveItErrorCode.INVALID_GOAL_CONSTRAINTS, res.error_message)
        self.assertIn("needs an auxiliary point and none was given", res.error_message)

    def test_an_unknown_aux_mode_is_rejected(self):
        res = self.plan(self.request(PlanMotionRequest.CIRC, circ_aux_mode=7))
        self.assertEqual(res.error_code, MoveItErrorCode.INVALID_GOAL_CONSTRAINTS, res.error_message)
        self.assertIn("circ_aux_mode = 7", res.error_message)

    def test_a_non_unit_quaternion_is_normalised_with_a_warning(self):
        req = self.request(PlanMotionRequest.LIN, tcp_speed=0.2, summary_only=True)
        o = req.goal_pose.pose.orientation
        o.x, o.y, o.z, o.w = 2 * o.x, 2 * o.y, 2 * o.z, 2 * o.w
        res = self.plan(req)
        self.assertEqual(res.error_code, MoveItErrorCode.SUCCESS, res.error_message)
        self.assertTrue(any("orientation" in w and "norm 2: normalised" in w for w in res.warnings), res.warnings)

    def test_a_zero_quaternion_is_rejected_naming_the_field(self):
        req = self.request(PlanMotionRequest.LIN)
        o = req.goal_pose.pose.orientation
        o.x, o.y, o.z, o.w = 0.0, 0.0, 0.0, 0.0
        res = self.plan(req)
        self.assertEqual(res.error_code, MoveItErrorCode.INVALID_GOAL_CONSTRAINTS, res.error_message)
        self.assertIn("goal_pose.pose", res.error_message)

    def test_a_speed_above_the_cartesian_limit_is_capped_with_the_achieved_speed(self):
        res = self.plan(self.request(PlanMotionRequest.LIN, tcp_speed=10.0, summary_only=True))
        self.assertEqual(res.error_code, MoveItErrorCode.SUCCESS, res.error_message)
        self.assertTrue(any("capped to 6.2 m/s" in w and f"achieved peak {res.max_tcp_speed:.4g} m/s" in w
                            for w in res.warnings), res.warnings)

    def test_summary_only_leaves_out_the_points_and_keeps_the_summary(self):
        full = self.plan(self.request(PlanMotionRequest.LIN, tcp_speed=0.2))
        summary = self.plan(self.request(PlanMotionRequest.LIN, tcp_speed=0.2, summary_only=True))
        for res in (full, summary):
            self.assertEqual(res.error_code, MoveItErrorCode.SUCCESS, res.error_message)
        self.assertEqual(len(summary.trajectory.points), 0)
        self.assertEqual(len(summary.cartesian_path.poses), 0)
        self.assertEqual(summary.trajectory_points, len(full.trajectory.points))
        self.assertAlmostEqual(summary.path_length, 0.1, delta=1e-3)
        self.assertAlmostEqual(summary.max_tcp_speed, 0.2, delta=0.002)
        self.assertEqual(list(summary.warnings), [])

    def test_a_relative_goal_with_the_kept_orientation_ends_at_the_offset_start_pose(self):
        req = PlanMotionRequest(motion_type=PlanMotionRequest.LIN, relative_position=True, keep_orientation=True,
                                start_state=JointState(name=list(self.model.joint_names), position=Q0))
        req.goal_pose.pose.position.y = 0.1  # orientation left (0, 0, 0, 0): not read with keep_orientation
        res = self.plan(req)
        self.assertEqual(res.error_code, MoveItErrorCode.SUCCESS, res.error_message)
        expected = fk(self.model, np.array(Q0))
        expected[:3, 3] += [0.0, 0.1, 0.0]
        np.testing.assert_allclose(matrix_from_pose(res.cartesian_path.poses[-1]), expected, atol=1e-6)

    def test_the_readme_rosservice_example_answers_success_in_a_few_lines(self):
        with open(os.path.join(REPO, "README.md")) as f:
            commands = [line.strip() for line in f if line.startswith("rosservice call /motion_planner/plan_motion")]
        self.assertEqual(len(commands), 1, commands)
        command = commands[0]
        self.assertIn("$(cat $(rospack find industrial_motion)/config/requests/lin_tool_y.yaml)", command)
        proc = subprocess.run(["bash", "-c", command], capture_output=True, text=True, timeout=ROSSERVICE_TIMEOUT)
        self.assertEqual(proc.returncode, 0, proc.stdout + proc.stderr)
        answer = yaml.safe_load(proc.stdout)
        self.assertEqual(answer["error_code"], MoveItErrorCode.SUCCESS, proc.stdout)
        self.assertAlmostEqual(answer["path_length"], 0.05, delta=1e-3)
        self.assertLess(len(proc.stdout.splitlines()), 60, proc.stdout)


if __name__ == "__main__":
    rostest.rosrun("industrial_motion", "plan_motion", PlanMotionAnswers, sys.argv)
