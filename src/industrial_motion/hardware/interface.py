"""Hardware bridge contract: the data crossing it and the RobotHW-like interface.

Both hardware implementations (``hardware.sim.SimulatedHardware`` and the EtherCAT master)
play setpoints from a :class:`SetpointBuffer`, one row per bus cycle, filled ahead of time by
the trajectory server with chunks (``msg/SetpointChunk.msg`` on ``hardware/setpoints``). ROS
transport jitter therefore never reaches the bus: the cycle loop only indexes precomputed arrays.

The setpoint buffer and its rules: :mod:`industrial_motion.hardware.buffer`.
This module is core: no rospy, no message types, time and cycle numbers are arguments.
"""
import abc
from dataclasses import dataclass, field
from typing import Optional, Tuple

import numpy as np

from industrial_motion.errors import InvalidInput

#: rad/s. A commanded velocity whose magnitude is at or below this on every joint is "at rest".
VELOCITY_AT_REST = 1e-9
#: Number of cycle periods kept by :class:`CycleStatistics` for the p99 estimate.
CYCLE_STATISTICS_WINDOW = 10000
#: s, gaps in the cyclic exchange counted by ``HardwareStatus.gaps_over_2ms`` / ``gaps_over_10ms``.
GAP_THRESHOLDS = (2e-3, 10e-3)


@dataclass(frozen=True)
class Setpoint:
    """One bus cycle's command for every joint, as played by the hardware.

    Attributes
    ----------
    cycle : int
        Bus cycle the setpoint belongs to.
    position : (n,) array, rad
        Commanded position (CiA 402 0x607A target position, in joint units).
    velocity : (n,) array, rad/s
        Commanded velocity (the chunk's velocities, the backward difference of the commanded
        positions when the chunk had none, or the underrun stop profile's velocity).
    trajectory_id : int
        Goal the setpoint belongs to; 0 while holding or during an underrun stop.
    underrun : bool
        True from an underrun stop until the next chunk is written.
    """

    cycle: int
    position: np.ndarray
    velocity: np.ndarray
    trajectory_id: int
    underrun: bool

    @property
    def moving(self) -> bool:
        """True when any joint's commanded velocity exceeds :data:`VELOCITY_AT_REST`."""
        return bool(np.any(np.abs(self.velocity) > VELOCITY_AT_REST))


@dataclass(frozen=True)
class SetpointChunkData:
    """Core copy of ``msg/SetpointChunk.msg`` (the conversion lives in ``industrial_motion.ros``).

    Attributes
    ----------
    trajectory_id : int
        Goal id; 0 = hold command.
    first_cycle : int
        Bus cycle at which row 0 is played.
    period : float, s
        Bus period the rows were sampled at.
    joint_names : tuple of str
        Column order of the arrays.
    positions : (M, n) array, rad
    velocities : (M, n) array, rad/s, or None
    accelerations : (M, n) array, rad/s^2, or None
    """

    trajectory_id: int
    first_cycle: int
    period: float
    joint_names: Tuple[str, ...]
    positions: np.ndarray
    velocities: Optional[np.ndarray] = None
    accelerations: Optional[np.ndarray] = None

    def reordered(self, joint_names) -> "SetpointChunkData":
        """Return the chunk with columns in ``joint_names`` order.

        Raises
        ------
        InvalidInput
            When the chunk does not name exactly the joints of ``joint_names``.
        """
        joint_names = tuple(joint_names)
        if tuple(self.joint_names) == joint_names:
            return self
        if sorted(self.joint_names) != sorted(joint_names) or len(set(self.joint_names)) != len(self.joint_names):
            raise InvalidInput(
                f"SetpointChunk.joint_names {list(self.joint_names)} must name exactly the hardware joints "
                f"{list(joint_names)}")
        index = [list(self.joint_names).index(name) for name in joint_names]

        def cols(a):
            return None if a is None else np.asarray(a)[:, index]

        return SetpointChunkData(self.trajectory_id, self.first_cycle, self.period, joint_names,
                                 cols(self.positions), cols(self.velocities), cols(self.accelerations))


@dataclass(frozen=True)
class JointStateData:
    """Measured joint state (``sensor_msgs/JointState`` without the header).

    Attributes
    ----------
    stamp : float, s
        Time of the measurement (wall/ROS time of the cycle that read it).
    cycle : int
        Bus cycle of the measurement.
    joint_names : tuple of str
    position : (n,) array, rad
    velocity : (n,) array, rad/s
    effort : (n,) array, N m (zeros when the hardware does not measure it)
    """

    stamp: float
    cycle: int
    joint_names: Tuple[str, ...]
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


@dataclass(frozen=True)
class CyclePeriodsData:
    """Measured start-to-start periods of consecutive executed cycles (core copy of ``msg/CyclePeriods.msg``).

    Cycles are numbered by the hardware loop's own count of executed cycles since it started (0 =
    the first cycle it executed). The period of cycle ``k`` is ``start(k + 1) - start(k)``, so a
    period exists once the next cycle has started. This count equals the bus cycle number minus
    its start value unless the loop skipped bus cycles (the EtherCAT master skips the cycles of a
    whole lost period; their time is then part of one long period).

    Attributes
    ----------
    first_cycle : int
        Executed-cycle index of ``periods[0]``.
    periods : (m,) float64 array, s
        Periods of cycles ``first_cycle .. first_cycle + m - 1``, oldest first.
    """

    first_cycle: int
    periods: np.ndarray

    @property
    def next_cycle(self) -> int:
        """Index of the first cycle after these periods (the argument of the next ``cycle_periods_since``)."""
        return self.first_cycle + len(self.periods)


def periods_from_ring(ring, count, since, slots_per_entry, read_count):
    """Copy entries ``since ..`` of a ring buffer written by another thread, without a lock.

    The writer stores entry ``k`` in ``ring[k % len(ring)]`` and then increments its count. The
    reader copies the entries it saw as complete and then rereads the count: entries whose slot
    may have been rewritten while copying (index ``< count_after - len(ring) + 1``, plus
    ``slots_per_entry - 1`` because an entry derived from several slots, e.g. a period from two
    start times, needs all of them intact) are dropped from the front.

    Parameters
    ----------
    ring : (W,) array
    count : int
        Writer's count read before copying (entries ``0 .. count - 1`` were written).
    since : int
        First entry wanted (>= 0).
    slots_per_entry : int
        1 when entry ``k`` is ``ring[k]``; 2 when it is ``ring[k + 1] - ring[k]``.
    read_count : callable -> int
        Rereads the writer's count after the copy.

    Returns
    -------
    (first, values) : int, (m,) array
        ``values[j]`` is entry ``first + j``; ``first >= since`` (larger when older entries were
        already overwritten). For two slots per entry, values are the differences.
    """
    window = len(ring)
    end = count - (slots_per_entry - 1)                   # entries 0 .. end - 1 are complete
    first = max(int(since), count - window + 1, 0)
    if end <= first:
        return first, ring[:0].copy()
    slots = ring[np.arange(first, end + slots_per_entry - 1) % window]
    values = slots if slots_per_entry == 1 else np.diff(slots)
    valid_from = read_count() - window + 1                # slots of entries below this may be rewritten
    drop = min(max(0, valid_from - first), len(values))
    return first + drop, values[drop:]


@dataclass
class HardwareStatusData:
    """Core copy of ``msg/HardwareStatus.msg`` (field semantics documented there)."""

    stamp: float = 0.0                 # s
    hardware: str = ""                 # "sim" or "ethercat"
    cycle: int = 0
    period: float = 0.0                # s
    buffer_depth: int = 0
    trajectory_id: int = 0
    moving: bool = False
    underrun: bool = False
    underrun_count: int = 0
    fault: bool = False
    fault_message: str = ""
    joint_names: Tuple[str, ...] = ()
    position: Tuple[float, ...] = ()   # rad, measured in ``cycle`` (joint_names order)
    drive_states: Tuple[str, ...] = ()
    drive_error_codes: Tuple[int, ...] = ()
    slave_al_states: Tuple[int, ...] = ()
    slave_al_status_codes: Tuple[int, ...] = ()
    lost_frames: int = 0
    deadline_misses: int = 0
    cycle_period_mean: float = 0.0     # s
    cycle_period_p99: float = 0.0      # s
    cycle_period_max: float = 0.0      # s
    cycle_jitter_max: float = 0.0      # s
    cycle_offset: int = 0              # cycles; rows are played at first_cycle + cycle_offset
    started_trajectory_ids: Tuple[int, ...] = ()
    started_first_cycles: Tuple[int, ...] = ()   # cycle the writer asked for row 0
    started_cycles: Tuple[int, ...] = ()         # cycle row 0 was really played at
    delivery_margin_min: int = 0       # cycles, over every moving chunk since start; < 0 = late
    delivery_margin_last: int = 0      # cycles, of the last moving chunk
    gaps_over_2ms: int = 0
    gaps_over_10ms: int = 0
    longest_gap: float = 0.0           # s


class GapCounter:
    """Gaps of the cyclic exchange: time between consecutive cycles with valid process data.

    ``record(now)`` is called once per good cycle (s, monotonic); a gap longer than each of
    :data:`GAP_THRESHOLDS` is counted, and the longest is kept. O(1), no allocation.
    """

    def __init__(self):
        self._last = None
        self.over_2ms = 0
        self.over_10ms = 0
        self.longest = 0.0

    def record(self, now) -> float:
        """Register a good cycle at ``now``; returns the gap since the previous one (s, 0 at first)."""
        gap = 0.0 if self._last is None else now - self._last
        self._last = now
        if gap > GAP_THRESHOLDS[0]:
            self.over_2ms += 1
            if gap > GAP_THRESHOLDS[1]:
                self.over_10ms += 1
            if gap > self.longest:
                self.longest = gap
        return gap

    def status_fields(self) -> dict:
        """``HardwareStatusData`` keyword arguments of the gap counts."""
        return dict(gaps_over_2ms=self.over_2ms, gaps_over_10ms=self.over_10ms, longest_gap=self.longest)

    def restart(self):
        """Forget the previous cycle (after a pause on purpose, e.g. a reset): no gap is counted."""
        self._last = None


class CycleStatistics:
    """Measured cycle periods for ``HardwareStatus.cycle_period_*`` and ``deadline_misses``.

    Parameters
    ----------
    period : float, s
        Nominal bus period.
    deadline : float, s
        A cycle whose measured period exceeds ``deadline`` counts as a deadline miss
        (default: twice the period).
    """

    def __init__(self, period, deadline=None, window=CYCLE_STATISTICS_WINDOW):
        self.period = float(period)
        self.deadline = 2.0 * self.period if deadline is None else float(deadline)
        self._periods = np.zeros(int(window))
        self._count = 0
        self._last_time = None
        self.max = 0.0
        self.jitter_max = 0.0
        self.deadline_misses = 0

    def tick(self, now):
        """Record the start of a cycle at time ``now`` (s, monotonic)."""
        if self._last_time is not None:
            dt = now - self._last_time
            self._periods[self._count % len(self._periods)] = dt
            self._count += 1
            self.max = max(self.max, dt)
            self.jitter_max = max(self.jitter_max, abs(dt - self.period))
            if dt > self.deadline:
                self.deadline_misses += 1
        self._last_time = now

    def periods_since(self, cycle) -> CyclePeriodsData:
        """Periods of the ticked cycles from index ``cycle`` on (lock-free; see :func:`periods_from_ring`).

        The cycle of the ``k``-th :meth:`tick` has index ``k``; its period is the time to the next
        tick. Only the last ``window`` periods are kept: when ``cycle`` is older, the result starts
        at the oldest kept one (``first_cycle > cycle``).
        """
        first, values = periods_from_ring(self._periods, self._count, cycle, 1, lambda: self._count)
        return CyclePeriodsData(first, values.astype(float))

    def summary(self):
        """Return (mean, p99, max, jitter_max) in s over the last ``window`` cycles."""
        m = min(self._count, len(self._periods))
        if m == 0:
            return 0.0, 0.0, 0.0, 0.0
        p = self._periods[:m]
        return float(np.mean(p)), float(np.percentile(p, 99.0)), self.max, self.jitter_max


@dataclass(frozen=True)
class JointHandle:
    """One joint of a :class:`HardwareInterface` (ros_control's JointHandle: state and command).

    Attributes
    ----------
    name : str
    index : int
        Column of the joint in every array of the hardware.
    hardware : HardwareInterface
    """

    name: str
    index: int
    hardware: "HardwareInterface" = field(repr=False)

    @property
    def position(self) -> float:
        """Measured position, rad."""
        return float(self.hardware.read().position[self.index])

    @property
    def velocity(self) -> float:
        """Measured velocity, rad/s."""
        return float(self.hardware.read().velocity[self.index])

    @property
    def command(self) -> Optional[float]:
        """Position of the setpoint played last, rad (None before the first cycle)."""
        sp = self.hardware.setpoint_buffer.last_setpoint
        return None if sp is None else float(sp.position[self.index])


@dataclass(frozen=True)
class ResetResult:
    """Outcome of a hardware reset after a fault (std_srvs/Trigger at the ROS edge)."""

    success: bool
    message: str


@dataclass(frozen=True)
class ChunkReceipt:
    """What writing one chunk did (for the bridge's log)."""

    late: bool              # its first row was for a cycle already played
    delayed: bool           # ... and the start from rest was delayed (cycle_offset grew)
    joined: bool            # ... or, arriving while moving, it was joined to the motion (buffer._joined_late_rows)
    cycle_offset: int       # cycles, after the write
    played_cycle: int       # last cycle played when it arrived (-1 before the first)


class HardwareInterface(abc.ABC):
    """RobotHW-like contract shared by the simulated drives and the EtherCAT master.

    The implementation owns the cycle loop (a thread started by :meth:`start`). Each cycle it
    reads the drives, plays ``setpoint_buffer.next_setpoint(cycle, q, qd)`` and writes it; the ROS
    glue (``industrial_motion.ros.hardware_node``) writes chunks into :attr:`setpoint_buffer` and
    publishes :meth:`read` and :meth:`status`.
    """

    #: Where the cycle publishes each valid cycle's JointStateData besides :meth:`read` (the
    #: shared-memory block of ``hardware.process``); None when the hardware runs in-process.
    state_sink = None

    @property
    @abc.abstractmethod
    def joint_names(self) -> Tuple[str, ...]:
        """Joint names in the column order of every array."""

    @property
    @abc.abstractmethod
    def period(self) -> float:
        """Bus cycle period, s."""

    @property
    @abc.abstractmethod
    def setpoint_buffer(self) -> "SetpointBuffer":
        """The buffer the cycle loop plays from."""

    @abc.abstractmethod
    def read(self) -> JointStateData:
        """Latest measured joint state (thread-safe, non-blocking)."""

    @abc.abstractmethod
    def write(self, setpoint: Setpoint) -> None:
        """Send one cycle's setpoint to the drives (called by the cycle loop)."""

    @abc.abstractmethod
    def status(self) -> HardwareStatusData:
        """Current bridge/drive status (thread-safe, non-blocking)."""

    @abc.abstractmethod
    def cycle_periods_since(self, cycle: int) -> CyclePeriodsData:
        """Measured start-to-start periods of the executed cycles from index ``cycle`` on.

        Published on ``hardware/cycle_periods`` (``msg/CyclePeriods.msg``) by the ROS glue, which
        passes the previous result's :attr:`CyclePeriodsData.next_cycle` so that consecutive
        results are contiguous. Thread-safe and lock-free towards the cycle thread: it copies from
        the implementation's ring buffer of cycle timing and drops what the cycle thread may have
        overwritten meanwhile.

        Parameters
        ----------
        cycle : int
            Executed-cycle index (0 = first cycle of the loop) of the first period wanted.

        Returns
        -------
        CyclePeriodsData
            Periods of cycles ``first_cycle ..`` up to the last cycle whose successor has started.
            ``first_cycle > cycle`` when the ring buffer no longer holds the older periods; empty
            (``first_cycle`` = ``cycle``) when no new period exists yet.
        """

    def write_chunk(self, chunk: SetpointChunkData) -> ChunkReceipt:
        """Write a chunk into :attr:`setpoint_buffer` (the bridge's subscriber thread).

        Raises
        ------
        InvalidInput
            Period, joints or arrays of the chunk do not fit the buffer (nothing is written).
        """
        buffer = self.setpoint_buffer
        late_before, offset_before, joined_before = buffer.late_chunks, buffer.cycle_offset, buffer.joined_late_chunks
        buffer.write(chunk)
        last = buffer.last_setpoint
        return ChunkReceipt(buffer.late_chunks != late_before, buffer.cycle_offset > offset_before,
                            buffer.joined_late_chunks != joined_before, int(buffer.cycle_offset),
                            -1 if last is None else int(last.cycle))

    def joint_handle(self, name) -> JointHandle:
        """Handle of joint ``name``.

        Raises
        ------
        InvalidInput
            When the hardware has no joint of that name.
        """
        if name not in self.joint_names:
            raise InvalidInput(f"joint '{name}' is not a joint of this hardware {list(self.joint_names)}")
        return JointHandle(name, self.joint_names.index(name), self)

    @abc.abstractmethod
    def start(self) -> None:
        """Bring the drives to operation and start the cycle loop."""

    @abc.abstractmethod
    def stop(self) -> None:
        """End the cycle loop (after bringing the joints to rest) and release the hardware."""
