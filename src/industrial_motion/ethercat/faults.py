"""Faults of the EtherCAT master: the structured fault record (SOEM ``ec_errort`` style), its causes,
the AL states of ETG.1000.6, and the bus health the supervisor and ``status()`` share.

The cycle (:mod:`~industrial_motion.ethercat.cycle`) raises :class:`BusFault` records; the
supervisor (:mod:`~industrial_motion.ethercat.supervisor`) completes the latched one with the AL
state and status code of the slave (registers 0x0130 / 0x0134) and the drive's 0x603F.
"""
import enum
import threading
from dataclasses import dataclass
from typing import Optional, Tuple

from industrial_motion.ethercat import cia402

try:  # only for the AL status code texts; the pure cycle and its tests must not need it
    import pysoem
except ImportError:  # pragma: no cover - reported when the master is started
    pysoem = None

#: AL states (ETG.1000.6 AL control/status register 0x0130).
AL_INIT, AL_PREOP, AL_BOOT, AL_SAFEOP, AL_OP, AL_ERROR_FLAG = 0x01, 0x02, 0x03, 0x04, 0x08, 0x10
AL_STATE_NAMES = {0: "NONE", 1: "INIT", 2: "PRE-OP", 3: "BOOT", 4: "SAFE-OP", 8: "OP"}
#: SOEM ``read_state`` reads the AL status of every slave in one frame; a reply taken from another frame (a
#: late process-data reply arriving on a reused datagram index: SOEM matches replies by index only) gives
#: values no AL status register holds (e.g. a statusword 0x1237). Reads until every value is one an ESC can
#: hold, at most this many times.
AL_READ_ATTEMPTS = 3
#: SOEM's EC_NOFRAME: receive_processdata's working counter when no frame came back.
EC_NOFRAME = -1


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


def al_status_text(code) -> str:
    """Text of an AL status code (0x0134, ETG.1000.6 table 11), from SOEM."""
    if pysoem is not None:
        return pysoem.al_status_code_to_string(code)
    return "unknown"


def is_al_status(value) -> bool:
    """True when ``value`` is one an AL status register (0x0130) holds: a state of :data:`AL_STATE_NAMES`
    (0 = the slave did not answer), optionally with the error flag 0x10, nothing in the upper bits."""
    return 0 <= value <= (AL_ERROR_FLAG | 0x0F) and (value & 0x0F) in AL_STATE_NAMES


def al_state_text(state) -> str:
    """'SAFE-OP+ERROR' for an AL status register value (0x0130)."""
    text = AL_STATE_NAMES.get(state & 0x0F, f"0x{state:02X}")
    return text + ("+ERROR" if state & AL_ERROR_FLAG else "")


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
            parts.append(f"AL state {al_state_text(self.al_state)}, AL status code 0x{self.al_status_code:04X} "
                         f"({al_status_text(self.al_status_code)})")
        if self.error_code:
            parts.append(f"0x603F = 0x{self.error_code:04X} ({cia402.error_code_text(self.error_code)})")
        return "; ".join(parts) + f" [cycle {self.cycle}]"


class BusHealth:
    """What ``status()`` shows of the bus, under one lock: the latched fault (as diagnosed) and the
    AL state / AL status code of every slave as last read. Written by the cycle thread (latch),
    the supervisor (diagnosis, AL reads, clear on reset) and bring-up (AL reads)."""

    def __init__(self, n):
        self._lock = threading.Lock()
        self._fault: Optional[BusFault] = None
        self._al_states = [0] * n
        self._al_status_codes = [0] * n
        self.garbled_reads = 0

    @property
    def fault(self) -> Optional[BusFault]:
        with self._lock:
            return self._fault

    def latch(self, fault: BusFault) -> None:
        with self._lock:
            if self._fault is None:
                self._fault = fault

    def clear(self) -> None:
        with self._lock:
            self._fault = None

    def diagnosed(self, fault: BusFault) -> None:
        """Replace the latched fault by its diagnosis (the same cycle only: not a fault latched since)."""
        with self._lock:
            if self._fault is not None and self._fault.cycle == fault.cycle:
                self._fault = fault

    def read_al_states(self, bus) -> int:
        """SOEM ``read_state``; keep AL state and status code of every slave. Returns the lowest state.

        A read whose values are not AL states (:func:`is_al_status`) is repeated, up to
        :data:`AL_READ_ATTEMPTS` reads; a slave whose value never is one keeps its last valid state and
        code (``garbled_reads`` counts the discarded reads)."""
        for _ in range(AL_READ_ATTEMPTS):
            lowest = bus.read_state()
            states = [int(s.state) for s in bus.slaves]
            codes = [int(s.al_status) for s in bus.slaves]
            if all(map(is_al_status, states)):
                break
            self.garbled_reads += 1
        with self._lock:
            garbled = [not is_al_status(st) for st in states]
            self._al_states = [old if bad else st for st, old, bad in zip(states, self._al_states, garbled)]
            self._al_status_codes = [old if bad else c for c, old, bad in zip(codes, self._al_status_codes, garbled)]
            return min(st & 0x0F for st in self._al_states) if any(garbled) else lowest

    def al(self) -> Tuple[Tuple[int, ...], Tuple[int, ...]]:
        """(AL states, AL status codes) per slave as last read."""
        with self._lock:
            return tuple(self._al_states), tuple(self._al_status_codes)

    def snapshot(self):
        """(fault, AL states, AL status codes) read together."""
        with self._lock:
            return self._fault, tuple(self._al_states), tuple(self._al_status_codes)
