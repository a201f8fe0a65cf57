"""The per-cycle logic of the CiA 402 CSP master, as a pure step: decoded inputs in, outputs and
faults out. No socket, no thread, no clock of its own: :class:`Cycle` is driven by the master's
cycle thread (:mod:`~industrial_motion.ethercat.master`) and, in the unit tests, directly.

One :meth:`Cycle.step` per bus cycle, after the process-data frame came back (or the receive
timed out):

1. apply the commands other threads sent (:class:`CycleCommand`: enable, reset, disable): the
   cycle state is written by the cycle alone;
2. judge the working counter (SAFE-OP slaves do not count outputs: 2 less per slave) and bus
   health by time: no valid process data for ``bus_timeout`` s is a fault, shorter gaps are counted;
3. decode statuswords (CiA 402 0x6041), positions (0x6064, unwrapped from int32), velocities
   (0x606C), 0x603F and 0x6061;
4. by mode: SAFE-OP and ENABLING keep target = actual (no drive jumps at enable); RUNNING plays
   the next row of the :class:`SetpointBuffer` after checking it (joint limits, one-period step
   against the velocity limit) and the drives (state, encoder frozen); FAULTED ramps the enabled
   drives to rest within max_acceleration and holds; DISABLING sends DISABLE_OPERATION then
   DISABLE_VOLTAGE until every statusword reads de-energised.

The cycle counter is the clock of execution: it advances only on a cycle with valid process data
(or while a latched fault ramps), so after a gap the next row follows the last one sent.
"""
import enum
from dataclasses import dataclass
from typing import List, Optional, Sequence, Tuple

import numpy as np

from industrial_motion.ethercat import cia402
from industrial_motion.ethercat.cia402 import DriveState
from industrial_motion.ethercat.config import EthercatConfig
from industrial_motion.ethercat.counts import PositionUnwrapper
from industrial_motion.ethercat.faults import EC_NOFRAME, BusFault, FaultCause
from industrial_motion.ethercat.reply_age import ReplyAgeFilter
from industrial_motion.hardware.buffer import SetpointBuffer
from industrial_motion.hardware.interface import GapCounter, Setpoint
from industrial_motion.hardware.stop_ramp import SynchronizedStop
from industrial_motion.model.limits import LIMIT_TOLERANCE, JointLimits  # rad, float round-off of the interpolator

#: Cycles the master keeps target = actual after every drive reports OPERATION_ENABLED.
SETTLE_CYCLES_AFTER_ENABLE = 2
#: CiA 402 states without power on the motor: what the DISABLING mode waits for.
DE_ENERGISED_STATES = (DriveState.SWITCH_ON_DISABLED, DriveState.NOT_READY_TO_SWITCH_ON, DriveState.FAULT)


class CycleMode(enum.Enum):
    SAFEOP = 1      # slaves not yet OP: outputs disabled, target = actual
    ENABLING = 2    # CiA 402 enable sequence, target = actual
    RUNNING = 3     # playing the setpoint buffer
    FAULTED = 4     # fault latched: stop ramp then hold, no buffer
    DISABLING = 5   # shutting down


class CycleCommand(enum.Enum):
    """What another thread asks of the cycle; applied at the start of the next step."""

    ENABLE = 1      # bring-up: the slaves are in OP, run the CiA 402 enable sequence
    RESET = 2       # recovery: the bus is back in OP; clear the fault, fault-reset and re-enable
    DISABLE = 3     # stop: disable every drive


@dataclass(slots=True)
class CycleInputs:
    """One cycle's decoded process data (the image of the last frame; trusted only when valid).

    The three records of a step are built every cycle: slotted, not frozen (a frozen dataclass
    costs about eight times as much to build).

    Attributes
    ----------
    now : float
        s, monotonic time the frame came back (or the receive timed out).
    wkc : int
        Working counter of the exchange (:data:`EC_NOFRAME` when no frame came back).
    statusword, position : sequence of int
        Per drive: 0x6041, and 0x6064 in encoder counts (int32 on the wire).
    velocity : sequence of int or None
        0x606C in counts/s, None unless mapped for every drive.
    error_code, mode_display : sequence of int or None
        Per drive: 0x603F and 0x6061, None where not mapped.
    commands : tuple of CycleCommand
        Sent by other threads since the last step, oldest first.
    dc_time : int or None
        ns, the reference clock's system time the reply carries (ESC 0x0910); None without DC.
    outputs_echoed : bool
        The output bytes the reply carries back are those this cycle sent. An LRW reply echoes the
        request's outputs; one that echoes others answered another request (SOEM matches replies by
        frame index alone): its inputs are from the past, the frame counts as lost.
    """

    now: float
    wkc: int
    statusword: Sequence[int]
    position: Sequence[int]
    velocity: Optional[Sequence[int]] = None
    error_code: Sequence[Optional[int]] = ()
    mode_display: Sequence[Optional[int]] = ()
    commands: Tuple[CycleCommand, ...] = ()
    dc_time: Optional[int] = None
    outputs_echoed: bool = True


@dataclass(slots=True)
class CycleOutputs:
    """What to send at the next deadline: per drive controlword (0x6040), target position (0x607A,
    counts, not yet wrapped to int32) and the velocity feed-forward (rad/s, for 0x60B1)."""

    controlword: List[int]
    target_counts: np.ndarray
    velocity: np.ndarray


@dataclass(slots=True)
class CycleResult:
    """Of one step: ``outputs`` to stage (None: resend the last ones), the faults raised this
    cycle (``latched`` the one that stopped the motion, if it was raised now), whether the
    joint state is to be published (valid, measured inputs) and for which ``cycle``,
    ``fault_cleared`` (a RESET applied) and ``disabled`` (every drive de-energised)."""

    cycle: int
    outputs: Optional[CycleOutputs]
    faults: Tuple[BusFault, ...] = ()
    latched: Optional[BusFault] = None
    publish: bool = False
    fault_cleared: bool = False
    disabled: bool = False


@dataclass
class CycleState:
    """Everything the cycle remembers from one cycle to the next (n drives)."""

    n: int
    mode: CycleMode = CycleMode.SAFEOP
    cycle: int = 0
    lost_frames: int = 0
    aliased_replies: int = 0        # replies that echoed another request's outputs (counted in lost_frames too)
    bad_streak: int = 0             # consecutive cycles without valid process data
    last_valid: float = 0.0         # s, monotonic time of the last valid process data
    watched: bool = False           # bus health watched (ENABLING / RUNNING, no fault)
    fault_reset_allowed: bool = True
    settle: int = 0
    measured: bool = False
    fault: Optional[BusFault] = None   # the latched fault (first since start / reset)
    stop_ramp: Optional[SynchronizedStop] = None  # after a fault
    last_setpoint: Optional[Setpoint] = None
    unwrapper: PositionUnwrapper = None
    raw_position: np.ndarray = None     # counts, int32 as read
    counts: np.ndarray = None           # counts, unwrapped
    position: np.ndarray = None         # rad
    velocity: np.ndarray = None         # rad/s
    statusword: list = None
    states: list = None
    error_codes: list = None
    mode_display: list = None
    controlword: list = None
    command: np.ndarray = None          # rad, last commanded position
    command_velocity: np.ndarray = None  # rad/s
    target_counts: np.ndarray = None
    previous_target: np.ndarray = None
    frozen_cycles: np.ndarray = None    # cycles the target moved but the reading did not
    frozen_motion: np.ndarray = None    # counts the target moved meanwhile

    def __post_init__(self):
        n = self.n
        self.unwrapper = PositionUnwrapper(n)
        for name in ("raw_position", "counts", "target_counts", "previous_target", "frozen_cycles",
                     "frozen_motion"):
            setattr(self, name, np.zeros(n, dtype=np.int64))
        for name in ("position", "velocity", "command", "command_velocity"):
            setattr(self, name, np.zeros(n))
        self.statusword, self.error_codes, self.mode_display, self.controlword = [0] * n, [0] * n, [0] * n, [0] * n
        self.states = [DriveState.UNKNOWN] * n


class Cycle:
    """The master's per-cycle logic over a :class:`CycleState` (see the module docstring).

    Parameters
    ----------
    config : EthercatConfig
    limits : JointLimits
        In ``config.joint_names`` order.
    buffer : SetpointBuffer
        The rows played in RUNNING (written by other threads; thread-safe).
    has_mode_display : sequence of bool
        Per drive: 0x6061 is mapped (checked = CSP when the drives are enabled).
    expected_wkc : int
        Working counter of a cycle in which every slave read and wrote its process data.
    """

    def __init__(self, config: EthercatConfig, limits: JointLimits, buffer: SetpointBuffer,
                 has_mode_display: Sequence[bool], expected_wkc: int = 0):
        self.config = config
        self.limits = limits
        self.buffer = buffer
        self.n = len(config.slaves)
        self.has_mode_display = tuple(bool(h) for h in has_mode_display)
        self.expected_wkc = int(expected_wkc)
        self.scaling = config.scaling()
        self.step_limit = limits.max_velocity * config.cycle_period * (1.0 + config.step_limit_margin)
        self.upper = np.asarray(limits.upper, dtype=float) + LIMIT_TOLERANCE
        self.lower = np.asarray(limits.lower, dtype=float) - LIMIT_TOLERANCE
        self.gaps = GapCounter()
        self.reply_age = ReplyAgeFilter()   # late (index-aliased) replies are lost frames
        self.state = CycleState(self.n)
        self._new: List[BusFault] = []
        self._latched: Optional[BusFault] = None
        self._staged = False
        self._published = False
        self._disabled = False

    # ---------------------------------------------------------------- the step
    def step(self, inputs: CycleInputs) -> CycleResult:
        """One bus cycle (see the module docstring); never raises on bad process data."""
        s = self.state
        self._begin()
        cleared = False
        for command in inputs.commands:
            cleared |= self._apply(command)
        cycle = s.cycle
        if self._process(inputs):
            s.cycle += 1
        return self._result(cycle, cleared)

    def internal_fault(self, exc: BaseException) -> CycleResult:
        """Latch an exception of :meth:`step` as an INTERNAL fault (the cyclic path holds and reports)."""
        s = self.state
        self._begin()
        cycle = s.cycle
        self._raise(BusFault(cycle, FaultCause.INTERNAL, detail=f"{type(exc).__name__}: {exc}"))
        s.cycle += 1
        return self._result(cycle, False)

    def write(self, setpoint: Setpoint) -> None:
        """Stage ``setpoint`` as the targets of this cycle's outputs."""
        s = self.state
        s.command = np.asarray(setpoint.position, dtype=float)
        s.command_velocity = np.asarray(setpoint.velocity, dtype=float)
        s.target_counts = self.scaling.to_counts(setpoint.position)
        s.last_setpoint = setpoint

    def _begin(self):
        self._new.clear()
        self._latched = None
        self._staged = self._published = self._disabled = False

    def _result(self, cycle, cleared) -> CycleResult:
        s = self.state
        outputs = CycleOutputs(s.controlword, s.target_counts, s.command_velocity) if self._staged else None
        return CycleResult(cycle, outputs, tuple(self._new) if self._new else (), self._latched,
                           self._published, cleared, self._disabled)

    def _apply(self, command) -> bool:
        """Apply one command; True when it cleared the latched fault."""
        s = self.state
        if command is CycleCommand.ENABLE:
            s.mode = CycleMode.ENABLING
            return False
        if command is CycleCommand.DISABLE:
            s.mode = CycleMode.DISABLING
            return False
        s.bad_streak = 0
        s.fault_reset_allowed = True
        s.settle = 0
        s.mode = CycleMode.ENABLING
        s.fault = None
        return True

    def _process(self, inputs) -> bool:
        """Everything of one cycle after the frame came back (or not); True when the cycle counts.

        Bus health is judged by time (``config.bus_timeout``): a cycle without valid process data
        only counts (``lost_frames``); the fault comes when the last valid data is older than the
        timeout, or when valid data arrives after a longer gap (the drives went without setpoints
        that long). Gaps above 2 / 10 ms are counted by the gap counter either way.
        """
        s, n, timeout = self.state, self.n, self.config.bus_timeout
        mode, now = s.mode, inputs.now
        if mode is CycleMode.SAFEOP:
            # SAFE-OP slaves read inputs but ignore outputs: the working counter lacks 2 per slave.
            valid = inputs.wkc >= self.expected_wkc - 2 * n
        else:
            valid = inputs.wkc == self.expected_wkc
        if valid and not inputs.outputs_echoed:
            valid = False  # the reply of another request under a reused frame index: inputs from the past
            s.aliased_replies += 1
        if valid and inputs.dc_time is not None and not self.reply_age.fresh(inputs.dc_time, int(now * 1e9)):
            valid = False  # a late reply under a reused frame index: inputs from the past
        watched = mode in (CycleMode.RUNNING, CycleMode.ENABLING) and s.fault is None
        if watched and not s.watched:
            s.last_valid = now  # the timeout runs from the start of the watch (enable, reset)
        s.watched = watched
        silent = now - s.last_valid
        if not valid:
            s.lost_frames += 1
            s.bad_streak += 1
            if silent > timeout and watched:
                self._raise(self._working_counter_fault(inputs.wkc, silent))
            # Inputs of this cycle are not trusted: keep the last measurement. A latched fault keeps
            # ramping the drives that still receive outputs; otherwise outputs are resent unchanged.
            if s.mode is CycleMode.FAULTED and s.measured:
                self._faulted_step(s.states)
                self._staged = True
                return True
            # The unchanged target resent tells the drives to stand still (CSP): a stop ramp that
            # starts after this silence starts from rest at that target, not from the velocity of a
            # row the drives never got (else they would move on by v^2 / 2a after stopping).
            s.command_velocity = np.zeros(n)
            return False
        s.bad_streak = 0
        self.gaps.record(now)
        s.last_valid = now
        if silent > timeout and watched:
            self._raise(BusFault(s.cycle, FaultCause.PROCESS_DATA_TIMEOUT,
                                 detail=f"no valid process data for {silent * 1e3:.1f} ms "
                                        f"> bus_timeout {timeout * 1e3:.1f} ms"))
        self._decode(inputs)
        self._mode_step(mode)
        self._staged = self._published = True
        return True

    def _mode_step(self, mode):
        s, n = self.state, self.n
        states = s.states
        if mode is CycleMode.SAFEOP:
            s.target_counts = s.counts.copy()
            s.command = s.position.copy()
            s.command_velocity = np.zeros(n)
            s.controlword = [int(cia402.ControlCommand.DISABLE_VOLTAGE)] * n
        elif mode is CycleMode.ENABLING:
            self._enable_step(states)
        elif mode is CycleMode.RUNNING:
            self._running_step(states)
        elif mode is CycleMode.FAULTED:
            self._faulted_step(states)
        else:  # DISABLING
            s.controlword = [cia402.disable_controlword(st) for st in states]
            s.target_counts = s.counts.copy()
            if all(st in DE_ENERGISED_STATES for st in states):
                self._disabled = True

    def _decode(self, inputs):
        s = self.state
        decode = cia402.decode_state
        for k, code in enumerate(inputs.error_code):
            if code is not None:
                s.error_codes[k] = code
        for k, mode in enumerate(inputs.mode_display):
            if mode is not None:
                s.mode_display[k] = mode
        s.statusword = list(inputs.statusword)
        s.states = [decode(w) for w in s.statusword]
        s.raw_position = raw = np.array(inputs.position, dtype=np.int64)
        previous_counts = s.counts
        s.counts = s.unwrapper.update(raw)
        s.position = self.scaling.to_radians(s.counts)
        if inputs.velocity is not None and len(inputs.velocity) == self.n:
            s.velocity = self.scaling.velocity_to_radians(inputs.velocity)
        elif s.measured:
            s.velocity = (s.position - self.scaling.to_radians(previous_counts)) / self.config.cycle_period
        # encoder-frozen bookkeeping: consecutive cycles in which the target sent moved but the
        # reading did not, and the target motion summed over them (reset when the reading changes)
        unchanged = s.counts == previous_counts
        commanded = np.abs(s.target_counts - s.previous_target)
        s.previous_target = s.target_counts
        s.frozen_cycles = (s.frozen_cycles + (commanded > 0)) * unchanged
        s.frozen_motion = (s.frozen_motion + commanded) * unchanged
        s.measured = True

    # ---------------------------------------------------------------- modes
    def _enable_step(self, states):
        s, n = self.state, self.n
        reset = s.fault_reset_allowed
        s.controlword = [cia402.enable_controlword(states[k], s.controlword[k], reset) for k in range(n)]
        # Target follows the actual position until every drive is enabled (no jump at enable).
        s.target_counts = s.counts.copy()
        s.command = s.position.copy()
        s.command_velocity = np.zeros(n)
        s.frozen_cycles[:] = 0
        s.frozen_motion[:] = 0
        s.previous_target = s.counts.copy()
        if not all(st is DriveState.OPERATION_ENABLED for st in states):
            s.settle = 0
            return
        wrong_mode = [k for k in range(n) if self.has_mode_display[k]
                      and s.mode_display[k] != cia402.MODE_CYCLIC_SYNC_POSITION]
        if wrong_mode:
            k = wrong_mode[0]
            self._raise(self._drive_fault(k, FaultCause.DRIVE_DISABLED,
                                          f"0x6061 modes of operation display = {s.mode_display[k]}, "
                                          f"expected {cia402.MODE_CYCLIC_SYNC_POSITION} (CSP)"))
            return
        s.settle += 1
        if s.settle > SETTLE_CYCLES_AFTER_ENABLE:
            s.settle = 0
            s.fault_reset_allowed = False
            # Resume holding the ACTUAL position: replace whatever the buffer held by a hold
            # row and play it now, so the buffer's last setpoint is the actual position at rest.
            first = s.cycle + 1
            self.buffer.write_chunk(first, s.position[None, :], np.zeros((1, n)), 0, bus_timeline=True)
            s.last_setpoint = None
            self.write(self.buffer.next_setpoint(first, s.position, np.zeros(n)))
            s.controlword = [int(cia402.ControlCommand.ENABLE_OPERATION)] * n
            s.mode = CycleMode.RUNNING

    def _running_step(self, states):
        s, n, cfg = self.state, self.n, self.config
        for k in range(n):
            if states[k] is not DriveState.OPERATION_ENABLED:
                cause = (FaultCause.DRIVE_FAULT if states[k] in (DriveState.FAULT, DriveState.FAULT_REACTION_ACTIVE)
                         else FaultCause.DRIVE_DISABLED)
                self._raise(self._drive_fault(k, cause, f"CiA 402 state {states[k].value}, statusword "
                                                        f"0x{s.statusword[k]:04X}"))
                self._faulted_step(states)
                return
        frozen = (s.frozen_cycles >= cfg.encoder_frozen_cycles) & (s.frozen_motion >= cfg.encoder_frozen_min_counts)
        if frozen.any():
            k = int(np.argmax(frozen))
            self._raise(self._drive_fault(
                k, FaultCause.ENCODER_FROZEN,
                f"0x6064 stayed {int(s.raw_position[k])} counts for {int(s.frozen_cycles[k])} cycles while "
                f"the target moved {int(s.frozen_motion[k])} counts"))
            self._faulted_step(states)
            return
        sp = self.buffer.next_setpoint(s.cycle + 1, s.position, s.velocity)
        problem = self.check_setpoint(sp)
        if problem is not None:
            self._raise(problem)
            self._faulted_step(states)
            return
        self.write(sp)
        s.controlword = [int(cia402.ControlCommand.ENABLE_OPERATION)] * n

    def check_setpoint(self, sp: Setpoint) -> Optional[BusFault]:
        """Joint limits (a setpoint beyond a limit and moving further out) and the one-period
        step against the velocity limit. The buffer only holds finite values (it validates chunks)."""
        s, lim = self.state, self.limits
        p, last = sp.position, s.command
        outward = ((p > self.upper) & (p > last)) | ((p < self.lower) & (p < last))
        if outward.any():
            k = int(np.argmax(outward))
            return self._drive_fault(k, FaultCause.JOINT_LIMIT,
                                     f"setpoint {p[k]:.6f} rad outside [{lim.lower[k]:.6f}, {lim.upper[k]:.6f}] rad; "
                                     "the drives hold")
        step = np.abs(p - last)
        cycles = 1 if s.last_setpoint is None else max(1, sp.cycle - s.last_setpoint.cycle)
        too_far = step > self.step_limit * cycles
        if too_far.any():
            k = int(np.argmax(too_far))
            return self._drive_fault(
                k, FaultCause.STEP_LIMIT,
                f"step {step[k]:.6f} rad in {cycles} cycle(s) > {self.step_limit[k] * cycles:.6f} rad "
                f"(max_velocity {lim.max_velocity[k]} rad/s * {cycles} * {self.config.cycle_period} s); "
                "setpoint refused, the drives hold")
        return None

    def _stop_ramp_sample(self):
        """Position and velocity (rad, rad/s) of the stop ramp at this cycle: from the last command
        and its velocity (0 where it was beyond the step limit) to rest at max_acceleration."""
        s, period = self.state, self.config.cycle_period
        if s.stop_ramp is None:
            v0 = np.where(np.abs(s.command_velocity) * period <= self.step_limit, s.command_velocity, 0.0)
            s.stop_ramp = SynchronizedStop.plan(s.cycle, s.command, v0, self.limits.max_acceleration, period)
        return s.stop_ramp.sample(s.cycle + 1)

    def _faulted_step(self, states):
        """Latched fault: enabled drives ramp to rest within max_acceleration then hold; the others
        are disabled (DISABLE_VOLTAGE), so nothing re-enables before a RESET."""
        s, n = self.state, self.n
        position, velocity = self._stop_ramp_sample()
        enabled = np.array([st is DriveState.OPERATION_ENABLED for st in states])
        fault = s.fault
        untrusted = -1
        if fault is not None and fault.cause is FaultCause.ENCODER_FROZEN and 0 <= fault.slave < n:
            # Its position feedback cannot be trusted: a position loop closed on a frozen encoder runs
            # away. Quick stop (controlword 0x0002): the drive brakes on its own and switches its power
            # stage off (QUICK_STOP_ACTIVE -> SWITCH_ON_DISABLED); a RESET re-enables it at the actual position.
            untrusted = fault.slave
            enabled[untrusted] = False
        # Enabled drives: ramp; others: target = actual (no jump if they are re-enabled later).
        s.command = np.where(enabled, position, s.position)
        s.command_velocity = np.where(enabled, velocity, 0.0)
        s.target_counts = np.where(enabled, self.scaling.to_counts(position), s.counts)
        s.controlword = [int(cia402.ControlCommand.ENABLE_OPERATION) if enabled[k]
                         else int(cia402.ControlCommand.QUICK_STOP) if k == untrusted
                         and states[k] is DriveState.OPERATION_ENABLED
                         else cia402.disable_controlword(states[k]) for k in range(n)]

    # ---------------------------------------------------------------- faults
    def _raise(self, fault: BusFault):
        """Report ``fault``; the first since start / reset is latched: stop ramp, then hold."""
        s = self.state
        self._new.append(fault)
        if s.fault is None:
            s.fault = fault
            s.mode = CycleMode.FAULTED
            s.stop_ramp = None
            self._latched = fault

    def _drive_fault(self, k, cause, detail) -> BusFault:
        sc = self.config.slaves[k]
        return BusFault(self.state.cycle, cause, k, sc.name, sc.joint, error_code=int(self.state.error_codes[k]),
                        detail=detail)

    def _working_counter_fault(self, wkc, silent) -> BusFault:
        cfg, s, expected = self.config, self.state, self.expected_wkc
        window = (f"for {silent * 1e3:.1f} ms > bus_timeout {cfg.bus_timeout * 1e3:.1f} ms "
                  f"({s.bad_streak} consecutive cycles)")
        if wkc == EC_NOFRAME:
            return BusFault(s.cycle, FaultCause.NO_FRAME, detail=f"no process-data frame came back {window}")
        if wkc == expected:  # right working counter, but the reply was a late one
            return BusFault(s.cycle, FaultCause.NO_FRAME,
                            detail=f"only late process-data replies came back {window}: their DC time lags by more "
                                   f"than {self.reply_age.tolerance_ns * 1e-6:.0f} ms ({self.reply_age.late} late)")
        detail = f"working counter {wkc} != {expected} {window}"
        per_slave = expected // len(cfg.slaves) if expected % len(cfg.slaves) == 0 else 0
        if per_slave and 0 <= wkc < expected and wkc % per_slave == 0:
            # Line topology: slaves answer in order, so the first silent slave is at wkc / per_slave.
            k = wkc // per_slave
            sc = cfg.slaves[k]
            return BusFault(s.cycle, FaultCause.WORKING_COUNTER, k, sc.name, sc.joint,
                            detail=detail + f"; slaves from {k + 1} on do not process data")
        return BusFault(s.cycle, FaultCause.WORKING_COUNTER, detail=detail)
