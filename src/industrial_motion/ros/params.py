"""Read the robot model and node configuration from the parameter server.

description.launch puts the URDF text on ``robot_description`` and config/robot.yaml on
``robot_config`` (the dict industrial_motion.model.robot.load_robot_from_xml takes).
"""
import dataclasses

import rospy

from industrial_motion.execution.config import ControllerConfig
from industrial_motion.errors import InvalidInput
from industrial_motion.model.robot import load_robot_from_xml


def robot_from_params(description_param="robot_description", config_param="robot_config"):
    """RobotModel built from the parameter server (raises KeyError when a parameter is missing)."""
    return load_robot_from_xml(rospy.get_param(description_param), rospy.get_param(config_param))


def dataclass_from_params(cls, namespace, **overrides):
    """Instance of dataclass ``cls`` whose fields are read from ``namespace`` (defaults when absent).

    A parameter is converted to the type of the field's default (so ``1`` in YAML becomes ``1.0`` for a
    float field); fields without a default, or with a None default, take the parameter as it is.
    """
    values = {}
    for f in dataclasses.fields(cls):
        key = namespace + f.name if namespace.endswith(("~", "/")) or not namespace else f"{namespace}/{f.name}"
        if rospy.has_param(key):
            raw = rospy.get_param(key)
            typed = f.default is not dataclasses.MISSING and f.default is not None
            try:
                values[f.name] = type(f.default)(raw) if typed else raw
            except (TypeError, ValueError):
                raise InvalidInput(f"parameter {key} = {raw!r} is not a {type(f.default).__name__}") from None
    values.update(overrides)
    return cls(**values)


def controller_config_from_params(namespace="~", period=None):
    """ControllerConfig from private parameters (config/controller.yaml loaded by the launch file)."""
    overrides = {} if period is None else {"period": float(period)}
    return dataclass_from_params(ControllerConfig, namespace, **overrides)
