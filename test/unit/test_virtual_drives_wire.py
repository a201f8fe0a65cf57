"""Wire-level behaviour of the virtual slave chain, seen from a raw socket on the master end.

Frames are built by hand (ETG.1000.4 datagram layout) so the working-counter and addressing rules
are checked independently of SOEM. Needs root; skipped otherwise.
"""
import os
import socket
import struct
import time

import pytest

from ethercat_frames import APRD, APWR, ARMW, BRD, ETH_P_ECAT, FPRD, FPRW, SRC_MAC, datagram, frame, parse
from industrial_motion.ethercat.virtual.bus_process import VirtualBusProcess
from industrial_motion.ethercat.virtual.config import load_drive_descriptions
from veth_pair import veth_pair

pytestmark = pytest.mark.skipif(os.geteuid() != 0, reason="needs root for veth and raw sockets")

CONFIG = os.path.join(os.path.dirname(__file__), "..", "..", "config", "virtual_drives.yaml")
N = 6


@pytest.fixture
def wire():
    with veth_pair("vdrvw") as pair:
        yield from _wire(pair)


def _wire(pair):
    bus = None
    sock = None
    try:
        bus = VirtualBusProcess(load_drive_descriptions(CONFIG), pair.slave_if, realtime_priority=10).start()
        sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ECAT))
        sock.bind((pair.master_if, ETH_P_ECAT))
        sock.settimeout(0.2)

        def exchange(raw):
            """Send one frame; return every frame that comes back within 100 ms."""
            sock.send(raw)
            got = []
            deadline = time.monotonic() + 0.1
            while time.monotonic() < deadline:
                try:
                    got.append(sock.recv(2048))
                except socket.timeout:
                    break
            return got

        yield exchange, bus
    finally:
        if sock is not None:
            sock.close()
        if bus is not None:
            bus.stop()


def test_master_receives_exactly_one_processed_frame_with_source_mac_bit_set(wire):
    exchange, _bus = wire
    replies = exchange(frame(datagram(BRD, 0, 0x0000, b"\x00\x00", more=False)))
    assert len(replies) == 1
    reply = replies[0]
    assert reply[6] == SRC_MAC[0] | 0x02 and reply[7:12] == SRC_MAC[1:]
    assert reply[0:6] == b"\xff" * 6


def test_working_counters_and_auto_increment_in_one_frame(wire):
    exchange, _bus = wire
    raw = frame(
        datagram(BRD, 0, 0x0000, b"\x00\x00"),  # ESC type/revision of every slave, ORed
        datagram(APRD, 1 - 3, 0x0110, b"\x00\x00"),  # DL status of slave 3 (middle of the line)
        datagram(APRD, 1 - N, 0x0110, b"\x00\x00"),  # DL status of the last slave
        datagram(APWR, 1 - 2, 0x0010, struct.pack("<H", 0x2222)),  # station address of slave 2
        datagram(FPRD, 0x2222, 0x0010, b"\x00\x00"),  # same frame: slave 2 already has it
        datagram(APRD, 1 - (N + 1), 0x0000, b"\x00\x00", more=False))  # nobody at position N+1
    (brd, mid, last, apwr, fprd, nobody), = [parse(r) for r in exchange(raw)]
    assert brd[4] == N and brd[1] == N and struct.unpack("<H", brd[3])[0] == 0x0211
    assert mid[4] == 1 and struct.unpack("<H", mid[3])[0] == 0x5A33  # PDI up, watchdog reloaded, ports 0/1 open
    assert last[4] == 1 and struct.unpack("<H", last[3])[0] == 0x5613  # port 1 closed (loop)
    assert apwr[4] == 1 and apwr[1] == (1 - 2 + N) & 0xFFFF  # ADP incremented by every slave
    assert fprd[4] == 1 and struct.unpack("<H", fprd[3])[0] == 0x2222
    assert nobody[4] == 0


def test_fprw_counts_three_and_armw_distributes_the_readers_value(wire):
    exchange, _bus = wire
    offset = struct.pack("<q", 123456789)
    (aw, fprw), = [parse(r) for r in exchange(frame(
        datagram(APWR, 0, 0x0010, struct.pack("<H", 0x1001)),
        datagram(FPRW, 0x1001, 0x0920, offset, more=False)))]
    assert aw[4] == 1 and fprw[4] == 3 and fprw[3] == bytes(8)  # read old value, then write
    (armw, brd), = [parse(r) for r in exchange(frame(
        datagram(ARMW, 0, 0x0920, b"\xff" * 8),
        datagram(BRD, 0, 0x0920, bytes(8), more=False)))]
    assert armw[4] == N and armw[3] == offset  # slave 1 reads, slaves 2..N write its value
    assert brd[4] == N and brd[3] == offset  # every slave now holds it (OR of equal values)


def test_sii_eeprom_read_through_the_eeprom_interface(wire):
    exchange, _bus = wire
    exchange(frame(datagram(APWR, 0, 0x0010, struct.pack("<H", 0x1001), more=False)))
    exchange(frame(datagram(APWR, 0, 0x0502, struct.pack("<HHH", 0x0100, 0x0008, 0), more=False)))
    (status, data), = [parse(r) for r in exchange(frame(
        datagram(FPRD, 0x1001, 0x0502, b"\x00\x00"), datagram(FPRD, 0x1001, 0x0508, bytes(8), more=False)))]
    desc = load_drive_descriptions(CONFIG)[0]
    st = struct.unpack("<H", status[3])[0]
    assert not st & 0x8000 and st & 0x0040  # not busy, 8-byte reads
    assert struct.unpack("<II", data[3]) == (desc.vendor_id, desc.product_code)


def test_a_frame_that_waited_in_the_socket_past_the_stale_age_is_dropped_unanswered():
    """A frame that waits behind a host stall is lost, never answered late (STALE_FRAME_AGE): a late
    reply could carry a reused SOEM frame index and hand a master inputs from the past."""
    import threading
    from industrial_motion.ethercat.virtual.bus import STALE_FRAME_AGE, VirtualBus
    with veth_pair("vdrvs") as pair:
        bus = VirtualBus(load_drive_descriptions(CONFIG), pair.slave_if).start()
        sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ECAT))
        try:
            sock.bind((pair.master_if, ETH_P_ECAT))
            sock.settimeout(0.2)
            brd = frame(datagram(BRD, 0, 0x0000, b"\x00\x00", more=False))

            def replies():
                got = []
                try:
                    while True:
                        raw, addr = sock.recvfrom(2048)
                        if raw[6] & 0x02:  # processed by a slave (source MAC bit 1 set)
                            got.append(raw)
                except socket.timeout:
                    return got

            sock.send(brd)
            assert len(replies()) == 1 and bus.stats().frames_stale == 0
            # hold the bus thread (a host stall) for 4x the stale age; the frame sent meanwhile waits
            holding = threading.Event()
            stall = threading.Thread(target=bus.call,
                                     args=(lambda: (holding.set(), time.sleep(4 * STALE_FRAME_AGE)),))
            stall.start()
            assert holding.wait(2.0)
            sock.send(brd)
            stall.join()
            assert replies() == [] and bus.stats().frames_stale == 1
            sock.send(brd)  # the link works again at once
            assert len(replies()) == 1 and bus.stats().frames_stale == 1
        finally:
            sock.close()
            bus.stop()
