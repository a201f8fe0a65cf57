"""Fine interpolation: the quintic PTP of paper Eq. 11 (corrected, see docs/paper.md), quintic segments with
joint_trajectory_controller semantics, the global C4 quintic spline, cubic and linear interpolation."""
import math

import numpy as np
import pytest

from industrial_motion.errors import InvalidInput
from industrial_motion.timing.spline import (CubicSpline, LinearInterpolation, QuinticSegment, QuinticSegments,
                                      QuinticSpline, ptp_quintic, ptp_quintic_duration)
from industrial_motion.timing.trajectory import JointTrajectory, KinematicState, sample_at_period

NAMES = tuple(f"joint_{j + 1}" for j in range(6))
VMAX = np.array([4.36, 4.36, 4.36, 5.59, 5.59, 7.33])
AMAX = np.array([21.8, 21.8, 21.8, 27.9, 27.9, 36.7])


def eq11(theta0, thetaf, tf, t):
    """Paper Eq. 11 as corrected in docs/paper.md, written out independently of the implementation."""
    t = np.asarray(t)[:, None]
    d = thetaf - theta0
    return theta0 + 10 * d * t ** 3 / tf ** 3 - 15 * d * t ** 4 / tf ** 4 + 6 * d * t ** 5 / tf ** 5


def random_waypoints(seed, k=7, n=6):
    rng = np.random.default_rng(seed)
    times = np.concatenate([[0.0], np.cumsum(rng.uniform(0.2, 1.0, k - 1))])
    return JointTrajectory(NAMES[:n], times, rng.normal(size=(k, n)), rng.normal(size=(k, n)),
                           rng.normal(size=(k, n)))


# ------------------------------------------------------------------------------------------ Eq. 11

def test_ptp_quintic_matches_corrected_eq11_and_rests_at_both_ends():
    q0 = np.array([0.1, -0.4, 0.3, 1.0, 0.0, -2.0])
    qf = np.array([1.2, 0.3, -0.9, 1.0, 0.5, 2.5])
    seg = ptp_quintic(q0, qf, VMAX, AMAX)
    T = seg.duration
    t = np.linspace(0.0, T, 201)
    s = seg.sample(t)
    np.testing.assert_allclose(s.positions, eq11(q0, qf, T, t), atol=1e-12)
    for i in (0, -1):
        np.testing.assert_allclose(s.velocities[i], 0.0, atol=1e-12)
        np.testing.assert_allclose(s.accelerations[i], 0.0, atol=1e-10)
    np.testing.assert_allclose(s.positions[0], q0, atol=1e-15)
    np.testing.assert_allclose(s.positions[-1], qf, atol=1e-12)


def test_ptp_quintic_peaks_are_15_over_8_and_10_over_sqrt3():
    q0 = np.zeros(6)
    qf = np.array([1.0, -0.5, 0.25, 2.0, -1.0, 0.1])
    seg = ptp_quintic(q0, qf, VMAX, AMAX)
    T = seg.duration
    d = qf - q0
    mid = seg.sample(T / 2)
    np.testing.assert_allclose(mid.velocities[0], 15.0 * d / (8.0 * T), rtol=1e-12)
    t_acc = T * (0.5 - math.sqrt(3.0) / 6.0)
    peak = seg.sample(t_acc)
    np.testing.assert_allclose(peak.accelerations[0], 10.0 * d / (math.sqrt(3.0) * T ** 2), rtol=1e-10)
    np.testing.assert_allclose(peak.jerks[0], 0.0, atol=1e-9 * np.max(np.abs(d)) / T ** 3)
    dense = seg.sample(np.linspace(0, T, 20001))
    np.testing.assert_allclose(np.abs(dense.velocities).max(axis=0), 15.0 * np.abs(d) / (8.0 * T), rtol=1e-6)
    np.testing.assert_allclose(np.abs(dense.accelerations).max(axis=0),
                               10.0 * np.abs(d) / (math.sqrt(3.0) * T ** 2), rtol=1e-6)


def test_ptp_common_duration_is_the_smallest_meeting_every_limit():
    rng = np.random.default_rng(3)
    for _ in range(50):
        d = rng.uniform(-3, 3, 6)
        seg = ptp_quintic(np.zeros(6), d, VMAX, AMAX)
        T = seg.duration
        samples = sample_at_period(seg, T / 4000)
        rv = np.abs(samples.velocities).max(axis=0) / VMAX
        ra = np.abs(samples.accelerations).max(axis=0) / AMAX
        assert rv.max() <= 1 + 1e-9 and ra.max() <= 1 + 1e-9
        # the limiting joint sits on its limit: any shorter T would violate it
        assert max(rv.max(), ra.max()) > 1 - 1e-6
        t_vel = 15 * np.abs(d) / (8 * VMAX)
        t_acc = np.sqrt(10 * np.abs(d) / (math.sqrt(3) * AMAX))
        assert T == pytest.approx(max(t_vel.max(), t_acc.max()), rel=1e-14)


def test_ptp_scaling_slows_the_motion_to_the_scaled_limits():
    d = np.array([2.0, 0, 0, 0, 0, 0])
    full = ptp_quintic(np.zeros(6), d, VMAX, AMAX)
    half = ptp_quintic(np.zeros(6), d, VMAX, AMAX, velocity_scaling=0.5, acceleration_scaling=0.25)
    s = sample_at_period(half, 1e-4)
    assert np.abs(s.velocities[:, 0]).max() <= 0.5 * VMAX[0] * (1 + 1e-9)
    assert np.abs(s.accelerations[:, 0]).max() <= 0.25 * AMAX[0] * (1 + 1e-9)
    assert half.duration > full.duration


def test_ptp_without_motion_has_zero_duration_and_holds():
    q = np.full(6, 0.3)
    seg = ptp_quintic(q, q, VMAX, AMAX, t0=2.0)
    assert seg.duration == 0.0 and ptp_quintic_duration(np.zeros(6), VMAX, AMAX) == 0.0
    s = seg.sample([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(s.positions, np.tile(q, (3, 1)))
    np.testing.assert_array_equal(s.velocities, 0.0)


@pytest.mark.parametrize("kwargs, field", [
    (dict(max_velocity=np.zeros(6)), "max_velocity"),
    (dict(max_acceleration=-AMAX), "max_acceleration"),
    (dict(velocity_scaling=0.0), "velocity_scaling"),
    (dict(velocity_scaling=1.5), "velocity_scaling"),
    (dict(acceleration_scaling=np.nan), "acceleration_scaling"),
    (dict(goal=np.zeros(5)), "goal"),
    (dict(start=np.array([np.nan, 0, 0, 0, 0, 0])), "start"),
])
def test_ptp_quintic_rejects_bad_input_naming_the_field(kwargs, field):
    args = dict(start=np.zeros(6), goal=np.ones(6), max_velocity=VMAX, max_acceleration=AMAX)
    args.update(kwargs)
    with pytest.raises(InvalidInput, match=field):
        ptp_quintic(**args)


# ----------------------------------------------------------------------------------- segments (JTC)

def test_quintic_segment_reproduces_a_known_quintic_and_holds_outside():
    # ground truth polynomial q(t) = 1 - 2 t + 0.5 t^2 + 0.3 t^3 - 0.1 t^4 + 0.02 t^5 on [1, 3]
    c = np.array([1.0, -2.0, 0.5, 0.3, -0.1, 0.02])
    P = np.polynomial.Polynomial(c)

    def state(t):
        return KinematicState(np.array([P(t)]), np.array([P.deriv(1)(t)]), np.array([P.deriv(2)(t)]))

    seg = QuinticSegment(1.0, state(1.0), 3.0, state(3.0))
    t = np.array([0.0, 1.0, 1.7, 2.5, 3.0, 4.0])
    s = seg.sample(t)
    inside = (t >= 1.0) & (t <= 3.0)
    for order, arr in enumerate((s.positions, s.velocities, s.accelerations, s.jerks)):
        np.testing.assert_allclose(arr[inside, 0], P.deriv(order)(t[inside]) if order else P(t[inside]),
                                   atol=1e-10)
    np.testing.assert_allclose(s.positions[0, 0], P(1.0))
    np.testing.assert_allclose(s.velocities[0, 0], P.deriv(1)(1.0))
    np.testing.assert_allclose(s.positions[-1, 0], P(3.0))
    np.testing.assert_allclose(s.velocities[-1, 0], P.deriv(1)(3.0))
    assert s.jerks[0, 0] == 0.0 and s.jerks[-1, 0] == 0.0


def test_quintic_segment_rejects_end_before_start():
    st = KinematicState.at_rest(np.zeros(2))
    with pytest.raises(InvalidInput, match="t1"):
        QuinticSegment(1.0, st, 0.5, st)


def test_quintic_segments_match_every_waypoint_and_are_c2_at_every_knot():
    wp = random_waypoints(0)
    seg = QuinticSegments.from_waypoints(wp)
    s = seg.sample(wp.times)
    np.testing.assert_allclose(s.positions, wp.positions, atol=1e-10)
    np.testing.assert_allclose(s.velocities, wp.velocities, atol=1e-9)
    np.testing.assert_allclose(s.accelerations, wp.accelerations, atol=1e-8)
    for order in (0, 1, 2):
        np.testing.assert_allclose(seg.knot_jumps(order), 0.0, atol=1e-8)
    assert np.abs(seg.knot_jumps(3)).max() > 1e-3  # only C2: the jerk jumps


def test_quintic_segments_from_arrays_equal_one_quintic_segment_per_interval():
    # Oracle: the scalar JTC segment QuinticSegment(t_i, s_i, t_i+1, s_i+1) of each interval.
    wp = random_waypoints(3, k=20, n=3)
    seg = QuinticSegments.from_arrays(wp.times, wp.positions, wp.velocities, wp.accelerations)
    t = np.linspace(wp.times[0], wp.times[-1], 3001)
    got = seg.sample(t)
    k = np.clip(np.searchsorted(wp.times, t, side="right") - 1, 0, len(wp.times) - 2)
    for i in np.unique(k):
        states = [KinematicState(wp.positions[j], wp.velocities[j], wp.accelerations[j]) for j in (i, i + 1)]
        ref = QuinticSegment(wp.times[i], states[0], wp.times[i + 1], states[1]).sample(t[k == i])
        for name in ("positions", "velocities", "accelerations", "jerks"):
            np.testing.assert_allclose(getattr(got, name)[k == i], getattr(ref, name), rtol=1e-9, atol=1e-9)


def test_quintic_spline_is_c4_interpolating_with_boundary_velocity_and_acceleration():
    wp = random_waypoints(1, k=9)
    spl = QuinticSpline.from_waypoints(wp)
    s = spl.sample(wp.times)
    np.testing.assert_allclose(s.positions, wp.positions, atol=1e-10)
    for i in (0, -1):
        np.testing.assert_allclose(s.velocities[i], wp.velocities[i], atol=1e-8)
        np.testing.assert_allclose(s.accelerations[i], wp.accelerations[i], atol=1e-7)
    for order in range(5):
        jumps = spl.knot_jumps(order)
        coeff_scale = np.abs(spl._derivative(order)).max()
        assert np.abs(jumps).max() <= 1e-8 * coeff_scale, (order, np.abs(jumps).max())
    assert np.abs(spl._derivative(5)[1:, 0] - spl._derivative(5)[:-1, 0]).max() > 1e-6  # degree 5, not C5


def test_cubic_spline_is_c2_and_linear_interpolation_only_c0():
    wp = random_waypoints(2)
    cub = CubicSpline.from_waypoints(wp)
    lin = LinearInterpolation.from_waypoints(wp)
    np.testing.assert_allclose(cub.sample(wp.times).positions, wp.positions, atol=1e-10)
    np.testing.assert_allclose(lin.sample(wp.times).positions, wp.positions, atol=1e-12)
    for order in (0, 1, 2):
        np.testing.assert_allclose(cub.knot_jumps(order), 0.0, atol=1e-8)
    assert np.abs(cub.knot_jumps(3)).max() > 1e-3
    np.testing.assert_allclose(lin.knot_jumps(0), 0.0, atol=1e-12)
    assert np.abs(lin.knot_jumps(1)).max() > 1e-3
    np.testing.assert_allclose(cub.sample(wp.times[[0, -1]]).velocities, wp.velocities[[0, -1]], atol=1e-9)


@pytest.mark.parametrize("cls", [QuinticSegments, QuinticSpline, CubicSpline, LinearInterpolation])
def test_sampled_derivatives_agree_with_finite_differences(cls):
    wp = random_waypoints(4)
    traj = cls.from_waypoints(wp)
    h = 1e-5
    t = np.linspace(wp.times[0] + 0.01, wp.times[-1] - 0.01, 97)
    t = t[np.min(np.abs(t[:, None] - wp.times[None, :]), axis=1) > 2 * h]  # away from knots
    s, sp, sm = traj.sample(t), traj.sample(t + h), traj.sample(t - h)
    np.testing.assert_allclose(s.velocities, (sp.positions - sm.positions) / (2 * h), atol=1e-5)
    np.testing.assert_allclose(s.accelerations, (sp.velocities - sm.velocities) / (2 * h), atol=1e-4)
    np.testing.assert_allclose(s.jerks, (sp.accelerations - sm.accelerations) / (2 * h), atol=1e-3)


def test_segments_hold_the_end_state_after_end_and_the_start_state_before_start():
    wp = random_waypoints(5)
    seg = QuinticSegments.from_waypoints(wp)
    s = seg.sample([wp.times[0] - 1.0, wp.times[-1] + 1.0])
    np.testing.assert_allclose(s.positions[0], wp.positions[0])
    np.testing.assert_allclose(s.positions[1], wp.positions[-1])
    np.testing.assert_allclose(s.velocities[1], wp.velocities[-1])
    np.testing.assert_array_equal(s.jerks, 0.0)


def test_one_waypoint_segments_hold_it():
    wp = JointTrajectory(NAMES[:2], [0.5], [[1.0, 2.0]], [[0.0, 0.0]], [[0.0, 0.0]])
    s = QuinticSegments.from_waypoints(wp).sample([0.0, 0.5, 9.0])
    np.testing.assert_array_equal(s.positions, [[1.0, 2.0]] * 3)


@pytest.mark.parametrize("cls", [QuinticSpline, CubicSpline, LinearInterpolation])
def test_splines_need_two_waypoints(cls):
    wp = JointTrajectory(NAMES[:2], [0.5], [[1.0, 2.0]], [[0.0, 0.0]], [[0.0, 0.0]])
    with pytest.raises(InvalidInput, match="2 waypoints"):
        cls.from_waypoints(wp)


def test_peak_magnitudes_are_the_analytic_peaks_of_a_minimum_jerk_quintic():
    from industrial_motion.timing.spline import peak_magnitudes
    # rest to rest over 1 m in 1 s: q = 10t³ - 15t⁴ + 6t⁵
    q = QuinticSegments.from_arrays(np.array([0.0, 1.0]), np.array([[0.0], [1.0]]), np.zeros((2, 1)),
                                    np.zeros((2, 1)))
    np.testing.assert_allclose(peak_magnitudes(q, 1), [1.875], rtol=1e-12)  # at t = 1/2
    np.testing.assert_allclose(peak_magnitudes(q, 2), [10.0 / np.sqrt(3.0)], rtol=1e-12)  # t = 1/2 ∓ √3/6
    np.testing.assert_allclose(peak_magnitudes(q, 3), [60.0], rtol=1e-12)  # at the ends


def test_peak_magnitudes_bound_a_dense_sampling_of_random_quintics_and_reach_it():
    from industrial_motion.timing.spline import peak_magnitudes
    rng = np.random.default_rng(4)
    t = np.cumsum(np.concatenate([[0.0], rng.uniform(0.001, 0.01, 30)]))
    q = QuinticSegments.from_arrays(t, rng.normal(size=(31, 3)), rng.normal(size=(31, 3)) * 50,
                                    rng.normal(size=(31, 3)) * 1e4)
    dense = q.sample(np.linspace(t[0], t[-1], 400001))
    for order, values in ((1, dense.velocities), (2, dense.accelerations), (3, dense.jerks)):
        sampled = np.abs(values).max(axis=0)
        peak = peak_magnitudes(q, order)
        assert np.all(peak >= sampled * (1 - 1e-12))
        np.testing.assert_allclose(peak, sampled, rtol=1e-3)  # the sampling misses up to snap · 0.4 µs


def test_peak_velocity_of_quintics_is_found_on_the_pieces_that_the_chord_bound_does_not_clear():
    """Velocity peaks (roots of a cubic) are searched only where a piece's end values plus P·h²/8 (P its
    closed-form jerk peak) exceed the joint's largest end value: a cruise with one bump between two
    samples, the bump found to 1e-12 of a dense sampling, the cruise pieces cleared by the bound."""
    from industrial_motion.timing.spline import peak_magnitudes
    t = np.arange(11) * 1e-3
    v = np.full((11, 2), 2.0)
    a = np.zeros((11, 2))
    a[5, 0] = 40.0  # joint 0 accelerates through knot 5 and decelerates back: its velocity bumps between knots
    p = np.cumsum(np.vstack([[0.0, 0.0], 2.0e-3 * np.ones((10, 2))]), axis=0)
    q = QuinticSegments.from_arrays(t, p, v, a)
    dense = np.abs(q.sample(np.linspace(0.0, 1e-2, 200001)).velocities).max(axis=0)
    peak = peak_magnitudes(q, 1)
    assert peak[0] > 2.0 + 1e-3  # the bump rises above every end value
    np.testing.assert_allclose(peak, dense, rtol=1e-9)
    np.testing.assert_allclose(peak[1], 2.0, rtol=1e-12)
