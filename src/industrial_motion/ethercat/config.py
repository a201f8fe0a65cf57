"""EtherCAT master configuration (config/ethercat.yaml): loading, validation, the PDO layout of
each drive and its start-up SDOs.

Layout of the yaml file (every key of ``drive_defaults`` may be overridden per slave):

.. code-block:: yaml

    interface: eth1             # NIC the master opens (raw socket, EtherType 0x88A4)
    cycle_period: 0.001         # s
    distributed_clocks: {enabled: true, sync0_shift: 0.0}   # s
    bus_timeout: 0.2            # s without valid process data (WKC / no frame / stall) -> fault
    sm_watchdog: 0.5            # s, process-data watchdog written to every slave (ESC 0x0420)
    drive_defaults:
      encoder_counts_per_rev: 1048576
      gear_ratio: 100           # motor revolutions per joint revolution; "121/3" allowed
      direction: 1              # +1 or -1
      home_offset_counts: 0     # counts at joint position 0
      following_error_window_counts: 200000   # 0x6065
      rx_pdo: {index: 0x1600, entries: [[0x6040, 0, 16], [0x607A, 0, 32]]}
      tx_pdo: {index: 0x1A00, entries: [[0x6041, 0, 16], [0x6064, 0, 32], ...]}
      startup_sdos: [{index: 0x6091, subindex: 1, type: u32, value: 100}]
    slaves:                     # bus order
      - {name: j1_drive, vendor_id: 0x..., product_code: 0x..., joint: joint_1}

The radians <-> encoder counts conversion is :mod:`.counts`.
"""
import math
import struct
from dataclasses import dataclass
from fractions import Fraction
from typing import Dict, Optional, Tuple

import numpy as np

from industrial_motion.errors import InvalidInput
from industrial_motion.ethercat import cia402
from industrial_motion.ethercat.counts import INT32_MIN, JointScaling

#: s. Default bus cycle period.
DEFAULT_CYCLE_PERIOD = 0.001
#: s. Time without valid process data (wrong working counter, no frame, or no cycle run at all
#: because the host stalled) after which the master faults. Shorter gaps are counted and reported,
#: never a fault. The value must lie above the longest silence the host itself produces, or the
#: fault stops meaning "the bus is down": on the shared 2-core VMs this project is tested on, the
#: virtual drives went silent for up to 55 ms under ``stress-ng --cpu 2`` and 69 ms in CI (the
#: hypervisor takes a vCPU away; no priority helps). On a PREEMPT_RT host with an isolated CPU and
#: real drives, 10-50 ms is usual. Always below :data:`DEFAULT_SM_WATCHDOG`.
DEFAULT_BUS_TIMEOUT = 0.2
#: s. Process-data (SyncManager) watchdog the master writes to every slave in PRE-OP (ESC registers
#: 0x0400 divider / 0x0420 time, ETG.1000.4; 100 us per count at the reset divider). A drive that
#: receives no outputs for this long leaves OP by itself (AL status 0x001B) and stops; the master's
#: own ``bus_timeout`` must fire first, so that the stop is the master's controlled one.
DEFAULT_SM_WATCHDOG = 0.5
#: s. Largest SM watchdog the 16-bit register 0x0420 holds at the reset divider (65535 * 100 us).
MAX_SM_WATCHDOG = 6.5535
#: Fraction of the cycle period the master waits for the process-data frame to return.
DEFAULT_RECEIVE_TIMEOUT_FRACTION = 0.7
#: s. Time allowed for all slaves to reach a requested AL state.
DEFAULT_STATE_TIMEOUT = 5.0
#: s. Time allowed for all drives to reach OPERATION_ENABLED.
DEFAULT_ENABLE_TIMEOUT = 2.0
#: Cycles of identical encoder counts while the commanded position moves before "encoder frozen".
DEFAULT_ENCODER_FROZEN_CYCLES = 20
#: counts. Commanded motion over the frozen-encoder window that makes a constant reading suspect.
DEFAULT_ENCODER_FROZEN_MIN_COUNTS = 50
#: s. The cycle thread sleeps until this long before the deadline, then spins.
DEFAULT_SPIN_MARGIN = 0.0
#: SCHED_FIFO priority of the cycle thread when the process may set it (0 = do not try).
DEFAULT_REALTIME_PRIORITY = 80
#: Relative margin on the per-cycle step limit ``max_velocity * period`` (dimensionless).
DEFAULT_STEP_LIMIT_MARGIN = 0.05
#: Relative rounding accepted when the cycle period is written as 0x60C2 value * 10^index (dimensionless).
INTERPOLATION_PERIOD_RTOL = 1e-9
#: Largest denominator of the exact fraction a float gear ratio from the YAML is read as.
RATIO_MAX_DENOMINATOR = 10 ** 6


#: Start-up SDO data types and their struct codes.
SDO_TYPES = {"u8": "<B", "i8": "<b", "u16": "<H", "i16": "<h", "u32": "<I", "i32": "<i",
             "u64": "<Q", "i64": "<q"}
#: Bit lengths a process-data entry may have (byte-aligned layout).
_ENTRY_CODES_UNSIGNED = {8: "B", 16: "H", 32: "I", 64: "Q"}
_SIGNED_OF = {"B": "b", "H": "h", "I": "i", "Q": "q"}

#: Objects the RxPDO / TxPDO must carry for cyclic synchronous position.
REQUIRED_RX_OBJECTS = (cia402.CONTROLWORD, cia402.TARGET_POSITION)
REQUIRED_TX_OBJECTS = (cia402.STATUSWORD, cia402.POSITION_ACTUAL_VALUE)


class EthercatConfigError(InvalidInput):
    """config/ethercat.yaml (or the dict given) is malformed; the message names the field."""


# ====================================================================== dataclasses
@dataclass(frozen=True)
class PdoEntry:
    """One mapped object: ``index:subindex``, ``bit_length`` bits (0x1600/0x1A00 entry)."""

    index: int
    subindex: int
    bit_length: int

    @property
    def mapping_value(self) -> int:
        """UNSIGNED32 written to the mapping object: index << 16 | subindex << 8 | bit length."""
        return (self.index << 16) | (self.subindex << 8) | self.bit_length


@dataclass(frozen=True)
class PdoMapping:
    """A PDO mapping object (0x16xx or 0x1Axx) and its entries, in process-image order."""

    index: int
    entries: Tuple[PdoEntry, ...]

    @property
    def byte_size(self) -> int:
        return sum(e.bit_length for e in self.entries) // 8

    def layout(self) -> "ProcessImageLayout":
        """Byte layout of this mapping in the slave's process image."""
        return ProcessImageLayout.from_entries(self.entries)


@dataclass(frozen=True)
class ProcessImageLayout:
    """Little-endian struct layout of one slave's inputs or outputs.

    Attributes
    ----------
    struct_format : str
        ``struct`` format of the whole image (padding as ``x``).
    fields : dict (index, subindex) -> int
        Position of each object in the tuple ``struct.unpack(struct_format, ...)`` returns.
    byte_size : int
    """

    struct_format: str
    fields: Dict[Tuple[int, int], int]
    byte_size: int

    @classmethod
    def from_entries(cls, entries):
        fmt, fields, position = "<", {}, 0
        for e in entries:
            if e.index == 0:  # padding entry
                fmt += f"{e.bit_length // 8}x"
                continue
            code = _ENTRY_CODES_UNSIGNED[e.bit_length]
            typed = cia402.OBJECT_STRUCT_CODES.get(e.index)
            if typed is not None and struct.calcsize(typed) * 8 == e.bit_length:
                code = typed
            fmt += code
            fields[(e.index, e.subindex)] = position
            position += 1
        return cls(fmt, fields, struct.calcsize(fmt))

    def position_of(self, index, subindex=0) -> Optional[int]:
        """Tuple position of ``index:subindex``, or None when the object is not mapped."""
        return self.fields.get((index, subindex))


@dataclass(frozen=True)
class StartupSdo:
    """One SDO download done in the PRE-OP -> SAFE-OP hook."""

    index: int
    subindex: int
    data: bytes
    description: str

    def __str__(self):
        return f"0x{self.index:04X}:{self.subindex:02X} = 0x{self.data[::-1].hex()} ({self.description})"


@dataclass(frozen=True)
class SlaveConfig:
    """One expected slave (a CiA 402 drive) at ``position`` (0-based, bus order).

    Attributes
    ----------
    name, joint : str
    position : int
    vendor_id, product_code : int
        Identity (0x1018:01/02, SII) the found slave must have.
    encoder_counts_per_rev : int
        Motor encoder increments per motor revolution.
    gear_ratio : Fraction
        Motor revolutions per joint revolution (> 0).
    direction : int
        +1 or -1.
    home_offset_counts : int
        Encoder counts at joint position 0 rad.
    following_error_window_counts : int
        0x6065, counts.
    rx_pdo, tx_pdo : PdoMapping
    extra_sdos : tuple of StartupSdo
        User start-up SDOs, written after the generated ones.
    """

    name: str
    joint: str
    position: int
    vendor_id: int
    product_code: int
    encoder_counts_per_rev: int
    gear_ratio: Fraction
    direction: int
    home_offset_counts: int
    following_error_window_counts: int
    rx_pdo: PdoMapping
    tx_pdo: PdoMapping
    extra_sdos: Tuple[StartupSdo, ...] = ()

    @property
    def counts_per_joint_rev(self) -> Fraction:
        return self.encoder_counts_per_rev * self.gear_ratio

    def describe(self) -> str:
        return (f"slave {self.position + 1} '{self.name}' (joint {self.joint}, vendor 0x{self.vendor_id:08X}, "
                f"product 0x{self.product_code:08X})")


@dataclass(frozen=True)
class EthercatConfig:
    """The whole master configuration (validated)."""

    interface: str
    cycle_period: float
    dc_enabled: bool
    sync0_shift: float
    bus_timeout: float
    receive_timeout: float
    state_timeout: float
    enable_timeout: float
    encoder_frozen_cycles: int
    encoder_frozen_min_counts: int
    spin_margin: float
    realtime_priority: int
    step_limit_margin: float
    slaves: Tuple[SlaveConfig, ...]
    poll_receive: bool = True
    sm_watchdog: float = DEFAULT_SM_WATCHDOG

    @property
    def joint_names(self) -> Tuple[str, ...]:
        return tuple(s.joint for s in self.slaves)

    @property
    def cycle_period_ns(self) -> int:
        return int(round(self.cycle_period * 1e9))

    def scaling(self) -> "JointScaling":
        return JointScaling.from_slaves(self.slaves)

    def startup_sdos(self, slave: SlaveConfig) -> Tuple[StartupSdo, ...]:
        """Every SDO written to ``slave`` in the PRE-OP -> SAFE-OP hook, in order: PDO remap,
        0x6060 = 8 (CSP), 0x60C2 from the cycle period, 0x6065, then the user SDOs."""
        mantissa, exponent = interpolation_time_period(self.cycle_period)
        generated = (
            sdo(cia402.MODES_OF_OPERATION, 0, "i8", cia402.MODE_CYCLIC_SYNC_POSITION, "modes of operation = CSP"),
            sdo(cia402.INTERPOLATION_TIME_PERIOD, 1, "u8", mantissa, "interpolation time period value"),
            sdo(cia402.INTERPOLATION_TIME_PERIOD, 2, "i8", exponent, "interpolation time index (10^x s)"),
            sdo(cia402.FOLLOWING_ERROR_WINDOW, 0, "u32", slave.following_error_window_counts,
                "following error window, counts"),
        )
        return pdo_mapping_sdos(slave) + generated + slave.extra_sdos


def interpolation_time_period(period: float) -> Tuple[int, int]:
    """0x60C2 (value, index) with value * 10^index == period, value in 1..255, largest index.

    Raises
    ------
    EthercatConfigError
        When ``period`` has no such representation (e.g. 0.3333 ms).
    """
    for exponent in range(0, -10, -1):
        value = period / 10.0 ** exponent
        rounded = round(value)
        if 1 <= rounded <= 255 and abs(value - rounded) <= INTERPOLATION_PERIOD_RTOL * max(1.0, value):
            return int(rounded), exponent
    raise EthercatConfigError(f"cycle_period {period} s cannot be written as 0x60C2 value (1..255) * 10^index s")


def sdo(index, subindex, type_name, value, description) -> StartupSdo:
    """Build a :class:`StartupSdo` of ``type_name`` (a key of :data:`SDO_TYPES`).

    Raises
    ------
    EthercatConfigError
        Unknown type or a value outside the type's range.
    """
    if type_name not in SDO_TYPES:
        raise EthercatConfigError(f"SDO 0x{index:04X}:{subindex:02X} type '{type_name}' must be one of {sorted(SDO_TYPES)}")
    try:
        data = struct.pack(SDO_TYPES[type_name], int(value))
    except struct.error:
        raise EthercatConfigError(
            f"SDO 0x{index:04X}:{subindex:02X} value {value} does not fit type {type_name}") from None
    return StartupSdo(int(index), int(subindex), data, description)


def pdo_mapping_sdos(slave: SlaveConfig) -> Tuple[StartupSdo, ...]:
    """SDO sequence that remaps a drive's PDOs (ETG.1000.6 / CiA 301 order): clear the SM
    assignment, clear the mapping count, write each entry, set the count, assign, set the count."""
    out = []
    for assign, mapping in ((cia402.SM2_PDO_ASSIGN, slave.rx_pdo), (cia402.SM3_PDO_ASSIGN, slave.tx_pdo)):
        out.append(sdo(assign, 0, "u8", 0, f"clear 0x{assign:04X}"))
        out.append(sdo(mapping.index, 0, "u8", 0, f"clear 0x{mapping.index:04X}"))
        for k, entry in enumerate(mapping.entries, start=1):
            out.append(sdo(mapping.index, k, "u32", entry.mapping_value,
                           f"map 0x{entry.index:04X}:{entry.subindex:02X}/{entry.bit_length}"))
        out.append(sdo(mapping.index, 0, "u8", len(mapping.entries), f"0x{mapping.index:04X} entries"))
        out.append(sdo(assign, 1, "u16", mapping.index, f"assign 0x{mapping.index:04X}"))
        out.append(sdo(assign, 0, "u8", 1, f"0x{assign:04X} count"))
    return tuple(out)


# ====================================================================== loading / validation
DEFAULT_RX_PDO = {"index": 0x1600, "entries": [[cia402.CONTROLWORD, 0, 16], [cia402.TARGET_POSITION, 0, 32]]}
DEFAULT_TX_PDO = {"index": 0x1A00, "entries": [[cia402.STATUSWORD, 0, 16], [cia402.POSITION_ACTUAL_VALUE, 0, 32],
                                               [cia402.VELOCITY_ACTUAL_VALUE, 0, 32], [cia402.ERROR_CODE, 0, 16]]}

_SLAVE_KEYS = {"name", "joint", "vendor_id", "product_code", "encoder_counts_per_rev", "gear_ratio", "direction",
               "home_offset_counts", "following_error_window_counts", "rx_pdo", "tx_pdo", "startup_sdos"}
_TOP_KEYS = {"interface", "cycle_period", "distributed_clocks", "bus_timeout", "sm_watchdog", "receive_timeout", "state_timeout",
             "enable_timeout", "encoder_frozen_cycles", "encoder_frozen_min_counts", "spin_margin",
             "realtime_priority", "step_limit_margin", "poll_receive", "drive_defaults", "slaves"}


def _int(where, value, low=None, high=None):
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise EthercatConfigError(f"{where} = {value!r} must be an integer")
    value = int(value)
    if low is not None and value < low:
        raise EthercatConfigError(f"{where} = {value} must be >= {low}")
    if high is not None and value > high:
        raise EthercatConfigError(f"{where} = {value} must be <= {high}")
    return value


def _float(where, value, low=None, low_open=False, high=None):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise EthercatConfigError(f"{where} = {value!r} must be a finite number")
    value = float(value)
    if low is not None and (value < low or (low_open and value == low)):
        raise EthercatConfigError(f"{where} = {value} must be {'>' if low_open else '>='} {low}")
    if high is not None and value > high:
        raise EthercatConfigError(f"{where} = {value} must be <= {high}")
    return value


def _fraction(where, value):
    try:
        if isinstance(value, bool):
            raise ValueError
        ratio = Fraction(value) if not isinstance(value, float) else Fraction(value).limit_denominator(RATIO_MAX_DENOMINATOR)
    except (ValueError, ZeroDivisionError, TypeError):
        raise EthercatConfigError(f"{where} = {value!r} must be a number or 'num/den'") from None
    if ratio <= 0:
        raise EthercatConfigError(f"{where} = {value!r} must be > 0")
    return ratio


def _pdo(where, spec, required):
    if not isinstance(spec, dict) or "index" not in spec or "entries" not in spec:
        raise EthercatConfigError(f"{where} = {spec!r} must be a mapping with 'index' and 'entries'")
    index = _int(f"{where}.index", spec["index"], 0x1600, 0x1BFF)
    entries = []
    for k, e in enumerate(spec["entries"]):
        w = f"{where}.entries[{k}]"
        if not isinstance(e, (list, tuple)) or len(e) != 3:
            raise EthercatConfigError(f"{w} = {e!r} must be [index, subindex, bit_length]")
        obj, sub, bits = _int(f"{w}.index", e[0], 0, 0xFFFF), _int(f"{w}.subindex", e[1], 0, 255), e[2]
        if isinstance(bits, bool) or bits not in _ENTRY_CODES_UNSIGNED:
            raise EthercatConfigError(f"{w}.bit_length = {bits!r} must be one of {sorted(_ENTRY_CODES_UNSIGNED)} "
                                      "(byte-aligned process image)")
        entries.append(PdoEntry(obj, sub, int(bits)))
    mapped = {(e.index, e.subindex) for e in entries}
    if len(mapped - {(0, 0)}) != len([e for e in entries if e.index != 0]):
        raise EthercatConfigError(f"{where}.entries map an object twice")
    for obj in required:
        if (obj, 0) not in mapped:
            raise EthercatConfigError(f"{where}.entries must map 0x{obj:04X}:00 (cyclic synchronous position)")
    return PdoMapping(index, tuple(entries))


def _slave(position, raw, defaults, cycle_period):
    where = f"slaves[{position}]"
    if not isinstance(raw, dict):
        raise EthercatConfigError(f"{where} = {raw!r} must be a mapping")
    unknown = set(raw) - _SLAVE_KEYS
    if unknown:
        raise EthercatConfigError(f"{where} has unknown keys {sorted(unknown)}; allowed: {sorted(_SLAVE_KEYS)}")
    merged = dict(defaults)
    merged.update(raw)
    for key in ("name", "joint", "vendor_id", "product_code", "encoder_counts_per_rev"):
        if key not in merged:
            raise EthercatConfigError(f"{where}.{key} is missing")
    for key in ("name", "joint"):
        if not isinstance(merged[key], str) or not merged[key]:
            raise EthercatConfigError(f"{where}.{key} = {merged[key]!r} must be a non-empty string")
    direction = _int(f"{where}.direction", merged.get("direction", 1))
    if direction not in (1, -1):
        raise EthercatConfigError(f"{where}.direction = {direction} must be +1 or -1")
    extra = []
    for k, s in enumerate(merged.get("startup_sdos", []) or []):
        w = f"{where}.startup_sdos[{k}]"
        if not isinstance(s, dict) or not {"index", "subindex", "type", "value"} <= set(s):
            raise EthercatConfigError(f"{w} = {s!r} must have index, subindex, type, value")
        extra.append(sdo(_int(f"{w}.index", s["index"], 0, 0xFFFF), _int(f"{w}.subindex", s["subindex"], 0, 255),
                         s["type"], _int(f"{w}.value", s["value"]), s.get("description", "user start-up SDO")))
    return SlaveConfig(
        name=merged["name"], joint=merged["joint"], position=position,
        vendor_id=_int(f"{where}.vendor_id", merged["vendor_id"], 0, 0xFFFFFFFF),
        product_code=_int(f"{where}.product_code", merged["product_code"], 0, 0xFFFFFFFF),
        encoder_counts_per_rev=_int(f"{where}.encoder_counts_per_rev", merged["encoder_counts_per_rev"], 1),
        gear_ratio=_fraction(f"{where}.gear_ratio", merged.get("gear_ratio", 1)),
        direction=direction,
        home_offset_counts=_int(f"{where}.home_offset_counts", merged.get("home_offset_counts", 0),
                                INT32_MIN, -INT32_MIN - 1),
        following_error_window_counts=_int(f"{where}.following_error_window_counts",
                                           merged.get("following_error_window_counts", 0xFFFFFFFF), 1, 0xFFFFFFFF),
        rx_pdo=_pdo(f"{where}.rx_pdo", merged.get("rx_pdo", DEFAULT_RX_PDO), REQUIRED_RX_OBJECTS),
        tx_pdo=_pdo(f"{where}.tx_pdo", merged.get("tx_pdo", DEFAULT_TX_PDO), REQUIRED_TX_OBJECTS),
        extra_sdos=tuple(extra))


def _bus_timing(raw, period) -> dict:
    """The distributed-clock and timeout keys of a parsed ethercat.yaml, checked against the cycle
    ``period`` (s) and each other; ``EthercatConfig`` keyword arguments."""
    dc = raw.get("distributed_clocks", {}) or {}
    if not isinstance(dc, dict):
        raise EthercatConfigError(f"distributed_clocks = {dc!r} must be a mapping {{enabled, sync0_shift}}")
    dc_enabled = dc.get("enabled", True)
    if not isinstance(dc_enabled, bool):
        raise EthercatConfigError(f"distributed_clocks.enabled = {dc_enabled!r} must be true or false")
    shift = _float("distributed_clocks.sync0_shift", dc.get("sync0_shift", 0.0), 0.0)
    if shift >= period:
        raise EthercatConfigError(f"distributed_clocks.sync0_shift = {shift} s must be < cycle_period {period} s")
    receive_timeout = _float("receive_timeout", raw.get("receive_timeout", DEFAULT_RECEIVE_TIMEOUT_FRACTION * period),
                             0.0, low_open=True)
    if receive_timeout >= period:
        raise EthercatConfigError(f"receive_timeout = {receive_timeout} s must be < cycle_period {period} s")
    bus_timeout = _float("bus_timeout", raw.get("bus_timeout", DEFAULT_BUS_TIMEOUT), 0.0, high=1.0)
    if bus_timeout <= 2.0 * period:
        raise EthercatConfigError(f"bus_timeout = {bus_timeout} s must be > 2 cycle_period = {2.0 * period} s")
    sm_watchdog = _float("sm_watchdog", raw.get("sm_watchdog", DEFAULT_SM_WATCHDOG), 0.0, low_open=True,
                         high=MAX_SM_WATCHDOG)
    if sm_watchdog <= bus_timeout:
        raise EthercatConfigError(f"sm_watchdog = {sm_watchdog} s must be > bus_timeout = {bus_timeout} s: the "
                                  f"master's controlled stop must come before the drives' own watchdog stop")
    return dict(dc_enabled=dc_enabled, sync0_shift=shift, bus_timeout=bus_timeout, sm_watchdog=sm_watchdog,
                receive_timeout=receive_timeout)


def config_from_dict(raw: dict, interface: Optional[str] = None) -> EthercatConfig:
    """Validate a parsed ethercat.yaml; ``interface`` overrides the file's interface.

    Raises
    ------
    EthercatConfigError
        Naming the field, its value and the rule it breaks.
    """
    if not isinstance(raw, dict):
        raise EthercatConfigError(f"ethercat configuration must be a mapping, got {type(raw).__name__}")
    unknown = set(raw) - _TOP_KEYS
    if unknown:
        raise EthercatConfigError(f"unknown keys {sorted(unknown)}; allowed: {sorted(_TOP_KEYS)}")
    interface = interface if interface is not None else raw.get("interface")
    if not isinstance(interface, str) or not interface:
        raise EthercatConfigError(f"interface = {interface!r} must be a network interface name")
    period = _float("cycle_period", raw.get("cycle_period", DEFAULT_CYCLE_PERIOD), 1e-5, high=0.1)
    interpolation_time_period(period)
    timing = _bus_timing(raw, period)
    defaults = raw.get("drive_defaults", {}) or {}
    if not isinstance(defaults, dict) or set(defaults) - _SLAVE_KEYS:
        raise EthercatConfigError(f"drive_defaults keys {sorted(defaults) if isinstance(defaults, dict) else defaults!r}"
                                  f" must be among {sorted(_SLAVE_KEYS)}")
    slaves_raw = raw.get("slaves")
    if not isinstance(slaves_raw, list) or not slaves_raw:
        raise EthercatConfigError(f"slaves = {slaves_raw!r} must be a non-empty list in bus order")
    slaves = tuple(_slave(k, s, defaults, period) for k, s in enumerate(slaves_raw))
    for key in ("name", "joint"):
        values = [getattr(s, key) for s in slaves]
        for k, v in enumerate(values):
            if values.index(v) != k:
                raise EthercatConfigError(f"slaves[{k}].{key} = '{v}' repeats slaves[{values.index(v)}].{key}")
    spin = _float("spin_margin", raw.get("spin_margin", DEFAULT_SPIN_MARGIN), 0.0)
    if spin >= period:
        raise EthercatConfigError(f"spin_margin = {spin} s must be < cycle_period {period} s")
    poll_receive = raw.get("poll_receive", True)
    if not isinstance(poll_receive, bool):
        raise EthercatConfigError(f"poll_receive = {poll_receive!r} must be true or false")
    return EthercatConfig(
        poll_receive=poll_receive,
        interface=interface, cycle_period=period, **timing,
        state_timeout=_float("state_timeout", raw.get("state_timeout", DEFAULT_STATE_TIMEOUT), 0.0, low_open=True),
        enable_timeout=_float("enable_timeout", raw.get("enable_timeout", DEFAULT_ENABLE_TIMEOUT), 0.0, low_open=True),
        encoder_frozen_cycles=_int("encoder_frozen_cycles",
                                   raw.get("encoder_frozen_cycles", DEFAULT_ENCODER_FROZEN_CYCLES), 2),
        encoder_frozen_min_counts=_int("encoder_frozen_min_counts",
                                       raw.get("encoder_frozen_min_counts", DEFAULT_ENCODER_FROZEN_MIN_COUNTS), 1),
        spin_margin=spin,
        realtime_priority=_int("realtime_priority", raw.get("realtime_priority", DEFAULT_REALTIME_PRIORITY), 0, 99),
        step_limit_margin=_float("step_limit_margin", raw.get("step_limit_margin", DEFAULT_STEP_LIMIT_MARGIN), 0.0),
        slaves=slaves)


def check_drives_cover(config: EthercatConfig, joint_names) -> None:
    """Every joint of the robot (``joint_names``, the planning group) has exactly one drive on the bus,
    and every drive moves a joint of the robot.

    Raises
    ------
    EthercatConfigError
        Naming the joint without a drive, or the slave whose joint the robot does not have.
    """
    driven = config.joint_names
    for name in joint_names:
        if name not in driven:
            raise EthercatConfigError(f"joint '{name}' of the robot has no drive: no slaves[].joint is '{name}' "
                                      f"(the slaves drive {list(driven)})")
    for k, slave in enumerate(config.slaves):
        if slave.joint not in joint_names:
            raise EthercatConfigError(f"slaves[{k}].joint = '{slave.joint}' is not a joint of the robot "
                                      f"{list(joint_names)}")


def load_config(path: str, interface: Optional[str] = None, joint_names=None) -> EthercatConfig:
    """Read and validate config/ethercat.yaml (see :func:`config_from_dict`); with ``joint_names`` (the
    robot's joints) also :func:`check_drives_cover`."""
    import yaml  # PyYAML; only needed when reading a file

    with open(path) as f:
        raw = yaml.safe_load(f)
    config = config_from_dict(raw, interface=interface)
    if joint_names is not None:
        check_drives_cover(config, tuple(joint_names))
    return config
