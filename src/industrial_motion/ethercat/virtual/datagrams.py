"""EtherCAT datagrams through a line of ESCs (ETG.1000.4 clause 5.4: commands, addressing, working counter).

:class:`FrameProcessor` processes every datagram of one frame in place, as the slaves of a real
line do on the way through: APRD/APWR/APRW address the slave whose auto-increment address (ADP,
incremented by every slave) is 0; FPRD/FPWR/FPRW the slave whose station address 0x0010 equals
ADP; BRD/BWR/BRW every slave (BRD ORs the slaves' data); LRD/LWR/LRW go through the FMMUs; ARMW /
FRMW: the addressed slave reads, every other slave writes. Working counter per addressed slave:
read +1, write +1, read-write +1 read +2 write; logical per slave whose FMMU matched: LRD +1,
LWR +1, LRW +1 read +2 write (Table 24 ff.).

The reply path allocates nothing per frame: the datagram records are preallocated, the frame
buffer is processed in place.
"""
import struct

from .registers import ECT_REG_DCSYSTIME

ETH_HEADER_SIZE = 14
ECAT_HEADER_SIZE = 2
ECAT_TYPE_COMMANDS = 0x1
DATAGRAM_HEADER_SIZE = 10
WKC_SIZE = 2
SOURCE_MAC_PROCESSED_BIT = 0x02  # byte 0 of the source MAC, set by the ESC processing unit
MAX_DATAGRAMS = 128  # more than a 1518-byte frame can hold (12 bytes each at least)

# EtherCAT command types (ETG.1000.4 Table 21; SOEM ec_cmdtype)
EC_CMD_NOP, EC_CMD_APRD, EC_CMD_APWR, EC_CMD_APRW = 0, 1, 2, 3
EC_CMD_FPRD, EC_CMD_FPWR, EC_CMD_FPRW = 4, 5, 6
EC_CMD_BRD, EC_CMD_BWR, EC_CMD_BRW = 7, 8, 9
EC_CMD_LRD, EC_CMD_LWR, EC_CMD_LRW = 10, 11, 12
EC_CMD_ARMW, EC_CMD_FRMW = 13, 14

_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_DG_HEADER = struct.Struct("<BBHHHH")


class FrameProcessor:
    """Processes frames in place; holds the preallocated datagram records
    [cmd, adp, ado, length, data offset, wkc offset, wkc, header offset]."""

    def __init__(self):
        self._records = [[0] * 8 for _ in range(MAX_DATAGRAMS)]
        # command -> handler(chain, dg, buf, view, now); NOP and unknown commands pass untouched
        self._handlers = {
            EC_CMD_APRD: self._position_access, EC_CMD_APWR: self._position_access, EC_CMD_APRW: self._position_access,
            EC_CMD_FPRD: self._station_access, EC_CMD_FPWR: self._station_access, EC_CMD_FPRW: self._station_access,
            EC_CMD_BRD: self._broadcast_access, EC_CMD_BWR: self._broadcast_access, EC_CMD_BRW: self._broadcast_access,
            EC_CMD_LRD: _logical, EC_CMD_LWR: _logical, EC_CMD_LRW: _logical,
            EC_CMD_ARMW: self._read_multiple_write, EC_CMD_FRMW: self._read_multiple_write,
        }

    def process(self, chain, buf, view, n, now):
        """Process the EtherCAT frame in ``buf[:n]`` (``view`` = memoryview of ``buf``) in place
        through the slaves ``chain`` at host time ``now`` (ns); return True if it goes back."""
        if not chain:
            return False  # slave 1 unplugged: the master's link is down, nothing comes back
        if buf[12] != 0x88 or buf[13] != 0xA4:
            return False
        ecat = _U16.unpack_from(buf, ETH_HEADER_SIZE)[0]
        if ecat >> 12 == ECAT_TYPE_COMMANDS:
            count = self._parse(buf, min(ETH_HEADER_SIZE + ECAT_HEADER_SIZE + (ecat & 0x07FF), n))
            records = self._records
            handlers = self._handlers
            # Datagram-major order gives the same result as the wire's slave-major order: a slave's
            # memory is private and each datagram meets the slaves in line order either way.
            for k in range(count):
                dg = records[k]
                handler = handlers.get(dg[0])
                if handler is not None:
                    handler(chain, dg, buf, view, now)
            for k in range(count):
                dg = records[k]
                _U16.pack_into(buf, dg[7] + 2, dg[1])
                _U16.pack_into(buf, dg[5], dg[6] & 0xFFFF)
        buf[6] |= SOURCE_MAC_PROCESSED_BIT
        return True

    def _parse(self, buf, end):
        """Fill the datagram records from the EtherCAT datagrams in ``buf[16:end]`` (ETG.1000.4
        Table 21 header: cmd, idx, ADP, ADO, length with the "more datagrams" bit 15, IRQ; data;
        WKC); return how many. A datagram cut off by ``end`` ends the list."""
        pos = ETH_HEADER_SIZE + ECAT_HEADER_SIZE
        records = self._records
        count = 0
        while pos + DATAGRAM_HEADER_SIZE + WKC_SIZE <= end and count < MAX_DATAGRAMS:
            cmd, _idx, adp, ado, dlen_raw, _irq = _DG_HEADER.unpack_from(buf, pos)
            dlen = dlen_raw & 0x07FF
            data = pos + DATAGRAM_HEADER_SIZE
            wkc_off = data + dlen
            if wkc_off + WKC_SIZE > end:
                break
            dg = records[count]
            dg[0], dg[1], dg[2], dg[3], dg[4], dg[5], dg[6], dg[7] = \
                cmd, adp, ado, dlen, data, wkc_off, _U16.unpack_from(buf, wkc_off)[0], pos
            count += 1
            pos = wkc_off + WKC_SIZE
            if not dlen_raw & 0x8000:
                break
        return count

    @staticmethod
    def _read_multiple_write(chain, dg, buf, view, now):
        """ARMW / FRMW (ETG.1000.4 5.4.1): the addressed slave (auto-increment ADP 0, or station
        address ADP) reads into the datagram, every other slave writes what passes it (DC system
        time 0x0910: latched with the host time as the slave's DC write)."""
        adp, ado, dlen, data = dg[1], dg[2], dg[3], dg[4]
        armw = dg[0] == EC_CMD_ARMW
        for esc in chain:
            if (adp == 0) if armw else (adp == esc.station):
                dg[6] += _physical(esc, 0, dg, buf, view, now)
            elif ado == ECT_REG_DCSYSTIME and dlen >= 4:
                esc.dc_written = (_U32.unpack_from(buf, data)[0], now)
                dg[6] += 1
            elif esc.write(ado, view[data:data + dlen], now):
                dg[6] += 1
            if armw:
                adp = (adp + 1) & 0xFFFF
        dg[1] = adp

    @staticmethod
    def _station_access(chain, dg, buf, view, now):
        """FPRD / FPWR / FPRW (ETG.1000.4 5.4.1): the slave whose station address 0x0010 equals ADP."""
        adp = dg[1]
        kind = dg[0] - EC_CMD_FPRD
        for esc in chain:
            if adp == esc.station:
                dg[6] += _physical(esc, kind, dg, buf, view, now)

    @staticmethod
    def _position_access(chain, dg, buf, view, now):
        """APRD / APWR / APRW (ETG.1000.4 5.4.1): the slave that sees ADP 0; every slave increments ADP."""
        adp = dg[1]
        kind = dg[0] - EC_CMD_APRD
        for esc in chain:
            if adp == 0:
                dg[6] += _physical(esc, kind, dg, buf, view, now)
            adp = (adp + 1) & 0xFFFF
        dg[1] = adp

    @staticmethod
    def _broadcast_access(chain, dg, buf, view, now):
        """BRD / BWR / BRW (ETG.1000.4 5.4.1): every slave (BRD ORs the slaves' data); every slave increments ADP."""
        kind = dg[0] - EC_CMD_BRD
        for esc in chain:
            dg[6] += _broadcast(esc, kind, dg, buf, view, now)
        dg[1] = (dg[1] + len(chain)) & 0xFFFF


def _logical(chain, dg, buf, view, now):
    """LRD / LWR / LRW (ETG.1000.4 5.4.3) through the FMMUs of every slave, 32-bit logical address
    ADP | ADO << 16; adds to the datagram's WKC.

    Byte-granular FMMUs (start bit 0, end bit 7), which SOEM programs for byte-oriented
    slaves. ETG.1000.4 5.4.3: per slave +1 if an input FMMU mapped; if an output FMMU mapped,
    +1 for LWR and +2 for LRW (its write part).
    """
    cmd, laddr, data_off = dg[0], dg[1] | (dg[2] << 16), dg[4]
    do_read, do_write = cmd != EC_CMD_LWR, cmd != EC_CMD_LRD
    lend = laddr + dg[3]
    inc = 0
    write_inc = 2 if do_read else 1
    for esc in chain:
        mem = esc.mem
        if do_write and esc.outputs_enabled:
            for log_start, log_end, phys in esc.fmmu_write:
                lo = log_start if log_start > laddr else laddr
                hi = log_end if log_end < lend else lend
                if lo < hi:
                    p = phys + lo - log_start
                    f = data_off + lo - laddr
                    mem[p:p + hi - lo] = buf[f:f + hi - lo]
                    esc.outputs_written = True
                    esc.last_output_ns = now
                    inc += write_inc
                    break
        if do_read and esc.inputs_enabled:
            for log_start, log_end, phys in esc.fmmu_read:
                lo = log_start if log_start > laddr else laddr
                hi = log_end if log_end < lend else lend
                if lo < hi:
                    p = phys + lo - log_start
                    f = data_off + lo - laddr
                    buf[f:f + hi - lo] = mem[p:p + hi - lo]
                    inc += 1
                    break
    dg[6] += inc


def _physical(esc, kind, dg, buf, view, now):
    """Addressed physical access; kind 0 read, 1 write, 2 read-write. Returns the WKC increment."""
    ado, dlen, data = dg[2], dg[3], dg[4]
    if kind == 0:
        if esc.read(ado, dlen, now):
            buf[data:data + dlen] = esc.mem[ado:ado + dlen]
            return 1
        return 0
    if kind == 1:
        return 1 if esc.write(ado, view[data:data + dlen], now) else 0
    incoming = bytes(view[data:data + dlen])
    inc = 0
    if esc.read(ado, dlen, now):
        buf[data:data + dlen] = esc.mem[ado:ado + dlen]
        inc += 1
    if esc.write(ado, incoming, now):
        inc += 2
    return inc


def _broadcast(esc, kind, dg, buf, view, now):
    ado, dlen, data = dg[2], dg[3], dg[4]
    if kind == 1:
        return 1 if esc.write(ado, view[data:data + dlen], now) else 0
    incoming = bytes(view[data:data + dlen])
    inc = 0
    if esc.read(ado, dlen, now):
        value = int.from_bytes(incoming, "little") | int.from_bytes(esc.mem[ado:ado + dlen], "little")
        buf[data:data + dlen] = value.to_bytes(dlen, "little")
        inc += 1
    if kind == 2 and esc.write(ado, incoming, now):
        inc += 2
    return inc
