"""Tests of the snapshot scenes and their OSMesa renderer (industrial_motion.viz.snapshot, viz.gl_renderer).

The oracle is independent of the renderer: the test computes the toy arm's forward kinematics
by hand (a two-joint arm whose link poses are rotations about z and y; for the IRB 120,
industrial_motion.model.kinematics with robot.py's own parse of the visual shapes), samples points on
the surface of every visual primitive, and projects them with an OpenCV-style pinhole model
(render_oracle.py: focal length from the field of view, principal point at the image centre),
not with the renderer's OpenGL matrices.
"""
import os
import struct

import numpy as np
import pytest

from industrial_motion.errors import InvalidInput, RobotModelError
from render_oracle import (BACKGROUND, box_points, cylinder_points, pinhole_project, project, robot_points,
                           silhouette_bbox, sphere_points)
from industrial_motion.viz.gl_renderer import OffscreenRenderer, write_png
from industrial_motion.model.robot import load_robot_from_xml
from industrial_motion.viz.meshes import box_mesh, cylinder_mesh, load_mesh, sphere_mesh
from industrial_motion.viz.snapshot import Camera, LineStrip, RenderScene, RenderStyle, RobotVisual, SphereList

ORANGE = (1.0, 0.431, 0.0, 1.0)
GREY = (0.78, 0.78, 0.76, 1.0)
EDGE_TOLERANCE = 1.5  # px, anti-aliased silhouette edge vs. exact projected extreme
LEGEND_OUTLINE = (206, 212, 218)  # 8-bit RGB of the snapshot legend's frame (motion_snapshots.annotate)
MIN_PATH_PIXELS = 100  # px of a path colour outside the legend that make the path visible in a snapshot

# Two-joint arm: base cylinder, a column turning about z (j1), an arm box + shoulder sphere turning about y (j2).
TOY_URDF = """<?xml version="1.0"?>
<robot name="toy">
  <material name="orange"><color rgba="1 0.431 0 1"/></material>
  <material name="grey"><color rgba="0.78 0.78 0.76 1"/></material>
  <link name="world"/>
  <joint name="world_joint" type="fixed"><parent link="world"/><child link="base_link"/></joint>
  <link name="base_link">
    <visual><origin xyz="0 0 0.1"/><geometry><cylinder radius="0.12" length="0.2"/></geometry>
      <material name="grey"/></visual>
  </link>
  <link name="link1">
    <visual><origin xyz="0 0 0.2"/><geometry><box size="0.16 0.14 0.4"/></geometry>
      <material name="orange"/></visual>
  </link>
  <link name="link2">
    <visual><origin xyz="0.25 0 0" rpy="0 0 0"/><geometry><box size="0.5 0.1 0.08"/></geometry>
      <material name="orange"/></visual>
    <visual><geometry><sphere radius="0.09"/></geometry><material name="grey"/></visual>
  </link>
  <link name="tool0"/>
  <joint name="j1" type="revolute"><parent link="base_link"/><child link="link1"/>
    <origin xyz="0 0 0.2"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="revolute"><parent link="link1"/><child link="link2"/>
    <origin xyz="0 0 0.4"/><axis xyz="0 1 0"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="tool_joint" type="fixed"><parent link="link2"/><child link="tool0"/>
    <origin xyz="0.5 0 0"/></joint>
</robot>
"""


def _rot_z(a):
    m = np.eye(4)
    m[:2, :2] = [[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]]
    return m


def _rot_y(a):
    m = np.eye(4)
    m[0, 0], m[0, 2], m[2, 0], m[2, 2] = np.cos(a), np.sin(a), -np.sin(a), np.cos(a)
    return m


def _trans(x, y, z):
    m = np.eye(4)
    m[:3, 3] = (x, y, z)
    return m


def toy_link_poses(q):
    """Hand-written FK of TOY_URDF: {link: base_M_link}."""
    link1 = _trans(0, 0, 0.2) @ _rot_z(q[0])
    link2 = link1 @ _trans(0, 0, 0.4) @ _rot_y(q[1])
    return {"link1": link1, "link2": link2}


def toy_surface_points(q, links=("base_link", "link1", "link2")):
    """Points on the visual surfaces of TOY_URDF at q, base frame, per link."""
    poses = toy_link_poses(q)
    poses["base_link"] = np.eye(4)
    local = {
        "base_link": [(_trans(0, 0, 0.1), cylinder_points(0.12, 0.2))],
        "link1": [(_trans(0, 0, 0.2), box_points(np.array([0.16, 0.14, 0.4])))],
        "link2": [(_trans(0.25, 0, 0), box_points(np.array([0.5, 0.1, 0.08]))),
                  (np.eye(4), sphere_points(0.09))],
    }
    out = {}
    for link in links:
        chunks = [pts @ (poses[link] @ o)[:3, :3].T + (poses[link] @ o)[:3, 3] for o, pts in local[link]]
        out[link] = np.concatenate(chunks)
    return out


CAMERA = Camera(eye=(1.6, -1.3, 1.1), target=(0.2, 0.0, 0.45), up=(0, 0, 1), fov_y=np.deg2rad(45),
                width=480, height=360)
NO_FLOOR = dict(grid=None)


@pytest.fixture(scope="module")
def renderer():
    with OffscreenRenderer() as r:
        yield r


def model_of(urdf, joints=("j1", "j2")):
    """RobotModel of a test URDF (planning group base_link -> tool0, loose limits)."""
    limits = {j: {"has_velocity_limits": True, "max_velocity": 1.0, "has_acceleration_limits": True,
                  "max_acceleration": 1.0, "has_jerk_limits": True, "max_jerk": 10.0} for j in joints}
    config = {"planning_group": {"base_link": "base_link", "tip_link": "tool0"}, "joint_limits": limits,
              "cartesian_limits": {"max_trans_vel": 1.0, "max_trans_acc": 1.0, "max_trans_dec": -1.0,
                                   "max_rot_vel": 1.0, "max_trans_jerk": 10.0}, "servo_period": 0.001}
    return load_robot_from_xml(urdf, config)


def mesh_urdf(filename, origin, scale):
    """One-link URDF whose base_link carries the mesh ``filename``; a revolute joint to tool0 makes it a chain."""
    return f"""<robot name="m"><link name="base_link"><visual><origin xyz="{origin}"/>
      <geometry><mesh filename="{filename}" scale="{scale}"/></geometry></visual></link><link name="tool0"/>
      <joint name="j1" type="revolute"><parent link="base_link"/><child link="tool0"/><axis xyz="0 0 1"/>
      <limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"""


@pytest.fixture(scope="module")
def toy():
    return RobotVisual(model_of(TOY_URDF))


def render_toy(renderer, toy, q, camera=CAMERA, style=RenderStyle(background=BACKGROUND), **scene):
    scene = dict(NO_FLOOR, **scene)
    return renderer.render(RenderScene(shapes=toy.shapes(toy_link_poses(q)), **scene), camera, style)


def test_camera_projection_matches_independent_pinhole_model():
    pts = np.random.default_rng(1).uniform(-0.5, 1.0, size=(200, 3))
    uv, depth = CAMERA.project(pts)
    expected = pinhole_project(pts, CAMERA.eye, CAMERA.target, CAMERA.up, CAMERA.fov_y, CAMERA.width, CAMERA.height)
    assert np.all(depth > 0)
    np.testing.assert_allclose(uv, expected, atol=1e-9)


def test_image_has_requested_size_and_background_pixels_are_exactly_the_background_colour(renderer, toy):
    img = render_toy(renderer, toy, [0.3, -0.5])
    assert img.shape == (CAMERA.height, CAMERA.width, 3) and img.dtype == np.uint8
    pts = np.concatenate(list(toy_surface_points([0.3, -0.5]).values()))
    uv = pinhole_project(pts, CAMERA.eye, CAMERA.target, CAMERA.up, CAMERA.fov_y, CAMERA.width, CAMERA.height)
    u0, v0 = np.floor(uv.min(axis=0) - EDGE_TOLERANCE).astype(int)
    u1, v1 = np.ceil(uv.max(axis=0) + EDGE_TOLERANCE).astype(int)
    outside = np.ones(img.shape[:2], dtype=bool)
    outside[max(v0, 0):v1, max(u0, 0):u1] = False
    assert outside.sum() > 0.3 * outside.size
    assert np.all(img[outside] == np.array(BACKGROUND, dtype=np.uint8))
    inside = img[~outside]
    assert np.mean(np.any(inside != np.array(BACKGROUND, dtype=np.uint8), axis=1)) > 0.2


@pytest.mark.parametrize("q", [(0.0, 0.0), (0.8, -0.6), (-1.2, 0.9)])
def test_robot_silhouette_bounding_box_matches_projected_fk_geometry(renderer, toy, q):
    img = render_toy(renderer, toy, q)
    pts = np.concatenate(list(toy_surface_points(q).values()))
    uv = pinhole_project(pts, CAMERA.eye, CAMERA.target, CAMERA.up, CAMERA.fov_y, CAMERA.width, CAMERA.height)
    expected = np.concatenate([uv.min(axis=0), uv.max(axis=0)])
    got = np.array(silhouette_bbox(img), dtype=float)
    assert np.all(np.abs(got - expected) <= EDGE_TOLERANCE), f"q={q}: silhouette {got}, projected FK {expected}"


def test_moving_the_second_joint_changes_pixels_only_where_the_arm_moved(renderer, toy):
    style = RenderStyle(background=BACKGROUND, shadows=False)  # no self-shadow on the column
    qa, qb = (0.4, -0.3), (0.4, 0.7)
    a = render_toy(renderer, toy, qa, style=style)
    b = render_toy(renderer, toy, qb, style=style)
    changed = np.any(a != b, axis=2)
    moved = np.zeros_like(changed)
    for q in (qa, qb):
        uv = pinhole_project(toy_surface_points(q, ("link2",))["link2"], CAMERA.eye, CAMERA.target, CAMERA.up,
                             CAMERA.fov_y, CAMERA.width, CAMERA.height)
        u0, v0 = np.floor(uv.min(axis=0) - EDGE_TOLERANCE).astype(int)
        u1, v1 = np.ceil(uv.max(axis=0) + EDGE_TOLERANCE).astype(int)
        moved[v0:v1, u0:u1] = True
    assert changed.sum() > 2000, "the arm moved by 1 rad but the image barely changed"
    assert not np.any(changed & ~moved), "pixels changed outside the regions swept by link2"
    # the base, which did not move, is identical where link2 never covers it
    base_uv = pinhole_project(toy_surface_points(qa, ("base_link",))["base_link"], CAMERA.eye, CAMERA.target,
                              CAMERA.up, CAMERA.fov_y, CAMERA.width, CAMERA.height)
    bu0, bv0 = np.ceil(base_uv.min(axis=0)).astype(int)
    bu1, bv1 = np.floor(base_uv.max(axis=0)).astype(int)
    base_region = np.zeros_like(changed)
    base_region[bv0:bv1, bu0:bu1] = True
    assert np.any(base_region & ~moved)
    assert not np.any(changed & base_region & ~moved)


def test_robot_is_drawn_in_its_material_colours_with_shading(renderer, toy):
    img = render_toy(renderer, toy, (0.3, -0.5)).astype(int)
    # orange: red dominant, blue low; shading makes several distinct levels
    orange = (img[..., 0] > 150) & (img[..., 2] < 40) & (img[..., 0] - img[..., 1] > 60)
    assert orange.sum() > 1000
    assert len(np.unique(img[orange][:, 0])) > 10, "flat colour: no lighting"


def test_floor_grid_is_drawn_and_receives_the_robot_shadow(renderer, toy):
    q = (0.3, -0.5)
    shapes = toy.shapes(toy_link_poses(q))
    style = RenderStyle(background=BACKGROUND, light_direction=(0.0, 0.0, -1.0))
    lit = renderer.render(RenderScene(shapes=()), CAMERA, style).astype(int)
    with_robot = renderer.render(RenderScene(shapes=shapes), CAMERA, style).astype(int)
    # the floor covers the lower image (not background), the sky stays background
    assert np.any(lit[-1] != BACKGROUND)
    assert np.all(lit[0] == BACKGROUND)
    # the light shines straight down: the floor point below the arm tip is darker than without the robot
    tip_below = np.array([toy_link_poses(q)["link2"] @ [0.45, 0, 0, 1]])[:, :3] * [1, 1, 0]
    u, v = pinhole_project(tip_below, CAMERA.eye, CAMERA.target, CAMERA.up, CAMERA.fov_y, CAMERA.width,
                           CAMERA.height)[0].astype(int)
    assert with_robot[v, u].sum() < lit[v, u].sum() - 30


def test_line_strip_and_sphere_list_markers_are_drawn_at_their_projected_points(renderer):
    t = np.linspace(0, 1, 100)
    path = np.stack([0.5 + 0 * t, -0.4 + 0.8 * t, 0.5 + 0.1 * np.sin(2 * np.pi * t)], 1)
    style = RenderStyle(background=BACKGROUND, shadows=False)
    img = renderer.render(RenderScene(line_strips=[LineStrip(path, 0.01, (0.0, 0.0, 1.0, 1.0))], **NO_FLOOR),
                          CAMERA, style)
    uv = pinhole_project(path, CAMERA.eye, CAMERA.target, CAMERA.up, CAMERA.fov_y, CAMERA.width, CAMERA.height)
    # every path point falls on a blue pixel (tube 1 cm wide is several px here)
    px = img[uv[:, 1].astype(int), uv[:, 0].astype(int)].astype(int)
    assert np.all((px[:, 2] > px[:, 0] + 60) & (px[:, 2] > px[:, 1] + 60))
    u0, v0, u1, v1 = silhouette_bbox(img)
    assert u0 >= uv[:, 0].min() - 10 and u1 <= uv[:, 0].max() + 10
    colors = np.tile([0.0, 0.8, 0.0, 1.0], (5, 1))
    colors[2] = (0.9, 0.0, 0.0, 1.0)
    pts = path[::20][:5]
    img = renderer.render(RenderScene(sphere_lists=[SphereList(pts, 0.04, colors)], **NO_FLOOR), CAMERA, style)
    uv = pinhole_project(pts, CAMERA.eye, CAMERA.target, CAMERA.up, CAMERA.fov_y, CAMERA.width, CAMERA.height)
    centre = img[uv[:, 1].astype(int), uv[:, 0].astype(int)].astype(int)
    assert centre[2, 0] > centre[2, 1] + 60
    assert np.all(centre[[0, 1, 3, 4], 1] > centre[[0, 1, 3, 4], 0] + 60)


def _write_binary_stl(path, triangles):
    with open(path, "wb") as f:
        f.write(b"\0" * 80 + struct.pack("<I", len(triangles)))
        for tri in triangles:
            f.write(struct.pack("<12fH", 0, 0, 0, *np.asarray(tri, dtype=np.float32).ravel(), 0))


TETRA = np.array([[[0, 0, 0], [0, 1, 0], [1, 0, 0]], [[0, 0, 0], [1, 0, 0], [0, 0, 1]],
                  [[0, 0, 0], [0, 0, 1], [0, 1, 0]], [[1, 0, 0], [0, 1, 0], [0, 0, 1]]], dtype=float)


def test_stl_meshes_load_through_trimesh_in_binary_and_ascii_with_outward_normals(tmp_path):
    binary = tmp_path / "tetra.stl"
    _write_binary_stl(binary, TETRA)
    ascii_path = tmp_path / "tetra_ascii.stl"
    lines = ["solid t"]
    for tri in TETRA:
        lines += ["facet normal 0 0 0", "outer loop"] + [f"vertex {x} {y} {z}" for x, y, z in tri]
        lines += ["endloop", "endfacet"]
    ascii_path.write_text("\n".join(lines + ["endsolid t"]))
    for path in (binary, ascii_path):
        mesh = load_mesh(str(path), scale=(0.5, 0.5, 0.5))
        assert mesh.faces.shape == (4, 3)
        np.testing.assert_allclose(mesh.vertices.max(axis=0), [0.5, 0.5, 0.5], atol=1e-7)
        centroid = mesh.vertices.mean(axis=0)
        face_centres = mesh.vertices[mesh.faces].mean(axis=1)
        outward = np.einsum("ij,ij->i", mesh.normals[mesh.faces[:, 0]], face_centres - centroid)
        assert np.all(outward > 0)


def test_urdf_with_stl_mesh_renders_its_projected_silhouette(renderer, tmp_path):
    _write_binary_stl(tmp_path / "tetra.stl", TETRA)
    urdf = mesh_urdf(f"file://{tmp_path}/tetra.stl", "0.1 0 0.3", "0.4 0.4 0.4")
    img = renderer.render(RenderScene(shapes=RobotVisual(model_of(urdf, ("j1",))).shapes({}), **NO_FLOOR), CAMERA,
                          RenderStyle(background=BACKGROUND))
    s = np.linspace(0, 1, 200)[:, None]
    edges = np.concatenate([a + (b - a) * s for tri in TETRA for a, b in zip(tri, np.roll(tri, 1, 0))])
    uv = pinhole_project(edges * 0.4 + [0.1, 0, 0.3], CAMERA.eye, CAMERA.target, CAMERA.up, CAMERA.fov_y,
                         CAMERA.width, CAMERA.height)
    expected = np.concatenate([uv.min(axis=0), uv.max(axis=0)])
    assert np.all(np.abs(np.array(silhouette_bbox(img)) - expected) <= EDGE_TOLERANCE)


def test_supersampling_keeps_geometry_and_smooths_edges(renderer, toy):
    q = (0.8, -0.6)
    sharp = render_toy(renderer, toy, q, style=RenderStyle(background=BACKGROUND, supersampling=1))
    smooth = render_toy(renderer, toy, q, style=RenderStyle(background=BACKGROUND, supersampling=3))
    assert np.all(np.abs(np.array(silhouette_bbox(sharp)) - silhouette_bbox(smooth)) <= 1)
    # more distinct colours with more samples per pixel (anti-aliased edges)
    assert len(np.unique(smooth.reshape(-1, 3), axis=0)) > len(np.unique(sharp.reshape(-1, 3), axis=0))


def test_png_is_written_and_reads_back_identically(renderer, toy, tmp_path):
    from PIL import Image

    img = render_toy(renderer, toy, (0.1, 0.2))
    path = write_png(img, str(tmp_path / "sub" / "snap.png"))
    assert os.path.getsize(path) > 1000
    np.testing.assert_array_equal(np.asarray(Image.open(path).convert("RGB")), img)


@pytest.mark.parametrize("kwargs, field", [
    (dict(eye=(0, 0, 1), target=(0, 0, 0), up=(0, 0, 1)), "up"),
    (dict(eye=(1, 1, 1), target=(1, 1, 1)), "coincide"),
    (dict(fov_y=0.0), "fov_y"),
    (dict(width=0), "width"),
    (dict(near=2.0, far=1.0), "near"),
])
def test_invalid_camera_is_rejected_with_the_field_named(kwargs, field):
    with pytest.raises(InvalidInput, match=field):
        Camera(**kwargs)


def test_missing_mesh_package_and_unreadable_mesh_are_rejected_naming_them(tmp_path):
    with pytest.raises(RobotModelError, match="no_such_pkg_xyz"):
        RobotVisual(model_of(mesh_urdf("package://no_such_pkg_xyz/m.stl", "0 0 0", "1 1 1"), ("j1",)))
    bad = tmp_path / "bad.stl"
    bad.write_bytes(b"not a mesh")
    with pytest.raises(RobotModelError, match="bad.stl"):
        load_mesh(str(bad))


def test_robot_visual_takes_the_models_parse_one_shape_per_visual(irb120):
    visual = RobotVisual(irb120)
    assert len(visual.visuals) == sum(len(v) for v in irb120.visual.values())
    for v in visual.visuals:
        assert v.link in irb120.link_names


# --- the package's robot (IRB 120 URDF, FK from industrial_motion.model.kinematics) ------------------
ROBOT_CAMERA = Camera(eye=(1.2, -1.0, 0.8), target=(0.25, 0.0, 0.35), width=400, height=320)
Q_A = np.array([0.4, 0.3, -0.2, 0.5, 0.6, 0.0])
Q_B = np.array([0.4, -0.4, 0.5, -0.3, 1.0, 0.5])   # joint 1 unchanged: base and link_1 stay put


@pytest.fixture(scope="module")
def irb120():
    from industrial_motion.model.robot import load_robot, robot_paths

    return load_robot(*robot_paths("irb120"))


@pytest.mark.parametrize("q", [Q_A, Q_B, np.zeros(6)])
def test_irb120_silhouette_matches_projected_fk_of_its_links(renderer, irb120, q):
    from industrial_motion.model.kinematics import link_poses
    from industrial_motion.viz.snapshot import robot_scene

    img = renderer.render(robot_scene(irb120, q, grid=None), ROBOT_CAMERA, RenderStyle(background=BACKGROUND))
    got = np.array(silhouette_bbox(img), dtype=float)
    uv = project(robot_points(irb120, q), ROBOT_CAMERA)
    expected = np.concatenate([uv.min(axis=0), uv.max(axis=0)])
    assert np.all(np.abs(got - expected) <= EDGE_TOLERANCE), f"q={q}: silhouette {got}, projected FK {expected}"
    # every link origin with geometry projects inside the silhouette box
    origins = project(link_poses(irb120, q)[:, :3, 3], ROBOT_CAMERA)
    assert np.all((origins >= got[:2] - 1) & (origins <= got[2:] + 1))


def test_irb120_two_configurations_differ_only_where_the_arm_moved(renderer, irb120):
    from industrial_motion.viz.snapshot import robot_scene

    style = RenderStyle(background=BACKGROUND, shadows=False)
    a = renderer.render(robot_scene(irb120, Q_A, grid=None), ROBOT_CAMERA, style)
    b = renderer.render(robot_scene(irb120, Q_B, grid=None), ROBOT_CAMERA, style)
    changed = np.any(a != b, axis=2)
    moving = [n for n in irb120.link_names if n not in ("base_link", "link_1")]
    swept = np.zeros_like(changed)
    for q in (Q_A, Q_B):
        uv = project(robot_points(irb120, q, moving), ROBOT_CAMERA)
        u0, v0 = np.floor(uv.min(axis=0) - EDGE_TOLERANCE).astype(int)
        u1, v1 = np.ceil(uv.max(axis=0) + EDGE_TOLERANCE).astype(int)
        swept[max(v0, 0):v1, max(u0, 0):u1] = True
    assert changed.sum() > 1000
    assert not np.any(changed & ~swept)
    # pixels of the unmoved base that no moving link covers are identical
    uv = project(robot_points(irb120, Q_A, ("base_link",)), ROBOT_CAMERA)
    (u0, v0), (u1, v1) = np.ceil(uv.min(axis=0)).astype(int), np.floor(uv.max(axis=0)).astype(int)
    base = np.zeros_like(changed)
    base[v0:v1, u0:u1] = True
    assert np.any(base & ~swept) and not np.any(changed & base & ~swept)


def test_translucent_shape_blends_with_what_is_behind_it(renderer):
    from industrial_motion.viz.snapshot import Shape, ghost_shapes

    style = RenderStyle(background=BACKGROUND, shadows=False, supersampling=1)
    cam = Camera(eye=(2.0, 0.0, 0.0), target=(0.0, 0.0, 0.0), width=100, height=100)
    back = Shape(box_mesh((0.1, 1.0, 1.0)), np.eye(4), (1.0, 0.0, 0.0, 1.0))
    front_pose = _trans(0.5, 0.0, 0.0)
    front = Shape(box_mesh((0.1, 0.2, 0.2)), front_pose, (0.0, 0.0, 1.0, 1.0))
    opaque = renderer.render(RenderScene(shapes=[back, front], grid=None), cam, style)[50, 50].astype(int)
    ghost = ghost_shapes([front], alpha=0.3)
    blended = renderer.render(RenderScene(shapes=[back] + ghost, grid=None), cam, style)[50, 50].astype(int)
    plain = renderer.render(RenderScene(shapes=[back], grid=None), cam, style)[50, 50].astype(int)
    assert opaque[2] > opaque[0]                      # the blue box hides the red one
    assert blended[0] > blended[2] > plain[2]         # mostly red, with some blue mixed in
    np.testing.assert_allclose(blended[0], 0.7 * plain[0] + 0.3 * opaque[0], atol=3)


def test_robot_ghosts_leave_out_links_that_did_not_move(irb120):
    from industrial_motion.viz.snapshot import robot_ghosts

    q_end = Q_A.copy()
    q_start = Q_A.copy()
    q_start[3] += 0.5          # only the wrist (joint 4) moved: links 4.. move, links up to link_3 stay
    ghosts = robot_ghosts(irb120, [q_start], q_end)
    moved = {g.name for g in ghosts}
    assert moved == {"link_4", "link_5", "link_6"}
    assert all(g.color[3] == pytest.approx(0.22) for g in ghosts)


@pytest.mark.parametrize("name, mesh_factory", [
    ("box", lambda: box_mesh((0.1, 0.2, 0.3))),
    ("cylinder", lambda: cylinder_mesh(0.1, 0.3)),
    ("sphere", lambda: sphere_mesh(0.2)),
])
def test_primitive_meshes_are_wound_counter_clockwise_outward_with_unit_normals(name, mesh_factory):
    mesh = mesh_factory()
    v = mesh.vertices[mesh.faces]
    cross = np.cross(v[:, 1] - v[:, 0], v[:, 2] - v[:, 0])
    proper = np.linalg.norm(cross, axis=1) > 1e-12          # sphere poles have degenerate triangles
    facing = np.einsum("ij,ij->i", cross, mesh.normals[mesh.faces].mean(axis=1))
    assert np.all(facing[proper] > 0), name
    np.testing.assert_allclose(np.linalg.norm(mesh.normals, axis=1), 1.0)
    # outward: normals point away from the centre
    assert np.all(np.einsum("ij,ij->i", mesh.vertices, mesh.normals) > 0)


def test_fit_camera_keeps_every_point_in_view_and_fills_the_image():
    from industrial_motion.viz.snapshot import fit_camera

    pts = np.random.default_rng(5).uniform([-0.2, -0.5, 0.0], [0.6, 0.5, 0.7], size=(500, 3))
    for direction in ((1, -0.8, 0.6), (0, -1, 0.3), (-1, 0.2, 1.0)):
        cam = fit_camera(pts, direction, width=640, height=360)
        uv = project(pts, cam)
        assert np.all((uv >= 0) & (uv <= [640, 360])), direction
        span = uv.max(axis=0) - uv.min(axis=0)
        assert span[1] > 0.4 * 360 or span[0] > 0.4 * 640, "points fill too little of the image"


def test_axes_shapes_point_along_the_frame_axes():
    from industrial_motion.viz.snapshot import axes_shapes

    frame = _trans(0.1, 0.2, 0.3) @ _rot_z(0.7)
    for shape, axis in zip(axes_shapes(frame, length=0.1), range(3)):
        v, _ = shape.mesh.triangles(shape.pose)
        tip = v[np.argmax((v - frame[:3, 3]) @ frame[:3, axis])]
        assert (tip - frame[:3, 3]) @ frame[:3, axis] == pytest.approx(0.1, abs=1e-9)


DAE = """<?xml version="1.0" encoding="utf-8"?>
<COLLADA xmlns="http://www.collada.org/2005/11/COLLADASchema" version="1.4.1">
  <asset><unit name="centimeter" meter="0.01"/><up_axis>{up}</up_axis></asset>
  <library_geometries>
    <geometry id="tetra"><mesh>
      <source id="pos"><float_array id="pos-a" count="12">0 0 0 10 0 0 0 10 0 0 0 10</float_array>
        <technique_common><accessor source="#pos-a" count="4" stride="3">
          <param name="X" type="float"/><param name="Y" type="float"/><param name="Z" type="float"/></accessor></technique_common></source>
      <source id="uv"><float_array id="uv-a" count="8">0 0 1 0 0 1 1 1</float_array>
        <technique_common><accessor source="#uv-a" count="4" stride="2">
          <param name="S" type="float"/><param name="T" type="float"/></accessor></technique_common></source>
      <vertices id="verts"><input semantic="POSITION" source="#pos"/></vertices>
      <triangles count="2"><input semantic="VERTEX" source="#verts" offset="0"/>
        <input semantic="TEXCOORD" source="#uv" offset="1"/>
        <p>0 0 2 2 1 1  0 0 1 1 3 3</p></triangles>
      <polylist count="1"><input semantic="VERTEX" source="#verts" offset="0"/><vcount>4</vcount>
        <p>1 2 3 0</p></polylist>
    </mesh></geometry>
  </library_geometries>
  <library_visual_scenes><visual_scene id="s">
    <node id="outer"><translate>100 0 0</translate>
      <node id="inner"><rotate>0 0 1 90</rotate><instance_geometry url="#tetra"/></node></node>
  </visual_scene></library_visual_scenes>
  <scene><instance_visual_scene url="#s"/></scene>
</COLLADA>
"""


def test_collada_mesh_is_read_with_node_transforms_units_and_up_axis(tmp_path):
    z_up = tmp_path / "z.dae"
    z_up.write_text(DAE.format(up="Z_UP"))
    mesh = load_mesh(str(z_up))
    assert mesh.faces.shape == (2 + 2, 3)      # two triangles + a quad split in two
    # pycollada reads float32: compare to 1 µm
    # vertices: rotate 90 deg about z, then translate 100 cm along x, in metres
    expected = np.array([[0, 0, 0], [0, 0.1, 0], [-0.1, 0, 0], [0, 0, 0.1]]) + [1.0, 0, 0]
    got = np.unique(np.round(mesh.vertices, 6) + 0.0, axis=0)
    np.testing.assert_allclose(got, np.unique(np.round(expected, 6), axis=0), atol=1e-6)
    y_up = tmp_path / "y.dae"
    y_up.write_text(DAE.format(up="Y_UP"))
    # Y_UP: the file's +y becomes +z, its +z becomes -y: (x, y, z) -> (x, -z, y)
    got = np.unique(np.round(load_mesh(str(y_up)).vertices, 6) + 0.0, axis=0)
    expected_y_up = expected[:, [0, 2, 1]] * [1, -1, 1]
    np.testing.assert_allclose(got, np.unique(np.round(expected_y_up, 6), axis=0), atol=1e-6)


def test_urdf_with_collada_mesh_renders_its_projected_silhouette(renderer, tmp_path):
    (tmp_path / "m.dae").write_text(DAE.format(up="Z_UP"))
    urdf = mesh_urdf(f"file://{tmp_path}/m.dae", "-2.7 0 0.3", "3 3 3")
    img = renderer.render(RenderScene(shapes=RobotVisual(model_of(urdf, ("j1",))).shapes({}), **NO_FLOOR), CAMERA,
                          RenderStyle(background=BACKGROUND))
    corners = (np.array([[0, 0, 0], [0, 0.1, 0], [-0.1, 0, 0], [0, 0, 0.1]]) + [1.0, 0, 0]) * 3 + [-2.7, 0, 0.3]
    s = np.linspace(0, 1, 200)[:, None]
    edges = np.concatenate([a + (b - a) * s for i, a in enumerate(corners) for b in corners[i + 1:]])
    uv = project(edges, CAMERA)
    expected = np.concatenate([uv.min(axis=0), uv.max(axis=0)])
    assert np.all(np.abs(np.array(silhouette_bbox(img)) - expected) <= EDGE_TOLERANCE)


def test_motion_view_frames_the_motion_and_draws_its_path_and_ghosts(renderer, irb120):
    from industrial_motion.model.kinematics import fk, link_poses
    from industrial_motion.viz.snapshot import motion_view

    Q = np.linspace(Q_A, Q_B, 50)
    view = motion_view(irb120, Q, ghosts=3, width=320, height=240)
    for q in Q[::7]:
        uv = project(link_poses(irb120, q)[:, :3, 3], view.camera)
        assert np.all((uv >= 0) & (uv <= [320, 240]))
    translucent = [s for s in view.scene.shapes if s.color[3] < 1.0]
    n_visuals = sum(len(shapes) for shapes in irb120.visual.values())
    assert 0 < len(translucent) <= 3 * n_visuals     # at most 3 ghosts of every visual
    np.testing.assert_allclose(view.scene.line_strips[0].points[[0, -1]], [fk(irb120, Q[0])[:3, 3],
                                                                            fk(irb120, Q[-1])[:3, 3]])
    img = renderer.render(view.scene, view.camera, RenderStyle(background=BACKGROUND)).astype(int)
    # the planned path is drawn: blue tube pixels near the projected middle of the path
    mid = project(view.scene.line_strips[0].points[[25]], view.camera)[0].astype(int)
    patch = img[mid[1] - 2:mid[1] + 3, mid[0] - 2:mid[0] + 3].reshape(-1, 3)
    assert np.any((patch[:, 2] > patch[:, 0] + 60) & (patch[:, 2] > patch[:, 1] + 20))


@pytest.mark.parametrize("kwargs, field", [
    (dict(background=(300, 0, 0)), "background"),
    (dict(background=(1.5, 0, 0)), "background"),
    (dict(supersampling=0), "supersampling"),
    (dict(light_direction=(0, 0, 0)), "light_direction"),
])
def test_invalid_render_style_is_rejected_with_the_field_named(kwargs, field):
    with pytest.raises(InvalidInput, match=field):
        RenderStyle(**kwargs)


def test_dashes_cut_a_polyline_into_dashes_whose_seen_length_and_gaps_include_the_round_ends():
    from industrial_motion.viz.snapshot import dashes

    corner = np.array([[0.0, 0.0, 0.0], [0.03, 0.0, 0.0], [0.03, 0.07, 0.0]])     # 100 mm, a corner at 30 mm
    pieces = dashes(corner, dash=0.016, gap=0.012, width=0.009)
    # drawn from 0, 28, 56, 84 mm for 16 - 9 = 7 mm each: 4.5 mm round ends make them 16 mm seen, 12 mm apart
    starts = [0.0, 0.028, 0.056, 0.084]
    assert len(pieces) == len(starts)

    def along(x):
        """Point of ``corner`` at arc length x (m)."""
        return np.array([x, 0.0, 0.0]) if x <= 0.03 else np.array([0.03, x - 0.03, 0.0])

    for piece, start in zip(pieces, starts):
        np.testing.assert_allclose(piece[0], along(start), atol=1e-12)
        np.testing.assert_allclose(piece[-1], along(start + 0.007), atol=1e-12)
        assert np.sum(np.linalg.norm(np.diff(piece, axis=0), axis=1)) == pytest.approx(0.007)
    assert len(pieces[1]) == 3 and np.allclose(pieces[1][1], corner[1])           # the corner is kept
    np.testing.assert_allclose(dashes(corner, 0.5, 0.01, 0.009)[0][[0, -1]], corner[[0, -1]])  # longer dash: all
    assert dashes(corner[:1], 0.016, 0.012, 0.009) == []
    with pytest.raises(InvalidInput, match="dash"):
        dashes(corner, 0.005, 0.012, 0.009)


def _path_colour_pixels(img):
    """(executed orange, planned blue) pixel masks: the ratios (G - B) / (R - B) and (G - R) / (B - R) of
    the two path colours, which the shading (a scale) and the specular light (added white) leave alone."""
    r, g, b = (img[..., k].astype(float) for k in range(3))
    orange_hue = (g - b) / np.maximum(r - b, 1.0)
    blue_hue = (g - r) / np.maximum(b - r, 1.0)
    return ((r - b > 60) & (orange_hue > 0.2) & (orange_hue < 0.5),
            (b - r > 60) & (blue_hue > 0.28) & (blue_hue < 0.6))


def test_a_snapshot_shows_the_executed_and_the_planned_path_where_they_coincide(renderer, irb120, tmp_path):
    # the usual case: the executed path lies on the planned one; a solid tube inside the other hid it
    from PIL import Image

    from industrial_motion.viz.motion_snapshots import CAPTION_HEIGHT, SnapshotInfo, render_motion_snapshot

    Q = np.linspace(Q_A, Q_B, 400)
    path = render_motion_snapshot(renderer, irb120, Q, Q, [], SnapshotInfo(1, "lin", "LIN", "SUCCESSFUL", True),
                                  str(tmp_path / "lin.png"), visual=RobotVisual(irb120))
    img = np.asarray(Image.open(path).convert("RGB"))
    outline = np.argwhere(np.all(img == LEGEND_OUTLINE, axis=2))                   # the legend box, top right
    (v0, u0), (v1, u1) = outline.min(axis=0), outline.max(axis=0)
    assert u0 > img.shape[1] // 2 and v1 < img.shape[0] // 2
    outside = np.ones(img.shape[:2], bool)
    outside[:CAPTION_HEIGHT] = False
    outside[v0:v1 + 1, u0:u1 + 1] = False
    executed, planned = (np.count_nonzero(m & outside) for m in _path_colour_pixels(img))
    assert executed > MIN_PATH_PIXELS and planned > MIN_PATH_PIXELS, (executed, planned)
