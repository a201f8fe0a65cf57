"""Independent geometry oracle for the renderer tests (unit tests and test/nodes).

Surface points sampled on URDF primitives, posed by hand or by industrial_motion.model.kinematics, and
projected with an OpenCV-style pinhole model (focal length from the vertical field of view,
principal point at the image centre) written here, not with the renderer's OpenGL matrices.
"""
import numpy as np

BACKGROUND = (236, 239, 243)


def box_points(size, n=9):
    """Points on the surface of a box of edge lengths ``size`` (3,) m, centred at the origin."""
    g = np.linspace(-0.5, 0.5, n)
    pts = np.array(np.meshgrid(g, g, g, indexing="ij")).reshape(3, -1).T
    return pts[np.any(np.abs(pts) == 0.5, axis=1)] * size


def cylinder_points(radius, length, n=720):
    """Points on both rims of a cylinder about z (the extremes of its projection)."""
    a = np.linspace(0, 2 * np.pi, n, endpoint=False)
    rim = np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(n)], 1)
    return np.concatenate([rim + [0, 0, -length / 2], rim + [0, 0, length / 2]])


def sphere_points(radius, n=20000, seed=0):
    v = np.random.default_rng(seed).normal(size=(n, 3))
    return radius * v / np.linalg.norm(v, axis=1, keepdims=True)


def pinhole_project(points, eye, target, up, fov_y, width, height):
    """OpenCV-style pinhole projection (x right, y down, z forward): (N, 2) pixel (u, v)."""
    eye, target, up = (np.asarray(x, dtype=float) for x in (eye, target, up))
    z = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    rel = np.asarray(points, dtype=float) - eye
    cam = np.stack([rel @ x, rel @ y, rel @ z], axis=1)
    focal = 0.5 * height / np.tan(0.5 * fov_y)
    return np.stack([0.5 * width + focal * cam[:, 0] / cam[:, 2],
                     0.5 * height + focal * cam[:, 1] / cam[:, 2]], axis=1)


def project(points, camera):
    """pinhole_project with the fields of a snapshot.Camera."""
    return pinhole_project(points, camera.eye, camera.target, camera.up, camera.fov_y, camera.width, camera.height)


def silhouette_bbox(image, background=BACKGROUND):
    """(u_min, v_min, u_max, v_max) of the non-background pixels, in pixel-edge coordinates."""
    mask = np.any(image != np.asarray(background, dtype=np.uint8), axis=2)
    rows, cols = np.nonzero(mask)
    return cols.min(), rows.min(), cols.max() + 1, rows.max() + 1


def shape_points(shape):
    """Surface points of an industrial_motion.model.robot.Shape (robot.py's own URDF parse), link frame."""
    if shape.kind == "box":
        local = box_points(np.array(shape.size))
    elif shape.kind == "cylinder":
        local = cylinder_points(*shape.size)
    elif shape.kind == "sphere":
        local = sphere_points(shape.size[0])
    else:
        raise NotImplementedError(f"oracle has no sampler for {shape.kind} shapes")
    m = shape.link_M_shape
    return local @ m[:3, :3].T + m[:3, 3]


def robot_points(model, q, links=None):
    """Visual surface points of ``model`` at ``q`` in the base frame (kinematics.link_poses + model.visual)."""
    from industrial_motion.model.kinematics import link_poses

    poses = dict(zip(model.link_names, link_poses(model, np.asarray(q, dtype=float))))
    chunks = []
    for link, shapes in model.visual.items():
        if links is not None and link not in links:
            continue
        for shape in shapes:
            p = shape_points(shape)
            chunks.append(p @ poses[link][:3, :3].T + poses[link][:3, 3])
    return np.concatenate(chunks)
