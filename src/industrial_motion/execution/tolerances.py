"""Path and goal tolerances of a goal (control_msgs/JointTolerance semantics) and their checks.

Like joint_trajectory_controller's tolerances.h: a goal's JointTolerance lists override the
server defaults per joint (0 = default, -1 = no tolerance); the path tolerance is checked every
update against the desired state of the cycle the hardware played, the goal tolerance after the
trajectory's end within ``goal_time_tolerance``.
"""
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

from industrial_motion.errors import FollowJointTrajectoryErrorCode as Code
from industrial_motion.errors import TrajectoryRejected


@dataclass(frozen=True)
class GoalTolerances:
    """Per-joint tolerances, (n,) arrays (inf = none).

    Attributes
    ----------
    path : rad, position path tolerance
    goal_position : rad, position goal tolerance
    goal_velocity : rad/s, velocity goal tolerance
    goal_time : float, s after the end to reach the goal tolerance
    """

    path: np.ndarray
    goal_position: np.ndarray
    goal_velocity: np.ndarray
    goal_time: float

    @classmethod
    def defaults(cls, n, config):
        """The server's defaults (ControllerConfig) for n joints."""
        return cls(np.full(n, config.path_tolerance), np.full(n, config.goal_tolerance),
                   np.full(n, config.goal_velocity_tolerance), config.goal_time_tolerance)


def _override(value, default):
    """JointTolerance semantics: -1 (any negative) = none, 0 = the default."""
    return np.inf if value < 0 else (value or default)


def tolerances_from_goal(goal, joint_names, config) -> GoalTolerances:
    """Tolerances of a TrajectoryGoal: defaults overridden by its path/goal JointTolerance lists.

    Raises
    ------
    TrajectoryRejected
        INVALID_JOINTS for an unknown joint name, INVALID_GOAL for a non-finite value or a
        negative ``goal_time_tolerance``; the message names the field.
    """
    base = GoalTolerances.defaults(len(joint_names), config)
    path, gpos, gvel = base.path.copy(), base.goal_position.copy(), base.goal_velocity.copy()
    for field_name, specs in (("path_tolerance", goal.path_tolerance), ("goal_tolerance", goal.goal_tolerance)):
        for i, spec in enumerate(specs):
            if spec.name not in joint_names:
                raise TrajectoryRejected(
                    f"{field_name}[{i}].name '{spec.name}' is not a joint of this controller "
                    f"{list(joint_names)}", Code.INVALID_JOINTS)
            j = joint_names.index(spec.name)
            for attr in ("position", "velocity", "acceleration"):
                val = getattr(spec, attr)
                if not math.isfinite(val):
                    raise TrajectoryRejected(f"{field_name}[{i}].{attr} = {val} is not finite", Code.INVALID_GOAL)
            if field_name == "path_tolerance":
                path[j] = _override(spec.position, path[j])
            else:
                gpos[j] = _override(spec.position, gpos[j])
                gvel[j] = _override(spec.velocity, gvel[j])
    if not math.isfinite(goal.goal_time_tolerance) or goal.goal_time_tolerance < 0:
        raise TrajectoryRejected(f"goal_time_tolerance {goal.goal_time_tolerance} s must be finite and >= 0",
                                 Code.INVALID_GOAL)
    gtime = float(goal.goal_time_tolerance) if goal.goal_time_tolerance > 0 else base.goal_time
    return GoalTolerances(path, gpos, gvel, gtime)


def path_violation(desired_position, actual_position, tolerances: GoalTolerances, joint_names,
                   time_from_start) -> Optional[str]:
    """Message naming the joint most beyond its path tolerance (None when all are within)."""
    err = np.abs(desired_position - actual_position)
    bad = err > tolerances.path
    if not np.any(bad):
        return None
    j = int(np.argmax(np.where(bad, err - tolerances.path, -np.inf)))
    return (f"path tolerance violated at t = {time_from_start:.3f} s from the trajectory start: "
            f"{joint_names[j]} position error {err[j]:.6g} rad > path_tolerance {tolerances.path[j]:.6g} rad")


def goal_reached(final_position, actual_position, actual_velocity, tolerances: GoalTolerances) -> bool:
    """True when every joint is within its position and velocity goal tolerance."""
    return bool(np.all(np.abs(final_position - actual_position) <= tolerances.goal_position)
                and np.all(np.abs(actual_velocity) <= tolerances.goal_velocity))


def goal_violation(final_position, actual_position, actual_velocity, tolerances: GoalTolerances,
                   joint_names) -> str:
    """Message for a goal not reached within ``goal_time``: the worst position, else velocity, excess."""
    perr = np.abs(final_position - actual_position)
    verr = np.abs(actual_velocity)
    pex = perr - tolerances.goal_position
    if np.max(pex) > 0:
        j = int(np.argmax(pex))
        what = (f"{joint_names[j]} position error {perr[j]:.6g} rad > goal_tolerance "
                f"{tolerances.goal_position[j]:.6g} rad")
    else:
        j = int(np.argmax(verr - tolerances.goal_velocity))
        what = (f"{joint_names[j]} velocity {verr[j]:.6g} rad/s > goal_tolerance "
                f"{tolerances.goal_velocity[j]:.6g} rad/s")
    return f"goal_time_tolerance {tolerances.goal_time:.3f} s exceeded after the trajectory end: " + what
