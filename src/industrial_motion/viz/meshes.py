"""Triangle meshes for the snapshot renderer: URDF primitives, mesh files (through trimesh), path tubes.

Pure numpy and trimesh (no OpenGL): every mesh is a :class:`TriangleMesh` in its own frame, m, with unit
outward vertex normals and counter-clockwise faces seen from outside (the renderer culls back
faces of translucent shapes, so the winding matters).
"""
from dataclasses import dataclass

import numpy as np

from industrial_motion.errors import InvalidInput, RobotModelError

CYLINDER_SEGMENTS = 48        # facets around a cylinder circumference
SPHERE_STACKS = 24            # latitude bands of a sphere
TUBE_SEGMENTS = 12            # facets around a line-strip tube
MIN_SEGMENT_LENGTH = 1e-9     # m, consecutive line-strip points closer than this are merged


@dataclass(frozen=True)
class TriangleMesh:
    """An indexed triangle mesh in its own frame.

    Attributes
    ----------
    vertices : (V, 3) float array, m
    normals : (V, 3) float array, unit outward vertex normals
    faces : (F, 3) int array, counter-clockwise seen from outside
    """

    vertices: np.ndarray
    normals: np.ndarray
    faces: np.ndarray

    def triangles(self, pose=None):
        """Return the un-indexed triangle soup ``(positions (3F, 3), normals (3F, 3))`` posed by ``pose``."""
        idx = self.faces.reshape(-1)
        p = self.vertices[idx]
        n = self.normals[idx]
        if pose is not None:
            pose = np.asarray(pose, dtype=float)
            linear = pose[:3, :3]
            p = p @ linear.T + pose[:3, 3]
            n = n @ np.linalg.inv(linear)  # normals transform by the inverse transpose (scaled shapes)
            n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        return p, n


def box_mesh(size):
    """Box centred at the origin with edge lengths ``size`` (3,) m along x, y, z (URDF ``<box>``)."""
    size = _positive_vector(size, 3, "box size")
    h = 0.5 * size
    verts, norms, faces = [], [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            n = np.zeros(3)
            n[axis] = sign
            a, b = (axis + 1) % 3, (axis + 2) % 3
            if sign < 0:  # swap the in-plane axes so the winding stays counter-clockwise seen from outside
                a, b = b, a
            corners = []
            for sa, sb in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                c = n * h
                c[a] = sa * h[a]
                c[b] = sb * h[b]
                corners.append(c)
            base = len(verts)
            verts.extend(corners)
            norms.extend([n] * 4)
            faces.extend([(base, base + 1, base + 2), (base, base + 2, base + 3)])
    return TriangleMesh(np.array(verts), np.array(norms), np.array(faces, dtype=np.int64))


def cylinder_mesh(radius, length, segments=CYLINDER_SEGMENTS):
    """Cylinder about z, centred at the origin (URDF ``<cylinder>``), smooth side, flat caps.

    Parameters
    ----------
    radius, length : float, m
    segments : int, facets around the circumference
    """
    radius = _positive_scalar(radius, "cylinder radius")
    length = _positive_scalar(length, "cylinder length")
    a = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    ring = np.stack([np.cos(a), np.sin(a), np.zeros_like(a)], axis=1)
    hz = 0.5 * length
    side_v = np.concatenate([ring * radius + [0, 0, -hz], ring * radius + [0, 0, hz]])
    side_n = np.concatenate([ring, ring])
    i = np.arange(segments)
    j = (i + 1) % segments
    side_f = np.concatenate([np.stack([i, j, j + segments], 1), np.stack([i, j + segments, i + segments], 1)])
    verts, norms, faces = [side_v], [side_n], [side_f]
    base = 2 * segments
    for sign in (-1.0, 1.0):
        centre = np.array([[0.0, 0.0, sign * hz]])
        v = np.concatenate([centre, ring * radius + [0, 0, sign * hz]])
        n = np.tile([0.0, 0.0, sign], (segments + 1, 1))
        f = np.stack([np.zeros(segments, dtype=np.int64), 1 + i, 1 + j], 1)
        if sign < 0:
            f = f[:, [0, 2, 1]]
        verts.append(v)
        norms.append(n)
        faces.append(f + base)
        base += segments + 1
    return TriangleMesh(np.concatenate(verts), np.concatenate(norms), np.concatenate(faces).astype(np.int64))


def sphere_mesh(radius, stacks=SPHERE_STACKS):
    """UV sphere centred at the origin (URDF ``<sphere>``) with ``stacks`` latitude bands."""
    radius = _positive_scalar(radius, "sphere radius")
    slices = 2 * stacks
    theta = np.linspace(0.0, np.pi, stacks + 1)
    phi = np.linspace(0.0, 2.0 * np.pi, slices + 1)
    th, ph = np.meshgrid(theta, phi, indexing="ij")
    n = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1).reshape(-1, 3)
    k = slices + 1
    r, c = np.meshgrid(np.arange(stacks), np.arange(slices), indexing="ij")
    a = (r * k + c).ravel()
    b = a + k
    faces = np.concatenate([np.stack([a, b, b + 1], 1), np.stack([a, b + 1, a + 1], 1)])
    return TriangleMesh(n * radius, n, faces.astype(np.int64))


def load_mesh(path, scale=(1.0, 1.0, 1.0)):
    """Read a mesh file (STL, COLLADA .dae, OBJ, PLY: whatever trimesh reads) into a flat-shaded :class:`TriangleMesh`.

    Parameters
    ----------
    path : str, file name
    scale : (3,) per-axis scale (URDF ``<mesh scale>``; meshes of ROS robots are usually in m)

    Notes
    -----
    trimesh flattens a file's scene graph (COLLADA node transforms) into one mesh; faces keep the
    file's winding. A COLLADA file's ``<unit meter>`` and ``<up_axis>`` (which trimesh leaves out)
    are applied here as rviz applies them: to metres, z up.
    """
    import trimesh

    try:
        loaded = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises ValueError, KeyError, xml errors ... for bad files
        raise RobotModelError(f"mesh {path!r} cannot be read: {exc}") from exc
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise RobotModelError(f"mesh {path!r} holds no triangles")
    tri = np.asarray(loaded.vertices, dtype=float)[np.asarray(loaded.faces)]
    if path.lower().endswith(".dae"):
        tri = _collada_to_z_up_metres(path, tri)
    return _flat_mesh(tri * np.asarray(scale, dtype=float))


#: COLLADA up axis -> rotation taking it onto +z (Y_UP: (x, y, z) -> (x, -z, y); X_UP: -90 deg about y)
_UP_AXIS_TO_Z = {"Z_UP": np.eye(3), "Y_UP": np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]]),
                 "X_UP": np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]])}


def _collada_to_z_up_metres(path, tri):
    import collada

    try:
        asset = collada.Collada(path, ignore=[collada.common.DaeUnsupportedError,
                                              collada.common.DaeBrokenRefError]).assetInfo
    except Exception as exc:  # pycollada raises its DaeError tree and xml errors
        raise RobotModelError(f"mesh {path!r}: COLLADA asset cannot be read: {exc}") from exc
    rotation = _UP_AXIS_TO_Z.get(str(asset.upaxis or "Z_UP"), np.eye(3))
    return (tri * float(asset.unitmeter or 1.0)) @ rotation.T


def _flat_mesh(tri):
    """Flat-shaded mesh from a (F, 3, 3) triangle array (face normals from the winding)."""
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    length = np.linalg.norm(n, axis=1, keepdims=True)
    keep = length[:, 0] > 0.0
    tri, n = tri[keep], n[keep] / length[keep]
    verts = tri.reshape(-1, 3)
    norms = np.repeat(n, 3, axis=0)
    faces = np.arange(len(verts), dtype=np.int64).reshape(-1, 3)
    return TriangleMesh(verts, norms, faces)


def tube_triangles(points, diameter, segments=TUBE_SEGMENTS):
    """Triangles of a tube along a polyline, with rotation-minimising frames and round joints.

    Parameters
    ----------
    points : (N, 3) m
    diameter : float, m

    Returns
    -------
    positions, normals : (3T, 3)
    """
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    if len(p) > 1:
        keep = np.concatenate([[True], np.linalg.norm(np.diff(p, axis=0), axis=1) > MIN_SEGMENT_LENGTH])
        p = p[keep]
    if len(p) < 2:
        return np.zeros((0, 3)), np.zeros((0, 3))
    r = 0.5 * diameter
    seg = np.diff(p, axis=0)
    seg /= np.linalg.norm(seg, axis=1, keepdims=True)
    tang = np.concatenate([seg[:1], seg[:-1] + seg[1:], seg[-1:]])
    norm = np.linalg.norm(tang, axis=1, keepdims=True)
    tang = np.where(norm > 1e-12, tang / np.maximum(norm, 1e-300), np.concatenate([seg, seg[-1:]]))
    ref = np.array([0.0, 0.0, 1.0]) if abs(tang[0, 2]) < 0.9 else np.array([1.0, 0.0, 0.0])
    normals = np.empty_like(p)
    n = np.cross(tang[0], ref)
    n /= np.linalg.norm(n)
    for i in range(len(p)):  # parallel transport of the frame normal (sequential by nature)
        n = n - np.dot(n, tang[i]) * tang[i]
        ln = np.linalg.norm(n)
        if ln < 1e-9:
            n = np.cross(tang[i], ref)
            ln = np.linalg.norm(n)
        n = n / ln
        normals[i] = n
    binormals = np.cross(tang, normals)
    a = np.linspace(0.0, 2.0 * np.pi, segments, endpoint=False)
    dirs = normals[:, None, :] * np.cos(a)[None, :, None] + binormals[:, None, :] * np.sin(a)[None, :, None]
    ring = p[:, None, :] + r * dirs                               # (N, S, 3)
    i0 = np.arange(len(p) - 1)[:, None]
    s0 = np.arange(segments)[None, :]
    s1 = (s0 + 1) % segments
    quads = [(i0, s0), (i0, s1), (i0 + 1, s1), (i0 + 1, s0)]
    (a0, b0), (a1, b1), (a2, b2), (a3, b3) = [(np.broadcast_to(x, (len(p) - 1, segments)),
                                               np.broadcast_to(y, (len(p) - 1, segments))) for x, y in quads]
    tri_idx = [(a0, b0), (a1, b1), (a2, b2), (a0, b0), (a2, b2), (a3, b3)]
    pos = np.stack([ring[x, y] for x, y in tri_idx], axis=2).reshape(-1, 3)
    nor = np.stack([dirs[x, y] for x, y in tri_idx], axis=2).reshape(-1, 3)
    # round caps at both ends so the strip ends look finished
    cap = sphere_mesh(r, stacks=6)
    cp0, cn0 = cap.triangles(_translation(p[0]))
    cp1, cn1 = cap.triangles(_translation(p[-1]))
    return np.concatenate([pos, cp0, cp1]), np.concatenate([nor, cn0, cn1])


def _translation(xyz):
    m = np.eye(4)
    m[:3, 3] = xyz
    return m


def _positive_vector(v, n, name):
    v = np.asarray(v, dtype=float)
    if v.shape != (n,) or not np.all(np.isfinite(v)) or np.any(v <= 0):
        raise InvalidInput(f"{name} must be {n} positive numbers (m), got {v!r}")
    return v


def _positive_scalar(v, name):
    v = float(v)
    if not np.isfinite(v) or v <= 0:
        raise InvalidInput(f"{name} must be positive (m), got {v}")
    return v
