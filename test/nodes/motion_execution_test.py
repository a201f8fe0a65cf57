#!/usr/bin/env python3
"""LIN, CIRC and PTP planned by motion_planner and executed by trajectory_server on sim_hardware.

Checks the final pose and the executed TCP path: forward kinematics of the recorded *actual*
joint_states against the ideal line / arc (PTP: the planned TCP path), within TCP_PATH_TOLERANCE.
"""
import sys
import unittest

import numpy as np
import rospy
import rostest

from actionlib_msgs.msg import GoalStatus
from industrial_motion.planning.cartesian import LineSegment, circle_through
from industrial_motion.errors import MoveItErrorCode
from industrial_motion.model.kinematics import fk
from industrial_motion.planning.joint_path import PathInCollision
from industrial_motion.ros.conversions import pose_from_matrix
from industrial_motion.srv import ApplyScene, ApplySceneRequest, PlanMotionRequest
from visualization_msgs.msg import Marker, MarkerArray
from industrial_motion.planning.tcp_deviation import polyline_distance, tcp_deviation

from stack_fixture import StackFixture

#: m, executed TCP path vs the ideal line / arc (sim drives: 40 Hz loop with feed-forward).
TCP_PATH_TOLERANCE = 0.5e-3
#: m, PTP: executed TCP path vs the planned TCP path (FK of the 2 ms trajectory samples).
PTP_PATH_TOLERANCE = 1.0e-3
#: m and rad, final TCP pose vs the goal.
FINAL_POSITION_TOLERANCE = 0.1e-3
FINAL_ORIENTATION_TOLERANCE = 1e-3
#: rad, final joints vs a PTP joint goal (trajectory_server goal_tolerance is 0.01).
FINAL_JOINT_TOLERANCE = 1e-3
START = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.0])
RESULT_TIMEOUT = 20.0

fixture = None


class MotionExecution(unittest.TestCase):

    def plan_and_execute(self, req):
        plan = fixture.wait_planner()
        n_before = len(fixture.results)
        t0 = rospy.get_time()
        res = plan(req)
        self.assertEqual(res.error_code, MoveItErrorCode.SUCCESS, res.error_message)
        result = fixture.results.wait_new(n_before, RESULT_TIMEOUT + res.trajectory_duration)
        self.assertIsNotNone(result, "no action result")
        _, status, code, text = result
        self.assertEqual((status, code), (GoalStatus.SUCCEEDED, 0), text)
        self.assertTrue(fixture.wait_at_rest())
        _, q, _ = fixture.joints.since(t0)
        return res, q

    def go_to_start(self):
        if np.max(np.abs(fixture.q() - START)) < FINAL_JOINT_TOLERANCE:
            return
        req = PlanMotionRequest(motion_type=PlanMotionRequest.PTP, goal_joint_positions=list(START), execute=True)
        self.plan_and_execute(req)
        np.testing.assert_allclose(fixture.q(), START, atol=FINAL_JOINT_TOLERANCE)

    def test_lin_ends_at_the_goal_pose_and_follows_the_line(self):
        self.go_to_start()
        start = fk(fixture.model, fixture.q())
        goal = start.copy()
        goal[:3, 3] += [0.0, 0.15, -0.1]
        res, q = self.plan_and_execute(fixture.lin_request(goal, 0.3))
        line = LineSegment(start[:3, 3], goal[:3, 3], float(np.linalg.norm(goal[:3, 3] - start[:3, 3])))
        dev = tcp_deviation(fixture.model, q, line.distance, goal)
        rospy.loginfo("LIN: path error max %.4f mm mean %.4f mm over %d states; final %.4f mm %.5f rad",
                      dev.max * 1e3, dev.mean * 1e3, dev.samples, dev.final_position_error * 1e3,
                      dev.final_orientation_error)
        self.assertGreater(dev.samples, 200)
        self.assertLess(dev.max, TCP_PATH_TOLERANCE)
        self.assertLess(dev.final_position_error, FINAL_POSITION_TOLERANCE)
        self.assertLess(dev.final_orientation_error, FINAL_ORIENTATION_TOLERANCE)
        # The response carries the timed trajectory from the start state and the Cartesian path on the line.
        self.assertEqual(res.trajectory.points[0].time_from_start.to_sec(), 0.0)
        path = np.array([[p.position.x, p.position.y, p.position.z] for p in res.cartesian_path.poses])
        self.assertLess(np.max(line.distance(path)), 1e-6)

    def test_circ_ends_at_the_goal_pose_and_follows_the_arc(self):
        self.go_to_start()
        start = fk(fixture.model, fixture.q())
        goal = start.copy()
        goal[:3, 3] += [0.0, -0.15, 0.1]
        interim = start[:3, 3] + [0.0, -0.05, 0.1]
        req = PlanMotionRequest(motion_type=PlanMotionRequest.CIRC, circ_aux_mode=PlanMotionRequest.AUX_INTERIM,
                                tcp_speed=0.3, execute=True)
        req.goal_pose = fixture.lin_request(goal, 0.3).goal_pose
        req.circ_aux_point.x, req.circ_aux_point.y, req.circ_aux_point.z = interim
        _, q = self.plan_and_execute(req)
        arc = circle_through(start[:3, 3], interim, goal[:3, 3])
        dev = tcp_deviation(fixture.model, q, arc.distance, goal)
        rospy.loginfo("CIRC: path error max %.4f mm mean %.4f mm over %d states; final %.4f mm",
                      dev.max * 1e3, dev.mean * 1e3, dev.samples, dev.final_position_error * 1e3)
        self.assertGreater(dev.samples, 200)
        self.assertLess(dev.max, TCP_PATH_TOLERANCE)
        self.assertLess(dev.final_position_error, FINAL_POSITION_TOLERANCE)
        self.assertLess(dev.final_orientation_error, FINAL_ORIENTATION_TOLERANCE)

    def test_ptp_reaches_the_joint_goal_along_the_planned_path(self):
        self.go_to_start()
        goal_q = np.array([0.5, 0.3, -0.2, 0.3, 0.8, 0.2])
        req = PlanMotionRequest(motion_type=PlanMotionRequest.PTP, goal_joint_positions=list(goal_q), execute=True)
        res, q = self.plan_and_execute(req)
        np.testing.assert_allclose(fixture.q(), goal_q, atol=FINAL_JOINT_TOLERANCE)
        vertices = np.array([[p.position.x, p.position.y, p.position.z] for p in res.cartesian_path.poses])
        dev = tcp_deviation(fixture.model, q, lambda pts: polyline_distance(pts, vertices), fk(fixture.model, goal_q))
        rospy.loginfo("PTP: path error max %.4f mm over %d states", dev.max * 1e3, dev.samples)
        self.assertLess(dev.max, PTP_PATH_TOLERANCE)
        self.assertLess(dev.final_position_error, FINAL_POSITION_TOLERANCE)

    def test_plan_errors_carry_moveit_codes(self):
        plan = fixture.wait_planner()
        far = np.eye(4)
        far[:3, 3] = [2.0, 0.0, 0.5]
        res = plan(fixture.lin_request(far, 0.3, execute=False))
        self.assertEqual(res.error_code, MoveItErrorCode.NO_IK_SOLUTION, res.error_message)
        req = fixture.lin_request(fixture.tcp(), 0.3, execute=False)
        req.goal_pose.header.frame_id = "no_such_frame"
        res = plan(req)
        self.assertEqual(res.error_code, MoveItErrorCode.FRAME_TRANSFORM_FAILURE)
        self.assertIn("no_such_frame", res.error_message)
        req = PlanMotionRequest(motion_type=PlanMotionRequest.PTP, goal_joint_names=["joint_1", "bogus"],
                                goal_joint_positions=[0.1, 0.2])
        res = plan(req)
        self.assertEqual(res.error_code, MoveItErrorCode.INVALID_GOAL_CONSTRAINTS)
        self.assertIn("bogus", res.error_message)

    def test_apply_scene_obstacle_blocks_a_lin_until_removed_and_markers_show_it(self):
        self.go_to_start()
        plan = fixture.wait_planner()
        rospy.wait_for_service("motion_planner/apply_scene", timeout=30.0)
        apply_scene = rospy.ServiceProxy("motion_planner/apply_scene", ApplyScene)
        start = fk(fixture.model, fixture.q())
        goal = start.copy()
        goal[:3, 3] += [0.0, 0.2, 0.0]
        middle = np.eye(4)
        middle[:3, 3] = 0.5 * (start[:3, 3] + goal[:3, 3])
        add = ApplySceneRequest(operation=ApplySceneRequest.ADD, name="probe_box", shape="box",
                                size=[0.05, 0.05, 0.05], pose=pose_from_matrix(middle))
        res = apply_scene(add)
        self.addCleanup(apply_scene, ApplySceneRequest(operation=ApplySceneRequest.REMOVE, name="probe_box"))
        self.assertTrue(res.success, res.message)
        self.assertIn("probe_box", res.obstacles)
        blocked = plan(fixture.lin_request(goal, 0.3, execute=False))
        self.assertEqual(blocked.error_code, PathInCollision.code, blocked.error_message)
        self.assertIn("probe_box", blocked.error_message)
        markers = rospy.wait_for_message("motion_planner/markers", MarkerArray, timeout=5.0)
        boxes = [m for m in markers.markers if m.ns == "scene/probe_box"]
        self.assertEqual(len(boxes), 1)
        self.assertEqual(boxes[0].type, Marker.CUBE)
        self.assertAlmostEqual(boxes[0].pose.position.y, middle[1, 3], places=9)
        bad = apply_scene(ApplySceneRequest(operation=ApplySceneRequest.ADD, name="bad", shape="cone", size=[1.0],
                                            pose=pose_from_matrix(middle)))
        self.assertFalse(bad.success)
        self.assertIn("cone", bad.message)
        res = apply_scene(ApplySceneRequest(operation=ApplySceneRequest.REMOVE, name="probe_box"))
        self.assertTrue(res.success, res.message)
        self.assertNotIn("probe_box", res.obstacles)
        free = plan(fixture.lin_request(goal, 0.3, execute=False))
        self.assertEqual(free.error_code, MoveItErrorCode.SUCCESS, free.error_message)
        markers = rospy.wait_for_message("motion_planner/markers", MarkerArray, timeout=5.0)
        path = [m for m in markers.markers if m.ns == "tcp_path"]
        self.assertEqual(len(path), 1)
        self.assertEqual(len(path[0].points), len(free.cartesian_path.poses))
        self.assertFalse([m for m in markers.markers if m.ns == "scene/probe_box"])


if __name__ == "__main__":
    fixture = StackFixture("motion_execution_test")
    rostest.rosrun("industrial_motion", "motion_execution", MotionExecution, sys.argv)
