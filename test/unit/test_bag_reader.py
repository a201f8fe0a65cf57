"""bag_reader: a small real bag written with rosbag's Python API, read back into arrays.

Oracle of the setpoint reconstruction: a dict cycle -> row updated with the replacement rule
(a chunk deletes every key >= its first_cycle, then inserts its rows), independent of the
segment-based implementation.
"""
import numpy as np
import pytest
import rosbag
import rospy
from sensor_msgs.msg import JointState

from industrial_motion.msg import CyclePeriods, HardwareStatus, SetpointChunk
from industrial_motion.hardware.buffer import SetpointBuffer
from industrial_motion.hardware.interface import CycleStatistics
from industrial_motion.ros.bag_reader import (BagContentError, chunk_offsets, cycle_clock, read_cycle_periods,
                                              read_demo_bag, read_joint_states, read_setpoints, read_status,
                                              reconstruct_setpoints)

JOINTS = ("j1", "j2", "j3")
PERIOD = 0.001
T0 = 1000.0  # s, time of cycle 0


def chunk(first_cycle, positions, trajectory_id=1, names=JOINTS, velocities=True):
    p = np.asarray(positions, dtype=float)
    msg = SetpointChunk()
    msg.trajectory_id = trajectory_id
    msg.first_cycle = first_cycle
    msg.period = PERIOD
    msg.joint_names = list(names)
    msg.num_cycles = len(p)
    msg.positions = p.ravel().tolist()
    msg.velocities = (2.0 * p).ravel().tolist() if velocities else []
    return msg


def status(cycle, trajectory_id=0, fault=False):
    msg = HardwareStatus()
    msg.header.stamp = rospy.Time.from_sec(T0 + cycle * PERIOD)
    msg.hardware = "sim"
    msg.cycle = cycle
    msg.period = PERIOD
    msg.trajectory_id = trajectory_id
    msg.fault = fault
    msg.fault_message = "drive 3 fault" if fault else ""
    msg.deadline_misses = cycle // 100
    msg.cycle_period_mean = PERIOD
    return msg


def joint_state(t, q, names=JOINTS):
    msg = JointState()
    msg.header.stamp = rospy.Time.from_sec(t)
    msg.name = list(names)
    msg.position = list(q)
    msg.velocity = [0.0] * len(q)
    return msg


def oracle(chunks):
    rows = {}
    for c in chunks:
        n = len(c.joint_names)
        idx = [list(c.joint_names).index(j) for j in JOINTS]
        p = np.asarray(c.positions).reshape(c.num_cycles, n)[:, idx]
        for k in [k for k in rows if k >= c.first_cycle]:
            del rows[k]
        for i in range(c.num_cycles):
            rows[c.first_cycle + i] = (p[i], c.trajectory_id)
    cycles = sorted(rows)
    return np.array(cycles), np.array([rows[k][0] for k in cycles]), np.array([rows[k][1] for k in cycles])


def write_bag(path, messages):
    with rosbag.Bag(path, "w") as bag:
        for topic, msg, t in messages:
            bag.write(topic, msg, rospy.Time.from_sec(t))


def test_a_later_chunk_replaces_the_rows_from_its_first_cycle_on(tmp_path):
    a = chunk(100, np.arange(30).reshape(10, 3))                 # cycles 100..109
    b = chunk(105, 100 + np.arange(24).reshape(8, 3))             # replaces 105..109, appends to 112
    path = str(tmp_path / "replace.bag")
    write_bag(path, [("hardware/setpoints", a, T0), ("hardware/setpoints", b, T0 + 0.01)])
    with rosbag.Bag(path) as bag:
        s = read_setpoints(bag)
    np.testing.assert_array_equal(s.cycles, np.arange(100, 113))
    np.testing.assert_array_equal(s.positions[:5], np.arange(15).reshape(5, 3))
    np.testing.assert_array_equal(s.positions[5:], 100 + np.arange(24).reshape(8, 3))
    np.testing.assert_array_equal(s.velocities, 2.0 * s.positions)
    assert (s.chunks, s.replaced_rows, s.period) == (2, 5, PERIOD)


def test_random_chunk_sequences_match_the_dict_oracle(tmp_path):
    rng = np.random.default_rng(7)
    for trial in range(5):
        chunks, first = [], 0
        for i in range(12):
            first = max(0, first + int(rng.integers(-15, 25)))
            names = JOINTS if rng.random() < 0.5 else ("j3", "j1", "j2")
            chunks.append(chunk(first, rng.normal(size=(int(rng.integers(1, 30)), 3)), trajectory_id=1 + i // 4,
                                names=names))
        path = str(tmp_path / f"random{trial}.bag")
        write_bag(path, [("hardware/setpoints", c, T0 + 0.001 * i) for i, c in enumerate(chunks)])
        with rosbag.Bag(path) as bag:
            s = read_setpoints(bag, JOINTS)
        cycles, pos, ids = oracle(chunks)
        np.testing.assert_array_equal(s.cycles, cycles)
        np.testing.assert_array_equal(s.positions, pos)
        np.testing.assert_array_equal(s.trajectory_ids, ids)


def test_chunk_without_velocities_gives_nan_velocities():
    s = reconstruct_setpoints([chunk(0, np.ones((4, 3)), velocities=False)])
    assert np.all(np.isnan(s.velocities))


def test_no_chunk_or_a_malformed_chunk_is_reported():
    with pytest.raises(BagContentError, match="no hardware/setpoints"):
        reconstruct_setpoints([])
    bad = chunk(0, np.ones((4, 3)))
    bad.num_cycles = 5
    with pytest.raises(BagContentError, match="num_cycles"):
        reconstruct_setpoints([bad])
    with pytest.raises(BagContentError, match="names joints"):
        reconstruct_setpoints([chunk(0, np.ones((2, 3)), names=("j1", "j2", "x"))], JOINTS)


def test_positions_the_status_reports_are_paired_with_the_row_of_their_cycle_through_a_stall(tmp_path):
    """A drive that follows its setpoint 2 mrad behind, a 40 ms stall at cycle 120: compared at the status
    stamps (the knots of the cycle clock) the following error is the 2 mrad, at every sample; joint_states
    stamped in wall time through the same stall, compared with the set at the same time, are not."""
    from industrial_motion.viz.series import interpolate_set

    rows = np.column_stack([np.linspace(0.0, 1.0, 300)] * 3)          # 1 rad in 300 cycles on every joint
    def played(c):
        return T0 + c * PERIOD + (0.04 if c > 120 else 0.0)
    msgs = [("hardware/setpoints", chunk(0, rows), T0 - 0.01)]
    for k in range(0, 300, 10):
        m = status(k)
        m.header.stamp = rospy.Time.from_sec(played(k))
        m.joint_names = list(JOINTS)
        m.position = (rows[k] - 0.002).tolist()
        msgs.append(("hardware/status", m, played(k) + 0.0003))
    for k in range(0, 300, 2):                                        # 500 Hz joint_states, wall-time stamps
        msgs.append(("joint_states", joint_state(played(k), rows[k] - 0.002), played(k) + 0.0001))
    path = str(tmp_path / "paired.bag")
    write_bag(path, sorted(msgs, key=lambda x: x[2]))
    bag = read_demo_bag(path, JOINTS)
    actual = bag.actual
    assert actual is bag.measured_at_cycles and len(actual.t) == 30
    error = interpolate_set(bag.setpoint_times, bag.setpoints.positions, actual.t) - actual.positions
    np.testing.assert_allclose(error, 0.002, atol=1e-9)
    js = bag.joint_states
    inside = (js.t > played(120)) & (js.t < played(130))
    js_error = interpolate_set(bag.setpoint_times, bag.setpoints.positions, js.t) - js.positions
    assert np.abs(js_error[inside] - 0.002).max() > 0.01              # the stall smeared over one interval


def test_without_status_positions_the_joint_states_are_the_actual(tmp_path):
    path = str(tmp_path / "old.bag")
    write_bag(path, [("hardware/setpoints", chunk(0, np.zeros((20, 3))), T0),
                     ("hardware/status", status(0), T0), ("hardware/status", status(10), T0 + 0.01),
                     ("joint_states", joint_state(T0 + 0.002, [0.0, 0.0, 0.0]), T0 + 0.002)])
    bag = read_demo_bag(path, JOINTS)
    assert bag.measured_at_cycles is None and bag.actual is bag.joint_states


def test_joint_states_status_and_cycle_clock_are_read(tmp_path):
    path = str(tmp_path / "all.bag")
    msgs = [("hardware/setpoints", chunk(0, np.zeros((50, 3))), T0)]
    msgs += [("joint_states", joint_state(T0 + 0.002 * k, [k, 2 * k, 3 * k], names=("j2", "j1", "j3")),
              T0 + 0.002 * k) for k in range(20)]
    msgs += [("joint_states", joint_state(T0 + 0.001, [9.0], names=("gripper",)), T0 + 0.001)]  # partial: skipped
    msgs += [("hardware/status", status(10 * k, fault=(k == 3)), T0 + 0.01 * k + 0.0003) for k in range(6)]
    write_bag(path, msgs)
    with rosbag.Bag(path) as bag:
        js = read_joint_states(bag, JOINTS)
        st = read_status(bag)
    np.testing.assert_allclose(js.t, T0 + 0.002 * np.arange(20))
    np.testing.assert_array_equal(js.positions[:, 0], 2 * np.arange(20))   # j1 was the second column
    np.testing.assert_array_equal(js.positions[:, 1], np.arange(20))
    np.testing.assert_array_equal(st.cycle, 10 * np.arange(6))
    assert st.fault.tolist() == [False, False, False, True, False, False]
    assert st.fault_messages == ("drive 3 fault",) and st.hardware == "sim"
    clock = cycle_clock(st)
    assert clock.period == pytest.approx(PERIOD, rel=1e-6)  # stamps are rounded to ns
    assert clock.time_of(1234) == pytest.approx(T0 + 1.234, abs=1e-6)
    bag = read_demo_bag(path, JOINTS)
    np.testing.assert_allclose(bag.setpoint_times, T0 + PERIOD * np.arange(50), rtol=0, atol=1e-6)
    assert bag.cycle_periods is None  # no hardware/cycle_periods recorded
    with rosbag.Bag(path) as b, pytest.raises(BagContentError, match="hardware/cycle_periods"):
        read_cycle_periods(b)


def test_cycle_clock_follows_the_cycle_counter_through_stalls(tmp_path):
    """The cycle counter holds while the bus has no valid process data: three 30 ms stalls early in a 2 s
    run put cycle 2000 90 ms after T0 + 2 s. Every row outside the status intervals with a stall is placed
    exactly, those inside within the stall; one line through every sample (the former clock) put most rows
    more than 5 ms off."""
    stalls = {200: 0.03, 300: 0.03, 350: 0.03}                      # cycle held -> s it was held
    def played(c):                                                  # the true time of cycle c
        return T0 + c * PERIOD + sum(d for k, d in stalls.items() if c > k)
    path = str(tmp_path / "stalls.bag")
    msgs = []
    for k in range(0, 2001, 10):                                    # 100 Hz status, stamp = time of its cycle
        m = status(k)
        m.header.stamp = rospy.Time.from_sec(played(k))
        msgs.append(("hardware/status", m, played(k) + 0.0003))
    for k, d in stalls.items():                                     # statuses during a stall repeat the cycle
        m = status(k)
        m.header.stamp = rospy.Time.from_sec(played(k))
        msgs.append(("hardware/status", m, played(k) + d / 2))
    write_bag(path, sorted(msgs, key=lambda x: x[2]))
    with rosbag.Bag(path) as bag:
        clock = cycle_clock(read_status(bag))
    cycles = np.arange(0, 2001)
    truth = np.array([played(c) for c in cycles])
    error = np.abs(clock.time_of(cycles) - truth)
    assert error.max() <= 0.03 + 1e-6                               # at most the stall inside one interval
    assert np.mean(error > 1e-6) < 0.03                             # exact except the 4 intervals with a stall
    line = np.polyfit(cycles[::10], truth[::10], 1)                 # the former least-squares clock
    assert np.mean(np.abs(np.polyval(line, cycles) - truth) > 0.005) > 0.5
    assert clock.time_of(2100) == pytest.approx(played(2000) + 0.1, abs=1e-9)   # nominal period beyond


def cycle_periods_msg(data, t):
    """CyclePeriods as hardware_node publishes it from a CyclePeriodsData."""
    msg = CyclePeriods()
    msg.header.stamp = rospy.Time.from_sec(t)
    msg.first_cycle = data.first_cycle
    msg.periods = data.periods.astype(np.float32).tolist()
    msg.hardware = "sim"
    return msg


def test_cycle_periods_of_a_real_ring_buffer_are_read_back_in_cycle_order_with_the_gap_counted(tmp_path):
    rng = np.random.default_rng(3)
    truth = PERIOD + rng.normal(0.0, 20e-6, size=3000)          # s, period of cycle k
    starts = T0 + np.concatenate([[0.0], np.cumsum(truth)])
    window = 500
    stats = CycleStatistics(PERIOD, window=window)
    msgs, since = [], 0
    for k, t in enumerate(starts):
        stats.tick(t)
        # The publisher reads after every 100th tick, but stalls between ticks 1000 and 2099. After
        # tick k (0-based) periods 0 .. k - 1 exist: the read at tick 999 ends at period 998, the next
        # one (tick 2099) finds periods 2099 - 500 + 1 = 1600 .. 2098 intact: 999 .. 1599 are lost.
        if k % 100 == 99 and not 1000 <= k < 2000:
            data = stats.periods_since(since)
            msgs.append(("hardware/cycle_periods", cycle_periods_msg(data, t), t + 0.0004))
            since = data.next_cycle
    msgs.append(("hardware/status", status(0), T0))
    path = str(tmp_path / "periods.bag")
    write_bag(path, msgs)
    with rosbag.Bag(path) as bag:
        series = read_cycle_periods(bag)
    lost = np.arange(999, 1600)
    kept = np.setdiff1d(np.arange(2999), lost)                   # the read at tick 2999 ends at 2998
    assert series.missing == len(lost) and series.restarts == 0 and series.hardware == "sim"
    np.testing.assert_array_equal(series.cycles, kept)
    np.testing.assert_allclose(series.periods, truth[kept], rtol=1e-6)  # float32 on the wire
    assert len(series.t_receive) == len(series.first_cycle) == len(msgs) - 1
    # read_demo_bag carries the same series.
    more = [("hardware/setpoints", chunk(0, np.zeros((5, 3))), T0), ("joint_states", joint_state(T0, [0, 0, 0]), T0)]
    write_bag(path, msgs + more)
    demo = read_demo_bag(path, JOINTS)
    np.testing.assert_array_equal(demo.cycle_periods.cycles, kept)


def test_late_start_offsets_are_recovered_from_the_buffer_depth_of_a_real_setpoint_buffer():
    # The hardware side is the package's SetpointBuffer: chunk 1 of trajectory 1 (a start from rest)
    # reaches it 7 cycles late and is delayed by 7, its later chunks keep the offset; the bag records
    # the chunks and 100 Hz statuses (cycle, buffer depth), as a demo run does.
    buffer = SetpointBuffer(JOINTS, PERIOD, np.full(3, 10.0))
    hold = np.zeros(3)
    q = np.stack([0.5 * (1 - np.cos(np.linspace(0, np.pi, 400)))] * 3, axis=1)   # starts at rest at 0
    plan = [(0, 0, np.zeros((150, 3)), 0), (150 + 7, 150, q[:100], 1), (230, 250, q[100:200], 1),
            (330, 350, q[200:400], 1)]                # (arrival cycle, first_cycle, rows, trajectory id)
    chunks, chunk_t, st_t, st_c, st_d = [], [], [], [], []
    played = {}
    for cycle in range(700):
        for arrive, first, rows, tid in plan:
            if arrive == cycle:
                buffer.write_chunk(first, rows, 2.0 * rows, tid)
                chunks.append(chunk(first, rows, tid))
                chunk_t.append(T0 + cycle * PERIOD)
        sp = buffer.next_setpoint(cycle, hold, np.zeros(3))
        played[cycle] = sp.position
        if cycle % 10 == 5:
            st_t.append(T0 + cycle * PERIOD + 1e-4)
            st_c.append(cycle)
            st_d.append(buffer.depth(cycle))
    offsets = chunk_offsets(chunk_t, [c.first_cycle for c in chunks], [c.num_cycles for c in chunks], st_t, st_c,
                            st_d)
    assert offsets.tolist() == [0, 7, 7, 7]
    stream = reconstruct_setpoints(chunks, JOINTS, offsets)
    rows = stream.trajectory_ids == 1
    np.testing.assert_array_equal(stream.cycles[rows], 157 + np.arange(400))
    for c, p in zip(stream.cycles[rows], stream.positions[rows]):
        np.testing.assert_array_equal(p, played[c])
