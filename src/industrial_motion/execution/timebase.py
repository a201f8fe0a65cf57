"""One time base: the hardware's bus cycle, and where the executor's rows were really played.

The executor writes rows for *stream cycles* (``SetpointChunk.first_cycle`` + row index). The
hardware plays them at *bus cycles*: the same number plus the buffer's cycle offset, which grows
when a chunk that starts a motion from rest arrives late (a late start is delayed, never cut).
The hardware reports, for each trajectory it started, the stream cycle asked for and the bus
cycle its first row was played at (``HardwareStatus.started_*``). :class:`StreamClock` turns
those into the stream cycle the hardware is playing at a bus cycle, so schedules, samples and
tolerance checks all run on the cycles the hardware played.
"""
from dataclasses import dataclass
from typing import Dict, List

#: Starts and offset changes remembered (the hardware reports the last few; older ones are never asked for).
STARTS_KEPT = 64


@dataclass(frozen=True)
class PlayedCycle:
    """The stream cycle played at a bus cycle, and whether the hardware confirmed it.

    ``confirmed`` is False while the row's trajectory was sent but its start not yet reported:
    the hardware may still hold before it (a delayed start), so the row cannot be checked.
    """

    stream_cycle: int
    confirmed: bool


class StreamClock:
    """Bus cycle <-> stream cycle from the starts and cycle offsets the hardware reported."""

    def __init__(self):
        self._starts: Dict[int, tuple] = {}   # trajectory id -> (first stream cycle, played bus cycle)
        self._changes: List[tuple] = []       # (bus cycle, offset from it on), increasing bus cycles
        self.offset = 0                       # cycles, bus - stream of rows written now

    def _change(self, bus_cycle, offset):
        """The offset is ``offset`` from ``bus_cycle`` on (kept sorted; a later report wins)."""
        while self._changes and self._changes[-1][0] >= bus_cycle:
            self._changes.pop()
        self._changes.append((int(bus_cycle), int(offset)))
        del self._changes[:-STARTS_KEPT]
        self.offset = int(offset)

    def record_start(self, trajectory_id, first_cycle, played_cycle):
        """Take one reported start (repeats are ignored)."""
        trajectory_id, first_cycle, played_cycle = int(trajectory_id), int(first_cycle), int(played_cycle)
        if trajectory_id == 0 or trajectory_id in self._starts:
            return
        self._starts[trajectory_id] = (first_cycle, played_cycle)
        if len(self._starts) > STARTS_KEPT:
            del self._starts[min(self._starts, key=lambda k: self._starts[k][1])]
        if not self._changes or played_cycle >= self._changes[-1][0]:
            self._change(played_cycle, played_cycle - first_cycle)

    def record_offset(self, bus_cycle, offset):
        """The hardware's cycle offset at ``bus_cycle`` (HardwareStatus.cycle_offset, after its starts).

        The buffer may also change its offset without a start (it returns to 0 when a chunk at
        rest arrives on time); that happens while holding still, so its exact cycle does not matter.
        """
        if int(offset) != self.offset:
            self._change(bus_cycle, offset)

    def started(self, trajectory_id) -> bool:
        """True once the hardware reported the start of ``trajectory_id``."""
        return int(trajectory_id) in self._starts

    def stream_now(self, bus_cycle) -> int:
        """Stream cycle that corresponds to ``bus_cycle`` for rows written now (latest offset)."""
        return int(bus_cycle) - self.offset

    def _offset_at(self, bus_cycle):
        for cycle, offset in reversed(self._changes):
            if cycle <= bus_cycle:
                return offset
        return self._changes[0][1] if self._changes else 0

    def played(self, bus_cycle, trajectory_of_row) -> PlayedCycle:
        """Stream cycle the hardware played at ``bus_cycle``.

        ``trajectory_of_row(stream_cycle) -> trajectory id`` reads the executor's rows. The offset
        is the one in force at ``bus_cycle``; a row of a trajectory whose start was played later
        means the hardware still held before it (its first stream cycle - 1); a row of a
        trajectory not reported yet is unconfirmed.
        """
        bus_cycle = int(bus_cycle)
        stream = bus_cycle - self._offset_at(bus_cycle)
        tid = int(trajectory_of_row(stream))
        if tid == 0:
            return PlayedCycle(stream, True)
        if tid not in self._starts:
            return PlayedCycle(stream, False)
        first_asked, played = self._starts[tid]
        if played > bus_cycle:
            return PlayedCycle(min(stream, first_asked - 1), True)
        return PlayedCycle(stream, True)
