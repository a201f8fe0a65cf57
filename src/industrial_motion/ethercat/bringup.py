"""Bring-up of the EtherCAT bus on pysoem (SOEM ``simple_test.c`` order, with the ETG.1020 hooks).

1. :func:`open_bus`: ``open`` the NIC (raw socket: needs CAP_NET_RAW);
2. :func:`configure_to_safeop`: ``config_init`` (slaves to PRE-OP); compare every found slave with
   the configuration (count, vendor id, product code, order) and refuse a mismatch with
   :class:`SlaveMismatch` naming the slave; ``config_dc`` (propagation delays, system-time offsets)
   when distributed clocks are enabled; ``config_map``, with each slave's PRE-OP -> SAFE-OP hook
   (pysoem ``setup_func``, :func:`preop_hook`): start-up SDOs (0x6060 = 8, 0x60C2, 0x6065, user
   SDOs), the SyncManager watchdog (ESC 0x0420) and SYNC0 (``dc_sync``, cycle = bus period,
   configured shift); the process image checked against the PDO mapping
   (:class:`ProcessImageMismatch`); wait for SAFE-OP;
3. the master then starts its cycle thread in SAFE-OP (inputs valid, outputs disabled), and only
   then :func:`request_op`, so every slave sees valid outputs before its SM watchdog runs.

Every failure is a :class:`BringUpError` naming the slave, the object or the state involved.
"""
import logging
import os
import struct
import time

from industrial_motion.errors import MotionError, MoveItErrorCode
from industrial_motion.ethercat import cia402
from industrial_motion.ethercat.faults import AL_OP, AL_SAFEOP, AL_STATE_NAMES, BusHealth, al_state_text, al_status_text

try:  # pysoem is a hard requirement of the master, but importing this module must not need it
    import pysoem
except ImportError:  # pragma: no cover - reported when the master is started
    pysoem = None

#: Attempts of a start-up SDO download, a register write or a mapping read whose frame was lost
#: (working counter 0 / no frame), and of config_map when SOEM's read-back of the mapping lost one.
MAILBOX_ATTEMPTS = 3
#: us. SOEM's EC_TIMEOUTRET (``pysoem.settings.timeouts.ret``; EC_TIMEOUTRET3 is 3x) while the bus is
#: brought up. SOEM's 2 ms default (6 ms for a mailbox write) turns a reply that a host stall
#: delayed a few ms into a lost frame, and SOEM's read-back of the PDO mapping counts an entry it
#: could not read as 0 bits (a 13 B process image for a 17 B TxPDO: one of five fresh-clone test
#: runs; plain SOEM with every reply 4 ms late: config_init 41 s, config_map failed). Bring-up frames go one at a
#: time, so the longer wait costs only where a frame is really lost; the cycle sets its own receive
#: timeout and the default is restored before it starts.
BRINGUP_RETURN_TIMEOUT_US = 20000
#: us. Timeout of one ``state_check`` while waiting for a state (blocking wait).
STATE_CHECK_TIMEOUT_US = 50000
#: s. Poll period of a non-blocking wait for a state (the cycle thread keeps the frames going).
STATE_POLL_PERIOD = 0.01
#: s. Pause between two detection broadcasts (config_init) while no slave answers.
DETECTION_RETRY_PERIOD = 0.01


_LOG = logging.getLogger(__name__)


class BringUpError(MotionError):
    """The bus cannot be brought to OP / the drives to OPERATION_ENABLED; names the slave."""

    code = MoveItErrorCode.CONTROL_FAILED


class SlaveMismatch(BringUpError):
    """The slaves found on the bus differ from config/ethercat.yaml (count, identity, order)."""


class ProcessImageMismatch(BringUpError):
    """config_map gave a slave a process image of another size than its configured PDO mapping.

    SOEM sizes the image from the PDO mapping it reads back by SDO (0x1C12/0x1C13, 0x1600/0x1A00): a
    slave whose mapping objects say otherwise than its configuration is refused.
    """


class DriveIo:
    """Struct layouts and field positions of one slave's process image (RxPDO outputs, TxPDO inputs)."""

    def __init__(self, slave_cfg):
        rx, tx = slave_cfg.rx_pdo.layout(), slave_cfg.tx_pdo.layout()
        self.rx_struct, self.tx_struct = struct.Struct(rx.struct_format), struct.Struct(tx.struct_format)
        self.rx_size, self.tx_size = rx.byte_size, tx.byte_size
        self.rx_len = len(rx.fields)
        self.cw = rx.position_of(cia402.CONTROLWORD)
        self.target = rx.position_of(cia402.TARGET_POSITION)
        self.mode = rx.position_of(cia402.MODES_OF_OPERATION)
        self.velocity_offset = rx.position_of(cia402.VELOCITY_OFFSET)
        self.sw = tx.position_of(cia402.STATUSWORD)
        self.position = tx.position_of(cia402.POSITION_ACTUAL_VALUE)
        self.velocity = tx.position_of(cia402.VELOCITY_ACTUAL_VALUE)
        self.error_code = tx.position_of(cia402.ERROR_CODE)
        self.mode_display = tx.position_of(cia402.MODES_OF_OPERATION_DISPLAY)
        self.outputs = [0] * self.rx_len
        if self.mode is not None:
            self.outputs[self.mode] = cia402.MODE_CYCLIC_SYNC_POSITION


def open_bus(cfg):
    """A pysoem Master on ``cfg.interface`` and the sockets SOEM opened for it ({(fd, link)})."""
    if pysoem is None:
        raise BringUpError("pysoem is not installed (requirements.txt pins pysoem==1.1.13)")
    bus = pysoem.Master()
    # Mailbox (SDO) and config_init calls wait for the slaves: without the GIL, so the cycle
    # thread keeps the process data going while the supervisor reconfigures a slave.
    bus.always_release_gil = True
    fds_before = _open_fds()
    try:
        bus.open(cfg.interface)
    except ConnectionError as exc:
        raise BringUpError(f"cannot open interface '{cfg.interface}' ({exc}): it must exist and the process "
                           "needs CAP_NET_RAW (see README, 'EtherCAT master')") from None
    return bus, _open_fds() - fds_before


def configure_to_safeop(bus, cfg, io, health: BusHealth) -> None:
    """config_init, identities, hooks, config_dc, config_map, process-image check, wait for SAFE-OP.

    A slave whose process image SOEM sized otherwise than its PDO mapping is checked by reading its
    mapping objects back here, each read repeated when its frame is lost: if they hold the
    configured mapping, SOEM's own read-back lost a reply and the whole configuration is done again
    (at most :data:`MAILBOX_ATTEMPTS` times, logged); if they do not, :class:`ProcessImageMismatch`
    names what the slave holds.
    """
    saved = pysoem.settings.timeouts.ret
    pysoem.settings.timeouts.ret = max(saved, BRINGUP_RETURN_TIMEOUT_US)
    try:
        for attempt in range(1, MAILBOX_ATTEMPTS + 1):
            _init_and_map(bus, cfg)
            wrong = _process_image_mismatch(bus, cfg, io)
            if wrong is None:
                break
            if attempt == MAILBOX_ATTEMPTS:
                raise ProcessImageMismatch(f"{wrong}; the slave's mapping objects hold the configured mapping, "
                                           f"but SOEM's read-back of them lost a reply {attempt} times in a row")
            _LOG.warning("bring-up: %s; the slave's mapping objects hold the configured mapping (SOEM's "
                         "read-back lost a reply): configuring the bus again (attempt %d of %d)",
                         wrong, attempt + 1, MAILBOX_ATTEMPTS)
        wait_state(bus, cfg, health, AL_SAFEOP, cfg.state_timeout, blocking=True)
    finally:
        pysoem.settings.timeouts.ret = saved


def _init_and_map(bus, cfg) -> None:
    """config_init (until a slave answers or state_timeout), identities, hooks, config_dc, config_map."""
    # Slaves that boot after the master, or a host that keeps the link's other end off the CPU
    # for longer than SOEM's 20 ms detection broadcast: ask again until state_timeout.
    deadline = time.monotonic() + cfg.state_timeout
    found = bus.config_init()
    while found <= 0 and time.monotonic() < deadline:
        time.sleep(DETECTION_RETRY_PERIOD)
        found = bus.config_init()
    if found <= 0:
        raise BringUpError(f"no EtherCAT slave answers on interface '{cfg.interface}' within state_timeout "
                           f"{cfg.state_timeout} s "
                           f"(expected {len(cfg.slaves)}: first '{cfg.slaves[0].name}')")
    check_identities(cfg, bus.slaves)
    for slave, slave_cfg in zip(bus.slaves, cfg.slaves):
        slave.setup_func = preop_hook(cfg, slave_cfg)
    if cfg.dc_enabled and not bus.config_dc():
        raise BringUpError(f"distributed_clocks.enabled is true but no slave on '{cfg.interface}' supports DC")
    try:
        bus.config_map()
    except pysoem.ConfigMapError as exc:
        raise BringUpError("config_map failed: " + "; ".join(describe_soem_error(e, cfg) for e in exc.error_list)) \
            from None
    except (pysoem.SdoError, pysoem.MailboxError, pysoem.WkcError, pysoem.PacketError) as exc:
        raise BringUpError(f"PRE-OP -> SAFE-OP hook failed: {describe_soem_error(exc, cfg)}") from None


def _process_image_mismatch(bus, cfg, io):
    """None when every slave's process image has its PDO mapping's size; else the text naming the
    first that does not, after its mapping objects were read back and found to hold the
    configured mapping (:class:`ProcessImageMismatch` when they do not)."""
    for slave, slave_cfg, drive_io in zip(bus.slaves, cfg.slaves, io):
        in_size, out_size = len(slave.input), len(slave.output)
        if in_size == drive_io.tx_size and out_size == drive_io.rx_size:
            continue
        text = (f"{slave_cfg.describe()}: process image inputs {in_size} B / outputs {out_size} B, but "
                f"TxPDO 0x{slave_cfg.tx_pdo.index:04X} needs {drive_io.tx_size} B and RxPDO "
                f"0x{slave_cfg.rx_pdo.index:04X} needs {drive_io.rx_size} B")
        for assign, mapping in ((SM2_PDO_ASSIGN, slave_cfg.rx_pdo), (SM3_PDO_ASSIGN, slave_cfg.tx_pdo)):
            held = read_pdo_assignment(slave, slave_cfg, assign)
            wanted = [(mapping.index, [e.mapping_value for e in mapping.entries])]
            if held != wanted:
                raise ProcessImageMismatch(f"{text}: its 0x{assign:04X} assigns "
                                           f"{_describe_assignment(held)}, configured {_describe_assignment(wanted)}")
        return text
    return None


#: CiA 301 / ETG.1000.6 PDO assignment objects of SyncManager 2 (outputs) and 3 (inputs).
SM2_PDO_ASSIGN = 0x1C12
SM3_PDO_ASSIGN = 0x1C13


def read_pdo_assignment(slave, slave_cfg, assign):
    """[(PDO index, [mapping value 0xIIIISSLL of each entry])] of the PDOs SyncManager object
    ``assign`` (0x1C12 / 0x1C13) assigns, read by SDO (each read repeated when its frame is lost)."""
    out = []
    for k in range(1, _sdo_read_int(slave, slave_cfg, assign, 0, 1) + 1):
        pdo = _sdo_read_int(slave, slave_cfg, assign, k, 2)
        count = _sdo_read_int(slave, slave_cfg, pdo, 0, 1)
        out.append((pdo, [_sdo_read_int(slave, slave_cfg, pdo, j, 4) for j in range(1, count + 1)]))
    return out


def _describe_assignment(assignment):
    return ", ".join(f"0x{pdo:04X} [" + " ".join(f"0x{v >> 16:04X}:{(v >> 8) & 0xFF:02X}/{v & 0xFF}" for v in values)
                     + "]" for pdo, values in assignment) or "no PDO"


def _sdo_read_int(slave, slave_cfg, index, subindex, size):
    """Unsigned little-endian SDO upload of ``size`` bytes (repeated when its frame is lost)."""
    data = repeated_when_lost(lambda: slave.sdo_read(index, subindex, size), slave_cfg,
                              f"reading 0x{index:04X}:{subindex:02X} of the PDO mapping")
    return int.from_bytes(data[:size], "little")


def repeated_when_lost(call, slave_cfg, what, lost=None):
    """``call()`` repeated while its frame is lost (pysoem ``WkcError``, or the kinds ``lost``), at
    most :data:`MAILBOX_ATTEMPTS` times: only for calls that may be repeated (an SDO download or
    upload, a register write and read). Returns what ``call`` returns.

    Raises BringUpError naming the slave and ``what`` when every attempt was lost, or the slave
    refused (an SDO abort, a mailbox error).
    """
    lost = (pysoem.WkcError,) if lost is None else lost
    for attempt in range(1, MAILBOX_ATTEMPTS + 1):
        try:
            return call()
        except lost as exc:
            if attempt == MAILBOX_ATTEMPTS:
                raise BringUpError(f"{slave_cfg.describe()}: {what} failed {MAILBOX_ATTEMPTS} times: "
                                   f"{describe_soem_error(exc)}") from None
        except (pysoem.SdoError, pysoem.MailboxError, pysoem.PacketError) as exc:
            raise BringUpError(f"{slave_cfg.describe()}: {what} failed: {describe_soem_error(exc)}") from None


def request_op(bus, cfg, health: BusHealth) -> None:
    """Request OP of every slave and wait for it (the cycle thread is running: non-blocking wait)."""
    bus.state = pysoem.OP_STATE
    bus.write_state()
    wait_state(bus, cfg, health, AL_OP, cfg.state_timeout, blocking=False)


def close_bus(bus) -> None:
    """Every slave to INIT, close the NIC."""
    if bus.slaves:
        bus.state = pysoem.INIT_STATE
        bus.write_state()
    bus.close()


def check_identities(cfg, found) -> None:
    """Raise :class:`SlaveMismatch` unless the slaves ``found`` are the configured ones, in order."""
    expected = cfg.slaves
    for k in range(max(len(found), len(expected))):
        if k >= len(found):
            raise SlaveMismatch(f"{expected[k].describe()} is missing: only {len(found)} slaves found on "
                                f"'{cfg.interface}'")
        s = found[k]
        actual = f"vendor 0x{s.man:08X}, product 0x{s.id:08X}, name '{s.name}'"
        if k >= len(expected):
            raise SlaveMismatch(f"slave {k + 1} ({actual}) is not in the configuration, which expects "
                                f"{len(expected)} slaves")
        e = expected[k]
        if s.man != e.vendor_id or s.id != e.product_code:
            raise SlaveMismatch(f"{e.describe()} expected at bus position {k + 1}, found {actual}")


def preop_hook(cfg, slave_cfg):
    """The PRE-OP -> SAFE-OP hook of one slave: start-up SDOs, SM watchdog, SYNC0."""
    sdos = cfg.startup_sdos(slave_cfg)

    def preop_to_safeop(slave):
        for item in sdos:  # a download may be repeated when its frame was lost
            repeated_when_lost(lambda: slave.sdo_write(item.index, item.subindex, item.data), slave_cfg,
                               f"start-up SDO {item}")
        _set_process_data_watchdog(slave, slave_cfg, cfg.sm_watchdog)
        if cfg.dc_enabled:
            slave.dc_sync(True, cfg.cycle_period_ns, int(round(cfg.sync0_shift * 1e9)))

    return preop_to_safeop


def _set_process_data_watchdog(slave, slave_cfg, seconds):
    """Write the SyncManager (process-data) watchdog of one slave: ESC 0x0420 in units of the
    0x0400 divider (100 us at its reset value), ETG.1000.4 section 6.3; read back to check.

    Raises BringUpError naming the slave when the slave does not take the value.
    """
    wanted_ms = seconds * 1e3

    def write_and_read():
        slave.set_watchdog("processdata", wanted_ms)
        return slave.get_watchdog("processdata")

    # pysoem raises its own errors (WkcError, PacketError, ...) for a lost register datagram
    got_ms = repeated_when_lost(write_and_read, slave_cfg,
                                f"writing the process-data watchdog (0x0420) sm_watchdog = {seconds} s", lost=(Exception,))
    if abs(got_ms - wanted_ms) > 0.2:
        raise BringUpError(f"{slave_cfg.describe()}: process-data watchdog (0x0420) reads {got_ms:.1f} ms after "
                           f"writing sm_watchdog = {wanted_ms:.1f} ms")


def wait_state(bus, cfg, health: BusHealth, state, timeout, blocking) -> None:
    """Wait until every slave is in AL ``state``; BringUpError naming the first that is not."""
    deadline = time.monotonic() + timeout
    while True:
        if blocking:
            bus.state_check(state, STATE_CHECK_TIMEOUT_US)
        health.read_al_states(bus)
        states, codes = health.al()
        bad = [k for k, st in enumerate(states) if st != state]
        if not bad:
            return
        if time.monotonic() > deadline:
            k = bad[0]
            raise BringUpError(f"{cfg.slaves[k].describe()} did not reach {AL_STATE_NAMES[state]} within {timeout} s: "
                               f"AL state {al_state_text(states[k])}, AL status code "
                               f"0x{codes[k]:04X} ({al_status_text(codes[k])})")
        if not blocking:
            time.sleep(STATE_POLL_PERIOD)


def describe_soem_error(exc, cfg=None) -> str:
    """Text of a pysoem SdoError / MailboxError / PacketError / WkcError, naming the slave (from
    ``cfg``; without it the caller names the slave)."""
    if isinstance(exc, BringUpError):
        return str(exc)
    if pysoem is not None and isinstance(exc, pysoem.SdoError):
        detail = f"SDO 0x{exc.index:04X}:{exc.subindex:02X} aborted with 0x{exc.abort_code:08X} ({exc.desc})"
    elif pysoem is not None and isinstance(exc, pysoem.MailboxError):
        detail = f"mailbox error {exc.error_code} ({exc.desc})"
    elif pysoem is not None and isinstance(exc, pysoem.WkcError):
        return f"working counter {exc.wkc} (no answer)"
    else:
        detail = f"{type(exc).__name__} {getattr(exc, 'error_code', '') or exc}".rstrip()
    if cfg is None:
        return detail
    pos = getattr(exc, "slave_pos", 0)
    who = cfg.slaves[pos - 1].describe() if 1 <= pos <= len(cfg.slaves) else f"slave {pos}"
    return f"{who}: {detail}"


def _open_fds():
    """{(fd, 'socket:[inode]')} of the process's open sockets."""
    out = set()
    try:
        names = os.listdir("/proc/self/fd")
    except OSError:
        return out
    for name in names:
        try:
            link = os.readlink(f"/proc/self/fd/{name}")
        except OSError:
            continue  # the directory's own fd, closed by now
        if link.startswith("socket:"):
            out.add((int(name), link))
    return out


def packet_sockets(fds):
    """Socket objects on duplicates of the AF_PACKET socket(s) among ``fds`` (SOEM's raw socket), for
    :func:`drain_packet_sockets`; the caller closes them."""
    import socket

    out = []
    for fd, _link in fds:
        try:
            probe = socket.socket(fileno=os.dup(fd))
        except OSError:
            continue  # not a socket
        if probe.family == socket.AF_PACKET:
            out.append(probe)
        else:
            probe.close()
    return out


def drain_packet_sockets(sockets) -> int:
    """Read and drop every frame waiting in ``sockets`` (non-blocking); returns how many.

    SOEM matches a reply to its request by the frame index alone and reads its socket only until the
    pending index comes: when a burst of late replies (a host stall of the virtual drives, then 16 or more
    answers at once) sits in the socket, each cycle takes the reply of the request 16 indices before and
    leaves the rest, and the lag persists. Dropping the queue ends it: the next request's reply is fresh."""
    import socket

    dropped = 0
    for sock in sockets:
        while True:
            try:
                sock.recv(2048, socket.MSG_DONTWAIT)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break  # the socket went away (shutdown): nothing left to drain
            dropped += 1
    return dropped


def make_packet_sockets_nonblocking(fds) -> bool:
    """Set O_NONBLOCK on the AF_PACKET socket(s) among ``fds`` (the raw socket SOEM just opened).

    SOEM's Linux driver sets SO_RCVTIMEO = 1 us, which the kernel rounds up to one jiffy (4 ms at
    HZ=250): a frame that does not come back then blocks the cycle for a jiffy instead of the
    receive timeout. Non-blocking, ``ecx_waitinframe`` polls until its own microsecond timer
    expires (GIL released), so a lost frame costs exactly ``receive_timeout``.

    Returns True when a socket was switched.
    """
    import fcntl
    import socket

    switched = False
    for fd, _link in fds:
        try:
            probe = socket.socket(fileno=os.dup(fd))
        except OSError:
            continue  # not a socket
        try:
            if probe.family == socket.AF_PACKET:
                flags = fcntl.fcntl(fd, fcntl.F_GETFL)
                fcntl.fcntl(fd, fcntl.F_SETFL, flags | os.O_NONBLOCK)
                switched = True
        finally:
            probe.close()
    return switched
