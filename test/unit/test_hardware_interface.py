"""SetpointBuffer (chunk replacement, one row per cycle, underrun stop), simulated drives, cycle statistics."""
import time

import numpy as np
import pytest
from event_wait import wait_for

from industrial_motion.errors import InvalidInput
from industrial_motion.ethercat.pacing import CycleTiming
from industrial_motion.hardware.buffer import JOIN_ACCELERATION_FRACTION, SetpointBuffer, join_offset, rows_kept_by_chunk
from industrial_motion.hardware.interface import (CycleStatistics, SetpointChunkData,
                                                  periods_from_ring)
from industrial_motion.hardware.servo_model import ServoModel, SimulatedDrives
from industrial_motion.hardware.sim import SimulatedHardware

NAMES = ("a", "b", "c")
PERIOD = 0.001
AMAX = np.array([10.0, 5.0, 20.0])


def ramp_rows(first_value, velocity, m):
    """(m, 3) positions moving at constant ``velocity`` (3,) rad/s from ``first_value`` (3,)."""
    return first_value + np.outer(np.arange(m) * PERIOD, velocity)


def play(buffer, cycles, q0=np.zeros(3)):
    sps = [buffer.next_setpoint(c, q0, np.zeros(3)) for c in cycles]
    return (np.array([s.position for s in sps]), np.array([s.velocity for s in sps]), sps)


def test_plays_one_row_per_cycle_in_order():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    rows = np.random.default_rng(0).normal(size=(50, 3))
    vel = np.random.default_rng(1).normal(size=(50, 3))
    buf.write_chunk(100, rows, vel, 7)
    p, v, sps = play(buf, range(100, 150))
    np.testing.assert_array_equal(p, rows)
    np.testing.assert_array_equal(v, vel)
    assert all(s.trajectory_id == 7 and not s.underrun for s in sps)
    assert [s.cycle for s in sps] == list(range(100, 150))


def test_holds_initial_position_before_first_chunk_without_underrun():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    q0 = np.array([0.1, -0.2, 0.3])
    p, v, sps = play(buf, range(0, 10), q0)
    np.testing.assert_array_equal(p, np.tile(q0, (10, 1)))
    assert np.all(v == 0) and not any(s.underrun for s in sps) and buf.underrun_count == 0


@pytest.mark.parametrize("run_first, run_rows, chunk_first, kept", [
    (100, 10, 105, 5),   # run at cycles 100..109, chunk from 105: 100..104 stay
    (100, 10, 100, 0),   # chunk from the run's first cycle: every row replaced
    (100, 10, 90, 0),    # chunk from before the run: every row replaced
    (100, 10, 109, 9),   # chunk from the run's last cycle: all but the last row stay
    (100, 10, 110, 10),  # chunk right after the run: every row stays
    (100, 10, 130, 10),  # chunk after a gap: every row stays
    (100, 0, 105, 0),    # empty run
])
def test_the_replacement_rule_keeps_the_rows_before_the_chunk_s_first_cycle(run_first, run_rows, chunk_first, kept):
    # hand-computed: a chunk replaces every row from its first cycle on (msg/SetpointChunk.msg);
    # SetpointBuffer and bag_reader.reconstruct_setpoints both apply the rule through this function
    assert rows_kept_by_chunk(run_first, run_rows, chunk_first) == kept


def test_chunk_replaces_rows_at_and_after_its_first_cycle_and_keeps_earlier_rows():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    old = np.full((100, 3), 1.0)
    new = np.full((30, 3), 2.0)
    buf.write_chunk(0, old, None, 1)
    buf.write_chunk(40, new, None, 2)
    p, _, sps = play(buf, range(0, 70))
    assert np.all(p[:40] == 1.0) and np.all(p[40:70] == 2.0)
    assert [s.trajectory_id for s in sps[38:42]] == [1, 1, 2, 2]


def test_replacement_after_some_rows_were_played_keeps_the_remaining_old_rows():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    old = ramp_rows(np.zeros(3), [1.0, 0.5, 0.0], 100)
    buf.write_chunk(0, old, None, 1)
    play(buf, range(0, 20))
    new = ramp_rows(old[50], [1.0, 0.5, 0.0], 100)
    buf.write_chunk(50, new, None, 2)
    p, _, _ = play(buf, range(20, 150))
    np.testing.assert_allclose(p[:30], old[20:50])
    np.testing.assert_allclose(p[30:], new)


def test_missing_velocities_are_backward_differences_of_positions():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    vel = np.array([0.3, -0.2, 0.1])
    buf.write_chunk(0, ramp_rows(np.zeros(3), vel, 20), None, 1)
    _, v, _ = play(buf, range(0, 20))
    np.testing.assert_allclose(v[1:], np.tile(vel, (19, 1)), atol=1e-12)


def test_depth_counts_rows_after_the_cycle():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    buf.write_chunk(10, np.zeros((20, 3)))
    assert buf.depth(9) == 20 and buf.depth(10) == 19 and buf.depth(29) == 0 and buf.depth(100) == 0


def test_underrun_while_moving_stops_every_joint_within_its_acceleration_limit_on_the_current_direction():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    v0 = np.array([1.0, -1.0, 0.5])
    rows = ramp_rows(np.zeros(3), v0, 100)
    buf.write_chunk(0, rows, np.tile(v0, (100, 1)), 3)
    p, v, sps = play(buf, range(0, 600))
    stop = slice(99, 600)
    acc = np.diff(v[stop], axis=0) / PERIOD
    assert np.all(np.abs(acc) <= AMAX * (1 + 1e-9))
    # Synchronised: the slowest joint (b: 1 rad/s at 5 rad/s^2) sets the duration 0.2 s.
    stop_time = np.max(np.abs(v0) / AMAX)
    rest = np.argmax(np.all(v[100:] == 0.0, axis=1)) + 100
    assert rest - 99 == int(round(stop_time / PERIOD))
    # Closed form: distance v0 * T / 2 along v0, then hold.
    np.testing.assert_allclose(p[-1], rows[-1] + v0 * stop_time / 2, atol=1e-12)
    direction = v0 / np.linalg.norm(v0)
    off_line = (p[99:] - rows[-1]) - np.outer((p[99:] - rows[-1]) @ direction, direction)
    assert np.max(np.abs(off_line)) < 1e-12
    assert all(s.underrun and s.trajectory_id == 0 for s in sps[100:])
    assert buf.underrun_count == 1 and buf.underrun


def test_next_chunk_after_underrun_clears_the_flag_and_plays():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    buf.write_chunk(0, ramp_rows(np.zeros(3), [1.0, 0, 0], 10), None, 1)
    _, _, sps = play(buf, range(0, 400))
    assert sps[-1].underrun
    held = sps[-1].position
    buf.write_chunk(400, np.tile(held, (5, 1)), None, 2)
    _, _, sps = play(buf, range(400, 405))
    assert not any(s.underrun for s in sps) and sps[0].trajectory_id == 2 and buf.underrun_count == 1


def test_rows_behind_a_gap_are_discarded_after_an_underrun():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    buf.write_chunk(0, ramp_rows(np.zeros(3), [1.0, 0, 0], 10), None, 1)
    buf.write_chunk(50, np.full((10, 3), 5.0), None, 2)  # leaves a gap at cycles 10..49
    p, _, sps = play(buf, range(0, 70))
    assert np.all(p[:, 0] < 1.0) and all(s.trajectory_id == 0 for s in sps[10:])


def test_gap_while_at_rest_holds_then_plays_the_later_chunk():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    buf.write_chunk(0, np.zeros((10, 3)), None, 1)
    buf.write_chunk(50, np.zeros((10, 3)), None, 2)
    _, _, sps = play(buf, range(0, 60))
    assert buf.underrun_count == 0 and sps[55].trajectory_id == 2 and sps[30].trajectory_id == 0


@pytest.mark.parametrize("positions, velocities, match", [
    (np.zeros((5, 2)), None, "shape"),
    (np.full((5, 3), np.nan), None, "NaN"),
    (np.zeros((5, 3)), np.zeros((4, 3)), "velocities shape"),
])
def test_write_chunk_rejects_malformed_arrays(positions, velocities, match):
    with pytest.raises(InvalidInput, match=match):
        SetpointBuffer(NAMES, PERIOD, AMAX).write_chunk(0, positions, velocities)


def test_write_reorders_columns_by_joint_name_and_rejects_a_different_period():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    rows = np.array([[1.0, 2.0, 3.0]])
    buf.write(SetpointChunkData(1, 0, PERIOD, ("c", "a", "b"), rows))
    np.testing.assert_array_equal(buf.next_setpoint(0, np.zeros(3), np.zeros(3)).position, [2.0, 3.0, 1.0])
    with pytest.raises(InvalidInput, match="period"):
        buf.write(SetpointChunkData(1, 0, 0.002, NAMES, rows))
    with pytest.raises(InvalidInput, match="joint_names"):
        buf.write(SetpointChunkData(1, 0, PERIOD, ("a", "b", "x"), rows))


def test_buffer_rejects_non_positive_acceleration_limits():
    with pytest.raises(InvalidInput, match="max_acceleration"):
        SetpointBuffer(NAMES, PERIOD, [1.0, 0.0, 1.0])


# ---------------------------------------------------------------------------- simulated drives
def test_following_error_without_feedforward_is_velocity_over_loop_gain():
    bandwidth = 20.0
    servo = ServoModel(bandwidth, 0.0, np.full(3, 10.0), np.full(3, 100.0))
    drives = SimulatedDrives(servo, PERIOD, np.zeros(3))
    v = np.array([0.5, -0.2, 0.1])
    for k in range(3000):
        drives.write(v * k * PERIOD, v)
        drives.step()
    # Steady state of the P loop: before the step q_sp - q = v / (2 pi f_b); the step then moves v T.
    error = v * 2999 * PERIOD - drives.position
    np.testing.assert_allclose(error, v / (2 * np.pi * bandwidth) - v * PERIOD, rtol=1e-6)
    np.testing.assert_allclose(drives.velocity, v, rtol=1e-6)


def test_full_feedforward_tracks_a_constant_velocity_without_following_error():
    servo = ServoModel(40.0, 1.0, np.full(3, 10.0), np.full(3, 100.0))
    drives = SimulatedDrives(servo, PERIOD, np.zeros(3))
    v = np.array([0.5, -0.2, 0.1])
    for k in range(2000):
        drives.write(v * k * PERIOD, v)
        drives.step()
    # Zero error before the step: after it the drive is one step v T ahead of the applied setpoint.
    np.testing.assert_allclose(v * 1999 * PERIOD - drives.position, -v * PERIOD, atol=1e-9)


def test_drive_saturates_velocity_and_acceleration_on_a_position_step():
    vmax, amax = np.array([1.0, 2.0, 3.0]), np.array([5.0, 10.0, 50.0])
    drives = SimulatedDrives(ServoModel(40.0, 1.0, vmax, amax), PERIOD, np.zeros(3))
    vel = []
    for _ in range(10000):
        drives.write(np.full(3, 2.0), np.zeros(3))
        drives.step()
        vel.append(drives.velocity)
    vel = np.array(vel)
    assert np.all(np.abs(vel) <= vmax + 1e-12)
    assert np.all(np.abs(np.diff(vel, axis=0)) <= amax * PERIOD + 1e-12)
    assert np.max(np.abs(vel[:, 0])) == pytest.approx(1.0)  # reached the saturation
    # The saturated loop overshoots (following error beyond the step), then settles.
    assert np.max(np.abs(np.cumsum(vel, axis=0)[:, 0] * PERIOD)) > 2.0
    np.testing.assert_allclose(drives.position, 2.0, atol=1e-4)


def test_unstable_bandwidth_is_rejected():
    with pytest.raises(InvalidInput, match="bandwidth"):
        SimulatedDrives(ServoModel(500.0, 1.0, np.ones(3), np.ones(3)), PERIOD, np.zeros(3))


def test_simulated_hardware_cycle_plays_the_buffer_and_reports_status():
    servo = ServoModel.for_limits(np.full(3, 2.0), AMAX)
    hw = SimulatedHardware(NAMES, PERIOD, AMAX, servo, np.zeros(3), clock=lambda: 100.0)
    rows = ramp_rows(np.zeros(3), [0.5, 0.0, 0.0], 200)
    hw.setpoint_buffer.write_chunk(1, rows, np.tile([0.5, 0.0, 0.0], (200, 1)), 9)
    for _ in range(100):
        hw.run_cycle()
    st = hw.status()
    assert st.cycle == 100 and st.trajectory_id == 9 and st.moving and st.buffer_depth == 100
    assert st.stamp == pytest.approx(100.0 + 100 * PERIOD)
    js = hw.read()
    # The setpoint starts with a velocity step the saturated drive cannot follow: a following error
    # remains after 0.1 s (the loop overshoots to catch up); b and c stay.
    assert js.cycle == 100 and 1e-4 < abs(js.position[0] - rows[98, 0]) < 0.01 and np.all(js.position[1:] == 0.0)
    for _ in range(400):
        hw.run_cycle()
    st = hw.status()
    assert st.underrun and st.underrun_count == 1 and not st.moving
    assert np.abs(hw.read().velocity).max() < 1e-3


def test_cycle_statistics_of_a_known_period_sequence():
    stats = CycleStatistics(0.001)
    t = np.cumsum([0.0] + [0.001] * 98 + [0.003])
    for ti in t:
        stats.tick(ti)
    mean, p99, pmax, jitter = stats.summary()
    assert mean == pytest.approx((0.098 + 0.003) / 99)
    assert pmax == pytest.approx(0.003) and jitter == pytest.approx(0.002) and stats.deadline_misses == 1


def _known_starts(count, period=0.001):
    """(count,) s, cycle start times with distinct periods (0.001 + k µs) so every index is identifiable."""
    return np.cumsum([0.0] + [period + k * 1e-6 for k in range(count - 1)])


def test_cycle_statistics_periods_since_returns_the_periods_of_the_requested_cycles():
    stats = CycleStatistics(0.001, window=64)
    starts = _known_starts(21)
    for t in starts:
        stats.tick(t)
    truth = np.diff(starts)                          # period k = start(k + 1) - start(k), k = 0 .. 19
    d = stats.periods_since(5)
    assert d.first_cycle == 5 and d.next_cycle == 20
    np.testing.assert_allclose(d.periods, truth[5:], rtol=0, atol=1e-15)
    empty = stats.periods_since(20)                  # cycle 20 has no successor yet
    assert empty.first_cycle == 20 and len(empty.periods) == 0


def test_cycle_statistics_periods_since_after_ring_wrap_starts_at_the_oldest_intact_period():
    window = 8
    stats = CycleStatistics(0.001, window=window)
    starts = _known_starts(30)
    truth = np.diff(starts)                          # 29 periods, the ring holds the last 8 slots
    collected, since = [], 0
    for k, t in enumerate(starts):
        stats.tick(t)
        if k % 5 == 4:                               # a reader polling every 5 cycles keeps up: contiguous
            d = stats.periods_since(since)
            assert d.first_cycle == since
            collected.append(d.periods)
            since = d.next_cycle
    np.testing.assert_allclose(np.concatenate(collected), truth[:since], rtol=0, atol=1e-15)
    late = stats.periods_since(0)                    # a stalled reader: 29 - 8 + 1 = 22 is the oldest intact slot
    assert late.first_cycle == 22 and late.next_cycle == 29
    np.testing.assert_allclose(late.periods, truth[22:], rtol=0, atol=1e-15)


def test_periods_from_ring_drops_entries_the_writer_overwrote_during_the_copy():
    window = 8
    starts = np.arange(100, dtype=np.int64) * 1000 + np.arange(100) ** 2   # start k: distinct periods
    ring = np.zeros(window, dtype=np.int64)
    for k in range(12):
        ring[k % window] = starts[k]
    # The writer stores starts 12 and 13 while the reader copies (count 12 before, 14 after).
    first, values = periods_from_ring(ring, 12, 0, 2, lambda: 14)
    # Before the copy, starts 5..11 were intact (periods 5..10); after it, only starts >= 7.
    assert first == 7
    np.testing.assert_array_equal(values, np.diff(starts)[7:11])


def test_cycle_timing_periods_since_wraps_and_converts_ns_to_s():
    timing = CycleTiming(1_000_000, window=16)
    starts_ns = np.round(_known_starts(40) * 1e9).astype(np.int64)
    for t in starts_ns:
        timing.record(int(t))
    truth = np.diff(starts_ns) * 1e-9                # periods 0..38
    d = timing.periods_since(0)
    assert d.first_cycle == 40 - 16 + 1 and d.next_cycle == 39
    np.testing.assert_allclose(d.periods, truth[25:], rtol=0, atol=1e-15)
    d = timing.periods_since(30)
    assert d.first_cycle == 30
    np.testing.assert_allclose(d.periods, truth[30:], rtol=0, atol=1e-15)
    assert len(timing.periods_since(39).periods) == 0
    # The whole-window statistics see the same periods, plus the one of the oldest slot (the slot the
    # writer overwrites next), which the lock-free reader leaves out.
    np.testing.assert_allclose(timing.periods(), truth[24:], rtol=0, atol=1e-15)


def test_simulated_hardware_reports_one_period_per_executed_cycle():
    servo = ServoModel.for_limits(np.full(3, 2.0), AMAX)
    hw = SimulatedHardware(NAMES, PERIOD, AMAX, servo, np.zeros(3))
    assert len(hw.cycle_periods_since(0).periods) == 0
    hw.start()
    try:
        assert wait_for(lambda: hw.status().cycle >= 100, 10.0, poll=0.002)
        first = hw.cycle_periods_since(0)
        assert wait_for(lambda: hw.status().cycle >= first.next_cycle + 100, 10.0, poll=0.002)
    finally:
        hw.stop()
    second = hw.cycle_periods_since(first.next_cycle)
    assert first.first_cycle == 0 and second.first_cycle == first.next_cycle and len(first.periods) > 0
    # The loop ticks once per executed cycle: periods = executed cycles - 1 (the last has no successor).
    executed = hw.status().cycle
    assert second.next_cycle == executed - 1
    assert np.all(np.concatenate([first.periods, second.periods]) > 0.0)


def test_late_chunk_starting_from_rest_is_delayed_and_later_chunks_keep_the_offset():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    buf.write_chunk(0, np.zeros((10, 3)), None, 0)
    play(buf, range(0, 20))  # holding at 0 since cycle 10
    v = np.array([0.5, 0.0, 0.0])
    motion = ramp_rows(np.zeros(3), v, 60) + np.outer(np.ones(60), [0.0, 0, 0])
    motion[0] = 0.5 * AMAX[0] * PERIOD ** 2 * np.array([1, 0, 0])  # first row of a start from rest
    buf.write_chunk(15, motion[:30], None, 4)   # meant for cycle 15, arrives at cycle 19: 5 cycles late
    buf.write_chunk(45, motion[30:], None, 4)   # the writer's next chunk, on its own timeline
    p, _, sps = play(buf, range(20, 90))
    np.testing.assert_allclose(p[:60], motion)  # nothing skipped, nothing replayed
    assert buf.cycle_offset == 5 and buf.late_chunks == 1
    assert sps[0].trajectory_id == 4
    fields = buf.status_fields()
    # Asked for cycle 15, played at 20 (the first cycle after the chunk arrived); margins are
    # counted against the writer's timeline: 15 - 20 for the first chunk, 45 + 5 - 20 for the second.
    assert (fields["started_trajectory_ids"], fields["started_first_cycles"], fields["started_cycles"]) == \
        ((4,), (15,), (20,))
    assert (fields["delivery_margin_min"], fields["delivery_margin_last"], fields["cycle_offset"]) == (-5, 30, 5)


def test_the_hardware_s_own_hold_on_the_bus_timeline_replaces_a_delayed_trajectory_from_its_cycle():
    """After a fault and reset the hardware holds where the drives are: a delayed trajectory's
    offset must not shift that hold row into the future (the old rows would play in between)."""
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    buf.write_chunk(0, np.zeros((10, 3)), None, 0)
    play(buf, range(0, 20))
    motion = ramp_rows(np.zeros(3), [0.5, 0.0, 0.0], 200)
    motion[0] = 0.5 * AMAX[0] * PERIOD ** 2 * np.array([1, 0, 0])
    buf.write_chunk(15, motion, None, 4)  # 5 cycles late: delayed, offset 5
    play(buf, range(20, 60))
    assert buf.cycle_offset == 5
    here = np.array([0.3, 0.0, 0.0])
    buf.write_chunk(60, here[None, :], np.zeros((1, 3)), 0, bus_timeline=True)
    p, _, sps = play(buf, range(60, 80))
    np.testing.assert_allclose(p, np.tile(here, (20, 1)))  # from cycle 60 on: the hold, nothing of id 4
    assert all(sp.trajectory_id == 0 for sp in sps) and buf.cycle_offset == 0


def test_starts_report_each_trajectory_once_and_keep_the_last_few():
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    play(buf, range(0, 5))
    played = 5
    for k in range(1, 12):
        first = 100 * k
        buf.write_chunk(first, ramp_rows(np.zeros(3), [0.1, 0, 0], 10), None, k)
        buf.write_chunk(first + 10, np.zeros((10, 3)), None, k)   # a second chunk of the same trajectory
        play(buf, range(played, first + 20))
        played = first + 20
    starts = buf.starts
    assert [s.trajectory_id for s in starts] == list(range(4, 12))
    assert all(s.first_cycle == s.played_cycle == 100 * s.trajectory_id for s in starts)
    assert buf.status_fields()["delivery_margin_min"] == 80


def stop_rows(p0, v0, a, m):
    """(m, 3) positions and velocities of a stop from p0 (3,) at v0 (3,) rad/s with constant
    deceleration a (3,) rad/s^2, then at rest (the oracle: closed form, not the buffer's profile)."""
    t = np.arange(m)[:, None] * PERIOD
    t_stop = np.abs(v0) / a
    tc = np.minimum(t, t_stop)
    sign = np.sign(v0)
    return p0 + v0 * tc - sign * a * tc**2 / 2.0, np.where(t < t_stop, v0 - sign * a * t, 0.0)


@pytest.mark.parametrize("lateness", [5, 20, 60])
def test_late_chunk_while_moving_joins_the_motion_without_a_step(lateness):
    # moving at 1 rad/s on joint a; a stop bridged at cycle 15 (continuous there) arrives `lateness`
    # cycles after cycle 15 was played. Played as sent, the first row still to play would be
    # a t^2 / 2 behind the motion: 60 cycles late, 0.018 rad in one cycle (18 rad/s).
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    v0 = np.array([1.0, 0.0, 0.0])
    rows = ramp_rows(np.zeros(3), v0, 1000)
    buf.write_chunk(0, rows, np.tile(v0, (1000, 1)), 1)
    arrival = 15 + lateness
    before, v_before, _ = play(buf, range(0, arrival))
    stop_p, stop_v = stop_rows(rows[15], v0, AMAX, 1000)
    buf.write_chunk(15, stop_p, stop_v, 2)
    after, v_after, sps = play(buf, range(arrival, 1015))
    p = np.vstack([before, after])
    v = np.vstack([v_before, v_after])
    acc = np.diff(p, 2, axis=0) / PERIOD**2          # the drive's view: second differences of the positions
    assert np.all(np.abs(acc) <= AMAX * (1.0 + JOIN_ACCELERATION_FRACTION) * (1 + 1e-6) + 1e-6), np.abs(acc).max(0)
    assert np.all(np.abs(np.diff(v, axis=0)) <= AMAX * PERIOD * (1.0 + JOIN_ACCELERATION_FRACTION) + 1e-9)
    assert np.all(np.abs(v[:, 0]) <= 1.0 + 1e-9)     # never faster than the motion it stops
    # the join ends inside the chunk: from there on the chunk's rows exactly, and the stop's rest
    sent = stop_p[arrival - 15:]                      # the chunk's rows of the cycles played after its arrival
    differs = np.nonzero(np.any(np.abs(after - sent) > 1e-12, axis=1))[0]
    assert differs.size and differs.max() == differs.size - 1 < 600   # one join at the start, then as sent
    np.testing.assert_allclose(after[differs.size:], sent[differs.size:], rtol=0, atol=1e-12)
    assert buf.late_chunks == 1 and buf.joined_late_chunks == 1 and buf.cycle_offset == 0
    assert all(s.trajectory_id == 2 for s in sps)


def test_late_discontinuous_chunk_while_moving_is_joined_within_its_rows():
    # a chunk that does not continue the motion at all (half the position, half the speed), 5 cycles late
    buf = SetpointBuffer(NAMES, PERIOD, AMAX)
    rows = ramp_rows(np.zeros(3), [1.0, 0, 0], 100)
    buf.write_chunk(0, rows, None, 1)
    play(buf, range(0, 20))
    buf.write_chunk(15, rows[15:] * 0.5, None, 2)
    p, _, _ = play(buf, range(20, 100))
    assert abs(p[0, 0] - rows[20, 0]) < 1.5e-3      # continues where the motion is (not 0.01 rad back)
    np.testing.assert_allclose(p[-1], rows[99] * 0.5, atol=1e-12)   # and ends on the chunk's last row
    assert buf.cycle_offset == 0 and buf.late_chunks == 1 and buf.joined_late_chunks == 1


def test_join_offset_decays_position_and_velocity_within_the_acceleration_bound():
    dp, dv, amax = np.array([0.01, -0.002, 0.0]), np.array([0.5, 0.1, 0.0]), np.array([5.0, 2.5, 10.0])
    p, v = join_offset(dp, dv, amax, PERIOD, 10_000)
    np.testing.assert_allclose(p[0], dp)
    np.testing.assert_allclose(v[0], dv)
    full = np.vstack([p, np.zeros((3, 3))])        # row m and on: zero offset
    acc = np.diff(full, 2, axis=0) / PERIOD**2
    assert np.all(np.abs(acc) <= amax * 1.01), (np.abs(acc).max(0), amax)
    # the fewest cycles: one cycle less would break the bound of its slowest joint
    m = p.shape[0]
    duration = m * PERIOD
    assert 5.7735 * 0.01 / duration**2 + 3.9402 * 0.5 / duration <= 5.0 * (1 + 1e-3)
    shorter = (m - 1) * PERIOD
    assert 5.7735 * 0.01 / shorter**2 + 3.9402 * 0.5 / shorter > 5.0
    assert join_offset(dp, dv, amax, PERIOD, 7)[0].shape == (7, 3)   # never longer than the chunk


def test_joint_handles_read_the_state_and_command_of_their_joint():
    servo = ServoModel.for_limits(np.full(3, 2.0), AMAX)
    hw = SimulatedHardware(NAMES, PERIOD, AMAX, servo, np.array([0.1, 0.2, 0.3]))
    handle = hw.joint_handle("b")
    assert handle.index == 1 and handle.command is None
    hw.setpoint_buffer.write_chunk(1, np.tile([0.1, 0.25, 0.3], (50, 1)), None, 1)
    for _ in range(50):
        hw.run_cycle()
    assert handle.command == pytest.approx(0.25)
    assert handle.position == pytest.approx(hw.read().position[1]) and 0.2 < handle.position <= 0.25 + 1e-3
    with pytest.raises(InvalidInput, match="'z'"):
        hw.joint_handle("z")


# ---------------------------------------------------------------- stalls of the simulated cycle
class SetpointRecorder:
    """state_sink of the sim: every cycle's number and the setpoint played at it."""

    def __init__(self, hardware):
        self.hardware = hardware
        self.cycles, self.positions = [], []

    def write(self, state):
        sp = self.hardware.setpoint_buffer.last_setpoint
        self.cycles.append(state.cycle)
        self.positions.append(sp.position.copy())


#: s, stall timeout of the stall tests: above this host's own stalls under load (up to 0.18 s seen), so only the
#: injected stall decides (a 50 ms timeout faulted once on a 100 ms host stall under stress-ng).
STALL_TEST_TIMEOUT = 0.3


def _sim_move_with_stall(stall):
    vmax = np.full(3, 2.0)
    hw = SimulatedHardware(NAMES, PERIOD, AMAX, ServoModel.for_limits(vmax, AMAX), np.zeros(3),
                           stall_timeout=STALL_TEST_TIMEOUT)
    recorder = SetpointRecorder(hw)
    hw.state_sink = recorder
    m = 600
    s = np.linspace(0.0, 1.0, m)
    rows = np.outer(10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5, [0.3, -0.2, 0.5])   # <= 1.6 rad/s, 8 rad/s^2
    hw.start()
    first = hw.status().cycle + 20
    hw.setpoint_buffer.write_chunk(first, rows, None, 1)
    assert wait_for(lambda: hw.status().cycle > first + 250, 10.0, poll=0.002)
    hw.inject_stall(stall)
    return hw, recorder, first, rows, vmax


@pytest.mark.parametrize("stall", [0.005, 0.020])
def test_sim_survives_a_stall_below_the_timeout_playing_every_row_in_order(stall):
    hw, recorder, first, rows, vmax = _sim_move_with_stall(stall)
    try:
        assert wait_for(lambda: hw.status().cycle > first + len(rows) + 50, 10.0, poll=0.002)
        status = hw.status()
    finally:
        hw.stop()
    assert not status.fault, status.fault_message
    assert status.gaps_over_2ms >= 1 and status.longest_gap >= stall
    cycles = np.array(recorder.cycles)
    assert np.all(np.diff(cycles) == 1)   # one setpoint per cycle, none skipped
    played = np.array(recorder.positions)
    steps = np.abs(np.diff(played, axis=0))
    assert np.all(steps <= vmax * PERIOD * (1 + 1e-9)), steps.max(axis=0)
    k = cycles.tolist().index(first)
    np.testing.assert_array_equal(played[k:k + len(rows)], rows)


def test_sim_stall_beyond_the_timeout_is_a_fault_a_synchronized_stop_and_a_reset():
    hw, recorder, first, rows, vmax = _sim_move_with_stall(STALL_TEST_TIMEOUT + 0.1)
    try:
        assert wait_for(lambda: hw.status().fault, 10.0, poll=0.002)
        faulted_at = hw.status().cycle
        assert wait_for(lambda: hw.status().cycle > faulted_at + 400, 10.0, poll=0.002)
        status = hw.status()
        with pytest.raises(InvalidInput, match="holds until it is reset"):
            hw.setpoint_buffer.write_chunk(status.cycle + 10, rows[:5], None, 2)
        assert hw.reset().success and not hw.status().fault
        hw.setpoint_buffer.write_chunk(hw.status().cycle + 10, np.tile(recorder.positions[-1], (5, 1)), None, 3)
    finally:
        hw.stop()
    assert f"stall_timeout {STALL_TEST_TIMEOUT * 1e3:.1f} ms" in status.fault_message and not status.moving
    played = np.array(recorder.positions)
    velocity = np.diff(played, axis=0) / PERIOD
    acceleration = np.abs(np.diff(velocity, axis=0)) / PERIOD
    assert np.all(np.abs(velocity) <= vmax * (1 + 1e-9))
    # the stop decelerates within the limits (the motion's own rows accelerate less than AMAX too)
    assert np.all(acceleration <= AMAX * (1 + 1e-6) + 1e-9), acceleration.max(axis=0)
    assert np.all(np.abs(played[-1] - rows[-1]) > 1e-3)  # stopped short of the end, at rest
