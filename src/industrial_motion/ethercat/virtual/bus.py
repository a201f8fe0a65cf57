"""A chain of virtual EtherCAT slaves on a raw Ethernet interface (EtherType 0x88A4).

:class:`VirtualBus` opens an ``AF_PACKET`` socket on one end of a veth pair (see :mod:`.veth`),
receives every EtherCAT frame the master sends on the other end, passes it through the slaves
in line order (:mod:`.datagrams`: commands, addressing and working counters of ETG.1000.4) and
sends the processed frame back with the source MAC's locally administered bit (byte 0, bit 1)
set, as a real ESC does on the way through its processing unit. Frames it sent itself
(``PACKET_OUTGOING``) are ignored.

Reply path: receive, process in place, send; nothing allocated or logged per frame. Work that a
slave's firmware does between frames (CoE mailbox, drive control cycles, SM watchdog, commands
of the controlling process) runs after the response was sent, so it never adds to the round
trip. The receive->send time of the last 65,536 frames is kept for :meth:`VirtualBus.latency`.

Fault injection (thread-safe, executed inside the bus loop): lose (half of the losses before the
first slave, half on the way back after the slaves processed the frame) or corrupt a fraction of frames
(a corrupted frame fails the CRC check at the slave after the corruption point, which counts it in
its RX error counter 0x0300 and the master never gets it back), delay responses, unplug slave k
(slaves k.. stop answering, slave k-1 closes its port 1), raise a drive fault with an error code,
freeze an encoder.
"""
import array
import errno
import os
import random
import socket
import struct
import threading
import time
from dataclasses import dataclass
from queue import Empty, SimpleQueue

from .config import load_drive_descriptions
from .datagrams import ECAT_HEADER_SIZE, ETH_HEADER_SIZE, FrameProcessor
from .drive import VirtualDrive
from .esc import EscSlave
from .registers import AL_STATE_NAMES
from .sii import build_sii_image

ETH_P_ECAT = 0x88A4
PACKET_OUTGOING = 4  # linux/if_packet.h
SOL_PACKET = 263  # linux/socket.h
PACKET_QDISC_BYPASS = 20  # linux/if_packet.h socket option: send straight to the driver
PACKET_IGNORE_OUTGOING = 23  # linux/if_packet.h (Linux 4.20): our own replies are not looped back
RECV_TIMEOUT = 0.002  # s, idle wake-up of the bus loop without frames (watchdogs, free-run cycles)
SO_TIMESTAMPNS = 35  # asm-generic/socket.h: kernel receive time of each frame (struct timespec, CLOCK_REALTIME)
#: s. A frame that waited longer than this between reaching the slave end of the link and its reply
#: leaving is dropped unanswered. On a wire a frame passes the slaves in microseconds; here it can
#: wait in the socket while the host has the emulator off the CPU. No SOEM wait uses an answer that
#: late (it resends a datagram every 2 ms under the same index until its timeout, at most
#: EC_TIMEOUTSAFE = 20 ms, and takes the first answer), and a later one is worse than none: SOEM
#: hands out its 16 frame indices in turn, so a reply late enough carries the index of a newer
#: request. Dropped frames are lost frames to the master: counted, and a fault only past its
#: bus_timeout. (The master also refuses late process-data replies by their DC time: reply_age.)
STALE_FRAME_AGE = 0.020
LATENCY_RING = 1 << 16  # receive->send times kept (frames)

RX_ERROR_INVALID_FRAME_PORT0 = 0x0300  # ESC RX error counter: invalid frame (CRC) on port 0
RX_ERROR_FORWARDED_PORT0 = 0x0308  # forwarded RX error counter port 0


class FaultKind:
    """Names accepted by :meth:`VirtualBus.inject` (and the InjectFault ROS service)."""

    DROP_FRAMES = "drop_frames"  # value: fraction 0..1
    CORRUPT_FRAMES = "corrupt_frames"  # value: fraction 0..1
    DELAY_FRAMES = "delay_frames"  # value: delay, s
    SILENCE = "silence"  # value: s from now during which no frame reaches the slaves (a link outage)
    UNPLUG = "unplug"  # slave: position 1..N
    REPLUG = "replug"
    DRIVE_FAULT = "drive_fault"  # slave, error_code
    FREEZE_ENCODER = "freeze_encoder"  # slave, value: 1 freeze / 0 release
    #: slave, error_code: object index, value: subindex. The slave's next SDO upload of that object is
    #: executed but its reply never comes (a reply lost on its way back, once).
    LOSE_UPLOAD_REPLY = "lose_upload_reply"
    CLEAR = "clear"  # all network faults off, encoders released

    ALL = (DROP_FRAMES, CORRUPT_FRAMES, DELAY_FRAMES, SILENCE, UNPLUG, REPLUG, DRIVE_FAULT, FREEZE_ENCODER,
           LOSE_UPLOAD_REPLY, CLEAR)


@dataclass(frozen=True)
class BusStats:
    """Counters of one bus since start."""

    frames_received: int
    frames_answered: int
    frames_dropped: int
    frames_corrupted: int
    processing_time_max: float  # s, receive -> send of one frame
    processing_time_mean: float  # s
    cpu_time: float  # s of CPU used by the bus loop thread
    wall_time: float  # s since start
    frames_stale: int = 0  # dropped unanswered: older than STALE_FRAME_AGE (host stall)


@dataclass(frozen=True)
class SlaveSnapshot:
    """State of one virtual slave, for tests and diagnostics."""

    position: int  # 1..N
    station_address: int
    al_state: int
    al_state_name: str
    al_error: bool
    al_status_code: int
    cia402_state: str
    statusword: int
    error_code: int
    position_actual: int  # counts
    velocity_actual: float  # counts/s
    target_position: int  # counts
    encoder_frozen: bool
    unplugged: bool
    control_cycles: int
    sync0_active: bool
    fault_detail: str = ""  # the drive's own account of its last fault (e.g. the target step of 0x8612)


class VirtualBus:
    """N virtual CiA 402 drives answering EtherCAT frames on ``ifname``.

    Parameters
    ----------
    drives : list of DriveDescription
        In line order: the first is slave 1 (closest to the master).
    ifname : str
        Network interface the bus listens on (the "slave" end of a veth pair).
    seed : int
        Seed of the fault-injection random generator and of the slaves' clock offsets.
    realtime_priority : int, optional
        SCHED_FIFO priority (1..99) of the bus thread, as real-time masters run their cycle
        thread; None keeps the normal scheduler.
    """

    def __init__(self, drives, ifname, seed=0, realtime_priority=None):
        if not drives:
            raise ValueError("VirtualBus needs at least one drive, got drives=[]")
        self.ifname = ifname
        self.realtime_priority = realtime_priority
        self.rng = random.Random(seed)
        self.drives = [VirtualDrive(d) for d in drives]
        self.slaves = []
        for drive in self.drives:
            esc = EscSlave(build_sii_image(drive.sii), drive, clock_offset_ns=self.rng.randrange(1_000_000_000))
            drive.attach(esc)
            self.slaves.append(esc)
        self.unplugged_from = len(self.slaves)  # index of the first slave that does not answer
        self._update_topology()
        self.drop_fraction = 0.0
        self.corrupt_fraction = 0.0
        self.delay = 0.0
        self.silence_until_ns = 0  # monotonic ns: frames before it are dropped unprocessed (FaultKind.SILENCE)
        self._commands = SimpleQueue()
        self._thread = None
        self._stop = threading.Event()
        self._sock = None
        self._frames = self._answered = self._dropped = self._corrupted = self._stale = 0
        self._proc_max = 0
        self._proc_sum = 0
        self._latency = array.array("q", bytes(8 * LATENCY_RING))  # receive->send, ns, ring
        self._outgoing_filtered = False
        self._t0 = 0.0
        self._cpu0 = 0.0
        self._error = None

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_config(cls, path, ifname, seed=0, realtime_priority=None):
        """Build the bus from ``config/virtual_drives.yaml`` (see :func:`load_drive_descriptions`)."""
        return cls(load_drive_descriptions(path), ifname, seed=seed, realtime_priority=realtime_priority)

    # ------------------------------------------------------------------ life cycle
    def start(self, netns=None):
        """Open the raw socket on ``ifname`` (in network namespace ``netns``) and start the bus thread.

        With ``netns`` the socket is opened by a short-lived thread that entered the namespace
        (``setns`` acts per thread); the socket stays bound there while the rest of the process,
        e.g. a ROS node, keeps the host network.
        """
        if netns:
            box = {}

            def opener():
                try:
                    from .veth import enter_netns
                    enter_netns(netns)
                    box["sock"] = self._open_socket()
                except Exception as exc:  # re-raised in the calling thread below
                    box["error"] = exc

            t = threading.Thread(target=opener)
            t.start()
            t.join()
            if "error" in box:
                raise box["error"]
            sock = box["sock"]
        else:
            sock = self._open_socket()
        self._sock = sock
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"virtual-bus-{self.ifname}", daemon=True)
        self._thread.start()
        return self

    def _open_socket(self):
        sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ECAT))
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
        try:
            sock.setsockopt(SOL_PACKET, PACKET_QDISC_BYPASS, 1)
        except OSError:
            pass  # older kernels: frames go through the qdisc
        try:
            sock.setsockopt(SOL_PACKET, PACKET_IGNORE_OUTGOING, 1)
            self._outgoing_filtered = True
        except OSError:
            self._outgoing_filtered = False  # older kernels: filtered by the packet type below
        sock.bind((self.ifname, ETH_P_ECAT))
        # a blocking socket with a kernel receive timeout: one system call per frame (a Python
        # socket timeout adds a poll() before every receive)
        sec = int(RECV_TIMEOUT)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVTIMEO,
                        struct.pack("ll", sec, int((RECV_TIMEOUT - sec) * 1e6)))
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        return sock

    def stop(self):
        """Stop the bus thread and close the socket."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join(timeout=5.0)
            self._thread = None
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    @property
    def running(self):
        return self._thread is not None and self._thread.is_alive()

    # ------------------------------------------------------------------ control interface
    def call(self, fn, timeout=2.0):
        """Run ``fn()`` inside the bus loop (between frames) and return its result."""
        if not self.running:
            return fn()
        done = threading.Event()
        box = {}

        def wrapped():
            try:
                box["value"] = fn()
            except Exception as exc:  # handed back to the caller's thread, re-raised there
                box["error"] = exc
            done.set()

        self._commands.put(wrapped)
        if not done.wait(timeout):
            raise TimeoutError(f"virtual bus on {self.ifname} did not run a command within {timeout} s")
        if "error" in box:
            raise box["error"]
        return box.get("value")

    def inject(self, kind, slave=0, value=0.0, error_code=0):
        """Inject a fault (see :class:`FaultKind`); ``slave`` is the position 1..N."""
        if kind not in FaultKind.ALL:
            raise ValueError(f"fault kind {kind!r} unknown, expected one of {FaultKind.ALL}")
        if kind in (FaultKind.UNPLUG, FaultKind.DRIVE_FAULT, FaultKind.FREEZE_ENCODER, FaultKind.LOSE_UPLOAD_REPLY) \
                and not 1 <= slave <= len(self.slaves):
            raise ValueError(f"slave position {slave} out of range 1..{len(self.slaves)} for fault {kind!r}")
        if kind in (FaultKind.DROP_FRAMES, FaultKind.CORRUPT_FRAMES) and not 0.0 <= value <= 1.0:
            raise ValueError(f"fraction {value} for {kind!r} outside 0..1")
        if kind in (FaultKind.DELAY_FRAMES, FaultKind.SILENCE) and not 0.0 <= value <= 1.0:
            raise ValueError(f"duration {value} s for {kind!r} outside 0..1 s")
        if kind == FaultKind.LOSE_UPLOAD_REPLY and not (0 <= value <= 255 and float(value).is_integer()):
            raise ValueError(f"subindex {value} for {kind!r} is not an integer 0..255")
        return self.call(lambda: self._inject(kind, slave, value, error_code))

    def _inject(self, kind, slave, value, error_code):
        if kind == FaultKind.DROP_FRAMES:
            self.drop_fraction = float(value)
        elif kind == FaultKind.CORRUPT_FRAMES:
            self.corrupt_fraction = float(value)
        elif kind == FaultKind.DELAY_FRAMES:
            self.delay = float(value)
        elif kind == FaultKind.SILENCE:
            self.silence_until_ns = time.monotonic_ns() + int(value * 1e9)
        elif kind == FaultKind.UNPLUG:
            self.unplugged_from = slave - 1
            self._update_topology()
        elif kind == FaultKind.REPLUG:
            self.unplugged_from = len(self.slaves)
            self._update_topology()
        elif kind == FaultKind.DRIVE_FAULT:
            self.drives[slave - 1].raise_fault(int(error_code))
        elif kind == FaultKind.FREEZE_ENCODER:
            self.drives[slave - 1].encoder_frozen = bool(value)
        elif kind == FaultKind.LOSE_UPLOAD_REPLY:
            self.drives[slave - 1].sdo.lost_upload_replies.add((int(error_code), int(value)))
        elif kind == FaultKind.CLEAR:
            self.drop_fraction = self.corrupt_fraction = self.delay = 0.0
            self.unplugged_from = len(self.slaves)
            self._update_topology()
            for d in self.drives:
                d.encoder_frozen = False
        return True

    def snapshot(self):
        """List of :class:`SlaveSnapshot`, one per slave in line order."""
        return self.call(self._snapshot)

    def _snapshot(self):
        out = []
        for i, (esc, d) in enumerate(zip(self.slaves, self.drives)):
            out.append(SlaveSnapshot(
                position=i + 1, station_address=esc.station, al_state=esc.al_state,
                al_state_name=AL_STATE_NAMES.get(esc.al_state, "?"), al_error=esc.al_error,
                al_status_code=esc.al_code, cia402_state=d.state, statusword=d.statusword(),
                error_code=d.error_code, position_actual=d.measured, velocity_actual=d.v,
                target_position=d.target, encoder_frozen=d.encoder_frozen,
                unplugged=i >= self.unplugged_from, control_cycles=d.cycles, sync0_active=esc.sync0_active,
                fault_detail=d.fault_detail if d.error_code else ""))
        return out

    def register(self, slave, address, length):
        """Bytes ``length`` of slave ``slave``'s (1..N) ESC memory at ``address`` (diagnostics)."""
        esc = self.slaves[slave - 1]
        return self.call(lambda: bytes(esc.mem[address:address + length]))

    def stats(self):
        """:class:`BusStats` since start."""
        return self.call(self._stats)

    def latency(self):
        """(p50, p99, p99.9, max) receive->send time in s over the last frames (up to 65,536)."""
        return self.call(self._latency_percentiles)

    def _latency_percentiles(self):
        n = min(self._answered, LATENCY_RING)
        if not n:
            return (0.0, 0.0, 0.0, 0.0)
        ordered = sorted(self._latency[:n])
        pick = [ordered[min(n - 1, int(q * n))] for q in (0.5, 0.99, 0.999)]
        return tuple(v * 1e-9 for v in pick + [ordered[-1]])

    def _stats(self):
        n = max(self._answered, 1)
        return BusStats(self._frames, self._answered, self._dropped, self._corrupted,
                        self._proc_max * 1e-9, self._proc_sum * 1e-9 / n,
                        time.thread_time() - self._cpu0, time.monotonic() - self._t0, self._stale)

    # ------------------------------------------------------------------ bus loop
    def _update_topology(self):
        active = self.unplugged_from
        for i, esc in enumerate(self.slaves):
            esc.position = i
            esc.downstream = max(0, active - i - 1)
            esc.set_link(i + 1 < active)
        self.chain = tuple(self.slaves[:active])

    def _run(self):
        """The bus loop until :meth:`stop`: receive a frame, answer it, then the firmware work
        between frames (mailboxes, drive cycles, watchdogs) and the commands of :meth:`call`."""
        if self.realtime_priority:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(self.realtime_priority)))
        buf = bytearray(2048)
        receive = self._receiver(buf)
        answer = self._answerer(buf)
        monotonic_ns = time.monotonic_ns
        min_frame = ETH_HEADER_SIZE + ECAT_HEADER_SIZE
        self._t0 = time.monotonic()
        self._cpu0 = time.thread_time()
        while not self._stop.is_set():
            n, arrived = receive()
            if n is None:
                break
            if n < 0:
                continue  # our own reply looped back
            now = monotonic_ns()
            if n >= min_frame:
                answer(n, arrived, now)
            # firmware work after the reply went out
            self._service(monotonic_ns())
            self._run_commands()

    def _receiver(self, buf):
        """``receive() -> (n, arrived)``: the next frame into ``buf``, ``arrived`` its kernel receive
        time (CLOCK_REALTIME ns, SO_TIMESTAMPNS; 0 if none). n = 0 after RECV_TIMEOUT without a frame
        or on a link flap, -1 for a frame we sent ourselves (kernels without PACKET_IGNORE_OUTGOING),
        None when the bus was stopped while the socket failed."""
        recvmsg = self._sock.recvmsg_into
        buffers = [buf]
        anc_size = socket.CMSG_SPACE(16)
        timespec = struct.Struct("<qq")
        filtered = self._outgoing_filtered

        def receive():
            try:
                n, ancdata, _, addr = recvmsg(buffers, anc_size)
                if not filtered and addr[2] == PACKET_OUTGOING:
                    return -1, 0
                if ancdata:
                    sec, nsec = timespec.unpack_from(ancdata[0][2])
                    return n, sec * 1_000_000_000 + nsec
                return n, 0
            except BlockingIOError:
                return 0, 0  # receive timeout: no frame for RECV_TIMEOUT
            except OSError as exc:
                if self._stop.is_set():
                    return None, 0
                if exc.errno not in (errno.ENETDOWN, errno.ENXIO, errno.EAGAIN):
                    self._error = exc
                    raise
                time.sleep(RECV_TIMEOUT)  # link flap (the master end went down/up): a real slave just waits
                return 0, 0
        return receive

    def _answerer(self, buf):
        """``answer(n, arrived, now)``: the fate of the frame in ``buf[:n]`` received at ``now``
        (monotonic ns): dropped as stale, silenced, lost or corrupted by an injected fault, or
        processed through the chain and sent back; counts it and its receive->send time."""
        view = memoryview(buf)
        process = FrameProcessor().process
        send = self._sock.send
        monotonic_ns = time.monotonic_ns
        realtime_ns = time.time_ns
        stale_ns = int(STALE_FRAME_AGE * 1e9)
        latency = self._latency
        ring_mask = LATENCY_RING - 1

        def answer(n, arrived, now):
            self._frames += 1
            if arrived and realtime_ns() - arrived > stale_ns:
                self._stale += 1  # waited in the socket while the host had us off the CPU
            elif now < self.silence_until_ns:
                self._dropped += 1  # the link is out: the frame never reaches the slaves
            elif self.drop_fraction and self.rng.random() < self.drop_fraction:
                self._dropped += 1
                if self.rng.random() < 0.5:  # lost on the way back: the slaves did process it
                    process(self.chain, buf, view, n, now)
            elif self.corrupt_fraction and self.rng.random() < self.corrupt_fraction:
                self._corrupt(now)
            elif process(self.chain, buf, view, n, now):
                if self.delay:
                    time.sleep(self.delay)
                if arrived and not self.delay and realtime_ns() - arrived > stale_ns:
                    self._stale += 1  # preempted while processing: lost on the way back
                else:
                    send(view[:n])
                    dt = monotonic_ns() - now
                    latency[self._answered & ring_mask] = dt
                    self._answered += 1
                    self._proc_sum += dt
                    if dt > self._proc_max:
                        self._proc_max = dt
        return answer

    def _run_commands(self):
        """Run the functions queued by :meth:`call`, in order, inside the bus loop."""
        commands = self._commands
        while not commands.empty():
            try:
                cmd = commands.get_nowait()
            except Empty:
                break
            cmd()

    def _service(self, now):
        for esc, drive in zip(self.slaves, self.drives):
            if esc.mbx_pending:
                for request in esc.take_mailbox_requests():
                    response = drive.mailbox_received(esc, request)
                    if response is not None:
                        esc.post_mailbox(response)
                    for more in drive.sdo.pending_responses:  # fragments of an SDO information answer
                        esc.post_mailbox(more)
                    drive.sdo.pending_responses.clear()
            esc.refill_mailbox()
            drive.service(esc, now)  # SYNC0 cycles due so far run with the previous outputs
            esc.service(now)  # then the outputs of this frame are handed to the drive

    def _corrupt(self, now):
        """A bit error on the wire before slave j: j counts a CRC error, the rest a forwarded one."""
        self._corrupted += 1
        chain = self.chain
        if not chain:
            return
        j = self.rng.randrange(len(chain))
        for k, esc in enumerate(chain[j:]):
            reg = RX_ERROR_INVALID_FRAME_PORT0 if k == 0 else RX_ERROR_FORWARDED_PORT0
            if esc.mem[reg] < 0xFF:
                esc.mem[reg] += 1


__all__ = ["VirtualBus", "FaultKind", "BusStats", "SlaveSnapshot", "ETH_P_ECAT"]
