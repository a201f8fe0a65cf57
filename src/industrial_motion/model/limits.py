"""Per-joint limits: one :class:`JointLimits` for the planner, the trajectory server and the hardware.

The values are MoveIt's ``joint_limits.yaml`` semantics (``config/robot.yaml``), which may only
tighten the URDF's: position range, velocity and acceleration per joint. The robot model owns one
(:attr:`industrial_motion.model.robot.RobotModel.limits`); the EtherCAT master takes it reordered
to its bus order (:meth:`JointLimits.reordered`).
"""
from dataclasses import dataclass, field
from typing import Optional, Sequence, Tuple

import numpy as np

from industrial_motion.errors import InvalidInput

#: rad: joint positions within this of a limit count as inside it (float round-off of IK and
#: interpolation); the one tolerance of every position-limit check (inclusive limits).
LIMIT_TOLERANCE = 1e-9


def _vector(name, value, n, default):
    """``value`` as a read-only (n,) float array (``default`` everywhere when None)."""
    arr = np.full(n, default, dtype=float) if value is None else np.array(value, dtype=float).reshape(-1)
    if arr.shape != (n,):
        raise InvalidInput(f"JointLimits.{name} has {arr.shape[0]} values, expected {n} (one per joint)")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True)
class JointLimits:
    """Limits of n joints, all (n,) arrays in the order of ``joint_names``.

    Parameters
    ----------
    max_velocity : (n,) array, rad/s, > 0
    max_acceleration : (n,) array, rad/s², > 0
    lower, upper : (n,) array, rad, optional (default -inf / +inf: no position limit)
    joint_names : sequence of str, optional (default ``joint_1 .. joint_n``)
    max_jerk : (n,) array, rad/s³, > 0, optional (default +inf: no jerk limit)

    Raises
    ------
    InvalidInput
        A value that is not finite (velocity, acceleration) or not positive, lower > upper, sizes
        that differ; the message names the field, the joint and the value.
    """

    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    lower: Optional[np.ndarray] = None
    upper: Optional[np.ndarray] = None
    joint_names: Tuple[str, ...] = field(default=())
    max_jerk: Optional[np.ndarray] = None

    def __post_init__(self):
        n = np.asarray(self.max_velocity).reshape(-1).shape[0]
        names = tuple(self.joint_names) or tuple(f"joint_{j + 1}" for j in range(n))
        if len(names) != n:
            raise InvalidInput(f"JointLimits.joint_names has {len(names)} names for {n} joints")
        object.__setattr__(self, "joint_names", names)
        for name, default in (("max_velocity", None), ("max_acceleration", None), ("lower", -np.inf),
                              ("upper", np.inf), ("max_jerk", np.inf)):
            value = getattr(self, name)
            if default is None and value is None:
                raise InvalidInput(f"JointLimits.{name} is required")
            arr = _vector(name, value, n, default)
            if default is None or name == "max_jerk":
                bad = (~np.isfinite(arr) & (default is None)) | np.isnan(arr) | (arr <= 0.0)
                if np.any(bad):
                    j = int(np.argmax(bad))
                    raise InvalidInput(f"{name}[{j}] = {arr[j]} must be > 0 and finite ({names[j]})")
            elif np.any(np.isnan(arr)):
                j = int(np.argmax(np.isnan(arr)))
                raise InvalidInput(f"{name}[{j}] ({names[j]}) is NaN")
            object.__setattr__(self, name, arr)
        crossed = self.lower > self.upper
        if np.any(crossed):
            j = int(np.argmax(crossed))
            raise InvalidInput(f"lower[{j}] = {self.lower[j]} rad > upper[{j}] = {self.upper[j]} rad ({names[j]})")

    @property
    def dof(self) -> int:
        """Number of joints."""
        return len(self.joint_names)

    def reordered(self, joint_names: Sequence[str]) -> "JointLimits":
        """The limits of ``joint_names`` (a subset or permutation of :attr:`joint_names`), in that order.

        Raises
        ------
        InvalidInput
            A name that is not one of these joints.
        """
        missing = [j for j in joint_names if j not in self.joint_names]
        if missing:
            raise InvalidInput(f"joints {missing} are not among the limited joints {list(self.joint_names)}")
        index = [self.joint_names.index(j) for j in joint_names]
        return JointLimits(self.max_velocity[index], self.max_acceleration[index], self.lower[index],
                           self.upper[index], tuple(joint_names), self.max_jerk[index])

    def scaled(self, velocity_scaling: float, acceleration_scaling: float,
               jerk_scaling: Optional[float] = None) -> "JointLimits":
        """Velocity, acceleration and jerk limits multiplied by the given factors (MoveIt / Pilz scaling;
        the jerk limit scales with ``acceleration_scaling`` unless ``jerk_scaling`` is given)."""
        js = acceleration_scaling if jerk_scaling is None else jerk_scaling
        return JointLimits(self.max_velocity * velocity_scaling, self.max_acceleration * acceleration_scaling,
                           self.lower, self.upper, self.joint_names, self.max_jerk * js)
