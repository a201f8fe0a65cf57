"""Configuration files are checked against each other at load: config/robot.yaml's joint_limits may only
tighten the URDF (MoveIt's rule), and config/ethercat.yaml must give every joint of the robot a drive."""
import copy
import os

import pytest
import yaml

from industrial_motion.ethercat.config import EthercatConfigError, check_drives_cover, load_config
from industrial_motion.model.robot import InvalidRobotConfig, load_robot_from_xml, robot_paths

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
JOINTS = tuple(f"joint_{i}" for i in range(1, 7))


@pytest.fixture(scope="module")
def irb120():
    urdf_path, config_path = robot_paths("irb120")
    with open(urdf_path) as f, open(config_path) as g:
        return f.read(), yaml.safe_load(g)


def with_limit(config, joint, **entry):
    config = copy.deepcopy(config)
    config["joint_limits"][joint].update(entry)
    return config


def test_the_shipped_robot_config_loads(irb120):
    assert load_robot_from_xml(*irb120).joint_names == JOINTS


def test_a_max_velocity_above_the_urdf_is_rejected_naming_joint_and_both_values(irb120):
    xml, config = irb120
    with pytest.raises(InvalidRobotConfig, match=r"joint_limits.joint_4.max_velocity = 6 rad/s is above the URDF "
                                                 r"velocity limit 5.58505 rad/s of joint 'joint_4'"):
        load_robot_from_xml(xml, with_limit(config, "joint_4", max_velocity=6.0))


def test_a_max_velocity_below_the_urdf_tightens_it(irb120):
    xml, config = irb120
    model = load_robot_from_xml(xml, with_limit(config, "joint_4", max_velocity=2.0))
    assert model.max_velocity[3] == 2.0


def test_a_position_range_wider_than_the_urdf_is_rejected(irb120):
    xml, config = irb120
    bad = with_limit(config, "joint_2", has_position_limits=True, min_position=-2.5, max_position=1.0)
    with pytest.raises(InvalidRobotConfig, match=r"joint_limits.joint_2 position range \[-2.5, 1\] rad is outside "
                                                 r"the URDF limits \[-1.91986, 1.91986\]"):
        load_robot_from_xml(xml, bad)
    narrow = with_limit(config, "joint_2", has_position_limits=True, min_position=-1.0, max_position=1.0)
    assert load_robot_from_xml(xml, narrow).limits.lower[1] == -1.0


def write_ethercat(tmp_path, drop_joint=None, rename=None):
    with open(os.path.join(REPO, "config", "ethercat.yaml")) as f:
        raw = yaml.safe_load(f)
    raw["slaves"] = [s for s in raw["slaves"] if s["joint"] != drop_joint]
    if rename:
        raw["slaves"][0]["joint"] = rename
    path = tmp_path / "ethercat.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def test_the_shipped_ethercat_config_drives_every_joint(tmp_path):
    assert load_config(write_ethercat(tmp_path), joint_names=JOINTS).joint_names == JOINTS


def test_an_ethercat_config_driving_5_of_6_joints_is_refused_naming_the_joint_without_a_drive(tmp_path):
    with pytest.raises(EthercatConfigError, match="joint 'joint_5' of the robot has no drive"):
        load_config(write_ethercat(tmp_path, drop_joint="joint_5"), joint_names=JOINTS)


def test_a_drive_for_a_joint_the_robot_lacks_is_refused(tmp_path):
    config = load_config(write_ethercat(tmp_path, drop_joint="joint_6", rename="wrist_9"))
    with pytest.raises(EthercatConfigError, match="joint 'joint_1' of the robot has no drive"):
        check_drives_cover(config, JOINTS)
    with pytest.raises(EthercatConfigError, match=r"slaves\[0\].joint = 'wrist_9' is not a joint of the robot"):
        check_drives_cover(config, JOINTS[1:5])
