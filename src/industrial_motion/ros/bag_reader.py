"""Read a demo rosbag into numpy arrays: the played 1 kHz setpoint stream, joint_states, hardware/status,
hardware/cycle_periods.

The setpoint stream is rebuilt from ``hardware/setpoints`` (msg/SetpointChunk) with the bridge's
replacement rule (docs/architecture.md, SetpointChunk.msg): a chunk drops every row the stream held
at or after its ``first_cycle``, then appends its own rows. Chunks are applied in the order they
were recorded (the order the hardware received them).

Bus cycles are mapped to time with the (cycle, header.stamp) pairs of ``hardware/status`` (the hardware
stamps a status with the time of the cycle it reports): piecewise linear between them
(:class:`CycleClock`), since the cycle counter holds through a stall of the bus.

``hardware/cycle_periods`` (msg/CyclePeriods) carries every measured start-to-start cycle period;
consecutive messages are contiguous in ``first_cycle``, so the bag holds the per-cycle timing of
the whole recording and any gap (periods lost before they were published) is counted.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Optional, Sequence, Tuple

import numpy as np
import rosbag

from industrial_motion.errors import InvalidInput
from industrial_motion.hardware.buffer import rows_kept_by_chunk

SETPOINT_TOPIC = "hardware/setpoints"
JOINT_STATE_TOPIC = "joint_states"
STATUS_TOPIC = "hardware/status"
CONTROLLER_STATE_TOPIC = "trajectory_server/state"
CYCLE_PERIODS_TOPIC = "hardware/cycle_periods"


class BagContentError(InvalidInput):
    """The bag lacks a topic the reconstruction needs, or its messages are inconsistent."""


@dataclass(frozen=True)
class SetpointStream:
    """Setpoints as the hardware played them, one row per bus cycle.

    Attributes
    ----------
    cycles : (M,) int64, strictly increasing bus cycles (gaps = cycles without a queued setpoint)
    positions : (M, n) rad
    velocities : (M, n) rad/s (NaN where a chunk had no velocities)
    trajectory_ids : (M,) uint64, SetpointChunk.trajectory_id of each row
    period : float, s, SetpointChunk.period
    joint_names : tuple of n str, column order
    chunks : int, number of chunks applied
    replaced_rows : int, rows that a later chunk replaced
    """

    cycles: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    trajectory_ids: np.ndarray
    period: float
    joint_names: Tuple[str, ...]
    chunks: int
    replaced_rows: int


@dataclass(frozen=True)
class JointStateSeries:
    """Measured joint states: t (K,) s (header.stamp), positions (K, n) rad, velocities (K, n) rad/s."""

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    joint_names: Tuple[str, ...]


@dataclass(frozen=True)
class StatusSeries:
    """hardware/status over time (HardwareStatus.msg fields), one entry per message.

    Attributes
    ----------
    t_receive : (S,) s, bag record time
    stamp : (S,) s, header.stamp (time of the reported cycle)
    cycle, buffer_depth, underrun_count, deadline_misses, lost_frames : (S,) int64
    trajectory_id : (S,) uint64, trajectory played at ``cycle``
    cycle_period_mean, cycle_period_p99, cycle_period_max, cycle_jitter_max : (S,) s
    fault : (S,) bool; fault_messages : tuple of the distinct non-empty fault messages
    hardware : str; period : float s (nominal)
    """

    t_receive: np.ndarray
    stamp: np.ndarray
    cycle: np.ndarray
    buffer_depth: np.ndarray
    underrun_count: np.ndarray
    deadline_misses: np.ndarray
    lost_frames: np.ndarray
    trajectory_id: np.ndarray
    cycle_period_mean: np.ndarray
    cycle_period_p99: np.ndarray
    cycle_period_max: np.ndarray
    cycle_jitter_max: np.ndarray
    fault: np.ndarray
    fault_messages: Tuple[str, ...]
    hardware: str
    period: float
    longest_gap: Optional[np.ndarray] = None  # (S,) s, HardwareStatus.longest_gap (None: not recorded)


@dataclass(frozen=True)
class CyclePeriodSeries:
    """hardware/cycle_periods of a bag: every measured cycle period, in cycle order.

    Attributes
    ----------
    cycles : (K,) int64, executed-cycle index of each period (CyclePeriods.first_cycle + position)
    periods : (K,) s, start-to-start period of each cycle
    t_receive : (P,) s, bag time of each message; stamp : (P,) s, header.stamp
    first_cycle : (P,) int64, first_cycle of each message (arrival order)
    missing : int, periods absent between the first and the last recorded cycle (gaps in first_cycle)
    restarts : int, messages whose first_cycle went back (the hardware's cycle count restarted;
        its periods are kept, a new sequence begins)
    hardware : str, CyclePeriods.hardware of the last message
    """

    cycles: np.ndarray
    periods: np.ndarray
    t_receive: np.ndarray
    stamp: np.ndarray
    first_cycle: np.ndarray
    missing: int
    restarts: int
    hardware: str


@dataclass(frozen=True)
class CycleClock:
    """Map bus cycle -> time (s) through the hardware's own (cycle, stamp) samples (hardware/status):
    piecewise linear between them, the nominal ``period`` before the first and after the last.

    The cycle counter is the clock of execution: it holds while no valid process data comes back
    (ethercat/cycle.py), so over a run cycles and wall time are not proportional. One straight line
    through every sample misplaces a row by the stalls accumulated since the middle of the run (30-50 ms
    in a demo with a few host stalls: 0.1-0.2 rad of following error that never happened, at 3.6 rad/s);
    between neighbouring samples (10 ms apart at 100 Hz) a row is off by at most the stall inside them.

    Attributes
    ----------
    cycles : (S,) strictly increasing bus cycles of the samples
    stamps : (S,) s, their header.stamp (the time of the cycle reported), non-decreasing
    period : s, nominal cycle period
    """

    cycles: np.ndarray
    stamps: np.ndarray
    period: float

    def time_of(self, cycles):
        """Times (M,) s of bus ``cycles`` (M,) (a scalar for a scalar)."""
        c = np.asarray(cycles, dtype=float)
        t = np.interp(c, self.cycles, self.stamps)
        t = np.where(c < self.cycles[0], self.stamps[0] + (c - self.cycles[0]) * self.period, t)
        return np.where(c > self.cycles[-1], self.stamps[-1] + (c - self.cycles[-1]) * self.period, t)


def _column_index(chunk_names, joint_names, first_cycle):
    if sorted(chunk_names) != sorted(joint_names) or len(set(chunk_names)) != len(chunk_names):
        raise BagContentError(f"SetpointChunk at first_cycle {first_cycle} names joints {list(chunk_names)}, "
                              f"expected exactly {list(joint_names)}")
    return [list(chunk_names).index(name) for name in joint_names]


def _cut_from(segments, first):
    """Drop every row at or after cycle ``first`` from ``segments`` (in place) by the replacement rule
    (:func:`~industrial_motion.hardware.buffer.rows_kept_by_chunk`); returns how many were dropped.

    Each segment is a contiguous run of rows and the segments are sorted by cycle (each new one
    starts where the rule cut the stream), so the rows at or after ``first`` are a suffix: whole
    segments are dropped from the end, then the last one is cut.
    """
    replaced = 0
    while segments:
        start, p, v, ids = segments[-1]
        kept = rows_kept_by_chunk(start, len(p), first)
        replaced += len(p) - kept
        if kept:
            if kept < len(p):
                segments[-1] = [start, p[:kept], v[:kept], ids[:kept]]
            break
        segments.pop()
    return replaced


def reconstruct_setpoints(chunks: Iterable, joint_names: Optional[Sequence[str]] = None,
                          offsets: Optional[Sequence[int]] = None) -> SetpointStream:
    """Apply SetpointChunk messages in order with the replacement rule.

    Parameters
    ----------
    chunks : iterable of SetpointChunk messages (or objects with the same fields), in arrival order
    joint_names : column order of the result; None = the first chunk's
    offsets : per chunk, cycles the hardware added to its first_cycle (late start from rest, see
        :func:`chunk_offsets`); None = the chunks' own cycles

    Returns
    -------
    SetpointStream

    Raises
    ------
    BagContentError
        No chunk, a chunk whose positions do not have num_cycles x n values, or whose joints differ.
    """
    segments = []  # list of [first cycle, positions (m, n), velocities (m, n), ids (m,)], sorted by cycle
    period = None
    count = replaced = 0
    for index, msg in enumerate(chunks):
        names = tuple(msg.joint_names)
        if joint_names is None:
            joint_names = names
        joint_names = tuple(joint_names)
        n = len(names)
        m = int(msg.num_cycles)
        first = int(msg.first_cycle) + (0 if offsets is None else int(offsets[index]))
        if len(msg.positions) != m * n:
            raise BagContentError(f"SetpointChunk at first_cycle {first} has {len(msg.positions)} positions, "
                                  f"expected num_cycles x joints = {m} x {n}")
        idx = _column_index(names, joint_names, first)
        p = np.asarray(msg.positions, dtype=float).reshape(m, n)[:, idx]
        if len(msg.velocities) == m * n:
            v = np.asarray(msg.velocities, dtype=float).reshape(m, n)[:, idx]
        else:
            v = np.full((m, n), np.nan)
        replaced += _cut_from(segments, first)
        if m:
            segments.append([first, p, v, np.full(m, int(msg.trajectory_id), dtype=np.uint64)])
        period = float(msg.period)
        count += 1
    if count == 0:
        raise BagContentError(f"no {SETPOINT_TOPIC} chunk in the bag: nothing was commanded")
    n = len(joint_names)
    if segments:
        cycles = np.concatenate([start + np.arange(len(p), dtype=np.int64) for start, p, _, _ in segments])
        pos, vel, ids = (np.concatenate([s[k] for s in segments]) for k in range(1, 4))
    else:
        cycles, pos, vel, ids = (np.zeros(0, np.int64), np.zeros((0, n)), np.zeros((0, n)), np.zeros(0, np.uint64))
    return SetpointStream(cycles, pos, vel, ids, period, tuple(joint_names), count, replaced)


def _messages(bag, topic):
    """(bag time s, message) of every message on ``topic`` (with or without a leading slash)."""
    return [(t.to_sec(), msg) for _, msg, t in bag.read_messages(topics=[topic, "/" + topic])]


def read_setpoints(bag, joint_names=None) -> SetpointStream:
    """SetpointStream of an open :class:`rosbag.Bag`."""
    return reconstruct_setpoints((msg for _, msg in _messages(bag, SETPOINT_TOPIC)), joint_names)


def read_joint_states(bag, joint_names) -> JointStateSeries:
    """Measured joint states of an open bag, columns in ``joint_names`` order (messages that lack a
    joint are skipped: another publisher's partial joint_states)."""
    joint_names = tuple(joint_names)
    t, q, qd = [], [], []
    for _, msg in _messages(bag, JOINT_STATE_TOPIC):
        index = {name: i for i, name in enumerate(msg.name)}
        if any(name not in index for name in joint_names):
            continue
        idx = [index[name] for name in joint_names]
        t.append(msg.header.stamp.to_sec())
        q.append(np.asarray(msg.position, dtype=float)[idx])
        qd.append(np.asarray(msg.velocity, dtype=float)[idx] if len(msg.velocity) == len(msg.name)
                  else np.full(len(idx), np.nan))
    if not t:
        raise BagContentError(f"no {JOINT_STATE_TOPIC} message with the joints {list(joint_names)} in the bag")
    order = np.argsort(np.asarray(t), kind="stable")
    return JointStateSeries(np.asarray(t)[order], np.asarray(q)[order], np.asarray(qd)[order], joint_names)


def clock_samples(t_receive, cycle):
    """Indices of the hardware/status messages that are samples of the cycle clock: in arrival order, the
    first message of each cycle and only cycles above every earlier one (a stall repeats a cycle; a count
    that restarted is not mixed in). :func:`cycle_clock` and :func:`read_measured_at_cycles` share them, so
    each measured position sits exactly on a knot of the clock."""
    order = np.argsort(np.asarray(t_receive, dtype=float), kind="stable")
    cycles = np.asarray(cycle, dtype=float)[order]
    ahead = np.ones(len(cycles), dtype=bool)
    ahead[1:] = cycles[1:] > np.maximum.accumulate(cycles)[:-1]
    return order[ahead]


def read_measured_at_cycles(bag, joint_names) -> Optional[JointStateSeries]:
    """hardware/status ``position`` of an open bag as a :class:`JointStateSeries` (columns in ``joint_names``
    order, velocities NaN), at the :func:`clock_samples`; None when no such status carries every joint's
    position."""
    joint_names = tuple(joint_names)
    rows = _messages(bag, STATUS_TOPIC)
    t, q = [], []
    for k in clock_samples([r for r, _ in rows], [m.cycle for _, m in rows]):
        msg = rows[k][1]
        names, position = list(msg.joint_names), getattr(msg, "position", ())   # older bags: no position field
        if len(position) != len(names) or any(name not in names for name in joint_names):
            continue
        t.append(msg.header.stamp.to_sec())
        q.append(np.asarray(position, dtype=float)[[names.index(name) for name in joint_names]])
    if not t:
        return None
    q = np.asarray(q)
    return JointStateSeries(np.asarray(t), q, np.full_like(q, np.nan), joint_names)


def read_status(bag) -> StatusSeries:
    """hardware/status series of an open bag."""
    rows = _messages(bag, STATUS_TOPIC)
    if not rows:
        raise BagContentError(f"no {STATUS_TOPIC} message in the bag")
    msgs = [m for _, m in rows]

    def ints(field):
        return np.array([int(getattr(m, field)) for m in msgs], dtype=np.int64)

    def floats(field):
        return np.array([float(getattr(m, field)) for m in msgs])

    faults = tuple(dict.fromkeys(m.fault_message for m in msgs if m.fault_message))
    return StatusSeries(
        t_receive=np.array([t for t, _ in rows]), stamp=np.array([m.header.stamp.to_sec() for m in msgs]),
        cycle=ints("cycle"), buffer_depth=ints("buffer_depth"), underrun_count=ints("underrun_count"),
        deadline_misses=ints("deadline_misses"), lost_frames=ints("lost_frames"),
        trajectory_id=np.array([int(m.trajectory_id) for m in msgs], dtype=np.uint64),
        cycle_period_mean=floats("cycle_period_mean"), cycle_period_p99=floats("cycle_period_p99"),
        cycle_period_max=floats("cycle_period_max"), cycle_jitter_max=floats("cycle_jitter_max"),
        fault=np.array([bool(m.fault) for m in msgs]), fault_messages=faults, hardware=msgs[-1].hardware,
        period=float(msgs[-1].period),
        longest_gap=np.array([float(getattr(m, "longest_gap", np.nan)) for m in msgs]))


def read_cycle_periods(bag) -> CyclePeriodSeries:
    """hardware/cycle_periods series of an open bag (messages in arrival order).

    Raises
    ------
    BagContentError
        No hardware/cycle_periods message in the bag.
    """
    rows = _messages(bag, CYCLE_PERIODS_TOPIC)
    if not rows:
        raise BagContentError(f"no {CYCLE_PERIODS_TOPIC} message in the bag: no per-cycle timing recorded")
    msgs = [m for _, m in rows]
    firsts = np.array([int(m.first_cycle) for m in msgs], dtype=np.int64)
    counts = np.array([len(m.periods) for m in msgs], dtype=np.int64)
    expected = firsts[:-1] + counts[:-1]                   # first_cycle the next message should have
    step = firsts[1:] - expected
    missing = int(np.sum(step[step > 0]))
    restarts = int(np.count_nonzero(step < 0))
    cycles = np.concatenate([f + np.arange(c, dtype=np.int64) for f, c in zip(firsts, counts)]) if len(msgs) else \
        np.zeros(0, np.int64)
    periods = np.concatenate([np.asarray(m.periods, dtype=float) for m in msgs])
    return CyclePeriodSeries(cycles=cycles, periods=periods, t_receive=np.array([t for t, _ in rows]),
                             stamp=np.array([m.header.stamp.to_sec() for m in msgs]), first_cycle=firsts,
                             missing=missing, restarts=restarts, hardware=msgs[-1].hardware)


def cycle_clock(status: StatusSeries) -> CycleClock:
    """:class:`CycleClock` of the status (cycle, header.stamp) pairs at the :func:`clock_samples`."""
    if len(status.cycle) == 0:
        raise BagContentError("no hardware/status message: bus cycles cannot be placed in time")
    k = clock_samples(status.t_receive, status.cycle)
    return CycleClock(status.cycle[k].astype(float), np.maximum.accumulate(status.stamp[k].astype(float)),
                      float(status.period))


# ------------------------------------------------------------------------------ late starts
def chunk_offsets(chunk_time, chunk_first, chunk_rows, status_time, status_cycle, status_depth):
    """Cycle offset the hardware applied to each chunk, from hardware/status buffer depths.

    A chunk that reaches the hardware after its first cycle for a start from rest is delayed by its
    lateness, and later chunks keep that offset until the next on-time start from rest
    (SetpointBuffer ``cycle_offset``); the bag does not record it. A status at cycle ``c`` with
    ``buffer_depth`` d, taken while chunk j was the last one written (rows ``first_j .. first_j +
    rows_j - 1`` placed ``offset_j`` later), has ``d = first_j + rows_j - 1 + offset_j - c``, so
    ``offset_j = d + c - (first_j + rows_j - 1)``. Chunk j's offset is the most frequent value over
    the statuses recorded between its arrival and the next chunk's (statuses whose hardware had not
    yet received the chunk give outliers; an empty buffer gives no information); chunks without such
    a status keep the previous offset.

    Parameters
    ----------
    chunk_time : (J,) s, bag time of each chunk, arrival order
    chunk_first, chunk_rows : (J,) int, first_cycle and num_cycles
    status_time : (S,) s, bag time; status_cycle, status_depth : (S,) int

    Returns
    -------
    (J,) int64 offsets, >= 0
    """
    ct = np.asarray(chunk_time, float)
    end = np.asarray(chunk_first, np.int64) + np.asarray(chunk_rows, np.int64) - 1
    st = np.asarray(status_time, float)
    est = np.asarray(status_depth, np.int64) + np.asarray(status_cycle, np.int64)
    owner = np.searchsorted(ct, st, side="right") - 1         # last chunk recorded before each status
    owner[np.asarray(status_depth) <= 0] = -1                  # an empty buffer says nothing about where rows went
    offsets = np.zeros(len(ct), dtype=np.int64)
    previous = 0
    for j in range(len(ct)):
        values = est[owner == j] - end[j]
        values = values[values >= 0]
        if len(values):
            vals, counts = np.unique(values, return_counts=True)
            previous = int(vals[np.argmax(counts)])
        offsets[j] = previous
    return offsets


@dataclass(frozen=True)
class DemoBag:
    """Everything the report needs from one bag.

    ``setpoints`` is the played stream: every chunk placed at its first_cycle plus the hardware's
    late-start offset (``offsets``, cycles, :func:`chunk_offsets`); ``chunk_setpoints`` the stream
    exactly as the chunks indexed it.
    """

    setpoints: SetpointStream
    setpoint_times: np.ndarray     # (M,) s, CycleClock time of each played setpoint row
    joint_states: JointStateSeries
    status: StatusSeries
    clock: CycleClock
    chunk_setpoints: SetpointStream
    offsets: np.ndarray            # (J,) int cycles, per chunk in arrival order
    chunk_trajectory_ids: np.ndarray  # (J,) uint64
    cycle_periods: Optional[CyclePeriodSeries] = None  # None: the bag has no hardware/cycle_periods
    #: The positions hardware/status reports measured in its cycle, one per cycle, stamped with the time of
    #: that cycle (the knots of ``clock``: the set at such a stamp is the row of the same cycle, exactly);
    #: None when the status carries no positions (bags recorded before HardwareStatus.position).
    measured_at_cycles: Optional[JointStateSeries] = None

    @property
    def actual(self) -> JointStateSeries:
        """The measurements to compare with the set: ``measured_at_cycles`` when recorded (paired with the
        setpoint row of their cycle), else ``joint_states`` (paired by time through ``clock``)."""
        return self.measured_at_cycles if self.measured_at_cycles is not None else self.joint_states

    def late_starts(self):
        """dict trajectory_id -> largest offset (cycles) the hardware applied to its chunks (non-zero only)."""
        out = {}
        for tid, off in zip(self.chunk_trajectory_ids.tolist(), self.offsets.tolist()):
            if off:
                out[int(tid)] = max(out.get(int(tid), 0), int(off))
        return out


def read_demo_bag(path, joint_names) -> DemoBag:
    """Open the bag at ``path`` and read setpoints (columns in ``joint_names`` order, placed where the
    hardware played them), joint_states, status and, when recorded, hardware/cycle_periods."""
    with rosbag.Bag(path, "r") as bag:
        rows = _messages(bag, SETPOINT_TOPIC)
        joints = read_joint_states(bag, joint_names)
        status = read_status(bag)
        periods = read_cycle_periods(bag) if _messages(bag, CYCLE_PERIODS_TOPIC) else None
        measured = read_measured_at_cycles(bag, joint_names)
    msgs = [m for _, m in rows]
    chunks = reconstruct_setpoints(msgs, joint_names)
    offsets = chunk_offsets([t for t, _ in rows], [m.first_cycle for m in msgs], [m.num_cycles for m in msgs],
                            status.t_receive, status.cycle, status.buffer_depth)
    played = reconstruct_setpoints(msgs, joint_names, offsets)
    clock = cycle_clock(status)
    return DemoBag(played, clock.time_of(played.cycles), joints, status, clock, chunks, offsets,
                   np.array([m.trajectory_id for m in msgs], dtype=np.uint64), periods, measured)
