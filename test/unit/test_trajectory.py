"""JointTrajectory validation, sampling at the servo period, sampled limit checks."""
import numpy as np
import pytest

from industrial_motion.errors import InvalidInput, JointLimitViolation
from industrial_motion.timing.spline import ptp_quintic
from industrial_motion.timing.trajectory import (JointTrajectory, check_limits, require_within_limits,
                                          sample_at_period)

NAMES = ("a", "b")


def make(times, positions=None):
    k = len(times)
    p = np.zeros((k, 2)) if positions is None else positions
    return JointTrajectory(NAMES, times, p, np.zeros((k, 2)), np.zeros((k, 2)))


def test_joint_trajectory_rejects_non_increasing_times_naming_the_index():
    with pytest.raises(InvalidInput, match=r"times\[2\] = 1.0 <= times\[1\] = 1.0"):
        make([0.0, 1.0, 1.0])
    with pytest.raises(InvalidInput, match="strictly increase"):
        make([0.0, 2.0, 1.0])


def test_joint_trajectory_rejects_nan_and_mismatched_shapes():
    with pytest.raises(InvalidInput, match="positions"):
        make([0.0, 1.0], np.array([[0.0, np.nan], [0.0, 0.0]]))
    with pytest.raises(InvalidInput, match="times"):
        make([0.0, np.inf])
    with pytest.raises(InvalidInput, match="velocities has shape"):
        JointTrajectory(NAMES, [0.0, 1.0], np.zeros((2, 2)), np.zeros((2, 3)), np.zeros((2, 2)))
    with pytest.raises(InvalidInput, match="positions has shape"):
        JointTrajectory(("a", "b", "c"), [0.0, 1.0], np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2)))


def test_sample_at_period_covers_start_to_end_on_the_servo_grid():
    seg = ptp_quintic([0.0, 0.0], [1.0, -1.0], [2.0, 2.0], [4.0, 4.0])
    s = sample_at_period(seg, 1e-3)
    steps = np.diff(s.t)
    np.testing.assert_allclose(steps[:-1], 1e-3, rtol=1e-9)
    assert 0 < steps[-1] <= 1e-3 + 1e-12
    assert s.t[0] == seg.start_time and s.t[-1] == pytest.approx(seg.end_time, abs=1e-12)
    np.testing.assert_allclose(s.positions[-1], [1.0, -1.0], atol=1e-12)
    assert s.positions.shape == s.velocities.shape == s.accelerations.shape == s.jerks.shape == (len(s.t), 2)


def test_sample_at_period_rejects_bad_periods_and_windows():
    seg = ptp_quintic([0.0], [1.0], [2.0], [4.0])
    for bad in (0.0, -1e-3, np.nan):
        with pytest.raises(InvalidInput, match="period"):
            sample_at_period(seg, bad)
    with pytest.raises(InvalidInput, match="sampling window"):
        sample_at_period(seg, 1e-3, t0=1.0, t1=0.5)


def test_check_limits_reports_worst_joint_and_time():
    seg = ptp_quintic([0.0, 0.0], [1.0, -3.0], [2.0, 2.0], [100.0, 100.0])
    s = sample_at_period(seg, 1e-4)
    check = check_limits(s, [2.0, 2.0], [100.0, 100.0])
    assert check.ok and check.velocity_joint == 1
    assert check.velocity_ratio == pytest.approx(1.0, abs=1e-6)
    assert check.velocity_time == pytest.approx(seg.duration / 2, abs=1e-4)
    tight = check_limits(s, [2.0, 1.5], [100.0, 100.0])
    assert not tight.ok and tight.velocity_violation == pytest.approx(2.0 / 1.5 - 1.0, rel=1e-5)
    with pytest.raises(JointLimitViolation, match=r"velocity of b at t = .* > limit 1.5 rad/s"):
        require_within_limits(s, [2.0, 1.5], [100.0, 100.0], joint_names=NAMES)
    with pytest.raises(InvalidInput, match=r"max_acceleration\[0\] = 0.0 must be > 0"):
        check_limits(s, [2.0, 2.0], [0.0, 1.0])
