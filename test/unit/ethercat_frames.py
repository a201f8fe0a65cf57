"""Raw EtherCAT frames from a test, on the master end of a veth pair (AF_PACKET, no SOEM).

Datagram layout of ETG.1000.4 clause 5.4 (Table 21 header: command, index, address, length with
the "more datagrams" bit 15, IRQ; data; working counter). :class:`RawMaster` sends one frame and
waits for the processed frame to come back, so conformance tests check the slaves against the
specification rather than against one master implementation's habits.
"""
import socket
import struct
import time

ETH_P_ECAT = 0x88A4
SRC_MAC = b"\x01\x01\x01\x01\x01\x01"  # a locally administered source address, as SOEM uses
PACKET_OUTGOING = 4  # linux/if_packet.h

# ETG.1000.4 Table 21 command types
NOP, APRD, APWR, APRW, FPRD, FPWR, FPRW, BRD, BWR, BRW, LRD, LWR, LRW, ARMW, FRMW = range(15)
COMMAND_NAMES = {APRD: "APRD", APWR: "APWR", APRW: "APRW", FPRD: "FPRD", FPWR: "FPWR", FPRW: "FPRW",
                 BRD: "BRD", BWR: "BWR", BRW: "BRW", LRD: "LRD", LWR: "LWR", LRW: "LRW",
                 ARMW: "ARMW", FRMW: "FRMW"}

_HEADER = struct.Struct("<BBHHHH")


def datagram(cmd, adp, ado, data, index=0x42, more=True):
    """One datagram (bytes); for logical commands ``adp`` / ``ado`` are the low / high address words."""
    length = len(data) | (0x8000 if more else 0)
    return _HEADER.pack(cmd, index, adp & 0xFFFF, ado & 0xFFFF, length, 0) + bytes(data) + b"\x00\x00"


def frame(*dgs):
    """Ethernet frame (broadcast destination, padded to 60 bytes) carrying the datagrams."""
    payload = b"".join(dgs)
    return (b"\xff" * 6 + SRC_MAC + struct.pack(">H", ETH_P_ECAT) + struct.pack("<H", len(payload) | 0x1000)
            + payload).ljust(60, b"\x00")


def parse(raw):
    """[(cmd, adp, ado, data, wkc)] of a returned frame."""
    out, pos = [], 16
    while True:
        cmd, _idx, adp, ado, length, _irq = _HEADER.unpack_from(raw, pos)
        n = length & 0x7FF
        data = bytes(raw[pos + 10:pos + 10 + n])
        wkc = struct.unpack_from("<H", raw, pos + 10 + n)[0]
        out.append((cmd, adp, ado, data, wkc))
        pos += 12 + n
        if not length & 0x8000:
            return out


class NoReply(AssertionError):
    """No processed frame came back within the timeout."""


class RawMaster:
    """AF_PACKET socket on ``ifname`` sending hand-built frames, one outstanding at a time."""

    def __init__(self, ifname, timeout=2.0):
        self.timeout = timeout
        self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ECAT))
        self.sock.bind((ifname, ETH_P_ECAT))
        self._index = 0

    def close(self):
        self.sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def exchange(self, raw):
        """Send frame ``raw``; return the parsed datagrams of the processed frame that comes back."""
        self.sock.send(raw)
        deadline = time.monotonic() + self.timeout
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise NoReply(f"no processed frame within {self.timeout} s")
            self.sock.settimeout(left)
            try:
                reply, addr = self.sock.recvfrom(2048)
            except socket.timeout:
                continue
            if addr[2] == PACKET_OUTGOING or reply[6] & 0x02 == 0:
                continue  # our own frame, or one that no slave processed
            if reply[16 + 1] == raw[16 + 1]:  # index of the first datagram
                return parse(reply)

    def send(self, cmd, adp, ado, data):
        """One datagram in its own frame; returns (data, wkc)."""
        self._index = (self._index + 1) & 0xFF
        (_c, _a, _o, out, wkc), = self.exchange(frame(datagram(cmd, adp, ado, data, index=self._index,
                                                               more=False)))
        return out, wkc

    # shorthands with the addressing of ETG.1000.4 clause 5.4.1
    def fprd(self, station, ado, n):
        return self.send(FPRD, station, ado, bytes(n))

    def fpwr(self, station, ado, data):
        return self.send(FPWR, station, ado, data)

    def u16(self, station, ado):
        data, wkc = self.fprd(station, ado, 2)
        assert wkc == 1, f"FPRD 0x{ado:04X} of station 0x{station:04X}: WKC {wkc}"
        return struct.unpack("<H", data)[0]

    def logical(self, cmd, address, data):
        return self.send(cmd, address & 0xFFFF, address >> 16, data)
