"""Execution logic of the trajectory server (joint_trajectory_controller semantics), without ROS.

:class:`TrajectoryExecutor` turns FollowJointTrajectory goals into bus-cycle setpoints. It owns
no thread and reads no clock: every call gets the current bus cycle, and the controller's time is
``t = cycle * period`` (s). The ROS glue (``scripts/trajectory_server``) maps ROS time to cycles
with the hardware's ``hardware/status`` and streams :class:`SetpointRows` as SetpointChunk
messages with a lookahead.

Semantics (ros_control joint_trajectory_controller, control_msgs/FollowJointTrajectory):

* Validation before any motion, with the control_msgs result code and a message naming the
  field: unknown or duplicate joints (INVALID_JOINTS), sizes that do not match, NaN/inf,
  non-increasing ``time_from_start`` (INVALID_GOAL), every point in the past
  (OLD_HEADER_TIMESTAMP), any sample of the fine interpolation beyond a position, velocity or
  acceleration limit (INVALID_GOAL, with time and joint).
* ``start_time`` None (header.stamp 0) = now; a future start delays the motion; points at or
  before the replacement time are dropped.
* A new goal replaces the running one from the replacement cycle ``c_r = now + start_delay``:
  the fine interpolation is a quintic through the desired state at ``c_r`` (position, velocity,
  acceleration) followed by the goal's remaining points, so position, velocity and acceleration
  are continuous across the switch. Joints the goal does not name hold their desired position.
* Speed scaling ``s`` in [0, 1] (the UR driver's scaled JTC): the trajectory is played in a
  time ``tau`` with ``d tau / dt = s``; the commanded state is

  .. math:: q = p(\\tau),\\quad \\dot q = p'(\\tau)\\,s,\\quad \\ddot q = p''(\\tau)\\,s^2 + p'(\\tau)\\,\\dot s

  and ``s`` follows its target with a constant rate chosen (by a sampled search) so that
  ``|q̈|`` stays within the acceleration limits: velocity is continuous, the path unchanged.
* Cancel, preemption by an empty trajectory, path-tolerance violation and hardware faults stop
  along the current path by ramping ``s`` to 0 with the fastest such rate, then hold.
* Path tolerance is checked every update against the desired state of the measured cycle;
  goal tolerance after the end, within ``goal_time_tolerance``.
"""
import enum
import math
from dataclasses import dataclass
from typing import List, Optional, Tuple

import numpy as np
from scipy.interpolate import CubicSpline as _ScipyCubicSpline

from industrial_motion.errors import FollowJointTrajectoryErrorCode as Code
from industrial_motion.errors import InvalidInput, TrajectoryRejected
from industrial_motion.model.limits import JointLimits
from industrial_motion.timing.spline import QuinticSegments
from industrial_motion.timing.trajectory import LIMIT_CHECK_RTOL

#: s, shortest stop the stop-rate search tries (the fastest stop is limited by accelerations anyway).
STOP_MIN_DURATION = 0.01
#: Ratio between consecutive candidate rates of the rate search (geometric grid, dimensionless).
RATE_SEARCH_RATIO = 0.75
#: Number of candidate rates of the rate search.
RATE_SEARCH_STEPS = 24
#: A state whose speed-scaling factor is below this counts as paused/at rest (dimensionless).
SCALE_AT_REST = 1e-9
#: rad/s; a desired velocity at or below this on every joint is at rest.
DESIRED_VELOCITY_AT_REST = 1e-9
#: rad and rad/s: a goal point at the replacement time that matches the desired state to these is the
#: start of the new motion (its acceleration is kept) instead of being dropped and bridged.
START_POINT_POSITION_TOLERANCE = 1e-3
START_POINT_VELOCITY_TOLERANCE = 1e-2
#: Cycles of generated setpoints kept behind the current cycle (for state queries), count.
HISTORY_BEHIND_CYCLES = 2000


@dataclass(frozen=True)
class ControllerConfig:
    """Parameters of the executor (config/controller.yaml).

    Attributes
    ----------
    period : float, s
        Bus cycle period.
    start_delay : float, s
        Lead between the current cycle and the replacement cycle of a new goal (covers the
        transport of the first chunk to the hardware).
    lookahead : float, s
        Setpoints kept queued in the hardware ahead of the current cycle.
    chunk_duration : float, s
        A new chunk is sent once less than ``lookahead - chunk_duration`` is queued.
    path_tolerance : float, rad
        Default position path tolerance (goal tolerance 0 = this; -1 = none).
    goal_tolerance : float, rad
        Default position goal tolerance.
    goal_velocity_tolerance : float, rad/s
        Default velocity goal tolerance (the joint must also have stopped to this).
    goal_time_tolerance : float, s
        Default time allowed after the trajectory's end to reach the goal tolerance.
    velocity_limit_tolerance, acceleration_limit_tolerance : float
        Relative tolerance of the fine-interpolation limit check at goal validation. Plans of
        motion_planner (sampled at the bus period) pass with 1e-6; a client's sparse waypoints of a
        time-optimal profile make the quintic overshoot its acceleration steps (measured 2-21 % at
        2 ms samples), which these tolerances bound: 2 % velocity, 5 % acceleration by default.
    position_limit_tolerance : float, rad
        Absolute tolerance of the position-limit check.
    max_scaling_rate : float, 1/s
        Fastest change of the speed-scaling factor requested by the user.
    """

    period: float = 0.001
    start_delay: float = 0.01
    lookahead: float = 0.2
    chunk_duration: float = 0.1
    path_tolerance: float = 0.1
    goal_tolerance: float = 0.01
    goal_velocity_tolerance: float = 0.05
    goal_time_tolerance: float = 0.5
    velocity_limit_tolerance: float = 0.02
    acceleration_limit_tolerance: float = 0.05
    position_limit_tolerance: float = 1e-6
    max_scaling_rate: float = 2.0

    def __post_init__(self):
        """Reject a non-finite field, a non-positive period / lookahead / chunk / rate, a negative tolerance.

        Raises
        ------
        InvalidInput
            Names the field, its value and the bound.
        """
        positive = ("period", "lookahead", "chunk_duration", "max_scaling_rate")
        for f in self.__dataclass_fields__:
            value = getattr(self, f)
            if not math.isfinite(value):
                raise InvalidInput(f"controller config {f} = {value} is not finite")
            if f in positive and value <= 0.0:
                raise InvalidInput(f"controller config {f} = {value} must be > 0")
            if f not in positive and value < 0.0:
                raise InvalidInput(f"controller config {f} = {value} must be >= 0")

    @property
    def start_delay_cycles(self):
        """Replacement lead in cycles (>= 1)."""
        return max(1, int(math.ceil(self.start_delay / self.period - 1e-9)))

    @property
    def lookahead_cycles(self):
        """Lookahead in cycles (> start delay)."""
        return max(self.start_delay_cycles + 1, int(round(self.lookahead / self.period)))

    @property
    def chunk_cycles(self):
        """Refill threshold in cycles."""
        return max(1, int(round(self.chunk_duration / self.period)))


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


class _Hold:
    """Constant trajectory (the hold command) with the continuous-trajectory interface."""

    def __init__(self, position, start_time=0.0):
        self.position = np.asarray(position, dtype=float)
        self.start_time = self.end_time = float(start_time)

    def sample_arrays(self, tau):
        m = len(tau)
        z = np.zeros((m, len(self.position)))
        return np.tile(self.position, (m, 1)), z, z.copy()


class _Shifted:
    """A trajectory defined from t = 0 re-anchored at controller time ``offset``."""

    def __init__(self, traj, offset):
        self.traj = traj
        self.offset = float(offset)
        self.start_time = traj.start_time + self.offset
        self.end_time = traj.end_time + self.offset

    def sample_arrays(self, tau):
        s = self.traj.sample(np.asarray(tau, dtype=float) - self.offset)
        return s.positions, s.velocities, s.accelerations


@dataclass
class _Motion:
    """What the executor is playing: a goal's fine interpolation (in tau) or a hold."""

    goal_id: int
    traj: object                      # _Shifted or _Hold
    path_tolerance: np.ndarray        # (n,) rad, inf = none
    goal_tolerance: np.ndarray        # (n,) rad, inf = none
    goal_velocity_tolerance: np.ndarray
    goal_time_tolerance: float        # s
    final_position: np.ndarray
    start_time: float                 # s, controller time the goal's time_from_start counts from
    stopping: bool = False
    stop_outcome: Optional[GoalOutcome] = None   # reported when the stop reaches rest (empty goal)
    end_reached_time: Optional[float] = None
    active: bool = True               # goal still waiting for its outcome


class _History:
    """Generated setpoint rows, row k at cycle ``first + k`` (arrays grown by concatenation)."""

    FIELDS = ("p", "v", "a", "vt", "at", "tau", "s", "ds", "gid")

    def __init__(self, cycle, position):
        n = len(position)
        self.first = int(cycle)
        self.p = np.array([position], dtype=float)
        self.v = np.zeros((1, n))
        self.a = np.zeros((1, n))
        self.vt = np.zeros((1, n))
        self.at = np.zeros((1, n))
        self.tau = np.array([cycle], dtype=float)  # replaced by the controller with cycle * period
        self.s = np.ones(1)
        self.ds = np.zeros(1)
        self.gid = np.zeros(1, dtype=np.int64)

    @property
    def end(self):
        """Cycle of the last row."""
        return self.first + len(self.s) - 1

    def index(self, cycle):
        k = int(cycle) - self.first
        return k if 0 <= k < len(self.s) else None

    def append(self, **rows):
        for name in self.FIELDS:
            setattr(self, name, np.concatenate([getattr(self, name), rows[name]]))

    def truncate_after(self, cycle):
        k = int(cycle) - self.first + 1
        for name in self.FIELDS:
            setattr(self, name, getattr(self, name)[:max(k, 1)])

    def trim_before(self, cycle):
        k = min(int(cycle) - self.first, len(self.s) - 1)
        if k > 0:
            for name in self.FIELDS:
                setattr(self, name, getattr(self, name)[k:])
            self.first += k


def _fill_derivatives(times, positions, velocities, accelerations, starts_at_rest, start_velocity):
    """Complete missing velocities/accelerations of the goal points (K,) for the quintic interpolation.

    The bridge from the current state is not part of this: it is the quintic from the desired state
    to the first point, so a point equal to the held position at the start means no motion before it.

    * Without velocities: those of a C2 cubic spline through the point positions, ending at rest;
      clamped to rest at the first point when the motion starts there from rest (``starts_at_rest``),
      otherwise clamped to ``start_velocity`` ((n,) rad/s) at the first knot (the caller then passes
      the desired state as that knot). One point: at rest.
    * Without accelerations: the spline's (no velocities given) or the central difference of the
      velocities; 0 at a last point at rest.
    """
    k, n = positions.shape
    if velocities is None:
        if k == 1:
            return np.zeros((1, n)), np.zeros((1, n))
        start_bc = (1, np.zeros(n)) if starts_at_rest else (1, np.asarray(start_velocity, dtype=float))
        spline = _ScipyCubicSpline(times, positions, axis=0, bc_type=(start_bc, (1, np.zeros(n))))
        velocities = spline(times, 1)
        velocities[-1] = 0.0  # clamped boundary, exactly
        if starts_at_rest:
            velocities[0] = 0.0
        if accelerations is None:
            accelerations = spline(times, 2)
            accelerations[-1] = 0.0
            if starts_at_rest:
                accelerations[0] = 0.0  # at rest there: nothing moves before the first point
    if accelerations is None:
        accelerations = np.gradient(velocities, times, axis=0) if k > 2 else np.zeros_like(velocities)
        accelerations[-1] = np.where(np.abs(velocities[-1]) <= DESIRED_VELOCITY_AT_REST, 0.0, accelerations[-1])
    return velocities, accelerations


class TrajectoryExecutor:
    """joint_trajectory_controller execution logic on a bus-cycle time base (no ROS, no clock).

    Parameters
    ----------
    joint_names : sequence of str, length n
    limits : JointLimits
    config : ControllerConfig
    cycle : int
        Current bus cycle.
    position : (n,) array, rad
        Current position: the executor starts by holding it.
    """

    def __init__(self, joint_names, limits: JointLimits, config: ControllerConfig, cycle, position):
        self.joint_names = tuple(joint_names)
        self.limits = limits
        self.config = config
        self.period = float(config.period)
        self._next_goal_id = 1
        self._outcomes: List[GoalOutcome] = []
        self._scale_target = 1.0
        self._scale_rate = config.max_scaling_rate
        self._actual = None
        self.reset(cycle, position)

    # ------------------------------------------------------------------ state
    def reset(self, cycle, position):
        """Drop everything planned and hold ``position`` from ``cycle`` (after a hardware stop)."""
        position = np.asarray(position, dtype=float)
        if position.shape != (len(self.joint_names),) or not np.all(np.isfinite(position)):
            raise InvalidInput(f"executor reset position {position.tolist()} must be {len(self.joint_names)} "
                               "finite values, rad")
        self._hist = _History(cycle, position)
        self._hist.tau[:] = cycle * self.period
        self._hist.s[:] = self._scale_target
        self._motion = _Motion(0, _Hold(position, cycle * self.period), *self._default_tolerances(),
                               final_position=position, start_time=cycle * self.period, active=False)
        self._dirty_from = int(cycle) + 1
        self._sent_end = int(cycle) + 1

    def _default_tolerances(self):
        n = len(self.joint_names)
        c = self.config
        return (np.full(n, c.path_tolerance), np.full(n, c.goal_tolerance), np.full(n, c.goal_velocity_tolerance),
                c.goal_time_tolerance)

    @property
    def active_goal_id(self):
        """Id of the goal being executed (0 when none)."""
        return self._motion.goal_id if self._motion.active else 0

    @property
    def speed_scaling(self):
        """Target speed-scaling factor set by the user (0..1)."""
        return self._scale_target

    def desired(self, cycle):
        """Desired (position, velocity, acceleration) at ``cycle``, each (n,), generating rows if needed."""
        self._extend(cycle)
        k = self._hist.index(cycle)
        if k is None:  # before the kept history: the oldest row
            k = 0
        h = self._hist
        return h.p[k].copy(), h.v[k].copy(), h.a[k].copy()

    def take_outcomes(self) -> List[GoalOutcome]:
        """Outcomes reported since the last call (goal results to send)."""
        out, self._outcomes = self._outcomes, []
        return out

    # ------------------------------------------------------------------ goals
    def submit(self, goal: TrajectoryGoal, cycle) -> int:
        """Validate and start ``goal``, replacing the running one from ``cycle + start_delay``.

        Returns
        -------
        int
            The goal id (setpoints carry it as trajectory_id).

        Raises
        ------
        TrajectoryRejected
            With the control_msgs result code; nothing changes.
        """
        c_r = int(cycle) + self.config.start_delay_cycles
        self._extend(c_r)
        k = self._hist.index(c_r)
        h = self._hist
        t_r = c_r * self.period
        index, times, pos, vel, acc = self._validate_fields(goal)
        path_tol, goal_tol, goal_vel_tol, goal_time_tol = self._tolerances(goal)
        gid = self._next_goal_id
        if len(goal.points) == 0:
            # Preemption by an empty trajectory: stop the current motion along its path.
            self._next_goal_id += 1
            self._preempt_active("preempted by an empty trajectory")
            self._start_stop(c_r, GoalOutcome(gid, GoalStatus.SUCCEEDED, Code.SUCCESSFUL,
                                              "stopped along the path (empty trajectory)"))
            self._motion.goal_id = gid
            self._motion.active = True
            return gid
        at_rest = h.s[k] <= SCALE_AT_REST or np.all(np.abs(h.v[k]) <= DESIRED_VELOCITY_AT_REST)
        s_r = self._scale_target if at_rest else h.s[k]
        p_r = h.p[k]
        vt_r = np.zeros_like(p_r) if at_rest else h.vt[k]
        at_r = np.zeros_like(p_r) if at_rest else h.at[k]
        t_goal = t_r if goal.start_time is None else float(goal.start_time)
        t_abs = t_goal + times
        keep = t_abs > t_r + 0.5 * self.period
        # A point at the replacement time that matches the desired state (a planned trajectory that
        # starts where the robot is) starts the motion with its own velocity and acceleration.
        at_start = np.flatnonzero(np.abs(t_abs - t_r) <= 0.5 * self.period)
        if at_start.size and vel is not None:
            i0 = int(at_start[0])
            v_now = vt_r[index] * s_r
            if (np.all(np.abs(pos[i0] - p_r[index]) <= START_POINT_POSITION_TOLERANCE)
                    and np.all(np.abs(vel[i0] - v_now) <= START_POINT_VELOCITY_TOLERANCE)
                    and abs(s_r - 1.0) <= SCALE_AT_REST):
                vt_r = vt_r.copy()
                at_r = at_r.copy()
                vt_r[index] = vel[i0]
                if acc is not None:
                    at_r[index] = acc[i0]
        if not np.any(keep):
            if goal.start_time is None:
                raise TrajectoryRejected(
                    f"trajectory.points: the last time_from_start {times[-1]:.6g} s is not after the start; "
                    "a trajectory needs a point in the future", Code.INVALID_GOAL)
            raise TrajectoryRejected(
                f"trajectory.header.stamp {t_goal:.6f} s: every point ends in the past (last at "
                f"{t_abs[-1]:.6f} s, now {t_r:.6f} s)", Code.OLD_HEADER_TIMESTAMP)
        n = len(self.joint_names)
        m = int(np.sum(keep))
        full_p = np.tile(p_r, (m, 1))
        full_v = np.zeros((m, n))
        full_a = np.zeros((m, n))
        full_p[:, index] = pos[keep]
        ktimes = np.concatenate([[t_r], t_abs[keep]]) - t_r
        if keep[0] and at_rest and np.all(np.abs(pos[0] - p_r[index]) <= START_POINT_POSITION_TOLERANCE):
            # The goal starts where the robot rests: the spline starts at rest at its first point.
            gv, ga = _fill_derivatives(t_abs[keep], pos[keep], None if vel is None else vel[keep],
                                       None if acc is None else acc[keep], True, None)
        else:
            # Moving, or points dropped: the spline starts at the desired state (clamped to its velocity).
            gv, ga = _fill_derivatives(np.concatenate([[t_r], t_abs[keep]]), np.vstack([p_r[index], pos[keep]]),
                                       None if vel is None else np.vstack([vt_r[index], vel[keep]]),
                                       None if acc is None else np.vstack([at_r[index], acc[keep]]), False,
                                       vt_r[index])
            gv, ga = gv[1:], ga[1:]
        full_v[:, index] = gv
        full_a[:, index] = ga
        traj = _Shifted(QuinticSegments.from_arrays(ktimes, np.vstack([p_r, full_p]), np.vstack([vt_r, full_v]),
                                                    np.vstack([at_r, full_a])), t_r)
        self._check_limits(traj, t_r, t_goal)
        # Accepted: switch at c_r.
        self._next_goal_id += 1
        self._preempt_active("preempted by a new goal")
        h.truncate_after(c_r)
        h.s[-1] = s_r
        h.vt[-1] = vt_r
        h.at[-1] = at_r
        h.tau[-1] = t_r
        self._motion = _Motion(gid, traj, path_tol, goal_tol, goal_vel_tol, goal_time_tol,
                               final_position=full_p[-1], start_time=t_goal)
        self._scale_rate = self._feasible_rate(c_r, self._scale_target, self.config.max_scaling_rate)
        self._dirty_from = c_r + 1
        return gid

    def cancel(self, goal_id, cycle):
        """Cancel ``goal_id``: report it preempted and stop along the path from ``cycle + start_delay``."""
        if not self._motion.active or self._motion.goal_id != goal_id:
            return
        self._motion.active = False
        self._outcomes.append(GoalOutcome(goal_id, GoalStatus.PREEMPTED, Code.SUCCESSFUL, "canceled"))
        self._start_stop(int(cycle) + self.config.start_delay_cycles, None)

    def abort(self, cycle, error_code, message):
        """Abort the active goal with ``error_code`` and stop along the path (hardware fault, ...)."""
        if self._motion.active:
            self._motion.active = False
            self._outcomes.append(GoalOutcome(self._motion.goal_id, GoalStatus.ABORTED, error_code, message))
        self._start_stop(int(cycle) + self.config.start_delay_cycles, None)

    def set_speed_scaling(self, value, cycle):
        """Change the speed-scaling target to ``value`` in [0, 1] from ``cycle + start_delay``.

        Raises
        ------
        InvalidInput
            When ``value`` is NaN or outside [0, 1].
        """
        value = float(value)
        if not (0.0 <= value <= 1.0):
            raise InvalidInput(f"speed_scaling {value} must be within [0, 1]")
        self._scale_target = value
        if self._motion.stopping:
            return
        c_r = int(cycle) + self.config.start_delay_cycles
        self._extend(c_r)
        self._hist.truncate_after(c_r)
        self._scale_rate = self._feasible_rate(c_r, value, self.config.max_scaling_rate)
        self._dirty_from = min(self._dirty_from, c_r + 1) if self._dirty_from is not None else c_r + 1

    # ------------------------------------------------------------------ streaming
    def setpoint_rows(self, cycle) -> Optional[SetpointRows]:
        """Rows to send to the hardware now, or None when enough is queued.

        Sends from the replacement cycle after a change (even if that cycle has passed meanwhile:
        the stream stays contiguous), otherwise tops the queue up to ``lookahead`` once less than
        ``lookahead - chunk_duration`` is queued.
        """
        cycle = int(cycle)
        horizon = cycle + self.config.lookahead_cycles
        # The stream stays contiguous even when this call comes late (the replacement cycle already
        # past): the hardware buffer then delays a start from rest or skips the played rows.
        if self._dirty_from is not None:
            first = self._dirty_from
        elif self._sent_end <= horizon - self.config.chunk_cycles:
            first = self._sent_end
        else:
            return None
        first = max(first, cycle - self.config.lookahead_cycles, self._hist.first)
        self._extend(horizon)
        h = self._hist
        k0, k1 = first - h.first, horizon - h.first + 1
        self._dirty_from = None
        self._sent_end = horizon + 1
        gid = int(h.gid[k0])
        return SetpointRows(gid, first, h.p[k0:k1].copy(), h.v[k0:k1].copy(), h.a[k0:k1].copy())

    # ------------------------------------------------------------------ supervision
    def update(self, cycle, actual_position, actual_velocity) -> ControllerState:
        """Check tolerances against the measured state of ``cycle``; returns the controller state.

        Path tolerance violated -> ABORTED PATH_TOLERANCE_VIOLATED and a stop along the path.
        After the end: within goal tolerance -> SUCCEEDED; not within ``goal_time_tolerance``
        after the end -> ABORTED GOAL_TOLERANCE_VIOLATED. Outcomes are queued for
        :meth:`take_outcomes`.
        """
        cycle = int(cycle)
        q = np.asarray(actual_position, dtype=float)
        qd = np.asarray(actual_velocity, dtype=float)
        p, v, a = self.desired(cycle)
        state = ControllerState(cycle, p, v, a, q, qd)
        self._actual = state
        h = self._hist
        k = h.index(cycle)
        mo = self._motion
        t = cycle * self.period
        if mo.stopping:
            if k is not None and h.s[k] <= SCALE_AT_REST and np.all(np.abs(h.v[k]) <= DESIRED_VELOCITY_AT_REST):
                if mo.stop_outcome is not None and mo.active:
                    mo.active = False
                    self._outcomes.append(mo.stop_outcome)
        elif mo.active and k is not None and int(h.gid[k]) == mo.goal_id:
            err = np.abs(p - q)
            bad = err > mo.path_tolerance
            if np.any(bad):
                j = int(np.argmax(np.where(bad, err - mo.path_tolerance, -np.inf)))
                msg = (f"path tolerance violated at t = {t - mo.start_time:.3f} s from the trajectory start: "
                       f"{self.joint_names[j]} position error {err[j]:.6g} rad > path_tolerance "
                       f"{mo.path_tolerance[j]:.6g} rad")
                self.abort(cycle, Code.PATH_TOLERANCE_VIOLATED, msg)
            elif h.tau[k] >= mo.traj.end_time:
                if mo.end_reached_time is None:
                    mo.end_reached_time = t
                perr = np.abs(mo.final_position - q)
                verr = np.abs(qd)
                ok = np.all(perr <= mo.goal_tolerance) and np.all(verr <= mo.goal_velocity_tolerance)
                if ok:
                    mo.active = False
                    self._outcomes.append(GoalOutcome(mo.goal_id, GoalStatus.SUCCEEDED, Code.SUCCESSFUL, ""))
                elif t - mo.end_reached_time > mo.goal_time_tolerance + 1e-9:
                    pex = perr - mo.goal_tolerance
                    vex = verr - mo.goal_velocity_tolerance
                    if np.max(pex) > 0:
                        j = int(np.argmax(pex))
                        what = (f"{self.joint_names[j]} position error {perr[j]:.6g} rad > goal_tolerance "
                                f"{mo.goal_tolerance[j]:.6g} rad")
                    else:
                        j = int(np.argmax(vex))
                        what = (f"{self.joint_names[j]} velocity {verr[j]:.6g} rad/s > goal_tolerance "
                                f"{mo.goal_velocity_tolerance[j]:.6g} rad/s")
                    mo.active = False
                    self._outcomes.append(GoalOutcome(
                        mo.goal_id, GoalStatus.ABORTED, Code.GOAL_TOLERANCE_VIOLATED,
                        f"goal_time_tolerance {mo.goal_time_tolerance:.3f} s exceeded after the trajectory end: "
                        + what))
        h.trim_before(cycle - HISTORY_BEHIND_CYCLES)
        return state

    # ------------------------------------------------------------------ internals
    def _preempt_active(self, reason):
        mo = self._motion
        if mo.active:
            mo.active = False
            self._outcomes.append(GoalOutcome(mo.goal_id, GoalStatus.PREEMPTED, Code.SUCCESSFUL, reason))

    def _start_stop(self, c_r, outcome):
        """Ramp the scaling to 0 from ``c_r`` with the fastest feasible rate (stop along the path)."""
        self._extend(c_r)
        h = self._hist
        h.truncate_after(c_r)
        self._motion.stopping = True
        self._motion.stop_outcome = outcome
        s0 = h.s[-1]
        self._scale_rate = self._feasible_rate(c_r, 0.0, max(s0, SCALE_AT_REST) / STOP_MIN_DURATION)
        self._stop_target = 0.0
        self._dirty_from = c_r + 1 if self._dirty_from is None else min(self._dirty_from, c_r + 1)

    def _target(self):
        return 0.0 if self._motion.stopping else self._scale_target

    def _scale_profile(self, s0, target, rate, m):
        """Scaling factor for m rows after a row with factor s0: constant-rate ramp to target."""
        k = np.arange(1, m + 1)
        step = rate * self.period * k
        s = np.minimum(s0 + step, target) if target >= s0 else np.maximum(s0 - step, target)
        ds = np.diff(np.concatenate([[s0], s])) / self.period
        return s, ds

    def _evaluate(self, traj, tau0, s0, s, ds):
        """Joint states for scaling rows s (m,) after tau0/s0; returns tau, p, v, a, vt, at."""
        tau = tau0 + self.period * np.cumsum(0.5 * (np.concatenate([[s0], s[:-1]]) + s))
        p, vt, at = traj.sample_arrays(tau)
        v = vt * s[:, None]
        a = at * (s * s)[:, None] + vt * ds[:, None]
        return tau, p, v, a, vt, at

    def _extend(self, cycle):
        """Generate rows up to ``cycle`` (inclusive)."""
        h = self._hist
        m = int(cycle) - h.end
        if m <= 0:
            return
        s, ds = self._scale_profile(h.s[-1], self._target(), self._scale_rate, m)
        tau, p, v, a, vt, at = self._evaluate(self._motion.traj, h.tau[-1], h.s[-1], s, ds)
        h.append(p=p, v=v, a=a, vt=vt, at=at, tau=tau, s=s, ds=ds,
                 gid=np.full(m, self._motion.goal_id, dtype=np.int64))

    def _feasible_rate(self, c_r, target, rate_max):
        """Fastest constant scaling rate (<= rate_max) from row c_r to ``target`` within accelerations.

        Candidates form a geometric grid below ``rate_max``; each is evaluated over its whole ramp on
        the bus grid. If none keeps ``|q̈| <= max_acceleration (1 + tol)``, the one with the smallest
        excess is used (a state already beyond the limits cannot be helped by the ramp).
        """
        h = self._hist
        k = h.index(c_r)
        s0, tau0 = h.s[k], h.tau[k]
        if abs(target - s0) <= SCALE_AT_REST:
            return rate_max
        amax = self.limits.max_acceleration * (1.0 + self.config.acceleration_limit_tolerance)
        best, best_excess = rate_max, np.inf
        rate = rate_max
        for _ in range(RATE_SEARCH_STEPS):
            m = int(math.ceil(abs(target - s0) / (rate * self.period))) + 1
            s, ds = self._scale_profile(s0, target, rate, m)
            _, _, _, a, _, _ = self._evaluate(self._motion.traj, tau0, s0, s, ds)
            excess = float(np.max(np.abs(a) / amax))
            if excess <= 1.0:
                return rate
            if excess < best_excess:
                best, best_excess = rate, excess
            rate *= RATE_SEARCH_RATIO
        return best

    def _tolerances(self, goal):
        """Per-joint (n,) path/goal tolerances from the goal's JointTolerance lists (0 = default, -1 = none)."""
        path, gpos, gvel, gtime = self._default_tolerances()
        for field_name, specs in (("path_tolerance", goal.path_tolerance), ("goal_tolerance", goal.goal_tolerance)):
            for i, spec in enumerate(specs):
                if spec.name not in self.joint_names:
                    raise TrajectoryRejected(
                        f"{field_name}[{i}].name '{spec.name}' is not a joint of this controller "
                        f"{list(self.joint_names)}", Code.INVALID_JOINTS)
                j = self.joint_names.index(spec.name)
                for attr in ("position", "velocity", "acceleration"):
                    val = getattr(spec, attr)
                    if not math.isfinite(val):
                        raise TrajectoryRejected(f"{field_name}[{i}].{attr} = {val} is not finite", Code.INVALID_GOAL)
                if field_name == "path_tolerance":
                    path[j] = np.inf if spec.position < 0 else (spec.position or path[j])
                else:
                    gpos[j] = np.inf if spec.position < 0 else (spec.position or gpos[j])
                    gvel[j] = np.inf if spec.velocity < 0 else (spec.velocity or gvel[j])
        if not math.isfinite(goal.goal_time_tolerance) or goal.goal_time_tolerance < 0:
            raise TrajectoryRejected(f"goal_time_tolerance {goal.goal_time_tolerance} s must be finite and >= 0",
                                     Code.INVALID_GOAL)
        if goal.goal_time_tolerance > 0:
            gtime = float(goal.goal_time_tolerance)
        return path, gpos, gvel, gtime

    def _validate_fields(self, goal):
        """Check names, sizes, NaN and times; return (index (m,), times (K,), pos, vel|None, acc|None)."""
        names = list(goal.joint_names)
        if len(goal.points) and not names:
            raise TrajectoryRejected("trajectory.joint_names is empty", Code.INVALID_JOINTS)
        for i, name in enumerate(names):
            if name not in self.joint_names:
                raise TrajectoryRejected(
                    f"trajectory.joint_names[{i}] '{name}' is not a joint of this controller "
                    f"{list(self.joint_names)}", Code.INVALID_JOINTS)
            if names.index(name) != i:
                raise TrajectoryRejected(
                    f"trajectory.joint_names[{i}] '{name}' duplicates joint_names[{names.index(name)}]",
                    Code.INVALID_JOINTS)
        index = np.array([self.joint_names.index(nm) for nm in names], dtype=int)
        m = len(names)
        k = len(goal.points)
        times = np.empty(k)
        pos = np.empty((k, m))
        has_vel = [len(pt.velocities) > 0 for pt in goal.points]
        has_acc = [len(pt.accelerations) > 0 for pt in goal.points]
        if any(has_vel) and not all(has_vel):
            i = has_vel.index(False)
            raise TrajectoryRejected(f"trajectory.points[{i}].velocities is empty while other points have "
                                     "velocities", Code.INVALID_GOAL)
        if any(has_acc) and not all(has_acc):
            i = has_acc.index(False)
            raise TrajectoryRejected(f"trajectory.points[{i}].accelerations is empty while other points have "
                                     "accelerations", Code.INVALID_GOAL)
        vel = np.empty((k, m)) if k and all(has_vel) else None
        acc = np.empty((k, m)) if k and all(has_acc) else None
        for fname, out in (("positions", pos), ("velocities", vel), ("accelerations", acc)):
            if out is None:
                continue
            rows = [getattr(pt, fname) for pt in goal.points]
            sizes = np.fromiter((len(r) for r in rows), dtype=int, count=k)
            if np.any(sizes != m):
                i = int(np.argmax(sizes != m))
                raise TrajectoryRejected(
                    f"trajectory.points[{i}].{fname} has {sizes[i]} values, expected {m} "
                    "(one per trajectory.joint_names)", Code.INVALID_GOAL)
            if k:
                out[:] = np.asarray(rows, dtype=float)
            bad = ~np.isfinite(out)
            if np.any(bad):
                i, j = np.unravel_index(int(np.argmax(bad)), bad.shape)
                raise TrajectoryRejected(
                    f"trajectory.points[{i}].{fname}[{j}] ({names[j]}) = {out[i, j]} is not finite",
                    Code.INVALID_GOAL)
        times[:] = [float(pt.time_from_start) for pt in goal.points]
        bad = ~np.isfinite(times) | (times < 0.0)
        if np.any(bad):
            i = int(np.argmax(bad))
            raise TrajectoryRejected(f"trajectory.points[{i}].time_from_start = {times[i]} s must be finite and "
                                     ">= 0", Code.INVALID_GOAL)
        step = np.diff(times) <= 0.0
        if np.any(step):
            i = int(np.argmax(step)) + 1
            raise TrajectoryRejected(
                f"trajectory.points[{i}].time_from_start = {times[i]:.6g} s is not greater than "
                f"points[{i - 1}].time_from_start = {times[i - 1]:.6g} s", Code.INVALID_GOAL)
        if goal.start_time is not None and not math.isfinite(goal.start_time):
            raise TrajectoryRejected(f"trajectory.header.stamp {goal.start_time} is not finite", Code.INVALID_GOAL)
        return index, times, pos, vel, acc

    def _check_limits(self, traj, t_r, t_goal):
        """Reject when a bus-period sample of ``traj`` is beyond a position/velocity/acceleration limit."""
        tau = np.arange(t_r, traj.end_time + self.period, self.period)
        p, v, a = traj.sample_arrays(tau)
        lim = self.limits
        c = self.config
        checks = (
            ("position", p - lim.upper, lim.upper, p, "upper limit", "rad", c.position_limit_tolerance),
            ("position", lim.lower - p, lim.lower, p, "lower limit", "rad", c.position_limit_tolerance),
            ("velocity", np.abs(v) - lim.max_velocity * (1 + c.velocity_limit_tolerance), lim.max_velocity, v,
             "limit", "rad/s", LIMIT_CHECK_RTOL * lim.max_velocity),
            ("acceleration", np.abs(a) - lim.max_acceleration * (1 + c.acceleration_limit_tolerance),
             lim.max_acceleration, a, "limit", "rad/s^2", LIMIT_CHECK_RTOL * lim.max_acceleration),
        )
        for quantity, excess, limit, values, which, unit, tol in checks:
            bad = excess > tol
            if np.any(bad):
                i, j = np.unravel_index(int(np.argmax(bad)), bad.shape)
                raise TrajectoryRejected(
                    f"trajectory fine interpolation at t = {tau[i] - t_goal:.4f} s from the trajectory start: "
                    f"{self.joint_names[j]} {quantity} {values[i, j]:.6g} {unit} beyond its {which} "
                    f"{limit[j]:.6g} {unit}", Code.INVALID_GOAL)
