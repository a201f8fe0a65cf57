"""BusHealth's AL state reads (ethercat/faults.py) against a scripted bus: a read whose values no AL status
register (ETG.1000.6 0x0130) can hold is repeated and never reaches status() (a garbled read once killed the
node's hardware/status publisher: bytes(0x1237) in HardwareStatus.slave_al_states)."""
from types import SimpleNamespace

import pytest

from industrial_motion.ethercat.faults import AL_ERROR_FLAG, AL_OP, AL_READ_ATTEMPTS, AL_SAFEOP, BusHealth, is_al_status


class ScriptedBus:
    """pysoem.Master stand-in: each read_state() sets the slaves' state / al_status to the next scripted read."""

    def __init__(self, reads):
        self.reads = list(reads)
        self.calls = 0
        self.slaves = [SimpleNamespace(state=0, al_status=0) for _ in self.reads[0]]

    def read_state(self):
        values = self.reads[min(self.calls, len(self.reads) - 1)]
        self.calls += 1
        for slave, (state, code) in zip(self.slaves, values):
            slave.state, slave.al_status = state, code
        return min(state & 0x0F for state, _ in values)


@pytest.mark.parametrize("value, valid", [(0x01, True), (0x02, True), (0x04, True), (0x08, True), (0x00, True),
                                          (AL_SAFEOP | AL_ERROR_FLAG, True), (0x1237, False), (0x37, False),
                                          (0x05, False), (0x0108, False), (-1, False)])
def test_is_al_status(value, valid):
    assert is_al_status(value) is valid


def test_a_garbled_read_is_repeated_and_the_good_one_kept():
    health = BusHealth(2)
    bus = ScriptedBus([[(0x1237, 0x3C), (AL_OP, 0)], [(AL_SAFEOP | AL_ERROR_FLAG, 0x1B), (AL_OP, 0)]])
    assert health.read_al_states(bus) == AL_SAFEOP
    assert bus.calls == 2 and health.garbled_reads == 1
    assert health.al() == ((AL_SAFEOP | AL_ERROR_FLAG, AL_OP), (0x1B, 0))


def test_a_slave_that_never_reads_valid_keeps_its_last_valid_state_and_code():
    health = BusHealth(2)
    health.read_al_states(ScriptedBus([[(AL_OP, 0), (AL_OP, 0)]]))
    bus = ScriptedBus([[(AL_OP, 0), (0x1237, 0x3C)]])
    assert health.read_al_states(bus) == AL_OP
    assert bus.calls == AL_READ_ATTEMPTS and health.garbled_reads == AL_READ_ATTEMPTS
    states, codes = health.al()
    assert states == (AL_OP, AL_OP) and codes == (0, 0)
    assert all(0 <= s <= 0xFF for s in states)      # fits HardwareStatus.slave_al_states (uint8[])


def test_a_clean_read_is_read_once():
    health = BusHealth(3)
    bus = ScriptedBus([[(AL_OP, 0)] * 3])
    assert health.read_al_states(bus) == AL_OP and bus.calls == 1 and health.garbled_reads == 0
