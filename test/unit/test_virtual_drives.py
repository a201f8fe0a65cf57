"""Virtual EtherCAT drives driven by the real SOEM master (pysoem) over a veth pair.

Each test creates its own veth pair (unique name, prefix ``vdrv``), starts the emulator in a child
process on one end and a pysoem master on the other, exactly as a user's master would open a NIC.
Needs root (CAP_NET_ADMIN, raw sockets); skipped otherwise.
"""
import math
import os
import struct
import time

import pytest

pysoem = pytest.importorskip("pysoem")

from industrial_motion.ethercat.virtual.bus import FaultKind  # noqa: E402
from industrial_motion.ethercat.virtual.bus_process import VirtualBusProcess  # noqa: E402
from industrial_motion.ethercat.virtual.config import load_drive_descriptions  # noqa: E402
from industrial_motion.ethercat.virtual.coe import SdoAbortCode  # noqa: E402
from industrial_motion.ethercat.virtual.objects import (  # noqa: E402
    ERROR_CODE, ERROR_COMMUNICATION, ERROR_FOLLOWING, ERROR_REFERENCE_LIMIT, FOLLOWING_ERROR_WINDOW,
    IDENTITY, MODE_CSP, SCRATCH_BUFFER, SERVO_MODEL_DESCRIPTION, SM_OUTPUT_PARAMETER, STATUSWORD, TXPDO_ASSIGN,
    TXPDO_MAPPING)
from industrial_motion.ethercat.virtual.registers import AlStatusCode  # noqa: E402
from event_wait import wait_for  # noqa: E402
from veth_pair import veth_pair  # noqa: E402

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="needs root for veth and raw sockets")

CONFIG = os.path.join(os.path.dirname(__file__), "..", "..", "config", "virtual_drives.yaml")
N_SLAVES = 6
RX = struct.Struct("<HiB")  # controlword, target position, modes of operation (default RxPDO 0x1600)
TX = struct.Struct("<HiiiHb")  # statusword, position, velocity, following error, error code, mode display
PERIOD = 0.001  # s
RECEIVE_TIMEOUT_US = 2000
OP_TIMEOUT = 20.0  # s
# Real ESCs answer in hardware whatever the host load; the emulator's bus thread gets SCHED_FIFO so
# the other processes of this shared machine cannot make it miss SOEM's timeouts.
EMULATOR_RT_PRIORITY = 10


class Rig:
    """veth pair + emulator process + pysoem master."""

    def __init__(self):
        self._veth = veth_pair("vdrv")
        self.pair = self._veth.__enter__()
        self.master_if, self.slave_if = self.pair.master_if, self.pair.slave_if
        self.descriptions = load_drive_descriptions(CONFIG)
        try:
            self.bus = VirtualBusProcess(self.descriptions, self.slave_if,
                                         realtime_priority=EMULATOR_RT_PRIORITY).start()
        except Exception:
            self._veth.__exit__(None, None, None)
            raise
        self.master = pysoem.Master()
        self.master.open(self.master_if)

    def close(self):
        try:
            self.master.close()
        finally:
            self.bus.stop()
            self._veth.__exit__(None, None, None)

    # -- helpers a user's master would have
    def to_safe_op(self):
        assert self.master.config_init() == N_SLAVES
        self.master.config_map()
        assert self.master.state_check(pysoem.SAFEOP_STATE, 500_000) == pysoem.SAFEOP_STATE

    def to_op(self):
        self.to_safe_op()
        self.request_op()

    def request_op(self):
        self.master.state = pysoem.OP_STATE
        self.master.write_state()
        deadline = time.monotonic() + OP_TIMEOUT  # generous: a loaded host stalls the cycles
        while time.monotonic() < deadline:
            self.cycle()
            if self.master.state_check(pysoem.OP_STATE, 1000) == pysoem.OP_STATE:
                return
        raise AssertionError(f"slaves did not reach OP within {OP_TIMEOUT} s")

    def cycle(self):
        self.master.send_processdata()
        wkc = self.master.receive_processdata(RECEIVE_TIMEOUT_US)
        time.sleep(PERIOD)
        return wkc

    def set_outputs(self, controlword, targets, mode=MODE_CSP):
        for s, t in zip(self.master.slaves, targets):
            s.output = RX.pack(controlword, int(t), mode)

    def inputs(self, k):
        return TX.unpack(bytes(self.master.slaves[k].input))

    def enable(self):
        """CiA 402 enable sequence with target = actual position; returns the actual positions."""
        self.cycle()
        actual = [self.inputs(k)[1] for k in range(N_SLAVES)]
        for cw in (0x0006, 0x0007, 0x000F):
            self.set_outputs(cw, actual)
            for _ in range(3):
                self.cycle()
        return actual


@pytest.fixture
def rig():
    r = Rig()
    try:
        yield r
    finally:
        r.close()


def counts_per_rad(desc):
    return desc.servo.counts_per_revolution * desc.servo.gear_ratio / (2 * math.pi)


def test_config_init_finds_configured_slaves_with_identities(rig):
    assert rig.master.config_init() == N_SLAVES
    for k, (slave, desc) in enumerate(zip(rig.master.slaves, rig.descriptions)):
        assert slave.name == desc.name
        assert (slave.man, slave.id, slave.rev) == (desc.vendor_id, desc.product_code, desc.revision)
        serial = struct.unpack("<I", slave.sdo_read(IDENTITY, 4))[0]
        assert serial == desc.serial
    assert rig.master.state_check(pysoem.PREOP_STATE, 500_000) == pysoem.PREOP_STATE


def test_config_map_sizes_io_map_from_pdo_mapping_and_expected_wkc(rig):
    assert rig.master.config_init() == N_SLAVES
    size = rig.master.config_map()
    assert size == N_SLAVES * (RX.size + TX.size)
    assert rig.master.expected_wkc == N_SLAVES * 3  # LRW: +2 outputs, +1 inputs per slave
    for slave in rig.master.slaves:
        assert len(slave.output) == RX.size and len(slave.input) == TX.size


def test_all_slaves_reach_op_and_process_data_wkc_is_expected(rig):
    rig.to_op()
    wkcs = [rig.cycle() for _ in range(50)]
    assert wkcs == [rig.master.expected_wkc] * 50
    assert all(s.al_state_name == "OP" for s in rig.bus.snapshot())


def test_safe_op_process_data_wkc_counts_outputs_and_inputs(rig):
    rig.to_safe_op()
    # SM2 and SM3 open on PRE-OP -> SAFE-OP (ETG.1000.6 6.4.1): LRW +1 read, +2 write per slave
    assert rig.cycle() == rig.master.expected_wkc == 3 * N_SLAVES
    assert all(s.cia402_state == "SWITCH_ON_DISABLED" for s in rig.bus.snapshot())


def _dc_to_op(rig):
    """config_init/map/dc, SYNC0 1 ms on every slave, then OP (the first pulse comes 100 ms later)."""
    assert rig.master.config_init() == N_SLAVES
    rig.master.config_map()
    assert rig.master.config_dc()
    rig.cycle()
    before = rig.master.dc_time
    for slave in rig.master.slaves:
        slave.dc_sync(1, 1_000_000)
    assert rig.master.state_check(pysoem.SAFEOP_STATE, 500_000) == pysoem.SAFEOP_STATE
    rig.request_op()
    return before


def test_config_dc_and_sync0_activation(rig):
    before = _dc_to_op(rig)
    assert all(s.sync0_active for s in rig.bus.snapshot())
    start = struct.unpack("<Q", rig.bus.register(1, 0x0990, 8))[0]
    assert struct.unpack("<I", rig.bus.register(1, 0x09A0, 4))[0] == 1_000_000
    assert start > before  # SOEM puts the first pulse SyncDelay after the slave's time at dc_sync
    rig.cycle()
    t0 = rig.master.dc_time
    rig.cycle()
    assert rig.master.dc_time > t0 >= start  # reference clock, read back by the FRMW of each cycle; OP after
    # the first pulse


def test_op_runs_one_control_cycle_per_process_data_cycle_and_a_stall_pauses_the_drives(rig):
    """The simulated time base: each process-data frame is one control cycle, whatever the wall clock
    did between frames, so a master stall (below the 100 ms SM watchdog) faults nothing."""
    _dc_to_op(rig)
    start = rig.enable()
    step = 2.0 * counts_per_rad(rig.descriptions[0]) * PERIOD  # 2 rad/s ramp
    c0 = [s.control_cycles for s in rig.bus.snapshot()]
    k = 0
    for stall in (0.0, 0.005, 0.02, 0.06):
        for _ in range(20):
            k += 1
            rig.set_outputs(0x000F, [p + round(k * step) for p in start])
            rig.cycle()
        time.sleep(stall)  # the host stalls the master; the world waits
    wait_for(lambda: [s.control_cycles for s in rig.bus.snapshot()] == [c + k for c in c0],
             what=f"{k} control cycles for {k} frames", poll=0.01)
    for i in range(N_SLAVES):
        sw, pos, _vel, fe, err, _m = rig.inputs(i)
        assert sw & 0x006F == 0x0027 and err == 0  # operation enabled, no fault
        assert abs(fe) < rig.descriptions[i].servo.following_error_window * counts_per_rad(rig.descriptions[i])
    assert all(s.al_state_name == "OP" for s in rig.bus.snapshot())


def test_sdo_read_write_expedited_and_segmented(rig):
    assert rig.master.config_init() == N_SLAVES
    s = rig.master.slaves[2]
    window = struct.unpack("<I", s.sdo_read(FOLLOWING_ERROR_WINDOW, 0))[0]
    assert window == round(rig.descriptions[2].servo.following_error_window * counts_per_rad(rig.descriptions[2]))
    s.sdo_write(FOLLOWING_ERROR_WINDOW, 0, struct.pack("<I", 12345))
    assert struct.unpack("<I", s.sdo_read(FOLLOWING_ERROR_WINDOW, 0))[0] == 12345
    text = s.sdo_read(SERVO_MODEL_DESCRIPTION, 0, 1024)  # > 112 bytes: segmented upload
    assert len(text) > 122 and text.startswith(b"Virtual CiA 402 CSP servo drive")
    payload = bytes(range(200))
    s.sdo_write(SCRATCH_BUFFER, 0, payload)  # > 112 bytes: segmented download
    assert s.sdo_read(SCRATCH_BUFFER, 0) == payload


def test_an_injected_lost_upload_reply_loses_one_reply_of_that_object_only(rig):
    assert rig.master.config_init() == N_SLAVES
    s = rig.master.slaves[1]
    expected, other = s.sdo_read(FOLLOWING_ERROR_WINDOW, 0), rig.master.slaves[2].sdo_read(FOLLOWING_ERROR_WINDOW, 0)
    rig.bus.inject(FaultKind.LOSE_UPLOAD_REPLY, slave=2, value=0, error_code=FOLLOWING_ERROR_WINDOW)
    assert rig.master.slaves[2].sdo_read(FOLLOWING_ERROR_WINDOW, 0) == other  # another slave: answered
    with pytest.raises(pysoem.WkcError):  # SOEM waits for the reply (rx_mailbox timeout), none comes
        s.sdo_read(FOLLOWING_ERROR_WINDOW, 0)
    assert s.sdo_read(FOLLOWING_ERROR_WINDOW, 0) == expected  # once only
    with pytest.raises(ValueError, match=r"subindex 2.5 for 'lose_upload_reply' is not an integer 0..255"):
        rig.bus.inject(FaultKind.LOSE_UPLOAD_REPLY, slave=2, value=2.5, error_code=FOLLOWING_ERROR_WINDOW)


@pytest.mark.parametrize("index, subindex, data, code", [
    (0x5555, 0, None, SdoAbortCode.OBJECT_DOES_NOT_EXIST),
    (IDENTITY, 9, None, SdoAbortCode.SUBINDEX_DOES_NOT_EXIST),
    (STATUSWORD, 0, b"\x00\x00", SdoAbortCode.READ_ONLY),
    (FOLLOWING_ERROR_WINDOW, 0, b"\x01\x00", SdoAbortCode.TYPE_LENGTH_TOO_LOW),
    (0x6060, 0, b"\x03", SdoAbortCode.VALUE_RANGE_EXCEEDED),  # profile velocity mode not supported
    (TXPDO_MAPPING, 1, struct.pack("<I", 0x60410010), SdoAbortCode.SUBINDEX0_MUST_BE_ZERO),
])
def test_sdo_abort_codes(rig, index, subindex, data, code):
    assert rig.master.config_init() == N_SLAVES
    s = rig.master.slaves[0]
    with pytest.raises(pysoem.SdoError) as err:
        if data is None:
            s.sdo_read(index, subindex)
        else:
            s.sdo_write(index, subindex, data)
    assert err.value.abort_code == code


def test_pdo_remap_in_preop_changes_io_map_and_is_refused_in_safe_op(rig):
    assert rig.master.config_init() == N_SLAVES
    new_map = (0x60410010, 0x60640020, 0x603F0010)  # statusword, position actual, error code

    def remap(slave_pos):
        s = rig.master.slaves[slave_pos]
        s.sdo_write(TXPDO_ASSIGN, 0, b"\x00")
        s.sdo_write(TXPDO_MAPPING, 0, b"\x00")
        for sub, entry in enumerate(new_map, start=1):
            s.sdo_write(TXPDO_MAPPING, sub, struct.pack("<I", entry))
        s.sdo_write(TXPDO_MAPPING, 0, bytes([len(new_map)]))
        s.sdo_write(TXPDO_ASSIGN, 1, struct.pack("<H", TXPDO_MAPPING))
        s.sdo_write(TXPDO_ASSIGN, 0, b"\x01")

    for s in rig.master.slaves:
        s.config_func = remap
    size = rig.master.config_map()
    assert size == N_SLAVES * (RX.size + 8)
    assert rig.master.state_check(pysoem.SAFEOP_STATE, 500_000) == pysoem.SAFEOP_STATE
    rig.cycle()
    status, position, error = struct.unpack("<HiH", bytes(rig.master.slaves[0].input))
    assert status & 0x004F == 0x0040 and error == 0  # switch on disabled, no fault
    with pytest.raises(pysoem.SdoError) as err:
        rig.master.slaves[0].sdo_write(TXPDO_MAPPING, 0, b"\x00")
    assert err.value.abort_code == SdoAbortCode.WRONG_DEVICE_STATE


def test_invalid_state_requests_are_refused_with_al_status_code(rig):
    assert rig.master.config_init() == N_SLAVES
    assert rig.master.state_check(pysoem.PREOP_STATE, 500_000) == pysoem.PREOP_STATE
    s = rig.master.slaves[0]
    s.state = pysoem.OP_STATE  # PRE-OP -> OP skips SAFE-OP
    s.write_state()
    s.state_check(pysoem.OP_STATE, 20_000)
    assert s.state == pysoem.PREOP_STATE | pysoem.STATE_ERROR
    assert s.al_status == AlStatusCode.INVALID_REQUESTED_STATE_CHANGE
    s.state = pysoem.SAFEOP_STATE  # no acknowledge: the error stays
    s.write_state()
    s.state_check(pysoem.SAFEOP_STATE, 20_000)
    assert s.state == pysoem.PREOP_STATE | pysoem.STATE_ERROR
    s.state = pysoem.SAFEOP_STATE | pysoem.STATE_ACK  # acknowledged, but SM2/SM3 not configured
    s.write_state()
    s.state_check(pysoem.SAFEOP_STATE, 20_000)
    assert s.state == pysoem.PREOP_STATE | pysoem.STATE_ERROR
    assert s.al_status == AlStatusCode.INVALID_OUTPUT_CONFIGURATION


def test_cia402_enable_sequence_reaches_operation_enabled_in_csp(rig):
    rig.to_op()
    rig.cycle()
    expected = [(None, 0x0040, 0x004F), (0x0006, 0x0021, 0x006F), (0x0007, 0x0023, 0x006F), (0x000F, 0x0027, 0x006F)]
    actual = [rig.inputs(k)[1] for k in range(N_SLAVES)]
    for cw, pattern, mask in expected:
        if cw is not None:
            rig.set_outputs(cw, actual)
            for _ in range(3):
                rig.cycle()
        for k in range(N_SLAVES):
            sw, _pos, _vel, _fe, err, mode = rig.inputs(k)
            assert sw & mask == pattern, f"slave {k + 1} cw 0x{cw or 0:04X}: statusword 0x{sw:04X}"
            assert err == 0 and (cw is None or mode == MODE_CSP)
    assert all(s.cia402_state == "OPERATION_ENABLED" for s in rig.bus.snapshot())


def test_csp_ramp_is_followed_with_the_modelled_lag(rig):
    rig.to_op()
    start = rig.enable()
    desc = rig.descriptions[0]
    cpr = counts_per_rad(desc)
    kp = 2 * math.pi * desc.servo.bandwidth_hz
    velocity = 0.5  # rad/s, below max_velocity; acceleration 0 after the first cycle
    step = velocity * cpr * PERIOD  # counts per cycle
    errors = []
    n = int(8 / (kp * PERIOD))  # 8 time constants: transient < 0.04 %
    for i in range(1, n + 1):
        targets = [p + round(i * step) for p in start]
        rig.set_outputs(0x000F, targets)
        assert rig.cycle() == rig.master.expected_wkc
        sw, pos, vel, fe, err, _m = rig.inputs(0)
        assert err == 0 and sw & 0x006F == 0x0027
        errors.append((targets[0] - pos, fe, vel))
    lag_expected = velocity * cpr / kp  # counts: v / Kp (steady state of the discrete P loop)
    master_lag, drive_fe, vel = errors[-1]
    # the master's target runs one cycle ahead of the sample it reads back
    assert abs(master_lag - lag_expected) <= 0.01 * lag_expected + 2
    assert abs(drive_fe - (lag_expected - step)) <= 0.01 * lag_expected + 2
    assert abs(vel - velocity * cpr) <= 0.01 * velocity * cpr


def _read_error_code(rig, k):
    """0x603F by SDO, and the emergency codes SOEM took out of the mailbox before the SDO."""
    emergencies = []
    slave = rig.master.slaves[k]
    slave.add_emergency_callback(lambda emcy: emergencies.append(emcy.error_code))
    return struct.unpack("<H", slave.sdo_read(ERROR_CODE, 0))[0], emergencies


def test_frozen_encoder_raises_following_error_fault(rig):
    rig.to_op()
    start = rig.enable()
    rig.bus.inject(FaultKind.FREEZE_ENCODER, slave=2, value=1)
    step = 0.5 * counts_per_rad(rig.descriptions[1]) * PERIOD
    for i in range(1, 400):
        rig.set_outputs(0x000F, [p + round(i * step) for p in start])
        rig.cycle()
        if rig.inputs(1)[0] & 0x0008:
            break
    for _ in range(250):  # fault reaction: quick-stop ramp from the run-away velocity, then Fault
        rig.cycle()
    sw, _pos, _vel, _fe, err, _m = rig.inputs(1)
    assert sw & 0x004F == 0x0008 and err == ERROR_FOLLOWING
    assert rig.inputs(0)[0] & 0x006F == 0x0027  # the others keep following
    assert _read_error_code(rig, 1) == (ERROR_FOLLOWING, [ERROR_FOLLOWING])
    rig.bus.inject(FaultKind.FREEZE_ENCODER, slave=2, value=0)
    rig.set_outputs(0x0080, start)  # fault reset: rising edge of bit 7
    for _ in range(3):
        rig.cycle()
    sw, *_rest = rig.inputs(1)
    assert sw & 0x004F == 0x0040 and rig.inputs(1)[4] == 0


def test_injected_drive_fault_sets_statusword_and_error_code(rig):
    rig.to_op()
    rig.enable()
    rig.bus.inject(FaultKind.DRIVE_FAULT, slave=4, error_code=0x2310)  # CiA 402: continuous over-current
    for _ in range(20):
        rig.cycle()
    sw, _p, _v, _fe, err, _m = rig.inputs(3)
    assert sw & 0x004F == 0x0008 and err == 0x2310
    assert _read_error_code(rig, 3) == (0x2310, [0x2310])  # emergency message, then 0x603F


def test_target_step_beyond_velocity_limit_faults(rig):
    rig.to_op()
    start = rig.enable()
    desc = rig.descriptions[0]
    jump = 2 * desc.servo.max_velocity * counts_per_rad(desc) * PERIOD  # twice what one cycle allows
    rig.set_outputs(0x000F, [start[0] + round(jump)] + start[1:])
    for _ in range(5):
        rig.cycle()
    assert rig.inputs(0)[0] & 0x0008 and rig.inputs(0)[4] == ERROR_REFERENCE_LIMIT
    assert rig.inputs(1)[0] & 0x006F == 0x0027


def test_sm_watchdog_expiry_drops_to_safe_op_and_faults_drive(rig):
    rig.to_op()
    rig.enable()
    time.sleep(0.25)  # > 100 ms process data watchdog (0x0400 / 0x0420 reset values)
    assert rig.cycle() == rig.master.expected_wkc  # SAFE-OP keeps SM2 open: accepted, not applied
    rig.master.read_state()
    for s in rig.master.slaves:
        assert s.state == pysoem.SAFEOP_STATE | pysoem.STATE_ERROR
        assert s.al_status == AlStatusCode.SYNC_MANAGER_WATCHDOG
    sw, _p, _v, _fe, err, _m = rig.inputs(0)
    assert sw & 0x004F == 0x0008 and err == ERROR_COMMUNICATION


def test_unplugged_slave_reduces_wkc_and_config_init_count(rig):
    rig.to_op()
    rig.bus.inject(FaultKind.UNPLUG, slave=4)
    assert rig.cycle() == 3 * 3
    rig.bus.inject(FaultKind.REPLUG)
    assert rig.cycle() == rig.master.expected_wkc
    rig.bus.inject(FaultKind.UNPLUG, slave=5)
    master2_count = rig.master.config_init()
    assert master2_count == 4


def test_dropped_frames_are_lost_at_the_master(rig):
    rig.to_op()
    dropped0 = rig.bus.stats().frames_dropped
    rig.bus.inject(FaultKind.DROP_FRAMES, value=0.5)
    wkcs = [rig.cycle() for _ in range(200)]
    rig.bus.inject(FaultKind.CLEAR)
    lost = sum(1 for w in wkcs if w <= 0)
    dropped = rig.bus.stats().frames_dropped - dropped0
    # every dropped frame is lost at the master; the master may lose a few more when the host stalls
    # (a frame the emulator drops as stale, counted in frames_stale, or a reply after the 2 ms receive
    # timeout), so lost == dropped only on a quiet host (it failed once as 100 lost, 99 dropped, 1 stale)
    assert 40 <= dropped <= lost <= 160
    assert rig.cycle() == rig.master.expected_wkc


def test_corrupted_frames_are_lost_and_counted_in_rx_error_counters(rig):
    rig.to_op()
    rig.bus.inject(FaultKind.CORRUPT_FRAMES, value=1.0)
    wkcs = [rig.cycle() for _ in range(20)]
    rig.bus.inject(FaultKind.CLEAR)
    assert all(w <= 0 for w in wkcs)
    crc_errors = sum(rig.bus.register(k, 0x0300, 1)[0] for k in range(1, N_SLAVES + 1))
    assert crc_errors >= 20


def test_delayed_frames_miss_the_receive_timeout(rig):
    rig.to_op()
    assert rig.cycle() == rig.master.expected_wkc
    rig.bus.inject(FaultKind.DELAY_FRAMES, value=0.02)  # 20 ms, beyond SOEM's wait for the 2 ms receive timeout
    wkc = rig.cycle()
    rig.bus.inject(FaultKind.CLEAR)
    assert wkc <= 0


def test_sdo_transfers_survive_frame_loss_without_double_execution(rig):
    """Lost mailbox frames (before or after the slaves) are retried by SOEM: the mailbox counter
    stops a repeated write from running twice, the SM1 repeat request re-sends a lost response."""
    assert rig.master.config_init() == N_SLAVES
    s = rig.master.slaves[1]
    rig.bus.inject(FaultKind.DROP_FRAMES, value=0.1)
    done = 0
    for k in range(30):
        value = 1000 + k
        try:
            s.sdo_write(FOLLOWING_ERROR_WINDOW, 0, struct.pack("<I", value))
            readback = struct.unpack("<I", s.sdo_read(FOLLOWING_ERROR_WINDOW, 0))[0]
        except (pysoem.WkcError, pysoem.PacketError, pysoem.MailboxError):
            continue  # SOEM gave up after its retries: allowed, but never a wrong value
        assert readback == value
        done += 1
    rig.bus.inject(FaultKind.CLEAR)
    assert rig.bus.stats().frames_dropped > 0 and done >= 20


@pytest.mark.parametrize("with_sync0", [False, True])
def test_dc_synchronous_mode_needs_sync0_before_safe_op(rig, with_sync0):
    """0x1C32:01 = 2 (DC SYNC0): SAFE-OP is refused with AL status code 0x0030 unless SYNC0 runs."""
    assert rig.master.config_init() == N_SLAVES
    rig.master.config_dc()

    def setup(slave_pos):
        s = rig.master.slaves[slave_pos]
        s.sdo_write(SM_OUTPUT_PARAMETER, 1, struct.pack("<H", 2))
        if with_sync0:
            s.dc_sync(1, 1_000_000)

    for s in rig.master.slaves:
        s.config_func = setup
    rig.master.config_map()
    state = rig.master.state_check(pysoem.SAFEOP_STATE, 300_000)
    rig.master.read_state()
    if with_sync0:
        assert state == pysoem.SAFEOP_STATE
        assert all(s.al_status == 0 for s in rig.master.slaves)
    else:
        assert all(s.state == pysoem.PREOP_STATE | pysoem.STATE_ERROR for s in rig.master.slaves)
        assert all(s.al_status == AlStatusCode.INVALID_DC_SYNC_CONFIGURATION for s in rig.master.slaves)


def test_eeprom_read_returns_the_sii_identity(rig):
    assert rig.master.config_init() == N_SLAVES
    desc = rig.descriptions[4]
    s = rig.master.slaves[4]
    assert struct.unpack("<I", s.eeprom_read(0x0008)[:4])[0] == desc.vendor_id
    assert struct.unpack("<I", s.eeprom_read(0x000E)[:4])[0] == desc.serial


def test_op_waits_for_the_first_sync0_pulse_in_dc_mode(rig):
    assert rig.master.config_init() == N_SLAVES
    rig.master.config_map()
    rig.master.config_dc()
    for s in rig.master.slaves:
        s.dc_sync(1, 1_000_000)  # SOEM: first pulse 100 ms from now
    start = struct.unpack("<Q", rig.bus.register(1, 0x0990, 8))[0]
    assert rig.master.state_check(pysoem.SAFEOP_STATE, 500_000) == pysoem.SAFEOP_STATE
    rig.master.state = pysoem.OP_STATE
    rig.master.write_state()
    deadline = time.monotonic() + OP_TIMEOUT
    while rig.master.state_check(pysoem.OP_STATE, 1000) != pysoem.OP_STATE:
        assert time.monotonic() < deadline, "no OP"
        rig.cycle()
    rig.cycle()
    assert rig.master.dc_time >= start  # OP only once the first SYNC0 pulse fired
    assert struct.unpack("<H", rig.master.slaves[0].sdo_read(SM_OUTPUT_PARAMETER, 1))[0] == 2


def test_op_after_watchdog_needs_acknowledge_and_fresh_outputs(rig):
    rig.to_op()
    time.sleep(0.25)
    rig.master.read_state()
    assert all(s.al_status == AlStatusCode.SYNC_MANAGER_WATCHDOG for s in rig.master.slaves)
    rig.master.state = pysoem.OP_STATE | pysoem.STATE_ACK
    rig.master.write_state()
    wkcs = []
    for _ in range(20):
        wkcs.append(rig.cycle())
    assert rig.master.state_check(pysoem.OP_STATE, 1000) == pysoem.OP_STATE
    assert wkcs[-1] == rig.master.expected_wkc


def test_object_dictionary_can_be_browsed_with_sdo_information(rig):
    assert rig.master.config_init() == N_SLAVES
    od = {o.index: o for o in rig.master.slaves[0].od}  # list fragmented over several mailboxes
    for index in (0x1000, 0x1018, 0x1600, 0x1A00, 0x1C12, 0x1C13, 0x6040, 0x6041, 0x6060, 0x6061, 0x6064,
                  0x6065, 0x606C, 0x607A, 0x60F4, 0x603F, 0x60C2):
        assert index in od, f"0x{index:04X} missing"
    assert od[0x6041].name == b"Statusword" and od[0x6041].data_type == pysoem.ECT_UNSIGNED16
    identity = od[0x1018]
    assert identity.name == b"Identity object" and identity.object_code == 0x09
    assert [e.bit_length for e in identity.entries] == [8, 32, 32, 32, 32]
    mapping = od[0x1A00].entries[1]
    assert mapping.data_type == pysoem.ECT_UNSIGNED32 and mapping.obj_access & 0x08  # writable in PRE-OP only
    assert not mapping.obj_access & 0x30
