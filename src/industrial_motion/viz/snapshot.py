"""Offscreen snapshots of the robot, its planned path and the scene, rendered through OSMesa.

What rviz would show, without an X server: the robot's visual geometry from the URDF (boxes,
cylinders, spheres, STL and COLLADA meshes) posed by forward kinematics, path markers (line strips drawn as
tubes of their marker width, sphere lists), scene objects, a ground plane with a grid and the
robot's shadow, under a key light, a fill light and hemispheric ambient light. The image is
rendered with 4x MSAA at ``supersampling`` times the requested size and box-filtered down, so
edges are anti-aliased while flat regions (the background) keep their exact colour.

Building blocks: :class:`RobotVisual` (URDF visuals, posed from link poses), :func:`robot_scene`
(robot at ``q`` + scene + markers), :func:`robot_ghosts` (translucent trail of a motion, like
the paper's Fig. 4 and 5), :func:`axes_shapes` (a TF-like triad), :func:`load_scene_shapes`
(config/scene.yaml), :func:`fit_camera` (frame a set of points), :class:`OffscreenRenderer`
(``render(scene, camera, style) -> (H, W, 3) uint8``) and :func:`write_png`.

Example::

    visual = RobotVisual(model.urdf_xml, model.base_link)
    shapes = robot_shapes(model, q_end, visual) + robot_ghosts(model, Q[::50], q_end, visual)
    scene = RenderScene(shapes=shapes + load_scene_shapes("config/scene.yaml"),
                        line_strips=[LineStrip(tcp_path, 0.006)])
    with OffscreenRenderer() as renderer:
        write_png(renderer.render(scene, fit_camera(tcp_path)), "lin.png")

OpenGL runs through Mesa's OSMesa (``PYOPENGL_PLATFORM=osmesa``, Debian's libosmesa6, llvmpipe):
this module sets that platform before importing PyOpenGL, so import it before anything else that
imports ``OpenGL``.

Conventions
-----------
- Everything is in the base frame (``base_link``), SI units (m, rad); poses are (4, 4)
  homogeneous matrices ``base_M_object``.
- Colours are RGBA floats in [0, 1]; the background is an 8-bit RGB triple written exactly.
- Image coordinates: column ``u`` to the right, row ``v`` down, pixel ``(v, u)`` covers
  ``[u, u+1) x [v, v+1)``; :meth:`Camera.project` returns continuous ``(u, v)`` in that frame.
"""
from __future__ import annotations

import os
import sys
import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

_PLATFORM = "osmesa"
if "OpenGL" in sys.modules and os.environ.get("PYOPENGL_PLATFORM") != _PLATFORM:
    raise ImportError(
        "industrial_motion.viz.snapshot needs PYOPENGL_PLATFORM=osmesa, but OpenGL was already "
        f"imported with PYOPENGL_PLATFORM={os.environ.get('PYOPENGL_PLATFORM')!r}; import this "
        "module first or set the variable in the environment")
os.environ["PYOPENGL_PLATFORM"] = _PLATFORM

import ctypes  # noqa: E402

import numpy as np  # noqa: E402
from OpenGL import GL, osmesa  # noqa: E402

from industrial_motion.errors import InvalidInput, RobotModelError  # noqa: E402
from industrial_motion.model.robot import resolve_mesh_path  # noqa: E402
from industrial_motion.model.rotations import rpy_matrix  # noqa: E402
from industrial_motion.viz.meshes import (TriangleMesh, box_mesh, cylinder_mesh, load_dae, load_stl,  # noqa: E402
                                          sphere_mesh, tube_triangles)

# --- named constants -------------------------------------------------------------------------
ABB_GREY = (0.78, 0.78, 0.76, 1.0)           # RGBA, visuals without a material colour
PLANNED_PATH_COLOR = (0.10, 0.45, 0.95, 1.0)  # RGBA, blue like rviz' planned path
EXECUTED_PATH_COLOR = (0.10, 0.75, 0.30, 1.0)  # RGBA, green
OBSTACLE_COLOR = (0.55, 0.60, 0.68, 1.0)     # RGBA, neutral steel blue-grey
DEFAULT_BACKGROUND = (236, 239, 243)          # 8-bit RGB, light studio grey
MARKER_SPHERE_STACKS = 12                     # latitude bands of a marker sphere (many per image)
SHADOW_MAP_SIZE = 2048                        # texels per side of the shadow depth map
MSAA_SAMPLES = 4                              # multisample count of the colour buffer
MAX_IMAGE_SIDE = 8192                         # px, largest requested image side accepted
OPAQUE_ALPHA = 0.999                          # colours with a smaller alpha are drawn translucent
GHOST_POSE_TOLERANCE = 1e-4                   # m / rad (pose matrix entries): an unmoved ghost link is dropped
FLOOR_CLEARANCE = 0.002                       # m, automatic floor height below the lowest shape


@dataclass(frozen=True)
class Shape:
    """A mesh placed in the base frame with a colour.

    Attributes
    ----------
    mesh : TriangleMesh
    pose : (4, 4) ``base_M_shape``
    color : (4,) RGBA in [0, 1]
    name : str, for messages (link or object name)
    """

    mesh: TriangleMesh
    pose: np.ndarray
    color: tuple = ABB_GREY
    name: str = ""


@dataclass(frozen=True)
class LineStrip:
    """A polyline marker (visualization_msgs/Marker LINE_STRIP), drawn as a shaded tube.

    Attributes
    ----------
    points : (N, 3) m, base frame
    width : float, m, the tube diameter (Marker.scale.x)
    color : (4,) RGBA
    """

    points: np.ndarray
    width: float = 0.006
    color: tuple = PLANNED_PATH_COLOR


@dataclass(frozen=True)
class SphereList:
    """Spheres at points (visualization_msgs/Marker SPHERE_LIST).

    Attributes
    ----------
    points : (N, 3) m, base frame
    diameter : float, m (Marker.scale.x)
    color : (4,) RGBA, or (N, 4) one per point (Marker.colors)
    """

    points: np.ndarray
    diameter: float = 0.015
    color: tuple | np.ndarray = PLANNED_PATH_COLOR


@dataclass(frozen=True)
class GroundGrid:
    """The floor: a square plane with grid lines, in the plane z = ``height``.

    Attributes
    ----------
    size : float, m, edge length of the square centred on ``center``
    spacing : float, m, between minor lines; every ``major_every``-th line is darker
    center : (2,) m, x, y of the centre
    height : float, m, or None: FLOOR_CLEARANCE below the lowest shape of the scene, at most 0
        (so a table top at z = 0 does not z-fight with the floor)
    plane_color, line_color, major_line_color : (4,) RGBA
    """

    size: float = 3.0
    spacing: float = 0.1
    major_every: int = 5
    center: tuple = (0.0, 0.0)
    height: float | None = None
    plane_color: tuple = (0.93, 0.935, 0.94, 1.0)
    line_color: tuple = (0.80, 0.81, 0.83, 1.0)
    major_line_color: tuple = (0.66, 0.67, 0.70, 1.0)


@dataclass(frozen=True)
class Camera:
    """A pinhole camera: look-at pose, vertical field of view and image size.

    Attributes
    ----------
    eye, target : (3,) m, camera position and the point it looks at, base frame
    up : (3,) the direction that appears upward in the image (not parallel to ``target - eye``)
    fov_y : float, rad, vertical field of view
    width, height : int, px
    near, far : float, m, clipping distances
    """

    eye: tuple = (1.30, -1.05, 0.85)
    target: tuple = (0.25, 0.0, 0.30)
    up: tuple = (0.0, 0.0, 1.0)
    fov_y: float = np.deg2rad(40.0)
    width: int = 960
    height: int = 720
    near: float = 0.02
    far: float = 30.0

    def __post_init__(self):
        eye = np.asarray(self.eye, dtype=float)
        target = np.asarray(self.target, dtype=float)
        up = np.asarray(self.up, dtype=float)
        for name, v in (("eye", eye), ("target", target), ("up", up)):
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise InvalidInput(f"camera {name} must be 3 finite numbers, got {v!r}")
        forward = target - eye
        if np.linalg.norm(forward) < 1e-9:
            raise InvalidInput(f"camera eye {eye} and target {target} coincide")
        if np.linalg.norm(np.cross(forward, up)) < 1e-9 * np.linalg.norm(forward) * max(np.linalg.norm(up), 1e-300):
            raise InvalidInput(f"camera up {up} is parallel to the viewing direction {forward}")
        if not 0.0 < self.fov_y < np.pi:
            raise InvalidInput(f"camera fov_y={self.fov_y} rad, must be in (0, pi)")
        for name in ("width", "height"):
            v = getattr(self, name)
            if int(v) != v or not 1 <= v <= MAX_IMAGE_SIDE:
                raise InvalidInput(f"camera {name}={v} px, must be an integer in [1, {MAX_IMAGE_SIDE}]")
        if not 0.0 < self.near < self.far:
            raise InvalidInput(f"camera near={self.near} m, far={self.far} m: need 0 < near < far")

    def view_matrix(self):
        """Return (4, 4) ``camera_M_base`` in the OpenGL convention (camera looks down its -z)."""
        return _look_at(np.asarray(self.eye, dtype=float), np.asarray(self.target, dtype=float),
                        np.asarray(self.up, dtype=float))

    def projection_matrix(self):
        """Return the (4, 4) OpenGL perspective projection (gluPerspective) of this camera."""
        t = 1.0 / np.tan(0.5 * self.fov_y)
        aspect = self.width / self.height
        n, f = self.near, self.far
        return np.array([[t / aspect, 0, 0, 0],
                         [0, t, 0, 0],
                         [0, 0, (f + n) / (n - f), 2 * f * n / (n - f)],
                         [0, 0, -1, 0]])

    def project(self, points):
        """Project base-frame points to image coordinates.

        Parameters
        ----------
        points : (N, 3) m

        Returns
        -------
        uv : (N, 2) px, continuous (column right, row down, see module docstring)
        depth : (N,) m, distance in front of the camera along its viewing axis (negative = behind)
        """
        p = np.atleast_2d(np.asarray(points, dtype=float))
        hom = np.concatenate([p, np.ones((len(p), 1))], axis=1)
        cam = hom @ self.view_matrix().T
        clip = cam @ self.projection_matrix().T
        ndc = clip[:, :2] / clip[:, 3:4]
        uv = np.stack([(ndc[:, 0] + 1.0) * 0.5 * self.width, (1.0 - ndc[:, 1]) * 0.5 * self.height], axis=1)
        return uv, -cam[:, 2]


def fit_camera(points, view_direction=(1.0, -0.8, 0.6), up=(0.0, 0.0, 1.0), fov_y=np.deg2rad(40.0), width=960,
               height=720, margin=1.08):
    """A camera that looks along ``-view_direction`` at the centre of ``points`` and keeps all of them in view.

    Parameters
    ----------
    points : (N, 3) m, what must be visible (e.g. the robot's link origins along a motion and the path)
    view_direction : (3,) from the target towards the eye
    margin : float >= 1, the bounding sphere of ``points`` is enlarged by this factor

    Notes
    -----
    The eye is placed at the distance where the bounding sphere (centre = centre of the points' box)
    fits the narrower of the two fields of view: ``d = r * margin / sin(fov / 2)``.
    """
    pts = np.asarray(points, dtype=float).reshape(-1, 3)
    if not len(pts) or not np.all(np.isfinite(pts)):
        raise InvalidInput(f"fit_camera needs finite points, got shape {pts.shape}")
    if margin < 1.0:
        raise InvalidInput(f"fit_camera margin={margin}, must be >= 1")
    direction = np.asarray(view_direction, dtype=float)
    direction = direction / np.linalg.norm(direction)
    centre = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    radius = max(float(np.max(np.linalg.norm(pts - centre, axis=1))), 1e-3)
    fov_x = 2.0 * np.arctan(np.tan(0.5 * fov_y) * width / height)
    distance = radius * margin / np.sin(0.5 * min(fov_y, fov_x))
    far = max(Camera.far, 4.0 * distance)
    return Camera(eye=tuple(centre + distance * direction), target=tuple(centre), up=tuple(up), fov_y=fov_y,
                  width=width, height=height, near=min(Camera.near, 0.1 * distance), far=far)


@dataclass(frozen=True)
class RenderStyle:
    """How an image looks, independent of what is in it.

    Attributes
    ----------
    background : (3,) int, 8-bit RGB, written exactly where nothing is drawn
    supersampling : int, render at this factor of the image size and box-filter down (1 = off)
    shadows : bool, cast shadows from the key light
    light_direction : (3,) direction the key light shines towards, base frame
    """

    background: tuple = DEFAULT_BACKGROUND
    supersampling: int = 2
    shadows: bool = True
    light_direction: tuple = (-0.35, 0.45, -1.0)

    def __post_init__(self):
        bg = np.asarray(self.background)
        if bg.shape != (3,) or np.any(bg < 0) or np.any(bg > 255) or np.any(bg != np.round(bg)):
            raise InvalidInput(f"background must be three integers in [0, 255], got {self.background!r}")
        if int(self.supersampling) != self.supersampling or not 1 <= self.supersampling <= 4:
            raise InvalidInput(f"supersampling={self.supersampling}, must be an integer in [1, 4]")
        light = np.asarray(self.light_direction, dtype=float)
        if light.shape != (3,) or not np.all(np.isfinite(light)) or np.linalg.norm(light) < 1e-9:
            raise InvalidInput(f"light_direction must be a finite non-zero 3-vector, got {self.light_direction!r}")


@dataclass(frozen=True)
class RenderScene:
    """Everything drawn in one image.

    Attributes
    ----------
    shapes : robot links and scene objects
    line_strips, sphere_lists : path markers
    grid : the floor, or None for no floor
    """

    shapes: Sequence[Shape] = ()
    line_strips: Sequence[LineStrip] = ()
    sphere_lists: Sequence[SphereList] = ()
    grid: GroundGrid | None = field(default_factory=GroundGrid)


# --- robot visual model ------------------------------------------------------------------------
@dataclass(frozen=True)
class LinkVisual:
    """One ``<visual>`` of a URDF link: mesh in the link frame via ``link_M_visual``."""

    link: str
    link_M_visual: np.ndarray
    mesh: TriangleMesh
    color: tuple


def _origin_matrix(origin):
    """(4, 4) pose of a urdf_parser_py ``Pose`` (xyz, rpy fixed-axis X-Y-Z); None = identity."""
    m = np.eye(4)
    if origin is None:
        return m
    if origin.xyz is not None:
        m[:3, 3] = origin.xyz
    if origin.rpy is not None:
        m[:3, :3] = rpy_matrix(*origin.rpy)
    return m


class RobotVisual:
    """The visual geometry of a URDF, ready to be posed.

    Parameters
    ----------
    urdf_xml : str, URDF text
    base_link : str, the frame everything is drawn in
    urdf_dir : str or None, directory for relative mesh file names
    default_color : (4,) RGBA for visuals without a material colour

    Notes
    -----
    :meth:`shapes` takes poses of some links (normally the chain from
    ``industrial_motion.model.kinematics.link_poses``) and completes the rest of the tree through fixed
    joints (in both directions, so a ``world`` parent of ``base_link`` or a ``flange`` child of
    ``tool0`` is placed); links behind movable joints outside the given poses are drawn with
    those joints at zero.
    """

    def __init__(self, urdf_xml, base_link="base_link", urdf_dir=None, default_color=ABB_GREY):
        from urdf_parser_py.urdf import URDF

        try:
            robot = URDF.from_xml_string(urdf_xml)
        except Exception as exc:  # urdf_parser_py raises bare Exception / xml errors
            raise RobotModelError(f"URDF cannot be parsed: {exc}") from exc
        if base_link not in robot.link_map:
            raise RobotModelError(f"base_link {base_link!r} is not a link of the URDF "
                                  f"(links: {sorted(robot.link_map)})")
        self.name = robot.name
        self.base_link = base_link
        named_colors = {m.name: tuple(m.color.rgba) for m in robot.materials
                        if m.color is not None and m.color.rgba is not None}
        self.visuals = []
        meshes = {}
        for link in robot.links:
            for vis in link.visuals:
                g = vis.geometry
                kind = type(g).__name__
                if kind == "Box":
                    mesh = box_mesh(g.size)
                elif kind == "Cylinder":
                    mesh = cylinder_mesh(g.radius, g.length)
                elif kind == "Sphere":
                    mesh = sphere_mesh(g.radius)
                elif kind == "Mesh":
                    path = resolve_mesh_path(g.filename, urdf_dir)
                    scale = tuple(g.scale) if g.scale is not None else (1.0, 1.0, 1.0)
                    loader = {".stl": load_stl, ".dae": load_dae}.get(os.path.splitext(path)[1].lower())
                    if loader is None:
                        raise RobotModelError(f"link {link.name!r}: mesh {g.filename!r} is neither STL nor "
                                              "COLLADA (.dae)")
                    key = (path, scale)
                    if key not in meshes:
                        meshes[key] = loader(path, scale)
                    mesh = meshes[key]
                else:
                    raise RobotModelError(f"link {link.name!r}: unsupported visual geometry {kind}")
                color = default_color
                if vis.material is not None:
                    if vis.material.color is not None and vis.material.color.rgba is not None:
                        color = tuple(vis.material.color.rgba)
                    elif vis.material.name in named_colors:
                        color = named_colors[vis.material.name]
                self.visuals.append(LinkVisual(link.name, _origin_matrix(vis.origin), mesh, color))
        # joint tree: (parent, child, parent_M_child at q = 0)
        self._joints = [(j.parent, j.child, _origin_matrix(j.origin)) for j in robot.joints]

    @property
    def link_names(self):
        """Names of the links that have visual geometry."""
        return tuple(dict.fromkeys(v.link for v in self.visuals))

    def complete_poses(self, link_poses):
        """Extend ``{link: base_M_link}`` to every link reachable through joints at zero.

        ``base_link`` is the identity unless given.
        """
        poses = {k: np.asarray(v, dtype=float) for k, v in link_poses.items()}
        poses.setdefault(self.base_link, np.eye(4))
        changed = True
        while changed:
            changed = False
            for parent, child, p_M_c in self._joints:
                if parent in poses and child not in poses:
                    poses[child] = poses[parent] @ p_M_c
                    changed = True
                elif child in poses and parent not in poses:
                    poses[parent] = poses[child] @ np.linalg.inv(p_M_c)
                    changed = True
        return poses

    def shapes(self, link_poses):
        """Posed shapes of every visual.

        Parameters
        ----------
        link_poses : mapping link name -> (4, 4) ``base_M_link``

        Returns
        -------
        list of Shape
        """
        poses = self.complete_poses(link_poses)
        out = []
        for v in self.visuals:
            if v.link not in poses:
                raise RobotModelError(f"link {v.link!r} is not connected to {self.base_link!r} in the URDF")
            out.append(Shape(v.mesh, poses[v.link] @ v.link_M_visual, v.color, v.link))
        return out


def robot_shapes(model, q, visual=None):
    """Shapes of ``model`` (industrial_motion.model.robot.RobotModel) at joint positions ``q`` (n,) rad.

    Link poses come from ``industrial_motion.model.kinematics.link_poses``; ``visual`` is a cached
    :class:`RobotVisual` of ``model.urdf_xml`` (built when None).
    """
    from industrial_motion.model.kinematics import link_poses

    if visual is None:
        visual = RobotVisual(model.urdf_xml, model.base_link)
    poses = link_poses(model, np.asarray(q, dtype=float))
    return visual.shapes(dict(zip(model.link_names, poses)))


def robot_scene(model, q, visual=None, scene_shapes=(), line_strips=(), sphere_lists=(), grid=GroundGrid()):
    """A :class:`RenderScene` of ``model`` at ``q`` (n,) rad with scene objects and path markers.

    ``visual`` is a cached :class:`RobotVisual` (built from ``model.urdf_xml`` when None).
    """
    return RenderScene(shapes=list(robot_shapes(model, q, visual)) + list(scene_shapes),
                       line_strips=tuple(line_strips), sphere_lists=tuple(sphere_lists), grid=grid)


def ghost_shapes(shapes, alpha=0.25, tint=None):
    """Translucent copies of ``shapes`` (e.g. the robot at earlier poses along a motion).

    alpha : float in (0, 1), opacity; tint : (3,) RGB replacing the colours, or None to keep them
    """
    if not 0.0 < alpha < OPAQUE_ALPHA:
        raise InvalidInput(f"ghost alpha={alpha}, must be in (0, {OPAQUE_ALPHA})")
    out = []
    for sh in shapes:
        rgb = tuple(tint) if tint is not None else tuple(sh.color[:3])
        out.append(Shape(sh.mesh, sh.pose, rgb + (float(alpha),), sh.name))
    return out


def robot_ghosts(model, Q, reference_q=None, visual=None, alpha=0.22, tint=None):
    """Translucent robot shapes at each configuration of ``Q`` (K, n) rad: the motion's trail.

    Links whose pose equals their pose at ``reference_q`` (the opaque robot drawn with them) within
    GHOST_POSE_TOLERANCE are left out, so unmoved links do not z-fight with the opaque ones.
    """
    if visual is None:
        visual = RobotVisual(model.urdf_xml, model.base_link)
    reference = robot_shapes(model, reference_q, visual) if reference_q is not None else None
    out = []
    for q in np.atleast_2d(np.asarray(Q, dtype=float)):
        shapes = robot_shapes(model, q, visual)
        if reference is not None:
            shapes = [s for s, r in zip(shapes, reference) if np.max(np.abs(s.pose - r.pose)) > GHOST_POSE_TOLERANCE]
        out += ghost_shapes(shapes, alpha, tint)
    return out


@dataclass(frozen=True)
class MotionView:
    """What :func:`motion_view` returns: the scene of one motion and a camera that frames it."""

    scene: RenderScene
    camera: Camera


def motion_view(model, Q, visual=None, scene_shapes=(), planned_path=None, executed_path=None, ghosts=4,
                view_direction=(1.0, -0.8, 0.6), width=960, height=720, margin=1.25):
    """The robot along one motion, like the paper's Fig. 4 (line) and Fig. 5 (arc).

    The robot is drawn opaque at the motion's last configuration with ``ghosts`` translucent poses
    spread along ``Q``, the planned TCP path (blue tube, end points marked), the executed TCP path
    (green) if given, the TCP frame at the end, and the scene objects.

    Parameters
    ----------
    Q : (K, n) rad, configurations along the motion (K >= 1)
    planned_path, executed_path : (P, 3) m or None; default planned path = FK of ``Q``
    ghosts : int >= 0, translucent poses between the first and the last configuration

    Returns
    -------
    MotionView(scene, camera), the camera from :func:`fit_camera` over the links along ``Q`` and the paths
    """
    from industrial_motion.model.kinematics import fk_batch, link_poses_batch

    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    if Q.shape[0] < 1 or Q.shape[1] != model.n_joints:
        raise InvalidInput(f"Q has shape {Q.shape}, expected (K >= 1, {model.n_joints})")
    if visual is None:
        visual = RobotVisual(model.urdf_xml, model.base_link)
    planned = fk_batch(model, Q)[:, :3, 3] if planned_path is None else np.asarray(planned_path, dtype=float)
    shapes = list(robot_shapes(model, Q[-1], visual))
    if ghosts > 0 and len(Q) > 1:
        picks = np.unique(np.linspace(0, len(Q) - 1, ghosts + 1, endpoint=False).round().astype(int))
        shapes += robot_ghosts(model, Q[picks], Q[-1], visual)
    shapes += axes_shapes(fk_batch(model, Q[-1:])[0], name="tcp") + list(scene_shapes)
    strips = [LineStrip(planned, 0.006, PLANNED_PATH_COLOR)]
    if executed_path is not None and len(executed_path) >= 2:
        strips.append(LineStrip(np.asarray(executed_path, dtype=float), 0.004, EXECUTED_PATH_COLOR))
    ends = SphereList(planned[[0, -1]], 0.018, np.array([(0.15, 0.65, 0.25, 1.0), (0.85, 0.2, 0.1, 1.0)]))
    stride = max(1, len(Q) // 20)
    links = link_poses_batch(model, Q[::stride])[:, :, :3, 3].reshape(-1, 3)
    camera = fit_camera(np.concatenate([links, planned]), view_direction, width=width, height=height, margin=margin)
    return MotionView(RenderScene(shapes=shapes, line_strips=strips, sphere_lists=[ends]), camera)


def axes_shapes(base_M_frame, length=0.08, radius=0.004, name="frame"):
    """A frame triad like rviz' TF display: x red, y green, z blue cylinders of ``length`` m."""
    base_M_frame = np.asarray(base_M_frame, dtype=float)
    mesh = cylinder_mesh(radius, length, segments=16)
    out = []
    # rotations taking the cylinder's z axis onto x, y, z of the frame
    for axis, rotation, color in ((0, [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], (0.85, 0.1, 0.1, 1.0)),
                                  (1, [[1, 0, 0], [0, 0, -1], [0, 1, 0]], (0.1, 0.7, 0.1, 1.0)),
                                  (2, np.eye(3), (0.1, 0.25, 0.9, 1.0))):
        local = np.eye(4)
        local[:3, :3] = rotation
        local[axis, 3] = 0.5 * length
        out.append(Shape(mesh, base_M_frame @ local, color, f"{name}/{'xyz'[axis]}"))
    return out


def obstacle_shapes(obstacles, color=OBSTACLE_COLOR):
    """Shapes of scene obstacles.

    Parameters
    ----------
    obstacles : iterable of objects with ``name``, ``shape`` ("box", "cylinder", "sphere"),
        ``size`` (box (x, y, z); cylinder (radius, length); sphere (radius,), m) and
        ``base_M_obstacle`` (4, 4), e.g. ``industrial_motion.planning.collision.Obstacle``
    color : (4,) RGBA, or a mapping obstacle name -> RGBA (missing names get OBSTACLE_COLOR)
    """
    out = []
    for ob in obstacles:
        if ob.shape == "box":
            mesh = box_mesh(ob.size)
        elif ob.shape == "cylinder":
            mesh = cylinder_mesh(*ob.size)
        elif ob.shape == "sphere":
            mesh = sphere_mesh(ob.size[0])
        else:
            raise InvalidInput(f"obstacle {ob.name!r} shape {ob.shape!r} is not box, cylinder or sphere")
        c = color.get(ob.name, OBSTACLE_COLOR) if isinstance(color, Mapping) else color
        out.append(Shape(mesh, np.asarray(ob.base_M_obstacle, dtype=float), tuple(c), ob.name))
    return out


def load_scene_shapes(path, color=OBSTACLE_COLOR):
    """Shapes of the obstacles of a ``config/scene.yaml`` file (format of industrial_motion.planning.collision).

    An obstacle entry may carry an optional ``color: [r, g, b, a]`` used for drawing only.
    """
    from industrial_motion.planning.collision import load_scene_yaml

    scene = load_scene_yaml(path)
    colors = {str(e.get("name")): tuple(e["color"]) for e in scene["raw"].get("obstacles", []) if "color" in e}
    colors = {name: colors.get(name, color) for name in (o.name for o in scene["obstacles"])}
    return obstacle_shapes(scene["obstacles"], colors)


# --- the renderer ----------------------------------------------------------------------------
_VERTEX_SHADER = """
#version 330 core
layout(location = 0) in vec3 position;
layout(location = 1) in vec3 normal;
layout(location = 2) in vec4 color;
uniform mat4 view_proj;
uniform mat4 light_view_proj;
out vec3 v_position;
out vec3 v_normal;
out vec4 v_color;
out vec4 v_light_clip;
void main() {
    v_position = position;
    v_normal = normal;
    v_color = color;
    v_light_clip = light_view_proj * vec4(position, 1.0);
    gl_Position = view_proj * vec4(position, 1.0);
}
"""

_FRAGMENT_SHADER = """
#version 330 core
in vec3 v_position;
in vec3 v_normal;
in vec4 v_color;
in vec4 v_light_clip;
uniform vec3 eye;
uniform vec3 key_dir;        // direction towards the key light
uniform vec3 fill_dir;       // direction towards the fill light
uniform int unlit;
uniform int use_shadows;
uniform sampler2DShadow shadow_map;
out vec4 frag_color;

float shadow_factor(float ndotl) {
    if (use_shadows == 0) return 1.0;
    vec3 c = v_light_clip.xyz / v_light_clip.w * 0.5 + 0.5;
    if (c.x <= 0.0 || c.x >= 1.0 || c.y <= 0.0 || c.y >= 1.0 || c.z >= 1.0) return 1.0;
    float bias = max(0.0025 * (1.0 - ndotl), 0.0006);
    vec2 texel = 1.0 / vec2(textureSize(shadow_map, 0));
    float lit = 0.0;
    for (int dx = -2; dx <= 2; ++dx)
        for (int dy = -2; dy <= 2; ++dy)
            lit += texture(shadow_map, vec3(c.xy + vec2(dx, dy) * texel, c.z - bias));
    return lit / 25.0;
}

void main() {
    if (unlit == 1) { frag_color = v_color; return; }
    vec3 n = normalize(v_normal);
    vec3 v = normalize(eye - v_position);
    if (dot(n, v) < 0.0) n = -n;               // two-sided lighting for open meshes
    vec3 base = v_color.rgb;
    float hemi = 0.5 + 0.5 * n.z;
    vec3 ambient = base * mix(vec3(0.30, 0.29, 0.28), vec3(0.44, 0.46, 0.50), hemi);
    float nk = max(dot(n, key_dir), 0.0);
    float nf = max(dot(n, fill_dir), 0.0);
    float s = shadow_factor(nk);
    vec3 h = normalize(key_dir + v);
    float spec = pow(max(dot(n, h), 0.0), 48.0) * 0.35 * s * step(0.0, nk);
    float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * 0.10;
    vec3 rgb = ambient + base * (0.68 * nk * s + 0.22 * nf) + vec3(spec + rim);
    frag_color = vec4(min(rgb, vec3(1.0)), v_color.a);
}
"""

_DEPTH_VERTEX_SHADER = """
#version 330 core
layout(location = 0) in vec3 position;
uniform mat4 light_view_proj;
void main() { gl_Position = light_view_proj * vec4(position, 1.0); }
"""

_DEPTH_FRAGMENT_SHADER = """
#version 330 core
void main() { }
"""


def _compile_program(vertex_src, fragment_src):
    prog = GL.glCreateProgram()
    shaders = []
    for src, kind in ((vertex_src, GL.GL_VERTEX_SHADER), (fragment_src, GL.GL_FRAGMENT_SHADER)):
        sh = GL.glCreateShader(kind)
        GL.glShaderSource(sh, src)
        GL.glCompileShader(sh)
        if not GL.glGetShaderiv(sh, GL.GL_COMPILE_STATUS):
            raise RuntimeError(f"shader compilation failed: {GL.glGetShaderInfoLog(sh).decode()}")
        GL.glAttachShader(prog, sh)
        shaders.append(sh)
    GL.glLinkProgram(prog)
    if not GL.glGetProgramiv(prog, GL.GL_LINK_STATUS):
        raise RuntimeError(f"shader link failed: {GL.glGetProgramInfoLog(prog).decode()}")
    for sh in shaders:
        GL.glDeleteShader(sh)
    return prog


def _look_at(eye, target, up):
    """(4, 4) view matrix ``camera_M_base`` (gluLookAt): camera at ``eye`` (m) looking at ``target``."""
    f = target - eye
    f /= np.linalg.norm(f)
    s = np.cross(f, up)
    s /= np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def _ortho(half_w, half_h, near, far):
    m = np.eye(4)
    m[0, 0], m[1, 1] = 1.0 / half_w, 1.0 / half_h
    m[2, 2] = -2.0 / (far - near)
    m[2, 3] = -(far + near) / (far - near)
    return m


class OffscreenRenderer:
    """An OSMesa OpenGL 3.3+ context that renders :class:`RenderScene` objects to RGB arrays.

    One context per renderer; :meth:`render` may be called from any thread (calls are serialised
    and the context is made current on the calling thread). Close it with :meth:`close` or use it
    as a context manager.
    """

    def __init__(self):
        self._lock = threading.Lock()
        attrs = [osmesa.OSMESA_FORMAT, osmesa.OSMESA_RGBA, osmesa.OSMESA_DEPTH_BITS, 24,
                 osmesa.OSMESA_PROFILE, osmesa.OSMESA_CORE_PROFILE,
                 osmesa.OSMESA_CONTEXT_MAJOR_VERSION, 3, osmesa.OSMESA_CONTEXT_MINOR_VERSION, 3, 0]
        self._ctx = osmesa.OSMesaCreateContextAttribs(attrs, None)
        if not self._ctx:
            raise RuntimeError("OSMesaCreateContextAttribs failed: no OpenGL 3.3 core context from OSMesa "
                               "(is libosmesa6 installed?)")
        self._buffer = (ctypes.c_ubyte * 4)()  # the window-system buffer is unused: we draw into FBOs
        self._make_current()
        self._program = _compile_program(_VERTEX_SHADER, _FRAGMENT_SHADER)
        self._depth_program = _compile_program(_DEPTH_VERTEX_SHADER, _DEPTH_FRAGMENT_SHADER)
        self._vao = GL.glGenVertexArrays(1)
        self._vbo = GL.glGenBuffers(1)
        self._fbo_size = None
        self._shadow = None
        self.renderer_name = GL.glGetString(GL.GL_RENDERER).decode()

    # context -----------------------------------------------------------------------------
    def _make_current(self):
        if not osmesa.OSMesaMakeCurrent(self._ctx, self._buffer, GL.GL_UNSIGNED_BYTE, 1, 1):
            raise RuntimeError("OSMesaMakeCurrent failed")

    def close(self):
        """Destroy the OpenGL context."""
        with self._lock:
            if self._ctx is not None:
                osmesa.OSMesaDestroyContext(self._ctx)
                self._ctx = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    # framebuffers ------------------------------------------------------------------------
    def _ensure_framebuffers(self, w, h):
        if self._fbo_size == (w, h):
            return
        if self._fbo_size is not None:
            GL.glDeleteFramebuffers(2, [self._msaa_fbo, self._resolve_fbo])
            GL.glDeleteRenderbuffers(3, [self._msaa_color, self._msaa_depth, self._resolve_color])
        self._msaa_fbo, self._resolve_fbo = GL.glGenFramebuffers(2)
        self._msaa_color, self._msaa_depth, self._resolve_color = GL.glGenRenderbuffers(3)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._msaa_color)
        GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, MSAA_SAMPLES, GL.GL_RGBA8, w, h)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._msaa_depth)
        GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, MSAA_SAMPLES, GL.GL_DEPTH_COMPONENT24, w, h)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._msaa_fbo)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, self._msaa_color)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, self._msaa_depth)
        self._check_fbo("multisample")
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._resolve_color)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA8, w, h)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._resolve_fbo)
        GL.glFramebufferRenderbuffer(GL.GL_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER,
                                     self._resolve_color)
        self._check_fbo("resolve")
        self._fbo_size = (w, h)

    def _ensure_shadow_map(self):
        if self._shadow is not None:
            return
        tex = GL.glGenTextures(1)
        GL.glBindTexture(GL.GL_TEXTURE_2D, tex)
        GL.glTexImage2D(GL.GL_TEXTURE_2D, 0, GL.GL_DEPTH_COMPONENT24, SHADOW_MAP_SIZE, SHADOW_MAP_SIZE, 0,
                        GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT, None)
        for p, v in ((GL.GL_TEXTURE_MIN_FILTER, GL.GL_LINEAR), (GL.GL_TEXTURE_MAG_FILTER, GL.GL_LINEAR),
                     (GL.GL_TEXTURE_WRAP_S, GL.GL_CLAMP_TO_EDGE), (GL.GL_TEXTURE_WRAP_T, GL.GL_CLAMP_TO_EDGE),
                     (GL.GL_TEXTURE_COMPARE_MODE, GL.GL_COMPARE_REF_TO_TEXTURE),
                     (GL.GL_TEXTURE_COMPARE_FUNC, GL.GL_LEQUAL)):
            GL.glTexParameteri(GL.GL_TEXTURE_2D, p, v)
        fbo = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, fbo)
        GL.glFramebufferTexture2D(GL.GL_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_TEXTURE_2D, tex, 0)
        GL.glDrawBuffer(GL.GL_NONE)
        GL.glReadBuffer(GL.GL_NONE)
        self._check_fbo("shadow")
        self._shadow = (fbo, tex)

    @staticmethod
    def _check_fbo(name):
        status = GL.glCheckFramebufferStatus(GL.GL_FRAMEBUFFER)
        if status != GL.GL_FRAMEBUFFER_COMPLETE:
            raise RuntimeError(f"{name} framebuffer incomplete (status 0x{int(status):x})")

    # drawing -----------------------------------------------------------------------------
    def _upload(self, positions, normals, colors):
        data = np.concatenate([positions, normals, colors], axis=1).astype(np.float32)
        GL.glBindVertexArray(self._vao)
        GL.glBindBuffer(GL.GL_ARRAY_BUFFER, self._vbo)
        GL.glBufferData(GL.GL_ARRAY_BUFFER, data.nbytes, data, GL.GL_STREAM_DRAW)
        stride = 10 * 4
        for loc, size, off in ((0, 3, 0), (1, 3, 12), (2, 4, 24)):
            GL.glEnableVertexAttribArray(loc)
            GL.glVertexAttribPointer(loc, size, GL.GL_FLOAT, GL.GL_FALSE, stride, ctypes.c_void_p(off))
        return len(data)

    def render(self, scene, camera, style=RenderStyle()):
        """Render ``scene`` seen by ``camera``.

        Parameters
        ----------
        scene : RenderScene
        camera : Camera
        style : RenderStyle

        Returns
        -------
        image : (camera.height, camera.width, 3) uint8 RGB, row 0 at the top
        """
        ss = int(style.supersampling)
        w, h = camera.width * ss, camera.height * ss
        tri_p, tri_n, tri_c, line_p, line_c, n_floor, n_opaque = _assemble(scene)
        with self._lock:
            if self._ctx is None:
                raise RuntimeError("renderer is closed")
            self._make_current()
            self._ensure_framebuffers(w, h)
            view_proj = (camera.projection_matrix() @ camera.view_matrix()).astype(np.float32)
            key_dir = -np.asarray(style.light_direction, dtype=float)
            key_dir /= np.linalg.norm(key_dir)
            light_vp = self._light_matrix(tri_p[n_floor:n_opaque], key_dir).astype(np.float32)
            n_tri = 0
            if len(tri_p):
                n_tri = self._upload(tri_p, tri_n, tri_c)
            use_shadows = bool(style.shadows and n_opaque > n_floor)
            if use_shadows:
                self._ensure_shadow_map()
                GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._shadow[0])
                GL.glViewport(0, 0, SHADOW_MAP_SIZE, SHADOW_MAP_SIZE)
                GL.glClear(GL.GL_DEPTH_BUFFER_BIT)
                GL.glEnable(GL.GL_DEPTH_TEST)
                GL.glUseProgram(self._depth_program)
                GL.glUniformMatrix4fv(GL.glGetUniformLocation(self._depth_program, "light_view_proj"),
                                      1, GL.GL_TRUE, light_vp)
                GL.glBindVertexArray(self._vao)
                GL.glDrawArrays(GL.GL_TRIANGLES, n_floor, n_opaque - n_floor)  # opaque casters only

            GL.glBindFramebuffer(GL.GL_FRAMEBUFFER, self._msaa_fbo)
            GL.glViewport(0, 0, w, h)
            bg = np.asarray(style.background, dtype=float) / 255.0
            GL.glClearColor(bg[0], bg[1], bg[2], 1.0)
            GL.glClear(GL.GL_COLOR_BUFFER_BIT | GL.GL_DEPTH_BUFFER_BIT)
            GL.glEnable(GL.GL_DEPTH_TEST)
            GL.glEnable(GL.GL_MULTISAMPLE)
            GL.glEnable(GL.GL_BLEND)
            GL.glBlendFunc(GL.GL_SRC_ALPHA, GL.GL_ONE_MINUS_SRC_ALPHA)
            prog = self._program
            GL.glUseProgram(prog)
            loc = lambda name: GL.glGetUniformLocation(prog, name)  # noqa: E731
            GL.glUniformMatrix4fv(loc("view_proj"), 1, GL.GL_TRUE, view_proj)
            GL.glUniformMatrix4fv(loc("light_view_proj"), 1, GL.GL_TRUE, light_vp)
            GL.glUniform3f(loc("eye"), *np.asarray(camera.eye, dtype=float))
            GL.glUniform3f(loc("key_dir"), *key_dir)
            fill = np.array([-key_dir[0], -key_dir[1], 0.6])
            GL.glUniform3f(loc("fill_dir"), *(fill / np.linalg.norm(fill)))
            GL.glUniform1i(loc("use_shadows"), int(use_shadows))
            GL.glUniform1i(loc("shadow_map"), 0)
            if use_shadows:
                GL.glActiveTexture(GL.GL_TEXTURE0)
                GL.glBindTexture(GL.GL_TEXTURE_2D, self._shadow[1])
            if n_opaque:
                GL.glUniform1i(loc("unlit"), 0)
                GL.glBindVertexArray(self._vao)
                GL.glEnable(GL.GL_POLYGON_OFFSET_FILL)
                GL.glPolygonOffset(1.0, 1.0)   # lines on the floor win the depth test
                GL.glDrawArrays(GL.GL_TRIANGLES, 0, n_opaque)
                GL.glDisable(GL.GL_POLYGON_OFFSET_FILL)
            if len(line_p):
                n_line = self._upload(line_p, np.zeros_like(line_p), line_c)
                GL.glUniform1i(loc("unlit"), 1)
                GL.glDrawArrays(GL.GL_LINES, 0, n_line)
            if n_tri > n_opaque:
                # translucent last: tested against but not written to the depth buffer, front faces only
                # (the primitives are closed and wound counter-clockwise outward), so one layer blends
                self._upload(tri_p, tri_n, tri_c)
                GL.glUniform1i(loc("unlit"), 0)
                GL.glDepthMask(GL.GL_FALSE)
                GL.glEnable(GL.GL_CULL_FACE)
                GL.glCullFace(GL.GL_BACK)
                GL.glDrawArrays(GL.GL_TRIANGLES, n_opaque, n_tri - n_opaque)
                GL.glDisable(GL.GL_CULL_FACE)
                GL.glDepthMask(GL.GL_TRUE)
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._msaa_fbo)
            GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._resolve_fbo)
            GL.glBlitFramebuffer(0, 0, w, h, 0, 0, w, h, GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST)
            GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._resolve_fbo)
            GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)
            raw = GL.glReadPixels(0, 0, w, h, GL.GL_RGB, GL.GL_UNSIGNED_BYTE)
            GL.glFinish()
        img = np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3)[::-1]
        if ss > 1:
            img = img.reshape(camera.height, ss, camera.width, ss, 3).astype(np.uint32).sum(axis=(1, 3))
            img = ((img + (ss * ss) // 2) // (ss * ss)).astype(np.uint8)
        return np.ascontiguousarray(img)

    @staticmethod
    def _light_matrix(positions, key_dir):
        """Orthographic light view-projection fitted around the scene's triangles."""
        if len(positions) == 0:
            return np.eye(4)
        lo, hi = positions.min(axis=0), positions.max(axis=0)
        centre = 0.5 * (lo + hi)
        radius = max(0.5 * np.linalg.norm(hi - lo), 1e-3)
        up = np.array([0.0, 0.0, 1.0]) if abs(key_dir[2]) < 0.99 else np.array([1.0, 0.0, 0.0])
        view = _look_at(centre + key_dir * 2.0 * radius, centre, up)
        return _ortho(radius, radius, 0.5 * radius, 3.5 * radius) @ view


def _assemble(scene):
    """Triangle soup (positions, normals, RGBA), line list (positions, RGBA) of a scene, the number
    of leading floor vertices (which receive but do not cast shadows) and the index where the
    translucent triangles (alpha < OPAQUE_ALPHA) start."""
    tp, tn, tc = [], [], []

    def add(p, n, color):
        color = np.asarray(color, dtype=float)
        tp.append(p)
        tn.append(n)
        tc.append(np.broadcast_to(color, (len(p), 4)) if color.ndim == 1 else color)

    lp, lc = [], []
    n_floor = 0
    grid = scene.grid
    if grid is not None:
        half = 0.5 * grid.size
        cx, cy = grid.center
        z = grid.height
        if z is None:
            lowest = min((float(np.min(sh.mesh.triangles(sh.pose)[0][:, 2])) for sh in scene.shapes), default=0.0)
            z = min(0.0, lowest - FLOOR_CLEARANCE)
        quad = np.array([[cx - half, cy - half, z], [cx + half, cy - half, z], [cx + half, cy + half, z],
                         [cx - half, cy - half, z], [cx + half, cy + half, z], [cx - half, cy + half, z]])
        add(quad, np.tile([0.0, 0.0, 1.0], (6, 1)), grid.plane_color)
        n_floor = 6
        count = int(round(grid.size / grid.spacing))
        offsets = -half + grid.spacing * np.arange(count + 1)
        for k, off in enumerate(offsets):
            color = grid.major_line_color if (k - count // 2) % grid.major_every == 0 else grid.line_color
            lp.append(np.array([[cx + off, cy - half, z], [cx + off, cy + half, z],
                                [cx - half, cy + off, z], [cx + half, cy + off, z]]))
            lc.append(np.tile(color, (4, 1)))
    for s in scene.shapes:
        p, n = s.mesh.triangles(s.pose)
        add(p, n, s.color)
    for strip in scene.line_strips:
        p, n = tube_triangles(strip.points, strip.width)
        if len(p):
            add(p, n, strip.color)
    for sl in scene.sphere_lists:
        pts = np.asarray(sl.points, dtype=float).reshape(-1, 3)
        if not len(pts):
            continue
        ball = sphere_mesh(0.5 * sl.diameter, stacks=MARKER_SPHERE_STACKS)
        bp, bn = ball.triangles()
        p = (pts[:, None, :] + bp[None]).reshape(-1, 3)
        n = np.broadcast_to(bn, (len(pts),) + bn.shape).reshape(-1, 3)
        color = np.asarray(sl.color, dtype=float)
        if color.ndim == 2:
            if color.shape != (len(pts), 4):
                raise InvalidInput(f"sphere list colors shape {color.shape}, expected ({len(pts)}, 4)")
            color = np.repeat(color, len(bp), axis=0)
        add(p, n, color)
    cat = lambda xs, k: np.concatenate(xs) if xs else np.zeros((0, k))  # noqa: E731
    p, n, c = cat(tp, 3), cat(tn, 3), cat(tc, 4)
    # after the floor: opaque triangles, then translucent ones (drawn last without depth writes)
    translucent = np.repeat(c[n_floor::3, 3] < OPAQUE_ALPHA, 3)
    order = np.concatenate([np.arange(n_floor), n_floor + np.flatnonzero(~translucent),
                            n_floor + np.flatnonzero(translucent)])
    n_opaque = len(p) - int(translucent.sum())
    return p[order], n[order], c[order], cat(lp, 3), cat(lc, 4), n_floor, n_opaque


# --- files ------------------------------------------------------------------------------------
def write_png(image, path):
    """Write an (H, W, 3) uint8 RGB array to ``path`` as PNG (directories are created)."""
    from PIL import Image

    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise InvalidInput(f"image must be (H, W, 3) uint8, got {image.shape} {image.dtype}")
    directory = os.path.dirname(os.path.abspath(path))
    os.makedirs(directory, exist_ok=True)
    Image.fromarray(image).save(path, optimize=True)
    return path
