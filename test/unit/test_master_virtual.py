"""EtherCAT master (pysoem / SOEM) against the virtual CiA 402 drives on a veth pair.

Each test creates its own veth pair (prefix ``ecat``), runs the emulated chain of six drives in a
child process on one end (config/virtual_drives.yaml) and :class:`EthercatMaster` on the other, as
on a real NIC. Ground truth comes from the emulator's own state (``VirtualBusProcess.snapshot``:
the drives' actual and target counts, CiA 402 state), never from the master's view. Needs root.
"""
import math
import os
import time

import numpy as np
import pytest

pysoem = pytest.importorskip("pysoem")

from industrial_motion.ethercat import cia402  # noqa: E402
from industrial_motion.ethercat.config import config_from_dict, load_config  # noqa: E402
from industrial_motion.model.limits import JointLimits  # noqa: E402
from industrial_motion.ethercat.bringup import (BringUpError, DriveIo, SlaveMismatch, close_bus,  # noqa: E402
                                               configure_to_safeop, open_bus)
from industrial_motion.ethercat.faults import BusHealth  # noqa: E402
from industrial_motion.ethercat.faults import FaultCause  # noqa: E402
from industrial_motion.ethercat.master import EthercatMaster  # noqa: E402
from industrial_motion.ethercat.virtual import veth  # noqa: E402
from industrial_motion.ethercat.virtual.bus import FaultKind  # noqa: E402
from industrial_motion.ethercat.virtual.bus_process import VirtualBusProcess  # noqa: E402

pytestmark = [pytest.mark.root, pytest.mark.skipif(os.geteuid() != 0, reason="needs root for veth and raw sockets")]

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
ETHERCAT_CONFIG = os.path.join(REPO, "config", "ethercat.yaml")
VIRTUAL_CONFIG = os.path.join(REPO, "config", "virtual_drives.yaml")
N = 6
LIMITS = JointLimits(lower=np.full(N, -2.5), upper=np.full(N, 2.5), max_velocity=np.full(N, 2.0),
                     max_acceleration=np.full(N, 10.0))
#: SCHED_FIFO priority of the emulator threads: above the master's cycle thread (config 80), which
#: busy-polls for the reply and would otherwise keep an emulator on the same core from answering.
EMULATOR_PRIORITY = 90
FINAL_TOLERANCE = 1e-4  # rad, at rest after the motion (a few encoder counts)
_counter = [0]


def _names():
    _counter[0] += 1
    tag = f"{os.getpid() % 10000:04d}{_counter[0]:02d}"
    return f"ecat{tag}m", f"ecat{tag}s"


@pytest.fixture
def rig():
    master_if, slave_if = _names()
    pair = veth.create(master_if, slave_if)
    bus = None
    try:
        bus = VirtualBusProcess.from_config(VIRTUAL_CONFIG, slave_if).start()
        realtime_emulator(bus.pid)
        rig = Rig(master_if, bus)
        yield rig
        rig.close()
    finally:
        if bus is not None:
            bus.stop()
        veth.remove(pair)


def realtime_emulator(pid, priority=EMULATOR_PRIORITY):
    """SCHED_FIFO for every thread of the emulator process: real drives answer in hardware, so
    the emulated ones must not wait behind the other processes of this shared machine."""
    for tid in os.listdir(f"/proc/{pid}/task"):
        os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(priority))


class Rig:
    def __init__(self, master_if, bus):
        self.master_if = master_if
        self.bus = bus
        self.config = load_config(ETHERCAT_CONFIG, interface=master_if)
        self.scaling = self.config.scaling()
        self.master = None

    def start(self, config=None, limits=LIMITS):
        self.master = EthercatMaster(config or self.config, limits)
        self.master.start()
        return self.master


    def close(self):
        if self.master is not None:
            self.master.stop()

    def drives(self):
        """(actual rad, target rad, CiA 402 states) from the emulator itself."""
        snap = self.bus.snapshot()
        actual = self.scaling.to_radians(np.array([s.position_actual for s in snap], dtype=np.int64))
        target = self.scaling.to_radians(np.array([s.target_position for s in snap], dtype=np.int64))
        return actual, target, [s.cia402_state for s in snap]

    def move(self, delta, duration, lead_cycles=30, trajectory_id=7):
        """Quintic rest-to-rest move by ``delta`` (n,) rad over ``duration`` s, written as one chunk.

        Returns (first_cycle, positions (M, n)).
        """
        master = self.master
        start = master.read().position
        period = master.period
        m = int(round(duration / period)) + 1
        s = np.linspace(0.0, 1.0, m)
        blend = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5          # paper Eq. 11 (rest to rest)
        dblend = (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / duration
        positions = start + np.outer(blend, delta)
        velocities = np.outer(dblend, delta)
        first = master.status().cycle + lead_cycles
        master.setpoint_buffer.write_chunk(first, positions, velocities, trajectory_id)
        return first, positions


def wait_at_rest(rig, joints, timeout=3.0, hold_cycles=200):
    """Wait until the emulated drives ``joints`` are at rest (velocity actual 0), then for
    ``hold_cycles`` more frames reached the emulator; returns (actual before, actual after) in rad."""
    def at_rest():
        snap = rig.bus.snapshot()
        return all(abs(snap[k].velocity_actual) < 1.0 for k in joints)  # counts/s
    assert wait_for(at_rest, timeout), f"drives {list(joints)} did not come to rest"
    before, _, _ = rig.drives()
    frames = rig.bus.stats().frames_received
    assert wait_for(lambda: rig.bus.stats().frames_received >= frames + hold_cycles, timeout)
    after, _, _ = rig.drives()
    return before, after


def wait_for(predicate, timeout, step=0.01):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        value = predicate()
        if value:
            return value
        time.sleep(step)
    return predicate()


# ---------------------------------------------------------------- bring-up
def test_bring_up_reaches_op_and_operation_enabled_without_moving_any_drive(rig):
    before, _, _ = rig.drives()
    master = rig.start()
    st = master.status()
    assert st.slave_al_states == (8,) * N
    assert st.drive_states == ("OPERATION_ENABLED",) * N
    assert not st.fault
    actual, target, states = rig.drives()
    assert states == ["OPERATION_ENABLED"] * N
    # target = actual before enabling: nothing jumped, nothing moved
    np.testing.assert_allclose(target, actual, atol=2 * math.pi / rig.scaling.counts_per_joint_rev.min() * 2)
    np.testing.assert_allclose(actual, before, atol=1e-6)
    np.testing.assert_allclose(master.read().position, actual, atol=1e-6)


def test_bring_up_writes_the_process_data_watchdog_above_the_bus_timeout(rig):
    import struct
    rig.start()
    cfg = rig.config
    assert cfg.sm_watchdog > cfg.bus_timeout
    for k in range(1, N + 1):  # ESC 0x0400 divider (40 ns ticks, +2), 0x0420 time: read in the emulator
        divider = struct.unpack("<H", rig.bus.register(k, 0x0400, 2))[0]
        time_counts = struct.unpack("<H", rig.bus.register(k, 0x0420, 2))[0]
        assert abs((divider + 2) * 40e-9 * time_counts - cfg.sm_watchdog) < 1e-4, (k, divider, time_counts)


def test_bring_up_resets_a_drive_that_starts_in_fault(rig):
    rig.bus.inject(FaultKind.DRIVE_FAULT, slave=3, error_code=0x2310)
    assert rig.drives()[2][2] in ("FAULT", "FAULT_REACTION_ACTIVE")
    master = rig.start()
    assert master.status().drive_states == ("OPERATION_ENABLED",) * N


def test_bring_up_configures_the_bus_again_when_soems_mapping_read_back_loses_a_reply(rig, caplog):
    """The reply to SOEM's read-back of slave 2's TxPDO entry 2 (0x1A00:02, position actual, 32 bit)
    is lost: SOEM counts the entry as 0 bits and sizes the inputs 13 B for the 17 B TxPDO (the
    failure of a fresh-clone test run). The master reads the slave's mapping objects itself, finds
    the configured mapping, configures the bus again and comes up; the drives then follow."""
    rig.bus.inject(FaultKind.LOSE_UPLOAD_REPLY, slave=2, value=2, error_code=0x1A00)
    with caplog.at_level("WARNING", logger="industrial_motion.ethercat.bringup"):
        master = rig.start()
    warnings = [r.getMessage() for r in caplog.records]
    # (a host stall beyond the 20 ms return timeout could lose another reply: only the first is ours)
    assert warnings and "slave 2 'j2_drive'" in warnings[0] and "inputs 13 B" in warnings[0] \
        and "configuring the bus again (attempt 2 of 3)" in warnings[0], warnings
    assert master.status().drive_states == ("OPERATION_ENABLED",) * N
    first, positions = rig.move(np.array([0.2, -0.2, 0.2, -0.2, 0.2, -0.2]), duration=0.5)
    assert wait_for(lambda: master.read().cycle > first + len(positions) + 200, 5.0)
    assert not master.status().fault, master.status().fault_message
    actual, _, states = rig.drives()
    np.testing.assert_allclose(actual, positions[-1], atol=FINAL_TOLERANCE)
    assert states == ["OPERATION_ENABLED"] * N


def test_bring_up_to_safeop_holds_when_every_reply_comes_4_ms_late(rig, monkeypatch):
    """SOEM waits 2 ms for a reply (6 ms for a mailbox write) by default: a host stall longer than
    that made the reply a lost frame (plain SOEM with every reply 4 ms late: config_init 41 s,
    config_map failed). Bring-up configures with SOEM's return timeout at BRINGUP_RETURN_TIMEOUT_US
    and restores it; with every reply 4 ms late the process image comes out right."""
    from industrial_motion.ethercat import bringup
    rig.bus.inject(FaultKind.DELAY_FRAMES, value=0.004)
    cfg = rig.config
    io = [DriveIo(s) for s in cfg.slaves]
    default = pysoem.settings.timeouts.ret
    in_effect = []
    configure = bringup._init_and_map

    def recording(bus, cfg):
        in_effect.append(pysoem.settings.timeouts.ret)
        configure(bus, cfg)

    monkeypatch.setattr(bringup, "_init_and_map", recording)
    bus, _ = open_bus(cfg)
    try:
        configure_to_safeop(bus, cfg, io, BusHealth(N))
        assert [(len(s.input), len(s.output)) for s in bus.slaves] == [(d.tx_size, d.rx_size) for d in io]
        assert in_effect and set(in_effect) == {max(default, bringup.BRINGUP_RETURN_TIMEOUT_US)}, in_effect
        assert pysoem.settings.timeouts.ret == default
    finally:
        rig.bus.inject(FaultKind.CLEAR)
        close_bus(bus)


def test_mismatched_product_code_is_refused_naming_the_slave(rig):
    raw = _raw_config(rig.master_if)
    raw["slaves"][2]["product_code"] = 0x1234
    with pytest.raises(SlaveMismatch, match=r"slave 3 'j3_drive'.*product 0x00001234.*found vendor 0x56445256, "
                                            r"product 0x00000402"):
        rig.start(config_from_dict(raw))


def test_missing_slave_is_refused_naming_it(rig):
    raw = _raw_config(rig.master_if)
    raw["slaves"].append(dict(raw["slaves"][-1], name="j7_drive", joint="joint_7"))
    limits = JointLimits(**{f: np.append(getattr(LIMITS, f), getattr(LIMITS, f)[-1]) for f in
                            ("lower", "upper", "max_velocity", "max_acceleration")})
    with pytest.raises(SlaveMismatch, match=r"slave 7 'j7_drive'.* is missing: only 6 slaves found"):
        EthercatMaster(config_from_dict(raw), limits).start()


def test_unknown_interface_is_refused_with_the_capability_hint(rig):
    raw = _raw_config("ecat_nonexist")
    with pytest.raises(BringUpError, match=r"cannot open interface 'ecat_nonexist'.*CAP_NET_RAW"):
        EthercatMaster(config_from_dict(raw), LIMITS).start()


def _raw_config(interface):
    import yaml

    with open(ETHERCAT_CONFIG) as f:
        raw = yaml.safe_load(f)
    raw["interface"] = interface
    return raw


# ---------------------------------------------------------------- motion
def test_setpoint_stream_is_followed_within_the_following_error_window(rig):
    master = rig.start()
    delta = np.array([0.4, -0.3, 0.2, -0.5, 0.3, 0.6])
    first, positions = rig.move(delta, duration=1.0)
    errors, samples = [], 0
    end = first + len(positions) + 300
    while master.read().cycle < end:
        state = master.read()
        k = state.cycle - first
        if 0 <= k < len(positions):
            errors.append(np.abs(positions[k] - state.position))
            samples += 1
        time.sleep(0.003)
    window = rig.config.slaves[0].following_error_window_counts / rig.scaling.counts_per_radian
    assert not master.status().fault, master.status().fault_message
    assert samples > 100
    assert np.max(errors) < window.min(), f"max following error {np.max(errors, axis=0)} rad, window {window} rad"
    actual, target, states = rig.drives()  # ground truth from the emulated drives
    np.testing.assert_allclose(actual, positions[-1], atol=FINAL_TOLERANCE)
    np.testing.assert_allclose(target, positions[-1], atol=1e-6)
    assert states == ["OPERATION_ENABLED"] * N


# ---------------------------------------------------------------- software safety
def test_setpoint_step_beyond_velocity_limit_is_refused_and_drives_hold(rig):
    master = rig.start()
    start = master.read().position
    jump = start.copy()
    jump[1] += 0.05  # 50 mrad in one 1 ms cycle = 50 rad/s >> 2 rad/s
    master.setpoint_buffer.write_chunk(master.status().cycle + 20, np.vstack([start, jump, jump]), None, 3)
    fault = wait_for(lambda: master.fault, 1.0)
    assert fault is not None and fault.cause is FaultCause.STEP_LIMIT and fault.joint == "joint_2"
    assert "slave 2 'j2_drive'" in master.status().fault_message
    time.sleep(0.1)
    actual, target, states = rig.drives()
    np.testing.assert_allclose(target, start, atol=1e-6)  # the jump never reached a drive
    assert states == ["OPERATION_ENABLED"] * N


def test_setpoint_beyond_joint_limit_is_refused(rig):
    upper = LIMITS.upper.copy()
    upper[4] = 0.3  # joint 5: rad
    limits = JointLimits(LIMITS.max_velocity, LIMITS.max_acceleration, LIMITS.lower, upper)
    master = rig.start(limits=limits)
    delta = np.zeros(N)
    delta[4] = 0.6  # joint 5 towards +0.6 rad > upper 0.3 rad, peak 0.56 rad/s
    rig.move(delta, duration=2.0)
    fault = wait_for(lambda: master.fault, 3.0)
    assert fault is not None and fault.cause is FaultCause.JOINT_LIMIT and fault.joint == "joint_5", fault
    assert "slave 5 'j5_drive'" in fault.message() and "outside" in fault.message()
    actual_a, actual_b = wait_at_rest(rig, range(N))
    # a controlled stop from at most max_velocity within max_acceleration: braking distance v^2 / 2a
    braking = limits.max_velocity[4] ** 2 / (2 * limits.max_acceleration[4])
    assert upper[4] - 0.01 < actual_b[4] <= upper[4] + braking
    np.testing.assert_allclose(actual_b, actual_a, atol=1e-6)  # at rest, holding


# ---------------------------------------------------------------- stalls
def _move_through_a_stall(rig, stall):
    """A fast move (peak 1.875 rad/s of the 2 rad/s limit) with a stall of the cycle injected mid-motion."""
    master = rig.start()
    delta = np.array([0.5, -0.5, 0.5, -0.5, 0.5, -0.5])
    first, positions = rig.move(delta, duration=0.5)
    assert wait_for(lambda: master.read().cycle > first + 200, 3.0)  # mid-motion, near peak velocity
    gaps_before, stalls = master.status().gaps_over_2ms, master.stalls_taken
    master.inject_stall(stall)
    # the event itself: the cycle slept the stall (the loaded host adds gaps of its own, so a gap
    # count above the one before is not yet the injected one)
    assert wait_for(lambda: master.stalls_taken > stalls, 2.0)
    return master, first, positions, gaps_before


@pytest.mark.parametrize("stall", [0.005, 0.020, 0.060])
def test_a_stall_shorter_than_the_bus_timeout_is_counted_and_the_motion_continues_without_a_step(rig, stall):
    master, first, positions, gaps_before = _move_through_a_stall(rig, stall)
    # the next valid cycle after the stall records a gap at least as long as the stall
    assert wait_for(lambda: master.status().longest_gap >= stall, 2.0), master.status().longest_gap
    assert wait_for(lambda: master.status().gaps_over_2ms > gaps_before, 2.0)
    end = first + len(positions) + 300
    assert wait_for(lambda: master.read().cycle > end or master.fault, 5.0)
    # no fault: neither the master's step check nor the drives' own (0x8612 reference limit)
    assert master.fault is None, master.fault.message()
    actual, target, states = rig.drives()
    assert states == ["OPERATION_ENABLED"] * N and all(s.error_code == 0 for s in rig.bus.snapshot())
    # every row played in order: the drives end where the trajectory ends
    np.testing.assert_allclose(target, positions[-1], atol=1e-6)
    np.testing.assert_allclose(actual, positions[-1], atol=FINAL_TOLERANCE)


def test_a_stall_longer_than_the_bus_timeout_is_a_fault_and_a_clean_stop(rig):
    cfg = rig.config
    stall = cfg.bus_timeout + 0.1
    assert stall < cfg.sm_watchdog  # the master's stop, not the drives' watchdog
    master, first, positions, _ = _move_through_a_stall(rig, stall)
    fault = wait_for(lambda: master.fault, 2.0)
    # judged by time: the stall itself, or the first frame after it not answered in time
    assert fault is not None and fault.cause in (FaultCause.PROCESS_DATA_TIMEOUT, FaultCause.NO_FRAME), fault
    assert f"> bus_timeout {cfg.bus_timeout * 1e3:.1f} ms" in fault.message(), fault.message()
    # a clean stop: the drives ramp to rest (no drive fault) short of the end, and hold
    held_a, held_b = wait_at_rest(rig, range(N))
    np.testing.assert_allclose(held_b, held_a, atol=1e-6)
    assert np.all(np.abs(held_b - positions[-1]) > 1e-3)
    assert [s.cia402_state for s in rig.bus.snapshot()] == ["OPERATION_ENABLED"] * N
    assert master.reset().success


# ---------------------------------------------------------------- faults
FAULTS = [
    # kind, slave, value, error_code, expected cause(s), named slave (1-based), max detection cycles
    # a bus fault is judged by time: a host stall inside the silence makes it a process data timeout
    ("frames dropped", FaultKind.DROP_FRAMES, 0, 1.0, 0, (FaultCause.NO_FRAME, FaultCause.WORKING_COUNTER,
                                                          FaultCause.PROCESS_DATA_TIMEOUT), 1, "fault"),
    ("slave unplugged", FaultKind.UNPLUG, 4, 0.0, 0, (FaultCause.WORKING_COUNTER, FaultCause.SLAVE_STATE,
                                                      FaultCause.NO_FRAME, FaultCause.PROCESS_DATA_TIMEOUT), 4, "fault"),
    ("drive fault", FaultKind.DRIVE_FAULT, 2, 0.0, 0x2310, (FaultCause.DRIVE_FAULT,), 2, "drive"),
    ("encoder frozen", FaultKind.FREEZE_ENCODER, 5, 1.0, 0, (FaultCause.ENCODER_FROZEN, FaultCause.DRIVE_FAULT), 5,
     "frozen"),
]


@pytest.mark.parametrize("name,kind,slave,value,error_code,causes,named,budget", FAULTS, ids=[f[0] for f in FAULTS])
def test_injected_fault_is_detected_others_hold_reset_recovers_and_new_motion_runs(
        rig, name, kind, slave, value, error_code, causes, named, budget):
    master = rig.start()
    cfg = rig.config
    delta = np.array([0.3, 0.3, -0.3, 0.3, 0.3, -0.3])
    first, positions = rig.move(delta, duration=1.5)
    wait_for(lambda: master.read().cycle > first + 300, 3.0)  # mid-motion
    before = master.status().cycle
    rig.bus.inject(kind, slave=slave, value=value, error_code=error_code)
    after = master.status().cycle  # the injection took effect between these two cycles
    fault = wait_for(lambda: master.fault, 2.0)
    assert fault is not None, f"{name} not detected"
    # bus faults are judged by time (bus_timeout); the cycle counter stands still without valid data
    allowed = {"fault": 1, "drive": 2, "frozen": cfg.encoder_frozen_cycles}[budget]
    # + 2 cycles: outputs staged one cycle ahead, inputs of the injection cycle sampled at the next frame
    assert fault.cycle - after <= allowed + 2, (
        f"{name}: detected at cycle {fault.cycle}, injected during cycles {before}..{after}, budget {allowed}")
    assert fault.cause in causes, fault.message()
    # the supervisor's diagnosis names the slave (AL status / 0x603F) within a few ms
    assert wait_for(lambda: f"slave {named} '" in master.status().fault_message, 5.0), (
        f"{name}: {master.status().fault_message!r}; faults {[f.message() for f in master.faults]}")
    message = master.status().fault_message
    assert f"slave {named} '{cfg.slaves[named - 1].name}'" in message, message
    assert master.faults and master.faults[0].cause is fault.cause  # every fault kept, the latched one first
    if kind == FaultKind.DRIVE_FAULT:
        assert "0x603F = 0x2310" in message, message
    status = master.status()
    assert status.fault and not status.moving
    # the others hold: at rest and constant (ground truth from the emulator)
    others = [k for k in range(N) if k != slave - 1] if kind != FaultKind.DROP_FRAMES else list(range(N))
    if kind == FaultKind.UNPLUG:
        others = list(range(slave - 1))  # slaves behind the unplugged one lost their frames too
    held_a, held_b = wait_at_rest(rig, others)
    np.testing.assert_allclose(held_b[others], held_a[others], atol=1e-6)
    # the motion was stopped: no drive reached the end of the trajectory
    assert np.all(np.abs(held_b - positions[-1]) > 1e-3)
    # recovery
    rig.bus.inject(FaultKind.CLEAR)
    result = master.reset()
    assert result.success, (f"{result.message}; emulator {rig.bus.stats()}; late replies {master.late_replies}; "
                            f"drives {[(s.cia402_state, s.position_actual, s.target_position) for s in rig.bus.snapshot()]}; "
                            f"faults {[f.message() for f in master.faults]}")
    st = master.status()
    assert not st.fault and st.drive_states == ("OPERATION_ENABLED",) * N and st.slave_al_states == (8,) * N
    actual, target, _ = rig.drives()
    # holds the ACTUAL position, never the old target
    np.testing.assert_allclose(target, actual, atol=1e-4)
    np.testing.assert_allclose(master.read().position, actual, atol=1e-4)
    # a new motion executes
    delta2 = np.full(N, -0.1)
    first2, positions2 = rig.move(delta2, duration=0.5, trajectory_id=8)
    # every row played: the drives' own target is the last row (a late start or lost frames only delay it)
    assert wait_for(lambda: np.allclose(rig.drives()[1], positions2[-1], atol=1e-6) or master.fault, 30.0), (
        f"the new motion did not reach its last row: drives' target {rig.drives()[1]}")
    assert not master.status().fault, master.status().fault_message
    _, final = wait_at_rest(rig, range(N), timeout=30.0)
    np.testing.assert_allclose(final, positions2[-1], atol=FINAL_TOLERANCE)


def test_stop_disables_every_drive_before_the_bus_closes(rig):
    master = rig.start()
    master.stop()
    rig.master = None
    # ground truth from the emulator: de-energised by DISABLE_OPERATION / DISABLE_VOLTAGE, no fault
    snap = rig.bus.snapshot()
    assert [s.cia402_state for s in snap] == ["SWITCH_ON_DISABLED"] * N, [s.cia402_state for s in snap]
    assert all(s.error_code == 0 for s in snap)


def test_control_word_and_mode_reach_the_drive_as_csp(rig):
    rig.start()
    # the drives report CSP (0x6061 = 8) and the PDO remap took effect (statusword mapped first)
    snap = rig.bus.snapshot()
    assert all(cia402.decode_state(s.statusword) is cia402.DriveState.OPERATION_ENABLED for s in snap)
    assert all(s.sync0_active for s in snap) == rig.config.dc_enabled


def test_cycle_periods_since_is_contiguous_and_matches_the_timing_window(rig):
    master = rig.start()
    time.sleep(0.2)
    first = master.cycle_periods_since(0)
    time.sleep(0.2)
    second = master.cycle_periods_since(first.next_cycle)
    rig.close()
    rig.master = None
    rest = master.cycle_periods_since(second.next_cycle)
    periods = np.concatenate([first.periods, second.periods, rest.periods])
    assert first.first_cycle == 0 and second.first_cycle == first.next_cycle
    assert rest.first_cycle == second.next_cycle and len(second.periods) > 0
    # Stopped: one period per recorded cycle start but the last, the same values the statistics use.
    assert rest.next_cycle == master._timing.count - 1 == len(periods)
    np.testing.assert_array_equal(periods, master._timing.periods())
    assert master.timing().cycles == master._timing.count
