"""What a snapshot shows: the robot, its paths and the scene as renderable shapes (no OpenGL here).

What rviz would show: the robot's visual geometry (the RobotModel's boxes, cylinders, spheres and
meshes, read through trimesh) posed by forward kinematics, path markers (line strips drawn as tubes
of their marker width, sphere lists), scene objects and a floor grid, seen by a pinhole Camera.
:mod:`industrial_motion.viz.gl_renderer` renders a :class:`RenderScene` offscreen (OSMesa).

Building blocks: :class:`RobotVisual` (the model's visuals, posed from link poses), :func:`robot_scene`
(robot at ``q`` + scene + markers), :func:`robot_ghosts` (translucent trail of a motion, like
the paper's Fig. 4 and 5), :func:`motion_view` (one motion, framed), :func:`axes_shapes` (a TF-like
triad), :func:`load_scene_shapes` (config/scene.yaml), :func:`fit_camera` (frame a set of points).

Example::

    from industrial_motion.viz.gl_renderer import OffscreenRenderer, write_png
    visual = RobotVisual(model)
    shapes = robot_shapes(model, q_end, visual) + robot_ghosts(model, Q[::50], q_end, visual)
    scene = RenderScene(shapes=shapes + load_scene_shapes("config/scene.yaml"),
                        line_strips=[LineStrip(tcp_path, 0.006)])
    with OffscreenRenderer() as renderer:
        write_png(renderer.render(scene, fit_camera(tcp_path)), "lin.png")

Conventions
-----------
- Everything is in the base frame (``base_link``), SI units (m, rad); poses are (4, 4)
  homogeneous matrices ``base_M_object``.
- Colours are RGBA floats in [0, 1]; the background is an 8-bit RGB triple written exactly.
- Image coordinates: column ``u`` to the right, row ``v`` down, pixel ``(v, u)`` covers
  ``[u, u+1) x [v, v+1)``; :meth:`Camera.project` returns continuous ``(u, v)`` in that frame.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from industrial_motion.errors import InvalidInput, RobotModelError
from industrial_motion.model.robot import resolve_mesh_path
from industrial_motion.viz.meshes import TriangleMesh, box_mesh, cylinder_mesh, load_mesh, sphere_mesh

# --- named constants -------------------------------------------------------------------------
ABB_GREY = (0.78, 0.78, 0.76, 1.0)           # RGBA, visuals without a material colour
PLANNED_PATH_COLOR = (0.10, 0.45, 0.95, 1.0)  # RGBA, blue like rviz' planned path
EXECUTED_PATH_COLOR = (0.10, 0.75, 0.30, 1.0)  # RGBA, green
OBSTACLE_COLOR = (0.55, 0.60, 0.68, 1.0)     # RGBA, neutral steel blue-grey
DEFAULT_BACKGROUND = (236, 239, 243)          # 8-bit RGB, light studio grey
MAX_IMAGE_SIDE = 8192                         # px, largest requested image side accepted
OPAQUE_ALPHA = 0.999                          # colours with a smaller alpha are drawn translucent (gl_renderer)
GHOST_POSE_TOLERANCE = 1e-4                   # m / rad (pose matrix entries): an unmoved ghost link is dropped
# The executed path usually lies on the planned one (sub-mm apart): drawn as a solid tube inside the other,
# one of them hides the other. The executed path is therefore dashed and thicker: its dashes cover the
# planned tube, which shows between them and beside them wherever the two paths part.
PLANNED_PATH_WIDTH = 0.005                    # m, diameter of the planned path's tube
EXECUTED_PATH_WIDTH = 0.009                   # m, diameter of the executed path's dashes
EXECUTED_DASH = 0.016                         # m, seen length of one executed dash (with its round ends)
EXECUTED_DASH_GAP = 0.012                     # m, seen gap between two dashes, where the planned path shows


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
    height : float, m, or None: gl_renderer.FLOOR_CLEARANCE below the lowest shape of the scene, at most 0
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
        return look_at(np.asarray(self.eye, dtype=float), np.asarray(self.target, dtype=float),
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


class RobotVisual:
    """The visual geometry of a :class:`industrial_motion.model.robot.RobotModel`, ready to be posed.

    Parameters
    ----------
    model : RobotModel; its ``visual`` primitives (parsed once, with the model) of every chain link
    default_color : (4,) RGBA for visuals without a material colour

    Meshes are read once per (file, scale) through :func:`industrial_motion.viz.meshes.load_mesh`.
    """

    def __init__(self, model, default_color=ABB_GREY):
        self.base_link = model.base_link
        self.visuals = []
        meshes = {}
        for link in model.link_names:
            for prim in model.visual.get(link, ()):
                if prim.kind == "box":
                    mesh = box_mesh(prim.size)
                elif prim.kind == "cylinder":
                    mesh = cylinder_mesh(*prim.size)
                elif prim.kind == "sphere":
                    mesh = sphere_mesh(prim.size[0])
                elif prim.kind == "mesh":
                    key = (resolve_mesh_path(prim.mesh_filename), tuple(prim.size))
                    if key not in meshes:
                        meshes[key] = load_mesh(*key)
                    mesh = meshes[key]
                else:
                    raise RobotModelError(f"link {link!r}: unsupported visual geometry {prim.kind!r}")
                color = tuple(prim.rgba) if prim.rgba is not None else default_color
                self.visuals.append(LinkVisual(link, np.asarray(prim.link_M_shape, dtype=float), mesh, color))

    @property
    def link_names(self):
        """Names of the links that have visual geometry."""
        return tuple(dict.fromkeys(v.link for v in self.visuals))

    def shapes(self, link_poses):
        """Posed shapes of every visual.

        Parameters
        ----------
        link_poses : mapping link name -> (4, 4) ``base_M_link``; ``base_link`` defaults to the identity

        Returns
        -------
        list of Shape
        """
        poses = dict(link_poses)
        poses.setdefault(self.base_link, np.eye(4))
        out = []
        for v in self.visuals:
            if v.link not in poses:
                raise RobotModelError(f"link {v.link!r} has no pose (given: {sorted(poses)})")
            out.append(Shape(v.mesh, np.asarray(poses[v.link], dtype=float) @ v.link_M_visual, v.color, v.link))
        return out


def robot_shapes(model, q, visual=None):
    """Shapes of ``model`` (industrial_motion.model.robot.RobotModel) at joint positions ``q`` (n,) rad.

    Link poses come from ``industrial_motion.model.kinematics.link_poses``; ``visual`` is a cached
    :class:`RobotVisual` of ``model`` (built when None).
    """
    from industrial_motion.model.kinematics import link_poses

    if visual is None:
        visual = RobotVisual(model)
    poses = link_poses(model, np.asarray(q, dtype=float))
    return visual.shapes(dict(zip(model.link_names, poses)))


def robot_scene(model, q, visual=None, scene_shapes=(), line_strips=(), sphere_lists=(), grid=GroundGrid()):
    """A :class:`RenderScene` of ``model`` at ``q`` (n,) rad with scene objects and path markers.

    ``visual`` is a cached :class:`RobotVisual` (built from ``model`` when None).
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
        visual = RobotVisual(model)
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


def dashes(points, dash, gap, width):
    """The dashes of a polyline drawn as tubes of diameter ``width`` with round ends (:class:`LineStrip`).

    Parameters
    ----------
    points : (N, 3) m
    dash, gap : m, seen length of a dash (its round ends included) and of the gap between two dashes,
        along the polyline from its first point; the last dash ends at the last point
    width : m, tube diameter: each end adds half of it to a dash and takes it from the gaps

    Returns
    -------
    list of (M >= 2, 3) polylines, the dashes in order, their ends interpolated on ``points``
    """
    if not (dash > width >= 0.0 and gap > 0.0):
        raise InvalidInput(f"dash {dash} m must be longer than the tube width {width} m >= 0, gap {gap} m > 0")
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(p) > 1:
        p = p[np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > 0.0])]
    if len(p) < 2:
        return []
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])

    def at(x):
        return np.array([np.interp(x, s, p[:, k]) for k in range(3)])

    out = []
    for start in np.arange(0.0, s[-1], dash + gap):
        end = min(start + dash - width, s[-1])
        inner = p[(s > start) & (s < end)]
        out.append(np.vstack([at(start), inner, at(end)]))
    return out


def motion_view(model, Q, visual=None, scene_shapes=(), planned_path=None, executed_path=None, ghosts=4,
                view_direction=(1.0, -0.8, 0.6), width=960, height=720, margin=1.25, final_q=None,
                executed_color=EXECUTED_PATH_COLOR):
    """The robot along one motion, like the paper's Fig. 4 (line) and Fig. 5 (arc).

    The robot is drawn opaque at the motion's last configuration with ``ghosts`` translucent poses
    spread along ``Q``, the planned TCP path (blue tube, end points marked), the executed TCP path
    (green) if given as thicker dashes over it (:data:`EXECUTED_DASH`), so both show where they
    coincide, the TCP frame at the end, and the scene objects.

    Parameters
    ----------
    Q : (K, n) rad, configurations along the motion (K >= 1)
    planned_path, executed_path : (P, 3) m or None; default planned path = FK of ``Q``
    ghosts : int >= 0, translucent poses between the first and the last configuration
    final_q : (n,) rad where the opaque robot is drawn (default ``Q[-1]``; e.g. where a failed motion stopped)
    executed_color : (4,) RGBA of the executed path

    Returns
    -------
    MotionView(scene, camera), the camera from :func:`fit_camera` over the links along ``Q`` and the paths;
    ``scene.line_strips`` is the planned path, then the executed path's dashes
    """
    from industrial_motion.model.kinematics import fk_batch, link_poses_batch

    Q = np.atleast_2d(np.asarray(Q, dtype=float))
    if Q.shape[0] < 1 or Q.shape[1] != model.n_joints:
        raise InvalidInput(f"Q has shape {Q.shape}, expected (K >= 1, {model.n_joints})")
    if visual is None:
        visual = RobotVisual(model)
    planned = fk_batch(model, Q)[:, :3, 3] if planned_path is None else np.asarray(planned_path, dtype=float)
    q_end = Q[-1] if final_q is None else model.check_configuration(np.asarray(final_q, dtype=float), "final_q")
    shapes = list(robot_shapes(model, q_end, visual))
    if ghosts > 0 and len(Q) > 1:
        picks = np.unique(np.linspace(0, len(Q) - 1, ghosts + 1, endpoint=False).round().astype(int))
        shapes += robot_ghosts(model, Q[picks], q_end, visual)
    shapes += axes_shapes(fk_batch(model, q_end[None])[0], name="tcp") + list(scene_shapes)
    strips = [LineStrip(planned, PLANNED_PATH_WIDTH, PLANNED_PATH_COLOR)]
    if executed_path is not None and len(executed_path) >= 2:
        strips += [LineStrip(piece, EXECUTED_PATH_WIDTH, executed_color) for piece in
                   dashes(executed_path, EXECUTED_DASH, EXECUTED_DASH_GAP, EXECUTED_PATH_WIDTH)]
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


def look_at(eye, target, up):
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
