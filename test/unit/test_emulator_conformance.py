"""The virtual drives against the EtherCAT specification, with frames built by the test itself.

A :class:`ethercat_frames.RawMaster` on the master end of a veth pair sends one datagram at a time
(no SOEM), so every rule is checked as the specification states it, not as one master happens to
use it. Each case names its clause: ETG.1000.4 (data link layer: commands, addressing, working
counter), ETG.1000.6 (application layer: AL state machine, AL status codes, mailbox), ETG.2010
(SII EEPROM) and the ESC register description (DL status 0x0110, SyncManagers 0x0800).
Needs root; skipped otherwise.
"""
import os
import struct

import pytest

from ethercat_frames import (APRD, APRW, APWR, ARMW, BRD, BRW, BWR, COMMAND_NAMES, FPRD, FPRW, FPWR, FRMW, LRD,
                             LRW, LWR, RawMaster)
from event_wait import wait_for
from veth_pair import veth_pair
from industrial_motion.ethercat.virtual.bus_process import VirtualBusProcess
from industrial_motion.ethercat.virtual.config import load_drive_descriptions
from industrial_motion.ethercat.virtual.objects import SM0_MAILBOX_OUT_START, SM1_MAILBOX_IN_START, MAILBOX_SIZE, \
    SM2_OUTPUTS_START, SM3_INPUTS_START

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="needs root for veth and raw sockets")

CONFIG = os.path.join(os.path.dirname(__file__), "..", "..", "config", "virtual_drives.yaml")
N = 3
STATIONS = [0x1001 + i for i in range(N)]
OUT_BYTES, IN_BYTES = 7, 17  # default RxPDO 0x1600 (controlword, target, mode), TxPDO 0x1A00
OUT_LOGICAL = 0x00010000  # outputs of slave i at OUT_LOGICAL + i * OUT_BYTES, inputs after all outputs
IN_LOGICAL = OUT_LOGICAL + N * OUT_BYTES
IMAGE_BYTES = N * (OUT_BYTES + IN_BYTES)
TEST_REGISTER = 0x0920  # DC system time offset: writable, readable, no side effect without SYNC0
INIT, PRE_OP, SAFE_OP, OP = 0x01, 0x02, 0x04, 0x08
AL_CONTROL, AL_STATUS, AL_STATUS_CODE = 0x0120, 0x0130, 0x0134
SM_CONTROL_NO_WATCHDOG_OUT = 0x24  # buffered, ECAT writes; watchdog trigger off so OP needs no 1 kHz


@pytest.fixture
def line():
    with veth_pair("vcnf") as pair:
        bus = VirtualBusProcess(load_drive_descriptions(CONFIG)[:N], pair.slave_if, realtime_priority=10).start()
        try:
            with RawMaster(pair.master_if) as m:
                for i, station in enumerate(STATIONS):  # ETG.1000.4 5.4.1.1: ADP 0 is the addressed slave
                    assert m.send(APWR, -i, 0x0010, struct.pack("<H", station))[1] == 1
                yield m, bus
        finally:
            bus.stop()


# ---------------------------------------------------------------------- bring-up by hand
def write_sm(m, station, n, start, length, control):
    """SyncManager n (ESC 0x0800 + 8n): start, length, control, activate = enable."""
    assert m.fpwr(station, 0x0800 + 8 * n, struct.pack("<HHBBBB", start, length, control, 0, 1, 0))[1] == 1


def request_state(m, station, state):
    assert m.fpwr(station, AL_CONTROL, struct.pack("<H", state))[1] == 1
    return m.u16(station, AL_STATUS), m.u16(station, AL_STATUS_CODE)


def configure_mailbox(m, station):
    write_sm(m, station, 0, SM0_MAILBOX_OUT_START, MAILBOX_SIZE, 0x26)
    write_sm(m, station, 1, SM1_MAILBOX_IN_START, MAILBOX_SIZE, 0x22)


def configure_process_data(m, i, station):
    write_sm(m, station, 2, SM2_OUTPUTS_START, OUT_BYTES, SM_CONTROL_NO_WATCHDOG_OUT)
    write_sm(m, station, 3, SM3_INPUTS_START, IN_BYTES, 0x20)
    fmmu = struct.Struct("<IHBBHBBB3x")  # ESC 0x0600 + 16n: logical start, length, bits, physical, type, activate
    assert m.fpwr(station, 0x0600, fmmu.pack(OUT_LOGICAL + i * OUT_BYTES, OUT_BYTES, 0, 7, SM2_OUTPUTS_START,
                                             0, 2, 1))[1] == 1
    assert m.fpwr(station, 0x0610, fmmu.pack(IN_LOGICAL + i * IN_BYTES, IN_BYTES, 0, 7, SM3_INPUTS_START,
                                             0, 1, 1))[1] == 1


def outputs(controlword=0, mode=8):
    return b"".join(struct.pack("<HiB", controlword, 0, mode) for _ in range(N))


def bring_to(m, state):
    """INIT -> ``state`` on every slave (ETG.1000.6 6.4.1 transitions IP, PS, SO)."""
    if state == INIT:
        return
    for i, station in enumerate(STATIONS):
        configure_mailbox(m, station)
        assert request_state(m, station, PRE_OP) == (PRE_OP, 0)
    if state == PRE_OP:
        return
    for i, station in enumerate(STATIONS):
        configure_process_data(m, i, station)
        assert request_state(m, station, SAFE_OP) == (SAFE_OP, 0)
    if state == SAFE_OP:
        return
    for station in STATIONS:
        request_state(m, station, OP)
    wait_for(lambda: m.logical(LRW, OUT_LOGICAL, outputs() + bytes(N * IN_BYTES))
             and all(m.u16(s, AL_STATUS) == OP for s in STATIONS), what="OP after the first outputs")


# ---------------------------------------------------------------------- working counters
def expected_wkc(state):
    """ETG.1000.4 5.4.3 (Table 24 ff.): per addressed slave a read +1, a write +1, a read-write +3
    (+1 read, +2 write); logical commands per slave whose FMMU matched: LRD +1, LWR +1, LRW +1 read
    +2 write. ARMW/FRMW: +1 for the reading slave and +1 per writing slave. Process data SMs are open
    from SAFE-OP on (ETG.1000.6 6.4.1: PS transition enables SM2/SM3)."""
    pd = state in (SAFE_OP, OP)
    return {APRD: 1, APWR: 1, APRW: 3, FPRD: 1, FPWR: 1, FPRW: 3, BRD: N, BWR: N, BRW: 3 * N,
            ARMW: N, FRMW: N, LRD: N if pd else 0, LWR: N if pd else 0, LRW: 3 * N if pd else 0}


def observed_wkc(m):
    reg = bytes(4)
    got = {}
    for cmd in (APRD, APWR, APRW):
        got[cmd] = m.send(cmd, -1, TEST_REGISTER, reg)[1]  # slave 2
    for cmd in (FPRD, FPWR, FPRW):
        got[cmd] = m.send(cmd, STATIONS[1], TEST_REGISTER, reg)[1]
    for cmd in (BRD, BWR, BRW):
        got[cmd] = m.send(cmd, 0, TEST_REGISTER, reg)[1]
    got[ARMW] = m.send(ARMW, -1, TEST_REGISTER, reg)[1]
    got[FRMW] = m.send(FRMW, STATIONS[1], TEST_REGISTER, reg)[1]
    image = outputs() + bytes(N * IN_BYTES)
    for cmd in (LRD, LWR, LRW):
        got[cmd] = m.logical(cmd, OUT_LOGICAL, image)[1]
    return got


@pytest.mark.parametrize("state", [INIT, PRE_OP, SAFE_OP, OP], ids=["INIT", "PRE-OP", "SAFE-OP", "OP"])
def test_working_counter_of_every_command_in_every_state(line, state):
    m, _bus = line
    bring_to(m, state)
    got = observed_wkc(m)
    want = expected_wkc(state)
    assert {COMMAND_NAMES[c]: v for c, v in got.items()} == {COMMAND_NAMES[c]: v for c, v in want.items()}
    assert all(m.u16(s, AL_STATUS) == state for s in STATIONS)  # no command above changed the state


def test_lwr_counts_one_per_slave_written_only_lrw_counts_two_for_its_write(line):
    """ETG.1000.4 5.4.3: LWR +1 per slave written (SOEM's "outputs count twice" holds for LRW only)."""
    m, _bus = line
    bring_to(m, OP)
    assert m.logical(LWR, OUT_LOGICAL, outputs())[1] == N
    assert m.logical(LRD, IN_LOGICAL, bytes(N * IN_BYTES))[1] == N
    assert m.logical(LRW, OUT_LOGICAL, outputs() + bytes(N * IN_BYTES))[1] == 3 * N
    assert m.logical(LRW, OUT_LOGICAL, outputs())[1] == 2 * N  # write part only mapped: +2 each


# ---------------------------------------------------------------------- SM2 / SM3 per state
def test_process_data_sms_per_state_outputs_accepted_in_safe_op_applied_only_in_op(line):
    """ETG.1000.6 6.4.1 / Table 9: inputs valid and outputs accepted from SAFE-OP; outputs act on
    the device only in OP; SAFE-OP -> OP waits for valid outputs."""
    m, bus = line
    bring_to(m, PRE_OP)
    for i, station in enumerate(STATIONS):
        configure_process_data(m, i, station)
    assert m.fprd(STATIONS[0], SM3_INPUTS_START, IN_BYTES)[1] == 0  # PRE-OP: SM3 closed
    assert m.fpwr(STATIONS[0], SM2_OUTPUTS_START, bytes(OUT_BYTES))[1] == 0  # PRE-OP: SM2 closed
    for station in STATIONS:
        assert request_state(m, station, SAFE_OP) == (SAFE_OP, 0)
    data, wkc = m.fprd(STATIONS[0], SM3_INPUTS_START, IN_BYTES)
    assert wkc == 1 and struct.unpack_from("<H", data)[0] & 0x004F == 0x0040  # switch on disabled
    assert m.logical(LWR, OUT_LOGICAL, outputs(controlword=0x0006))[1] == N  # shutdown command
    assert m.fpwr(STATIONS[0], SM2_OUTPUTS_START, outputs(controlword=0x0006)[:OUT_BYTES])[1] == 1
    snap = bus.snapshot()
    assert all(s.cia402_state == "SWITCH_ON_DISABLED" for s in snap)  # accepted, not applied
    assert all(s.al_state_name == "SAFE-OP" for s in snap)
    for station in STATIONS:
        request_state(m, station, OP)
    wait_for(lambda: m.logical(LRW, OUT_LOGICAL, outputs(controlword=0x0006) + bytes(N * IN_BYTES))
             and all(s.cia402_state == "READY_TO_SWITCH_ON" for s in bus.snapshot()),
             what="outputs applied in OP")
    assert all(m.u16(s, AL_STATUS) == OP for s in STATIONS)


def test_op_without_outputs_is_refused_with_no_valid_outputs(line):
    """ETG.1000.6 Table 11: 0x0019 "no valid outputs" when SAFE-OP -> OP sees no outputs."""
    m, _bus = line
    bring_to(m, SAFE_OP)
    request_state(m, STATIONS[0], OP)
    status = wait_for(lambda: m.u16(STATIONS[0], AL_STATUS) & 0x10 and m.u16(STATIONS[0], AL_STATUS), timeout=10.0,
                      what="error indication")
    assert status == SAFE_OP | 0x10 and m.u16(STATIONS[0], AL_STATUS_CODE) == 0x0019


# ---------------------------------------------------------------------- AL status codes
@pytest.mark.parametrize("start, requested, code", [
    (INIT, SAFE_OP, 0x0011), (INIT, OP, 0x0011), (PRE_OP, OP, 0x0011),  # invalid requested state change
    (INIT, 0x03, 0x0013), (PRE_OP, 0x03, 0x0013),  # bootstrap not supported
    (INIT, 0x05, 0x0012), (PRE_OP, 0x06, 0x0012),  # unknown requested state
], ids=lambda v: f"0x{v:02X}")
def test_refused_transitions_give_the_al_status_code_and_keep_the_state(line, start, requested, code):
    """ETG.1000.6 6.4.1.3 and Table 11: a refused request sets the error indication (0x0130 bit 4) and the
    AL status code in 0x0134; the state stays; the error stays until acknowledged (0x0120 bit 4)."""
    m, _bus = line
    bring_to(m, start)
    station = STATIONS[0]
    assert request_state(m, station, requested) == (start | 0x10, code)
    assert request_state(m, station, start) == (start | 0x10, code)  # no acknowledge: error kept
    assert request_state(m, station, start | 0x10) == (start, 0)


def test_pre_op_without_mailbox_sms_is_refused_with_invalid_mailbox_configuration(line):
    """ETG.1000.6 Table 11: 0x0016 invalid mailbox configuration (PRE-OP)."""
    m, _bus = line
    assert request_state(m, STATIONS[0], PRE_OP) == (INIT | 0x10, 0x0016)


@pytest.mark.parametrize("sm, code", [(2, 0x001D), (3, 0x001E)])
def test_safe_op_with_a_wrong_process_data_sm_is_refused(line, sm, code):
    """ETG.1000.6 Table 11: 0x001D invalid output configuration, 0x001E invalid input configuration."""
    m, _bus = line
    bring_to(m, PRE_OP)
    station = STATIONS[0]
    configure_process_data(m, 0, station)
    start = SM2_OUTPUTS_START if sm == 2 else SM3_INPUTS_START
    control = SM_CONTROL_NO_WATCHDOG_OUT if sm == 2 else 0x20
    write_sm(m, station, sm, start, 3, control)  # wrong length for the mapped PDOs
    assert request_state(m, station, SAFE_OP) == (PRE_OP | 0x10, code)


# ---------------------------------------------------------------------- SII (ETG.2010)
def eeprom_words(m, station, word, count):
    """Read ``count`` SII words from word address ``word`` through the EEPROM interface 0x0502."""
    out = b""
    while len(out) < 2 * count:
        assert m.fpwr(station, 0x0502, struct.pack("<HI", 0x0100, word + len(out) // 2))[1] == 1
        wait_for(lambda: not m.u16(station, 0x0502) & 0x8000, what="EEPROM not busy")
        data, wkc = m.fprd(station, 0x0508, 8)
        assert wkc == 1
        out += data
    return struct.unpack(f"<{count}H", out[:2 * count])


def test_sii_size_word_covers_every_category_and_categories_are_well_formed(line):
    """ETG.2010 Table 2: word 0x003E = EEPROM size in KiBit - 1, 0x003F version 1; categories from 0x0040
    as (type, word length, data), ending with 0xFFFF inside the declared size."""
    m, _bus = line
    station = STATIONS[0]
    size_word, version = eeprom_words(m, station, 0x003E, 2)
    declared_words = (size_word + 1) * 1024 // 16
    assert version == 1
    word, types = 0x0040, []
    while True:
        cat_type, = eeprom_words(m, station, word, 1)
        if cat_type == 0xFFFF:
            break
        length, = eeprom_words(m, station, word + 1, 1)
        types.append(cat_type)
        word += 2 + length
        assert word < declared_words, f"category {cat_type} ends at word {word}, size word declares {declared_words}"
    assert word < declared_words
    assert types[:4] == [10, 30, 40, 41] and set(types[4:]) == {50, 51}  # strings, general, FMMU, SM, PDOs
    image_words = len(load_and_build_image()) // 2
    assert declared_words == image_words  # the declared size is the image, not less


def load_and_build_image():
    from industrial_motion.ethercat.virtual.drive import VirtualDrive
    from industrial_motion.ethercat.virtual.sii import build_sii_image
    return build_sii_image(VirtualDrive(load_drive_descriptions(CONFIG)[0]).sii)


# ---------------------------------------------------------------------- DL status (ESC 0x0110)
def test_dl_status_of_a_healthy_line(line):
    """ESC register description 0x0110: bit 0 PDI operational (EEPROM loaded), bit 1 PDI watchdog
    reloaded (0 = expired), bit 4/5 link on port 0/1, bit 8/10 loop port 0/1 (1 = closed), bit 9/11
    communication on port 0/1."""
    m, _bus = line
    for i, station in enumerate(STATIONS):
        dl = m.u16(station, 0x0110)
        assert dl & 0x0003 == 0x0003, f"slave {i + 1}: DL status 0x{dl:04X}"
        assert dl & 0x0210 == 0x0210 and not dl & 0x0100  # port 0: link, communication, open
        if i < N - 1:
            assert dl & 0x0A20 == 0x0A20 and not dl & 0x0400  # port 1 open towards the next slave
        else:
            assert dl & 0x0400 and not dl & 0x0820  # last slave: port 1 closed, no link


# ---------------------------------------------------------------------- mailbox (ETG.1000.6 5.6)
def sdo_upload_request(index, subindex, counter):
    body = struct.pack("<HBHB4x", 0x2000, 0x40, index, subindex)  # CoE SDO request, upload initiate
    header = struct.pack("<HHBB", len(body), 0, 0, 0x03 | (counter << 4))
    return (header + body).ljust(MAILBOX_SIZE, b"\x00")


def read_mailbox(m, station):
    wait_for(lambda: m.fprd(station, 0x080D, 1)[0][0] & 0x08, what="SM1 mailbox full")
    data, wkc = m.fprd(station, SM1_MAILBOX_IN_START, MAILBOX_SIZE)
    assert wkc == 1
    return struct.unpack_from("<HB", data, 9)  # index, subindex of the SDO response


def test_every_mailbox_reply_reaches_the_master_in_order_when_replies_queue(line):
    """ETG.1000.6 5.6.2: the slave writes a new reply into SM1 only after the master read the previous
    one; no reply is overwritten or skipped."""
    m, _bus = line
    bring_to(m, PRE_OP)
    station = STATIONS[0]
    for counter, sub in ((1, 1), (2, 2), (3, 3)):
        assert m.fpwr(station, SM0_MAILBOX_OUT_START, sdo_upload_request(0x1018, sub, counter))[1] == 1
        wait_for(lambda: not m.fprd(station, 0x0805, 1)[0][0] & 0x08, what="SM0 read by the slave")
    assert [read_mailbox(m, station) for _ in range(3)] == [(0x1018, 1), (0x1018, 2), (0x1018, 3)]


def test_repeat_request_resends_the_reply_the_master_read_last(line):
    """ETG.1000.6 5.6.2.3 (mailbox repeat): toggling 0x080E bit 1 makes the slave put the last reply the
    master read back into SM1 (it was lost on the way back); later replies follow it."""
    m, _bus = line
    bring_to(m, PRE_OP)
    station = STATIONS[0]
    for counter, sub in ((1, 1), (2, 2)):
        assert m.fpwr(station, SM0_MAILBOX_OUT_START, sdo_upload_request(0x1018, sub, counter))[1] == 1
        wait_for(lambda: not m.fprd(station, 0x0805, 1)[0][0] & 0x08, what="SM0 read by the slave")
    assert read_mailbox(m, station) == (0x1018, 1)  # "lost": the master asks for it again
    activate = m.fprd(station, 0x080E, 1)[0][0]
    assert m.fpwr(station, 0x080E, bytes([activate ^ 0x02]))[1] == 1
    wait_for(lambda: m.fprd(station, 0x080F, 1)[0][0] & 0x02 == (activate ^ 0x02) & 0x02, what="repeat ack")
    assert [read_mailbox(m, station) for _ in range(2)] == [(0x1018, 1), (0x1018, 2)]
