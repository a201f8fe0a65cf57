"""The hardware in a process of its own (hardware.process): the simulated drives behind the
boundary, state through shared memory, calls and chunks through the connection."""
import os
import time

import numpy as np
import pytest
from event_wait import wait_for

from industrial_motion.errors import InvalidInput
from industrial_motion.hardware.interface import SetpointChunkData
from industrial_motion.hardware.process import HardwareProcess, StateBlock
from industrial_motion.hardware.interface import JointStateData
from industrial_motion.hardware.servo_model import ServoModel

NAMES = ("a", "b", "c")
PERIOD = 0.001
AMAX = np.array([10.0, 5.0, 20.0])
SIM = "industrial_motion.hardware.sim:SimulatedHardware"


def sim_process(initial=np.zeros(3), **kwargs):
    servo = ServoModel.for_limits(np.full(3, 2.0), AMAX)
    return HardwareProcess(SIM, (NAMES, PERIOD, AMAX, servo, initial), kwargs)


def test_state_block_round_trip_and_none_before_the_first_write():
    owner = StateBlock(3)
    reader = StateBlock(3, name=owner.name)
    try:
        assert reader.read(NAMES) is None
        owner.write(JointStateData(12.5, 42, NAMES, np.array([1.0, 2, 3]), np.array([4.0, 5, 6]), np.zeros(3)))
        got = reader.read(NAMES)
        assert (got.cycle, got.stamp, got.joint_names) == (42, 12.5, NAMES)
        np.testing.assert_array_equal(got.position, [1, 2, 3])
        np.testing.assert_array_equal(got.velocity, [4, 5, 6])
    finally:
        reader.close()
        owner.close()


def test_sim_in_its_process_plays_a_chunk_and_reports_its_start():
    hw = sim_process(np.array([0.1, 0.2, 0.3]))
    hw.start()
    try:
        assert hw.joint_names == NAMES and hw.period == PERIOD
        assert wait_for(lambda: hw.read().cycle > 10, 10.0, poll=0.002)
        np.testing.assert_allclose(hw.read().position, [0.1, 0.2, 0.3])
        first = hw.status().cycle + 100
        target = np.array([0.15, 0.2, 0.3])
        rows = np.vstack([np.linspace([0.1, 0.2, 0.3], target, 200), np.tile(target, (50, 1))])  # ends at rest
        receipt = hw.write_chunk(SetpointChunkData(9, first, PERIOD, NAMES, rows, None, None))
        assert not receipt.late and receipt.cycle_offset == 0
        assert wait_for(lambda: hw.read().cycle > first + 600, 10.0, poll=0.002)
        status = hw.status()
        assert status.hardware == "sim" and status.started_trajectory_ids == (9,)
        assert status.started_first_cycles == (first,) and status.started_cycles == (first,)
        assert status.delivery_margin_min > 0
        np.testing.assert_allclose(hw.read().position, target, atol=1e-4)
        assert len(hw.cycle_periods_since(0).periods) > 0
    finally:
        hw.stop()


def test_errors_of_the_child_are_raised_in_the_parent():
    hw = sim_process()
    hw.start()
    try:
        bad = SetpointChunkData(1, 10, 2 * PERIOD, NAMES, np.zeros((3, 3)), None, None)
        with pytest.raises(InvalidInput, match="differs from the bus period"):
            hw.write_chunk(bad)
        assert hw.status().cycle >= 0  # still serving
    finally:
        hw.stop()
    broken = HardwareProcess(SIM, (NAMES, PERIOD, AMAX[:2], ServoModel.for_limits(np.full(3, 2.0), AMAX),
                                   np.zeros(3)), {})
    with pytest.raises(InvalidInput, match="max_acceleration"):
        broken.start()


def test_the_child_stops_when_the_parent_goes_away():
    hw = sim_process()
    hw.start()
    pid = hw.pid
    hw._conn.close()  # what the parent's death does to the connection
    hw._proc.wait(30.0)
    assert hw._proc.returncode == 0
    hw._state.close()
    assert not os.path.exists(f"/proc/{pid}")
