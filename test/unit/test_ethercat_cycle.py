"""The master's per-cycle logic (ethercat.cycle) stepped directly: no root, no socket, no thread.

The drives are a minimal CiA 402 model written here from the standard's tables (statusword state
coding, controlword device-control commands): it switches state on the controlwords the cycle sends
and, when enabled, reaches the target position at once. The expected targets are computed from the
configuration's encoder data (counts per joint revolution = encoder counts per rev * gear ratio),
never from the scaling code under test; the stop ramp is checked against max_acceleration.
"""
import math
import os

import numpy as np
import pytest

from industrial_motion.ethercat.config import load_config
from industrial_motion.ethercat.cycle import (SETTLE_CYCLES_AFTER_ENABLE, Cycle, CycleCommand, CycleInputs,
                                              CycleMode)
from industrial_motion.ethercat.faults import EC_NOFRAME, FaultCause
from industrial_motion.hardware.buffer import SetpointBuffer
from industrial_motion.model.limits import JointLimits

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CONFIG = load_config(os.path.join(REPO, "config", "ethercat.yaml"), interface="unused")
N = len(CONFIG.slaves)
T = CONFIG.cycle_period
LIMITS = JointLimits(lower=np.full(N, -2.5), upper=np.full(N, 2.5), max_velocity=np.full(N, 2.0),
                     max_acceleration=np.full(N, 10.0))
#: counts per rad of every joint, from the drive data of config/ethercat.yaml (20-bit encoder, gear 100)
COUNTS_PER_RAD = 1048576 * 100 / (2.0 * math.pi)
EXPECTED_WKC = 3 * N  # LRW: 2 per slave for its outputs, 1 for its inputs

# CiA 402 statusword state coding (bits 0-3, 5, 6) and controlword commands
SW = {"SWITCH_ON_DISABLED": 0x0040, "READY_TO_SWITCH_ON": 0x0021, "SWITCHED_ON": 0x0023,
      "OPERATION_ENABLED": 0x0027, "FAULT": 0x0008}
SHUTDOWN, SWITCH_ON, ENABLE_OPERATION, DISABLE_VOLTAGE, QUICK_STOP, FAULT_RESET = 0x06, 0x07, 0x0F, 0x00, 0x02, 0x80


class Drives:
    """n CiA 402 drives in CSP: state machine on the controlword, position = target when enabled."""

    def __init__(self, counts, states=None):
        self.counts = np.array(counts, dtype=np.int64)   # actual position, counts
        self.reported = self.counts.copy()               # what 0x6064 reads (a frozen encoder keeps it)
        self.states = list(states or ["SWITCH_ON_DISABLED"] * N)
        self.last_cw = [0] * N
        self.frozen = set()

    def apply(self, outputs):
        for k in range(N):
            cw, st = outputs.controlword[k], self.states[k]
            if st == "FAULT":
                if cw & 0x80 and not self.last_cw[k] & 0x80:
                    st = "SWITCH_ON_DISABLED"
            elif cw & 0x02 == 0 or (st == "OPERATION_ENABLED" and cw & 0x86 == 0x02):
                st = "SWITCH_ON_DISABLED"                       # disable voltage / quick stop
            elif st == "SWITCH_ON_DISABLED" and cw & 0x87 == 0x06:
                st = "READY_TO_SWITCH_ON"
            elif st == "READY_TO_SWITCH_ON" and cw & 0x8F == 0x07:
                st = "SWITCHED_ON"
            elif st == "SWITCHED_ON" and cw & 0x8F == 0x0F:
                st = "OPERATION_ENABLED"
            elif st == "OPERATION_ENABLED" and cw & 0x8F == 0x07:
                st = "SWITCHED_ON"
            self.states[k], self.last_cw[k] = st, cw
            if st == "OPERATION_ENABLED":
                self.counts[k] = int(outputs.target_counts[k])
            if k not in self.frozen:
                self.reported[k] = self.counts[k]

    def inputs(self, now, wkc=EXPECTED_WKC, commands=()):
        return CycleInputs(now, wkc, [SW[s] for s in self.states], [int(c) for c in self.reported], None,
                           [0x2310 if s == "FAULT" else 0 for s in self.states], [8] * N, tuple(commands))


class Rig:
    def __init__(self, counts=None, states=None):
        self.buffer = SetpointBuffer(CONFIG.joint_names, T, LIMITS.max_acceleration)
        self.cycle = Cycle(CONFIG, LIMITS, self.buffer, [True] * N, EXPECTED_WKC)
        self.drives = Drives(np.zeros(N, dtype=np.int64) if counts is None else counts, states)
        self.now = 100.0
        self.results = []

    def step(self, commands=(), wkc=EXPECTED_WKC, dt=T):
        self.now += dt
        result = self.cycle.step(self.drives.inputs(self.now, wkc, commands))
        if result.outputs is not None:
            self.drives.apply(result.outputs)
        self.results.append(result)
        return result

    def enable(self):
        self.step()
        self.step(commands=(CycleCommand.ENABLE,))
        for _ in range(50):
            if self.cycle.state.mode is CycleMode.RUNNING:
                return
            self.step()
        raise AssertionError(f"not RUNNING after 50 cycles: drives {self.drives.states}")

    def play(self, rows, velocities=None):
        """Write ``rows`` from the next cycle on and step through them; the targets sent, rad."""
        first = self.cycle.state.cycle + 1
        self.buffer.write_chunk(first, rows, velocities, 7)
        sent = []
        for _ in range(len(rows)):
            result = self.step()
            sent.append(result.outputs.target_counts / COUNTS_PER_RAD)
        return np.array(sent)

    def faults(self):
        return [f for r in self.results for f in r.faults]


def ramp(start, velocity, cycles):
    """(cycles, N) rows at constant velocity (rad/s) from ``start`` (rad)."""
    k = np.arange(1, cycles + 1)[:, None]
    return start + velocity * T * k


def test_enable_sequence_resets_a_faulted_drive_and_never_moves_the_target_off_the_actual_position():
    counts = np.array([1000, -2000, 30000, 4, -5, 600000])
    rig = Rig(counts, ["SWITCH_ON_DISABLED", "FAULT"] + ["SWITCH_ON_DISABLED"] * (N - 2))
    for _ in range(3):  # SAFE-OP: outputs disabled
        out = rig.step().outputs
        assert list(out.controlword) == [DISABLE_VOLTAGE] * N
    sequences = [[] for _ in range(N)]
    all_enabled_at = None
    for i in range(40):
        result = rig.step(commands=(CycleCommand.ENABLE,) if i == 0 else ())
        np.testing.assert_array_equal(result.outputs.target_counts, counts)  # no jump while enabling
        for k in range(N):
            if not sequences[k] or sequences[k][-1] != result.outputs.controlword[k]:
                sequences[k].append(result.outputs.controlword[k])
        if all_enabled_at is None and rig.drives.states == ["OPERATION_ENABLED"] * N:
            all_enabled_at = i
        if rig.cycle.state.mode is CycleMode.RUNNING:
            break
    assert rig.cycle.state.mode is CycleMode.RUNNING and rig.faults() == []
    # the drives' statusword reads OPERATION_ENABLED one cycle after they switched; then the settle cycles
    assert i - all_enabled_at == SETTLE_CYCLES_AFTER_ENABLE + 1
    assert sequences[0] == [SHUTDOWN, SWITCH_ON, ENABLE_OPERATION]
    assert sequences[1][:4] == [DISABLE_VOLTAGE, FAULT_RESET, SHUTDOWN, SWITCH_ON] or \
        sequences[1][:3] == [FAULT_RESET, SHUTDOWN, SWITCH_ON]
    assert sequences[1][-1] == ENABLE_OPERATION


def test_running_sends_the_buffer_row_of_each_cycle_in_counts():
    rig = Rig()
    rig.enable()
    rows = ramp(np.zeros(N), np.linspace(-1.5, 1.5, N), 100)
    sent = rig.play(rows)
    expected = np.rint(rows * COUNTS_PER_RAD) / COUNTS_PER_RAD
    np.testing.assert_allclose(sent, expected, rtol=0, atol=1e-12)
    assert rig.faults() == [] and rig.cycle.state.mode is CycleMode.RUNNING
    np.testing.assert_array_equal(rig.drives.counts, np.rint(rows[-1] * COUNTS_PER_RAD))


def test_a_step_beyond_the_velocity_limit_is_refused_and_the_drives_hold():
    rig = Rig()
    rig.enable()
    rows = ramp(np.zeros(N), np.full(N, 0.5), 20)
    # joint_3 jumps twice the largest one-period step the limit and its margin allow
    rows[10:, 2] += 2 * LIMITS.max_velocity[2] * T * (1 + CONFIG.step_limit_margin)
    sent = rig.play(rows)
    faults = rig.faults()
    assert len(faults) == 1 and faults[0].cause is FaultCause.STEP_LIMIT and faults[0].joint == "joint_3"
    assert rig.cycle.state.mode is CycleMode.FAULTED and rig.results[-20 + 10].latched is faults[0]
    # rows before the jump were sent; the refused row never reached a drive
    np.testing.assert_allclose(sent[:10], np.rint(rows[:10] * COUNTS_PER_RAD) / COUNTS_PER_RAD, atol=1e-12)
    # from there a stop ramp from the last accepted row: no step beyond that row's velocity
    assert np.all(np.diff(sent[9:, 2]) <= 0.5 * T + 1 / COUNTS_PER_RAD)


def test_a_frozen_encoder_is_detected_after_the_configured_cycles_and_its_drive_quick_stopped():
    rig = Rig()
    rig.enable()
    rig.drives.frozen.add(3)  # 0x6064 of joint_4 no longer changes
    start = rig.cycle.state.cycle
    rig.play(ramp(np.zeros(N), np.full(N, 0.5), 60))  # 8345 counts per cycle, far above the minimum
    faults = rig.faults()
    assert faults and faults[0].cause is FaultCause.ENCODER_FROZEN and faults[0].joint == "joint_4"
    assert faults[0].cycle - start >= CONFIG.encoder_frozen_cycles
    assert faults[0].cycle - start <= CONFIG.encoder_frozen_cycles + 2
    # the drive whose feedback froze gets a quick stop (it brakes on its own); the others ramp enabled
    failed_at = next(i for i, r in enumerate(rig.results) if r.latched is not None)
    cw = rig.results[failed_at].outputs.controlword
    assert cw[3] == QUICK_STOP and all(cw[k] == ENABLE_OPERATION for k in range(N) if k != 3)


def test_lost_frames_are_only_counted_until_the_bus_timeout_passes_by_time():
    rig = Rig()
    rig.enable()
    timeout = CONFIG.bus_timeout
    lost_before = rig.cycle.state.lost_frames
    # frames lost over 0.75 bus_timeout, one cycle every 50 ms (a host that stalls): no fault
    for _ in range(3):
        rig.step(wkc=EC_NOFRAME, dt=0.25 * timeout)
    assert rig.faults() == [] and rig.cycle.state.lost_frames == lost_before + 3
    rig.step()  # valid again 0.75 timeout after the last valid one
    assert rig.faults() == [] and rig.cycle.state.mode is CycleMode.RUNNING
    # now lost for longer than bus_timeout: the first cycle past it faults
    rig.step(wkc=EC_NOFRAME, dt=0.6 * timeout)
    assert rig.faults() == []
    rig.step(wkc=EC_NOFRAME, dt=0.6 * timeout)
    faults = rig.faults()
    assert len(faults) == 1 and faults[0].cause is FaultCause.NO_FRAME
    assert f"> bus_timeout {timeout * 1e3:.1f} ms" in faults[0].message()


def test_a_single_late_cycle_is_judged_by_the_time_since_the_last_valid_data():
    rig = Rig()
    rig.enable()
    over_10ms = rig.cycle.gaps.over_10ms
    rig.step(dt=0.060)  # a 60 ms host stall, then valid data: counted, not a fault
    assert rig.faults() == [] and rig.cycle.gaps.over_10ms == over_10ms + 1
    assert rig.cycle.gaps.longest == pytest.approx(0.060)
    rig.step(dt=CONFIG.bus_timeout + 0.05)  # valid data, but the drives went without it too long
    faults = rig.faults()
    assert len(faults) == 1 and faults[0].cause is FaultCause.PROCESS_DATA_TIMEOUT


def test_a_drive_fault_ramps_the_other_drives_to_rest_within_max_acceleration_then_reset_recovers():
    rig = Rig()
    rig.enable()
    v = np.array([1.5, -1.5, 1.0, -1.0, 1.9, 0.5])
    rows = ramp(np.zeros(N), v, 200)
    rig.buffer.write_chunk(rig.cycle.state.cycle + 1, rows, np.tile(v, (len(rows), 1)), 7)
    for _ in range(50):
        before = rig.step().outputs.target_counts / COUNTS_PER_RAD
    rig.drives.states[0] = "FAULT"  # drive 1 faults mid-motion
    velocities, positions = [], []
    for _ in range(300):
        out = rig.step().outputs
        velocities.append(out.velocity.copy())
        positions.append(out.target_counts / COUNTS_PER_RAD)
    faults = rig.faults()
    assert faults[0].cause is FaultCause.DRIVE_FAULT and faults[0].joint == "joint_1" and faults[0].error_code == 0x2310
    velocities, positions = np.array(velocities)[:, 1:], np.array(positions)[:, 1:]
    a_max = LIMITS.max_acceleration[1:]
    # from the velocity the drives had, down to rest, never faster than max_acceleration
    dv = np.diff(np.vstack([v[1:], velocities]), axis=0)
    assert np.all(np.abs(dv) <= a_max * T * (1 + 1e-9))
    np.testing.assert_array_equal(velocities[-1], 0.0)
    # one ramp for every joint (they stop together, on the path), as long as the fastest needs:
    # braking distance v * duration / 2 beyond the last row sent (within a cycle's travel)
    duration = math.ceil(np.max(np.abs(v) / LIMITS.max_acceleration) / T - 1e-9) * T
    np.testing.assert_allclose(positions[-1], before[1:] + v[1:] * duration / 2, atol=np.abs(v).max() * T * 1.01)
    travelled = (positions - before[1:]) / v[1:]
    np.testing.assert_allclose(travelled, travelled[:, :1] * np.ones(N - 1), atol=2 / COUNTS_PER_RAD / 0.5)
    acceleration = np.diff(positions, 2, axis=0) / T ** 2
    assert np.all(np.abs(acceleration) <= a_max + 2 / COUNTS_PER_RAD / T ** 2)  # count rounding
    # reset: the cycle clears the fault, fault-resets drive 1 and holds the actual position
    result = rig.step(commands=(CycleCommand.RESET,))
    assert result.fault_cleared and rig.cycle.state.fault is None
    for _ in range(50):
        if rig.cycle.state.mode is CycleMode.RUNNING:
            break
        rig.step()
    assert rig.cycle.state.mode is CycleMode.RUNNING and rig.drives.states == ["OPERATION_ENABLED"] * N
    held = rig.drives.counts.copy()
    for _ in range(5):
        rig.step()
    np.testing.assert_array_equal(rig.drives.counts, held)


def test_disable_brings_every_drive_to_a_de_energised_state():
    rig = Rig()
    rig.enable()
    enabled_results = len(rig.results)
    result = rig.step(commands=(CycleCommand.DISABLE,))
    for _ in range(10):
        if result.disabled:
            break
        result = rig.step()
    assert result.disabled and rig.drives.states == ["SWITCH_ON_DISABLED"] * N
    seen = {cw for r in rig.results[enabled_results:] for cw in r.outputs.controlword}
    assert seen <= {SWITCH_ON, DISABLE_VOLTAGE}  # DISABLE_OPERATION (= 0x07), then DISABLE_VOLTAGE


def test_a_reply_whose_dc_time_lags_is_a_lost_frame_not_inputs_from_the_past():
    rig = Rig()
    rig.enable()
    offset = 5_000_000_000  # ns, reference clock minus the master's monotonic clock
    for _ in range(5):
        rig.now += T
        rig.cycle.step(_with_dc(rig, offset))
    lost, cycle = rig.cycle.state.lost_frames, rig.cycle.state.cycle
    rig.drives.reported[:] += 1000  # what a stale reply would claim
    rig.now += T
    result = rig.cycle.step(_with_dc(rig, offset - 10_000_000))  # passed the reference slave 10 ms ago
    assert rig.cycle.state.lost_frames == lost + 1 and rig.cycle.state.cycle == cycle and not result.publish
    assert rig.cycle.reply_age.late == 1
    rig.now += T
    assert rig.cycle.step(_with_dc(rig, offset)).publish and rig.cycle.state.cycle == cycle + 1


def _with_dc(rig, offset_ns):
    """The drives' inputs at ``rig.now`` with a DC time ``offset_ns`` ahead of the master's clock."""
    inputs = rig.drives.inputs(rig.now)
    inputs.dc_time = int(rig.now * 1e9) + offset_ns
    return inputs


def test_a_reply_that_echoes_another_requests_outputs_is_a_lost_frame_not_inputs_from_the_past():
    rig = Rig()
    rig.enable()
    lost, cycle = rig.cycle.state.lost_frames, rig.cycle.state.cycle
    inputs = rig.drives.inputs(rig.now + T)
    inputs.outputs_echoed = False   # the master found other output bytes than it sent in the reply
    rig.now += T
    result = rig.cycle.step(inputs)
    assert rig.cycle.state.lost_frames == lost + 1 and rig.cycle.state.aliased_replies == 1
    assert rig.cycle.state.cycle == cycle and not result.publish and result.outputs is None
    rig.now += T
    assert rig.cycle.step(rig.drives.inputs(rig.now)).publish and rig.cycle.state.cycle == cycle + 1


class _Slave:
    """pysoem slave stand-in: ``output`` is its bytes in the process image (the IOmap)."""

    def __init__(self, output):
        self.output = output


def test_the_master_puts_back_the_outputs_an_aliased_reply_wrote_into_the_process_image():
    """SOEM copies a whole LRW reply into the IOmap, outputs included: after the reply of an older request
    the image holds that request's targets. The master writes back what it sent, so a cycle that resends
    the image unchanged never sends an old target (a step back and forth: 0x8612 at the drive)."""
    from types import SimpleNamespace

    from industrial_motion.ethercat.master import EthercatMaster

    sent = [bytes([1, 2, 3, 4]), bytes([5, 6, 7, 8])]
    master = SimpleNamespace(_sent_outputs=list(sent))
    bus = SimpleNamespace(slaves=[_Slave(sent[0]), _Slave(sent[1])])
    assert EthercatMaster._restore_outputs(master, bus) is True
    bus.slaves[1].output = bytes([9, 9, 9, 9])   # the echo of an older request
    assert EthercatMaster._restore_outputs(master, bus) is False
    assert [s.output for s in bus.slaves] == sent
