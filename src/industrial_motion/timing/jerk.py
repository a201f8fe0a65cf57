"""Jerk-limited time parameterization along the geometric path: the time-optimal acceleration-limited
timing ``s_a(t)`` (:mod:`industrial_motion.timing.topp`), smoothed by a moving average in time.

Method. With a moving average of width ``T`` over time,

.. math:: s(t) = \\frac{1}{T} \\int_{t-T}^{t} s_a(τ)\\,dτ, \\quad
          ṡ = \\frac{s_a(t) - s_a(t-T)}{T}, \\quad s̈ = \\frac{ṡ_a(t) - ṡ_a(t-T)}{T}, \\quad
          \\dddot s = \\frac{s̈_a(t) - s̈_a(t-T)}{T},

the path acceleration ``s̈`` becomes continuous (``ṡ_a`` is) and the path jerk is bounded by the
steps of the bang-bang ``s̈_a`` divided by ``T``: with ``T = 2 max_j a_j / j_j`` the switch from full
acceleration to full deceleration gives the joint jerk limit, as a jerk-limited profile ramps its
acceleration from +a to -a in ``2a / j`` (a start from rest then ramps in half the jerk limit). The joint motion ``q(s(t))`` stays on the C2 path:
``q̇ = q' ṡ``, ``q̈ = q' s̈ + q'' ṡ²`` (continuous), ``q⃛ = q' s⃛ + 3 q'' ṡ s̈ + q''' ṡ³``.
The timing is cut at every interior rest of ``s_a`` (a stop at a sharp corner) and each rest-to-rest
piece is averaged on its own, so the motion still stops exactly there with zero acceleration.

Why this method: it keeps the exact, always-feasible acceleration-only solver as its core (so it
never fails on a valid path), it is closed form (no LP / QP iterations, unlike jerk-constrained TOPP
by sequential linear programming), and the moving average of the time-optimal profile is the
classic construction of a jerk-limited profile (a box filter turns a trapezoidal velocity profile
into an S-curve, its duration grows by ``T`` per rest-to-rest piece, as the time-optimal jerk-limited
profile grows by about ``a / j``). The average does not know the limits, so every limit (joint velocity,
acceleration, jerk and the Cartesian constraints) is verified on the result every
``VERIFY_PERIOD``; where one is exceeded, the limits of the grid intervals the window draws from there are
tightened and the acceleration-only timing is solved again (at most ``JERK_ROUNDS`` times: on samples
every ``ROUND_PERIOD``, then on the ``VERIFY_PERIOD`` samples for a narrow peak beyond
``PEAK_ROUND_TRIGGER``), and a last uniform time stretch by ``k`` (velocities ÷ k, accelerations ÷ k², jerks ÷ k³) makes the
remaining excess zero. Last, the quintics that the fine interpolation draws through the samples
every ``FINE_PERIOD`` are checked for their true peaks between samples
(:func:`~industrial_motion.timing.spline.peak_magnitudes`), stretching further where they exceed.
"""
import numpy as np

from industrial_motion.timing.grid import PathAt
from industrial_motion.timing.short_axis import max_along
from industrial_motion.timing.spline import QuinticSegments, peak_magnitudes
from industrial_motion.timing.topp import FastestTiming
from industrial_motion.timing.trajectory import (LIMIT_CHECK_RTOL, JointTrajectory, KinematicState, SampledAtPeriod,
                                                 as_positive_limits, hold_outside, sample_times, stack_samples)

#: Rounds of verify → tighten → solve again before the final uniform time stretch.
JERK_ROUNDS = 10
#: Sampling period of the check of every limit in the tightening rounds, s.
WINDOW_FACTOR = 2.0
ROUND_PERIOD = 1e-3
#: Relative margin below every limit that the rounds aim for (the peaks between their samples are
#: up to j·ROUND_PERIOD / 2a ≈ 1 % of an acceleration higher; the final stretch covers the rest).
ROUND_MARGIN = 3e-3
#: Smallest relative tightening of an interval whose window exceeds a limit in a round.
ROUND_STEP = 0.01
#: Smallest tightening factor of one round (a larger excess is taken on over several rounds).
ROUND_FLOOR = 0.1
#: A ratio beyond this between the rounds' samples (at VERIFY_PERIOD) gets tightening rounds of its own
#: instead of the final uniform stretch, which would slow the whole motion for one narrow peak (a
#: jerk ratio of 119 over 0.25 ms stretched a 3.0 s sequence to 16.7 s).
PEAK_ROUND_TRIGGER = 1.05
#: Sampling period of the final verification of every limit on the smoothed trajectory, s.
VERIFY_PERIOD = 2.5e-4
#: Relative margin kept below every limit by the final time stretch (covers peaks between the
#: verification samples: at most j·VERIFY_PERIOD² / 8 of an acceleration, far below it).
JERK_MARGIN = 1e-4
#: Period of the fine interpolation whose quintics through the samples are checked, s (the bus period).
FINE_PERIOD = 1e-3
#: Stretch rounds until the quintics through the samples every FINE_PERIOD peak within the limits.
FINE_ROUNDS = 10
#: Relative extra stretch of each of those rounds.
FINE_STEP = 2e-3
#: An interior grid point whose ṡ_a² is below this (rad²/s²) is a rest: the timing is cut there.
REST_X = 1e-18


class SmoothedPathTrajectory(SampledAtPeriod):
    """Continuous trajectory ``q(s(t))`` with ``s(t)`` the moving average of width ``window`` (s) of
    the acceleration-limited timing ``solution`` (:class:`~industrial_motion.timing.grid.GridSolution`),
    piece by piece between its rests, played ``stretch`` (≥ 1) times slower.

    Same interface as :class:`~industrial_motion.timing.trajectory.PathTrajectory` (``sample``,
    ``path_state``, ``start_time``, ``end_time``, ``duration``, ``start_state``, ``end_state``,
    ``grid``); it holds the start / end state outside [start_time, end_time].
    """

    def __init__(self, path, solution, window, stretch=1.0, t0=0.0):
        self.path, self.solution, self.window, self.stretch = path, solution, float(window), float(stretch)
        self.grid = solution.grid
        self._t = solution.times - solution.times[0]
        self._sd = np.sqrt(np.maximum(solution.x, 0.0))
        self._u = solution.u
        # ∫ s_a dt at the grid points (s_a piecewise quadratic in t)
        dt = np.diff(self._t)
        piece = self.grid[:-1] * dt + self._sd[:-1] * dt ** 2 / 2.0 + self._u * dt ** 3 / 6.0
        self._area = np.concatenate([[0.0], np.cumsum(piece)])
        rests = np.nonzero(solution.x[1:-1] <= REST_X)[0] + 1
        self._cuts = np.concatenate([[0], rests, [self.grid.shape[0] - 1]])  # grid index of each piece's ends
        self._piece_start = self._t[self._cuts[:-1]] + self.window * np.arange(self._cuts.shape[0] - 1)
        self.start_time = float(t0)
        self.end_time = float(t0) + self.stretch * (self._t[-1] + self.window * (self._cuts.shape[0] - 1))
        n = path.dof
        self.start_state = KinematicState(path(self.grid[:1])[0], np.zeros(n), np.zeros(n))
        self.end_state = KinematicState(path(self.grid[-1:])[0], np.zeros(n), np.zeros(n))

    @property
    def duration(self):
        """``end_time - start_time``, s."""
        return self.end_time - self.start_time

    def _base_state(self, t):
        """``(∫s_a, s_a, ṡ_a, s̈_a)`` at acceleration-only times ``t`` ((M,)) inside [0, end]."""
        n_int = self._u.shape[0]
        idx = np.clip(np.searchsorted(self._t, t, side="right") - 1, 0, n_int - 1)
        tau = t - self._t[idx]
        s0, sd0, u = self.grid[idx], self._sd[idx], self._u[idx]
        area = self._area[idx] + s0 * tau + sd0 * tau ** 2 / 2.0 + u * tau ** 3 / 6.0
        return area, s0 + sd0 * tau + u * tau ** 2 / 2.0, np.maximum(sd0 + u * tau, 0.0), u

    def _extended(self, piece, tau):
        """``(∫s, s, ṡ, s̈)`` of piece ``piece`` ((M,) int) at its local time ``tau`` ((M,), s), held at
        rest before its start and after its end."""
        a, b = self._cuts[piece], self._cuts[piece + 1]
        t_a, t_b = self._t[a], self._t[b]
        inside = np.clip(t_a + tau, t_a, t_b)
        area, s, sd, u = self._base_state(inside)
        area = area - self._area[a] + self.grid[a] * np.minimum(tau, 0.0) + \
            self.grid[b] * np.maximum(t_a + tau - t_b, 0.0)
        moving = (t_a + tau > t_a) & (t_a + tau < t_b)
        return area, s, np.where(moving, sd, 0.0), np.where(moving, u, 0.0)

    def path_state(self, t):
        """``(s, ṡ, s̈, s⃛)`` at times ``t`` ((M,), s): rad, rad/s, rad/s², rad/s³."""
        k = self.stretch
        tl = (np.clip(np.asarray(t, dtype=float), self.start_time, self.end_time) - self.start_time) / k
        piece = np.clip(np.searchsorted(self._piece_start, tl, side="right") - 1, 0, self._piece_start.shape[0] - 1)
        tau = tl - self._piece_start[piece]
        w = self.window
        area1, s1, sd1, u1 = self._extended(piece, tau)
        area0, s0, sd0, u0 = self._extended(piece, tau - w)
        return (area1 - area0) / w, (s1 - s0) / (w * k), (sd1 - sd0) / (w * k * k), (u1 - u0) / (w * k ** 3)

    def sample(self, t):
        """Sample at times ``t`` (float or (M,) array, s) -> TrajectorySamples (rad, rad/s, rad/s², rad/s³)."""
        t = sample_times(t)
        s, sd, sdd, sddd = self.path_state(t)
        d1, d2, d3 = (self.path(s, order) for order in (1, 2, 3))
        sdc, sddc = sd[:, None], sdd[:, None]
        arrays = [self.path(s, 0), d1 * sdc, d1 * sddc + d2 * sdc * sdc,
                  d1 * sddd[:, None] + 3.0 * d2 * sdc * sddc + d3 * sdc ** 3]
        hold_outside(t, self.start_time, self.end_time, self.start_state, self.end_state, arrays)
        return stack_samples(t, *arrays)

    def with_stretch(self, stretch):
        """The same trajectory played ``stretch`` times slower."""
        return SmoothedPathTrajectory(self.path, self.solution, self.window, stretch, self.start_time)


def limit_ratios(traj, constraints, max_jerk, period=VERIFY_PERIOD):
    """Worst ratios to their limits on ``traj`` sampled every ``period`` (s), per sample.

    Returns
    -------
    t : (M,) array, s
    s_window : (M, 2) array, rad — the span of the acceleration-only path the average drew from
    speed, acceleration, jerk : (M,) arrays — worst first-order ratio (joint / TCP / rotation speed),
    second-order ratio (joint acceleration, TCP path acceleration) and joint jerk ratio
    """
    m = int(np.ceil(traj.duration / period)) + 1
    t = traj.start_time + np.minimum(np.arange(m) * period, traj.duration)
    s, sd, sdd, sddd = traj.path_state(t)
    speed = np.zeros(m)
    acc = np.zeros(m)
    path = PathAt(traj.path)
    for c in constraints:
        terms = c.speed_terms(path, s)
        if terms is not None:
            speed = np.maximum(speed, np.sqrt(max_along(terms, axis=1)) * sd)
        rows = c.rows(path, s)
        if rows is not None:
            val = rows.a * sdd[:, None] + rows.b * (sd * sd)[:, None]
            with np.errstate(invalid="ignore", divide="ignore"):
                ratio = np.where(val > 0, val / rows.upper, np.where(val < 0, val / rows.lower, 0.0))
            acc = np.maximum(acc, max_along(ratio, axis=1))
    d1, d2, d3 = (path(s, order) for order in (1, 2, 3))
    jerk = d1 * sddd[:, None] + 3.0 * d2 * (sd * sdd)[:, None] + d3 * (sd ** 3)[:, None]
    jerk_ratio = max_along(np.abs(jerk) / max_jerk, axis=1)
    return t, speed, acc, jerk_ratio


def stretch_for(speed, acc, jerk):
    """Uniform time stretch (≥ 1) that brings the worst ratios within ``1 - JERK_MARGIN``."""
    goal = 1.0 - JERK_MARGIN
    return max(1.0, float(speed.max(initial=0.0)) / goal, np.sqrt(float(acc.max(initial=0.0)) / goal),
               np.cbrt(float(jerk.max(initial=0.0)) / goal))


def window_intervals(traj, t, grid, narrowing=None):
    """Grid intervals (flat (P,) int array, with repeats) that the moving average drew from at
    times ``t`` ((M,), s): those of the acceleration-only path between ``s_a(t - T)`` and ``s_a(t)``,
    or with ``narrowing`` ((M,), in (0, 1]) that span times ``narrowing`` around the sample's path point
    ``s(t)``, the span the window covers once the motion there is ``narrowing`` times as fast;
    and the count of them per sample ((M,) int array, summing to P)."""
    lo, counts = _window_span(traj, t, grid, narrowing)
    first = np.repeat(np.cumsum(counts) - counts, counts)  # position of each sample's first interval in flat
    return np.repeat(lo, counts) + np.arange(first.shape[0]) - first, counts


def _window_span(traj, t, grid, narrowing=None):
    """First grid interval (M,) and interval count (M,) of the path span each sample drew from (narrowed
    as :func:`window_intervals` says)."""
    k = traj.stretch
    tl = (t - traj.start_time) / k
    piece = np.clip(np.searchsorted(traj._piece_start, tl, side="right") - 1, 0, traj._piece_start.shape[0] - 1)
    tau = tl - traj._piece_start[piece]
    area_hi, s_hi = traj._extended(piece, tau)[:2]
    area_lo, s_lo = traj._extended(piece, tau - traj.window)[:2]
    if narrowing is not None:
        s_mid = (area_hi - area_lo) / traj.window  # s(t), as path_state
        half = 0.5 * (s_hi - s_lo) * narrowing
        s_lo, s_hi = np.maximum(s_lo, s_mid - half), np.minimum(s_hi, s_mid + half)
    lo = np.clip(np.searchsorted(grid, s_lo, side="right") - 1, 0, grid.shape[0] - 2)
    hi = np.clip(np.searchsorted(grid, s_hi, side="left"), lo + 1, grid.shape[0] - 1)
    return lo, hi - lo


def smoothing_window(max_acceleration, max_jerk):
    """Width ``T = WINDOW_FACTOR · max_j a_j / j_j`` (s) of the moving average: the time a
    jerk-limited joint needs to ramp its acceleration from +a to -a (the bang-bang switch)."""
    return WINDOW_FACTOR * float(np.max(np.asarray(max_acceleration) / np.asarray(max_jerk)))


def solve_jerk_limited(path, constraints, grid, max_velocity, max_acceleration, max_jerk):
    """Jerk-limited timing of ``path`` on ``grid`` within ``constraints`` and the joint jerk limit.

    Parameters
    ----------
    path : GeometricPath
    constraints : sequence of PathConstraint (as :func:`~industrial_motion.timing.topp.solve_fastest`)
    grid : (N + 1,) array, rad
    max_velocity, max_acceleration, max_jerk : (n,) arrays, rad/s, rad/s², rad/s³, > 0 — the joint
        limits (also in ``constraints``), against which the fine interpolation is checked

    Returns
    -------
    (SmoothedPathTrajectory, GridSolution) — the trajectory (rest to rest) and the acceleration-only
    solution it averages (with its tightening factors: :func:`~industrial_motion.timing.stop.stop_along_path`
    brakes in its controllable sets).
    """
    max_jerk = as_positive_limits("max_jerk", max_jerk, path.dof)
    window = smoothing_window(max_acceleration, max_jerk)
    scale = None
    timing = FastestTiming(path, constraints, grid)  # warm-started from round to round
    period = ROUND_PERIOD
    for _ in range(JERK_ROUNDS):
        solution = timing.solve(scale)  # (on a halved grid where the solve needed it)
        traj = SmoothedPathTrajectory(path, solution, window)
        ratios = limit_ratios(traj, constraints, max_jerk, period)
        fast, steep = _over_in_round(*ratios[1:], period)
        if not (fast | steep).any() and period == ROUND_PERIOD:
            # clean on the rounds' samples: look between them. What is left there is the final uniform
            # stretch's, unless a narrow peak (a knot interval far shorter than its neighbours) stands out
            period = VERIFY_PERIOD
            ratios = limit_ratios(traj, constraints, max_jerk, period)
            fast, steep = _over_in_round(*ratios[1:], period)
        if not (fast | steep).any():
            break
        scale = solution.scale * _round_tightening(traj, solution.grid, *ratios, fast, steep)
    if period != VERIFY_PERIOD:
        ratios = limit_ratios(traj, constraints, max_jerk)
    traj = traj.with_stretch(stretch_for(*ratios[1:]))
    return _fine_interpolation_stretch(traj, max_velocity, max_acceleration, max_jerk), solution


def _over_in_round(speed, acc, jerk, period):
    """Samples (two bool (M,) arrays: too fast, too steep) that a tightening round takes on. On the
    rounds' own samples (``ROUND_PERIOD``): a speed beyond its limit, an acceleration or jerk within
    ``ROUND_MARGIN`` of it; between them (``VERIFY_PERIOD``): only ratios beyond ``PEAK_ROUND_TRIGGER``."""
    if period == ROUND_PERIOD:
        return speed > 1.0 + LIMIT_CHECK_RTOL, np.maximum(acc, jerk) > 1.0 - ROUND_MARGIN
    return speed > PEAK_ROUND_TRIGGER, np.maximum(acc, jerk) > PEAK_ROUND_TRIGGER


def _round_tightening(traj, grid, t, speed, acc, jerk, fast, steep):
    """Factors (N,) ≤ 1 on the tightening scales of the grid intervals that the samples ``fast | steep``
    drew from.

    Each kind of limit scales with a tightening λ of the intervals the window drew from as speed λ,
    acceleration λ..λ², jerk λ..λ³. Speeds (a cruise at a limit stays one) get exactly λ = 1 / ratio;
    accelerations and jerks λ = 1 / √ratio with a margin, at least ROUND_STEP and at most down to
    ROUND_FLOOR in one round. 1 / ratio, exact for the λ-terms, over-tightened the curvature terms
    (q″ṡ², q‴ṡ³) of sharp blends by up to the ratio itself (a jerk ratio of 2142 in one round: a 2.9 s
    sequence took 94 s); 1 / ∛ratio under-tightened the λ-terms and left them to the final uniform
    stretch (6.8x the acceleration-only duration on a random path); √ measured best on both benches.
    Without the floor a jerk ratio of 1590 at a 6 mm blend slowed some 20 mm of path around it to 2.5 %
    of its speed (a 1.9 s sequence took 4.0 s): at full speed the window spans far more path than it
    does once the motion there is slow. For the same reason the intervals tightened by λ are those the window
    will draw from at the reduced speed, λ times its span around the sample's path point
    (:func:`window_intervals` with ``narrowing``), not the whole span it drew from at the current speed: that
    kept the TCP below 20 % of its programmed speed on 17.6 mm of path at each 10 mm blend of a zig-zag with
    160° corners (0.61 s per blend; 5.33 s blended, 3.04 s stopped at every corner); with the narrowed span
    3.7 mm (0.13 s; 3.31 s). 1,000 random sequences: 1,369 s → 1,299 s; the 103 paths of the jerk benchmark:
    median 1.1101 → 1.1087 of the acceleration-only duration, but its worst, the seeded OMPL path, 1.197 →
    1.282: the quintics of the fine interpolation overshoot the jerk limit by 35 % there and the final stretch
    pays for it on the whole path. Shrinking the span towards s(t) on both sides instead (the whole span at
    λ = 1) measured 1.206 on that path but let a narrow q‴ peak through to that stretch (7.5x, the unit test
    of such a peak).
    """
    over = fast | steep
    lam = np.ones(t.shape[0])
    lam[fast] = (1.0 - LIMIT_CHECK_RTOL) / speed[fast]
    need = np.sqrt(np.maximum(np.maximum(acc, jerk), 0.0))
    lam[steep] = np.minimum(lam[steep], np.maximum(np.minimum((1.0 - ROUND_MARGIN) / need[steep], 1.0 - ROUND_STEP),
                                                   ROUND_FLOOR))
    intervals, counts = window_intervals(traj, t[over], grid, lam[over])
    per_sample = np.repeat(lam[over], counts)
    factor = np.ones(grid.shape[0] - 1)
    np.minimum.at(factor, intervals, per_sample)
    return factor


def _fine_interpolation_stretch(traj, max_velocity, max_acceleration, max_jerk):
    """``traj`` stretched (further, where needed) so that the quintics drawn through its samples
    every ``FINE_PERIOD`` (QuinticSegments, the trajectory server's fine interpolation) peak within
    the joint velocity, acceleration and jerk limits between the samples, not only at them."""
    stretch = traj.stretch
    for _ in range(FINE_ROUNDS):
        traj = traj.with_stretch(stretch)
        # Whole bus periods only: the piece to the end sampled after the last cycle is never played, and
        # its rounding read as a jerk 27,000 times the limit (a 2.2 s PTP was stretched to 73 s); the
        # 0.25 ms verification above covers that tail.
        s = traj.samples_every(FINE_PERIOD).whole_periods(FINE_PERIOD)
        quintic = QuinticSegments.from_arrays(s.t, s.positions, s.velocities, s.accelerations)
        ratio = max(float(np.max(peak_magnitudes(quintic, 1) / max_velocity)),
                    float(np.sqrt(np.max(peak_magnitudes(quintic, 2) / max_acceleration))),
                    float(np.cbrt(np.max(peak_magnitudes(quintic, 3) / max_jerk)))) / (1.0 - JERK_MARGIN)
        if ratio <= 1.0:
            break
        # the samples move with the stretch, and so does the quintics' overshoot: step past it
        stretch *= ratio * (1.0 + FINE_STEP)
    return traj


def knot_waypoints(traj, names, period=VERIFY_PERIOD):
    """JointTrajectory at the waypoints of ``traj.path``: the time each knot is passed (s(t)
    inverted on samples every ``period`` s, linear between them) and the state there."""
    m = int(np.ceil(traj.duration / period)) + 1
    t = traj.start_time + np.minimum(np.arange(m) * period, traj.duration)
    s = traj.path_state(t)[0]
    moving = np.concatenate([[True], np.diff(s) > 0.0])
    times = np.interp(traj.path.knots, s[moving], t[moving])
    times[0], times[-1] = traj.start_time, traj.end_time
    samples = traj.sample(times)
    return JointTrajectory(names, samples.t, samples.positions, samples.velocities, samples.accelerations)


