"""RobotModel: URDF + config loading, published limits, geometry, and every model error."""

import math
import os

import numpy as np
import pytest

from industrial_motion.errors import InvalidInput, JointLimitViolation, RobotModelError
from industrial_motion.model.limits import LIMIT_TOLERANCE
from industrial_motion.model.robot import (
    PACKAGE_ROOT,
    InvalidRobotConfig,
    MeshNotFound,
    load_robot,
    load_robot_from_xml,
    resolve_mesh_path,
    robot_paths,
)
from industrial_motion.model.urdf import MalformedUrdf, MissingLink, NonSerialRobot, TipNotDownstream

ROBOTS = ("irb120", "ur5")


@pytest.fixture(scope="module", params=ROBOTS)
def model(request):
    return load_robot(*robot_paths(request.param))


def _texts(name):
    import yaml

    urdf_path, config_path = robot_paths(name)
    with open(urdf_path) as f:
        xml = f.read()
    with open(config_path) as f:
        config = yaml.safe_load(f)
    return xml, config


def test_default_robot_is_the_irb120():
    assert robot_paths() == robot_paths("irb120")
    assert load_robot(*robot_paths()).name == "abb_irb120"


def test_unknown_robot_name_is_rejected():
    with pytest.raises(InvalidInput, match="'kuka'"):
        robot_paths("kuka")


def test_model_has_six_joints_from_base_link_to_tool0(model):
    assert model.n_joints == 6
    assert model.base_link == "base_link" and model.tip_link == "tool0"
    assert model.link_names[0] == "base_link" and model.link_names[-1] == "tool0"
    assert len(model.link_names) == len(model.chain_joints) + 1
    assert [j.name for j in model.chain_joints if j.index >= 0] == list(model.joint_names)
    assert model.kdl_chain.getNrOfJoints() == 6
    assert model.kdl_chain.getNrOfSegments() == len(model.chain_joints)


def test_irb120_limits_are_the_abb_published_values():
    m = load_robot(*robot_paths("irb120"))
    deg = math.pi / 180.0
    # ABB product specification IRB 120, "Robot motion"
    np.testing.assert_allclose(m.lower, np.array([-165, -110, -110, -160, -120, -400]) * deg, atol=1e-5)
    np.testing.assert_allclose(m.upper, np.array([165, 110, 70, 160, 120, 400]) * deg, atol=1e-5)
    np.testing.assert_allclose(m.max_velocity, np.array([250, 250, 250, 320, 320, 420]) * deg, atol=1e-5)
    # engineering rule stated in config/robot.yaml: max speed reached in 0.2 s
    np.testing.assert_allclose(m.max_acceleration, m.max_velocity / 0.2, rtol=1e-5)


def test_irb120_dimensions_are_the_abb_published_values():
    from industrial_motion.model.kinematics import fk

    m = load_robot(*robot_paths("irb120"))
    # zero pose: flange at x = 302 + 72 mm, z = 290 + 270 + 70 mm, tool z along +x
    pose = fk(m, np.zeros(6))
    np.testing.assert_allclose(pose[:3, 3], [0.374, 0.0, 0.63], atol=1e-12)
    np.testing.assert_allclose(pose[:3, 2], [1.0, 0.0, 0.0], atol=1e-12)


def test_ur5_limits_are_the_published_values():
    m = load_robot(*robot_paths("ur5"))
    np.testing.assert_allclose(m.lower, -2 * np.pi, atol=1e-5)
    np.testing.assert_allclose(m.upper, 2 * np.pi, atol=1e-5)
    np.testing.assert_allclose(m.max_velocity, np.pi, atol=1e-5)


def test_cartesian_limits_hold_positive_deceleration_from_pilz_negative_form(model):
    _, config = _texts("irb120" if model.name == "abb_irb120" else "ur5")
    c = model.cartesian_limits
    assert config["cartesian_limits"]["max_trans_dec"] < 0
    assert c.max_trans_dec == -config["cartesian_limits"]["max_trans_dec"] > 0
    assert c.max_trans_vel > 0 and c.max_trans_acc > 0 and c.max_rot_vel > 0
    assert model.servo_period == 0.001


def test_model_arrays_are_read_only(model):
    with pytest.raises(ValueError):
        model.lower[0] = 0.0


def test_every_moving_link_has_visual_and_collision_primitives(model):
    for link in model.link_names[:-1]:
        assert model.collision[link], link
        assert model.visual[link], link
        for shape in model.visual[link]:
            assert shape.kind in ("box", "cylinder")
            assert shape.rgba is not None and len(shape.rgba) == 4
    assert model.collision["tool0"] == ()


def _link_collisions(model, q):
    """Pairs of non-adjacent chain links whose collision primitives intersect (FCL)."""
    import fcl

    from industrial_motion.model.kinematics import link_poses

    poses = link_poses(model, q)
    objects = []
    for k, link in enumerate(model.link_names):
        for shape in model.collision[link]:
            if shape.kind == "box":
                geom = fcl.Box(*shape.size)
            elif shape.kind == "cylinder":
                geom = fcl.Cylinder(shape.size[0], shape.size[1])
            else:
                geom = fcl.Sphere(shape.size[0])
            pose = poses[k] @ shape.link_M_shape
            objects.append((k, fcl.CollisionObject(geom, fcl.Transform(pose[:3, :3], pose[:3, 3]))))
    hits = set()
    for a in range(len(objects)):
        for b in range(a + 1, len(objects)):
            ka, oa = objects[a]
            kb, ob = objects[b]
            if abs(ka - kb) <= 1:
                continue  # adjacent links: allowed-collision matrix
            if fcl.collide(oa, ob, fcl.CollisionRequest(), fcl.CollisionResult()):
                hits.add((model.link_names[ka], model.link_names[kb]))
    return hits


def test_collision_geometry_is_free_of_self_collision_in_ordinary_configurations(model):
    deg = math.pi / 180.0
    if model.name == "abb_irb120":
        ordinary = [
            np.zeros(6),
            np.array([0, 30, 30, 0, -60, 0]) * deg,  # pick pose, flange down
            np.array([90, -30, 10, 120, 90, 200]) * deg,
            np.array([0, 0, 70, 0, 120, 0]) * deg,  # forearm folded, wrist at its limit
            np.array([0, 0, 0, 0, 120, 0]) * deg,
            np.array([0, 0, 0, 0, -120, 0]) * deg,
            np.array([-45, 60, -100, -160, 45, 0]) * deg,
        ]
    else:
        ordinary = [
            np.zeros(6),
            np.array([0, -90, 0, -90, 0, 0]) * deg,  # upright
            np.array([0, -90, 90, -90, -90, 0]) * deg,  # ready pose, tool down
            np.array([45, -120, 100, -70, 90, 30]) * deg,
            np.array([0, -45, -90, 0, 90, 0]) * deg,
        ]
    for q in ordinary:
        assert _link_collisions(model, q) == set(), np.round(q / deg)


def test_folding_the_irb120_forearm_onto_the_base_is_detected_as_collision():
    # the primitives are not so small that real contacts disappear: flange pushed into the base
    m = load_robot(*robot_paths("irb120"))
    deg = math.pi / 180.0
    assert _link_collisions(m, np.array([0, 110, 70, 0, 0, 0]) * deg)  # forearm driven down into the column


# ------------------------------------------------------------------------------------ errors


def test_malformed_xml_is_rejected_with_parser_message():
    _, config = _texts("irb120")
    with pytest.raises(MalformedUrdf, match="not well-formed XML"):
        load_robot_from_xml("<robot name='x'><link name='a'></robot>", config)


def test_urdf_violating_schema_is_rejected():
    _, config = _texts("irb120")
    with pytest.raises(MalformedUrdf, match="name"):
        load_robot_from_xml("<robot name='x'><link/></robot>", config)


def test_revolute_joint_without_limit_is_rejected():
    xml, config = _texts("irb120")
    bad = xml.replace('<limit lower="-1.91986" upper="1.91986" velocity="4.36332" effort="0"/>', "", 1)
    with pytest.raises(MalformedUrdf, match="joint_2.*<limit>"):
        load_robot_from_xml(bad, config)


def test_closed_loop_urdf_is_rejected_as_non_serial():
    xml, config = _texts("irb120")
    loop = (
        '<joint name="loop" type="fixed"><parent link="link_4"/><child link="link_2"/></joint></robot>'
    )
    with pytest.raises(NonSerialRobot, match="link_2.*child of joints"):
        load_robot_from_xml(xml.replace("</robot>", loop), config)


def test_movable_branch_off_the_chain_is_rejected_as_non_serial():
    xml, config = _texts("irb120")
    branch = (
        '<link name="side"/><joint name="side_joint" type="revolute"><parent link="link_1"/>'
        '<child link="side"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" velocity="1" effort="0"/>'
        "</joint></robot>"
    )
    with pytest.raises(NonSerialRobot, match="side_joint"):
        load_robot_from_xml(xml.replace("</robot>", branch), config)


def test_fixed_frame_off_the_chain_is_accepted():
    xml, config = _texts("irb120")
    extra = '<link name="base"/><joint name="base_link-base" type="fixed"><parent link="base_link"/><child link="base"/></joint></robot>'
    m = load_robot_from_xml(xml.replace("</robot>", extra), config)
    assert "base" not in m.link_names


def test_missing_base_link_is_reported_with_known_links():
    xml, config = _texts("irb120")
    config = dict(config, planning_group={"base_link": "world", "tip_link": "tool0"})
    with pytest.raises(MissingLink, match="'world'"):
        load_robot_from_xml(xml, config)


def test_joint_naming_an_undefined_link_is_reported():
    xml, config = _texts("irb120")
    bad = xml.replace('<child link="link_6"/>', '<child link="link_six"/>')
    with pytest.raises(MissingLink, match="link_six"):
        load_robot_from_xml(bad, config)


def test_tip_not_downstream_of_base_is_rejected():
    xml, config = _texts("irb120")
    config = dict(config, planning_group={"base_link": "link_3", "tip_link": "link_1"})
    with pytest.raises(TipNotDownstream, match="'link_1'.*'link_3'"):
        load_robot_from_xml(xml, config)


def test_missing_acceleration_limit_is_rejected():
    xml, config = _texts("irb120")
    limits = {k: dict(v) for k, v in config["joint_limits"].items()}
    del limits["joint_3"]["max_acceleration"]
    with pytest.raises(InvalidRobotConfig, match="joint_3.*max_acceleration"):
        load_robot_from_xml(xml, dict(config, joint_limits=limits))


def test_jerk_limits_are_read_and_a_missing_one_is_rejected():
    xml, config = _texts("irb120")
    model = load_robot_from_xml(xml, config)
    np.testing.assert_allclose(model.max_jerk, model.max_acceleration / 0.04, rtol=1e-3)  # config/robot.yaml's rule
    assert model.cartesian_limits.max_trans_jerk == 700.0
    limits = {k: dict(v) for k, v in config["joint_limits"].items()}
    del limits["joint_5"]["max_jerk"]
    with pytest.raises(InvalidRobotConfig, match="joint_5.*max_jerk"):
        load_robot_from_xml(xml, dict(config, joint_limits=limits))
    limits = {k: dict(v) for k, v in config["joint_limits"].items()}
    limits["joint_2"]["max_jerk"] = 0.0
    with pytest.raises(InvalidRobotConfig, match="joint_2.max_jerk = 0.0"):
        load_robot_from_xml(xml, dict(config, joint_limits=limits))


def test_positive_pilz_deceleration_is_rejected():
    xml, config = _texts("irb120")
    cart = dict(config["cartesian_limits"], max_trans_dec=5.0)
    with pytest.raises(InvalidRobotConfig, match="max_trans_dec = 5.0"):
        load_robot_from_xml(xml, dict(config, cartesian_limits=cart))


def test_negative_velocity_limit_is_rejected():
    xml, config = _texts("irb120")
    limits = {k: dict(v) for k, v in config["joint_limits"].items()}
    limits["joint_1"]["max_velocity"] = -1.0
    with pytest.raises(InvalidRobotConfig, match="joint_1.max_velocity = -1.0"):
        load_robot_from_xml(xml, dict(config, joint_limits=limits))


def test_every_model_error_carries_a_moveit_code():
    for cls in (MalformedUrdf, NonSerialRobot, MissingLink, TipNotDownstream, InvalidRobotConfig):
        assert issubclass(cls, RobotModelError)
        assert isinstance(cls.code, int)


def test_check_configuration_rejects_nan_and_wrong_size(model):
    with pytest.raises(InvalidInput, match="not finite"):
        model.check_configuration([0, 0, math.nan, 0, 0, 0])
    with pytest.raises(InvalidInput, match="shape"):
        model.check_configuration([0, 0, 0])


def test_show_robot_prints_both_robots_and_an_exact_round_trip():
    import os
    import re
    import subprocess
    import sys

    from industrial_motion.model.robot import PACKAGE_ROOT

    out = subprocess.run(
        [sys.executable, os.path.join(PACKAGE_ROOT, "scripts", "show_robot")],
        capture_output=True, text=True, timeout=60, check=True,
    ).stdout
    assert "=== abb_irb120" in out and "=== ur5" in out
    errors = re.findall(r"round trip error ([0-9.e+-]+) m, ([0-9.e+-]+) rad", out)
    assert len(errors) == 2
    for dp, dr in errors:
        assert float(dp) < 1e-9 and float(dr) < 1e-9


# --- mesh URIs -----------------------------------------------------------------------------------
def test_this_package_uri_resolves_to_the_package_root_without_ros_package_path(monkeypatch):
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    assert resolve_mesh_path("package://industrial_motion/urdf/irb120.urdf") == \
        os.path.join(PACKAGE_ROOT, "urdf", "irb120.urdf")


def test_other_package_uris_are_searched_on_ros_package_path(tmp_path, monkeypatch):
    pkg = tmp_path / "ws" / "src" / "other_pkg"
    (pkg / "meshes").mkdir(parents=True)
    (pkg / "package.xml").write_text("<package/>")
    (pkg / "meshes" / "link.stl").write_bytes(b"")
    (tmp_path / "elsewhere").mkdir()
    monkeypatch.setenv("ROS_PACKAGE_PATH", os.pathsep.join([str(tmp_path / "elsewhere"), str(tmp_path / "ws")]))
    assert resolve_mesh_path("package://other_pkg/meshes/link.stl") == str(pkg / "meshes" / "link.stl")


def test_unknown_package_and_missing_file_raise_mesh_not_found_naming_the_uri(tmp_path, monkeypatch):
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path))
    with pytest.raises(MeshNotFound, match="'package://no_such_pkg/m.stl'.*'no_such_pkg' not found"):
        resolve_mesh_path("package://no_such_pkg/m.stl")
    with pytest.raises(MeshNotFound, match="'package://industrial_motion/meshes/none.stl': no file"):
        resolve_mesh_path("package://industrial_motion/meshes/none.stl")


def test_file_uris_and_relative_mesh_paths():
    assert resolve_mesh_path("file:///tmp/a.stl") == "/tmp/a.stl"
    assert resolve_mesh_path("m/a.stl", "/robot/urdf") == "/robot/urdf/m/a.stl"
    assert resolve_mesh_path("/abs/a.stl", "/robot/urdf") == "/abs/a.stl"


# --- joint limits --------------------------------------------------------------------------------
class _Beyond(JointLimitViolation):
    pass


def test_clip_to_limits_clips_within_tolerance_and_names_the_first_violation(model):
    q = np.vstack([model.mid_limits(), model.upper + 0.5 * LIMIT_TOLERANCE])
    np.testing.assert_array_equal(model.clip_to_limits(q, _Beyond, str), np.vstack([model.mid_limits(), model.upper]))
    q[1, 2] = model.lower[2] - 10 * LIMIT_TOLERANCE
    with pytest.raises(_Beyond, match=rf"^row 1 {model.joint_names[2]} = .* rad is beyond its lower limit "
                                      rf"{model.lower[2]:.6f} rad$"):
        model.clip_to_limits(q, _Beyond, lambda k: f"row {k}")
