"""Fresh or late: the age of a process-data reply, judged by the distributed clock it carries.

With distributed clocks, SOEM appends to every process-data frame an FRMW of the reference clock's
system time (ESC register 0x0910, ETG.1000.4 clause 9.2); the reply therefore tells when it passed
the reference slave. SOEM matches a reply to its request by the frame index alone, and hands out
16 indices in turn, so a reply that comes back late enough carries the index of a *newer* request
and is taken for its answer: inputs from the past, with the right working counter. A real wire never
delays a frame that long; a host that takes the CPU away from the link (a VM's stolen vCPU, the
virtual drives' process descheduled) can.

:class:`ReplyAgeFilter` keeps the largest ``dc_time - received`` seen (the offset between the DC
clock and the master's monotonic clock, measured on the freshest replies) and calls a reply late
when its own offset falls more than ``tolerance`` below it. Errors of the estimate only make it
more lenient: a reply stamped late by the master itself (the thread was preempted after the
receive) looks older and is at worst counted as one lost frame. The estimate decays by ``drift``
per reply, far above any crystal drift (100 ppm = 0.1 us per 1 ms cycle), so it follows the clock.
"""
from typing import Optional

#: ns. Replies whose DC time lags the freshest replies' by more than this are late (not used).
#: Above a receive timeout plus a GIL switch interval (0.7 + 5 ms), below the lateness at which a
#: SOEM frame index is reused at a 1 kHz cycle with supervisor traffic (about 8-16 ms).
DEFAULT_TOLERANCE_NS = 6_000_000
#: ns per reply by which the offset estimate decays (clock drift allowance).
DEFAULT_DRIFT_NS = 1_000
#: Consecutive late replies after which the offset is learnt again from the current ones: a step of
#: the DC time (seen once under heavy load during bring-up: every reply 6+ ms "late" for 200 ms) must
#: not turn a healthy bus into a fault. Two rounds of SOEM's 16 frame indices: a run of aliased
#: replies after a host stall is shorter (the virtual drives drop frames older than 20 ms).
DEFAULT_RELEARN_AFTER = 32


class ReplyAgeFilter:
    """Judge process-data replies fresh or late by their DC time (module docstring)."""

    def __init__(self, tolerance_ns: int = DEFAULT_TOLERANCE_NS, drift_ns: int = DEFAULT_DRIFT_NS,
                 relearn_after: int = DEFAULT_RELEARN_AFTER):
        if tolerance_ns <= 0 or drift_ns < 0 or relearn_after < 1:
            raise ValueError(f"tolerance_ns = {tolerance_ns} must be > 0, drift_ns = {drift_ns} >= 0 and "
                             f"relearn_after = {relearn_after} >= 1")
        self.tolerance_ns = int(tolerance_ns)
        self.drift_ns = int(drift_ns)
        self.relearn_after = int(relearn_after)
        self._offset: Optional[int] = None
        self._streak = 0
        self.late = 0  # replies judged late since start
        self.relearned = 0  # times the offset was learnt again after relearn_after late replies

    def reset(self) -> None:
        """Forget the clock offset (after bring-up or a reconfiguration of the reference clock)."""
        self._offset = None

    def fresh(self, dc_time_ns: int, received_ns: int) -> bool:
        """True if the reply whose DC time is ``dc_time_ns`` (ns, reference clock) and which the
        master received at ``received_ns`` (ns, its monotonic clock) is fresh; counts late ones."""
        offset = int(dc_time_ns) - int(received_ns)
        if self._offset is None or offset >= self._offset:
            self._offset = offset
            self._streak = 0
            return True
        self._offset -= self.drift_ns
        if offset >= self._offset - self.tolerance_ns:
            self._streak = 0
            return True
        self._streak += 1
        if self._streak >= self.relearn_after:  # the clock stepped: learn it again from this reply
            self._offset, self._streak = offset, 0
            self.relearned += 1
            return True
        self.late += 1
        return False
