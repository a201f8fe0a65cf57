"""ROS glue of the snapshot node: a ``~snapshot`` service that renders the robot offscreen.

Subscriptions
    ``joint_states`` (sensor_msgs/JointState): the configuration drawn when a request has no
    robot_state; also traced: the TCP position of every joint state (FK, decimated to
    ``~trace_spacing`` m) forms the executed-path line (green) until ``~clear_trace`` is called.
    ``~marker_topics`` (visualization_msgs/MarkerArray, default ``[motion_planner/markers]``):
    the planned path and any other markers, kept by (ns, id) like rviz.
Publications
    ``scene/markers`` (MarkerArray, latched): the obstacles of the scene, for rviz.
    ``executed_path/markers`` (MarkerArray): the traced TCP path (green line strip), for rviz.
Services
    ``~snapshot`` (industrial_motion/Snapshot): camera + size (+ optional robot_state) -> PNG path.
    ``~clear_trace`` (std_srvs/Empty): forget the executed path.
Parameters
    ``~robot`` (str, "irb120") or ``~urdf_path`` + ``~config_path``; ``~scene`` (scene.yaml path,
    default the package's config/scene.yaml when it exists, "" or "none" for none); ``~output_dir``;
    ``~width``, ``~height`` (px), ``~eye``, ``~target`` (m), ``~fov_y_deg``; ``~supersampling``;
    ``~grid`` (bool); ``~trace_executed`` (bool); ``~trace_spacing`` (m).

Rendering runs on one worker thread that owns the OSMesa context; service callbacks wait on it.
"""
from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import rospy
from sensor_msgs.msg import JointState
from std_srvs.srv import Empty, EmptyResponse
from visualization_msgs.msg import Marker, MarkerArray

from industrial_motion.errors import MotionError
from industrial_motion.model.kinematics import fk, link_poses
from industrial_motion.model.robot import PACKAGE_ROOT, load_robot, robot_paths
from industrial_motion.planning.collision import load_scene_yaml
from industrial_motion.ros.snapshot_conversions import (MarkerStore, camera_from_request, joint_positions,
                                                        line_strip_marker, obstacle_markers)
from industrial_motion.srv import Snapshot, SnapshotResponse
from industrial_motion.viz.gl_renderer import OffscreenRenderer, write_png
from industrial_motion.viz.snapshot import (EXECUTED_PATH_COLOR, Camera, GroundGrid, LineStrip, RenderScene,
                                            RenderStyle, RobotVisual, load_scene_shapes)

DEFAULT_SCENE = os.path.join(PACKAGE_ROOT, "config", "scene.yaml")
DEFAULT_TRACE_SPACING = 0.001   # m, executed-path points closer than this to the previous one are dropped
MAX_TRACE_POINTS = 100_000      # executed-path points kept (oldest dropped first)
EXECUTED_PATH_WIDTH = 0.005     # m, tube diameter of the executed path
RENDER_TIMEOUT = 120.0          # s, a snapshot request fails after this
EXECUTED_PUBLISH_PERIOD = 0.5   # s, executed_path/markers is re-published at this period when it grew


class TcpTrace:
    """TCP positions of the executed motion, decimated by distance (thread-safe)."""

    def __init__(self, spacing=DEFAULT_TRACE_SPACING, max_points=MAX_TRACE_POINTS):
        self.spacing = spacing
        self.max_points = max_points
        self._points = []
        self._lock = threading.Lock()

    def add(self, p):
        """Append the TCP position ``p`` (3,) m unless it is closer than ``spacing`` to the last one."""
        with self._lock:
            if not self._points or np.linalg.norm(p - self._points[-1]) >= self.spacing:
                self._points.append(np.asarray(p, dtype=float))
                if len(self._points) > self.max_points:
                    del self._points[: len(self._points) - self.max_points]

    def clear(self):
        """Forget every point."""
        with self._lock:
            self._points = []

    def points(self):
        """The kept TCP positions, (N, 3) m."""
        with self._lock:
            return np.array(self._points).reshape(-1, 3)


class SnapshotNode:
    """The snapshot node: parameters, topics and services of the module docstring."""

    def __init__(self):
        urdf_path = rospy.get_param("~urdf_path", "")
        config_path = rospy.get_param("~config_path", "")
        if not urdf_path:
            urdf_path, config_path = robot_paths(rospy.get_param("~robot", "irb120"))
        self.model = load_robot(urdf_path, config_path)
        self.visual = RobotVisual(self.model)
        scene_path = rospy.get_param("~scene", DEFAULT_SCENE if os.path.exists(DEFAULT_SCENE) else "")
        scene_path = "" if scene_path in ("", "none") else scene_path
        self.scene_shapes = load_scene_shapes(scene_path) if scene_path else []
        obstacles = load_scene_yaml(scene_path)["obstacles"] if scene_path else []
        self.output_dir = os.path.abspath(rospy.get_param("~output_dir", os.path.join(os.getcwd(), "snapshots")))
        defaults = Camera()
        self.default_camera = Camera(
            eye=tuple(rospy.get_param("~eye", list(defaults.eye))),
            target=tuple(rospy.get_param("~target", list(defaults.target))),
            fov_y=np.deg2rad(rospy.get_param("~fov_y_deg", float(np.rad2deg(defaults.fov_y)))),
            width=int(rospy.get_param("~width", defaults.width)),
            height=int(rospy.get_param("~height", defaults.height)))
        self.style = RenderStyle(supersampling=int(rospy.get_param("~supersampling", 2)))
        self.grid = GroundGrid() if rospy.get_param("~grid", True) else None
        self.markers = MarkerStore(fixed_frames=(self.model.base_link,))
        self._latest_q = None
        self._count = 0
        self._count_lock = threading.Lock()
        self.trace = TcpTrace(float(rospy.get_param("~trace_spacing", DEFAULT_TRACE_SPACING)))
        self.trace_executed = bool(rospy.get_param("~trace_executed", True))
        self._worker = ThreadPoolExecutor(max_workers=1, thread_name_prefix="osmesa")
        self._renderer = None
        # warm up: create the context now so the first request is not slower and errors show at start
        self._worker.submit(self._ensure_renderer).result()
        frame = self.model.base_link
        colors = {sh.name: sh.color for sh in self.scene_shapes}
        self._scene_pub = rospy.Publisher("scene/markers", MarkerArray, queue_size=1, latch=True)
        self._scene_pub.publish(obstacle_markers(obstacles, frame, colors))
        self._executed_pub = rospy.Publisher("executed_path/markers", MarkerArray, queue_size=1)
        self._executed_sent = 0
        rospy.Timer(rospy.Duration(EXECUTED_PUBLISH_PERIOD), self._publish_executed)
        for topic in rospy.get_param("~marker_topics", ["motion_planner/markers"]):
            rospy.Subscriber(topic, MarkerArray, self.markers.update, queue_size=10)
        rospy.Subscriber("joint_states", JointState, self._on_joint_state, queue_size=50)
        rospy.Service("~snapshot", Snapshot, self._on_snapshot)
        rospy.Service("~clear_trace", Empty, self._on_clear)
        rospy.on_shutdown(self._shutdown)
        rospy.loginfo("snapshot: ready (%s, %d scene objects, output %s)", self._renderer.renderer_name,
                      len(self.scene_shapes), self.output_dir)

    def _ensure_renderer(self):
        if self._renderer is None:
            self._renderer = OffscreenRenderer()
        return self._renderer

    def _shutdown(self):
        def close():
            if self._renderer is not None:
                self._renderer.close()
        self._worker.submit(close).result()
        self._worker.shutdown(wait=True)

    def _on_joint_state(self, msg):
        try:
            q = joint_positions(msg, self.model.joint_names)
        except MotionError:
            return  # a partial joint_states (other publisher); the full one arrives separately
        self._latest_q = q
        if self.trace_executed:
            self.trace.add(fk(self.model, q)[:3, 3])

    def _on_clear(self, _req):
        self.trace.clear()
        self._executed_sent = -1
        return EmptyResponse()

    def _publish_executed(self, _event):
        pts = self.trace.points()
        if len(pts) == self._executed_sent:
            return
        self._executed_sent = len(pts)
        msg = MarkerArray()
        if len(pts) >= 2:
            msg.markers.append(line_strip_marker(pts, self.model.base_link, "executed_path", 0,
                                                 EXECUTED_PATH_WIDTH, EXECUTED_PATH_COLOR))
        else:
            m = Marker()
            m.header.frame_id, m.ns, m.id, m.action = self.model.base_link, "executed_path", 0, Marker.DELETE
            msg.markers.append(m)
        self._executed_pub.publish(msg)

    def _on_snapshot(self, req):
        try:
            camera = camera_from_request(req, self.default_camera)
            if req.robot_state.name:
                q = joint_positions(req.robot_state, self.model.joint_names)
            elif self._latest_q is not None:
                q = self._latest_q
            else:
                return SnapshotResponse(False, "no joint_states received yet and the request has no robot_state", "")
            q = self.model.check_configuration(q, "robot_state")
            poses = link_poses(self.model, q)
            shapes = self.visual.shapes(dict(zip(self.model.link_names, poses)))
            lines, spheres, marker_shapes = self.markers.primitives()
            executed = self.trace.points()
            if len(executed) >= 2:
                lines = lines + [LineStrip(executed, EXECUTED_PATH_WIDTH, EXECUTED_PATH_COLOR)]
            scene = RenderScene(shapes=shapes + self.scene_shapes + marker_shapes, line_strips=lines,
                                sphere_lists=spheres, grid=self.grid)
            path = req.path or self._next_path()
            path = os.path.abspath(path)
            future = self._worker.submit(lambda: write_png(self._ensure_renderer().render(scene, camera, self.style),
                                                           path))
            future.result(timeout=RENDER_TIMEOUT)
        except MotionError as exc:
            return SnapshotResponse(False, str(exc), "")
        except OSError as exc:
            return SnapshotResponse(False, f"cannot write the PNG: {exc}", "")
        message = (f"{camera.width}x{camera.height} px, {len(self.markers)} markers, "
                   f"{len(executed)} executed-path points, {len(self.scene_shapes)} scene objects")
        return SnapshotResponse(True, message, path)

    def _next_path(self):
        with self._count_lock:
            self._count += 1
            return os.path.join(self.output_dir, f"snapshot_{self._count:04d}.png")


def main():
    """Run the snapshot node until shutdown."""
    rospy.init_node("snapshot")
    SnapshotNode()
    rospy.spin()
