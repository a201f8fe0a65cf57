"""Data at the boundary of the trajectory server's logic: goals as received, setpoint rows, outcomes.

These mirror the control_msgs/FollowJointTrajectory and msg/SetpointChunk fields the ROS glue
converts (``ros/conversions.py``); times are seconds on the controller clock, angles radians.
"""
import enum
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np


@dataclass(frozen=True)
class GoalPoint:
    """One trajectory_msgs/JointTrajectoryPoint as received (not yet validated).

    Attributes
    ----------
    time_from_start : float, s
    positions, velocities, accelerations : tuple of float (velocities/accelerations may be empty)
    """

    time_from_start: float
    positions: Tuple[float, ...]
    velocities: Tuple[float, ...] = ()
    accelerations: Tuple[float, ...] = ()


@dataclass(frozen=True)
class JointToleranceSpec:
    """control_msgs/JointTolerance: 0 = server default, -1 = no tolerance (rad, rad/s, rad/s^2)."""

    name: str
    position: float = 0.0
    velocity: float = 0.0
    acceleration: float = 0.0


@dataclass(frozen=True)
class TrajectoryGoal:
    """A FollowJointTrajectory goal as received (validated by :meth:`TrajectoryExecutor.submit`).

    Attributes
    ----------
    joint_names : tuple of str
    points : tuple of GoalPoint
    start_time : float or None, s on the controller clock (``cycle * period``); None = now
        (header.stamp 0).
    path_tolerance, goal_tolerance : tuple of JointToleranceSpec
    goal_time_tolerance : float, s (0 = server default)
    """

    joint_names: Tuple[str, ...]
    points: Tuple[GoalPoint, ...]
    start_time: Optional[float] = None
    path_tolerance: Tuple[JointToleranceSpec, ...] = ()
    goal_tolerance: Tuple[JointToleranceSpec, ...] = ()
    goal_time_tolerance: float = 0.0


@dataclass(frozen=True)
class SetpointRows:
    """Setpoints for consecutive bus cycles (one SetpointChunk).

    Attributes
    ----------
    trajectory_id : int (0 = hold)
    first_cycle : int
    positions, velocities, accelerations : (M, n) arrays, rad, rad/s, rad/s^2
    """

    trajectory_id: int
    first_cycle: int
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray


class GoalStatus(enum.Enum):
    """Terminal status of a goal (actionlib terminal states)."""

    SUCCEEDED = "succeeded"
    ABORTED = "aborted"
    PREEMPTED = "preempted"


@dataclass(frozen=True)
class GoalOutcome:
    """Result of a goal: actionlib terminal status plus the control_msgs result."""

    goal_id: int
    status: GoalStatus
    error_code: int
    error_string: str


@dataclass(frozen=True)
class ControllerState:
    """Desired and measured state at one cycle (JointTrajectoryControllerState), all (n,)."""

    cycle: int
    desired_position: np.ndarray
    desired_velocity: np.ndarray
    desired_acceleration: np.ndarray
    actual_position: np.ndarray
    actual_velocity: np.ndarray

    @property
    def position_error(self):
        """desired - actual position, rad."""
        return self.desired_position - self.actual_position

    @property
    def velocity_error(self):
        """desired - actual velocity, rad/s."""
        return self.desired_velocity - self.actual_velocity

