"""Messages <-> the snapshot renderer's dataclasses (industrial_motion.viz.snapshot).

- visualization_msgs/Marker -> LineStrip / SphereList / Shape (the subset of marker types the
  paths and the scene use: LINE_STRIP, LINE_LIST, SPHERE_LIST, POINTS, SPHERE, CUBE, CYLINDER),
  with the marker's pose applied to its points, Marker.scale as the width / diameter / size and
  Marker.colors as per-point colours where the type has them.
- A :class:`MarkerStore` that keeps the latest markers by (ns, id) like rviz's MarkerArray display
  (ADD/MODIFY replace, DELETE removes one, DELETEALL removes everything before it in the array).
- industrial_motion/Snapshot requests -> Camera; sensor_msgs/JointState -> joint vector.
"""
from __future__ import annotations

import threading

import numpy as np

from industrial_motion.errors import InvalidInput
from industrial_motion.ros import markers
from industrial_motion.model.rotations import matrix_from_quaternion
from industrial_motion.ros.markers import line_strip_marker  # noqa: F401  (public name of this module)
from industrial_motion.viz.meshes import box_mesh, cylinder_mesh, sphere_mesh
from industrial_motion.viz.snapshot import OBSTACLE_COLOR, Camera, LineStrip, Shape, SphereList

# visualization_msgs/Marker constants (values of the message definition)
ARROW, CUBE, SPHERE, CYLINDER, LINE_STRIP, LINE_LIST, CUBE_LIST, SPHERE_LIST, POINTS = 0, 1, 2, 3, 4, 5, 6, 7, 8
ADD, DELETE, DELETEALL = 0, 2, 3
SUPPORTED_TYPES = {CUBE: "CUBE", SPHERE: "SPHERE", CYLINDER: "CYLINDER", LINE_STRIP: "LINE_STRIP",
                   LINE_LIST: "LINE_LIST", SPHERE_LIST: "SPHERE_LIST", POINTS: "POINTS"}


def pose_matrix(pose):
    """(4, 4) matrix of a geometry_msgs/Pose (quaternion x, y, z, w; a zero quaternion = identity)."""
    q = np.array([pose.orientation.x, pose.orientation.y, pose.orientation.z, pose.orientation.w], dtype=float)
    m = np.eye(4)
    if np.linalg.norm(q) > 0.0:
        m[:3, :3] = matrix_from_quaternion(q)
    m[:3, 3] = (pose.position.x, pose.position.y, pose.position.z)
    return m


def _rgba(color):
    return (float(color.r), float(color.g), float(color.b), float(color.a) if color.a > 0 else 1.0)


def marker_to_primitives(marker):
    """Convert one visualization_msgs/Marker (ADD) into renderer primitives.

    Returns
    -------
    (line_strips, sphere_lists, shapes) : three lists; empty for unsupported types
    (ARROW, CUBE_LIST, TEXT, MESH_RESOURCE, TRIANGLE_LIST are not drawn).
    """
    base_M_marker = pose_matrix(marker.pose)
    pts = np.array([[p.x, p.y, p.z] for p in marker.points], dtype=float).reshape(-1, 3)
    pts = pts @ base_M_marker[:3, :3].T + base_M_marker[:3, 3]
    color = _rgba(marker.color)
    per_point = None
    if len(marker.colors) == len(pts) and len(pts):
        per_point = np.array([_rgba(c) for c in marker.colors])
    scale = np.array([marker.scale.x, marker.scale.y, marker.scale.z], dtype=float)
    t = marker.type
    if t == LINE_STRIP:
        return ([LineStrip(pts, float(scale[0]), color)] if len(pts) >= 2 else []), [], []
    if t == LINE_LIST:
        pairs = pts[: len(pts) // 2 * 2].reshape(-1, 2, 3)
        return [LineStrip(p, float(scale[0]), color) for p in pairs], [], []
    if t in (SPHERE_LIST, POINTS):
        if not len(pts):
            return [], [], []
        return [], [SphereList(pts, float(scale[0]), per_point if per_point is not None else color)], []
    if t in (CUBE, SPHERE, CYLINDER):
        if np.any(scale <= 0):
            return [], [], []
        if t == CUBE:
            mesh, stretch = box_mesh(scale), np.ones(3)
        elif t == SPHERE:
            mesh, stretch = sphere_mesh(0.5), scale
        else:
            mesh, stretch = cylinder_mesh(0.5, 1.0), scale
        pose = base_M_marker @ np.diag(np.append(stretch, 1.0))
        return [], [], [Shape(mesh, pose, color, f"{marker.ns}/{marker.id}")]
    return [], [], []


class MarkerStore:
    """The latest markers by (ns, id), updated from visualization_msgs/MarkerArray messages.

    Parameters
    ----------
    fixed_frames : frame ids accepted as the base frame ("" is always accepted); markers in other
        frames are counted in ``skipped_frames`` and not drawn (the renderer draws in one frame).
    """

    def __init__(self, fixed_frames=("base_link",)):
        self.fixed_frames = set(fixed_frames) | {""}
        self._markers = {}
        self._lock = threading.Lock()  # subscriber callbacks update, service callbacks read
        self.skipped_frames = {}

    def update(self, marker_array):
        """Apply every marker of a MarkerArray in order (rviz semantics)."""
        with self._lock:
            self._update(marker_array)

    def _update(self, marker_array):
        for m in marker_array.markers:
            if m.action == DELETEALL:
                self._markers.clear()
            elif m.action == DELETE:
                self._markers.pop((m.ns, m.id), None)
            elif m.header.frame_id.lstrip("/") not in self.fixed_frames:
                self.skipped_frames[m.header.frame_id] = self.skipped_frames.get(m.header.frame_id, 0) + 1
            else:
                self._markers[(m.ns, m.id)] = marker_to_primitives(m)

    def primitives(self):
        """(line_strips, sphere_lists, shapes) of every stored marker."""
        lines, spheres, shapes = [], [], []
        with self._lock:
            markers = dict(self._markers)
        for key in sorted(markers):
            a, b, c = markers[key]
            lines += a
            spheres += b
            shapes += c
        return lines, spheres, shapes

    def __len__(self):
        return len(self._markers)


def camera_from_request(req, default):
    """Camera of an industrial_motion/Snapshot request; zero fields take ``default`` (Camera) values.

    Raises
    ------
    InvalidInput
        The camera fields are inconsistent (up parallel to the view, size out of range, ...).
    """
    eye = np.array([req.eye.x, req.eye.y, req.eye.z], dtype=float)
    target = np.array([req.target.x, req.target.y, req.target.z], dtype=float)
    up = np.array([req.up.x, req.up.y, req.up.z], dtype=float)
    if np.allclose(eye, target):
        eye, target = np.asarray(default.eye, dtype=float), np.asarray(default.target, dtype=float)
    if not np.any(up):
        up = np.asarray(default.up, dtype=float)
    return Camera(eye=tuple(eye), target=tuple(target), up=tuple(up),
                  fov_y=req.fov_y if req.fov_y > 0 else default.fov_y,
                  width=int(req.width) if req.width else default.width,
                  height=int(req.height) if req.height else default.height,
                  near=default.near, far=default.far)


def joint_positions(joint_state, joint_names):
    """(n,) rad: the positions of ``joint_names`` taken by name from a sensor_msgs/JointState.

    Raises
    ------
    InvalidInput
        A joint is missing, or names and positions have different lengths.
    """
    if len(joint_state.name) != len(joint_state.position):
        raise InvalidInput(f"joint_state has {len(joint_state.name)} names but {len(joint_state.position)} positions")
    index = {n: i for i, n in enumerate(joint_state.name)}
    missing = [n for n in joint_names if n not in index]
    if missing:
        raise InvalidInput(f"joint_state lacks joints {missing} (has {list(joint_state.name)})")
    return np.array([joint_state.position[index[n]] for n in joint_names], dtype=float)


def obstacle_markers(obstacles, frame_id, colors=None, ns="scene"):
    """:func:`industrial_motion.ros.markers.obstacle_markers` with the renderer's OBSTACLE_COLOR as the
    default colour, so rviz shows the scene as the snapshots render it.

    colors : mapping obstacle name -> RGBA, default OBSTACLE_COLOR.
    """
    return markers.obstacle_markers(obstacles, frame_id, OBSTACLE_COLOR, colors, ns)
