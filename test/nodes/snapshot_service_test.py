#!/usr/bin/env python3
"""rostest node for the snapshot node's ``~snapshot`` service (test/snapshot.test).

Oracle: FK (industrial_motion.model.kinematics) of robot.py's visual shapes and of the TCP, projected with
the independent pinhole model of test/unit/render_oracle.py.
"""
import os
import sys
import tempfile
import threading
import unittest

import numpy as np
import rospy
import rostest
from geometry_msgs.msg import Point
from PIL import Image
from sensor_msgs.msg import JointState
from std_srvs.srv import Empty
from visualization_msgs.msg import Marker, MarkerArray

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "unit"))
from render_oracle import pinhole_project, robot_points  # noqa: E402

from industrial_motion.model.kinematics import fk  # noqa: E402
from industrial_motion.model.robot import load_robot, robot_paths  # noqa: E402
from industrial_motion.srv import Snapshot, SnapshotRequest  # noqa: E402
from industrial_motion.viz.snapshot import DEFAULT_BACKGROUND  # noqa: E402

EYE, TARGET, FOV = (1.2, -1.0, 0.8), (0.25, 0.0, 0.35), np.deg2rad(40.0)
W, H = 400, 320
Q_A = np.array([0.4, 0.3, -0.2, 0.5, 0.6, 0.0])
Q_B = np.array([-0.3, -0.4, 0.5, -0.3, 1.0, 0.5])
EDGE_TOLERANCE = 1.5  # px


def project(points, width=W, height=H):
    return pinhole_project(points, EYE, TARGET, (0, 0, 1), FOV, width, height)


class SnapshotServiceTest(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        rospy.init_node("snapshot_service_test")
        cls.model = load_robot(*robot_paths("irb120"))
        cls.q = Q_A.copy()
        cls.lock = threading.Lock()
        cls.pub = rospy.Publisher("joint_states", JointState, queue_size=10)
        cls.markers = rospy.Publisher("motion_planner/markers", MarkerArray, queue_size=1, latch=True)
        cls.running = True
        cls.thread = threading.Thread(target=cls._publish, daemon=True)
        cls.thread.start()
        rospy.wait_for_service("snapshot/snapshot", timeout=60)
        cls.snapshot = rospy.ServiceProxy("snapshot/snapshot", Snapshot)
        cls.clear = rospy.ServiceProxy("snapshot/clear_trace", Empty)
        cls.tmp = tempfile.mkdtemp(prefix="viz_snapshot_test_")

    @classmethod
    def tearDownClass(cls):
        cls.running = False
        cls.thread.join(2.0)

    @classmethod
    def _publish(cls):
        rate = rospy.Rate(100)
        while cls.running and not rospy.is_shutdown():
            with cls.lock:
                q = cls.q.copy()
            cls.pub.publish(JointState(name=list(cls.model.joint_names), position=list(q)))
            rate.sleep()

    def request(self, name, robot_state=None):
        req = SnapshotRequest()
        req.eye = Point(*EYE)
        req.target = Point(*TARGET)
        req.fov_y = FOV
        req.width, req.height = W, H
        req.path = os.path.join(self.tmp, name)
        if robot_state is not None:
            req.robot_state = JointState(name=list(self.model.joint_names), position=list(robot_state))
        return req

    def test_1_robot_state_override_is_drawn_where_its_fk_projects(self):
        rospy.sleep(0.5)
        self.clear()
        resp = self.snapshot(self.request("override.png", Q_B))
        self.assertTrue(resp.success, resp.message)
        img = np.asarray(Image.open(resp.path).convert("RGB"))
        self.assertEqual(img.shape, (H, W, 3))
        mask = np.any(img != np.array(DEFAULT_BACKGROUND, dtype=np.uint8), axis=2)
        rows, cols = np.nonzero(mask)
        got = np.array([cols.min(), rows.min(), cols.max() + 1, rows.max() + 1], dtype=float)
        uv = project(robot_points(self.model, Q_B))
        expected = np.concatenate([uv.min(axis=0), uv.max(axis=0)])
        self.assertTrue(np.all(np.abs(got - expected) <= EDGE_TOLERANCE), f"silhouette {got} vs FK {expected}")

    def test_2_planned_markers_and_executed_trace_are_drawn(self):
        # planned path: a red 1 cm line strip in front of the robot
        line = np.stack([np.full(30, 0.45), np.linspace(-0.25, 0.25, 30), np.full(30, 0.15)], axis=1)
        m = Marker(type=Marker.LINE_STRIP, action=Marker.ADD, ns="planned", id=0)
        m.header.frame_id = "base_link"
        m.pose.orientation.w = 1.0
        m.scale.x = 0.012
        m.color.r, m.color.a = 1.0, 1.0
        m.points = [Point(*p) for p in line]
        self.markers.publish(MarkerArray(markers=[m]))
        # executed motion: joint 1 sweeps, the node traces the TCP from joint_states
        self.clear()
        path = np.linspace(Q_A, Q_A + [0.8, 0, 0, 0, 0, 0], 100)
        for q in path:
            with self.lock:
                self.cls_q(q)
            rospy.sleep(0.01)
        rospy.sleep(0.5)
        resp = self.snapshot(self.request("markers.png"))
        self.assertTrue(resp.success, resp.message)
        img = np.asarray(Image.open(resp.path).convert("RGB")).astype(int)
        red = (img[..., 0] > img[..., 1] + 80) & (img[..., 0] > img[..., 2] + 80)
        green = (img[..., 1] > img[..., 0] + 60) & (img[..., 1] > img[..., 2] + 40)
        uv = project(line[2:-2]).astype(int)
        self.assertGreater(red[uv[:, 1], uv[:, 0]].mean(), 0.9, "planned path not drawn at its projection")
        tcp = np.array([fk(self.model, q)[:3, 3] for q in path[5:-5]])
        uv = project(tcp).astype(int)
        # the trace may be hidden behind the robot at a few points; most of it is visible
        self.assertGreater(green[uv[:, 1], uv[:, 0]].mean(), 0.7, "executed trace not drawn at the TCP's projection")
        self.assertIn("executed-path points", resp.message)

    def cls_q(self, q):
        type(self).q = np.asarray(q, dtype=float)

    def test_3_request_with_missing_joints_fails_naming_them(self):
        req = self.request("bad.png")
        req.robot_state = JointState(name=["joint_1"], position=[0.0])
        resp = self.snapshot(req)
        self.assertFalse(resp.success)
        self.assertIn("joint_2", resp.message)
        self.assertFalse(os.path.exists(req.path))


if __name__ == "__main__":
    rostest.rosrun("industrial_motion", "snapshot_service", SnapshotServiceTest)
