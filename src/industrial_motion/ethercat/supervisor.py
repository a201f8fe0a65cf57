"""The slow side of the EtherCAT master: fault diagnosis and recovery, in a thread of its own
(SOEM ``ecatcheck``), never in the cycle.

The cycle reports every fault it raises (:meth:`Supervisor.report`); the supervisor logs each one
and completes the latched fault with the AL state and AL status code of the slave (ETG.1000.6
registers 0x0130 / 0x0134) and the drive's 0x603F (by SDO when it is not in the process data),
naming the first slave not in OP for a bus fault without a slave. On :meth:`Supervisor.reset` it
brings every slave back to OP (acknowledge SAFE-OP+ERROR, request OP, reconfigure, recover lost
slaves) and then SENDS the cycle a :data:`CycleCommand.RESET`: the cycle state is written by the
cycle thread alone, which applies the command at the start of its next step.
"""
import logging
import os
import queue
import struct
import threading
import time
from dataclasses import replace

from industrial_motion.ethercat import cia402
from industrial_motion.ethercat.cia402 import DriveState
from industrial_motion.ethercat.cycle import Cycle, CycleCommand, CycleMode
from industrial_motion.ethercat.faults import (AL_ERROR_FLAG, AL_OP, AL_PREOP, AL_SAFEOP, BusFault, BusHealth,
                                               FaultCause, al_status_text)
from industrial_motion.hardware.interface import ResetResult

try:  # pysoem is a hard requirement of the master, but importing this module must not need it
    import pysoem
except ImportError:  # pragma: no cover - reported when the master is started
    pysoem = None

#: s. Supervisor poll period (SOEM ecatcheck uses 10 ms).
SUPERVISOR_PERIOD = 0.01
#: The supervisor thread runs SCHED_FIFO this much below the cycle thread's realtime_priority.
SUPERVISOR_PRIORITY_BELOW_CYCLE = 30
#: us. Timeout of the supervisor's slave reconfiguration / recovery (SOEM EC_TIMEOUTMON).
RECOVERY_TIMEOUT_US = 500
#: s. Time a reset may take to bring every slave back to OP.
RECOVERY_TIMEOUT = 3.0
#: s. Poll period of the wait for the drives to re-enable after a reset.
ENABLE_POLL_PERIOD = 0.005

_LOG = logging.getLogger(__name__)


class Supervisor:
    """Diagnosis and recovery thread of one :class:`~industrial_motion.ethercat.master.EthercatMaster`.

    Parameters
    ----------
    config : EthercatConfig
    io : list of DriveIo
        Process-image layouts (whether 0x603F is in the process data).
    health : BusHealth
        The latched fault and AL states shown by ``status()``.
    cycle : Cycle
        Read only (mode, drive states, 0x603F as last decoded).
    send : callable(CycleCommand) -> threading.Event
        Queues a command for the cycle; the event is set once the cycle applied it.
    """

    def __init__(self, config, io, health: BusHealth, cycle: Cycle, send):
        self.config = config
        self._io = io
        self._health = health
        self._cycle = cycle
        self._send = send
        self._bus = None
        self._faults: "queue.SimpleQueue[BusFault]" = queue.SimpleQueue()
        self._wake = threading.Event()
        self._reset_request = None             # (event, [result]) handed to the thread
        self._running = False
        self._thread = None

    def report(self, fault: BusFault, latched: bool) -> None:
        """Hand over a fault of the cycle (cycle thread; O(1)); a latched one wakes the thread."""
        self._faults.put(fault)
        if latched:
            self._wake.set()

    def start(self, bus) -> None:
        self._bus = bus
        self._running = True
        self._thread = threading.Thread(target=self._run, name="ethercat_supervisor", daemon=True)
        self._thread.start()

    def stop(self, timeout=2.0) -> None:
        self._running = False
        self._wake.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=timeout)
        self._thread = None
        self._bus = None

    def reset(self, timeout) -> ResetResult:
        """Ask the thread to recover (see the module docstring) and wait at most ``timeout`` s."""
        if not self._running:
            return ResetResult(False, "the master is not running")
        event, result = threading.Event(), []
        self._reset_request = (event, result)
        self._wake.set()
        if not event.wait(timeout):
            return ResetResult(False, f"reset did not finish within {timeout} s")
        return result[0]

    def _run(self):
        # Every thread that takes this interpreter's GIL must not be preempted by ordinary processes
        # while it holds it, or the cycle thread waits behind it: SCHED_FIFO, below the cycle.
        prio = self.config.realtime_priority
        if prio > SUPERVISOR_PRIORITY_BELOW_CYCLE:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(prio - SUPERVISOR_PRIORITY_BELOW_CYCLE))
            except OSError:
                pass  # ordinary scheduling: diagnosis and recovery only come later
        while self._running:
            self._wake.wait(SUPERVISOR_PERIOD)
            self._wake.clear()
            if not self._running:
                return
            new_faults = 0
            while True:
                try:
                    fault = self._faults.get_nowait()
                except queue.Empty:
                    break
                new_faults += 1
                _LOG.warning("EtherCAT fault: %s", fault.message())  # every one, not only the latched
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
        fault, bus = self._health.fault, self._bus
        if fault is None or bus is None:
            return
        self._health.read_al_states(bus)
        states, codes = self._health.al()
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
                fault = replace(fault, error_code=self._sdo_error_code(bus, k))
        self._health.diagnosed(fault)

    @staticmethod
    def _sdo_error_code(bus, k) -> int:
        slave = bus.slaves[k]
        try:
            return struct.unpack("<H", slave.sdo_read(cia402.ERROR_CODE, 0, 2)[:2])[0]
        except (pysoem.SdoError, pysoem.MailboxError, pysoem.WkcError, pysoem.PacketError, struct.error):
            return 0

    def _recover(self) -> ResetResult:
        failure = self._slaves_to_op()
        if failure is not None:
            return ResetResult(False, failure)
        # Bus OK: the cycle clears the fault, fault-resets and re-enables the drives with target = actual.
        cfg = self.config
        if not self._send(CycleCommand.RESET).wait(cfg.enable_timeout):
            return ResetResult(False, f"the cycle did not take the reset within {cfg.enable_timeout} s")
        deadline = time.monotonic() + cfg.enable_timeout
        state = self._cycle.state
        while state.mode is not CycleMode.RUNNING:
            fault = self._health.fault
            if fault is not None:
                return ResetResult(False, f"re-enable failed: {fault.message()}")
            if time.monotonic() > deadline:
                states = state.states
                k = next((i for i, st in enumerate(states) if st is not DriveState.OPERATION_ENABLED), 0)
                return ResetResult(False, f"{cfg.slaves[k].describe()} did not reach OPERATION_ENABLED: CiA 402 "
                                          f"state {states[k].value}, 0x603F = 0x{state.error_codes[k]:04X}")
            time.sleep(ENABLE_POLL_PERIOD)
        return ResetResult(True, "all slaves in OP, all drives OPERATION_ENABLED, holding the actual position")

    def _slaves_to_op(self):
        """SOEM simple_test.c ecatcheck until every slave is in OP; None, or why it failed."""
        bus, cfg = self._bus, self.config
        deadline = time.monotonic() + RECOVERY_TIMEOUT
        while True:
            self._health.read_al_states(bus)
            states, codes = self._health.al()
            not_op = [k for k, st in enumerate(states) if st != AL_OP]
            if not not_op:
                return None
            if time.monotonic() > deadline:
                k = not_op[0]
                return (f"{cfg.slaves[k].describe()} did not return to OP: AL state 0x{states[k]:02X}, "
                        f"AL status code 0x{codes[k]:04X} ({al_status_text(codes[k])})")
            for k in not_op:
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
