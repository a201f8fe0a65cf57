#!/usr/bin/env python3
"""A blended LIN-LIN-CIRC sequence through motion_planner/plan_sequence, executed on sim_hardware.

Checks on the recorded *actual* joint_states: the TCP passes each blended corner inside its sphere without
stopping, follows the programmed line / arc away from the corners, and ends at the goal; errors come back as
MoveIt codes with messages naming the items.
"""
import sys
import unittest

import numpy as np
import rospy
import rostest

from actionlib_msgs.msg import GoalStatus
from industrial_motion.errors import MoveItErrorCode
from industrial_motion.model.kinematics import fk, fk_batch
from industrial_motion.msg import MotionSequenceItem
from industrial_motion.planning.cartesian import LineSegment, circle_through
from industrial_motion.ros.conversions import pose_from_matrix
from industrial_motion.srv import PlanMotionRequest, PlanSequence, PlanSequenceRequest

from stack_fixture import StackFixture

#: m, executed TCP vs the programmed path away from the blends (sim drives: as motion_execution's LIN / CIRC).
TCP_PATH_TOLERANCE = 0.5e-3
#: m, executed TCP beyond a blend sphere allowed for the sim drives' tracking error.
SPHERE_TOLERANCE = 0.5e-3
FINAL_POSITION_TOLERANCE = 0.1e-3
FINAL_JOINT_TOLERANCE = 1e-3
START = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.0])
RADIUS = 0.02
SPEED = 0.2
RESULT_TIMEOUT = 20.0

fixture = None


def item(motion_type, base_M_goal, radius, aux=None):
    msg = MotionSequenceItem(motion_type=motion_type, tcp_speed=SPEED, blend_radius=radius)
    msg.goal_pose.header.frame_id = fixture.model.base_link
    msg.goal_pose.pose = pose_from_matrix(base_M_goal)
    if aux is not None:
        msg.circ_aux_mode = MotionSequenceItem.AUX_INTERIM
        msg.circ_aux_point.x, msg.circ_aux_point.y, msg.circ_aux_point.z = aux
    return msg


def offset(start, d):
    pose = start.copy()
    pose[:3, 3] += d
    return pose


class SequenceExecution(unittest.TestCase):

    def service(self):
        rospy.wait_for_service("motion_planner/plan_sequence", timeout=60.0)
        return rospy.ServiceProxy("motion_planner/plan_sequence", PlanSequence)

    def go_to_start(self):
        if np.max(np.abs(fixture.q() - START)) < FINAL_JOINT_TOLERANCE:
            return
        n_before = len(fixture.results)
        res = fixture.wait_planner()(PlanMotionRequest(motion_type=PlanMotionRequest.PTP,
                                                       goal_joint_positions=list(START), execute=True))
        self.assertEqual(res.error_code, MoveItErrorCode.SUCCESS, res.error_message)
        self.assertIsNotNone(fixture.results.wait_new(n_before, RESULT_TIMEOUT + res.trajectory_duration))
        self.assertTrue(fixture.wait_at_rest())

    def test_blended_sequence_is_executed_inside_its_spheres(self):
        self.go_to_start()
        start = fk(fixture.model, fixture.q())
        p0 = start[:3, 3]
        # A horizontal square-ish loop (the wrist stays far from its singularity).
        corners = [p0 + [0, 0.15, 0], p0 + [-0.12, 0.15, 0]]
        interim, goal = p0 + [-0.17, 0.06, 0], p0 + [-0.12, 0.0, 0]
        req = PlanSequenceRequest(execute=True, items=[
            item(MotionSequenceItem.LIN, offset(start, [0, 0.15, 0]), RADIUS),
            item(MotionSequenceItem.LIN, offset(start, [-0.12, 0.15, 0]), RADIUS),
            item(MotionSequenceItem.CIRC, offset(start, [-0.12, 0.0, 0]), 0.0, aux=interim)])
        n_before = len(fixture.results)
        t0 = rospy.get_time()
        res = self.service()(req)
        self.assertEqual(res.error_code, MoveItErrorCode.SUCCESS, res.error_message)
        self.assertEqual(res.stops, 0)
        self.assertEqual(len(res.blend_max_distance), 2)
        self.assertTrue(all(d <= r * (1 + 1e-6) for d, r in zip(res.blend_max_distance, res.blend_radius)))
        self.assertLessEqual(res.max_path_deviation, 1e-5)
        result = fixture.results.wait_new(n_before, RESULT_TIMEOUT + res.trajectory_duration)
        self.assertIsNotNone(result, "no action result")
        _, status, code, text = result
        self.assertEqual((status, code), (GoalStatus.SUCCEEDED, 0), text)
        self.assertTrue(fixture.wait_at_rest())
        _, q, qd = fixture.joints.since(t0)
        tcp = fk_batch(fixture.model, q)[:, :3, 3]
        near = [np.linalg.norm(tcp - c, axis=1) for c in corners]
        in_blend = (near[0] < RADIUS) | (near[1] < RADIUS)
        # Inside the spheres the robot keeps moving; the right-angle corner is cut (never within 5 mm of it).
        joint_speed = np.linalg.norm(qd, axis=1)
        self.assertGreater(np.min(near[0]), 0.005)
        for d in near:
            self.assertGreater(np.min(joint_speed[d < RADIUS]), 0.05)  # rad/s: no stop at the corner
        # Outside: on the programmed lines and arc.
        paths = [LineSegment(p0, corners[0], 0.15), LineSegment(corners[0], corners[1], 0.12),
                 circle_through(corners[1], interim, goal)]
        distance = np.min([path.distance(tcp[~in_blend]) for path in paths], axis=0)
        rospy.loginfo("sequence: path error outside the blends max %.4f mm over %d states; blends %s mm",
                      distance.max() * 1e3, len(distance), [round(d * 1e3, 3) for d in res.blend_max_distance])
        self.assertLess(distance.max(), TCP_PATH_TOLERANCE)
        self.assertLess(np.linalg.norm(tcp[-1] - goal), FINAL_POSITION_TOLERANCE)

    def test_errors_are_codes_naming_the_items(self):
        start = fk(fixture.model, START)
        plan = self.service()
        start_state = PlanSequenceRequest().start_state
        start_state.name, start_state.position = list(fixture.model.joint_names), list(START)
        overlap = PlanSequenceRequest(start_state=start_state, items=[
            item(MotionSequenceItem.LIN, offset(start, [0, 0.1, 0]), 0.06),
            item(MotionSequenceItem.LIN, offset(start, [0, 0.1, -0.1]), 0.06),
            item(MotionSequenceItem.LIN, offset(start, [0, 0.0, -0.1]), 0.0)])
        res = plan(overlap)
        self.assertEqual(res.error_code, MoveItErrorCode.INVALID_MOTION_PLAN, res.error_message)
        self.assertIn("items[0] (LIN) and items[1] (LIN)", res.error_message)
        self.assertIn("OverlappingBlendRadii", res.error_message)
        bad_joint = PlanSequenceRequest(start_state=start_state, items=[
            item(MotionSequenceItem.LIN, offset(start, [0, 0.1, 0]), 0.0),
            MotionSequenceItem(motion_type=MotionSequenceItem.PTP, goal_joint_names=["joint_1", "bogus"],
                               goal_joint_positions=[0.1, 0.2])])
        res = plan(bad_joint)
        self.assertEqual(res.error_code, MoveItErrorCode.INVALID_GOAL_CONSTRAINTS, res.error_message)
        self.assertIn("items[1]", res.error_message)
        self.assertIn("bogus", res.error_message)
        res = plan(PlanSequenceRequest(start_state=start_state, items=[
            item(MotionSequenceItem.LIN, offset(start, [0, 0.1, 0]), 0.02)]))
        self.assertEqual(res.error_code, MoveItErrorCode.INVALID_MOTION_PLAN)
        self.assertIn("LastBlendRadiusNotZero: items[0] (LIN)", res.error_message)


if __name__ == "__main__":
    fixture = StackFixture("sequence_execution_test")
    rostest.rosrun("industrial_motion", "sequence_execution_test", SequenceExecution, sys.argv)
