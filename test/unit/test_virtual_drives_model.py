"""Virtual drive pieces without a network: SII image, CoE server, CiA 402 state machine, servo model, ESC.

Oracles: the SII is parsed with a transcription of SOEM's ecx_siifind / ecx_siiSM / ecx_siiPDO;
the servo lag is the closed-form steady state of the discrete loop; CiA 402 transitions are the
table of CiA 402-2 Figure 6.
"""
import math
import struct

import pytest

from industrial_motion.ethercat.virtual import coe
from industrial_motion.ethercat.virtual.coe import SdoAbortCode, SdoServer
from industrial_motion.ethercat.virtual.description import DriveDescription, ServoParameters
from industrial_motion.ethercat.virtual.drive import VirtualDrive
from industrial_motion.ethercat.virtual.objects import CONTROLWORD, ERROR_FOLLOWING, STATUSWORD, Cia402State
from industrial_motion.ethercat.virtual.esc import EscSlave
from industrial_motion.ethercat.virtual.registers import (EC_STATE_INIT, EC_STATE_OPERATIONAL, EC_STATE_PRE_OP,
                                                          EC_STATE_SAFE_OP, AlStatusCode)
from industrial_motion.ethercat.virtual.sii import build_sii_image

S = Cia402State


def make_drive(**servo):
    return VirtualDrive(DriveDescription("VD402 CSP servo", 0x56445256, 0x402, 0x10000, 1001, ServoParameters(**servo)))


# ---------------------------------------------------------------- SII, read the way SOEM reads it
def siifind(img, cat):
    """SOEM ecx_siifind: byte address of the category's length word, 0 if absent."""
    a = 0x0040 << 1
    p = img[a] | img[a + 1] << 8
    a += 2
    while p != cat and p != 0xFFFF:
        length = img[a] | img[a + 1] << 8
        a += 2 + (length << 1)
        p = img[a] | img[a + 1] << 8
        a += 2
    return a if p == cat else 0


def test_sii_image_carries_identity_mailboxes_name_sms_and_pdo_sizes():
    drive = make_drive()
    img = build_sii_image(drive.sii)
    assert struct.unpack_from("<IIII", img, 0x0008 * 2) == (0x56445256, 0x402, 0x10000, 1001)
    assert struct.unpack_from("<HHHH", img, 0x0018 * 2) == (0x1000, 128, 0x1080, 128)
    assert struct.unpack_from("<H", img, 0x001C * 2)[0] & 0x0004  # CoE
    a = siifind(img, 10)
    assert a and img[a + 2] >= 1 and img[a + 4:a + 4 + img[a + 3]] == b"VD402 CSP servo"  # string 1
    a = siifind(img, 30)
    assert img[a + 0x07] & 0x01  # CoE details at general + 7 (SOEM), SDO supported
    a = siifind(img, 41)
    n_sm = struct.unpack_from("<H", img, a)[0] // 4
    sms = [struct.unpack_from("<HHBBBB", img, a + 2 + 8 * k) for k in range(n_sm)]
    assert [(s[0], s[2], s[5]) for s in sms] == [(0x1000, 0x26, 1), (0x1080, 0x22, 2), (0x1100, 0x64, 3),
                                                 (0x1180, 0x20, 4)]
    for cat, bits in ((50, 136), (51, 56)):  # TxPDO inputs 17 bytes, RxPDO outputs 7 bytes
        a = siifind(img, cat)
        length = struct.unpack_from("<H", img, a)[0]
        entries = img[a + 4]
        total = sum(img[a + 2 + 8 + 8 * e + 5] for e in range(entries))
        assert total == bits and length == (8 + 8 * entries) // 2
    assert siifind(img, 0x1234) == 0


# ---------------------------------------------------------------- CoE
def sdo_request(command, index, subindex, data=b"\x00\x00\x00\x00", counter=1):
    body = struct.pack("<HBHB", 2 << 12, command, index, subindex) + data
    return struct.pack("<HHBB", len(body), 0, 0, 0x03 | counter << 4) + body


def test_expedited_upload_encodes_size_in_command():
    od = coe.ObjectDictionary()
    od.add(0x2000, {1: coe.OdEntry("u8", coe.UNSIGNED8, coe.RO, 7), 2: coe.OdEntry("u16", coe.UNSIGNED16, coe.RO, 513),
                    3: coe.OdEntry("u32", coe.UNSIGNED32, coe.RO, 70000)})
    server = SdoServer(od, 128)
    for counter, (sub, command, value) in enumerate(((1, 0x4F, b"\x07"), (2, 0x4B, b"\x01\x02"),
                                                     (3, 0x43, struct.pack("<I", 70000))), start=1):
        r = server.handle(sdo_request(0x40, 0x2000, sub, counter=counter))
        assert struct.unpack_from("<H", r, 6)[0] >> 12 == 3 and r[8] == command and r[12:12 + len(value)] == value


def test_segmented_upload_reassembles_and_checks_the_toggle_bit():
    text = bytes(range(256)) * 2
    od = coe.ObjectDictionary()
    od.add(0x2001, {0: coe.OdEntry("text", coe.VISIBLE_STRING, coe.RO, text)})
    server = SdoServer(od, 128)
    r = server.handle(sdo_request(0x40, 0x2001, 0, counter=1))
    assert r[8] == 0x41 and struct.unpack_from("<I", r, 12)[0] == len(text)
    data = bytearray(r[16:6 + struct.unpack_from("<H", r, 0)[0]])
    toggle, counter = 0, 2
    while True:
        r = server.handle(sdo_request(0x60 | toggle, 0, 0, counter=counter))
        n = struct.unpack_from("<H", r, 0)[0] - 3
        if r[8] & 0x01 and n == 7:
            n -= (r[8] >> 1) & 0x07
        assert r[8] & 0x10 == toggle
        data += r[9:9 + n]
        if r[8] & 0x01:
            break
        toggle ^= 0x10
        counter = counter % 7 + 1
    assert bytes(data) == text
    server = SdoServer(od, 128)
    server.handle(sdo_request(0x40, 0x2001, 0, counter=1))
    r = server.handle(sdo_request(0x70, 0, 0, counter=2))  # toggle must start at 0
    assert r[8] == 0x80 and struct.unpack_from("<I", r, 12)[0] == SdoAbortCode.TOGGLE_BIT_NOT_ALTERNATED


def test_repeated_mailbox_counter_is_not_executed_twice():
    od = coe.ObjectDictionary()
    store = []
    od.add(0x2002, {0: coe.OdEntry("u32", coe.UNSIGNED32, coe.RW, 0, set=store.append)})
    server = SdoServer(od, 128)
    request = sdo_request(0x23, 0x2002, 0, struct.pack("<I", 5), counter=3)
    assert server.handle(request)[8] == 0x60
    assert server.handle(request) is None  # master retry of the same mailbox
    assert store == [5]


# ---------------------------------------------------------------- CiA 402 power state machine
@pytest.mark.parametrize("start, controlword, expected", [
    (S.SWITCH_ON_DISABLED, 0x0006, S.READY_TO_SWITCH_ON),  # 2 shutdown
    (S.READY_TO_SWITCH_ON, 0x0007, S.SWITCHED_ON),  # 3 switch on
    (S.READY_TO_SWITCH_ON, 0x000F, S.OPERATION_ENABLED),  # 3 + 4 switch on + enable operation
    (S.SWITCHED_ON, 0x000F, S.OPERATION_ENABLED),  # 4 enable operation
    (S.OPERATION_ENABLED, 0x0007, S.SWITCHED_ON),  # 5 disable operation
    (S.SWITCHED_ON, 0x0006, S.READY_TO_SWITCH_ON),  # 6 shutdown
    (S.READY_TO_SWITCH_ON, 0x0000, S.SWITCH_ON_DISABLED),  # 7 disable voltage
    (S.READY_TO_SWITCH_ON, 0x0002, S.SWITCH_ON_DISABLED),  # 7 quick stop
    (S.OPERATION_ENABLED, 0x0006, S.READY_TO_SWITCH_ON),  # 8 shutdown
    (S.OPERATION_ENABLED, 0x0000, S.SWITCH_ON_DISABLED),  # 9 disable voltage
    (S.SWITCHED_ON, 0x0002, S.SWITCH_ON_DISABLED),  # 10 quick stop
    (S.OPERATION_ENABLED, 0x000B, S.QUICK_STOP_ACTIVE),  # 11 quick stop (bit 2 = 0)
    (S.SWITCH_ON_DISABLED, 0x0007, S.SWITCH_ON_DISABLED),  # switch on is not valid here
    (S.SWITCH_ON_DISABLED, 0x000F, S.SWITCH_ON_DISABLED),
    (S.FAULT, 0x0006, S.FAULT),  # only a fault reset leaves Fault
])
def test_controlword_commands_follow_the_cia402_transition_table(start, controlword, expected):
    d = make_drive()
    d.state = start
    d.write_controlword(controlword)
    assert d.state == expected
    assert d.od.upload(STATUSWORD, 0) == struct.pack("<H", d.statusword())


def test_fault_reset_acts_on_the_rising_edge_only():
    d = make_drive()
    d.raise_fault(0x2310)
    d.step(0.001)
    assert d.state == S.FAULT and d.statusword() & 0x004F == 0x0008 and d.error_code == 0x2310
    d.controlword = 0x0080  # bit 7 already high: no edge
    d.write_controlword(0x0080)
    assert d.state == S.FAULT
    d.write_controlword(0x0000)
    d.write_controlword(0x0080)
    assert d.state == S.SWITCH_ON_DISABLED and d.error_code == 0


def test_quick_stop_decelerates_then_switches_on_disabled():
    d = make_drive(max_velocity=3.0, quick_stop_deceleration=30.0)
    d.od.download(0x6060, 0, b"\x08")
    for cw in (0x0006, 0x0007, 0x000F):
        d.write_controlword(cw)
    d.v = 2.0 * d.counts_per_rad
    d.write_controlword(0x000B)
    steps = 0
    while d.state == S.QUICK_STOP_ACTIVE:
        d.step(0.001)
        steps += 1
    assert d.state == S.SWITCH_ON_DISABLED and d.v == 0.0
    assert abs(steps - 2.0 / 30.0 / 0.001) <= 2  # v / a_qs cycles


# ---------------------------------------------------------------- servo model
def enabled_drive(**servo):
    d = make_drive(**servo)
    d._set_mode(8)
    for cw in (0x0006, 0x0007, 0x000F):
        d.write_controlword(cw)
    assert d.state == S.OPERATION_ENABLED
    return d


def test_ramp_steady_state_lag_is_velocity_over_kp():
    d = enabled_drive(bandwidth_hz=20.0, following_error_window=1.0)
    dt, v = 0.001, 0.5 * d.counts_per_rad
    for k in range(1, 1001):
        d._new_target(round(k * v * dt))
        d.step(dt)
        measured_before_next = d.measured
    kp = 2 * math.pi * 20.0
    # master view: next target minus the sample it reads = v / Kp
    assert abs(round(1001 * v * dt) - measured_before_next - v / kp) <= 1.5
    assert abs(d.v - v) <= 1e-5 * v  # targets are whole counts


def test_velocity_and_acceleration_saturate():
    d = enabled_drive(max_velocity=1.0, max_acceleration=10.0, following_error_window=100.0)
    d.target = d.prev_target = int(5.0 * d.counts_per_rad)  # far away: loop demands huge velocity
    v_prev = 0.0
    for _ in range(300):
        d.step(0.001)
        assert abs(d.v - v_prev) <= d.max_acceleration * 0.001 * (1 + 1e-12)  # 0x60C5, counts/s^2
        assert abs(d.v) <= d.max_velocity  # 0x607F, counts/s
        v_prev = d.v
    assert d.v == d.max_velocity  # 0.1 s to reach v_max, then held
    assert d.max_velocity == round(1.0 * d.counts_per_rad)


def test_following_error_beyond_window_for_the_timeout_faults():
    d = enabled_drive(following_error_window=0.001, following_error_timeout=0.005)
    d.encoder_frozen = True
    v = 0.5 * d.counts_per_rad
    for k in range(1, 100):
        d._new_target(round(k * v * 0.001))
        d.step(0.001)
        if d.state != S.OPERATION_ENABLED:
            break
    window_cycles = 0.001 * d.counts_per_rad / (v * 0.001)
    assert d.error_code == ERROR_FOLLOWING and d.statusword() & 0x0008
    assert window_cycles + 5 <= k <= window_cycles + 7


# ---------------------------------------------------------------- ESC AL state machine
def test_init_to_safe_op_is_refused_and_needs_acknowledge():
    d = make_drive()
    esc = EscSlave(build_sii_image(d.sii), d)
    d.attach(esc)
    esc.write(0x0120, b"\x04\x00", 0)
    assert esc.al_state == EC_STATE_INIT and esc.al_error and esc.al_code == AlStatusCode.INVALID_REQUESTED_STATE_CHANGE
    esc.write(0x0120, b"\x02\x00", 0)  # no acknowledge bit: ignored
    assert esc.al_state == EC_STATE_INIT
    esc.write(0x0800, struct.pack("<HHBBBBHHBBBB", 0x1000, 128, 0x26, 0, 1, 0, 0x1080, 128, 0x22, 0, 1, 0), 0)
    esc.write(0x0120, b"\x12\x00", 0)
    assert esc.al_state == EC_STATE_PRE_OP and not esc.al_error
    assert struct.unpack_from("<HHH", esc.mem, 0x0130) == (EC_STATE_PRE_OP, 0, 0)


def test_sm_watchdog_expiry_in_op_drops_to_safe_op_with_code_0x1b():
    d = make_drive()
    esc = EscSlave(build_sii_image(d.sii), d)
    d.attach(esc)
    esc.write(0x0800, struct.pack("<HHBBBBHHBBBB", 0x1000, 128, 0x26, 0, 1, 0, 0x1080, 128, 0x22, 0, 1, 0), 0)
    esc.write(0x0120, b"\x02\x00", 0)
    esc.write(0x0810, struct.pack("<HHBBBBHHBBBB", 0x1100, 7, 0x64, 0, 1, 0, 0x1180, 17, 0x20, 0, 1, 0), 0)
    esc.write(0x0120, b"\x04\x00", 0)
    esc.write(0x0120, b"\x08\x00", 0)
    assert esc.al_state == EC_STATE_SAFE_OP  # waits for valid outputs
    esc.write(0x1100, struct.pack("<HiB", 0, 0, 8), 1_000_000)
    esc.service(1_000_000)
    assert esc.al_state == EC_STATE_OPERATIONAL
    esc.service(1_000_000 + esc.wd_timeout_ns - 1)
    assert esc.al_state == EC_STATE_OPERATIONAL
    esc.service(1_000_000 + esc.wd_timeout_ns + 1)
    assert esc.al_state == EC_STATE_SAFE_OP and esc.al_error and esc.al_code == AlStatusCode.SYNC_MANAGER_WATCHDOG
    assert esc.mem[0x0440] & 0x01 == 0
    assert esc.wd_timeout_ns == 100_000_000  # reset values: (2498 + 2) * 40 ns * 1000
    assert CONTROLWORD == 0x6040


def test_sdo_information_object_list_is_fragmented_over_mailboxes():
    od = coe.ObjectDictionary()
    for index in range(0x2000, 0x2040):
        od.add(index, {0: coe.OdEntry(f"obj {index:04X}", coe.UNSIGNED8, coe.RO, 0)})
    server = SdoServer(od, 32)  # 32-byte mailbox: (32 - 12) / 2 = 10 words per fragment
    body = struct.pack("<HBBHH", 8 << 12, 0x01, 0, 0, 0x0001)
    first = server.handle(struct.pack("<HHBB", len(body), 0, 0, 0x13) + body)
    fragments = [first] + server.pending_responses
    indices = []
    for k, mbx in enumerate(fragments):  # the way SOEM ecx_readODlist walks them
        opcode, fragments_left = mbx[8], struct.unpack_from("<H", mbx, 10)[0]
        assert opcode & 0x7F == 0x02 and fragments_left == len(fragments) - 1 - k
        n = (struct.unpack_from("<H", mbx, 0)[0] - 6) // 2
        words = struct.unpack_from(f"<{n}H", mbx, 12)
        indices += words[1:] if k == 0 else words
    assert indices == list(range(0x2000, 0x2040))
