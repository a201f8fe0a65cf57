"""The cycle-indexed setpoint buffer of the hardware bridge: chunk replacement, late starts, the
underrun stop and the halt after a fault.

Both hardware implementations (``hardware.sim.SimulatedHardware`` and the EtherCAT master)
play setpoints from a :class:`SetpointBuffer`, one row per bus cycle, filled ahead of time by
the trajectory server with chunks (``msg/SetpointChunk.msg`` on ``hardware/setpoints``). ROS
transport jitter therefore never reaches the bus: the cycle loop only indexes precomputed arrays.

Buffer rules (docs/architecture.md, "the bridge"):

* ``write_chunk(first_cycle, ...)`` drops every row queued at or after ``first_cycle`` and
  appends the chunk, so a new goal replaces the old one from a cycle in the near future.
* ``next_setpoint(cycle, ...)`` plays the row of ``cycle``. Rows of cycles already past are
  discarded (a late cycle skips rows, it never replays them).
* A chunk that arrives while moving after its first cycle was played (a replacement whose
  transport took longer than the trajectory server's lead) cannot be played as sent: its rows of
  the cycles already played are lost, and its first row still to play differs from where the
  motion is. It is joined to the motion by an offset that decays to zero within the acceleration
  limits (``_joined_late_rows``): no position or velocity step, then the chunk's rows exactly.
* A chunk that arrives late for a motion starting from rest (its first row equals the held
  position) is delayed by its lateness instead of losing its first rows; later chunks keep
  that cycle offset (``cycle_offset``) until the next on-time start from rest.
* Underrun: when no row exists for ``cycle`` while the last commanded velocity is non-zero, the
  buffer generates a synchronized stop along the current joint-space direction that brings every
  joint to rest with ``|a_i| <= max_acceleration_i``, then holds. The rows that were queued
  behind the gap are discarded (they start from a state the robot is no longer in); only a chunk
  written after the underrun resumes motion. ``underrun`` stays true from the stop until that
  next chunk arrives, and ``underrun_count`` counts the events.
* Halt (a fault of the hardware): the same synchronized stop from the last played setpoint, then
  hold; chunks are refused until ``resume``.

This module is core: no rospy, no message types, time and cycle numbers are arguments.
"""
import threading
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from industrial_motion.errors import InvalidInput
from industrial_motion.hardware.interface import Setpoint, SetpointChunkData
from industrial_motion.hardware.stop_ramp import SynchronizedStop

#: Relative tolerance when comparing a chunk's period to the buffer's period (dimensionless).
PERIOD_RELATIVE_TOLERANCE = 1e-6
#: Trajectories whose start (requested and played cycle) ``HardwareStatus.started_*`` reports.
STARTED_HISTORY = 8
#: Largest acceleration of the offset that joins a chunk arriving late while moving, per joint, as a
#: fraction of its acceleration limit (dimensionless; see ``SetpointBuffer._joined_late_rows``).
JOIN_ACCELERATION_FRACTION = 0.5
#: Peaks of the second derivatives of the quintic Hermite basis on [0, 1] that decays a position
#: offset (1 - 10σ³ + 15σ⁴ - 6σ⁵) and a velocity offset (σ - 6σ³ + 8σ⁴ - 3σ⁵), dimensionless.
_H0_ACCELERATION_PEAK = 10.0 / np.sqrt(3.0)
_H1_ACCELERATION_PEAK = 3.94023395296944


def join_offset(dp, dv, max_acceleration, period, max_rows):
    """Offset rows that decay a position / velocity difference to zero: ``(positions (m, n) rad,
    velocities (m, n) rad/s)`` at cycles 0 … m-1, the quintic Hermite curve from ``(dp, dv, 0)`` at
    row 0 to ``(0, 0, 0)`` at row m.

    ``m`` is the fewest cycles for which every joint's offset acceleration stays within
    ``max_acceleration`` ((n,) rad/s²; from the bound |a| ≤ 5.774 |dp| / D² + 3.940 |dv| / D over
    the duration D = m · period), at least one cycle and at most ``max_rows``.
    """
    dp, dv = np.asarray(dp, dtype=float), np.asarray(dv, dtype=float)
    a = np.asarray(max_acceleration, dtype=float)
    b = _H1_ACCELERATION_PEAK * np.abs(dv)
    duration = (b + np.sqrt(b * b + 4.0 * a * _H0_ACCELERATION_PEAK * np.abs(dp))) / (2.0 * a)
    m = int(min(max(np.ceil(float(duration.max(initial=0.0)) / period - 1e-9), 1), max_rows))
    d = m * period
    sigma = (np.arange(m) / m)[:, None]
    h0 = 1.0 - 10.0 * sigma**3 + 15.0 * sigma**4 - 6.0 * sigma**5
    h1 = sigma - 6.0 * sigma**3 + 8.0 * sigma**4 - 3.0 * sigma**5
    h0d = (-30.0 * sigma**2 + 60.0 * sigma**3 - 30.0 * sigma**4) / d
    h1d = 1.0 - 18.0 * sigma**2 + 32.0 * sigma**3 - 15.0 * sigma**4
    return dp * h0 + dv * d * h1, dp * h0d + dv * h1d


def rows_kept_by_chunk(run_first_cycle, run_rows, chunk_first_cycle):
    """The chunk replacement rule (msg/SetpointChunk.msg): a chunk replaces every row from its first
    cycle on. Of a run of ``run_rows`` rows, row k at cycle ``run_first_cycle + k``, a chunk starting
    at cycle ``chunk_first_cycle`` keeps the leading rows before that cycle: returns how many (0 ..
    ``run_rows``); the rest are replaced."""
    return min(max(chunk_first_cycle - run_first_cycle, 0), run_rows)


@dataclass(frozen=True)
class TrajectoryStart:
    """Where a trajectory's row 0 was asked for and where it was played (bus cycles)."""

    trajectory_id: int
    first_cycle: int      # SetpointChunk.first_cycle of its first chunk
    played_cycle: int     # cycle at which the hardware played its row 0


class SetpointBuffer:
    """Cycle-indexed setpoint queue with chunk replacement and the underrun stop.

    Thread-safe: ``write_chunk`` is called from the ROS subscriber thread, ``next_setpoint``
    from the hardware's cycle thread; both hold one lock for O(rows) and O(n) work respectively.

    Parameters
    ----------
    joint_names : sequence of str, length n
        Column order of every array.
    period : float, s
        Bus cycle period.
    max_acceleration : (n,) array, rad/s^2
        Per-joint acceleration limit used by the underrun stop (> 0).
    """

    def __init__(self, joint_names, period, max_acceleration):
        self.joint_names = tuple(joint_names)
        n = len(self.joint_names)
        if n == 0 or len(set(self.joint_names)) != n:
            raise InvalidInput(f"SetpointBuffer joint_names {list(self.joint_names)} must be non-empty and unique")
        if not (np.isfinite(period) and period > 0.0):
            raise InvalidInput(f"SetpointBuffer period {period} s must be finite and > 0")
        self.period = float(period)
        a = np.asarray(max_acceleration, dtype=float).reshape(-1)
        if a.shape != (n,) or not np.all(np.isfinite(a)) or np.any(a <= 0.0):
            raise InvalidInput(f"SetpointBuffer max_acceleration {a.tolist()} rad/s^2 must be {n} finite values > 0")
        self.max_acceleration = a
        self._lock = threading.Lock()
        # Queued rows: row k is played at cycle _first + k. _vel rows are NaN when not supplied.
        self._first = 0
        self._pos = np.empty((0, n))
        self._vel = np.empty((0, n))
        self._ids = np.empty(0, dtype=np.uint64)
        # Last played setpoint (None before the first cycle).
        self._last: Optional[Setpoint] = None
        # Active underrun stop profile: start cycle, start position/velocity, duration (s).
        self._stop = None
        self._halted = False
        self._underrun = False
        self.underrun_count = 0
        #: Chunks whose first row arrived for a cycle already played.
        self.late_chunks = 0
        #: Of those, the chunks that arrived while moving, joined to the motion (``_joined_late_rows``).
        self.joined_late_chunks = 0
        #: Cycles by which chunks are delayed after a late start from rest (see ``_place``).
        self.cycle_offset = 0
        #: Delivery margin of moving chunks (cycles between arrival and the play of row 0, before
        #: any delay of ``_place``; < 0 = late): minimum since construction and last.
        self.delivery_margin_min = None
        self.delivery_margin_last = None
        self._requested = {}          # trajectory_id -> first_cycle of its first chunk (not yet played)
        self._starts = []             # TrajectoryStart, newest last, at most STARTED_HISTORY

    # ------------------------------------------------------------------ writer side
    def write_chunk(self, first_cycle, positions, velocities=None, trajectory_id=0, bus_timeline=False):
        """Replace every row at or after ``first_cycle`` by the chunk.

        Parameters
        ----------
        first_cycle : int
            Bus cycle at which row 0 is played.
        positions : (M, n) array, rad
        velocities : (M, n) array, rad/s, optional
            When omitted, played velocities are backward differences of the positions.
        trajectory_id : int
            Goal id reported with each played row (0 = hold command).
        bus_timeline : bool
            ``first_cycle`` is a bus cycle as the hardware counts it (its own hold after an enable or
            reset), not a writer's: the cycle offset of a delayed start (:meth:`_place`) is cleared
            instead of added, so the chunk replaces every row from ``first_cycle`` on.

        Raises
        ------
        InvalidInput
            Wrong shape, NaN/inf values or a negative cycle; or the buffer is halted.
        """
        pos, vel, first_cycle = self._checked_chunk(positions, velocities, first_cycle)
        ids = np.full(pos.shape[0], int(trajectory_id), dtype=np.uint64)
        with self._lock:
            if self._halted:
                raise InvalidInput(f"SetpointChunk trajectory_id {int(trajectory_id)} refused: the hardware stopped "
                                   "on a fault and holds until it is reset")
            if bus_timeline:
                self.cycle_offset = 0
            self._note_delivery(first_cycle, int(trajectory_id))
            first_cycle = self._place(first_cycle, pos[0])
            if self._last is not None and first_cycle <= self._last.cycle:
                pos, vel = self._joined_late_rows(first_cycle, pos, vel)
            self._replace_from(first_cycle, pos, vel, ids)
            self._stop = None
            self._underrun = False

    def _checked_chunk(self, positions, velocities, first_cycle):
        """Positions (M, n) rad, velocities (M, n) rad/s (NaN when omitted) and first_cycle as int.

        Raises InvalidInput naming the field: wrong shape, NaN/inf, or a negative cycle.
        """
        n = len(self.joint_names)
        pos = np.array(positions, dtype=float, ndmin=2)
        if pos.ndim != 2 or pos.shape[1] != n:
            raise InvalidInput(f"SetpointChunk positions shape {pos.shape} must be (M, {n})")
        if not np.all(np.isfinite(pos)):
            raise InvalidInput("SetpointChunk positions contain NaN or inf")
        if velocities is None or np.size(velocities) == 0:
            vel = np.full(pos.shape, np.nan)
        else:
            vel = np.array(velocities, dtype=float, ndmin=2)
            if vel.shape != pos.shape:
                raise InvalidInput(f"SetpointChunk velocities shape {vel.shape} must equal positions shape {pos.shape}")
            if not np.all(np.isfinite(vel)):
                raise InvalidInput("SetpointChunk velocities contain NaN or inf")
        first_cycle = int(first_cycle)
        if first_cycle < 0:
            raise InvalidInput(f"SetpointChunk first_cycle {first_cycle} must be >= 0")
        return pos, vel, first_cycle

    def _replace_from(self, first_cycle, pos, vel, ids):
        """The replacement rule (lock held): rows already played are dropped, every row at or after
        ``first_cycle`` is replaced by the chunk; a gap between the kept rows and the chunk plays as dry (NaN)."""
        n = len(self.joint_names)
        played = 0 if self._last is None else self._last.cycle + 1 - self._first
        keep_from = min(max(played, 0), len(self._pos))
        keep_to = keep_from + rows_kept_by_chunk(self._first + keep_from, len(self._pos) - keep_from, first_cycle)
        old_pos, old_vel, old_ids = (self._pos[keep_from:keep_to], self._vel[keep_from:keep_to],
                                     self._ids[keep_from:keep_to])
        if len(old_pos) and self._first + keep_to == first_cycle:
            self._first += keep_from
            self._pos = np.concatenate([old_pos, pos])
            self._vel = np.concatenate([old_vel, vel])
            self._ids = np.concatenate([old_ids, ids])
        elif len(old_pos) and self._first + keep_to < first_cycle:
            # Rows before the gap stay; the chunk after the gap is kept with a NaN gap.
            gap = first_cycle - (self._first + keep_to)
            nan = np.full((gap, n), np.nan)
            self._first += keep_from
            self._pos = np.concatenate([old_pos, nan, pos])
            self._vel = np.concatenate([old_vel, nan, vel])
            self._ids = np.concatenate([old_ids, np.zeros(gap, dtype=np.uint64), ids])
        else:
            self._first = first_cycle
            self._pos, self._vel, self._ids = pos, vel, ids

    def _joined_late_rows(self, first_cycle, pos, vel):
        """The rows of a chunk that arrived while moving after its first cycle was played (lock held),
        joined to the motion the robot is in: ``(positions, velocities)`` of the chunk, the rows
        still to play offset by a decaying quintic (:func:`join_offset`).

        The chunk's rows of the cycles already played are lost; the first row still to play (cycle
        ``c0``) differs from the row the old motion had queued for ``c0`` by ``Δp`` and ``Δv``
        (a replacement bridged at ``first_cycle`` from the old motion diverges from it as the time
        since ``first_cycle``). Playing it as sent would be a position step ``Δp`` in one cycle; the
        offset, ``Δp`` / ``Δv`` at ``c0`` and zero with zero velocity and acceleration
        ``join_offset`` cycles later, makes the played position and velocity continuous, and its
        own acceleration is at most ``JOIN_ACCELERATION_FRACTION`` of each joint's limit where the
        chunk has the rows for it (the join ends before the chunk's last row; a shorter chunk makes it
        steeper).
        """
        last = self._last
        c0 = last.cycle + 1
        k_new = c0 - first_cycle
        if k_new >= pos.shape[0] - 1:
            return pos, vel  # at most its last row is left: the hardware holds it, nothing to join
        k_old = c0 - self._first
        queued = 0 <= k_old < len(self._pos) and not np.isnan(self._pos[k_old, 0])
        old_p = self._pos[k_old] if queued else last.position + last.velocity * self.period
        old_v = self._vel[k_old] if queued and not np.isnan(self._vel[k_old, 0]) else last.velocity
        new_v = vel[k_new] if not np.isnan(vel[k_new, 0]) else (pos[k_new] - last.position) / self.period
        p_off, v_off = join_offset(old_p - pos[k_new], old_v - new_v,
                                   JOIN_ACCELERATION_FRACTION * self.max_acceleration, self.period,
                                   pos.shape[0] - k_new - 1)
        pos, vel = pos.copy(), vel.copy()
        m = p_off.shape[0]
        pos[k_new:k_new + m] += p_off
        if not np.isnan(vel[0, 0]):
            vel[k_new:k_new + m] += v_off
        self.joined_late_chunks += 1
        return pos, vel

    def _note_delivery(self, first_cycle, trajectory_id):
        """Delivery margin and requested start of a chunk (lock held; id 0 = hold, not counted)."""
        if trajectory_id == 0:
            return
        if trajectory_id not in self._requested and all(s.trajectory_id != trajectory_id for s in self._starts):
            if len(self._requested) >= STARTED_HISTORY:
                self._requested.pop(next(iter(self._requested)))
            self._requested[trajectory_id] = first_cycle
        if self._last is None:
            return
        margin = first_cycle + self.cycle_offset - (self._last.cycle + 1)
        self.delivery_margin_last = margin
        if self.delivery_margin_min is None or margin < self.delivery_margin_min:
            self.delivery_margin_min = margin

    def _note_start(self, sp):
        """Record the cycle a trajectory's first row is played at (lock held)."""
        requested = self._requested.pop(sp.trajectory_id, None)
        if requested is None:
            return
        self._starts.append(TrajectoryStart(sp.trajectory_id, requested, sp.cycle))
        del self._starts[:-STARTED_HISTORY]

    def status_fields(self) -> dict:
        """``HardwareStatusData`` keyword arguments of the offset, the starts and the delivery margin."""
        with self._lock:
            starts = tuple(self._starts)
            return dict(cycle_offset=int(self.cycle_offset),
                        started_trajectory_ids=tuple(s.trajectory_id for s in starts),
                        started_first_cycles=tuple(s.first_cycle for s in starts),
                        started_cycles=tuple(s.played_cycle for s in starts),
                        delivery_margin_min=int(self.delivery_margin_min or 0),
                        delivery_margin_last=int(self.delivery_margin_last or 0))

    @property
    def starts(self) -> Tuple[TrajectoryStart, ...]:
        """The last :data:`STARTED_HISTORY` trajectory starts, oldest first."""
        with self._lock:
            return tuple(self._starts)

    def _place(self, first_cycle, first_position):
        """Bus cycle of a chunk's row 0 (lock held): ``first_cycle`` plus the current cycle offset.

        A chunk that arrives after its first cycle was played would lose its first rows (a jump).
        When the buffer is holding still where the chunk starts (row 0 within
        ``max_acceleration * period**2`` of the held position: a motion starting from rest), the
        chunk is delayed instead: the offset grows by the lateness and applies to
        every later chunk, so the writer's timeline stays continuous on the bus. The offset returns
        to 0 at the next on-time chunk that starts from rest.
        """
        last = self._last
        # Row 0 reachable from rest at the held position within one cycle at the acceleration limit.
        at_rest_here = (last is not None and not last.moving and not self._pos_moving_after(last.cycle)
                        and np.all(np.abs(first_position - last.position)
                                   <= self.max_acceleration * self.period ** 2))
        if at_rest_here and first_cycle > last.cycle:
            self.cycle_offset = 0
        placed = first_cycle + self.cycle_offset
        if last is not None and placed <= last.cycle:
            self.late_chunks += 1
            if at_rest_here:
                self.cycle_offset += last.cycle + 1 - placed
                placed = last.cycle + 1
        return placed

    def _pos_moving_after(self, cycle):
        """True when a row queued after ``cycle`` differs from the row at ``cycle`` (lock held)."""
        k = cycle + 1 - self._first
        rows = self._pos[max(k, 0):]
        return bool(len(rows)) and not np.all(rows == self._last.position)

    def write(self, chunk: SetpointChunkData):
        """Write a :class:`SetpointChunkData` (columns reordered to the buffer's joints).

        Raises
        ------
        InvalidInput
            Period differs from the buffer's, joints differ, or the arrays are malformed.
        """
        if abs(chunk.period - self.period) > PERIOD_RELATIVE_TOLERANCE * self.period:
            raise InvalidInput(f"SetpointChunk.period {chunk.period} s differs from the bus period {self.period} s")
        chunk = chunk.reordered(self.joint_names)
        self.write_chunk(chunk.first_cycle, chunk.positions, chunk.velocities, chunk.trajectory_id)

    # ------------------------------------------------------------------ cycle side
    def depth(self, cycle) -> int:
        """Number of rows queued for cycles after ``cycle``."""
        with self._lock:
            return int(max(0, min(len(self._pos), self._first + len(self._pos) - 1 - int(cycle))))

    @property
    def underrun(self) -> bool:
        """True from an underrun stop until the next chunk is written."""
        return self._underrun

    @property
    def last_setpoint(self) -> Optional[Setpoint]:
        """The setpoint played last (None before the first cycle)."""
        return self._last

    def next_setpoint(self, cycle, current_position, current_velocity) -> Setpoint:
        """Return the setpoint to play at ``cycle`` (one call per bus cycle, increasing cycles).

        Parameters
        ----------
        cycle : int
            Bus cycle being played.
        current_position : (n,) array, rad
            Measured position; the initial command before any setpoint was played.
        current_velocity : (n,) array, rad/s
            Measured velocity; the initial commanded velocity (a moving start decelerates).

        Returns
        -------
        Setpoint
        """
        cycle = int(cycle)
        with self._lock:
            last = self._last
            if last is None:
                last = Setpoint(cycle - 1, np.array(current_position, dtype=float),
                                np.array(current_velocity, dtype=float), 0, False)
            k = cycle - self._first
            row_ok = 0 <= k < len(self._pos) and not np.isnan(self._pos[k, 0])
            if row_ok and self._stop is None:
                p = self._pos[k].copy()
                v = self._vel[k]
                if np.isnan(v[0]):
                    v = (p - last.position) / (self.period * max(cycle - last.cycle, 1))
                else:
                    v = v.copy()
                sp = Setpoint(cycle, p, v, int(self._ids[k]), False)
                if sp.trajectory_id and sp.trajectory_id != last.trajectory_id:
                    self._note_start(sp)
            else:
                sp = self._dry_setpoint(cycle, last)
            self._last = sp
            return sp

    def _begin_stop(self, last, cycle):
        """Synchronized stop from ``last`` (lock held): every joint at rest after the same whole
        number of cycles, constant deceleration ``|a_i| <= max_acceleration_i``. The rows queued
        start from a state the robot will not be in: they are discarded."""
        self._stop = SynchronizedStop.plan(last.cycle, last.position, last.velocity, self.max_acceleration,
                                           self.period)
        self._first, self._pos = cycle, self._pos[:0]
        self._vel, self._ids = self._vel[:0], self._ids[:0]

    def halt(self):
        """Stop now (a fault of the hardware): the synchronized stop from the last played setpoint,
        then hold; chunks are refused until :meth:`resume`."""
        with self._lock:
            self._halted = True
            last = self._last
            if last is not None and last.moving and self._stop is None:
                self._begin_stop(last, last.cycle + 1)
            elif last is not None:
                self._first, self._pos = last.cycle + 1, self._pos[:0]
                self._vel, self._ids = self._vel[:0], self._ids[:0]

    def resume(self):
        """Accept chunks again after :meth:`halt` (the hardware was reset)."""
        with self._lock:
            self._halted = False

    def _dry_setpoint(self, cycle, last):
        """Underrun stop or hold when no row exists for ``cycle`` (lock held)."""
        if self._stop is None and last.moving:
            self._begin_stop(last, cycle)
            self._underrun = True
            self.underrun_count += 1
        if self._stop is not None:
            p, v = self._stop.sample(cycle)
            return Setpoint(cycle, p, v, 0, self._underrun)
        return Setpoint(cycle, last.position.copy(), np.zeros_like(last.position), 0, self._underrun)
