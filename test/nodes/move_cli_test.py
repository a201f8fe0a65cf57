#!/usr/bin/env python3
"""The `move` command-line tool, run as a user runs it (`rosrun industrial_motion move ...`), against
the stack of test/move_cli.test: it plans, executes, prints the result code, the durations and the
measured path error, and exits 0; a goal out of reach is reported as unreachable with its distance
from the workspace and exits 1; a request the planner rejects as malformed is one line and exit 2
(the usage errors found before connecting are test/unit/test_move_cli_usage.py); a YAML program runs
as one blended motion sequence, after a PTP to its start.
"""
import os
import re
import subprocess
import sys
import unittest

import rospy
import rostest

#: s, one `move` run (stack already up: planning + a motion of about a second + its record tail).
MOVE_TIMEOUT = 90.0
#: mm, printed executed path error of a LIN / CIRC on sim hardware (test/motion_execution.test: 0.5 mm).
PATH_ERROR_LIMIT_MM = 0.5


def move(*args, timeout=MOVE_TIMEOUT):
    """(exit status, stdout + stderr) of `rosrun industrial_motion move ARGS`."""
    proc = subprocess.run(["rosrun", "industrial_motion", "move", *args], capture_output=True, text=True,
                          timeout=timeout, env=dict(os.environ))
    return proc.returncode, proc.stdout + proc.stderr


def printed_path_error_mm(out):
    m = re.search(r"path error: max ([0-9.]+) mm", out)
    return float(m.group(1)) if m else None


class MoveCli(unittest.TestCase):

    @classmethod
    def setUpClass(cls):
        rospy.init_node("move_cli_test", anonymous=True)
        rospy.wait_for_service("motion_planner/plan_motion", timeout=60.0)

    def test_1_ptp_to_joint_values_succeeds_and_reports_zero_final_error(self):
        code, out = move("ptp", "--joints", "0.3", "0.2", "0.1", "0", "0.5", "0")
        self.assertEqual(code, 0, out)
        self.assertIn("result: SUCCESSFUL (0)", out)
        self.assertRegex(out, r"final pose error: 0\.0[0-9]{2} mm")

    def test_2_relative_lin_follows_the_line_within_the_path_tolerance(self):
        code, out = move("lin", "0", "0.1", "-0.05", "--relative", "--speed", "0.2")
        self.assertEqual(code, 0, out)
        self.assertIn("result: SUCCESSFUL (0)", out)
        self.assertIn("from the line", out)
        error = printed_path_error_mm(out)
        self.assertIsNotNone(error, out)
        self.assertLess(error, PATH_ERROR_LIMIT_MM, out)

    def test_3_circ_through_an_interim_point_follows_the_arc(self):
        code, out = move("circ", "0", "-0.1", "0", "--relative", "--interim", "0.05", "-0.05", "0", "--speed", "0.2")
        self.assertEqual(code, 0, out)
        self.assertIn("from the arc", out)
        self.assertLess(printed_path_error_mm(out), PATH_ERROR_LIMIT_MM, out)

    def test_4_unreachable_goal_is_reported_as_unreachable_with_its_distance_and_exits_1(self):
        code, out = move("lin", "2.0", "0", "0")
        self.assertEqual(code, 1, out)
        self.assertEqual(len(out.splitlines()), 1, out)
        self.assertIn("plan: NO_IK_SOLUTION (-31): GoalUnreachable: goal_pose is unreachable: position [2.0, 0.0, 0.0]",
                      out)
        self.assertRegex(out, r"wrist centre is [0-9.]+ m outside its reachable set")
        self.assertNotIn("waypoint", out)
        self.assertNotIn("result:", out)  # nothing was sent to the robot

    def test_5_a_joint_goal_of_the_wrong_size_is_one_line_and_exit_status_2(self):
        code, out = move("ptp", "--joints", "0", "0", "0")
        self.assertEqual(code, 2, out)
        self.assertEqual(out.splitlines(), ["move: error: INVALID_GOAL_CONSTRAINTS (-16): InvalidMotionRequest: "
                                            "--joints (goal_joint_positions) has 3 values for 6 goal_joint_names"])

    def test_6_an_unknown_frame_is_one_line_and_exit_status_2(self):
        code, out = move("lin", "0", "0", "0.1", "--frame", "no_such_link")
        self.assertEqual(code, 2, out)
        self.assertEqual(len(out.splitlines()), 1, out)
        self.assertIn("FRAME_TRANSFORM_FAILURE (-21)", out)

    def test_7_plan_only_prints_the_answer_and_does_not_move(self):
        code, out = move("lin", "0", "0", "0.05", "--relative", "--speed", "10", "--plan-only")
        self.assertEqual(code, 0, out)
        self.assertRegex(out, r"plan: SUCCESS, [0-9]+ points, duration [0-9.]+ s, path 50\.0 mm")
        self.assertIn("warning: tcp_speed 10 m/s is above cartesian_limits.max_trans_vel", out)
        self.assertNotIn("result:", out)

    def test_8_a_program_runs_as_one_blended_sequence_after_a_ptp_to_its_start(self):
        path = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                            "config", "programs", "square.yaml")
        code, out = move("program", path, timeout=3 * MOVE_TIMEOUT)
        self.assertEqual(code, 0, out)
        self.assertIn("== PTP to the program's start [0.3, 0.2, 0.1, 0.0, 0.5, 0.0]", out)
        self.assertIn("== sequence of 4 items: LIN (blend 20 mm), LIN (blend 20 mm), LIN, CIRC", out)
        self.assertRegex(out, r"plan: SUCCESS, 4 items, [0-9]+ points, duration [0-9.]+ s, 1 stop, 2 blends")
        blends = re.findall(r"blend [12]: radius ([0-9.]+) mm, TCP at most ([0-9.]+) mm from the junction, "
                            r"slowest TCP speed ([0-9.]+) m/s", out)
        self.assertEqual(len(blends), 2, out)
        for radius, distance, speed in blends:
            self.assertLessEqual(float(distance), float(radius), out)
            self.assertGreater(float(speed), 0.0, out)       # blended: the TCP never stops in a blend
        self.assertEqual(out.count("result: SUCCESSFUL (0)"), 2, out)   # the PTP, then the sequence
        errors = [float(e) for e in re.findall(r"path error: max ([0-9.]+) mm", out)]
        self.assertEqual(len(errors), 2, out)
        self.assertLess(errors[1], PATH_ERROR_LIMIT_MM, out)

    def test_9_a_program_already_at_its_start_plans_only_without_moving(self):
        path = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))),
                            "config", "programs", "square.yaml")
        code, out = move("program", path, "--plan-only")
        self.assertEqual(code, 0, out)
        self.assertNotIn("result:", out)
        self.assertRegex(out, r"plan: SUCCESS, 4 items")

    def test_9b_a_program_that_cannot_be_planned_never_moves_the_robot_to_its_start(self):
        # a start away from the robot (test_8 left it at square.yaml's start) and an item out of reach: the
        # program is planned from its start before the PTP there, so it fails with the robot where it was
        import tempfile

        import numpy as np
        from sensor_msgs.msg import JointState

        before = np.array(rospy.wait_for_message("joint_states", JointState, timeout=10.0).position)
        with tempfile.NamedTemporaryFile("w", suffix=".yaml", delete=False) as f:
            f.write("start: [0.0, 0.3, 0.0, 0.0, 0.6, 0.0]\n"
                    "items:\n  - {type: LIN, offset: [0.0, 2.0, 0.0], speed: 0.2}\n")
        try:
            code, out = move("program", f.name)
        finally:
            os.unlink(f.name)
        after = np.array(rospy.wait_for_message("joint_states", JointState, timeout=10.0).position)
        self.assertEqual(code, 1, out)
        self.assertIn("NO_IK_SOLUTION", out)
        self.assertIn("the robot was not moved", out)
        self.assertNotIn("== PTP to the program's start", out)
        self.assertLess(float(np.max(np.abs(after - before))), 1e-3, (before, after, out))


if __name__ == "__main__":
    rostest.rosrun("industrial_motion", "move_cli", MoveCli, sys.argv)
