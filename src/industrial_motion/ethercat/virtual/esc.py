"""Emulated EtherCAT Slave Controller (ESC): register space, FMMUs, SyncManagers, AL state machine.

One :class:`EscSlave` is the wire-level view of one slave: a 64 KiB address space (registers
0x0000-0x0FFF, process RAM 0x1000-0xFFFF) accessed by the datagrams of :mod:`.bus`. Register
names and offsets are SOEM's (``ethercattype.h``: ``ECT_REG_ALCTL = 0x0120`` ...), the semantics
are those of the Beckhoff ESC datasheet section II (ET1100/ET1200 register description) and of
ETG.1000.6 (AL state machine, AL status codes):

* DL status 0x0110 reports port 0 open with communication and port 1 open/closed depending on
  whether a slave follows, so SOEM's ``ecx_config_init`` computes a line topology.
* AL control 0x0120 drives INIT -> PRE-OP -> SAFE-OP -> OP. Invalid requests are refused with the
  error indication bit (0x0130 bit 4) and an AL status code in 0x0134 (ETG.1000.6 Table 11); the
  error stays until the master acknowledges it (0x0120 bit 4).
* SyncManagers 0x0800 + 8n in mailbox mode (SM0 write, SM1 read, "mailbox full" status bit 3,
  repeat request / acknowledge for SOEM's ``ecx_mbxreceive``) and buffered mode (process data).
* FMMUs 0x0600 + 16n map logical addresses onto the SM buffers for LRD/LWR/LRW (byte
  granular, as SOEM maps byte-oriented slaves; applied by :mod:`.bus`).
* EEPROM interface 0x0500-0x050F (SOEM ``ecx_readeepromFP``: command 0x0502, address 0x0504,
  4- or 8-byte data at 0x0508, 8-byte reads announced by status bit 6).
* DC registers 0x0900-0x09A7: a BWR to 0x0900 latches the port receive times, 0x0910 reads the
  system time (local time + offset 0x0920), SYNC0 activation 0x0981, start 0x0990, cycle 0x09A0.
* Process data (SM) watchdog: 0x0400 divider, 0x0420 time, 0x0440 status; expiry in OP drops the
  slave to SAFE-OP with AL status code 0x001B.
* Process data SMs: SM3 (inputs) and SM2 (outputs) are open from SAFE-OP on; outputs written in
  SAFE-OP count in the working counter and make SAFE-OP -> OP possible, the drive acts on them in OP.

The application behind the ESC (CoE mailbox server and drive, :mod:`.drive`) plugs in through
:class:`EscApplication`.
"""
import struct

from .registers import (AlStatusCode, DEFAULT_WD_DIVIDER, DEFAULT_WD_TIME_PROCESSDATA, DLSTAT_COM_PORT0,
                        DLSTAT_COM_PORT1, DLSTAT_LINK_PORT0, DLSTAT_LINK_PORT1, DLSTAT_LOOP_PORT1, DLSTAT_LOOP_PORT2,
                        DLSTAT_LOOP_PORT3, DLSTAT_PDI_OPERATIONAL, DLSTAT_PDI_WATCHDOG_RELOADED, ECT_REG_ALCTL,
                        ECT_REG_ALIAS, ECT_REG_ALSTAT, ECT_REG_ALSTATCODE, ECT_REG_DCCYCLE0, ECT_REG_DCSOF,
                        ECT_REG_DCSTART0, ECT_REG_DCSYNCACT, ECT_REG_DCSYSDIFF, ECT_REG_DCSYSOFFSET,
                        ECT_REG_DCSYSTIME, ECT_REG_DCTIME0, ECT_REG_DCTIME1, ECT_REG_DCTIME2, ECT_REG_DCTIME3,
                        ECT_REG_DLSTAT, ECT_REG_EEPADR, ECT_REG_EEPCTL, ECT_REG_EEPDAT, ECT_REG_EEPSTAT,
                        ECT_REG_ESCSUP, ECT_REG_FMMU0, ECT_REG_PDICTL, ECT_REG_PORTDES, ECT_REG_SM0, ECT_REG_STADR,
                        ECT_REG_WD_COUNTER, ECT_REG_WD_DIV, ECT_REG_WD_STATUS, ECT_REG_WD_TIME_PDI,
                        ECT_REG_WD_TIME_PROCESSDATA, EC_ECMD_READ, EC_ECMD_RELOAD, EC_ECMD_WRITE, EC_ESTAT_NACK,
                        EC_ESTAT_R64, EC_STATE_ACK, EC_STATE_BOOT, EC_STATE_ERROR, EC_STATE_INIT,
                        EC_STATE_OPERATIONAL, EC_STATE_PRE_OP, EC_STATE_SAFE_OP, EEPROM_COMMAND_MASK, ESC_FMMU_COUNT,
                        ESC_MEMORY_SIZE, ESC_REGISTER_END, ESC_SM_COUNT, FMMU_SIZE, LOOP_TURNAROUND_DELAY_NS,
                        OUTPUT_WAIT_TIMEOUT_NS, PORT_FORWARD_DELAY_NS, SM_ACTIVATE_ENABLE, SM_ACTIVATE_REPEAT,
                        SM_CONTROL_DIRECTION_MASK, SM_CONTROL_MODE_MASK, SM_CONTROL_WATCHDOG, SM_DIRECTION_READ,
                        SM_DIRECTION_WRITE, SM_MODE_BUFFERED, SM_MODE_MAILBOX, SM_PDI_REPEAT_ACK, SM_SIZE,
                        SM_STATUS_MAILBOX_FULL, WATCHDOG_TICK_NS)

_U16 = struct.Struct("<H")
_U32 = struct.Struct("<I")
_U64 = struct.Struct("<Q")


class EscApplication:
    """What an ESC needs from the device behind it (the slave's firmware, PDI side).

    The default implementation is a device without mailbox or process data; :mod:`.drive`
    provides the CiA 402 drive.
    """

    def check_state_change(self, esc, current, requested):
        """Return an AlStatusCode refusing ``current -> requested``, or NO_ERROR to accept it."""
        return AlStatusCode.NO_ERROR

    def state_changed(self, esc, previous, current):
        """Called after the AL state changed (also on a watchdog drop to SAFE-OP)."""

    def mailbox_received(self, esc, request):
        """Handle one mailbox written to SM0 (bytes); return the response bytes or None."""
        return None

    def outputs_received(self, esc, now_ns):
        """Called after the master wrote the output SM (SM2) buffer."""

    def synchronized(self, esc, now_ns):
        """True when the device's cycle is synchronised (e.g. SYNC0 pulses running); SAFE-OP -> OP
        waits for it."""
        return True

    def watchdog_expired(self, esc):
        """Called once when the process data watchdog expires in OP."""


class EscSlave:
    """Register space and ESC logic of one slave.

    Parameters
    ----------
    eeprom : bytes
        SII EEPROM image (:func:`.sii.build_sii_image`), word 0x0004 holds the station alias.
    application : EscApplication
    clock_offset_ns : int
        Offset of this slave's local clock against the host monotonic clock (ESCs power up at
        different times; the master's DC set-up compensates it through 0x0920).
    """

    def __init__(self, eeprom, application, clock_offset_ns=0):
        self.mem = bytearray(ESC_MEMORY_SIZE + 2048)  # slack so no access needs bounds checks
        self.eeprom = bytearray(eeprom)
        self.app = application
        self.clock_offset_ns = int(clock_offset_ns)
        self.position = 0  # position in the chain (0-based), set by the bus
        self.downstream = 0  # answering slaves after this one, set by the bus
        self.station = 0
        self.al_state = EC_STATE_INIT
        self.al_error = False
        self.al_code = AlStatusCode.NO_ERROR
        self.fmmus = ()  # active FMMUs: (log_start, log_end, phys_start, readable, writable)
        self.fmmu_read = ()
        self.fmmu_write = ()
        self.sm = [None] * ESC_SM_COUNT  # (start, length, control, enabled) or None
        self.mbx_out = None  # (start, end) of the write mailbox (SM0 area)
        self.mbx_in = None  # (start, end) of the read mailbox (SM1 area)
        self.mbx_out_full = False
        self.mbx_in_full = False
        self.mbx_in_queue = []  # responses waiting for SM1 to become empty
        self.mbx_in_last = b""  # last response the master read from SM1 (repeat request)
        self.mbx_in_from_queue = False  # SM1 holds a reply that waited while SM1 was full
        self.mbx_pending = []  # mailbox requests to process after the frame went out
        self.outputs_area = None  # (start, end) of the output SM buffer
        self.inputs_area = None  # (start, end) of the input SM buffer
        self.outputs_enabled = False  # SM2 usable from ECAT (slave in SAFE-OP or OP)
        self.inputs_enabled = False  # SM3 usable from ECAT (slave in SAFE-OP or OP)
        self.outputs_written = False  # SM2 written by the last frame (consumed by the bus)
        self.outputs_valid = False  # outputs received since entering SAFE-OP
        self.last_output_ns = 0
        self.op_request_ns = None  # SAFE-OP -> OP pending since (ns) until outputs arrive
        self.wd_timeout_ns = (DEFAULT_WD_DIVIDER + 2) * WATCHDOG_TICK_NS * DEFAULT_WD_TIME_PROCESSDATA
        self.wd_enabled = False
        self.dc_written = None  # (last 32 bits written to 0x0910, host time ns)
        self.sync0_active = False
        self.sync0_generation = 0
        self.sync0_cycle_ns = 0
        self.sync0_start_ns = 0  # in system time
        self.writable = bytearray(ESC_REGISTER_END)
        self._init_registers()

    # ------------------------------------------------------------------ register reset values
    def _init_registers(self):
        m = self.mem
        m[0x0000] = 0x11  # type: ET1100-compatible
        m[0x0001] = 0x02  # revision
        _U16.pack_into(m, 0x0002, 0x0001)  # build
        m[0x0004] = ESC_FMMU_COUNT
        m[0x0005] = ESC_SM_COUNT
        m[0x0006] = 8  # process RAM in KiB
        m[ECT_REG_PORTDES] = 0x0F  # port 0 and port 1 MII, ports 2/3 not implemented
        _U16.pack_into(m, ECT_REG_ESCSUP, 0x01FC)  # FMMU bit ops, DC, 64-bit DC, ... (bit 2: DC)
        _U16.pack_into(m, ECT_REG_ALIAS, _U16.unpack_from(self.eeprom, 0x0004 * 2)[0])
        _U16.pack_into(m, ECT_REG_PDICTL, 0x0005)  # PDI: SPI slave
        _U16.pack_into(m, ECT_REG_WD_DIV, DEFAULT_WD_DIVIDER)
        _U16.pack_into(m, ECT_REG_WD_TIME_PDI, 1000)
        _U16.pack_into(m, ECT_REG_WD_TIME_PROCESSDATA, DEFAULT_WD_TIME_PROCESSDATA)
        _U16.pack_into(m, ECT_REG_WD_STATUS, 0x0001)
        _U16.pack_into(m, ECT_REG_EEPSTAT, EC_ESTAT_R64)
        self._write_al_status()
        w = self.writable
        for start, end in ((0x0010, 0x0012), (0x0100, 0x0104), (0x0108, 0x010A), (0x0120, 0x0122),
                           (0x0200, 0x0204), (0x0300, 0x0314), (0x0400, 0x0402), (0x0410, 0x0412),
                           (0x0420, 0x0422), (0x0442, 0x0443), (0x0500, 0x0501), (0x0502, 0x0510),
                           (0x0600, 0x0700), (0x0920, 0x0930), (0x0930, 0x0936), (0x0980, 0x0982),
                           (0x0990, 0x0998), (0x09A0, 0x09A8)):
            w[start:end] = b"\x01" * (end - start)
        for n in range(ESC_SM_COUNT):  # SM status (+5) and PDI control (+7) are read-only
            base = ECT_REG_SM0 + SM_SIZE * n
            w[base:base + 5] = b"\x01" * 5
            w[base + 6] = 1

    def set_link(self, downstream_connected):
        """Set DL status 0x0110 for a line: port 0 towards the master, port 1 towards the next."""
        value = DLSTAT_PDI_OPERATIONAL | DLSTAT_PDI_WATCHDOG_RELOADED | DLSTAT_LINK_PORT0 | DLSTAT_COM_PORT0 \
            | DLSTAT_LOOP_PORT2 | DLSTAT_LOOP_PORT3
        if downstream_connected:
            value |= DLSTAT_LINK_PORT1 | DLSTAT_COM_PORT1
        else:
            value |= DLSTAT_LOOP_PORT1  # port 1 closed: the frame turns around here
        _U16.pack_into(self.mem, ECT_REG_DLSTAT, value)

    # ------------------------------------------------------------------ clock
    def local_time(self, now_ns):
        """ESC local time (ns) at host monotonic time ``now_ns``."""
        return now_ns + self.clock_offset_ns

    def system_time(self, now_ns):
        """DC system time (ns since 2000-01-01 once the master set 0x0920)."""
        return (self.local_time(now_ns) + _U64.unpack_from(self.mem, ECT_REG_DCSYSOFFSET)[0]) \
            & 0xFFFFFFFFFFFFFFFF

    # ------------------------------------------------------------------ physical access
    def read(self, ado, length, now_ns):
        """Prepare a physical read of ``length`` bytes at ``ado``; return True if it counts.

        Side effects of reading (system time snapshot, mailbox emptied) happen here; the caller
        then copies ``self.mem[ado:ado + length]``.
        """
        end = ado + length
        if ado < 0x0930 and end > ECT_REG_DCSYSTIME:
            if ado < ECT_REG_DCSYSTIME + 8:
                _U64.pack_into(self.mem, ECT_REG_DCSYSTIME, self.system_time(now_ns))
            if end > ECT_REG_DCSYSDIFF:
                self._system_time_difference()
        mbx = self.mbx_in
        if mbx is not None and ado < mbx[1] and end > mbx[0]:
            if not self.mbx_in_full:
                return False
            if end >= mbx[1]:  # last byte read: mailbox handed over to the master
                # the caller copies this reply after we return; the next one waits for the PDI
                # side (service), as firmware refills SM1 only after the ESC signalled the read
                self.mbx_in_full = False
                self.mbx_in_last = bytes(self.mem[mbx[0]:mbx[1]])
                self._set_sm_status(1, False)
        area = self.inputs_area
        if area is not None and ado < area[1] and end > area[0] and not self.inputs_enabled:
            return False
        return True

    def write(self, ado, data, now_ns):
        """Physical write of ``data`` (bytes-like) at ``ado``; return True if it counts."""
        length = len(data)
        end = ado + length
        if ado >= ESC_REGISTER_END:
            return self._write_ram(ado, data, now_ns)
        mem = self.mem
        w = self.writable
        for i in range(length):
            a = ado + i
            if a < ESC_REGISTER_END:
                if w[a]:
                    mem[a] = data[i]
            else:
                break
        if end > ESC_REGISTER_END:
            self._write_ram(ESC_REGISTER_END, data[ESC_REGISTER_END - ado:], now_ns)
        # side effects, in register order
        if ado < 0x0012 and end > 0x0010:
            self.station = _U16.unpack_from(mem, ECT_REG_STADR)[0]
        if ado < 0x0122 and end > 0x0120:
            self._al_control(_U16.unpack_from(mem, ECT_REG_ALCTL)[0], now_ns)
        if ado < 0x0314 and end > 0x0300:
            mem[0x0300:0x0314] = bytes(0x14)  # any write clears the error counters
        if ado < 0x0402 and end > 0x0400 or ado < 0x0422 and end > 0x0420:
            div = _U16.unpack_from(mem, ECT_REG_WD_DIV)[0]
            self.wd_timeout_ns = (div + 2) * WATCHDOG_TICK_NS \
                * _U16.unpack_from(mem, ECT_REG_WD_TIME_PROCESSDATA)[0]
        if ado < 0x0510 and end > 0x0502:
            self._eeprom_command(ado, end)
        if ado < 0x0700 and end > 0x0600:
            self._parse_fmmus()
        if ado < 0x0840 and end > 0x0800:
            self._sm_written(ado, end, data)
        if ado < 0x0904 and end > 0x0900:
            self._latch_receive_times(now_ns)
        if ado < 0x0918 and end > 0x0910:
            self._system_time_written(ado, data, now_ns)
        if ado < 0x09A8 and end > 0x0980:
            self._dc_sync_written()
        return True

    def _write_ram(self, ado, data, now_ns):
        end = ado + len(data)
        mbx = self.mbx_out
        if mbx is not None and ado < mbx[1] and end > mbx[0]:
            if self.mbx_out_full:
                return False  # write to a full mailbox is not counted
            self.mem[ado:end] = data
            if end >= mbx[1]:
                self.mbx_out_full = True
                self._set_sm_status(0, True)
                self.mbx_pending.append(bytes(self.mem[mbx[0]:mbx[1]]))
            return True
        area = self.outputs_area
        if area is not None and ado < area[1] and end > area[0]:
            if not self.outputs_enabled:
                return False
            self.mem[ado:end] = data
            self.outputs_written = True
            self.last_output_ns = now_ns
            return True
        self.mem[ado:end] = data
        return True

    # ------------------------------------------------------------------ FMMU / SM configuration
    def _parse_fmmus(self):
        active = []
        for n in range(ESC_FMMU_COUNT):
            base = ECT_REG_FMMU0 + FMMU_SIZE * n
            log_start, log_len, _sb, _eb, phys, _pb, ftype, act = \
                struct.unpack_from("<IHBBHBBB", self.mem, base)
            if act & 0x01 and log_len:
                active.append((log_start, log_start + log_len, phys, bool(ftype & 1), bool(ftype & 2)))
        self.fmmus = tuple(active)
        self.fmmu_read = tuple((a, b, p) for a, b, p, r, _w in active if r)
        self.fmmu_write = tuple((a, b, p) for a, b, p, _r, wr in active if wr)

    def _sm_written(self, ado, end, data):
        for n in range(ESC_SM_COUNT):
            base = ECT_REG_SM0 + SM_SIZE * n
            if not (ado < base + SM_SIZE and end > base):
                continue
            old = self.sm[n]
            start, length, control = struct.unpack_from("<HHB", self.mem, base)
            activate = self.mem[base + 6]
            enabled = bool(activate & SM_ACTIVATE_ENABLE) and length > 0
            self.sm[n] = (start, length, control, enabled) if enabled else None
            if old != self.sm[n]:
                self._sm_reset(n)
            if n == 1 and enabled:  # repeat request toggled -> put the last response again
                req = activate & SM_ACTIVATE_REPEAT
                ack = self.mem[base + 7] & SM_PDI_REPEAT_ACK
                if req != ack:
                    self._repeat_mailbox()
                    self.mem[base + 7] = (self.mem[base + 7] & ~SM_PDI_REPEAT_ACK) | req
        self._map_areas()
        self.wd_enabled = self.sm_watchdog_enabled()

    def _sm_reset(self, n):
        if n == 0:
            self.mbx_out_full = False
            self.mbx_pending.clear()
            self._set_sm_status(0, False)
        elif n == 1:
            self.mbx_in_full = False
            self.mbx_in_queue.clear()
            self._set_sm_status(1, False)

    def _map_areas(self):
        """Find the mailbox and process data areas from the SM configuration."""
        self.mbx_out = self.mbx_in = self.outputs_area = self.inputs_area = None
        for n, cfg in enumerate(self.sm):
            if cfg is None:
                continue
            start, length, control, _en = cfg
            mode = control & SM_CONTROL_MODE_MASK
            direction = control & SM_CONTROL_DIRECTION_MASK
            area = (start, start + length)
            if mode == SM_MODE_MAILBOX:
                if direction == SM_DIRECTION_WRITE and self.mbx_out is None:
                    self.mbx_out = area
                elif direction == SM_DIRECTION_READ and self.mbx_in is None:
                    self.mbx_in = area
            else:
                if direction == SM_DIRECTION_WRITE and self.outputs_area is None:
                    self.outputs_area = area
                elif direction == SM_DIRECTION_READ and self.inputs_area is None:
                    self.inputs_area = area

    def _set_sm_status(self, n, full):
        a = ECT_REG_SM0 + SM_SIZE * n + 5
        if full:
            self.mem[a] |= SM_STATUS_MAILBOX_FULL
        else:
            self.mem[a] &= ~SM_STATUS_MAILBOX_FULL & 0xFF

    def sm_config(self, n):
        """(start, length, control, enabled) of SyncManager ``n`` or None if disabled."""
        return self.sm[n]

    # ------------------------------------------------------------------ mailbox (PDI side)
    def take_mailbox_requests(self):
        """Pop the mailbox requests written since the last call (PDI reads SM0, frees it)."""
        if not self.mbx_pending:
            return ()
        requests = self.mbx_pending
        self.mbx_pending = []
        self.mbx_out_full = False
        self._set_sm_status(0, False)
        return requests

    def post_mailbox(self, response):
        """Put a response into the read mailbox (SM1), or queue it (in order) while SM1 is full."""
        if self.mbx_in is None:
            return
        if self.mbx_in_full or self.mbx_in_queue:
            self.mbx_in_queue.append(bytes(response))
        else:
            self._post_mailbox(bytes(response))

    def _post_mailbox(self, response, from_queue=False):
        start, end = self.mbx_in
        size = end - start
        self.mem[start:end] = bytes(response[:size]).ljust(size, b"\x00")
        self.mbx_in_full = True
        self.mbx_in_from_queue = from_queue
        self._set_sm_status(1, True)

    def _repeat_mailbox(self):
        """Mailbox repeat request (ETG.1000.6 5.6.2.3, 0x080E bit 1 toggled): the master lost the
        reply it read last; put that one back into SM1. A reply that followed it from the queue
        goes back to the queue head; a reply the master never read stays (its read was lost)."""
        if not self.mbx_in_last:
            return
        if self.mbx_in_full:
            if not self.mbx_in_from_queue:
                return
            start, end = self.mbx_in
            self.mbx_in_queue.insert(0, bytes(self.mem[start:end]))
        self._post_mailbox(self.mbx_in_last)

    def refill_mailbox(self):
        """PDI side, between frames: the next queued reply into SM1 once the master read the last."""
        if self.mbx_in_queue and not self.mbx_in_full and self.mbx_in is not None:
            self._post_mailbox(self.mbx_in_queue.pop(0), from_queue=True)

    # ------------------------------------------------------------------ AL state machine
    def _write_al_status(self):
        _U16.pack_into(self.mem, ECT_REG_ALSTAT, self.al_state | (EC_STATE_ERROR if self.al_error else 0))
        _U16.pack_into(self.mem, ECT_REG_ALSTATCODE, self.al_code)

    def set_error(self, state, code):
        """Go to ``state`` with the error indication and AL status ``code`` (slave-initiated)."""
        previous = self.al_state
        self.al_error = True
        self.al_code = code
        if state != previous:
            self._enter(state, previous)
        self._write_al_status()

    def _al_control(self, control, now_ns):
        requested = control & 0x0F
        ack = bool(control & EC_STATE_ACK)
        if self.al_error:
            if not ack:
                return  # an indicated error must be acknowledged before any state change
            self.al_error = False
            self.al_code = AlStatusCode.NO_ERROR
        current = self.al_state
        self.op_request_ns = None
        if requested == current:
            self._write_al_status()
            return
        code = self._check_request(current, requested)
        if code == AlStatusCode.NO_ERROR:
            code = self.app.check_state_change(self, current, requested)
        if code != AlStatusCode.NO_ERROR:
            fallback = current
            if code in (AlStatusCode.INVALID_OUTPUT_CONFIGURATION, AlStatusCode.INVALID_INPUT_CONFIGURATION,
                        AlStatusCode.INVALID_SYNC_MANAGER_CONFIGURATION) and current > EC_STATE_PRE_OP:
                fallback = EC_STATE_PRE_OP
            self.set_error(fallback, code)
            return
        if requested == EC_STATE_OPERATIONAL:
            # OP once valid outputs arrived and the device is synchronised (ETG.1000.6 SAFEOP_2_OP)
            self.op_request_ns = now_ns
            self._write_al_status()
            return
        self._enter(requested, current)
        self._write_al_status()

    def _check_request(self, current, requested):
        if requested == EC_STATE_BOOT:
            return AlStatusCode.BOOTSTRAP_NOT_SUPPORTED
        if requested not in (EC_STATE_INIT, EC_STATE_PRE_OP, EC_STATE_SAFE_OP, EC_STATE_OPERATIONAL):
            return AlStatusCode.UNKNOWN_REQUESTED_STATE
        if requested < current:
            return AlStatusCode.NO_ERROR  # every downward transition is allowed
        if current == EC_STATE_INIT and requested != EC_STATE_PRE_OP:
            return AlStatusCode.INVALID_REQUESTED_STATE_CHANGE
        if current == EC_STATE_PRE_OP and requested == EC_STATE_OPERATIONAL:
            return AlStatusCode.INVALID_REQUESTED_STATE_CHANGE
        return AlStatusCode.NO_ERROR

    def _enter(self, state, previous):
        self.al_state = state
        self.inputs_enabled = state >= EC_STATE_SAFE_OP
        # SM2 opens with SM3 on PRE-OP -> SAFE-OP, as slave stacks enable it (ETG.1000.6 6.4.1): the
        # master's outputs are accepted and counted in SAFE-OP, but reach the drive only in OP
        self.outputs_enabled = state >= EC_STATE_SAFE_OP
        if state < EC_STATE_OPERATIONAL:
            self.outputs_valid = False  # the next SAFE-OP -> OP needs fresh outputs
        if state == EC_STATE_INIT:
            for n in (0, 1):
                self._sm_reset(n)
            self.mbx_in_last = b""
        self.op_request_ns = None
        self.app.state_changed(self, previous, state)

    def service(self, now_ns):
        """Time-driven ESC work between frames: pending SAFE-OP -> OP, outputs handed to the drive
        in OP, process data watchdog."""
        written = self.outputs_written
        if written:
            self.outputs_written = False
            self.outputs_valid = True
            _U16.pack_into(self.mem, ECT_REG_WD_STATUS, 0x0001)
        if self.op_request_ns is not None:
            if self.outputs_valid and self.app.synchronized(self, now_ns):
                self.last_output_ns = max(self.last_output_ns, self.op_request_ns)  # watchdog starts with OP
                self._enter(EC_STATE_OPERATIONAL, self.al_state)
                self._write_al_status()
            elif now_ns - self.op_request_ns > OUTPUT_WAIT_TIMEOUT_NS:
                self.set_error(self.al_state, AlStatusCode.NO_VALID_OUTPUTS if not self.outputs_valid
                               else AlStatusCode.NO_SYNC_ERROR)
                self.op_request_ns = None
        if written and self.al_state == EC_STATE_OPERATIONAL:
            self.app.outputs_received(self, now_ns)
        if self.al_state == EC_STATE_OPERATIONAL and self.wd_enabled and self.wd_timeout_ns > 0 \
                and now_ns - self.last_output_ns > self.wd_timeout_ns:
            _U16.pack_into(self.mem, ECT_REG_WD_STATUS, 0x0000)
            self.mem[ECT_REG_WD_COUNTER] = (self.mem[ECT_REG_WD_COUNTER] + 1) & 0xFF
            self.set_error(EC_STATE_SAFE_OP, AlStatusCode.SYNC_MANAGER_WATCHDOG)
            self.app.watchdog_expired(self)

    def sm_watchdog_enabled(self):
        """True if the output SM has its watchdog trigger bit set (0x0804 bit 6)."""
        for cfg in self.sm:
            if cfg is not None and cfg[2] & SM_CONTROL_DIRECTION_MASK == SM_DIRECTION_WRITE \
                    and cfg[2] & SM_CONTROL_MODE_MASK == SM_MODE_BUFFERED:
                return bool(cfg[2] & SM_CONTROL_WATCHDOG)
        return False

    # ------------------------------------------------------------------ EEPROM interface
    def _eeprom_command(self, ado, end):
        if not (ado <= 0x0503 < end):
            return  # command byte not written
        mem = self.mem
        ctl = _U16.unpack_from(mem, ECT_REG_EEPCTL)[0]
        command = ctl & EEPROM_COMMAND_MASK
        address = _U32.unpack_from(mem, ECT_REG_EEPADR)[0]
        status = EC_ESTAT_R64
        if command == EC_ECMD_READ & EEPROM_COMMAND_MASK:
            byte = address * 2
            chunk = bytes(self.eeprom[byte:byte + 8]).ljust(8, b"\xff")
            mem[ECT_REG_EEPDAT:ECT_REG_EEPDAT + 8] = chunk
            if byte >= len(self.eeprom):
                status |= EC_ESTAT_NACK
        elif command == EC_ECMD_WRITE & EEPROM_COMMAND_MASK:
            byte = address * 2
            if byte + 2 <= len(self.eeprom):
                self.eeprom[byte:byte + 2] = mem[ECT_REG_EEPDAT:ECT_REG_EEPDAT + 2]
            else:
                status |= EC_ESTAT_NACK
        elif command == EC_ECMD_RELOAD & EEPROM_COMMAND_MASK:
            _U16.pack_into(mem, ECT_REG_ALIAS, _U16.unpack_from(self.eeprom, 0x0004 * 2)[0])
        _U16.pack_into(mem, ECT_REG_EEPSTAT, status)  # command done: busy clear

    # ------------------------------------------------------------------ distributed clocks
    def _latch_receive_times(self, now_ns):
        """Latch port receive times for the frame that wrote 0x0900 (line topology model)."""
        n_after = self.downstream  # slaves after this one that answer
        t0 = self.local_time(now_ns) + self.position * PORT_FORWARD_DELAY_NS
        _U32.pack_into(self.mem, ECT_REG_DCTIME0, t0 & 0xFFFFFFFF)
        if n_after:
            t1 = t0 + 2 * n_after * PORT_FORWARD_DELAY_NS + LOOP_TURNAROUND_DELAY_NS
            _U32.pack_into(self.mem, ECT_REG_DCTIME1, t1 & 0xFFFFFFFF)
        else:
            _U32.pack_into(self.mem, ECT_REG_DCTIME1, 0)
        _U32.pack_into(self.mem, ECT_REG_DCTIME2, 0)
        _U32.pack_into(self.mem, ECT_REG_DCTIME3, 0)
        _U64.pack_into(self.mem, ECT_REG_DCSOF, t0 & 0xFFFFFFFFFFFFFFFF)

    def _system_time_written(self, ado, data, now_ns):
        """A write to 0x0910 is compared with the local copy of the system time (result: 0x092C).

        Only recorded here (it arrives every cycle through FRMW); the difference is computed when
        0x092C is read.
        """
        if ado == ECT_REG_DCSYSTIME and len(data) >= 4:
            self.dc_written = (_U32.unpack_from(data, 0)[0], now_ns)

    def _system_time_difference(self):
        if self.dc_written is None:
            return
        written, at_ns = self.dc_written
        local = self.system_time(at_ns) & 0xFFFFFFFF
        diff = (local - written) & 0xFFFFFFFF
        if diff >= 0x80000000:
            value = (-diff) & 0x7FFFFFFF  # local copy smaller than received time: sign bit clear
        else:
            value = 0x80000000 | (diff & 0x7FFFFFFF)
        _U32.pack_into(self.mem, ECT_REG_DCSYSDIFF, value)

    def _dc_sync_written(self):
        act = self.mem[ECT_REG_DCSYNCACT]
        self.sync0_cycle_ns = _U32.unpack_from(self.mem, ECT_REG_DCCYCLE0)[0]
        self.sync0_start_ns = _U64.unpack_from(self.mem, ECT_REG_DCSTART0)[0]
        active = (act & 0x03) == 0x03 and self.sync0_cycle_ns > 0
        if active and not self.sync0_active:
            self.sync0_generation += 1  # SYNC0 (re)started: the drive re-aligns its cycle count
        self.sync0_active = active


