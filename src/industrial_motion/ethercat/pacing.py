"""Pacing and timing of the master's cycle thread: absolute-deadline sleeps
(``clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)``) and the ring buffer of cycle start times, round
trips and work the period statistics are computed from (lock-free towards the cycle thread).
"""
import ctypes
import ctypes.util
import sys
import time
from dataclasses import dataclass

import numpy as np

from industrial_motion.hardware.interface import CyclePeriodsData, periods_from_ring

#: Number of cycle start times kept for the period statistics (ring buffer).
TIMING_WINDOW = 1 << 17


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


class AbsoluteSleeper:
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


class CycleTiming:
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
