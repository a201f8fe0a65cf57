"""EtherCAT master on pysoem (SOEM): the :class:`~industrial_motion.hardware.interface.HardwareInterface`
of the bridge, wiring bring-up, the cycle thread, the per-cycle logic and the supervisor.

* :mod:`~industrial_motion.ethercat.bringup`: NIC, config_init, identities, PRE-OP -> SAFE-OP hook
  (start-up SDOs, SM watchdog, SYNC0), config_map, process-image check, AL state transitions;
* this module: the cycle thread (absolute deadlines with ``clock_nanosleep(TIMER_ABSTIME)``,
  SCHED_FIFO when permitted, the DC PI loop of SOEM red_test), which sends the outputs prepared in
  the previous cycle at the deadline, receives (GIL released), decodes the process image and hands
  it to the per-cycle logic; the public API (start, stop, read, write, status, reset, timing);
* :mod:`~industrial_motion.ethercat.cycle`: the pure per-cycle step (working counter, bus health by
  time, CiA 402 enable / play / checks / stop ramp); it never raises: faults are records;
* :mod:`~industrial_motion.ethercat.supervisor`: diagnosis (AL state, AL status code, 0x603F) and
  recovery (SOEM ``ecatcheck``) in a thread of its own, which sends commands to the cycle.

Order of :meth:`EthercatMaster.start`: bus to SAFE-OP; the cycle thread starts with disabled outputs
(controlword 0, target = actual); OP is requested only then, so every slave sees valid outputs
before its SM watchdog runs; then the CiA 402 enable of every drive from whatever state it is in
(fault reset on a rising edge of controlword bit 7), target = actual until OPERATION_ENABLED: no
drive ever jumps at start.
"""
import collections
import gc
import logging
import math
import os
import queue
import sys
import threading
import time
from typing import Optional, Tuple

import numpy as np

from industrial_motion.errors import InvalidInput
from industrial_motion.ethercat import cia402
from industrial_motion.ethercat.bringup import (BringUpError, DriveIo, close_bus, configure_to_safeop,
                                                drain_packet_sockets, make_packet_sockets_nonblocking, open_bus,
                                                packet_sockets, request_op)
from industrial_motion.ethercat.cia402 import DriveState
from industrial_motion.ethercat.config import EthercatConfig
from industrial_motion.ethercat.counts import wrap_int32
from industrial_motion.ethercat.cycle import Cycle, CycleCommand, CycleInputs, CycleMode
from industrial_motion.ethercat.faults import EC_NOFRAME, BusFault, BusHealth
from industrial_motion.ethercat.pacing import AbsoluteSleeper, CycleTiming, CycleTimingSummary
from industrial_motion.ethercat.supervisor import RECOVERY_TIMEOUT, Supervisor
from industrial_motion.hardware.buffer import SetpointBuffer
from industrial_motion.hardware.interface import (CyclePeriodsData, HardwareInterface, HardwareStatusData,
                                                  JointStateData, ResetResult, Setpoint)
from industrial_motion.model.limits import JointLimits

# ---------------------------------------------------------------- named constants
#: s. Python's GIL switch interval while the master runs: bounds how long another thread of
#: the process can keep the cycle thread waiting for the GIL (default 5 ms is far too long).
GIL_SWITCH_INTERVAL = 100e-6
#: Fraction of a period a cycle may start late before it counts as a deadline miss.
DEADLINE_MISS_LATENESS = 0.5
#: Cycles the period statistics of :meth:`EthercatMaster.status` cover, and how often (s) they
#: are recomputed (status() runs at 100 Hz in the node; the statistics need not).
STATUS_TIMING_WINDOW = 2000
STATUS_TIMING_REFRESH = 0.5
#: DC: gains of SOEM red_test's ``ec_sync`` PI loop that aligns the master cycle with the
#: reference clock (proportional divisor, integral divisor), and the largest correction per
#: cycle as a fraction of the period.
DC_SYNC_P_DIVISOR = 100
DC_SYNC_I_DIVISOR = 20
DC_SYNC_MAX_CORRECTION = 0.05
#: Faults kept by :attr:`EthercatMaster.faults` (every one the cycle raised, not only the latched one).
FAULT_HISTORY = 100
#: s. Poll period of the waits of bring-up (first valid process data, drives enabled).
BRING_UP_POLL_PERIOD = 0.005

_LOG = logging.getLogger(__name__)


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
        self._io = [DriveIo(s) for s in config.slaves]
        self._velocity_mapped = all(io.velocity is not None for io in self._io)
        self._input_plan = []   # per slave: (pysoem slave, unpack, field positions), set at bring-up
        self._output_plan = []
        self._buffer = SetpointBuffer(config.joint_names, config.cycle_period, limits.max_acceleration)
        self._clock = clock
        self._epoch = clock()
        self._period_ns = config.cycle_period_ns
        self._receive_timeout_us = max(1, int(config.receive_timeout * 1e6))
        self._bus = None
        self._timing = CycleTiming(self._period_ns)
        self._stall_request = 0.0               # s, injected stall the cycle thread sleeps once
        self.stalls_taken = 0                   # injected stalls the cycle thread has slept (tests wait on it)
        self._sleeper = AbsoluteSleeper()
        self._health = BusHealth(n)
        self._cycle_logic = Cycle(config, limits, self._buffer, [io.mode_display is not None for io in self._io])
        self._commands: "queue.SimpleQueue" = queue.SimpleQueue()  # (CycleCommand, Event) for the cycle
        self._supervisor = Supervisor(config, self._io, self._health, self._cycle_logic, self._send)
        self._running = False
        self._cycle_thread = None
        self._disabled = threading.Event()      # set by the cycle: every drive de-energised (stop)
        self._faults = collections.deque(maxlen=FAULT_HISTORY)  # every fault the cycle raised, oldest first
        self._realtime = "not started"
        self._receive_polling = False
        self._drain_sockets = []
        self.drained_frames = 0     # late replies dropped from SOEM's socket after a reply from the past
        self.cycle_thread_native_id = None      # Linux TID of the cycle thread (CPU accounting)
        self._status_timing = None
        self._status_timing_time = 0.0
        self._deadline_misses = 0               # written by the cycle thread only
        self._counter_base = (0, 0)             # (deadline misses, lost frames) at reset_timing
        self._dc_integral = 0
        self._dc_offset_ns = 0
        self._dc_last = 0
        self._state_lock = threading.Lock()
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

    @property
    def lost_frames(self) -> int:
        """Cycles without valid process data since start (or :meth:`reset_timing`)."""
        return self._cycle_logic.state.lost_frames - self._counter_base[1]

    @property
    def deadline_misses(self) -> int:
        """Cycles that started more than :data:`DEADLINE_MISS_LATENESS` periods late."""
        return self._deadline_misses - self._counter_base[0]

    def inject_stall(self, seconds) -> None:
        """Let the cycle thread sleep ``seconds`` once before its next exchange: a host stall of
        the cyclic path, on purpose (tests and benches of the bus-timeout rule); :attr:`stalls_taken`
        counts the stalls slept."""
        if not (math.isfinite(seconds) and 0.0 < seconds <= 1.0):
            raise InvalidInput(f"inject_stall seconds = {seconds} must be in (0, 1] s")
        self._stall_request = float(seconds)

    def read(self) -> JointStateData:
        with self._state_lock:
            return self._state

    def write(self, setpoint: Setpoint) -> None:
        """Stage ``setpoint`` as the targets sent at the next deadline (cycle thread only)."""
        self._cycle_logic.write(setpoint)

    def status(self) -> HardwareStatusData:
        fault, al_states, al_codes = self._health.snapshot()
        with self._state_lock:
            state = self._state
        cycle = state.cycle  # with its stamp: the last cycle with valid process data
        logic = self._cycle_logic
        cs = logic.state
        sp = cs.last_setpoint
        now = time.monotonic()
        t = self._status_timing
        if t is None or now - self._status_timing_time > STATUS_TIMING_REFRESH:
            # a percentile is one C call that keeps the GIL: computed at most every refresh period
            t = self._status_timing = self.timing(STATUS_TIMING_WINDOW)
            self._status_timing_time = now
        return HardwareStatusData(
            stamp=state.stamp, hardware="ethercat", cycle=cycle, period=self.config.cycle_period,
            buffer_depth=self._buffer.depth(cycle), trajectory_id=0 if sp is None else sp.trajectory_id,
            moving=bool(sp is not None and sp.moving and cs.mode is CycleMode.RUNNING),
            underrun=self._buffer.underrun, underrun_count=self._buffer.underrun_count,
            fault=fault is not None, fault_message="" if fault is None else fault.message(),
            joint_names=self.joint_names, position=tuple(float(v) for v in state.position),
            drive_states=tuple(s.value for s in cs.states),
            drive_error_codes=tuple(int(c) for c in cs.error_codes),
            slave_al_states=al_states, slave_al_status_codes=al_codes,
            lost_frames=self.lost_frames, deadline_misses=self.deadline_misses,
            cycle_period_mean=t.mean, cycle_period_p99=t.p99, cycle_period_max=t.max, cycle_jitter_max=t.jitter_max,
            **self._buffer.status_fields(), **logic.gaps.status_fields())

    @property
    def fault(self) -> Optional[BusFault]:
        """The latched fault that stopped the motion (completed by the supervisor's diagnosis)."""
        return self._health.fault

    @property
    def faults(self) -> Tuple[BusFault, ...]:
        """Every fault the cycle raised since start (the last :data:`FAULT_HISTORY`), oldest first;
        :attr:`fault` is the latched one that stopped the motion."""
        return tuple(self._faults)

    @property
    def late_replies(self) -> int:
        """Process-data replies with the right working counter that were not used because their DC
        time showed them late (a reused frame index; :mod:`.reply_age`); counted in lost_frames too."""
        return self._cycle_logic.reply_age.late

    @property
    def aliased_replies(self) -> int:
        """Process-data replies that echoed the outputs of another request (a reused frame index; see
        :meth:`_restore_outputs`): not used, counted in lost_frames too."""
        return self._cycle_logic.state.aliased_replies

    @property
    def operational(self) -> bool:
        """True while the cycle plays the setpoint buffer (all drives OPERATION_ENABLED, no fault)."""
        return self._cycle_logic.state.mode is CycleMode.RUNNING

    def timing(self, last=None) -> CycleTimingSummary:
        """Period statistics over the timing window (``pacing.TIMING_WINDOW`` cycles) or its ``last`` cycles."""
        p = self._timing.periods(last)
        if p.size == 0:
            return CycleTimingSummary(self._timing.count, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, self.deadline_misses,
                                      self.lost_frames)
        p50, p99, p999 = np.percentile(p, [50.0, 99.0, 99.9])
        return CycleTimingSummary(self._timing.count, float(p.mean()), float(p50), float(p99), float(p999),
                                  float(p.max()), float(np.max(np.abs(p - self.config.cycle_period))),
                                  self.deadline_misses, self.lost_frames)

    def cycle_periods_since(self, cycle) -> CyclePeriodsData:
        """Start-to-start periods of the executed cycles from index ``cycle`` on (see
        :meth:`HardwareInterface.cycle_periods_since`); the ring buffer keeps ``pacing.TIMING_WINDOW``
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
        self._counter_base = (self._deadline_misses, self._cycle_logic.state.lost_frames)

    # ================================================================ bring-up
    def start(self) -> None:
        """Bring the bus to OP and every drive to OPERATION_ENABLED, then keep cycling.

        Raises
        ------
        BringUpError, SlaveMismatch, ProcessImageMismatch
            Naming the slave, the object or state involved. The bus is closed again.
        """
        if self._running:
            return
        try:
            self._bring_up()
        except BaseException:
            self._shutdown_bus()
            raise

    def _bring_up(self):
        cfg = self.config
        bus, soem_sockets = open_bus(cfg)
        self._bus = bus
        configure_to_safeop(bus, cfg, self._io, self._health)
        logic = self._cycle_logic
        logic.expected_wkc = bus.expected_wkc
        self._input_plan = [(slave, io.tx_struct.unpack, io.sw, io.position, io.velocity, io.error_code,
                             io.mode_display) for slave, io in zip(bus.slaves, self._io)]
        self._output_plan = [(slave, io.rx_struct.pack, io.outputs, io.cw, io.target, io.velocity_offset)
                             for slave, io in zip(bus.slaves, self._io)]
        self._sent_outputs = [bytes(slave.output) for slave in bus.slaves]
        if cfg.poll_receive:  # for the cycle; configuration above kept SOEM's blocking receive
            self._receive_polling = make_packet_sockets_nonblocking(soem_sockets)
        self._drain_sockets = packet_sockets(soem_sockets)
        # Inputs of SAFE-OP are valid: start cycling with disabled outputs (controlword 0). No
        # cycle thread runs yet: its state is set here directly.
        logic.state.mode = CycleMode.SAFEOP
        logic.state.fault_reset_allowed = True
        self._running = True
        self._previous_switch_interval = sys.getswitchinterval()
        sys.setswitchinterval(GIL_SWITCH_INTERVAL)
        self._epoch = self._clock()
        self._cycle_thread = threading.Thread(target=self._cycle_loop, name="ethercat_cycle", daemon=True)
        self._cycle_thread.start()
        self._wait_measured(cfg.state_timeout)
        request_op(bus, cfg, self._health)
        self._send(CycleCommand.ENABLE)
        self._wait_enabled(cfg.enable_timeout)
        self._supervisor.start(bus)
        # A full (generation 2) garbage collection walks every object of the process with the GIL
        # held - milliseconds in a ROS node. Freezing what exists after bring-up keeps those
        # collections to the objects created since.
        gc.freeze()

    def _wait_measured(self, timeout):
        deadline = time.monotonic() + timeout
        while not self._cycle_logic.state.measured:
            if time.monotonic() > deadline:
                raise BringUpError(f"no valid process data within {timeout} s (working counter never reached "
                                   f"{self._cycle_logic.expected_wkc})")
            time.sleep(BRING_UP_POLL_PERIOD)

    def _wait_enabled(self, timeout):
        deadline = time.monotonic() + timeout
        cs = self._cycle_logic.state
        while cs.mode is not CycleMode.RUNNING:
            fault = self.fault
            if fault is not None:
                raise BringUpError(f"enable failed: {fault.message()}")
            if time.monotonic() > deadline:
                states, codes = cs.states, cs.error_codes
                k = next((i for i, st in enumerate(states) if st is not DriveState.OPERATION_ENABLED), 0)
                raise BringUpError(
                    f"{self.config.slaves[k].describe()} did not reach OPERATION_ENABLED within {timeout} s: "
                    f"CiA 402 state {states[k].value}, statusword 0x{cs.statusword[k]:04X}, 0x603F = "
                    f"0x{codes[k]:04X} ({cia402.error_code_text(codes[k])})")
            time.sleep(BRING_UP_POLL_PERIOD)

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
        limit = (RECOVERY_TIMEOUT + self.config.enable_timeout + 1.0) if timeout is None else timeout
        return self._supervisor.reset(limit)

    # ================================================================ shutdown
    def stop(self) -> None:
        """Disable every drive (DISABLE_OPERATION, then DISABLE_VOLTAGE) and wait until every
        statusword (CiA 402 0x6041) reads de-energised (at most ``enable_timeout``), then stop the
        threads, every slave to INIT, close."""
        if self._running and self._cycle_thread is not None and self._cycle_thread.is_alive():
            self._disabled.clear()
            self._send(CycleCommand.DISABLE)
            if not self._disabled.wait(self.config.enable_timeout):
                _LOG.warning("stop: drives still %s after %.1f s; closing the bus anyway",
                             [st.value for st in self._cycle_logic.state.states], self.config.enable_timeout)
        self._supervisor.stop()
        self._shutdown_bus()
        if hasattr(self, "_previous_switch_interval"):
            sys.setswitchinterval(self._previous_switch_interval)

    def _shutdown_bus(self):
        self._running = False
        thread, self._cycle_thread = self._cycle_thread, None
        if thread is not None and thread is not threading.current_thread():
            thread.join(timeout=2.0)  # the cycle must not send on a closed bus
        bus, self._bus = self._bus, None
        if bus is not None:
            close_bus(bus)
        for sock in self._drain_sockets:
            sock.close()
        self._drain_sockets = []

    # ================================================================ cycle thread
    def _send(self, command: CycleCommand) -> threading.Event:
        """Queue ``command`` for the cycle (any thread); the event is set once the cycle applied it."""
        applied = threading.Event()
        self._commands.put((command, applied))
        return applied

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
                self.stalls_taken += 1
            now = time.monotonic_ns()
            late = now - deadline
            if late > miss_ns:
                self._deadline_misses += 1
                if late >= period_ns:  # whole periods lost: back on the time grid (DC), one exchange
                    deadline += (late // period_ns) * period_ns
            self._timing.record(now)
            bus.send_processdata(release_gil=True)
            wkc = bus.receive_processdata(self._receive_timeout_us, release_gil=True)
            received = time.monotonic_ns()
            self._run_cycle(bus, wkc, received)
            self._timing.record_work(received - now, time.monotonic_ns() - received)
            deadline += period_ns + self._dc_correction(bus)

    def _run_cycle(self, bus, wkc, received_ns):
        """Commands, the cycle's step on the decoded inputs, then its faults and outputs."""
        logic = self._cycle_logic
        commands, applied = self._drain_commands()
        echoed = wkc == EC_NOFRAME or self._restore_outputs(bus)   # no frame back: the IOmap is untouched
        late_before = logic.reply_age.late
        try:
            result = logic.step(self._decode_inputs(wkc, received_ns, commands, bus, echoed))
        except Exception as exc:  # the cyclic path never throws: hold and report
            if CycleCommand.RESET in commands:
                self._health.clear()
            result = logic.internal_fault(exc)
        if not echoed or logic.reply_age.late != late_before:
            # a reply from the past: late replies queue in the socket; drop them, or every later cycle
            # takes the one its index matches, a whole round of indices old (drain_packet_sockets)
            self.drained_frames += drain_packet_sockets(self._drain_sockets)
        if result.fault_cleared:
            self._health.clear()
        for fault in result.faults:
            self._faults.append(fault)  # every fault, kept at once (deque append: thread-safe, O(1))
            latched = fault is result.latched
            if latched:
                self._health.latch(fault)
            self._supervisor.report(fault, latched)
        for event in applied:
            event.set()
        if result.outputs is not None:
            self._stage_outputs(result.outputs)
        if result.publish:
            self._publish_state(result.cycle)
        if result.disabled:
            self._disabled.set()

    def _drain_commands(self):
        """(commands, their events) sent since the last cycle; () when none (no allocation)."""
        if self._commands.empty():
            return (), ()
        items = []
        while True:
            try:
                items.append(self._commands.get_nowait())
            except queue.Empty:
                break
        return tuple(c for c, _ in items), [e for _, e in items]

    def _restore_outputs(self, bus) -> bool:
        """True when the output bytes in the process image are still the ones this cycle sent; else they
        are written back, and the reply answered another request.

        SOEM copies a whole LRW reply into the IOmap, its echo of the outputs included, and matches a reply
        to its request by the frame index alone: the late reply of an older request under a reused index
        leaves that request's outputs in the IOmap. A cycle that then resends the IOmap unchanged (no valid
        process data) would send an old target: a step back, then forward again, that a drive refuses as
        a reference limit (0x8612)."""
        echoed = True
        for k, slave in enumerate(bus.slaves):
            if slave.output != self._sent_outputs[k]:
                slave.output = self._sent_outputs[k]
                echoed = False
        return echoed

    def _decode_inputs(self, wkc, received_ns, commands, bus, echoed=True) -> CycleInputs:
        statuswords, raw, velocity, errors, modes = [], [], [], [], []
        for slave, unpack, sw, pos, vel, err, mode in self._input_plan:
            values = unpack(slave.input)
            statuswords.append(values[sw])
            raw.append(values[pos])
            if vel is not None:
                velocity.append(values[vel])
            errors.append(None if err is None else values[err])
            modes.append(None if mode is None else values[mode])
        return CycleInputs(received_ns * 1e-9, wkc, statuswords, raw, velocity if self._velocity_mapped else None,
                           errors, modes, commands, bus.dc_time if self.config.dc_enabled else None, echoed)

    def _stage_outputs(self, outputs):
        wire = wrap_int32(outputs.target_counts).tolist()
        feedforward = None
        controlword = outputs.controlword
        for k, (slave, pack, out, cw, target, velocity_offset) in enumerate(self._output_plan):
            out[cw] = controlword[k]
            out[target] = wire[k]
            if velocity_offset is not None:
                if feedforward is None:
                    feedforward = np.clip(np.rint(self._scaling.velocity_to_counts(outputs.velocity)),
                                          -(1 << 31), (1 << 31) - 1).astype(np.int64).tolist()
                out[velocity_offset] = feedforward[k]
            self._sent_outputs[k] = wire_bytes = pack(*out)
            slave.output = wire_bytes

    def _publish_state(self, cycle):
        cs = self._cycle_logic.state
        state = JointStateData(self._clock(), cycle, self.config.joint_names, cs.position, cs.velocity,
                               np.zeros(self._n))
        with self._state_lock:
            self._state = state
        sink = self.state_sink
        if sink is not None:
            sink.write(state)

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
