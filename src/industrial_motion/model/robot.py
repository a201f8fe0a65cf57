"""URDF + robot configuration -> :class:`RobotModel`, the immutable description every module reads.

The model is built once (Pinocchio's model/data split): the serial chain from the planning
group's base link to its tip link, joint limits (position from the URDF, velocity and
acceleration from ``config/*.yaml`` in MoveIt's ``joint_limits.yaml`` form), Cartesian limits in
the Pilz ``cartesian_limits.yaml`` form, the servo period, the links' visual and collision
primitives, and a PyKDL chain (:func:`industrial_motion.model.kinematics.kdl.kdl_chain_from_joints`).
What the kinematics derives from the chain is computed here too, once: the numpy FK tables
(``fk_tables``) and :class:`~industrial_motion.model.kinematics.derived.DerivedKinematics`
(``derived``: analytic IK, singularity structure, reference manipulability, per-thread KDL solvers).

Frames: ``aMb`` is the pose of frame b in frame a as a (4, 4) homogeneous matrix, metres.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field
from typing import Mapping

import numpy as np
import yaml

from industrial_motion.errors import InvalidInput, RobotModelError
from industrial_motion.model import urdf
from industrial_motion.model.kinematics.derived import DerivedKinematics
from industrial_motion.model.kinematics.fk import build_fk_tables
from industrial_motion.model.kinematics.kdl import kdl_chain_from_joints
from industrial_motion.model.limits import LIMIT_TOLERANCE, JointLimits

#: Directory of this package's repository (urdf/, config/ live there).
PACKAGE_ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), "..", "..", ".."))

#: This catkin package's name (package.xml): ``package://industrial_motion/...`` resolves to PACKAGE_ROOT.
PACKAGE_NAME = "industrial_motion"

#: Robots shipped with the package: name -> (URDF, config) relative to PACKAGE_ROOT.
ROBOTS = {
    "irb120": ("urdf/irb120.urdf", "config/robot.yaml"),
    "ur5": ("urdf/ur5.urdf", "config/ur5.yaml"),
}

#: Tolerance on the norm of a URDF joint axis before normalisation (dimensionless).
AXIS_NORM_TOLERANCE = 1e-9

class MeshNotFound(RobotModelError):
    """A URDF mesh URI names a package that is not found, or a file missing from its package."""


class InvalidRobotConfig(RobotModelError):
    """The robot configuration (YAML) is missing a field or has an out-of-range value."""


@dataclass(frozen=True)
class CartesianLimits:
    """Tool-centre-point limits (Pilz ``cartesian_limits.yaml``); all magnitudes are positive.

    Attributes
    ----------
    max_trans_vel : float, m/s
    max_trans_acc : float, m/s^2
    max_trans_dec : float, m/s^2, magnitude (> 0; Pilz's YAML writes it negative)
    max_rot_vel : float, rad/s
    max_trans_jerk : float, m/s^3 (not in Pilz's file: this project's jerk-limited timing; default inf)
    """

    max_trans_vel: float
    max_trans_acc: float
    max_trans_dec: float
    max_rot_vel: float
    max_trans_jerk: float = math.inf


@dataclass(frozen=True, eq=False)
class RobotModel:
    """Immutable kinematic and limit description of a serial arm.

    Attributes
    ----------
    name : str
    joint_names : tuple of str, the planning group's movable joints from base to tip (n).
    base_link, tip_link : str
    link_names : tuple of str, every link of the chain from base_link to tip_link (L).
    limits : JointLimits, in the order of ``joint_names``; ``lower``, ``upper`` (rad, m for
        prismatic), ``max_velocity`` (rad/s) and ``max_acceleration`` (rad/s^2) read from it.
    cartesian_limits : CartesianLimits
    servo_period : float, s.
    urdf_xml : str, the URDF text.
    config : dict, the parsed robot YAML.
    chain_joints : tuple of ChainJoint, the L - 1 joints between consecutive ``link_names``.
    visual, collision : mapping link name -> tuple of Shape, for every link of the chain.
    kdl_chain : PyKDL.Chain of the same joints (segment i ends in ``link_names[i + 1]``).
    fk_tables : FkTables, the numpy FK constants (derived at construction).
    derived : DerivedKinematics (derived at construction, after ``fk_tables``).
    """

    name: str
    joint_names: tuple
    base_link: str
    tip_link: str
    link_names: tuple
    limits: JointLimits
    cartesian_limits: CartesianLimits
    servo_period: float
    urdf_xml: str = field(repr=False)
    config: dict = field(repr=False)
    chain_joints: tuple = field(repr=False)
    visual: Mapping = field(repr=False)
    collision: Mapping = field(repr=False)
    kdl_chain: object = field(repr=False)
    fk_tables: object = field(init=False, repr=False)
    derived: DerivedKinematics = field(init=False, repr=False)

    def __post_init__(self):
        # frozen: derived fields are set once here; FK first, every other derivation runs FK
        object.__setattr__(self, "fk_tables", build_fk_tables(self.chain_joints))
        object.__setattr__(self, "derived", DerivedKinematics(self))

    @property
    def lower(self) -> np.ndarray:
        """(n,) lower position limits, rad."""
        return self.limits.lower

    @property
    def upper(self) -> np.ndarray:
        """(n,) upper position limits, rad."""
        return self.limits.upper

    @property
    def max_velocity(self) -> np.ndarray:
        """(n,) velocity limits, rad/s."""
        return self.limits.max_velocity

    @property
    def max_acceleration(self) -> np.ndarray:
        """(n,) acceleration limits, rad/s^2."""
        return self.limits.max_acceleration

    @property
    def max_jerk(self) -> np.ndarray:
        """(n,) jerk limits, rad/s^3."""
        return self.limits.max_jerk

    @property
    def n_joints(self) -> int:
        """Number of movable joints n."""
        return len(self.joint_names)

    def mid_limits(self) -> np.ndarray:
        """(n,) array, the middle of each joint's position range."""
        return 0.5 * (self.lower + self.upper)

    def check_configuration(self, q, name: str = "q") -> np.ndarray:
        """Validate a joint vector: shape (n,), finite.  Returns it as a float array.

        Raises
        ------
        InvalidInput
            Wrong size, NaN or inf.
        """
        q = np.asarray(q, dtype=float)
        if q.shape != (self.n_joints,):
            raise InvalidInput(f"{name} has shape {q.shape}, expected ({self.n_joints},) for joints {self.joint_names}")
        if not all(map(math.isfinite, q.tolist())):
            bad = int(np.flatnonzero(~np.isfinite(q))[0])
            raise InvalidInput(f"{name}[{bad}] ({self.joint_names[bad]}) = {q[bad]} is not finite")
        return q

    def clip_to_limits(self, q, error, row_name) -> np.ndarray:
        """Check joint vectors against the position limits; return them clipped onto the limits.

        Values beyond a limit by at most :data:`LIMIT_TOLERANCE` are accepted and clipped.

        Parameters
        ----------
        q : (K, n) array, rad
        error : type
            The exception raised for a joint beyond a limit (a JointLimitViolation subclass carrying
            the MoveIt code of the caller's context).
        row_name : callable
            ``row_name(k)`` -> str naming row k at the start of the message (e.g. "waypoint 3:").

        Returns
        -------
        (K, n) array, rad

        Raises
        ------
        error
            For the first row (then joint) beyond a limit: names the joint, its value and the limit.
        """
        q = np.asarray(q, dtype=float)
        low = q < self.lower - LIMIT_TOLERANCE
        high = q > self.upper + LIMIT_TOLERANCE
        bad = low | high
        if bad.any():
            k, j = np.argwhere(bad)[0]
            side, limit = ("lower", self.lower[j]) if low[k, j] else ("upper", self.upper[j])
            raise error(f"{row_name(k)} {self.joint_names[j]} = {q[k, j]:.6f} rad is beyond its {side} limit "
                        f"{limit:.6f} rad")
        return np.clip(q, self.lower, self.upper)

    def within_limits(self, q, tolerance: float = LIMIT_TOLERANCE) -> np.ndarray:
        """Boolean (...,) array: every joint of q (..., n) within [lower - tol, upper + tol] (inclusive)."""
        q = np.asarray(q, dtype=float)
        return np.all((q >= self.lower - tolerance) & (q <= self.upper + tolerance), axis=-1)


def robot_paths(name: str = "irb120") -> tuple:
    """(urdf_path, config_path) of a robot shipped with the package ("irb120" default, "ur5").

    Raises
    ------
    InvalidInput
        Unknown robot name.
    """
    if name not in ROBOTS:
        raise InvalidInput(f"robot name {name!r} is unknown; known robots: {sorted(ROBOTS)}")
    urdf_rel, config_rel = ROBOTS[name]
    return os.path.join(PACKAGE_ROOT, urdf_rel), os.path.join(PACKAGE_ROOT, config_rel)


def resolve_mesh_path(filename: str, urdf_dir=None) -> str:
    """File path of a URDF mesh ``filename`` (the resource retriever's URI forms).

    * ``package://industrial_motion/rel`` -> ``PACKAGE_ROOT/rel`` (this package, wherever it is checked out);
    * ``package://other/rel`` -> ``<dir>/rel`` for the first directory ``other`` holding a package.xml
      at any depth below an entry of ``ROS_PACKAGE_PATH`` (hidden directories skipped);
    * ``file:///abs`` -> ``/abs``; a relative path -> relative to ``urdf_dir`` (when given).

    Raises
    ------
    MeshNotFound
        A ``package://`` URI whose package is not found, or whose file is missing from the package;
        the message names the URI.
    """
    if filename.startswith("file://"):
        return filename[len("file://"):]
    if filename.startswith("package://"):
        pkg, _, rel = filename[len("package://"):].partition("/")
        root = PACKAGE_ROOT if pkg == PACKAGE_NAME else _find_ros_package(pkg)
        if root is None:
            raise MeshNotFound(f"mesh {filename!r}: package {pkg!r} not found on ROS_PACKAGE_PATH "
                               f"({os.environ.get('ROS_PACKAGE_PATH', '')!r})")
        path = os.path.join(root, rel)
        if not os.path.isfile(path):
            raise MeshNotFound(f"mesh {filename!r}: no file {path!r} in package {pkg!r}")
        return path
    if not os.path.isabs(filename) and urdf_dir:
        return os.path.join(urdf_dir, filename)
    return filename


def _find_ros_package(name: str):
    """Directory of the package ``name`` below the ROS_PACKAGE_PATH entries, or None."""
    for root in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep):
        if not root:
            continue
        for dirpath, dirnames, filenames in os.walk(root):
            if os.path.basename(dirpath) == name and "package.xml" in filenames:
                return dirpath
            dirnames[:] = [d for d in dirnames if not d.startswith(".")]
    return None


def load_robot(urdf_path: str, config_path: str) -> RobotModel:
    """Read a URDF file and a robot YAML file and build the RobotModel.

    Raises
    ------
    RobotModelError
        (or a subclass) when either file is missing or unusable.
    """
    try:
        with open(urdf_path, encoding="utf-8") as f:
            urdf_xml = f.read()
        with open(config_path, encoding="utf-8") as f:
            config = yaml.safe_load(f)
    except OSError as exc:
        raise RobotModelError(f"cannot read robot description: {exc}") from exc
    except yaml.YAMLError as exc:
        raise InvalidRobotConfig(f"config {config_path} is not valid YAML: {exc}") from exc
    return load_robot_from_xml(urdf_xml, config)


def load_robot_by_name(name: str = "irb120") -> RobotModel:
    """Shortcut: ``load_robot(*robot_paths(name))``."""
    return load_robot(*robot_paths(name))


def load_robot_from_xml(urdf_xml: str, config: dict) -> RobotModel:
    """Build the RobotModel from URDF text and the parsed robot configuration.

    Parameters
    ----------
    urdf_xml : str
        URDF document.
    config : dict
        ``planning_group: {base_link, tip_link}``, ``joint_limits: {joint: {max_velocity,
        max_acceleration, ...}}`` (MoveIt joint_limits.yaml form; optional ``has_position_limits``,
        ``min_position``, ``max_position`` override the URDF), ``cartesian_limits`` (Pilz form),
        ``servo_period`` (s).

    Raises
    ------
    MalformedUrdf, NonSerialRobot, MissingLink, TipNotDownstream (industrial_motion.model.urdf), InvalidRobotConfig
    """
    robot = urdf.parse_urdf(urdf_xml)
    if not isinstance(config, dict):
        raise InvalidRobotConfig(f"robot config must be a mapping, got {type(config).__name__}")
    group = _require(config, "planning_group", dict)
    base_link = _require(group, "base_link", str, "planning_group.")
    tip_link = _require(group, "tip_link", str, "planning_group.")

    urdf_joints = urdf.check_tree(robot)
    links = {link.name: link for link in robot.links}
    for role, link in (("base_link", base_link), ("tip_link", tip_link)):
        if link not in links:
            raise urdf.MissingLink(f"planning_group.{role} {link!r} is not a link of URDF robot {robot.name!r}; links: {sorted(links)}")

    chain = urdf.chain_joints(urdf_joints, base_link, tip_link)
    urdf.check_serial(urdf_joints, chain, base_link)

    movable = [j for j in chain if j.type in urdf.MOVABLE_JOINT_TYPES]
    if not movable:
        raise urdf.NonSerialRobot(f"chain {base_link!r} -> {tip_link!r} has no movable joint")
    joint_names = tuple(j.name for j in movable)
    limits = _require(config, "joint_limits", dict)
    lower, upper, vmax, amax, jmax = _joint_limits(movable, limits)

    chain_joints = urdf.chain_joints_of(chain)
    link_names = (base_link,) + tuple(j.child for j in chain)
    visual, collision = urdf.link_shapes(robot, link_names)

    return RobotModel(
        name=str(config.get("robot_name", robot.name)),
        joint_names=joint_names,
        base_link=base_link,
        tip_link=tip_link,
        link_names=link_names,
        limits=JointLimits(vmax, amax, lower, upper, joint_names, jmax),
        cartesian_limits=_cartesian_limits(config),
        servo_period=_servo_period(config),
        urdf_xml=urdf_xml,
        config=config,
        chain_joints=chain_joints,
        visual=visual,
        collision=collision,
        kdl_chain=kdl_chain_from_joints(chain_joints),
    )


def _require(mapping, key, kind, prefix=""):
    if key not in mapping:
        raise InvalidRobotConfig(f"robot config has no field {prefix}{key}")
    value = mapping[key]
    if not isinstance(value, kind):
        raise InvalidRobotConfig(f"robot config field {prefix}{key} = {value!r} is not a {kind.__name__}")
    return value


def _positive(value, what):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
        raise InvalidRobotConfig(f"{what} = {value!r} must be a finite number > 0")
    return float(value)


def _only_tightens(joint, lo, hi):
    """Config position limits [lo, hi] must lie within the URDF's (MoveIt's joint_limits.yaml rule)."""
    if joint.type == "continuous" or joint.limit is None:
        return
    if lo < joint.limit.lower or hi > joint.limit.upper:
        raise InvalidRobotConfig(f"joint_limits.{joint.name} position range [{lo:g}, {hi:g}] rad is outside the URDF "
                                 f"limits [{joint.limit.lower:g}, {joint.limit.upper:g}] rad of joint {joint.name!r}; "
                                 f"joint_limits may only tighten the URDF")


def _joint_limits(movable, limits):
    """Per-joint limits from the config's joint_limits, which may only tighten the URDF's (as MoveIt's)."""
    n = len(movable)
    lower, upper, vmax, amax, jmax = np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.empty(n)
    for i, j in enumerate(movable):
        entry = limits.get(j.name)
        if not isinstance(entry, dict):
            raise InvalidRobotConfig(f"joint_limits has no entry for joint {j.name!r}")
        if entry.get("has_position_limits", False):
            lo = entry.get("min_position")
            hi = entry.get("max_position")
        elif j.type == "continuous":
            raise InvalidRobotConfig(
                f"continuous joint {j.name!r} needs has_position_limits, min_position, max_position in joint_limits"
            )
        else:
            lo, hi = j.limit.lower, j.limit.upper
        if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in (lo, hi)) or not lo < hi:
            raise InvalidRobotConfig(f"joint {j.name!r} position limits [{lo}, {hi}] are not a finite interval lower < upper")
        _only_tightens(j, lo, hi)
        lower[i], upper[i] = lo, hi
        if entry.get("has_velocity_limits", True) is False:
            raise InvalidRobotConfig(f"joint_limits.{j.name}.has_velocity_limits is false; the planner needs a velocity limit")
        if "max_velocity" in entry:
            vmax[i] = _positive(entry["max_velocity"], f"joint_limits.{j.name}.max_velocity")
            urdf_v = j.limit.velocity if j.limit is not None else None
            if urdf_v and vmax[i] > urdf_v:
                raise InvalidRobotConfig(f"joint_limits.{j.name}.max_velocity = {vmax[i]:g} rad/s is above the URDF "
                                         f"velocity limit {urdf_v:g} rad/s of joint {j.name!r}; joint_limits may only "
                                         f"tighten the URDF")
        elif j.limit is not None and j.limit.velocity:
            vmax[i] = _positive(j.limit.velocity, f"URDF joint {j.name!r} limit velocity")
        else:
            raise InvalidRobotConfig(f"joint {j.name!r} has no max_velocity (config) and no URDF velocity limit")
        if entry.get("has_acceleration_limits", True) is False or "max_acceleration" not in entry:
            raise InvalidRobotConfig(f"joint_limits.{j.name} needs has_acceleration_limits: true and max_acceleration")
        amax[i] = _positive(entry["max_acceleration"], f"joint_limits.{j.name}.max_acceleration")
        if entry.get("has_jerk_limits", True) is False or "max_jerk" not in entry:
            raise InvalidRobotConfig(f"joint_limits.{j.name} needs has_jerk_limits: true and max_jerk "
                                     "(the timing is jerk-limited)")
        jmax[i] = _positive(entry["max_jerk"], f"joint_limits.{j.name}.max_jerk")
    return lower, upper, vmax, amax, jmax


def _cartesian_limits(config):
    c = _require(config, "cartesian_limits", dict)
    for key in ("max_trans_vel", "max_trans_acc", "max_trans_dec", "max_rot_vel", "max_trans_jerk"):
        if key not in c:
            raise InvalidRobotConfig(f"robot config has no field cartesian_limits.{key}")
    dec = c["max_trans_dec"]
    if isinstance(dec, bool) or not isinstance(dec, (int, float)) or not math.isfinite(dec) or dec >= 0:
        raise InvalidRobotConfig(f"cartesian_limits.max_trans_dec = {dec!r} must be negative (Pilz cartesian_limits.yaml form)")
    return CartesianLimits(
        max_trans_vel=_positive(c["max_trans_vel"], "cartesian_limits.max_trans_vel"),
        max_trans_acc=_positive(c["max_trans_acc"], "cartesian_limits.max_trans_acc"),
        max_trans_dec=float(-dec),
        max_rot_vel=_positive(c["max_rot_vel"], "cartesian_limits.max_rot_vel"),
        max_trans_jerk=_positive(c["max_trans_jerk"], "cartesian_limits.max_trans_jerk"),
    )


def _servo_period(config):
    if "servo_period" not in config:
        raise InvalidRobotConfig("robot config has no field servo_period")
    return _positive(config["servo_period"], "servo_period")
