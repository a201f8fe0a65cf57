"""FCL collision scene, allowed-collision matrix and its generator."""
import os

import fcl
import numpy as np
import pytest
import yaml

from industrial_motion.planning.acm import (AllowedCollisionMatrix, DisabledPair, adjacent_link_pairs, config_dir,
                                            default_acm_path)
from industrial_motion.planning.acm_generation import generate_allowed_collision_matrix
from industrial_motion.planning.collision import CollisionScene, Obstacle, load_scene_yaml
from industrial_motion.errors import InvalidInput
from industrial_motion.model.kinematics.kdl import link_poses_kdl
from industrial_motion.model.robot import load_robot, robot_paths

SCENE_YAML = os.path.join(config_dir(), "scene.yaml")


@pytest.fixture(scope="module")
def model():
    return load_robot(*robot_paths("irb120"))


@pytest.fixture(scope="module")
def ur5():
    return load_robot(*robot_paths("ur5"))


def sphere(name, centre, radius, allowed=()):
    m = np.eye(4)
    m[:3, 3] = centre
    return Obstacle(name, "sphere", (radius,), m, allowed)


def naive_in_collision(scene, model, q):
    """Oracle: every checked pair through FCL, link poses from KDL, no bounding-sphere filter."""
    links = link_poses_kdl(model, q)
    index = {name: i for i, name in enumerate(model.link_names)}
    objs = []
    for s in scene.robot_shapes:
        m = links[index[s.name]] @ s.parent_M_shape
        objs.append((s.name, fcl.CollisionObject(s.fcl_geometry(), fcl.Transform(m[:3, :3], m[:3, 3]))))
    for o in scene.obstacles:
        m = o.base_M_obstacle
        objs.append((o.name, fcl.CollisionObject(o.collision_shape().fcl_geometry(), fcl.Transform(m[:3, :3], m[:3, 3]))))
    obstacle = {o.name: o for o in scene.obstacles}
    for i, (a, oa) in enumerate(objs):
        for b, ob in objs[i + 1:]:
            if a == b or scene.acm.allowed(a, b) or (a in obstacle and b in obstacle):
                continue
            if b in obstacle and a in obstacle[b].allowed_links:
                continue
            if fcl.collide(oa, ob, fcl.CollisionRequest(), fcl.CollisionResult()):
                return True
    return False


def test_batched_in_collision_matches_naive_fcl_with_kdl_link_poses(model):
    scene = CollisionScene.from_config(model, SCENE_YAML)
    scene.add_obstacle(sphere("ball", [0.3, 0.2, 0.4], 0.12))
    rng = np.random.default_rng(7)
    Q = rng.uniform(model.lower, model.upper, size=(1500, 6))
    fast = scene.in_collision_batch(Q)
    slow = np.array([naive_in_collision(scene, model, q) for q in Q])
    assert 50 < fast.sum() < 1450  # both outcomes are exercised
    np.testing.assert_array_equal(fast, slow)
    assert scene.in_collision(Q[int(np.argmax(fast))]) is True
    np.testing.assert_array_equal(scene.in_collision(Q[:20]), fast[:20])


def test_sphere_obstacle_distance_matches_geometry(model):
    # link_1 main cylinder at q = 0: axis z through the origin, radius 0.075, z in [0.1, 0.29]
    scene = CollisionScene(model)
    scene.add_obstacle(sphere("ball", [0.18, 0.0, 0.2], 0.05))
    q = np.zeros(6)
    d, a, b = scene.closest_pair(q)
    assert {a, b} == {"link_1", "ball"}
    assert abs(d - (0.18 - 0.075 - 0.05)) < 1e-6
    assert abs(scene.min_distance(q) - 0.055) < 1e-6
    assert not scene.in_collision(q)
    scene.add_obstacle(sphere("ball", [0.1, 0.0, 0.2], 0.05))  # replaces by name: penetrates by 25 mm
    assert scene.in_collision(q)
    assert abs(scene.min_distance(q) - (-0.025)) < 1e-4
    assert scene.contacts(q) == [type(scene.contacts(q)[0])("link_1", "ball")]
    np.testing.assert_allclose(scene.min_distance(np.zeros((2, 6))), [scene.min_distance(q)] * 2)


def test_obstacles_added_and_removed_at_run_time(model):
    scene = CollisionScene(model)
    q = np.zeros(6)
    tcp = link_poses_kdl(model, q)[-1][:3, 3]
    assert not scene.in_collision(q)
    scene.add_obstacle(sphere("probe", tcp, 0.01))
    assert scene.in_collision(q)
    assert [o.name for o in scene.obstacles] == ["probe"]
    scene.remove_obstacle("probe")
    assert not scene.in_collision(q) and scene.obstacles == ()
    with pytest.raises(InvalidInput, match=r"no obstacle named 'probe' in the scene \(have \[\]\)"):
        scene.remove_obstacle("probe")
    with pytest.raises(InvalidInput, match="obstacle name 'link_3' is a robot link name"):
        scene.add_obstacle(sphere("link_3", tcp, 0.01))


def test_obstacle_allowed_links_are_not_checked(model):
    scene = CollisionScene(model)
    scene.add_obstacle(sphere("pad", [0.0, 0.0, 0.05], 0.05, allowed=("base_link",)))
    assert not scene.in_collision(np.zeros(6))
    scene.add_obstacle(sphere("pad", [0.0, 0.0, 0.05], 0.05))
    assert scene.contacts(np.zeros(6)) == [type(scene.contacts(np.zeros(6))[0])("base_link", "pad")]


def test_adjacent_links_are_allowed_to_touch_by_default_and_collide_without_acm(model):
    scene = CollisionScene(model)
    assert {frozenset((p.link1, p.link2)) for p in scene.acm.pairs} == {
        frozenset(p) for p in adjacent_link_pairs(model, scene.robot_shapes)}
    assert not scene.in_collision(np.zeros(6))
    bare = CollisionScene(model, acm=AllowedCollisionMatrix())
    assert bare.in_collision(np.zeros(6))  # link_1's axis-2 housing overlaps link_2


def test_obstacle_validation_messages():
    with pytest.raises(InvalidInput, match=r"obstacle 'x' shape 'cone' is not one of \('box', 'cylinder', 'sphere'\)"):
        Obstacle("x", "cone", (1.0,), np.eye(4))
    with pytest.raises(InvalidInput, match=r"obstacle 'x' box size \[1.0, 2.0\] must be 3 finite values > 0 m"):
        Obstacle("x", "box", (1.0, 2.0), np.eye(4))
    with pytest.raises(InvalidInput, match=r"obstacle 'x' sphere size \[-1.0\] must be 1 finite values > 0 m"):
        Obstacle("x", "sphere", (-1.0,), np.eye(4))
    with pytest.raises(InvalidInput, match="obstacle 'x' pose must be a finite"):
        Obstacle("x", "sphere", (1.0,), np.full((4, 4), np.nan))
    with pytest.raises(InvalidInput, match="lacks the field 'shape'"):
        Obstacle.from_dict({"name": "x", "size": [1]})


def test_configuration_validation_messages(model):
    scene = CollisionScene(model)
    with pytest.raises(InvalidInput, match="configuration has 5 joint values, the robot has 6"):
        scene.in_collision(np.zeros(5))
    with pytest.raises(InvalidInput, match="configuration contains NaN or inf"):
        scene.in_collision(np.array([0, 0, np.nan, 0, 0, 0]))
    with pytest.raises(InvalidInput, match="motion_resolution must be a finite value > 0 rad, got 0.0"):
        CollisionScene(model, motion_resolution=0.0)
    with pytest.raises(InvalidInput, match="motion check resolution must be a finite value > 0 rad, got -1.0"):
        scene.check_motion(np.zeros(6), np.ones(6), resolution=-1.0)


def test_motion_check_resolution_and_first_collision(model):
    scene = CollisionScene(model)
    q0, q1 = np.zeros(6), np.array([1.0, 0, 0, 0, 0, 0])
    check = scene.check_motion(q0, q1, resolution=0.01)
    assert check.valid and check.states_checked == 101  # ceil(1.0 / 0.01) steps, both ends included
    # a small sphere on the TCP's circle at joint-1 angle 0.62 rad: both ends free, the motion is not
    tcp = link_poses_kdl(model, np.array([0.62, 0, 0, 0, 0, 0]))[-1][:3, 3]
    scene.add_obstacle(sphere("post", tcp, 0.01))
    assert not scene.in_collision(q0) and not scene.in_collision(q1)
    check = scene.check_motion(q0, q1, resolution=0.01)
    assert not check.valid
    assert 0.5 < check.fraction < 0.62 and scene.in_collision(check.q_collision)
    # steps of 0.25 rad (0.5, 0.75) straddle the obstacle's angular width: the resolution is what is promised
    assert scene.check_motion(q0, q1, resolution=0.3).valid
    assert scene.check_path(np.stack([q0, 0.5 * q1, q1, q0])) == 1


def test_batched_path_check_reports_the_segment_and_state_the_per_segment_motion_checks_find(model):
    # Oracle: check_motion on each segment in order (the loop the batched path check replaces).
    scene = CollisionScene(model)
    scene.add_obstacle(sphere("post", link_poses_kdl(model, np.array([0.62, 0, 0, 0, 0, 0]))[-1][:3, 3], 0.02))
    rng = np.random.default_rng(7)
    found = 0
    for _ in range(30):
        Q = np.vstack([np.zeros(6), rng.uniform(-0.3, 0.3, (4, 6)) + [0.6, 0, 0, 0, 0, 0]])
        expected = None
        for k in range(len(Q) - 1):
            check = scene.check_motion(Q[k], Q[k + 1], 0.02)
            if not check.valid:
                expected = (k, check.fraction, check.q_collision)
                break
        hit = scene.path_collision(Q, 0.02)
        if expected is None:
            assert hit is None and scene.check_path(Q, 0.02) is None
            continue
        found += 1
        assert (hit.segment, scene.check_path(Q, 0.02)) == (expected[0], expected[0])
        assert hit.fraction == pytest.approx(expected[1], abs=1e-12)
        np.testing.assert_allclose(hit.q_collision, expected[2], atol=1e-12)
    assert found >= 5  # the draw puts the obstacle on enough of the paths for the comparison to mean something


def test_acm_yaml_round_trip_and_reason_validation(tmp_path):
    acm = AllowedCollisionMatrix([DisabledPair("b", "a", "Never"), DisabledPair("c", "d", "Adjacent")])
    path = tmp_path / "acm.yaml"
    path.write_text(acm.to_yaml({"robot": "x"}))
    loaded = AllowedCollisionMatrix.load(str(path))
    assert loaded.pairs == [DisabledPair("a", "b", "Never"), DisabledPair("c", "d", "Adjacent")]
    assert loaded.allowed("a", "b") and loaded.allowed("b", "a") and not loaded.allowed("a", "c")
    assert yaml.safe_load(path.read_text())["disable_collisions"][0] == {"link1": "a", "link2": "b", "reason": "Never"}
    with pytest.raises(InvalidInput, match=r"ACM reason 'Sometimes' for \(a, b\) is not one of"):
        acm.disable("a", "b", "Sometimes")
    path.write_text("disable_collisions:\n  - {link1: a}\n")
    with pytest.raises(InvalidInput, match="a disable_collisions entry lacks 'link2'"):
        AllowedCollisionMatrix.load(str(path))


def test_generator_classifies_pairs_like_the_setup_assistant(model):
    gen = generate_allowed_collision_matrix(model, samples=1000, seed=3)
    for a, b in adjacent_link_pairs(model, CollisionScene(model).robot_shapes):
        assert gen.acm.reason(a, b) == "Adjacent"
    for pair, count in gen.collision_counts.items():
        reason = gen.acm.reason(*pair)
        if reason in (None, "Adjacent"):
            continue
        if reason == "Never":
            assert count == 0
        elif reason == "Always":
            assert count >= 950
    checked = [p for p, c in gen.collision_counts.items() if not gen.acm.allowed(*p)]
    assert checked and all(0 < gen.collision_counts[p] < 950 for p in checked)


@pytest.mark.parametrize("robot", ["irb120", "ur5"])
def test_committed_collision_matrix_was_sampled_with_10000_configurations(robot):
    path = default_acm_path(robot)
    doc = yaml.safe_load(open(path))
    assert doc["samples"] >= 10000
    m = load_robot(*robot_paths(robot))
    acm = AllowedCollisionMatrix.load(path)
    assert {r.reason for r in acm.pairs} <= {"Adjacent", "Default", "Always", "Never"}
    # the committed file is up to date with the URDF: regenerating with its seed and sample count gives it back
    gen = generate_allowed_collision_matrix(m, samples=doc["samples"], seed=doc["seed"])
    assert gen.acm.pairs == acm.pairs
    # the loaded ACM is what from_config uses
    scene = CollisionScene.from_config(m)
    assert {(p.link1, p.link2) for p in scene.acm.pairs} == {(p.link1, p.link2) for p in acm.pairs}


def test_scene_yaml_loads_table_and_box_and_home_is_free(model):
    scene_doc = load_scene_yaml(SCENE_YAML)
    names = [o.name for o in scene_doc["obstacles"]]
    assert "table" in names and "box" in names
    assert scene_doc["motion_check_resolution"] > 0
    scene = CollisionScene.from_config(model, SCENE_YAML)
    assert scene.motion_resolution == scene_doc["motion_check_resolution"]
    demo = scene_doc["raw"]["demo_ptp"]
    assert not scene.in_collision(np.array(demo["home"]))
    assert not scene.in_collision(np.array(demo["start"]))
    # the table is checked against every link but the base: an arm reaching below the table top collides
    assert scene.in_collision(np.array([0.0, 1.9, 1.2, 0.0, 0.0, 0.0]))


def _cube_stl(path, half, binary):
    """A closed cube of half size ``half`` as 12 triangles."""
    import itertools
    import struct

    v = np.array(list(itertools.product([-half, half], repeat=3)))
    faces = [(0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1), (2, 3, 7), (2, 7, 6),
             (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3)]
    if binary:
        data = b"\0" * 80 + struct.pack("<I", len(faces))
        for f in faces:
            data += struct.pack("<12fH", 0, 0, 0, *v[f[0]], *v[f[1]], *v[f[2]], 0)
        path.write_bytes(data)
    else:
        text = "solid cube\n" + "".join(
            "facet normal 0 0 0\nouter loop\n" + "".join(f"vertex {x} {y} {z}\n" for x, y, z in v[list(f)])
            + "endloop\nendfacet\n" for f in faces) + "endsolid cube\n"
        path.write_text(text)


@pytest.mark.parametrize("binary", [True, False])
def test_stl_mesh_collision_geometry_matches_the_equivalent_box(tmp_path, binary):
    from types import SimpleNamespace

    from industrial_motion.planning.collision import load_stl, robot_collision_shapes
    from industrial_motion.model.urdf import Shape

    path = tmp_path / "cube.stl"
    _cube_stl(path, 0.05, binary)
    vertices, triangles = load_stl(str(path), (2.0, 2.0, 2.0))
    assert vertices.shape == (8, 3) and triangles.shape == (12, 3) and abs(np.max(np.abs(vertices)) - 0.1) < 1e-7
    fake = SimpleNamespace(link_names=("a",), collision={"a": (Shape("mesh", (1.0, 1.0, 1.0), np.eye(4), None,
                                                                      str(path)),)})
    shapes, _ = robot_collision_shapes(fake)
    mesh = fcl.CollisionObject(shapes[0].fcl_geometry())
    box = fcl.CollisionObject(fcl.Box(0.1, 0.1, 0.1))
    ball = fcl.CollisionObject(fcl.Sphere(0.02), fcl.Transform(np.array([0.2, 0.01, 0.0])))
    d_mesh = fcl.distance(mesh, ball, fcl.DistanceRequest(), fcl.DistanceResult())
    d_box = fcl.distance(box, ball, fcl.DistanceRequest(), fcl.DistanceResult())
    assert abs(d_mesh - d_box) < 1e-6 and abs(d_box - 0.13) < 1e-6
    centre, radius = shapes[0].bounding_sphere()
    np.testing.assert_allclose(centre, 0, atol=1e-12)
    assert abs(radius - np.sqrt(3) * 0.05) < 1e-7


def test_unsupported_robot_geometry_is_a_model_error(tmp_path):
    from types import SimpleNamespace

    from industrial_motion.planning.collision import robot_collision_shapes
    from industrial_motion.errors import RobotModelError
    from industrial_motion.model.urdf import Shape

    dae = SimpleNamespace(link_names=("a",), collision={"a": (Shape("mesh", (1, 1, 1), np.eye(4), None, "x.dae"),)})
    with pytest.raises(RobotModelError, match="link 'a' collision mesh 'x.dae': only STL is supported"):
        robot_collision_shapes(dae)
    odd = SimpleNamespace(link_names=("a",), collision={"a": (Shape("capsule", (1, 1), np.eye(4)),)})
    with pytest.raises(RobotModelError, match="link 'a' collision geometry 'capsule' is not supported"):
        robot_collision_shapes(odd)
    with pytest.raises(InvalidInput, match=r"samples must be >= 1, got 0"):
        generate_allowed_collision_matrix(load_robot(*robot_paths("irb120")), samples=0)


def test_allowed_pairs_changed_at_run_time(model):
    scene = CollisionScene(model)
    tcp = link_poses_kdl(model, np.zeros(6))[-1][:3, 3]
    scene.add_obstacle(sphere("tool_stand", tcp, 0.01))
    assert scene.in_collision(np.zeros(6))
    scene.set_allowed("link_6", "tool_stand")
    assert not scene.in_collision(np.zeros(6)) and scene.acm.reason("tool_stand", "link_6") == "User"
    scene.set_allowed("link_6", "tool_stand", allowed=False)
    assert scene.in_collision(np.zeros(6))
