"""Execution logic of the trajectory server (joint_trajectory_controller semantics), without ROS.

:class:`TrajectoryExecutor` turns FollowJointTrajectory goals into bus-cycle setpoints. It owns
no thread and reads no clock: every call gets the current *bus cycle* (the hardware's counter,
the one clock of execution). Rows are written for stream cycles (``SetpointRows.first_cycle``);
the hardware reports where each trajectory really started (:meth:`note_start`) and
:class:`~industrial_motion.execution.timebase.StreamClock` maps bus cycles to the rows played, so
a late delivery delays a start and never shows as a tracking error.

Semantics (ros_control joint_trajectory_controller, control_msgs/FollowJointTrajectory):

* Validation (:mod:`~industrial_motion.execution.validation`) before any motion and before the
  clock is read; the fine interpolation is checked against the limits with the bridge from the
  current state.
* ``start_time`` None (header.stamp 0) = now; a future start delays the motion; points at or
  before the replacement time are dropped.
* A new goal replaces the running one from the replacement cycle ``now + lead`` (the lead grows
  with the delivery lateness the hardware reports): the fine interpolation is a quintic through
  the desired state there (position, velocity, acceleration) followed by the goal's remaining
  points. Joints the goal does not name hold their desired position.
* Speed scaling ``s`` in [0, 1] (the UR driver's scaled JTC): the trajectory is played in a time
  ``tau`` with ``d tau / dt = s``; ``s`` follows an S-curve (:mod:`~industrial_motion.execution.stop`)
  so joint accelerations are continuous and jerks bounded, the path unchanged.
* Cancel, preemption by an empty trajectory, path-tolerance violation and hardware faults stop
  along the current path (``s -> 0`` within the acceleration and jerk limits), then hold.
* Path tolerance is checked every update against the desired state of the row the hardware
  played at the measured cycle; goal tolerance after the end, within ``goal_time_tolerance``.
"""
import contextlib
from dataclasses import dataclass
from typing import Callable, List, Optional

import numpy as np

from industrial_motion.errors import FollowJointTrajectoryErrorCode as Code
from industrial_motion.errors import InvalidInput, TrajectoryRejected
from industrial_motion.execution.config import ControllerConfig
from industrial_motion.execution.goal import ControllerState, GoalOutcome, GoalStatus, SetpointRows, TrajectoryGoal
from industrial_motion.execution.history import SetpointHistory
from industrial_motion.execution.stop import ScalingProfile, feasible_profile
from industrial_motion.execution.timebase import StreamClock
from industrial_motion.execution.tolerances import GoalTolerances, goal_reached, goal_violation, path_violation
from industrial_motion.execution.validation import (ValidatedGoal, check_fine_interpolation, fill_derivatives,
                                                    validate_goal)
from industrial_motion.model.limits import JointLimits
from industrial_motion.timing.spline import QuinticSegments

#: s, shortest stop tried (the fastest stop is limited by the accelerations and jerks anyway).
STOP_MIN_DURATION = 0.01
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
#: A goal is built again from a later replacement cycle when the clock, read after building it,
#: is this close to the replacement cycle (cycles): its first rows could not arrive in time.
REBUILD_MARGIN_CYCLES = 2
#: Builds of a goal tried before it is rejected (each from a cycle later by the time the last one took).
MAX_BUILDS = 4


class _Hold:
    """Constant trajectory (the hold command): ``sample_path`` returns p and zero derivatives."""

    def __init__(self, position, start_time=0.0):
        self.position = np.asarray(position, dtype=float)
        self.start_time = self.end_time = float(start_time)

    def sample_path(self, tau):
        m = len(tau)
        z = np.zeros((m, len(self.position)))
        return np.tile(self.position, (m, 1)), z, z.copy(), z.copy()


class _Shifted:
    """A trajectory defined from t = 0 re-anchored at controller time ``offset``."""

    def __init__(self, traj, offset):
        self.traj = traj
        self.offset = float(offset)
        self.start_time = traj.start_time + self.offset
        self.end_time = traj.end_time + self.offset

    def sample_path(self, tau):
        s = self.traj.sample(np.asarray(tau, dtype=float) - self.offset)
        return s.positions, s.velocities, s.accelerations, s.jerks


@dataclass
class _Motion:
    """What the executor is playing: a goal's fine interpolation (in tau) or a hold."""

    goal_id: int
    traj: object                      # _Shifted or _Hold
    tolerances: GoalTolerances
    final_position: np.ndarray
    start_time: float                 # s, controller time the goal's time_from_start counts from
    stopping: bool = False
    stop_outcome: Optional[GoalOutcome] = None   # reported when the stop reaches rest (empty goal)
    end_reached_time: Optional[float] = None
    active: bool = True               # goal still waiting for its outcome
    first_cycle: Optional[int] = None  # stream cycle of the goal's first row (None: a hold)


@dataclass(frozen=True)
class _Scaling:
    """The speed-scaling profile in force: anchored at stream cycle ``cycle`` and path time ``tau``."""

    cycle: int
    tau: float
    profile: ScalingProfile


@dataclass(frozen=True)
class _Bridge:
    """Desired state at the replacement cycle in path time (rad, rad/s per tau, rad/s^2 per tau^2)."""

    cycle: int
    time: float            # s, controller time of the cycle
    position: np.ndarray
    path_velocity: np.ndarray
    path_acceleration: np.ndarray
    scale: float
    scale_rate: float
    at_rest: bool


class TrajectoryExecutor:
    """joint_trajectory_controller execution logic on the bus-cycle time base (no ROS, no clock).

    Parameters
    ----------
    joint_names : sequence of str, length n
    limits : JointLimits
    config : ControllerConfig
    cycle : int
        Current bus cycle.
    position : (n,) array, rad
        Current position: the executor starts by holding it.
    first_goal_id : int
        Id of the first goal (> 0). Ids identify trajectories in the hardware's start reports, so
        a restarted server must not reuse the ids of its predecessor.
    """

    def __init__(self, joint_names, limits: JointLimits, config: ControllerConfig, cycle, position,
                 first_goal_id=1):
        self.joint_names = tuple(joint_names)
        self.limits = limits
        self.config = config
        self.period = float(config.period)
        self.clock = StreamClock()
        self._next_goal_id = int(first_goal_id)
        self._outcomes: List[GoalOutcome] = []
        self._scale_target = 1.0
        self._delivery_margin_min = None
        self._revision = 0  # counts changes of what is planned (a build started before one is stale)
        self.reset(cycle, position)

    # ------------------------------------------------------------------ state
    def reset(self, cycle, position):
        """Drop everything planned and hold ``position`` from bus ``cycle`` (after a hardware stop)."""
        position = np.asarray(position, dtype=float)
        if position.shape != (len(self.joint_names),) or not np.all(np.isfinite(position)):
            raise InvalidInput(f"executor reset position {position.tolist()} must be {len(self.joint_names)} "
                               "finite values, rad")
        stream = self.clock.stream_now(cycle)
        t = stream * self.period
        self._hist = SetpointHistory(stream, position, t, self._scale_target)
        self._scaling = _Scaling(stream, t, ScalingProfile.constant(self._scale_target))
        self._motion = _Motion(0, _Hold(position, t), GoalTolerances.defaults(len(self.joint_names), self.config),
                               final_position=position, start_time=t, active=False)
        self._dirty_from = stream + 1
        self._sent_end = stream + 1
        self._revision += 1

    @property
    def active_goal_id(self):
        """Id of the goal being executed (0 when none)."""
        return self._motion.goal_id if self._motion.active else 0

    @property
    def speed_scaling(self):
        """Target speed-scaling factor set by the user (0..1)."""
        return self._scale_target

    @property
    def replacement_lead_cycles(self):
        """Cycles between now and the replacement cycle of a new goal (grows with reported lateness)."""
        return self.config.replacement_lead_cycles(self._delivery_margin_min)

    def note_start(self, trajectory_id, first_cycle, played_cycle):
        """The hardware played row 0 of ``trajectory_id`` (asked for stream ``first_cycle``) at bus
        ``played_cycle`` (HardwareStatus.started_*)."""
        self.clock.record_start(trajectory_id, first_cycle, played_cycle)

    def note_cycle_offset(self, cycle, offset):
        """The hardware's cycle offset (HardwareStatus.cycle_offset) at bus ``cycle``, after its starts."""
        self.clock.record_offset(cycle, offset)

    def note_delivery_margin(self, margin_min):
        """Lowest delivery margin the hardware measured (cycles between a chunk's arrival and its
        first row's play, < 0 late): the replacement lead covers it."""
        self._delivery_margin_min = None if margin_min is None else int(margin_min)

    def _played(self, cycle):
        """The stream cycle the hardware played at bus ``cycle`` (PlayedCycle)."""
        def trajectory_of_row(stream):
            self._extend(stream)
            k = self._hist.index(stream)
            return self._hist.gid[k] if k is not None else self._hist.gid[0]
        return self.clock.played(cycle, trajectory_of_row)

    def desired(self, cycle):
        """Desired (position, velocity, acceleration) at bus ``cycle``, each (n,)."""
        return self._desired_at(self._played(cycle).stream_cycle)

    def _desired_at(self, stream):
        self._extend(stream)
        k = self._hist.index(stream)
        k = 0 if k is None else k  # before the kept history: the oldest row
        h = self._hist
        return h.p[k].copy(), h.v[k].copy(), h.a[k].copy()

    def take_outcomes(self) -> List[GoalOutcome]:
        """Outcomes reported since the last call (goal results to send)."""
        out, self._outcomes = self._outcomes, []
        return out

    # ------------------------------------------------------------------ goals
    def validate(self, goal: TrajectoryGoal) -> ValidatedGoal:
        """Check every field of ``goal`` (no clock needed; see :func:`validate_goal`)."""
        return validate_goal(goal, self.joint_names, self.config)

    def submit(self, goal: TrajectoryGoal, cycle) -> int:
        """:meth:`validate` then :meth:`start` at bus ``cycle``; returns the goal id."""
        return self.start(self.validate(goal), lambda: cycle)

    def start(self, goal: ValidatedGoal, now: Callable[[], int], lock=None,
              on_commit: Optional[Callable[[int], None]] = None) -> int:
        """Start a validated goal, replacing the running one from ``now() + lead``.

        ``now`` returns the current bus cycle. ``lock`` (a context manager, e.g. the node's lock)
        is held while the executor's state is read or changed and released while the goal's fine
        interpolation is built and checked (long for a long goal): supervision and refills go on
        meanwhile. The build is committed only if nothing changed meanwhile and, for a replacement
        while moving, its first cycle is still ahead of the clock read after the build; otherwise
        it is redone from a cycle later by the time the build took (the stream never starts in
        the past; a late start from rest is delayed by the hardware instead).

        ``on_commit(goal_id)`` is called with ``lock`` still held, right after the goal took over:
        the caller registers the goal there, before any other holder of the lock can take the
        goal's outcome (:meth:`take_outcomes`), however quickly the goal ends.

        Returns
        -------
        int
            The goal id (setpoints carry it as trajectory_id).

        Raises
        ------
        TrajectoryRejected
            With the control_msgs result code; nothing changes.
        """
        lock = contextlib.nullcontext() if lock is None else lock
        extra = 0
        for _ in range(MAX_BUILDS):
            with lock:
                stream_now = self.clock.stream_now(now())
                if goal.empty:
                    return self._committed(self._stop_for_empty_goal(stream_now + self.replacement_lead_cycles),
                                           on_commit)
                bridge = self._replacement_bridge(stream_now, extra)
                revision = self._revision
            traj, final_position, t_goal = self._goal_trajectory(goal, bridge)
            check_fine_interpolation(traj.traj, 0.0, t_goal - bridge.time, self.limits, self.config,
                                     self.joint_names)
            with lock:
                stream_after = self.clock.stream_now(now())
                late = stream_after + REBUILD_MARGIN_CYCLES - bridge.cycle
                if revision == self._revision and (late <= 0 or bridge.at_rest):
                    return self._committed(self._commit(goal, bridge, traj, final_position, t_goal), on_commit)
            extra += max(late, 0) + (stream_after - stream_now)
        raise TrajectoryRejected(
            f"trajectory: its fine interpolation took longer to build than the replacement lead {MAX_BUILDS} times "
            f"(last build {(stream_after - stream_now) * self.period:.3f} s); nothing changed", Code.INVALID_GOAL)

    @staticmethod
    def _committed(goal_id, on_commit):
        if on_commit is not None:
            on_commit(goal_id)
        return goal_id

    def _commit(self, goal: ValidatedGoal, bridge: _Bridge, traj, final_position, t_goal) -> int:
        """Switch to a built goal at ``bridge.cycle``; returns its id."""
        gid = self._next_goal_id
        self._next_goal_id += 1
        self._preempt_active("preempted by a new goal")
        h = self._hist
        h.truncate_after(bridge.cycle)
        h.vt[-1], h.at[-1], h.tau[-1] = bridge.path_velocity, bridge.path_acceleration, bridge.time
        h.s[-1], h.ds[-1] = bridge.scale, bridge.scale_rate
        self._motion = _Motion(gid, traj, goal.tolerances, final_position=final_position, start_time=t_goal,
                               first_cycle=bridge.cycle)
        self._start_scaling(bridge.cycle, self._scale_target, self.config.max_scaling_rate,
                            self.config.max_scaling_acceleration)
        return gid

    def _replacement_bridge(self, stream_now, extra) -> _Bridge:
        """Bridge of a new goal: ``start_delay`` ahead from rest (a late first chunk only delays the
        start), the delivery-adapted lead ahead while moving (a replacement must arrive in time)."""
        bridge = self._bridge(stream_now + self.config.start_delay_cycles + extra)
        if bridge.at_rest:
            return bridge
        return self._bridge(stream_now + max(self.replacement_lead_cycles, self.config.start_delay_cycles) + extra)

    def _bridge(self, cycle) -> _Bridge:
        """Desired state at stream ``cycle`` that a new goal starts from; never before the oldest row
        kept (a late start from rest raises the hardware's cycle offset, which moves the stream
        clock back: the start is then delayed to that row, not made from a row already dropped)."""
        h = self._hist
        cycle = max(int(cycle), h.first)
        self._extend(cycle)
        k = h.index(cycle)
        at_rest = bool(h.s[k] <= SCALE_AT_REST or np.all(np.abs(h.v[k]) <= DESIRED_VELOCITY_AT_REST))
        zero = np.zeros_like(h.p[k])
        if at_rest:
            return _Bridge(cycle, cycle * self.period, h.p[k].copy(), zero, zero.copy(), self._scale_target, 0.0, True)
        return _Bridge(cycle, cycle * self.period, h.p[k].copy(), h.vt[k].copy(), h.at[k].copy(), float(h.s[k]),
                       float(h.ds[k]), False)

    def _goal_trajectory(self, goal: ValidatedGoal, bridge: _Bridge):
        """Fine interpolation of ``goal`` from ``bridge``: (trajectory, final position (n,), t_goal s).

        Raises TrajectoryRejected (OLD_HEADER_TIMESTAMP / INVALID_GOAL) when no point is in the future.
        """
        index, times = goal.joint_index, goal.times
        t_goal = bridge.time if goal.start_time is None else goal.start_time
        t_abs = t_goal + times
        keep = t_abs > bridge.time + 0.5 * self.period
        if not np.any(keep):
            if goal.start_time is None:
                raise TrajectoryRejected(
                    f"trajectory.points: the last time_from_start {times[-1]:.6g} s is not after the start; "
                    "a trajectory needs a point in the future", Code.INVALID_GOAL)
            raise TrajectoryRejected(
                f"trajectory.header.stamp {t_goal:.6f} s: every point ends in the past (last at "
                f"{t_abs[-1]:.6f} s, now {bridge.time:.6f} s)", Code.OLD_HEADER_TIMESTAMP)
        start_velocity, start_acceleration = self._start_point_derivatives(goal, bridge, t_abs)
        pos = goal.positions[keep]
        vel = None if goal.velocities is None else goal.velocities[keep]
        acc = None if goal.accelerations is None else goal.accelerations[keep]
        if keep[0] and bridge.at_rest and np.all(np.abs(pos[0] - bridge.position[index])
                                                 <= START_POINT_POSITION_TOLERANCE):
            # The goal starts where the robot rests: the spline starts at rest at its first point.
            goal_vel, goal_acc = fill_derivatives(t_abs[keep], pos, vel, acc, True, None)
        else:
            # Moving, or points dropped: the spline starts at the desired state (clamped to its velocity).
            goal_vel, goal_acc = fill_derivatives(
                np.concatenate([[bridge.time], t_abs[keep]]), np.vstack([bridge.position[index], pos]),
                None if vel is None else np.vstack([start_velocity[index], vel]),
                None if acc is None else np.vstack([start_acceleration[index], acc]), False, start_velocity[index])
            goal_vel, goal_acc = goal_vel[1:], goal_acc[1:]
        m, n = int(np.sum(keep)), len(self.joint_names)
        knot_p = np.tile(bridge.position, (m + 1, 1))
        knot_v = np.zeros((m + 1, n))
        knot_a = np.zeros((m + 1, n))
        knot_p[1:, index], knot_v[1:, index], knot_a[1:, index] = pos, goal_vel, goal_acc
        knot_v[0], knot_a[0] = start_velocity, start_acceleration
        knot_times = np.concatenate([[0.0], t_abs[keep] - bridge.time])
        traj = _Shifted(QuinticSegments.from_arrays(knot_times, knot_p, knot_v, knot_a), bridge.time)
        return traj, knot_p[-1], t_goal

    def _start_point_derivatives(self, goal: ValidatedGoal, bridge: _Bridge, t_abs):
        """Path velocity/acceleration (n,) the interpolation starts with at the bridge.

        A goal point at the replacement time that matches the desired state (a planned trajectory
        that starts where the robot is) starts the motion with its own velocity and acceleration.
        """
        velocity, acceleration = bridge.path_velocity.copy(), bridge.path_acceleration.copy()
        at_start = np.flatnonzero(np.abs(t_abs - bridge.time) <= 0.5 * self.period)
        if at_start.size and goal.velocities is not None and abs(bridge.scale - 1.0) <= SCALE_AT_REST:
            i0, index = int(at_start[0]), goal.joint_index
            if (np.all(np.abs(goal.positions[i0] - bridge.position[index]) <= START_POINT_POSITION_TOLERANCE)
                    and np.all(np.abs(goal.velocities[i0] - velocity[index] * bridge.scale)
                               <= START_POINT_VELOCITY_TOLERANCE)):
                velocity[index] = goal.velocities[i0]
                if goal.accelerations is not None:
                    acceleration[index] = goal.accelerations[i0]
        return velocity, acceleration

    def _stop_for_empty_goal(self, cycle):
        """Preemption by an empty trajectory: stop the current motion along its path from ``cycle``."""
        gid = self._next_goal_id
        self._next_goal_id += 1
        self._preempt_active("preempted by an empty trajectory")
        self._start_stop(cycle, GoalOutcome(gid, GoalStatus.SUCCEEDED, Code.SUCCESSFUL,
                                            "stopped along the path (empty trajectory)"))
        self._motion.goal_id = gid
        self._motion.active = True
        self._motion.first_cycle = cycle
        return gid

    def cancel(self, goal_id, cycle):
        """Cancel ``goal_id``: report it preempted and stop along the path from bus ``cycle`` + lead."""
        if not self._motion.active or self._motion.goal_id != goal_id:
            return
        self._motion.active = False
        self._outcomes.append(GoalOutcome(goal_id, GoalStatus.PREEMPTED, Code.SUCCESSFUL, "canceled"))
        self._start_stop(self.clock.stream_now(cycle) + self.replacement_lead_cycles, None)

    def abort(self, cycle, error_code, message):
        """Abort the active goal with ``error_code`` and stop along the path (hardware fault, ...)."""
        if self._motion.active:
            self._motion.active = False
            self._outcomes.append(GoalOutcome(self._motion.goal_id, GoalStatus.ABORTED, error_code, message))
        self._start_stop(self.clock.stream_now(cycle) + self.replacement_lead_cycles, None)

    def set_speed_scaling(self, value, cycle):
        """Change the speed-scaling target to ``value`` in [0, 1] from bus ``cycle`` + lead.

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
        self._start_scaling(self.clock.stream_now(cycle) + self.replacement_lead_cycles, value,
                            self.config.max_scaling_rate, self.config.max_scaling_acceleration)

    # ------------------------------------------------------------------ streaming
    def setpoint_rows(self, cycle) -> Optional[SetpointRows]:
        """Rows to send to the hardware now (bus ``cycle``), or None when enough is queued.

        Sends from the replacement cycle after a change (even if that cycle has passed meanwhile:
        the stream stays contiguous and the hardware delays a start from rest), otherwise tops the
        queue up to ``lookahead`` once less than ``lookahead - chunk_duration`` is queued.
        """
        cycle = self.clock.stream_now(cycle)
        horizon = cycle + self.config.lookahead_cycles
        if self._dirty_from is not None:
            # from the change however late (a start from rest the hardware delays; cutting it at the
            # lookahead made it start moving, a step), as far back as the history reaches
            first = max(self._dirty_from, self._hist.first)
        elif self._sent_end <= horizon - self.config.chunk_cycles:
            first = max(self._sent_end, cycle - self.config.lookahead_cycles, self._hist.first)
        else:
            return None
        horizon = max(horizon, first + self.config.chunk_cycles)  # a change planned beyond the horizon
        self._extend(horizon)
        h = self._hist
        k0, k1 = first - h.first, horizon - h.first + 1
        self._dirty_from = None
        self._sent_end = horizon + 1
        return SetpointRows(int(h.gid[k0]), first, h.p[k0:k1].copy(), h.v[k0:k1].copy(), h.a[k0:k1].copy())

    # ------------------------------------------------------------------ supervision
    def update(self, cycle, actual_position, actual_velocity) -> ControllerState:
        """Check tolerances against the measured state of bus ``cycle``; returns the controller state.

        The desired state is that of the row the hardware played at ``cycle``; while the start of
        that row's trajectory is not reported yet, nothing is checked (the hardware may still hold
        before a delayed start), unless the goal's first row is ``start_timeout`` overdue: then the
        goal is ABORTED (the hardware never played it). Path tolerance violated -> ABORTED PATH_TOLERANCE_VIOLATED and a
        stop along the path. After the end: within goal tolerance -> SUCCEEDED; not within
        ``goal_time_tolerance`` after the end -> ABORTED GOAL_TOLERANCE_VIOLATED. Outcomes are
        queued for :meth:`take_outcomes`.
        """
        q = np.asarray(actual_position, dtype=float)
        qd = np.asarray(actual_velocity, dtype=float)
        played = self._played(cycle)
        stream = played.stream_cycle
        p, v, a = self._desired_at(stream)
        state = ControllerState(int(cycle), p, v, a, q, qd)
        h = self._hist
        k = h.index(stream)
        motion = self._motion
        if motion.active and self._start_overdue(stream):
            self.abort(cycle, Code.PATH_TOLERANCE_VIOLATED,
                       f"the hardware did not play the first setpoint of goal {motion.goal_id} within "
                       f"start_timeout {self.config.start_timeout:g} s (it refused or never received the "
                       "setpoints: see hardware/status)")
        elif played.confirmed and k is not None:
            if motion.stopping:
                self._check_stopped(k)
            elif motion.active and int(h.gid[k]) == motion.goal_id:
                self._check_tolerances(cycle, stream, k, p, q, qd)
        h.trim_before(stream - HISTORY_BEHIND_CYCLES)
        return state

    def _start_overdue(self, stream):
        """True when the active goal's first row was due ``start_timeout`` before stream cycle
        ``stream`` and the hardware has not reported playing it."""
        motion = self._motion
        return (motion.first_cycle is not None and stream - motion.first_cycle > self.config.start_timeout_cycles
                and not self.clock.started(motion.goal_id))

    def _check_stopped(self, k):
        """Report the outcome of a stop that waits for rest (empty goal) once row ``k`` is at rest."""
        h, motion = self._hist, self._motion
        if h.s[k] <= SCALE_AT_REST and np.all(np.abs(h.v[k]) <= DESIRED_VELOCITY_AT_REST):
            if motion.stop_outcome is not None and motion.active:
                motion.active = False
                self._outcomes.append(motion.stop_outcome)

    def _check_tolerances(self, cycle, stream, k, desired_position, q, qd):
        """Path tolerance while moving, goal tolerance after the end (row ``k`` of stream cycle ``stream``)."""
        motion = self._motion
        t = stream * self.period
        violation = path_violation(desired_position, q, motion.tolerances, self.joint_names, t - motion.start_time)
        if violation is not None:
            self.abort(cycle, Code.PATH_TOLERANCE_VIOLATED, violation)
            return
        if self._hist.tau[k] < motion.traj.end_time:
            return
        if motion.end_reached_time is None:
            motion.end_reached_time = t
        if goal_reached(motion.final_position, q, qd, motion.tolerances):
            motion.active = False
            self._outcomes.append(GoalOutcome(motion.goal_id, GoalStatus.SUCCEEDED, Code.SUCCESSFUL, ""))
        elif t - motion.end_reached_time > motion.tolerances.goal_time + 1e-9:
            motion.active = False
            self._outcomes.append(GoalOutcome(
                motion.goal_id, GoalStatus.ABORTED, Code.GOAL_TOLERANCE_VIOLATED,
                goal_violation(motion.final_position, q, qd, motion.tolerances, self.joint_names)))

    # ------------------------------------------------------------------ internals
    def _preempt_active(self, reason):
        motion = self._motion
        if motion.active:
            motion.active = False
            self._outcomes.append(GoalOutcome(motion.goal_id, GoalStatus.PREEMPTED, Code.SUCCESSFUL, reason))

    def _start_stop(self, cycle, outcome):
        """Bring the scaling to 0 from stream ``cycle`` as fast as the limits allow (stop along the path)."""
        self._motion.stopping = True
        self._motion.stop_outcome = outcome
        self._extend(cycle)
        rate = max(float(self._hist.s[self._hist.index(cycle)]), SCALE_AT_REST) / STOP_MIN_DURATION
        self._start_scaling(cycle, 0.0, rate, rate / STOP_MIN_DURATION)

    def _start_scaling(self, cycle, target, rate, accel):
        """Move the scaling from its state at stream ``cycle`` to ``target`` (S-curve within the limits)."""
        self._extend(cycle)
        h = self._hist
        h.truncate_after(cycle)
        traj = self._motion.traj
        profile = feasible_profile(lambda tau: traj.sample_path(tau)[1:], h.tau[-1], h.s[-1], h.ds[-1], target,
                                   rate, accel, self.period, self.limits.max_acceleration, self.limits.max_jerk)
        self._scaling = _Scaling(int(cycle), float(h.tau[-1]), profile)
        self._revision += 1
        self._dirty_from = cycle + 1 if self._dirty_from is None else min(self._dirty_from, cycle + 1)

    def _extend(self, cycle):
        """Generate rows up to stream ``cycle`` (inclusive)."""
        h = self._hist
        m = int(cycle) - h.end
        if m <= 0:
            return
        scaling = self._scaling
        t = (np.arange(h.end + 1, int(cycle) + 1) - scaling.cycle) * self.period
        s, ds, _, integral = scaling.profile.sample(t)
        tau = scaling.tau + integral
        p, vt, at, _ = self._motion.traj.sample_path(tau)
        h.append(p=p, v=vt * s[:, None], a=at * (s * s)[:, None] + vt * ds[:, None], vt=vt, at=at, tau=tau, s=s,
                 ds=ds, gid=np.full(m, self._motion.goal_id, dtype=np.int64))
