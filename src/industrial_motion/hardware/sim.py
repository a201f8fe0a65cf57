"""Simulated CSP drives (the servo model of :mod:`industrial_motion.hardware.servo_model`) played
from the setpoint buffer, one cycle per bus period, in a thread of their own.

The cycle loop only indexes the precomputed setpoint buffer.
"""
import os
import threading
import time

import numpy as np

from industrial_motion.errors import InvalidInput
from industrial_motion.hardware.buffer import SetpointBuffer
from industrial_motion.hardware.interface import (CycleStatistics, GapCounter, HardwareInterface, HardwareStatusData,
                                                  JointStateData, ResetResult, Setpoint)
from industrial_motion.hardware.servo_model import SimulatedDrives

#: Cycles the loop may fall behind before it resynchronises instead of catching up. Catching up keeps
#: the cycle <-> time mapping of the stamps exact (the trajectory server schedules by it); a burst of
#: 1000 simulated cycles costs ~20-50 ms of CPU. Each resynchronisation counts as a deadline miss.
MAX_CATCH_UP_CYCLES = 1000
#: s. A wake-up of the simulated cycle later than this after the previous one is a fault (the
#: counterpart of the EtherCAT master's bus_timeout): the sim stops and holds until reset.
DEFAULT_STALL_TIMEOUT = 0.05
#: SCHED_FIFO priority of the simulated cycle thread when permitted (0: ordinary scheduling).
DEFAULT_REALTIME_PRIORITY = 70
#: CiA 402 state name reported for every simulated drive while the loop runs.
DRIVE_STATE_OPERATION_ENABLED = "OPERATION_ENABLED"
DRIVE_STATE_SWITCH_ON_DISABLED = "SWITCH_ON_DISABLED"


class SimulatedHardware(HardwareInterface):
    """Simulated hardware: :class:`SimulatedDrives` played from a :class:`SetpointBuffer`.

    Parameters
    ----------
    joint_names : sequence of str, length n
    period : float, s
        Bus cycle period.
    max_acceleration : (n,) array, rad/s^2
        Planning limits used by the buffer's underrun stop.
    servo : ServoModel
    initial_position : (n,) array, rad
    clock : callable -> float, s
        Time source for the stamps (``rospy.get_time`` in the node, ``time.time`` by default).
        The cycle pacing always uses ``time.monotonic``.
    realtime_priority : int
        SCHED_FIFO priority of the cycle thread when permitted (0: ordinary scheduling).
    stall_timeout : float, s
        The loop waking up later than this after its previous wake-up is a fault: the buffer
        halts (synchronized stop, then hold) and chunks are refused until :meth:`reset`. Shorter
        stalls are caught up cycle by cycle (no row skipped) and counted in the status gaps.
        0 = off: every stall only pauses the simulated world (the sim_hardware node's default).
    """

    def __init__(self, joint_names, period, max_acceleration, servo, initial_position, clock=time.time,
                 realtime_priority=DEFAULT_REALTIME_PRIORITY, stall_timeout=DEFAULT_STALL_TIMEOUT):
        self._joint_names = tuple(joint_names)
        self._period = float(period)
        self._buffer = SetpointBuffer(self._joint_names, self._period, max_acceleration)
        self.drives = SimulatedDrives(servo, self._period, initial_position)
        self._clock = clock
        self._realtime_priority = int(realtime_priority)
        self._stall_timeout = float(stall_timeout)
        self._stall_request = 0.0
        self._fault = ""
        #: Linux TID of the cycle thread (CPU accounting, affinity), set when it runs.
        self.cycle_thread_native_id = None
        self._lock = threading.Lock()
        self._cycle = 0
        self._epoch = clock()  # stamp of cycle 0; stamp(c) = epoch + c * period
        self._last_setpoint = None
        self._stats = CycleStatistics(self._period)
        self._gaps = GapCounter()
        self._thread = None
        self._running = threading.Event()
        self._state = self._snapshot()

    # ---------------------------------------------------------------- contract
    @property
    def joint_names(self):
        return self._joint_names

    @property
    def period(self):
        return self._period

    @property
    def setpoint_buffer(self):
        return self._buffer

    def stamp_of(self, cycle):
        """Nominal time of ``cycle`` on the clock given at construction, s."""
        return self._epoch + cycle * self._period

    def read(self):
        with self._lock:
            return self._state

    def write(self, setpoint: Setpoint):
        self.drives.write(setpoint.position, setpoint.velocity)
        self._last_setpoint = setpoint

    def status(self):
        with self._lock:
            state = self._state  # the last completed cycle: its measurement and its number go together
            cycle = state.cycle
            sp = self._last_setpoint
        mean, p99, pmax, jitter = self._stats.summary()
        running = self._running.is_set()
        drive_state = DRIVE_STATE_OPERATION_ENABLED if running else DRIVE_STATE_SWITCH_ON_DISABLED
        n = len(self._joint_names)
        return HardwareStatusData(
            stamp=state.stamp, hardware="sim", cycle=cycle, period=self._period,
            buffer_depth=self._buffer.depth(cycle), trajectory_id=0 if sp is None else sp.trajectory_id,
            moving=False if sp is None else sp.moving, underrun=self._buffer.underrun,
            underrun_count=self._buffer.underrun_count, fault=bool(self._fault), fault_message=self._fault,
            joint_names=self._joint_names, position=tuple(float(v) for v in state.position),
            drive_states=(drive_state,) * n, drive_error_codes=(0,) * n,
            deadline_misses=self._stats.deadline_misses, cycle_period_mean=mean, cycle_period_p99=p99,
            cycle_period_max=pmax, cycle_jitter_max=jitter, **self._buffer.status_fields(),
            **self._gaps.status_fields())

    def inject_stall(self, seconds):
        """Let the cycle loop sleep ``seconds`` once: a host stall on purpose (tests, benches)."""
        if not (np.isfinite(seconds) and 0.0 < seconds <= 1.0):
            raise InvalidInput(f"inject_stall seconds = {seconds} must be in (0, 1] s")
        self._stall_request = float(seconds)

    @property
    def fault(self) -> str:
        """Message of the latched fault ("" when none)."""
        return self._fault

    def reset(self) -> ResetResult:
        """Clear a latched stall fault; the drives hold where they stopped and chunks are accepted."""
        if not self._fault:
            return ResetResult(True, "no fault; holding")
        message, self._fault = self._fault, ""
        self._buffer.resume()
        return ResetResult(True, f"fault cleared ({message}); holding the actual position")

    def cycle_periods_since(self, cycle):
        """Start-to-start periods of the executed cycles from index ``cycle`` on, as measured by the
        timer loop on ``time.monotonic`` (see :meth:`HardwareInterface.cycle_periods_since`). Cycles
        a catch-up burst runs back to back show as short periods after one long one. The last
        :data:`~industrial_motion.hardware.interface.CYCLE_STATISTICS_WINDOW` periods are kept."""
        return self._stats.periods_since(cycle)

    def start(self):
        if self._thread is not None:
            return
        self._epoch = self._clock() - self._cycle * self._period
        self._running.set()
        self._thread = threading.Thread(target=self._run, name="sim_hardware_cycle", daemon=True)
        self._thread.start()
        self.cycle_thread_native_id = self._thread.native_id  # known once start() returned

    def stop(self):
        self._running.clear()
        if self._thread is not None:
            self._thread.join()
            self._thread = None

    # ---------------------------------------------------------------- cycle loop
    def run_cycle(self):
        """One bus cycle: drives step, measured state latched, next setpoint played and written."""
        self.drives.step()
        with self._lock:
            self._cycle += 1
            cycle = self._cycle
        sp = self._buffer.next_setpoint(cycle, self.drives.position, self.drives.velocity)
        self.write(sp)
        state = self._snapshot()
        with self._lock:
            self._state = state
        sink = self.state_sink
        if sink is not None:
            sink.write(state)

    def _snapshot(self):
        return JointStateData(self.stamp_of(self._cycle), self._cycle, self._joint_names,
                              self.drives.position.copy(), self.drives.velocity.copy(),
                              np.zeros_like(self.drives.position))

    def _run(self):
        if self._realtime_priority > 0:
            try:
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self._realtime_priority))
            except OSError:
                pass  # ordinary scheduling: the sim is only later, never wrong
        next_time = time.monotonic()
        last_wake = next_time
        while self._running.is_set():
            stall, self._stall_request = self._stall_request, 0.0
            if stall:
                time.sleep(stall)  # injected host stall (inject_stall)
            now = time.monotonic()
            if 0.0 < self._stall_timeout < now - last_wake and not self._fault:
                self._fault = (f"sim: no cycle for {(now - last_wake) * 1e3:.1f} ms > stall_timeout "
                               f"{self._stall_timeout * 1e3:.1f} ms; stopped, holding until reset [cycle {self._cycle}]")
                self._buffer.halt()
            last_wake = now
            behind = int((now - next_time) / self._period)
            if behind > MAX_CATCH_UP_CYCLES:
                # The process was descheduled for long: resynchronise (the sim's clock then lags).
                self._stats.deadline_misses += 1
                next_time = now
                with self._lock:
                    self._epoch = self._clock() - self._cycle * self._period
            while next_time <= now:
                tick = time.monotonic()
                self._stats.tick(tick)
                self._gaps.record(tick)
                self.run_cycle()
                next_time += self._period
            time.sleep(max(0.0, next_time - time.monotonic()))
