"""Collision checking with FCL: robot links posed by forward kinematics, environment obstacles, and an
allowed-collision matrix (ACM) with the semantics of SRDF ``<disable_collisions link1 link2 reason/>``.

- Robot geometry: the ``<collision>`` elements of the URDF (box, cylinder, sphere, binary/ASCII STL mesh) as
  parsed into ``RobotModel.collision``, posed by ``link_poses_batch``.
- Obstacles: boxes, cylinders and spheres with poses in the base frame, read from ``config/scene.yaml`` and
  added / removed at run time (:meth:`CollisionScene.add_obstacle`, :meth:`CollisionScene.remove_obstacle`).
- ACM: pairs whose collisions are never checked, generated like the MoveIt Setup Assistant does
  (:func:`generate_allowed_collision_matrix`: adjacent links, links colliding in the default state, pairs
  colliding in almost every random sample ("Always"), pairs colliding in none ("Never")) and stored in
  ``config/collision_matrix*.yaml`` by ``scripts/generate_collision_matrix``.

Every pair is first tested with bounding spheres in numpy (vectorised over configurations); FCL is called
only for pairs whose spheres overlap, which is exact because a pair whose spheres are apart cannot collide.
"""
import os
import threading
from dataclasses import dataclass, field
from typing import Optional

import fcl
import numpy as np
import yaml

from industrial_motion.errors import InvalidInput, RobotModelError
from industrial_motion.model import rotations
from industrial_motion.model.kinematics import link_poses_batch
from industrial_motion.model.robot import resolve_mesh_path
from industrial_motion.planning.acm import AllowedCollisionMatrix, DisabledPair, adjacent_link_pairs, default_acm_path

DEFAULT_MOTION_RESOLUTION = 0.01  # rad: largest joint step between two checked states of a motion (max norm)
SHAPES = ("box", "cylinder", "sphere")


# ----------------------------------------------------------------------------------------------
# geometry


def _pose_from_quaternion(position, quaternion):
    m = np.eye(4)
    m[:3, :3] = rotations.matrix_from_quaternion(quaternion)  # (x, y, z, w)
    m[:3, 3] = position
    return m


@dataclass(frozen=True)
class CollisionShape:
    """One collision body: a primitive or a mesh with its pose in its parent frame.

    Attributes
    ----------
    name : str
        ``<link>`` or obstacle name (several shapes may share a name).
    shape : str
        "box", "cylinder", "sphere" or "mesh".
    size : tuple of float
        box (x, y, z) m; cylinder (radius, length) m, axis along z; sphere (radius,) m; mesh () .
    parent_M_shape : (4, 4) array
        Pose of the shape in its link frame (robot) or in the base frame (obstacle).
    vertices, triangles : arrays or None
        Mesh data, (V, 3) m and (T, 3) int.
    """

    name: str
    shape: str
    size: tuple
    parent_M_shape: np.ndarray = field(repr=False)
    vertices: Optional[np.ndarray] = field(default=None, repr=False)
    triangles: Optional[np.ndarray] = field(default=None, repr=False)

    def fcl_geometry(self):
        """The FCL collision geometry of this shape (Box, Cylinder, Sphere or BVHModel of the mesh)."""
        if self.shape == "box":
            return fcl.Box(*self.size)
        if self.shape == "cylinder":
            return fcl.Cylinder(*self.size)
        if self.shape == "sphere":
            return fcl.Sphere(*self.size)
        model = fcl.BVHModel()
        model.beginModel(len(self.vertices), len(self.triangles))
        model.addSubModel(self.vertices, self.triangles)
        model.endModel()
        return model

    def bounding_sphere(self):
        """(centre in the parent frame (3,), radius m) of a sphere enclosing the shape."""
        if self.shape == "box":
            return self.parent_M_shape[:3, 3], 0.5 * float(np.linalg.norm(self.size))
        if self.shape == "cylinder":
            return self.parent_M_shape[:3, 3], float(np.hypot(self.size[0], 0.5 * self.size[1]))
        if self.shape == "sphere":
            return self.parent_M_shape[:3, 3], float(self.size[0])
        mid = 0.5 * (self.vertices.min(axis=0) + self.vertices.max(axis=0))
        radius = float(np.max(np.linalg.norm(self.vertices - mid, axis=1)))
        return self.parent_M_shape[:3, :3] @ mid + self.parent_M_shape[:3, 3], radius


@dataclass(frozen=True)
class Obstacle:
    """An environment body in the base frame.

    Attributes
    ----------
    name : str
    shape : str
        "box", "cylinder" or "sphere".
    size : tuple of float
        box (x, y, z) m; cylinder (radius, length) m along its z; sphere (radius,) m.
    base_M_obstacle : (4, 4) array
        Pose of the body's centre in the base frame.
    allowed_links : tuple of str
        Robot links allowed to touch it (e.g. the base resting on the table).
    """

    name: str
    shape: str
    size: tuple
    base_M_obstacle: np.ndarray = field(repr=False)
    allowed_links: tuple = ()

    def __post_init__(self):
        expected = {"box": 3, "cylinder": 2, "sphere": 1}
        if self.shape not in expected:
            raise InvalidInput(f"obstacle '{self.name}' shape '{self.shape}' is not one of {SHAPES}")
        size = tuple(float(x) for x in np.atleast_1d(self.size))
        if len(size) != expected[self.shape] or not all(np.isfinite(x) and x > 0 for x in size):
            raise InvalidInput(
                f"obstacle '{self.name}' {self.shape} size {list(size)} must be {expected[self.shape]} finite "
                f"values > 0 m")
        object.__setattr__(self, "size", size)
        pose = np.asarray(self.base_M_obstacle, dtype=float)
        if pose.shape != (4, 4) or not np.all(np.isfinite(pose)):
            raise InvalidInput(f"obstacle '{self.name}' pose must be a finite (4, 4) transform")
        object.__setattr__(self, "base_M_obstacle", pose)
        object.__setattr__(self, "allowed_links", tuple(self.allowed_links))

    @classmethod
    def from_dict(cls, entry):
        """From a scene.yaml entry: name, shape, size, position [m], orientation (x, y, z, w), allowed_links."""
        try:
            name = str(entry["name"])
            pose = _pose_from_quaternion(entry.get("position", [0, 0, 0]), entry.get("orientation", [0, 0, 0, 1]))
            return cls(name, str(entry["shape"]), tuple(entry["size"]), pose, tuple(entry.get("allowed_links", ())))
        except KeyError as missing:
            raise InvalidInput(f"scene obstacle {entry} lacks the field {missing}") from None

    def collision_shape(self):
        """This obstacle as a :class:`CollisionShape` posed in the base frame."""
        return CollisionShape(self.name, self.shape, self.size, self.base_M_obstacle)


def load_stl(path, scale=(1.0, 1.0, 1.0)):
    """Read a binary or ASCII STL file (trimesh) -> vertices (V, 3) m, scaled per axis, triangles (T, 3) int."""
    import trimesh  # seconds to import on a loaded machine: only when a mesh is loaded

    mesh = trimesh.load(path, file_type="stl", force="mesh")
    return np.asarray(mesh.vertices, dtype=float) * np.asarray(scale, dtype=float), np.asarray(mesh.faces, dtype=int)


def robot_collision_shapes(model, urdf_dir=None):
    """Collision shapes of the chain links (``model.collision``, the URDF ``<collision>`` elements).

    Returns
    -------
    shapes : list of CollisionShape
        ``name`` = the chain link that carries it; ``parent_M_shape`` in that link's frame.
    geometry_links : dict
        link name -> link name for every chain link with collision geometry.
    """
    shapes, geometry_links = [], {}
    for link in model.link_names:
        for shape in model.collision.get(link, ()):
            geometry_links[link] = link
            if shape.kind in SHAPES:
                shapes.append(CollisionShape(link, shape.kind, tuple(float(x) for x in shape.size),
                                             np.asarray(shape.link_M_shape, float)))
            elif shape.kind == "mesh":
                path = resolve_mesh_path(shape.mesh_filename, urdf_dir)
                if not path.lower().endswith(".stl"):
                    raise RobotModelError(f"link '{link}' collision mesh '{shape.mesh_filename}': only STL is supported")
                vertices, triangles = load_stl(path, shape.size or (1.0, 1.0, 1.0))
                shapes.append(CollisionShape(link, "mesh", (), np.asarray(shape.link_M_shape, float),
                                             vertices, triangles))
            else:
                raise RobotModelError(f"link '{link}' collision geometry '{shape.kind}' is not supported")
    return shapes, geometry_links


# ----------------------------------------------------------------------------------------------
# scene


@dataclass(frozen=True)
class MotionCheck:
    """Result of a discretised motion check.

    Attributes
    ----------
    valid : bool
        No checked state collides.
    states_checked : int
        Number of configurations checked (both ends included).
    fraction : float or None
        Interpolation parameter in [0, 1] of the first colliding state, None if valid.
    q_collision : (n,) array or None
        The first colliding configuration, rad.
    """

    valid: bool
    states_checked: int
    fraction: Optional[float] = None
    q_collision: Optional[np.ndarray] = None


@dataclass(frozen=True)
class PathCollision:
    """First colliding state of a joint path (:meth:`CollisionScene.path_collision`).

    Attributes
    ----------
    segment : int
        Index k of the segment ``Q[k] -> Q[k+1]`` (0 when ``Q[0]`` itself collides).
    fraction : float
        Interpolation parameter in [0, 1] of the colliding state on that segment (1: the knot ``Q[k+1]``).
    q_collision : (n,) array, rad
    """

    segment: int
    fraction: float
    q_collision: np.ndarray


@dataclass(frozen=True)
class Contact:
    """A colliding pair of bodies (robot links or obstacles)."""

    body1: str
    body2: str


def _half_extents(obstacle):
    """Half extents (3,) m of the obstacle's bounding box in its own frame."""
    if obstacle.shape == "box":
        return 0.5 * np.asarray(obstacle.size)
    if obstacle.shape == "cylinder":
        r, length = obstacle.size
        return np.array([r, r, 0.5 * length])
    return np.full(3, obstacle.size[0])


class CollisionScene:
    """FCL world of one robot and its environment.

    Parameters
    ----------
    model : RobotModel
    acm : AllowedCollisionMatrix, optional
        Pairs not checked; default: only adjacent links (parent-child) are allowed to touch.
    obstacles : iterable of Obstacle, optional
    motion_resolution : float, optional
        Largest joint step in rad (max norm) between two checked states of a motion check (default 0.01 rad).
    urdf_dir : str, optional
        Directory relative mesh file names are resolved against.
    """

    def __init__(self, model, acm=None, obstacles=(), motion_resolution=DEFAULT_MOTION_RESOLUTION, urdf_dir=None):
        motion_resolution = float(motion_resolution)
        if not np.isfinite(motion_resolution) or motion_resolution <= 0:
            raise InvalidInput(f"motion_resolution must be a finite value > 0 rad, got {motion_resolution}")
        self.model = model
        self.motion_resolution = motion_resolution
        self.robot_shapes, self.geometry_links = robot_collision_shapes(model, urdf_dir)
        self.acm = acm if acm is not None else AllowedCollisionMatrix(
            DisabledPair(a, b, "Adjacent") for a, b in adjacent_link_pairs(model, self.robot_shapes))
        link_index = {name: i for i, name in enumerate(model.link_names)}
        self._shape_link = np.array([link_index[s.name] for s in self.robot_shapes], dtype=int)
        self._shape_offset = np.stack([s.parent_M_shape for s in self.robot_shapes])
        spheres = [s.bounding_sphere() for s in self.robot_shapes]
        self._sphere_centre = np.stack([c for c, _ in spheres])  # in the link frame
        self._sphere_centre_h = np.hstack([self._sphere_centre, np.ones((len(spheres), 1))])[:, :, None]  # (S, 4, 1)
        self._sphere_radius = np.array([r for _, r in spheres])
        self._robot_objects = [fcl.CollisionObject(s.fcl_geometry()) for s in self.robot_shapes]
        self._obstacles = {}
        # FCL objects are posed in place: one query at a time per scene (service threads may share a scene)
        self._lock = threading.RLock()
        self._rebuild_pairs()
        for obstacle in obstacles:
            self.add_obstacle(obstacle)
        self._request = fcl.CollisionRequest()
        self._distance_request = fcl.DistanceRequest(enable_signed_distance=True)

    # -------------------------------------------------------------- configuration

    @classmethod
    def from_config(cls, model, scene_path=None, acm_path=None, urdf_dir=None):
        """Scene from ``config/scene.yaml`` (obstacles, motion_check_resolution) and an ACM yaml.

        ``acm_path`` defaults to ``config/collision_matrix.yaml`` for the IRB 120 and
        ``config/collision_matrix_<robot>.yaml`` for any other robot, when that file exists.
        """
        scene = load_scene_yaml(scene_path) if scene_path else {"obstacles": [], "motion_check_resolution": None}
        if acm_path is None:
            candidate = default_acm_path(model.name)
            acm_path = candidate if os.path.exists(candidate) else None
        acm = AllowedCollisionMatrix.load(acm_path) if acm_path else None
        return cls(model, acm, scene["obstacles"], scene["motion_check_resolution"] or DEFAULT_MOTION_RESOLUTION,
                   urdf_dir)

    def add_obstacle(self, obstacle):
        """Add (or replace, by name) an :class:`Obstacle`."""
        if obstacle.name in self.geometry_links or obstacle.name in self.model.link_names:
            raise InvalidInput(f"obstacle name '{obstacle.name}' is a robot link name")
        shape = obstacle.collision_shape()
        geometry = shape.fcl_geometry()
        obj = fcl.CollisionObject(geometry, fcl.Transform(obstacle.base_M_obstacle[:3, :3],
                                                           obstacle.base_M_obstacle[:3, 3]))
        with self._lock:
            self._obstacles[obstacle.name] = (obstacle, obj)
            self._rebuild_pairs()

    def remove_obstacle(self, name):
        """Remove the obstacle ``name``; raises InvalidInput if there is none."""
        with self._lock:
            if name not in self._obstacles:
                raise InvalidInput(f"no obstacle named '{name}' in the scene (have {sorted(self._obstacles)})")
            del self._obstacles[name]
            self._rebuild_pairs()

    def set_allowed(self, body1, body2, allowed=True, reason="User"):
        """Allow (ACM entry with ``reason``) or forbid the collision of two bodies (links or obstacles) at run time."""
        with self._lock:
            if allowed:
                self.acm.disable(body1, body2, reason)
            else:
                self.acm.enable(body1, body2)
            self._rebuild_pairs()

    @property
    def obstacles(self):
        return tuple(entry[0] for entry in self._obstacles.values())

    def _rebuild_pairs(self):
        names = [s.name for s in self.robot_shapes]
        self_pairs = [(i, j) for i in range(len(names)) for j in range(i + 1, len(names))
                      if names[i] != names[j] and not self.acm.allowed(names[i], names[j])]
        env_pairs = []
        for k, (obstacle, _) in enumerate(self._obstacles.values()):
            for i, name in enumerate(names):
                if name not in obstacle.allowed_links and not self.acm.allowed(name, obstacle.name):
                    env_pairs.append((i, k))
        self._self_pairs = np.array(self_pairs, dtype=int).reshape(-1, 2)
        self._env_pairs = np.array(env_pairs, dtype=int).reshape(-1, 2)
        values = list(self._obstacles.values())
        self._obstacle_objects = [v[1] for v in values]
        self._obstacle_names = [v[0].name for v in values]
        self._obstacle_inverse = np.array([np.linalg.inv(v[0].base_M_obstacle) for v in values]).reshape(-1, 4, 4)
        self._obstacle_half = np.array([_half_extents(v[0]) for v in values]).reshape(-1, 3)

    # -------------------------------------------------------------- queries

    def _check_q(self, Q):
        Q = np.asarray(Q, dtype=float)
        single = Q.ndim == 1
        Q = np.atleast_2d(Q)
        n = len(self.model.joint_names)
        if Q.shape[1] != n:
            raise InvalidInput(f"configuration has {Q.shape[1]} joint values, the robot has {n}")
        if not np.all(np.isfinite(Q)):
            raise InvalidInput(f"configuration contains NaN or inf: {Q[~np.all(np.isfinite(Q), axis=1)][0].tolist()}")
        return Q, single

    def shape_poses(self, Q):
        """Base-frame poses (N, S, 4, 4) of every robot collision shape for configurations Q (N, n)."""
        links = link_poses_batch(self.model, Q)  # (N, L, 4, 4)
        return links[:, self._shape_link] @ self._shape_offset

    def _candidates(self, links):
        """Bounding-sphere overlap masks (N, P_self), (N, P_env) from link poses (N, L, 4, 4)."""
        centre = (links[:, self._shape_link, :3, :] @ self._sphere_centre_h)[..., 0]  # (N, S, 3) base frame
        sp = self._self_pairs
        diff = centre[:, sp[:, 0]] - centre[:, sp[:, 1]]
        reach = self._sphere_radius[sp[:, 0]] + self._sphere_radius[sp[:, 1]]
        m_self = np.einsum("npi,npi->np", diff, diff) <= reach * reach
        ep = self._env_pairs
        if len(ep):
            # shape's bounding sphere against the obstacle's bounding box, in the obstacle frame (exact distance
            # from the sphere centre to the box), so a large table does not pass every link to FCL
            m_env = np.zeros((len(links), len(ep)), dtype=bool)
            for k in range(len(self._obstacle_names)):
                cols = np.flatnonzero(ep[:, 1] == k)
                if cols.size == 0:
                    continue
                inv = self._obstacle_inverse[k]
                local = centre[:, ep[cols, 0]] @ inv[:3, :3].T + inv[:3, 3]  # (N, P_k, 3)
                outside = np.maximum(np.abs(local) - self._obstacle_half[k], 0.0)
                radius = self._sphere_radius[ep[cols, 0]]
                m_env[:, cols] = np.einsum("npi,npi->np", outside, outside) <= radius * radius
        else:
            m_env = np.zeros((len(links), 0), dtype=bool)
        return m_self, m_env

    def _pose_objects(self, poses, shapes):
        for s in shapes:
            m = poses[s]
            self._robot_objects[s].setTransform(fcl.Transform(m[:3, :3], m[:3, 3]))

    def _collide(self, a, b):
        return fcl.collide(a, b, self._request, fcl.CollisionResult()) > 0

    def _contacts(self, poses, m_self, m_env, first_only):
        with self._lock:
            return self._contacts_locked(poses, m_self, m_env, first_only)

    def _contacts_locked(self, poses, m_self, m_env, first_only):
        sp, ep = self._self_pairs[m_self], self._env_pairs[m_env]
        self._pose_objects(poses, np.unique(np.concatenate([sp.ravel(), ep[:, 0]])))
        out = []
        for i, j in sp:
            if self._collide(self._robot_objects[i], self._robot_objects[j]):
                out.append(Contact(self.robot_shapes[i].name, self.robot_shapes[j].name))
                if first_only:
                    return out
        for i, k in ep:
            if self._collide(self._robot_objects[i], self._obstacle_objects[k]):
                out.append(Contact(self.robot_shapes[i].name, self._obstacle_names[k]))
                if first_only:
                    return out
        return out

    def in_collision(self, q):
        """True if configuration ``q`` (n,) rad collides (self or environment, ACM pairs excluded).

        ``q`` may also be (N, n): then a (N,) bool array (same as :meth:`in_collision_batch`).
        """
        Q, single = self._check_q(q)
        result = self.in_collision_batch(Q)
        return bool(result[0]) if single else result

    def in_collision_batch(self, Q, stop_at_first=False):
        """Collision flags (N,) bool for configurations Q (N, n) rad, FK vectorised over the batch.

        With ``stop_at_first`` the configurations after the first colliding one are not checked (False).
        """
        Q, _ = self._check_q(Q)
        links = link_poses_batch(self.model, Q)
        m_self, m_env = self._candidates(links)
        out = np.zeros(len(Q), dtype=bool)
        for k in np.flatnonzero(m_self.any(axis=1) | m_env.any(axis=1)):
            poses = links[k, self._shape_link] @ self._shape_offset
            out[k] = bool(self._contacts(poses, m_self[k], m_env[k], first_only=True))
            if out[k] and stop_at_first:
                break
        return out

    def contacts(self, q):
        """All colliding pairs of bodies (list of Contact, each pair once) at configuration ``q`` (n,) rad."""
        Q, _ = self._check_q(q)
        links = link_poses_batch(self.model, Q[:1])
        m_self, m_env = self._candidates(links)
        found = self._contacts(links[0, self._shape_link] @ self._shape_offset, m_self[0], m_env[0], first_only=False)
        return list(dict.fromkeys(found))

    def min_distance(self, q):
        """Smallest signed distance in m between any checked pair at ``q`` (n,), negative when penetrating.

        ``q`` may be (N, n): then (N,) distances (same as :meth:`min_distance_batch`). Returns inf when
        no pair is checked.
        """
        Q, single = self._check_q(q)
        result = self.min_distance_batch(Q)
        return float(result[0]) if single else result

    def min_distance_batch(self, Q):
        """Smallest signed distance (N,) m for configurations Q (N, n); see :meth:`closest_pair`."""
        Q, _ = self._check_q(Q)
        return np.array([self.closest_pair(q)[0] for q in Q])

    def closest_pair(self, q):
        """(distance m, body1, body2) of the closest checked pair at ``q`` (n,) (signed, FCL GJK/EPA)."""
        Q, _ = self._check_q(q)
        poses = self.shape_poses(Q[:1])[0]
        with self._lock:
            return self._closest_pair_locked(poses)

    def _closest_pair_locked(self, poses):
        self._pose_objects(poses, range(len(self.robot_shapes)))
        best = (np.inf, None, None)
        for i, j in self._self_pairs:
            d = fcl.distance(self._robot_objects[i], self._robot_objects[j], self._distance_request,
                             fcl.DistanceResult())
            if d < best[0]:
                best = (float(d), self.robot_shapes[i].name, self.robot_shapes[j].name)
        for i, k in self._env_pairs:
            d = fcl.distance(self._robot_objects[i], self._obstacle_objects[k], self._distance_request,
                             fcl.DistanceResult())
            if d < best[0]:
                best = (float(d), self.robot_shapes[i].name, self._obstacle_names[k])
        return best

    def check_motion(self, q_start, q_goal, resolution=None):
        """Check the straight joint-space motion from ``q_start`` to ``q_goal`` (both (n,) rad).

        The segment is sampled at ``M = ceil(max_j |q_goal_j − q_start_j| / resolution)`` equal steps (both
        ends included), so no joint moves more than ``resolution`` rad between two checked states.

        Parameters
        ----------
        resolution : float, optional
            rad; default: the scene's ``motion_resolution``.

        Returns
        -------
        MotionCheck
        """
        resolution = self.motion_resolution if resolution is None else float(resolution)
        if not np.isfinite(resolution) or resolution <= 0:
            raise InvalidInput(f"motion check resolution must be a finite value > 0 rad, got {resolution}")
        Q, _ = self._check_q(np.stack([np.asarray(q_start, float), np.asarray(q_goal, float)]))
        steps = max(1, int(np.ceil(np.max(np.abs(Q[1] - Q[0])) / resolution)))
        t = np.linspace(0.0, 1.0, steps + 1)
        states = Q[0] + t[:, None] * (Q[1] - Q[0])
        hits = self.in_collision_batch(states, stop_at_first=True)
        if not hits.any():
            return MotionCheck(True, steps + 1)
        k = int(np.argmax(hits))
        return MotionCheck(False, steps + 1, float(t[k]), states[k])

    def path_collision(self, Q, resolution=None):
        """First collision along the piecewise-linear joint path Q (K, n), all segments in one batch.

        Each segment ``Q[k] -> Q[k+1]`` is sampled exactly as :meth:`check_motion` samples it
        (``ceil(max_j |ΔQ_j| / resolution)`` equal steps, both ends included), the states of every segment
        are checked by one :meth:`in_collision_batch` call (FK vectorised over the whole path, FCL stopped
        at the first hit in path order). A knot shared by two segments is checked once, as the end of
        the earlier one, so the reported segment is the first one :meth:`check_motion` would reject.

        Parameters
        ----------
        Q : (K, n) array, rad, K >= 1
        resolution : float, optional
            rad; default: the scene's ``motion_resolution``.

        Returns
        -------
        PathCollision or None
            None when no checked state collides.
        """
        resolution = self.motion_resolution if resolution is None else float(resolution)
        if not np.isfinite(resolution) or resolution <= 0:
            raise InvalidInput(f"motion check resolution must be a finite value > 0 rad, got {resolution}")
        Q, _ = self._check_q(Q)
        Q = np.atleast_2d(Q)
        dq = np.diff(Q, axis=0)  # (K-1, n)
        steps = np.maximum(1, np.ceil(np.max(np.abs(dq), axis=1, initial=0.0) / resolution)).astype(int)
        segment = np.repeat(np.arange(len(dq)), steps)  # (M,) the segment of each state after Q[0]
        first = np.cumsum(steps) - steps
        fraction = (np.arange(segment.size) - first[segment] + 1) / steps[segment]  # in (0, 1]
        states = np.vstack([Q[:1], Q[segment] + fraction[:, None] * dq[segment]])
        hits = self.in_collision_batch(states, stop_at_first=True)
        if not hits.any():
            return None
        m = int(np.argmax(hits))
        if m == 0:
            return PathCollision(0, 0.0, states[0])
        return PathCollision(int(segment[m - 1]), float(fraction[m - 1]), states[m])

    def check_path(self, Q, resolution=None):
        """Check every segment of a joint path Q (K, n): index of the first colliding segment, or None.

        Same states as :meth:`check_motion` on each segment, checked in one batch (:meth:`path_collision`).
        """
        hit = self.path_collision(Q, resolution)
        return None if hit is None else hit.segment


def load_scene_yaml(path):
    """Parse a scene yaml -> {"obstacles": [Obstacle], "motion_check_resolution": float or None, "raw": dict}."""
    with open(path) as stream:
        doc = yaml.safe_load(stream) or {}
    obstacles = [Obstacle.from_dict(e) for e in doc.get("obstacles", [])]
    resolution = doc.get("motion_check_resolution")
    return {"obstacles": obstacles, "motion_check_resolution": None if resolution is None else float(resolution),
            "raw": doc}
