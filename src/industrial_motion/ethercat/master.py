"""EtherCAT master on pysoem (SOEM): bring-up, the cyclic synchronous position cycle thread, the
fault supervisor, and the :class:`~industrial_motion.hardware.interface.HardwareInterface` of the
bridge.

Bring-up (SOEM ``simple_test.c`` order, with the ETG.1020 hooks):

1. ``open`` the NIC (raw socket: needs CAP_NET_RAW), ``config_init`` (slaves to PRE-OP);
2. compare every found slave with the configuration (count, vendor id, product code, order) and
   refuse a mismatch with :class:`SlaveMismatch` naming the slave;
3. ``config_dc`` (propagation delays, system-time offsets) when distributed clocks are enabled;
4. ``config_map``; in each slave's PRE-OP -> SAFE-OP hook (pysoem ``setup_func``): PDO remap
   (0x1C12/0x1C13, 0x1600/0x1A00), start-up SDOs (0x6060 = 8, 0x60C2, 0x6065, user SDOs) and SYNC0
   (``dc_sync``, cycle = bus period, configured shift); SOEM then requests SAFE-OP;
5. the cycle thread starts in SAFE-OP (inputs valid, outputs: controlword 0, target = actual), and
   only then OP is requested, so every slave sees valid outputs before its SM watchdog runs;
6. CiA 402 enable of every drive from whatever state it is in (fault reset on a rising edge of
   controlword bit 7), with target position = actual position until OPERATION_ENABLED: no drive
   ever jumps at start.

The cycle (a dedicated thread, absolute deadlines with ``clock_nanosleep(TIMER_ABSTIME)``,
SCHED_FIFO when permitted): send the outputs prepared in the previous cycle at the deadline,
receive (GIL released), check the working counter, decode statuswords and positions, play the
next setpoint of the :class:`SetpointBuffer`, check it (joint limits, one-period step against the
velocity limit), convert and stage the outputs for the next deadline. It never raises: faults are
:class:`BusFault` records put on a queue; the supervisor thread diagnoses them (AL state and AL
status code per slave, 0x603F) and runs the recovery (SOEM ``ecatcheck``) when :meth:`reset` asks.
"""
import collections
import ctypes
import ctypes.util
import enum
import gc
import logging
import math
import os
import queue
import struct
import sys
import threading
import time
from dataclasses import dataclass, replace
from typing import Optional, Tuple

import numpy as np

from industrial_motion.errors import InvalidInput, MotionError, MoveItErrorCode
from industrial_motion.ethercat import cia402
from industrial_motion.ethercat.cia402 import DriveState
from industrial_motion.ethercat.config import EthercatConfig, PositionUnwrapper, wrap_int32
from industrial_motion.ethercat.reply_age import ReplyAgeFilter
from industrial_motion.hardware.buffer import SetpointBuffer
from industrial_motion.hardware.interface import (CyclePeriodsData, HardwareInterface, HardwareStatusData,
                                                  JointStateData, ResetResult, Setpoint, GapCounter,
                                                  periods_from_ring)
from industrial_motion.model.limits import LIMIT_TOLERANCE, JointLimits  # rad, float round-off of the interpolator

try:  # pysoem is a hard requirement of the master, but importing this module must not need it
    import pysoem
except ImportError:  # pragma: no cover - reported when the master is started
    pysoem = None

# ---------------------------------------------------------------- named constants
#: s. Python's GIL switch interval while the master runs: bounds how long another thread of
#: the process can keep the cycle thread waiting for the GIL (default 5 ms is far too long).
GIL_SWITCH_INTERVAL = 100e-6
#: Fraction of a period a cycle may start late before it counts as a deadline miss.
DEADLINE_MISS_LATENESS = 0.5
#: Number of cycle start times kept for the period statistics (ring buffer).
TIMING_WINDOW = 1 << 17
#: Cycles the period statistics of :meth:`EthercatMaster.status` cover, and how often (s) they
#: are recomputed (status() runs at 100 Hz in the node; the statistics need not).
STATUS_TIMING_WINDOW = 2000
STATUS_TIMING_REFRESH = 0.5
#: s. Supervisor poll period (SOEM ecatcheck uses 10 ms).
SUPERVISOR_PERIOD = 0.01
#: The supervisor thread runs SCHED_FIFO this much below the cycle thread's realtime_priority.
SUPERVISOR_PRIORITY_BELOW_CYCLE = 30
#: us. Timeout of the supervisor's slave reconfiguration / recovery (SOEM EC_TIMEOUTMON).
RECOVERY_TIMEOUT_US = 500
#: s. Time a reset may take to bring every slave back to OP.
RECOVERY_TIMEOUT = 3.0
#: Attempts of a start-up SDO download whose frame was lost (working counter 0 / no frame).
MAILBOX_ATTEMPTS = 3
#: DC: gains of SOEM red_test's ``ec_sync`` PI loop that aligns the master cycle with the
#: reference clock (proportional divisor, integral divisor), and the largest correction per
#: cycle as a fraction of the period.
DC_SYNC_P_DIVISOR = 100
DC_SYNC_I_DIVISOR = 20
DC_SYNC_MAX_CORRECTION = 0.05
#: Cycles the master keeps target = actual after every drive reports OPERATION_ENABLED.
SETTLE_CYCLES_AFTER_ENABLE = 2
#: Faults kept by :attr:`EthercatMaster.faults` (every one the cycle raised, not only the latched one).
FAULT_HISTORY = 100
#: CiA 402 states without power on the motor: what :meth:`EthercatMaster.stop` waits for.
DE_ENERGISED_STATES = (DriveState.SWITCH_ON_DISABLED, DriveState.NOT_READY_TO_SWITCH_ON, DriveState.FAULT)
#: AL states (ETG.1000.6 AL control/status register 0x0130).
AL_INIT, AL_PREOP, AL_BOOT, AL_SAFEOP, AL_OP, AL_ERROR_FLAG = 0x01, 0x02, 0x03, 0x04, 0x08, 0x10
AL_STATE_NAMES = {0: "NONE", 1: "INIT", 2: "PRE-OP", 3: "BOOT", 4: "SAFE-OP", 8: "OP"}
#: SOEM's EC_NOFRAME: receive_processdata's working counter when no frame came back.
EC_NOFRAME = -1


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

_LOG = logging.getLogger(__name__)


class FaultCause(enum.Enum):
    WORKING_COUNTER = "working counter"
    NO_FRAME = "no frame"
    SLAVE_STATE = "slave left OP"
    DRIVE_FAULT = "drive fault"
    DRIVE_DISABLED = "drive left OPERATION_ENABLED"
    ENCODER_FROZEN = "encoder frozen"
    JOINT_LIMIT = "setpoint beyond joint limit"
    STEP_LIMIT = "setpoint step beyond velocity limit"
    PROCESS_DATA_TIMEOUT = "process data timeout"
    INTERNAL = "internal error of the cycle"


@dataclass(frozen=True)
class BusFault:
    """One structured fault of the cyclic path (SOEM ``ec_errort`` style).

    Attributes
    ----------
    cycle : int
        Bus cycle at which it was detected.
    cause : FaultCause
    slave : int
        0-based slave position, -1 when not known (yet).
    slave_name, joint : str
    al_state : int
        AL status (0x0130) of the slave, 0 when not read.
    al_status_code : int
        AL status code (0x0134).
    error_code : int
        CiA 402 0x603F of the drive.
    detail : str
        Values and limits involved.
    """

    cycle: int
    cause: FaultCause
    slave: int = -1
    slave_name: str = ""
    joint: str = ""
    al_state: int = 0
    al_status_code: int = 0
    error_code: int = 0
    detail: str = ""

    def message(self) -> str:
        where = (f"slave {self.slave + 1} '{self.slave_name}' (joint {self.joint})" if self.slave >= 0
                 else "bus")
        parts = [f"{where}: {self.cause.value}"]
        if self.detail:
            parts.append(self.detail)
        if self.al_state or self.al_status_code:
            al = AL_STATE_NAMES.get(self.al_state & 0x0F, f"0x{self.al_state:02X}")
            if self.al_state & AL_ERROR_FLAG:
                al += "+ERROR"
            text = _al_status_text(self.al_status_code)
            parts.append(f"AL state {al}, AL status code 0x{self.al_status_code:04X} ({text})")
        if self.error_code:
            parts.append(f"0x603F = 0x{self.error_code:04X} ({cia402.error_code_text(self.error_code)})")
        return "; ".join(parts) + f" [cycle {self.cycle}]"


def _al_status_text(code):
    if pysoem is not None:
        return pysoem.al_status_code_to_string(code)
    return "unknown"


@dataclass(frozen=True)
class CycleTimingSummary:
    """Measured cycle start-to-start periods (s) over the last window, and counters."""

    cycles: int
    mean: float
    p50: float
    p99: float
    p999: float
    max: float
    jitter_max: float        # max |period - nominal| over the same window as the periods
    deadline_misses: int
    lost_frames: int


class _Mode(enum.Enum):
    SAFEOP = 1      # slaves not yet OP: outputs disabled, target = actual
    ENABLING = 2    # CiA 402 enable sequence, target = actual
    RUNNING = 3     # playing the setpoint buffer
    FAULTED = 4     # fault latched: stop ramp then hold, no buffer
    DISABLING = 5   # shutting down


class _AbsoluteSleeper:
    """``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)`` through ctypes (releases the GIL);
    falls back to ``time.sleep`` of the remaining time."""

    CLOCK_MONOTONIC = 1
    TIMER_ABSTIME = 1

    class _Timespec(ctypes.Structure):
        _fields_ = [("tv_sec", ctypes.c_long), ("tv_nsec", ctypes.c_long)]

    def __init__(self):
        self._fn = None
        name = ctypes.util.find_library("c")
        if name and sys.platform.startswith("linux"):
            libc = ctypes.CDLL(name, use_errno=True)
            self._fn = libc.clock_nanosleep
            self._fn.argtypes = [ctypes.c_int, ctypes.c_int, ctypes.POINTER(self._Timespec), ctypes.c_void_p]
            self._fn.restype = ctypes.c_int
        self._ts = self._Timespec()

    def sleep_until(self, deadline_ns):
        if self._fn is not None:
            self._ts.tv_sec, self._ts.tv_nsec = divmod(deadline_ns, 1_000_000_000)
            while self._fn(self.CLOCK_MONOTONIC, self.TIMER_ABSTIME, ctypes.byref(self._ts), None) == 4:  # EINTR
                pass
        else:
            remaining = deadline_ns - time.monotonic_ns()
            if remaining > 0:
                time.sleep(remaining * 1e-9)


class _CycleTiming:
    """Ring buffer of cycle start times written by the cycle thread, summarised on demand."""

    def __init__(self, period_ns, window=TIMING_WINDOW):
        self.period_ns = period_ns
        self.starts = np.zeros(window, dtype=np.int64)
        self.round_trips = np.zeros(window, dtype=np.int64)   # ns, send -> frame back (or timeout)
        self.work = np.zeros(window, dtype=np.int64)          # ns, frame back -> outputs staged
        self.count = 0

    def record(self, now_ns):
        self.starts[self.count % len(self.starts)] = now_ns
        self.count += 1

    def record_work(self, round_trip_ns, work_ns):
        k = (self.count - 1) % len(self.starts)
        self.round_trips[k] = round_trip_ns
        self.work[k] = work_ns

    def window(self, array, last=None) -> np.ndarray:
        """(m,) s, the last ``last`` (default: all kept) values of ``round_trips`` or ``work``."""
        count, size = self.count, len(self.starts)
        m = min(count, size) if last is None else min(count, size, int(last))
        return array[np.arange(count - m, count) % size] * 1e-9

    def periods(self, last=None) -> np.ndarray:
        """(m,) s, the start-to-start periods of the window (or of its ``last`` cycles), oldest first."""
        count, window = self.count, len(self.starts)
        m = min(count, window) if last is None else min(count, window, int(last) + 1)
        if m < 2:
            return np.zeros(0)
        starts = self.starts[np.arange(count - m, count) % window]
        d = np.diff(starts)
        return d[d > 0] * 1e-9  # a slot overwritten while copying gives one negative diff: drop it

    def periods_since(self, cycle) -> CyclePeriodsData:
        """Periods (s) of the recorded cycles from index ``cycle`` on: ``start(k + 1) - start(k)``.

        Lock-free (:func:`~industrial_motion.hardware.interface.periods_from_ring`): the cycle
        thread is never blocked; periods whose start times it overwrote while they were copied are
        dropped, so ``first_cycle > cycle`` when ``cycle`` is older than the window. After
        :meth:`reset` the indices restart at 0.
        """
        first, d = periods_from_ring(self.starts, self.count, cycle, 2, lambda: self.count)
        return CyclePeriodsData(first, d * 1e-9)

    def reset(self):
        self.count = 0


class _DriveIo:
    """Struct layouts and field positions of one slave's process image."""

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


def _set_process_data_watchdog(slave, slave_cfg, seconds):
    """Write the SyncManager (process-data) watchdog of one slave: ESC 0x0420 in units of the
    0x0400 divider (100 us at its reset value), ETG.1000.4 section 6.3; read back to check.

    Raises BringUpError naming the slave when the slave does not take the value.
    """
    wanted_ms = seconds * 1e3
    try:
        slave.set_watchdog("processdata", wanted_ms)
        got_ms = slave.get_watchdog("processdata")
    except Exception as exc:  # pysoem raises its own WkcError / PacketError for a lost datagram
        raise BringUpError(f"{slave_cfg.describe()}: writing the process-data watchdog (0x0420) "
                           f"sm_watchdog = {seconds} s failed: {exc}") from None
    if abs(got_ms - wanted_ms) > 0.2:
        raise BringUpError(f"{slave_cfg.describe()}: process-data watchdog (0x0420) reads {got_ms:.1f} ms after "
                           f"writing sm_watchdog = {wanted_ms:.1f} ms")


class EthercatMaster(HardwareInterface):
    """CiA 402 CSP master over pysoem implementing the bridge's :class:`HardwareInterface`.

    Parameters
    ----------
    config : EthercatConfig
    limits : JointLimits
        In ``config.joint_names`` order.
    clock : callable -> float, s
        Time source of the stamps (``rospy.get_time`` in the node). Pacing uses CLOCK_MONOTONIC.
    """

    def __init__(self, config: EthercatConfig, limits: JointLimits, clock=time.time):
        self.config = config
        n = len(config.slaves)
        if tuple(limits.joint_names) != tuple(config.joint_names):
            raise InvalidInput(f"limits are for joints {list(limits.joint_names)}, the bus drives "
                               f"{list(config.joint_names)} (use JointLimits.reordered)")
        for name in ("lower", "upper"):
            value = getattr(limits, name)
            if not np.all(np.isfinite(value)):
                raise InvalidInput(f"limits.{name} = {value.tolist()} must be {n} finite values, rad")
        self.limits = limits
        self._n = n
        self._scaling = config.scaling()
        self._io = [_DriveIo(s) for s in config.slaves]
        self._input_plan = []  # per slave: (pysoem slave, unpack, field positions), set at bring-up
        self._buffer = SetpointBuffer(config.joint_names, config.cycle_period, limits.max_acceleration)
        self._clock = clock
        self._epoch = clock()
        period = config.cycle_period
        self._step_limit = limits.max_velocity * period * (1.0 + config.step_limit_margin)
        self._upper = np.asarray(limits.upper, dtype=float) + LIMIT_TOLERANCE
        self._lower = np.asarray(limits.lower, dtype=float) - LIMIT_TOLERANCE
        self._period_ns = config.cycle_period_ns
        self._receive_timeout_us = max(1, int(config.receive_timeout * 1e6))
        self._bus = None
        self._expected_wkc = 0
        self._timing = _CycleTiming(self._period_ns)
        self._gaps = GapCounter()
        self._last_valid = 0.0                  # s, monotonic time of the last valid process data
        self._watched = False                   # bus health watched (ENABLING / RUNNING, no fault)
        self._stall_request = 0.0               # s, injected stall the cycle thread sleeps once
        self._stamp = self._epoch               # s, clock at the last valid cycle
        self._sleeper = _AbsoluteSleeper()
        self._errors: "queue.SimpleQueue[BusFault]" = queue.SimpleQueue()
        self._lock = threading.Lock()          # guards the published snapshots below
        self._running = False
        self._cycle_thread = None
        self._supervisor_thread = None
        self._supervisor_wake = threading.Event()
        self._disabled = threading.Event()      # set by the cycle: every drive de-energised (stop)
        self._faults = collections.deque(maxlen=FAULT_HISTORY)  # every fault the cycle raised, oldest first
        self._reset_request = None             # (event, [result]) handed to the supervisor
        self._realtime = "not started"
        self._receive_polling = False
        self.cycle_thread_native_id = None      # Linux TID of the cycle thread (CPU accounting)
        self._status_timing = None
        self._status_timing_time = 0.0
        # cycle state (owned by the cycle thread)
        self._mode = _Mode.SAFEOP
        self._cycle = 0
        self._bad_streak = 0
        self.lost_frames = 0
        self.deadline_misses = 0
        self._fault_reset_allowed = True
        self._settle = 0
        self._unwrapper = PositionUnwrapper(n)
        self._raw_position = np.zeros(n, dtype=np.int64)
        self._counts = np.zeros(n, dtype=np.int64)
        self._position = np.zeros(n)
        self._velocity = np.zeros(n)
        self._statusword = [0] * n
        self._states = [DriveState.UNKNOWN] * n
        self._error_codes = [0] * n
        self._mode_display = [0] * n
        self._measured = False
        self._controlword = [0] * n
        self._command = np.zeros(n)             # rad, last commanded position
        self._command_velocity = np.zeros(n)    # rad/s
        self._target_counts = np.zeros(n, dtype=np.int64)
        self._frozen_cycles = np.zeros(n, dtype=np.int64)
        self._frozen_motion = np.zeros(n, dtype=np.int64)   # counts
        self._previous_target = np.zeros(n, dtype=np.int64)
        self._stop_ramp = None                  # (cycle0, p0, v0, duration) after a fault
        self._last_setpoint: Optional[Setpoint] = None
        self._dc_integral = 0
        self._dc_offset_ns = 0
        self._dc_last = 0
        self._reply_age = ReplyAgeFilter()     # late (index-aliased) replies are lost frames
        # published (under _lock)
        self._fault: Optional[BusFault] = None
        self._al_states = [0] * n
        self._al_status_codes = [0] * n
        self._state = JointStateData(self._epoch, 0, config.joint_names, np.zeros(n), np.zeros(n), np.zeros(n))

    # ================================================================ contract
    @property
    def joint_names(self) -> Tuple[str, ...]:
        return self.config.joint_names

    @property
    def period(self) -> float:
        return self.config.cycle_period

    @property
    def setpoint_buffer(self) -> SetpointBuffer:
        return self._buffer

    @property
    def realtime(self) -> str:
        """How the cycle thread is scheduled ('SCHED_FIFO <prio>' or why not) and receives."""
        return self._realtime + (", polling receive" if self._receive_polling else ", blocking receive")

    def inject_stall(self, seconds) -> None:
        """Let the cycle thread sleep ``seconds`` once before its next exchange: a host stall of
        the cyclic path, on purpose (tests and benches of the bus-timeout rule)."""
        if not (math.isfinite(seconds) and 0.0 < seconds <= 1.0):
            raise InvalidInput(f"inject_stall seconds = {seconds} must be in (0, 1] s")
        self._stall_request = float(seconds)

    def read(self) -> JointStateData:
        with self._lock:
            return self._state

    def write(self, setpoint: Setpoint) -> None:
        """Stage ``setpoint`` as the targets sent at the next deadline (cycle thread only)."""
        counts = self._scaling.to_counts(setpoint.position)
        self._command = np.asarray(setpoint.position, dtype=float)
        self._command_velocity = np.asarray(setpoint.velocity, dtype=float)
        self._target_counts = counts
        self._last_setpoint = setpoint

    def status(self) -> HardwareStatusData:
        with self._lock:
            fault = self._fault
            al_states, al_codes = tuple(self._al_states), tuple(self._al_status_codes)
            state = self._state
        cycle = state.cycle  # with its stamp: the last cycle with valid process data
        sp = self._last_setpoint
        now = time.monotonic()
        t = self._status_timing
        if t is None or now - self._status_timing_time > STATUS_TIMING_REFRESH:
            # a percentile is one C call that keeps the GIL: computed at most every refresh period
            t = self._status_timing = self.timing(STATUS_TIMING_WINDOW)
            self._status_timing_time = now
        return HardwareStatusData(
            stamp=state.stamp, hardware="ethercat", cycle=cycle, period=self.config.cycle_period,
            buffer_depth=self._buffer.depth(cycle), trajectory_id=0 if sp is None else sp.trajectory_id,
            moving=bool(sp is not None and sp.moving and self._mode is _Mode.RUNNING),
            underrun=self._buffer.underrun, underrun_count=self._buffer.underrun_count,
            fault=fault is not None, fault_message="" if fault is None else fault.message(),
            joint_names=self.joint_names, drive_states=tuple(s.value for s in self._states),
            drive_error_codes=tuple(int(c) for c in self._error_codes),
            slave_al_states=al_states, slave_al_status_codes=al_codes,
            lost_frames=self.lost_frames, deadline_misses=self.deadline_misses,
            cycle_period_mean=t.mean, cycle_period_p99=t.p99, cycle_period_max=t.max, cycle_jitter_max=t.jitter_max,
            **self._buffer.status_fields(), **self._gaps.status_fields())

    @property
    def fault(self) -> Optional[BusFault]:
        with self._lock:
            return self._fault

    @property
    def faults(self) -> Tuple[BusFault, ...]:
        """Every fault the cycle raised since start (the last :data:`FAULT_HISTORY`), oldest first;
        :attr:`fault` is the latched one that stopped the motion."""
        return tuple(self._faults)

    @property
    def late_replies(self) -> int:
        """Process-data replies with the right working counter that were not used because their DC
        time showed them late (a reused frame index; :mod:`.reply_age`); counted in lost_frames too."""
        return self._reply_age.late

    @property
    def operational(self) -> bool:
        """True while the cycle plays the setpoint buffer (all drives OPERATION_ENABLED, no fault)."""
        return self._mode is _Mode.RUNNING

    def timing(self, last=None) -> CycleTimingSummary:
        """Period statistics over the timing window (:data:`TIMING_WINDOW` cycles) or its ``last`` cycles."""
        p = self._timing.periods(last)
        if p.size == 0:
            return CycleTimingSummary(self._timing.count, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, self.deadline_misses,
                                      self.lost_frames)
        p50, p99, p999 = np.percentile(p, [50.0, 99.0, 99.9])
        return CycleTimingSummary(self._timing.count, float(p.mean()), float(p50), float(p99), float(p999),
                                  float(p.max()), float(np.max(np.abs(p - self.config.cycle_period))),
                                  self.deadline_misses,
                                  self.lost_frames)

    def cycle_periods_since(self, cycle) -> CyclePeriodsData:
        """Start-to-start periods of the executed cycles from index ``cycle`` on (see
        :meth:`HardwareInterface.cycle_periods_since`); the ring buffer keeps :data:`TIMING_WINDOW`
        cycles. Indices count the cycles the loop ran since start (or :meth:`reset_timing`): a lost
        whole period advances the bus cycle number but not this index."""
        return self._timing.periods_since(cycle)

    def frame_timing(self):
        """(round_trips, work): (m,) arrays, s, over the timing window: send -> frame back (or
        receive timeout) and frame back -> outputs staged, per cycle."""
        return self._timing.window(self._timing.round_trips), self._timing.window(self._timing.work)

    def reset_timing(self):
        """Restart the period statistics and counters (e.g. after bring-up, for a benchmark)."""
        self._timing.reset()
        self.deadline_misses = 0
        self.lost_frames = 0

    # ================================================================ bring-up
    def start(self) -> None:
        """Bring the bus to OP and every drive to OPERATION_ENABLED, then keep cycling.

        Raises
        ------
        BringUpError, SlaveMismatch
            Naming the slave, the object or state involved. The bus is closed again.
        """
        if self._running:
            return
        if pysoem is None:
            raise BringUpError("pysoem is not installed (requirements.txt pins pysoem==1.1.13)")
        try:
            self._bring_up()
        except BaseException:
            self._shutdown_bus()
            raise

    def _bring_up(self):
        cfg = self.config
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
        self._bus = bus
        soem_sockets = _open_fds() - fds_before
        # Slaves that boot after the master, or a host that keeps the link's other end off the CPU
        # for longer than SOEM's 20 ms detection broadcast: ask again until state_timeout.
        deadline = time.monotonic() + cfg.state_timeout
        found = bus.config_init()
        while found <= 0 and time.monotonic() < deadline:
            time.sleep(SUPERVISOR_PERIOD)
            found = bus.config_init()
        if found <= 0:
            raise BringUpError(f"no EtherCAT slave answers on interface '{cfg.interface}' within state_timeout "
                               f"{cfg.state_timeout} s "
                               f"(expected {len(cfg.slaves)}: first '{cfg.slaves[0].name}')")
        self._check_identities(bus.slaves)
        for slave, slave_cfg in zip(bus.slaves, cfg.slaves):
            slave.setup_func = self._make_preop_hook(slave_cfg)
        if cfg.dc_enabled and not bus.config_dc():
            raise BringUpError(f"distributed_clocks.enabled is true but no slave on '{cfg.interface}' supports DC")
        try:
            bus.config_map()
        except pysoem.ConfigMapError as exc:
            raise BringUpError("config_map failed: " + "; ".join(_describe_soem_error(e, cfg) for e in exc.error_list)) \
                from None
        except (pysoem.SdoError, pysoem.MailboxError, pysoem.WkcError, pysoem.PacketError) as exc:
            raise BringUpError(f"PRE-OP -> SAFE-OP hook failed: {_describe_soem_error(exc, cfg)}") from None
        for slave, slave_cfg, io in zip(bus.slaves, cfg.slaves, self._io):
            in_size, out_size = len(slave.input), len(slave.output)
            if in_size != io.tx_size or out_size != io.rx_size:
                raise ProcessImageMismatch(
                    f"{slave_cfg.describe()}: process image inputs {in_size} B / outputs {out_size} B, but "
                    f"TxPDO 0x{slave_cfg.tx_pdo.index:04X} needs {io.tx_size} B and RxPDO "
                    f"0x{slave_cfg.rx_pdo.index:04X} needs {io.rx_size} B")
        self._wait_state(AL_SAFEOP, cfg.state_timeout, blocking=True)
        self._expected_wkc = bus.expected_wkc
        self._input_plan = [(slave, io.tx_struct.unpack, io.sw, io.position, io.velocity, io.error_code,
                             io.mode_display) for slave, io in zip(bus.slaves, self._io)]
        self._output_plan = [(slave, io.rx_struct.pack, io.outputs, io.cw, io.target, io.velocity_offset)
                             for slave, io in zip(bus.slaves, self._io)]
        if cfg.poll_receive:  # for the cycle; configuration above kept SOEM's blocking receive
            self._receive_polling = _make_packet_sockets_nonblocking(soem_sockets)
        # Inputs of SAFE-OP are valid: start cycling with disabled outputs (controlword 0).
        self._mode = _Mode.SAFEOP
        self._fault_reset_allowed = True
        self._running = True
        self._previous_switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(GIL_SWITCH_INTERVAL)
        self._epoch = self._clock()
        self._cycle_thread = threading.Thread(target=self._cycle_loop, name="ethercat_cycle", daemon=True)
        self._cycle_thread.start()
        self._wait_measured(cfg.state_timeout)
        bus.state = pysoem.OP_STATE
        bus.write_state()
        self._wait_state(AL_OP, cfg.state_timeout, blocking=False)
        self._mode = _Mode.ENABLING
        self._wait_enabled(cfg.enable_timeout)
        self._supervisor_thread = threading.Thread(target=self._supervise, name="ethercat_supervisor", daemon=True)
        self._supervisor_thread.start()
        # A full (generation 2) garbage collection walks every object of the process with the GIL
        # held - milliseconds in a ROS node. Freezing what exists after bring-up keeps those
        # collections to the objects created since.
        gc.freeze()

    def _check_identities(self, found):
        expected = self.config.slaves
        for k in range(max(len(found), len(expected))):
            if k >= len(found):
                raise SlaveMismatch(f"{expected[k].describe()} is missing: only {len(found)} slaves found on "
                                    f"'{self.config.interface}'")
            s = found[k]
            actual = f"vendor 0x{s.man:08X}, product 0x{s.id:08X}, name '{s.name}'"
            if k >= len(expected):
                raise SlaveMismatch(f"slave {k + 1} ({actual}) is not in the configuration, which expects "
                                    f"{len(expected)} slaves")
            e = expected[k]
            if s.man != e.vendor_id or s.id != e.product_code:
                raise SlaveMismatch(f"{e.describe()} expected at bus position {k + 1}, found {actual}")

    def _make_preop_hook(self, slave_cfg):
        sdos = self.config.startup_sdos(slave_cfg)
        cfg = self.config

        def preop_to_safeop(slave):
            for item in sdos:
                for attempt in range(MAILBOX_ATTEMPTS):
                    try:
                        slave.sdo_write(item.index, item.subindex, item.data)
                        break
                    except pysoem.WkcError as exc:  # frame lost: the download is idempotent, repeat it
                        if attempt + 1 == MAILBOX_ATTEMPTS:
                            raise BringUpError(f"{slave_cfg.describe()}: start-up SDO {item} failed "
                                               f"{MAILBOX_ATTEMPTS} times: {_describe_soem_error(exc, cfg)}") from None
                    except (pysoem.SdoError, pysoem.MailboxError, pysoem.PacketError) as exc:
                        raise BringUpError(f"{slave_cfg.describe()}: start-up SDO {item} failed: "
                                           f"{_describe_soem_error(exc, cfg)}") from None
            _set_process_data_watchdog(slave, slave_cfg, cfg.sm_watchdog)
            if cfg.dc_enabled:
                slave.dc_sync(True, cfg.cycle_period_ns, int(round(cfg.sync0_shift * 1e9)))

        return preop_to_safeop

    def _read_al_states(self):
        """read_state; copy AL state and status code of every slave. Returns the lowest state."""
        lowest = self._bus.read_state()
        states = [s.state for s in self._bus.slaves]
        codes = [s.al_status for s in self._bus.slaves]
        with self._lock:
            self._al_states, self._al_status_codes = states, codes
        return lowest

    def _wait_state(self, state, timeout, blocking):
        bus = self._bus
        deadline = time.monotonic() + timeout
        while True:
            if blocking:
                bus.state_check(state, 50000)
            self._read_al_states()
            with self._lock:
                states, codes = list(self._al_states), list(self._al_status_codes)
            bad = [k for k, st in enumerate(states) if st != state]
            if not bad:
                return
            if time.monotonic() > deadline:
                k = bad[0]
                s = self.config.slaves[k]
                al = AL_STATE_NAMES.get(states[k] & 0x0F, f"0x{states[k]:02X}")
                raise BringUpError(f"{s.describe()} did not reach {AL_STATE_NAMES[state]} within {timeout} s: "
                                   f"AL state {al}{'+ERROR' if states[k] & AL_ERROR_FLAG else ''}, AL status code "
                                   f"0x{codes[k]:04X} ({_al_status_text(codes[k])})")
            if not blocking:
                time.sleep(0.01)

    def _wait_measured(self, timeout):
        deadline = time.monotonic() + timeout
        while not self._measured:
            if time.monotonic() > deadline:
                raise BringUpError(f"no valid process data within {timeout} s (working counter never reached "
                                   f"{self._expected_wkc})")
            time.sleep(0.005)

    def _wait_enabled(self, timeout):
        deadline = time.monotonic() + timeout
        while self._mode is not _Mode.RUNNING:
            fault = self.fault
            if fault is not None:
                raise BringUpError(f"enable failed: {fault.message()}")
            if time.monotonic() > deadline:
                k = next((i for i, st in enumerate(self._states) if st is not DriveState.OPERATION_ENABLED), 0)
                s = self.config.slaves[k]
                raise BringUpError(
                    f"{s.describe()} did not reach OPERATION_ENABLED within {timeout} s: CiA 402 state "
                    f"{self._states[k].value}, statusword 0x{self._statusword[k]:04X}, 0x603F = "
                    f"0x{self._error_codes[k]:04X} ({cia402.error_code_text(self._error_codes[k])})")
            time.sleep(0.005)

    # ================================================================ shutdown
    def stop(self) -> None:
        """Disable every drive (DISABLE_OPERATION, then DISABLE_VOLTAGE), stop the threads, INIT, close."""
        if self._running and self._cycle_thread is not None and self._cycle_thread.is_alive():
            self._disabled.clear()
            self._mode = _Mode.DISABLING
            # the cycle sets the event once every statusword reads de-energised (CiA 402 0x6041)
            if not self._disabled.wait(self.config.enable_timeout):
                _LOG.warning("stop: drives still %s after %.1f s; closing the bus anyway",
                             [st.value for st in self._states], self.config.enable_timeout)
        self._running = False
        self._supervisor_wake.set()
        for t in (self._cycle_thread, self._supervisor_thread):
            if t is not None and t is not threading.current_thread():
                t.join(timeout=2.0)
        self._cycle_thread = self._supervisor_thread = None
        if hasattr(self, "_previous_switch_interval"):
            sys.setswitchinterval(self._previous_switch_interval)
        self._shutdown_bus()

    def _shutdown_bus(self):
        self._running = False
        bus, self._bus = self._bus, None
        if bus is None:
            return
        if bus.slaves:
            bus.state = pysoem.INIT_STATE
            bus.write_state()
        bus.close()

    # ================================================================ cycle thread
    def _set_realtime(self):
        prio = self.config.realtime_priority
        if prio <= 0:
            self._realtime = "SCHED_OTHER (realtime_priority 0)"
            return
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio))
            self._realtime = f"SCHED_FIFO {prio}"
        except (PermissionError, OSError) as exc:
            self._realtime = f"SCHED_OTHER (SCHED_FIFO refused: {exc.strerror}; needs CAP_SYS_NICE or rtprio limit)"

    def _cycle_loop(self):
        self.cycle_thread_native_id = threading.get_native_id()
        self._set_realtime()
        period_ns = self._period_ns
        miss_ns = int(DEADLINE_MISS_LATENESS * period_ns)
        spin_ns = int(self.config.spin_margin * 1e9)
        bus = self._bus
        deadline = time.monotonic_ns() + period_ns
        while self._running:
            if spin_ns:
                self._sleeper.sleep_until(deadline - spin_ns)
                while time.monotonic_ns() < deadline:
                    pass
            else:
                self._sleeper.sleep_until(deadline)
            stall, self._stall_request = self._stall_request, 0.0
            if stall:
                time.sleep(stall)  # injected host stall (inject_stall): the cycle is not run meanwhile
            now = time.monotonic_ns()
            late = now - deadline
            if late > miss_ns:
                self.deadline_misses += 1
                if late >= period_ns:  # whole periods lost: back on the time grid (DC), one exchange
                    deadline += (late // period_ns) * period_ns
            self._timing.record(now)
            bus.send_processdata(release_gil=True)
            wkc = bus.receive_processdata(self._receive_timeout_us, release_gil=True)
            received = time.monotonic_ns()
            try:
                # The cycle counter is the clock of execution: it advances only on a cycle with valid
                # process data, so after a gap the next row follows the last one sent (no skipped rows).
                if self._process(wkc, received):
                    self._cycle += 1
            except Exception as exc:  # the cyclic path never throws: hold and report
                self._raise_fault(BusFault(self._cycle, FaultCause.INTERNAL, detail=f"{type(exc).__name__}: {exc}"))
                self._cycle += 1
            self._timing.record_work(received - now, time.monotonic_ns() - received)
            deadline += period_ns + self._dc_correction(bus)

    def _dc_correction(self, bus):
        """ns added to the next deadline to align the cycle with the DC reference clock
        (SOEM red_test ``ec_sync``: PI on the reference time modulo the period)."""
        if not self.config.dc_enabled:
            return 0
        period = self._period_ns
        dc_time = bus.dc_time
        advanced = dc_time - self._dc_last
        self._dc_last = dc_time
        if not period // 2 < advanced < period + period // 2:
            # Reference time not read this cycle (or a step of the clock): no correction.
            self._dc_integral = 0
            self._dc_offset_ns = 0
            return 0
        # Frame at phase 0 of the DC cycle; SYNC0 fires sync0_shift later (SOEM red_test ec_sync).
        delta = dc_time % period
        if delta > period // 2:
            delta -= period
        self._dc_integral += 1 if delta > 0 else (-1 if delta < 0 else 0)
        limit = int(DC_SYNC_MAX_CORRECTION * period)
        self._dc_integral = max(-limit * DC_SYNC_I_DIVISOR, min(limit * DC_SYNC_I_DIVISOR, self._dc_integral))
        offset = -(delta // DC_SYNC_P_DIVISOR) - (self._dc_integral // DC_SYNC_I_DIVISOR)
        self._dc_offset_ns = max(-limit, min(limit, offset))
        return self._dc_offset_ns

    def _process(self, wkc, now_ns) -> bool:
        """Everything of one cycle after the frame came back (or not); True when the inputs were valid.

        Bus health is judged by time (``config.bus_timeout``): a cycle without valid process data
        only counts (``lost_frames``); the fault comes when the last valid data is older than the
        timeout, or when valid data arrives after a longer gap (the drives went without setpoints
        that long). Gaps above 2 / 10 ms are counted by the gap counter either way.
        """
        n = self._n
        mode = self._mode
        now = now_ns * 1e-9
        if mode is _Mode.SAFEOP:
            # SAFE-OP slaves read inputs but ignore outputs: the working counter lacks 2 per slave.
            valid = wkc >= self._expected_wkc - 2 * n
        else:
            valid = wkc == self._expected_wkc
        if valid and self.config.dc_enabled and not self._reply_age.fresh(self._bus.dc_time, now_ns):
            valid = False  # a late reply under a reused frame index: inputs from the past
        watched = mode in (_Mode.RUNNING, _Mode.ENABLING) and self.fault is None
        if watched and not self._watched:
            self._last_valid = now  # the timeout runs from the start of the watch (enable, reset)
        self._watched = watched
        silent = now - self._last_valid
        if valid:
            self._bad_streak = 0
            self._gaps.record(now)
            self._last_valid = now
            if silent > self.config.bus_timeout and watched:
                self._raise_fault(BusFault(self._cycle, FaultCause.PROCESS_DATA_TIMEOUT,
                                           detail=f"no valid process data for {silent * 1e3:.1f} ms "
                                                  f"> bus_timeout {self.config.bus_timeout * 1e3:.1f} ms"))
            self._decode_inputs()
        else:
            self.lost_frames += 1
            self._bad_streak += 1
            if silent > self.config.bus_timeout and watched:
                self._raise_fault(self._working_counter_fault(wkc, silent))
            # Inputs of this cycle are not trusted: keep the last measurement. A latched fault keeps
            # ramping the drives that still receive outputs; otherwise outputs are resent unchanged.
            if self._mode is _Mode.FAULTED and self._measured:
                self._faulted_step(self._states)
                self._stage_outputs()
                return True
            # The unchanged target resent tells the drives to stand still (CSP): a stop ramp that
            # starts after this silence starts from rest at that target, not from the velocity of a
            # row the drives never got (else they would move on by v^2 / 2a after stopping).
            self._command_velocity = np.zeros(n)
            return False
        if not self._measured:
            return True
        states = self._states
        if mode is _Mode.SAFEOP:
            self._target_counts = self._counts.copy()
            self._command = self._position.copy()
            self._command_velocity = np.zeros(n)
            self._controlword = [int(cia402.ControlCommand.DISABLE_VOLTAGE)] * n
        elif mode is _Mode.ENABLING:
            self._enable_step(states)
        elif mode is _Mode.RUNNING:
            self._running_step(states)
        elif mode is _Mode.FAULTED:
            self._faulted_step(states)
        else:  # DISABLING
            self._controlword = [cia402.disable_controlword(s) for s in states]
            self._target_counts = self._counts.copy()
            if all(s in DE_ENERGISED_STATES for s in states):
                self._disabled.set()
        self._stage_outputs()
        self._publish_state()
        return True

    def _decode_inputs(self):
        decode = cia402.decode_state
        statuswords, raw, velocity_counts = [], [], []
        for k, (slave, unpack, sw, pos, vel, err, mode) in enumerate(self._input_plan):
            values = unpack(slave.input)
            statuswords.append(values[sw])
            raw.append(values[pos])
            if vel is not None:
                velocity_counts.append(values[vel])
            if err is not None:
                self._error_codes[k] = values[err]
            if mode is not None:
                self._mode_display[k] = values[mode]
        self._statusword = statuswords
        self._states = [decode(w) for w in statuswords]
        self._raw_position = raw = np.array(raw, dtype=np.int64)
        previous_counts = self._counts
        self._counts = self._unwrapper.update(raw)
        self._position = self._scaling.to_radians(self._counts)
        if len(velocity_counts) == self._n:
            self._velocity = self._scaling.velocity_to_radians(velocity_counts)
        elif self._measured:
            self._velocity = (self._position - self._scaling.to_radians(previous_counts)) / self.config.cycle_period
        # encoder-frozen bookkeeping: consecutive cycles in which the target sent moved but the
        # reading did not, and the target motion summed over them (reset when the reading changes)
        unchanged = self._counts == previous_counts
        commanded = np.abs(self._target_counts - self._previous_target)
        self._previous_target = self._target_counts
        self._frozen_cycles = (self._frozen_cycles + (commanded > 0)) * unchanged
        self._frozen_motion = (self._frozen_motion + commanded) * unchanged
        self._measured = True

    def _enable_step(self, states):
        n = self._n
        reset = self._fault_reset_allowed
        self._controlword = [cia402.enable_controlword(states[k], self._controlword[k], reset) for k in range(n)]
        # Target follows the actual position until every drive is enabled (no jump at enable).
        self._target_counts = self._counts.copy()
        self._command = self._position.copy()
        self._command_velocity = np.zeros(n)
        self._frozen_cycles[:] = 0
        self._frozen_motion[:] = 0
        self._previous_target = self._counts.copy()
        if all(s is DriveState.OPERATION_ENABLED for s in states):
            wrong_mode = [k for k in range(n) if self._io[k].mode_display is not None
                          and self._mode_display[k] != cia402.MODE_CYCLIC_SYNC_POSITION]
            if wrong_mode:
                k = wrong_mode[0]
                self._raise_fault(self._drive_fault(k, FaultCause.DRIVE_DISABLED,
                                                    f"0x6061 modes of operation display = {self._mode_display[k]}, "
                                                    f"expected {cia402.MODE_CYCLIC_SYNC_POSITION} (CSP)"))
                return
            self._settle += 1
            if self._settle > SETTLE_CYCLES_AFTER_ENABLE:
                self._settle = 0
                self._fault_reset_allowed = False
                # Resume holding the ACTUAL position: replace whatever the buffer held by a hold
                # row and play it now, so the buffer's last setpoint is the actual position at rest.
                first = self._cycle + 1
                self._buffer.write_chunk(first, self._position[None, :], np.zeros((1, n)), 0, bus_timeline=True)
                self._last_setpoint = None
                self.write(self._buffer.next_setpoint(first, self._position, np.zeros(n)))
                self._controlword = [int(cia402.ControlCommand.ENABLE_OPERATION)] * n
                self._mode = _Mode.RUNNING
        else:
            self._settle = 0

    def _running_step(self, states):
        n = self._n
        for k in range(n):
            if states[k] is not DriveState.OPERATION_ENABLED:
                cause = (FaultCause.DRIVE_FAULT if states[k] in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE)
                         else FaultCause.DRIVE_DISABLED)
                self._raise_fault(self._drive_fault(k, cause, f"CiA 402 state {states[k].value}, statusword "
                                                              f"0x{self._statusword[k]:04X}"))
                self._faulted_step(states)
                return
        frozen = (self._frozen_cycles >= self.config.encoder_frozen_cycles) & (
            self._frozen_motion >= self.config.encoder_frozen_min_counts)
        if frozen.any():
            k = int(np.argmax(frozen))
            self._raise_fault(self._drive_fault(
                k, FaultCause.ENCODER_FROZEN,
                f"0x6064 stayed {int(self._raw_position[k])} counts for {int(self._frozen_cycles[k])} cycles while "
                f"the target moved {int(self._frozen_motion[k])} counts"))
            self._faulted_step(states)
            return
        sp = self._buffer.next_setpoint(self._cycle + 1, self._position, self._velocity)
        problem = self._check_setpoint(sp)
        if problem is not None:
            self._raise_fault(problem)
            self._faulted_step(states)
            return
        self.write(sp)
        self._controlword = [int(cia402.ControlCommand.ENABLE_OPERATION)] * n

    def _check_setpoint(self, sp) -> Optional[BusFault]:
        """Joint limits (a setpoint beyond a limit and moving further out) and the one-period
        step against the velocity limit. The buffer only holds finite values (it validates chunks)."""
        p = sp.position
        last = self._command
        lim = self.limits
        outward = ((p > self._upper) & (p > last)) | ((p < self._lower) & (p < last))
        if outward.any():
            k = int(np.argmax(outward))
            return self._drive_fault(k, FaultCause.JOINT_LIMIT,
                                     f"setpoint {p[k]:.6f} rad outside [{lim.lower[k]:.6f}, {lim.upper[k]:.6f}] rad; "
                                     "the drives hold")
        step = np.abs(p - last)
        cycles = 1 if self._last_setpoint is None else max(1, sp.cycle - self._last_setpoint.cycle)
        too_far = step > self._step_limit * cycles
        if too_far.any():
            k = int(np.argmax(too_far))
            return self._drive_fault(
                k, FaultCause.STEP_LIMIT,
                f"step {step[k]:.6f} rad in {cycles} cycle(s) > {self._step_limit[k] * cycles:.6f} rad "
                f"(max_velocity {lim.max_velocity[k]} rad/s * {cycles} * {self.config.cycle_period} s); "
                "setpoint refused, the drives hold")
        return None

    def _faulted_step(self, states):
        """Latched fault: enabled drives ramp to rest within max_acceleration then hold; the others
        are disabled (DISABLE_VOLTAGE), so nothing re-enables before :meth:`reset`."""
        n = self._n
        if self._stop_ramp is None:
            v0 = np.where(np.abs(self._command_velocity) * self.config.cycle_period <= self._step_limit,
                          self._command_velocity, 0.0)
            duration = float(np.max(np.abs(v0) / self.limits.max_acceleration))
            steps = max(1, math.ceil(duration / self.config.cycle_period - 1e-9))
            self._stop_ramp = (self._cycle, self._command.copy(), v0, steps * self.config.cycle_period)
        c0, p0, v0, duration = self._stop_ramp
        tau = min((self._cycle + 1 - c0) * self.config.cycle_period, duration)
        position = p0 + v0 * (tau - tau * tau / (2.0 * duration))
        velocity = v0 * (1.0 - tau / duration) if tau < duration else np.zeros(n)
        enabled = np.array([s is DriveState.OPERATION_ENABLED for s in states])
        fault = self._fault
        if fault is not None and fault.cause is FaultCause.ENCODER_FROZEN and 0 <= fault.slave < n:
            # Its position feedback cannot be trusted: a position loop closed on a frozen encoder runs
            # away. Quick stop (controlword 0x0002): the drive brakes on its own and switches its power
            # stage off (QUICK_STOP_ACTIVE -> SWITCH_ON_DISABLED); reset() re-enables it at the actual position.
            untrusted = fault.slave
        else:
            untrusted = -1
        if untrusted >= 0:
            enabled[untrusted] = False
        # Enabled drives: ramp; others: target = actual (no jump if they are re-enabled later).
        self._command = np.where(enabled, position, self._position)
        self._command_velocity = np.where(enabled, velocity, 0.0)
        self._target_counts = np.where(enabled, self._scaling.to_counts(position), self._counts)
        self._controlword = [int(cia402.ControlCommand.ENABLE_OPERATION) if enabled[k]
                             else int(cia402.ControlCommand.QUICK_STOP) if k == untrusted
                             and states[k] is DriveState.OPERATION_ENABLED
                             else cia402.disable_controlword(states[k]) for k in range(n)]

    def _stage_outputs(self):
        wire = wrap_int32(self._target_counts).tolist()
        feedforward = None
        controlword = self._controlword
        for k, (slave, pack, out, cw, target, velocity_offset) in enumerate(self._output_plan):
            out[cw] = controlword[k]
            out[target] = wire[k]
            if velocity_offset is not None:
                if feedforward is None:
                    feedforward = np.clip(np.rint(self._scaling.velocity_to_counts(self._command_velocity)),
                                          -(1 << 31), (1 << 31) - 1).astype(np.int64).tolist()
                out[velocity_offset] = feedforward[k]
            slave.output = pack(*out)

    def _publish_state(self):
        self._stamp = self._clock()
        state = JointStateData(self._stamp, self._cycle, self.config.joint_names,
                               self._position, self._velocity, np.zeros(self._n))
        with self._lock:
            self._state = state
        sink = self.state_sink
        if sink is not None:
            sink.write(state)

    # ---------------------------------------------------------------- faults
    def _drive_fault(self, k, cause, detail) -> BusFault:
        s = self.config.slaves[k]
        return BusFault(self._cycle, cause, k, s.name, s.joint, error_code=int(self._error_codes[k]), detail=detail)

    def _working_counter_fault(self, wkc, silent) -> BusFault:
        cfg = self.config
        window = (f"for {silent * 1e3:.1f} ms > bus_timeout {cfg.bus_timeout * 1e3:.1f} ms "
                  f"({self._bad_streak} consecutive cycles)")
        if wkc == EC_NOFRAME:
            return BusFault(self._cycle, FaultCause.NO_FRAME, detail=f"no process-data frame came back {window}")
        if wkc == self._expected_wkc:  # right working counter, but the reply was a late one
            return BusFault(self._cycle, FaultCause.NO_FRAME,
                            detail=f"only late process-data replies came back {window}: their DC time lags by more "
                                   f"than {self._reply_age.tolerance_ns * 1e-6:.0f} ms ({self._reply_age.late} late)")
        detail = f"working counter {wkc} != {self._expected_wkc} {window}"
        per_slave = self._expected_wkc // len(cfg.slaves) if self._expected_wkc % len(cfg.slaves) == 0 else 0
        if per_slave and 0 <= wkc < self._expected_wkc and wkc % per_slave == 0:
            # Line topology: slaves answer in order, so the first silent slave is at wkc / per_slave.
            k = wkc // per_slave
            s = cfg.slaves[k]
            return BusFault(self._cycle, FaultCause.WORKING_COUNTER, k, s.name, s.joint,
                            detail=detail + f"; slaves from {k + 1} on do not process data")
        return BusFault(self._cycle, FaultCause.WORKING_COUNTER, detail=detail)

    def _raise_fault(self, fault: BusFault):
        """Latch the first fault (cycle thread); the supervisor completes the diagnosis."""
        with self._lock:
            first = self._fault is None
            if first:
                self._fault = fault
        self._faults.append(fault)  # every fault, kept at once (deque append: thread-safe, O(1))
        self._errors.put(fault)
        if first:
            self._mode = _Mode.FAULTED
            self._stop_ramp = None
            self._supervisor_wake.set()

    # ================================================================ supervisor thread
    def _supervise(self):
        # Every thread that takes this interpreter's GIL must not be preempted by ordinary processes
        # while it holds it, or the cycle thread waits behind it: SCHED_FIFO, below the cycle.
        if self.config.realtime_priority > SUPERVISOR_PRIORITY_BELOW_CYCLE:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO,
                                      os.sched_param(self.config.realtime_priority - SUPERVISOR_PRIORITY_BELOW_CYCLE))
            except OSError:
                pass  # ordinary scheduling: diagnosis and recovery only come later
        while self._running:
            self._supervisor_wake.wait(SUPERVISOR_PERIOD)
            self._supervisor_wake.clear()
            if not self._running:
                return
            new_faults = 0
            while True:
                try:
                    self._errors.get_nowait()
                except queue.Empty:
                    break
                new_faults += 1
            if new_faults:
                self._diagnose()
            request = self._reset_request
            if request is not None:
                self._reset_request = None
                event, result = request
                result.append(self._recover())
                event.set()

    def _diagnose(self):
        """Complete the latched fault with AL state, AL status code and 0x603F of the slave (SOEM
        ecatcheck's read_state); for a bus fault without a slave, name the first slave not in OP."""
        with self._lock:
            fault = self._fault
        if fault is None or self._bus is None:
            return
        self._read_al_states()
        with self._lock:
            states, codes = list(self._al_states), list(self._al_status_codes)
        k = fault.slave
        if fault.cause in (FaultCause.WORKING_COUNTER, FaultCause.NO_FRAME):
            not_op = [i for i, st in enumerate(states) if st != AL_OP]
            if not_op:
                k = not_op[0]
                cause = FaultCause.SLAVE_STATE if states[k] else fault.cause
                s = self.config.slaves[k]
                detail = fault.detail + ("" if states[k] else "; slave does not answer (lost)")
                fault = replace(fault, cause=cause, slave=k, slave_name=s.name, joint=s.joint, detail=detail)
        if k >= 0:
            fault = replace(fault, al_state=states[k], al_status_code=codes[k])
            if fault.error_code == 0 and self._io[k].error_code is None and states[k] >= AL_PREOP:
                fault = replace(fault, error_code=self._sdo_error_code(k))
        with self._lock:
            if self._fault is not None and self._fault.cycle == fault.cycle:
                self._fault = fault

    def _sdo_error_code(self, k) -> int:
        slave = self._bus.slaves[k]
        try:
            return struct.unpack("<H", slave.sdo_read(cia402.ERROR_CODE, 0, 2)[:2])[0]
        except (pysoem.SdoError, pysoem.MailboxError, pysoem.WkcError, pysoem.PacketError, struct.error):
            return 0

    def reset(self, timeout=None) -> ResetResult:
        """Recover from a latched fault: bring every slave back to OP (SOEM ecatcheck: ack
        SAFE-OP+ERROR, reconfigure, recover lost slaves), fault-reset the drives (rising edge of
        controlword bit 7), re-enable with target = actual, and resume holding the ACTUAL position.

        Returns
        -------
        ResetResult
            ``success`` False with the reason (naming the slave) when recovery failed.
        """
        if not self._running:
            return ResetResult(False, "the master is not running")
        event, result = threading.Event(), []
        self._reset_request = (event, result)
        self._supervisor_wake.set()
        limit = (RECOVERY_TIMEOUT + self.config.enable_timeout + 1.0) if timeout is None else timeout
        if not event.wait(limit):
            return ResetResult(False, f"reset did not finish within {limit} s")
        return result[0]

    def _recover(self) -> ResetResult:
        bus = self._bus
        cfg = self.config
        deadline = time.monotonic() + RECOVERY_TIMEOUT
        while True:
            self._read_al_states()
            with self._lock:
                states = list(self._al_states)
            not_op = [k for k, st in enumerate(states) if st != AL_OP]
            if not not_op:
                break
            if time.monotonic() > deadline:
                k = not_op[0]
                with self._lock:
                    code = self._al_status_codes[k]
                return ResetResult(False, f"{cfg.slaves[k].describe()} did not return to OP: AL state "
                                          f"0x{states[k]:02X}, AL status code 0x{code:04X} ({_al_status_text(code)})")
            for k in not_op:  # SOEM simple_test.c ecatcheck
                slave = bus.slaves[k]
                st = states[k]
                if st == AL_SAFEOP | AL_ERROR_FLAG:
                    slave.state = AL_SAFEOP | pysoem.STATE_ACK
                    slave.write_state()
                elif st == AL_SAFEOP:
                    slave.state = pysoem.OP_STATE
                    slave.write_state()
                elif st > 0:
                    if slave.reconfig(RECOVERY_TIMEOUT_US):
                        slave.is_lost = False
                elif slave.recover(RECOVERY_TIMEOUT_US):
                    slave.is_lost = False
            time.sleep(SUPERVISOR_PERIOD)
        # Bus OK: fault-reset and re-enable the drives with target = actual.
        self._bad_streak = 0
        self._fault_reset_allowed = True
        self._settle = 0
        self._mode = _Mode.ENABLING
        with self._lock:
            self._fault = None
        deadline = time.monotonic() + cfg.enable_timeout
        while self._mode is not _Mode.RUNNING:
            fault = self.fault
            if fault is not None:
                return ResetResult(False, f"re-enable failed: {fault.message()}")
            if time.monotonic() > deadline:
                k = next((i for i, st in enumerate(self._states) if st is not DriveState.OPERATION_ENABLED), 0)
                return ResetResult(False, f"{cfg.slaves[k].describe()} did not reach OPERATION_ENABLED: CiA 402 "
                                          f"state {self._states[k].value}, 0x603F = 0x{self._error_codes[k]:04X}")
            time.sleep(0.005)
        return ResetResult(True, "all slaves in OP, all drives OPERATION_ENABLED, holding the actual position")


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


def _make_packet_sockets_nonblocking(fds) -> bool:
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


def _describe_soem_error(exc, cfg) -> str:
    """Text of a pysoem SdoError / MailboxError / PacketError / WkcError naming the slave."""
    pos = getattr(exc, "slave_pos", 0)
    who = cfg.slaves[pos - 1].describe() if 1 <= pos <= len(cfg.slaves) else f"slave {pos}"
    if pysoem is not None and isinstance(exc, pysoem.SdoError):
        return (f"{who}: SDO 0x{exc.index:04X}:{exc.subindex:02X} aborted with 0x{exc.abort_code:08X} "
                f"({exc.desc})")
    if pysoem is not None and isinstance(exc, pysoem.MailboxError):
        return f"{who}: mailbox error {exc.error_code} ({exc.desc})"
    if pysoem is not None and isinstance(exc, pysoem.WkcError):
        return f"working counter {exc.wkc} (no answer)"
    if isinstance(exc, BringUpError):
        return str(exc)
    return f"{who}: {type(exc).__name__} {getattr(exc, 'error_code', '')}"
