"""Fine interpolation in joint space: the quintic PTP of paper Eq. 11, quintic segments through
timed waypoints (joint_trajectory_controller semantics), a global quintic spline (C4), and the
cubic and linear interpolations the paper compares them with (paper §III.D, Eq. 8-11).

Every class here is a continuous trajectory with the interface documented in
:mod:`industrial_motion.timing.trajectory`: ``start_time``, ``end_time``, ``sample(t)``, holding the
start state before ``start_time`` and the end state after ``end_time``. Sampling is vectorised:
one call evaluates position, velocity, acceleration and jerk for every requested time.
"""
import math

import numpy as np
import scipy.interpolate

from industrial_motion.errors import InvalidInput
from industrial_motion.timing.trajectory import (KinematicState, as_finite_array, as_positive_limits,
                                          hold_outside, sample_times, stack_samples)

#: Peak velocity of the rest-to-rest quintic as a multiple of Δ/T (paper Eq. 11, corrected, see docs/paper.md).
QUINTIC_PEAK_VELOCITY = 15.0 / 8.0
#: Peak |acceleration| of the rest-to-rest quintic as a multiple of Δ/T² (at τ = 1/2 ± √3/6).
QUINTIC_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)
#: Bounds of a velocity / acceleration scaling factor (MoveIt semantics: (0, 1]).
MIN_SCALING = 0.0
MAX_SCALING = 1.0


def validate_scaling(name, value, error=InvalidInput, note=""):
    """Return ``value`` as float if it lies in (0, 1], else raise ``error`` (an InvalidInput subclass
    carrying the caller's MoveIt code) naming it; ``note`` is appended to the message."""
    value = float(value)
    if not (np.isfinite(value) and MIN_SCALING < value <= MAX_SCALING):
        raise error(f"{name} = {value} must lie in (0, 1]{note}")
    return value


class PiecewisePolynomial:
    """Joint trajectory made of polynomial pieces in local time, evaluated vectorised.

    Parameters
    ----------
    breakpoints : (S + 1,) array, s, strictly increasing (or a single repeated time for S = 1,
        a zero-duration piece that only holds)
    coefficients : (S, d + 1, n) array
        Piece ``i`` is ``q(t) = sum_k coefficients[i, k] * (t - breakpoints[i]) ** k``.

    Notes
    -----
    Times inside ``[breakpoints[i], breakpoints[i + 1])`` use piece ``i`` (the last piece also owns
    the end time). Outside ``[start_time, end_time]`` the boundary state is held (jerk zero).
    """

    def __init__(self, breakpoints, coefficients):
        self.breakpoints = np.asarray(breakpoints, dtype=float)
        self.coefficients = np.asarray(coefficients, dtype=float)
        self.degree = self.coefficients.shape[1] - 1
        self._power_major = np.ascontiguousarray(np.moveaxis(self.coefficients, 1, 0))  # (d + 1, S, n)
        self._derivative_coefficients = [self._derivative(r) for r in range(4)]
        self.start_state = self._state_at(self.breakpoints[:1])
        self.end_state = self._state_at(self.breakpoints[-1:])

    def _derivative(self, order):
        """Coefficients (S, d + 1, n) of the ``order``-th time derivative, ascending powers."""
        c = self.coefficients
        out = np.zeros_like(c)
        for k in range(order, self.degree + 1):
            out[:, k - order] = c[:, k] * (math.factorial(k) / math.factorial(k - order))
        return out

    @property
    def start_time(self):
        """Time of the first breakpoint, s."""
        return float(self.breakpoints[0])

    @property
    def end_time(self):
        """Time of the last breakpoint, s."""
        return float(self.breakpoints[-1])

    @property
    def duration(self):
        """``end_time - start_time``, s."""
        return self.end_time - self.start_time

    def _evaluate(self, t):
        """Position, velocity, acceleration, jerk at times ``t`` ((M,) array), no holding."""
        idx = np.searchsorted(self.breakpoints, t, side="right") - 1
        idx = np.clip(idx, 0, self.coefficients.shape[0] - 1)
        tau = (t - self.breakpoints[idx])[:, None]
        c = self._power_major.take(idx, axis=1)  # (d + 1, M, n) contiguous, one gather for all orders
        d = self.degree
        out = []
        for order in range(4):
            if order > d:
                out.append(np.zeros_like(c[0]))
                continue
            # Horner on the order-th derivative: sum_k k!/(k-order)! c_k tau^(k-order)
            acc = c[d] * (math.factorial(d) / math.factorial(d - order))
            for k in range(d - 1, order - 1, -1):
                acc *= tau
                if k == order:
                    acc += c[k] if order == 0 else c[k] * math.factorial(order)
                else:
                    acc += c[k] * (math.factorial(k) / math.factorial(k - order))
            out.append(acc)
        return out

    def _state_at(self, t):
        pos, vel, acc, _ = self._evaluate(t)
        return KinematicState(pos[0], vel[0], acc[0])

    def sample(self, t):
        """Sample at times ``t`` (float or (M,) array, s).

        Returns
        -------
        TrajectorySamples
            positions (M, n) rad, velocities rad/s, accelerations rad/s², jerks rad/s³.
        """
        t = sample_times(t)
        arrays = self._evaluate(np.clip(t, self.start_time, self.end_time))
        hold_outside(t, self.start_time, self.end_time, self.start_state, self.end_state, arrays)
        return stack_samples(t, *arrays)

    def knot_jumps(self, order):
        """Jump of the ``order``-th derivative at every interior breakpoint.

        Returns
        -------
        (S - 1, n) array
            ``q^(order)(t_i+) - q^(order)(t_i-)`` in rad/s^order (zero where the piecewise
            polynomial is C^order at that knot).
        """
        if self.coefficients.shape[0] < 2:
            return np.zeros((0, self.coefficients.shape[2]))
        c = self._derivative_coefficients[order] if order < 4 else self._derivative(order)
        left = np.zeros((c.shape[0] - 1, c.shape[2]))
        h = np.diff(self.breakpoints)[:-1, None]
        for k in range(self.degree, -1, -1):
            left = left * h + c[:-1, k]
        right = c[1:, 0]
        return right - left


#: Uniform samples per piece from which the Newton iterations of :func:`peak_magnitudes` start (pieces
#: whose extrema are roots of a cubic or higher: the velocity of a quintic).
PEAK_SAMPLES = 5
#: Newton iterations on the derivative's root in :func:`peak_magnitudes` (quadratic convergence).
PEAK_NEWTON_STEPS = 6
#: Highest degree of the derivative whose roots :func:`peak_magnitudes` takes in closed form.
CLOSED_FORM_DEGREE = 2


def _piece_values(coefficients, tau):
    """Values (S, M, n) of pieces with ascending coefficients (S, d + 1, n) at local times (S, M) s."""
    out = np.zeros(tau.shape + coefficients.shape[2:])
    for k in range(coefficients.shape[1] - 1, -1, -1):
        out = out * tau[:, :, None] + coefficients[:, None, k]
    return out


def peak_magnitudes(trajectory, order):
    """True peak of ``|d^order q / dt^order|`` of every joint over a PiecewisePolynomial (for instance
    QuinticSegments through a trajectory's samples), between its knots, not only at them.

    The peak of a piece lies at one of its ends or at a root of the next derivative inside it. Where
    that derivative has degree ≤ 2 (a quintic's acceleration and jerk) its roots are taken in closed
    form. Otherwise (a quintic's velocity) every piece is first bounded by its larger end value plus
    ``P h² / 8``, ``P`` the closed-form peak of the derivative two orders up and ``h`` the piece
    duration (a function whose second derivative stays within ±P rises at most that far above the
    chord between its ends); only the pieces whose bound exceeds the joint's largest end value are
    searched, each from the largest of ``PEAK_SAMPLES`` uniform samples by Newton's method on the root
    of the next derivative (``PEAK_NEWTON_STEPS`` steps, clipped to the piece).

    Parameters
    ----------
    trajectory : PiecewisePolynomial
    order : int, 0..3 (position, velocity, acceleration, jerk)

    Returns
    -------
    (n,) array, rad/s^order — peak magnitude per joint
    """
    order = int(order)
    if not 0 <= order <= 3:
        raise InvalidInput(f"order = {order} must be 0, 1, 2 or 3")
    n_pieces = trajectory.coefficients.shape[0]
    h = np.diff(trajectory.breakpoints) if trajectory.breakpoints.shape[0] > 1 else np.zeros(1)
    h = np.maximum(h[:n_pieces], 0.0)
    degree = trajectory.degree - order
    if degree - 1 <= CLOSED_FORM_DEGREE:
        return _closed_form_piece_peaks(trajectory, order, h).max(axis=0)
    c = _trimmed_derivative(trajectory, order)
    ends = np.maximum(np.abs(c[:, 0]), np.abs(_joint_values(c, np.broadcast_to(h[:, None], c[:, 0].shape))))
    peak = ends.max(axis=0)
    if trajectory.degree - order - 3 <= CLOSED_FORM_DEGREE:
        curvature = _closed_form_piece_peaks(trajectory, order + 2, h)
        candidate = ends + curvature * (h * h / 8.0)[:, None] > peak[None, :]
    else:
        candidate = np.ones(ends.shape, dtype=bool)
    pieces, joints = np.nonzero(candidate)
    if pieces.size:
        derivatives = [_trimmed_derivative(trajectory, order + k)[pieces, :, joints][:, :, None] for k in range(3)]
        found = _newton_piece_peaks(derivatives, h[pieces])[:, 0]
        np.maximum.at(peak, joints, found)
    return peak


def _cached_derivative(trajectory, order):
    """Coefficients (S, d + 1, n) of the ``order``-th derivative (those of orders 0-3 are kept by the trajectory)."""
    return trajectory._derivative_coefficients[order] if order < 4 else trajectory._derivative(order)


def _trimmed_derivative(trajectory, order):
    """Coefficients (S, d - order + 1, n) of the ``order``-th derivative, without the zero top powers."""
    return _cached_derivative(trajectory, order)[:, :max(trajectory.degree - order, 0) + 1]


def _closed_form_piece_peaks(trajectory, order, h):
    """Peak (S, n) of ``|q^(order)|`` on every piece whose ``order + 1``-th derivative has degree ≤ 2:
    the larger of the piece's ends and the real roots of that derivative inside it."""
    c = _trimmed_derivative(trajectory, order)
    d = _cached_derivative(trajectory, order + 1)
    d0, d1, d2 = d[:, 0], d[:, 1], d[:, 2] if d.shape[1] > 2 else np.zeros_like(d[:, 0])
    end = np.broadcast_to(h[:, None], d0.shape)
    # stable quadratic roots (Numerical Recipes 5.6): q = -(d1 + sign(d1)·√disc) / 2, roots q / d2 and d0 / q
    disc = np.maximum(d1 * d1 - 4.0 * d0 * d2, 0.0)
    q = -0.5 * (d1 + np.copysign(np.sqrt(disc), d1))
    peak = np.maximum(np.abs(c[:, 0]), np.abs(_joint_values(c, end)))
    with np.errstate(invalid="ignore", divide="ignore"):
        for root in (q / d2, d0 / q):
            # a non-real or out-of-piece root clipped into the piece is only another point of it
            root = np.clip(np.nan_to_num(root, nan=0.0, posinf=0.0, neginf=0.0), 0.0, end)
            peak = np.maximum(peak, np.abs(_joint_values(c, root)))
    return peak


def _newton_piece_peaks(c, h):
    """Peak (S, n) of ``|f|`` per piece from the ascending coefficients (S, d + 1, n) of ``f``, ``f'`` and
    ``f''`` (``c``, three arrays) over pieces of durations ``h`` ((S,), s): the largest of
    ``PEAK_SAMPLES`` uniform samples, refined by Newton's method on ``f' = 0``."""
    tau = h[:, None] * np.linspace(0.0, 1.0, PEAK_SAMPLES)[None, :]
    values = np.abs(_piece_values(c[0], tau))  # (S, M, n)
    peak = values.max(axis=1)
    t = np.take_along_axis(tau[:, :, None].repeat(values.shape[2], axis=2), values.argmax(axis=1)[:, None, :],
                           axis=1)[:, 0, :]  # (S, n)
    for _ in range(PEAK_NEWTON_STEPS):
        f1 = _joint_values(c[1], t)
        f2 = _joint_values(c[2], t)
        with np.errstate(invalid="ignore", divide="ignore"):
            step = np.where(np.abs(f2) > 0.0, f1 / np.where(f2 == 0.0, 1.0, f2), 0.0)
        t = np.clip(t - step, 0.0, h[:, None])
    return np.maximum(peak, np.abs(_joint_values(c[0], t)))


def _joint_values(coefficients, t):
    """Values (S, n) of pieces (S, d + 1, n) at per-joint local times ``t`` (S, n)."""
    out = np.zeros(t.shape)
    for k in range(coefficients.shape[1] - 1, -1, -1):
        out = out * t + coefficients[:, k]
    return out


def quintic_coefficients(duration, p0, v0, a0, p1, v1, a1):
    """Coefficients (6, n), ascending in local time, of the quintic matching position, velocity and
    acceleration at both ends of ``[0, duration]`` (paper Eq. 8-10 with general boundary values).

    Parameters
    ----------
    duration : float, s, > 0, or (S, 1) array for S segments at once
    p0, v0, a0, p1, v1, a1 : (n,) arrays (or (S, n)), rad, rad/s, rad/s²

    Returns
    -------
    (6, n) array, or (6, S, n)
    """
    T = np.asarray(duration, dtype=float)
    h = p1 - p0
    c = np.empty((6,) + np.shape(h))
    c[0] = p0
    c[1] = v0
    c[2] = 0.5 * a0
    c[3] = (20.0 * h - (8.0 * v1 + 12.0 * v0) * T - (3.0 * a0 - a1) * T ** 2) / (2.0 * T ** 3)
    c[4] = (-30.0 * h + (14.0 * v1 + 16.0 * v0) * T + (3.0 * a0 - 2.0 * a1) * T ** 2) / (2.0 * T ** 4)
    c[5] = (12.0 * h - 6.0 * (v1 + v0) * T + (a1 - a0) * T ** 2) / (2.0 * T ** 5)
    return c


def _hold_coefficients(position):
    c = np.zeros((6, np.shape(position)[0]))
    c[0] = position
    return c


class QuinticSegment(PiecewisePolynomial):
    """One quintic from state ``s0`` at ``t0`` to state ``s1`` at ``t1`` (JTC ``init(t0, s0, t1, s1)``).

    Parameters
    ----------
    t0, t1 : float, s, ``t1 >= t0``; ``t1 == t0`` is a zero-duration segment that holds
        ``s0`` before ``t0`` and ``s1`` from ``t0`` on (``s0`` and ``s1`` must then share position)
    s0, s1 : KinematicState with (n,) position rad, velocity rad/s, acceleration rad/s²

    Raises
    ------
    InvalidInput
        If ``t1 < t0``, values are not finite, or joint counts differ.
    """

    def __init__(self, t0, s0, t1, s1):
        t0 = float(t0)
        t1 = float(t1)
        if not (np.isfinite(t0) and np.isfinite(t1)):
            raise InvalidInput(f"segment times t0 = {t0}, t1 = {t1} s must be finite")
        if t1 < t0:
            raise InvalidInput(f"segment end time t1 = {t1} s is before its start time t0 = {t0} s")
        n = np.shape(s0.position)[0]
        arrays = [as_finite_array(f"{tag}.{field}", getattr(s, field), shape=(n,))
                  for tag, s in (("s0", s0), ("s1", s1))
                  for field in ("position", "velocity", "acceleration")]
        if t1 == t0:
            coeffs = _hold_coefficients(arrays[3])
            super().__init__([t0, t1], coeffs[None])
            self.start_state = KinematicState(*arrays[:3])
            self.end_state = KinematicState(*arrays[3:])
            return
        coeffs = quintic_coefficients(t1 - t0, *arrays)
        super().__init__([t0, t1], coeffs[None])  # (1, 6, n)


def ptp_quintic_duration(delta, max_velocity, max_acceleration):
    """Smallest common duration of rest-to-rest quintics (paper Eq. 11, corrected, see docs/paper.md).

    .. math:: T = \\max_j \\max\\left(\\frac{15 |Δ_j|}{8 v_j}, \\sqrt{\\frac{10 |Δ_j|}{\\sqrt{3} a_j}}\\right)

    so that every joint's peak velocity 15Δ/(8T) and peak acceleration 10Δ/(√3 T²) stay within
    its limits.

    Parameters
    ----------
    delta : (n,) array, rad
    max_velocity : (n,) array, rad/s
    max_acceleration : (n,) array, rad/s²

    Returns
    -------
    float, s (0 when every Δ is zero)
    """
    d = np.abs(delta)
    t_vel = QUINTIC_PEAK_VELOCITY * d / max_velocity
    t_acc = np.sqrt(QUINTIC_PEAK_ACCELERATION * d / max_acceleration)
    return float(np.max(np.maximum(t_vel, t_acc))) if d.size else 0.0


def ptp_quintic(start, goal, max_velocity, max_acceleration, velocity_scaling=1.0,
                acceleration_scaling=1.0, t0=0.0):
    """Rest-to-rest PTP motion: the quintic of paper Eq. 11 (corrected, see docs/paper.md) for every joint,

    .. math:: θ(t) = θ_0 + 10 Δ τ^3 - 15 Δ τ^4 + 6 Δ τ^5, \\quad τ = (t - t_0)/T, \\ Δ = θ_f - θ_0

    with one common duration ``T`` (:func:`ptp_quintic_duration`) under the scaled limits. The paper
    prints the t⁴ coefficient as ``15(θ0 − θf)/tf³``; docs/paper.md corrects it to ``−15(θf − θ0)/tf⁴`` (the
    form above), which makes velocity and acceleration zero at both ends.

    Parameters
    ----------
    start, goal : (n,) array, rad
    max_velocity : (n,) array, rad/s, > 0
    max_acceleration : (n,) array, rad/s², > 0
    velocity_scaling, acceleration_scaling : float in (0, 1]
    t0 : float, s, start time

    Returns
    -------
    QuinticSegment
        From ``start`` at rest at ``t0`` to ``goal`` at rest at ``t0 + T``.

    Raises
    ------
    InvalidInput
        NaN/inf, mismatched joint counts, limits <= 0, scaling outside (0, 1].
    """
    q0 = as_finite_array("start", start, shape=(None,))
    n = q0.shape[0]
    qf = as_finite_array("goal", goal, shape=(n,))
    vmax = as_positive_limits("max_velocity", max_velocity, n) * validate_scaling(
        "velocity_scaling", velocity_scaling)
    amax = as_positive_limits("max_acceleration", max_acceleration, n) * validate_scaling(
        "acceleration_scaling", acceleration_scaling)
    T = ptp_quintic_duration(qf - q0, vmax, amax)
    zero = np.zeros(n)
    return QuinticSegment(t0, KinematicState(q0, zero, zero), float(t0) + T,
                          KinematicState(qf, zero, zero))


def _waypoint_arrays(traj):
    return traj.times, traj.positions, traj.velocities, traj.accelerations


class QuinticSegments(PiecewisePolynomial):
    """Piecewise quintic through timed waypoints, matching position, velocity and acceleration at
    every knot (what joint_trajectory_controller does when all three are given): C2 at every knot.

    Use :meth:`from_waypoints`.
    """

    @classmethod
    def from_waypoints(cls, traj):
        """Build from a :class:`~industrial_motion.timing.trajectory.JointTrajectory` with K >= 1 points.

        With K = 1 the result holds that point (zero duration)."""
        return cls.from_arrays(*_waypoint_arrays(traj))

    @classmethod
    def from_arrays(cls, times, positions, velocities, accelerations):
        """Build from knot arrays (the controller's path, without a JointTrajectory around them).

        Parameters
        ----------
        times : (K,) array, s, strictly increasing, K >= 1
        positions, velocities, accelerations : (K, n) arrays, rad, rad/s, rad/s²

        All K - 1 segments at once (paper Eq. 8-10 through :func:`quintic_coefficients`, no Python
        loop over segments: goal-acceptance latency of the trajectory server).
        """
        t = np.asarray(times, dtype=float)
        p, v, a = (np.asarray(x, dtype=float) for x in (positions, velocities, accelerations))
        if t.shape[0] == 1:
            return cls([t[0], t[0]], _hold_coefficients(p[0])[None])
        # durations (S, 1) broadcast against the (S, n) boundary values
        coeffs = quintic_coefficients(np.diff(t)[:, None], p[:-1], v[:-1], a[:-1], p[1:], v[1:], a[1:])
        return cls(t, np.moveaxis(coeffs, 0, 1))


def _pieces_from_derivatives(function, times, degree):
    """Ascending-power coefficients (K - 1, degree + 1, n) of the polynomial pieces of a scipy
    spline whose breakpoints are ``times``: ``c_k = q^(k)(t_i+) / k!`` (Taylor at the piece start).

    ``function(x, nu)`` evaluates the ``nu``-th derivative; at a breakpoint scipy evaluates the piece
    to its right, which is the piece being built."""
    starts = times[:-1]
    return np.stack([function(starts, k) / math.factorial(k) for k in range(degree + 1)], axis=1)


class QuinticSpline(PiecewisePolynomial):
    """Global quintic spline through the waypoint positions, C4 at every interior knot, with the
    velocity and acceleration of the first and last waypoints as boundary conditions
    (6(K-1) coefficients: 2(K-1) interpolation + 4(K-2) continuity + 4 boundary conditions).

    Only the end velocities / accelerations of the waypoints are used; interior ones are outputs.
    Use :meth:`from_waypoints`.
    """

    @classmethod
    def from_waypoints(cls, traj):
        """Build from a :class:`~industrial_motion.timing.trajectory.JointTrajectory` with K >= 2 points."""
        t, p, v, a = _waypoint_arrays(traj)
        if t.shape[0] < 2:
            raise InvalidInput(f"a quintic spline needs at least 2 waypoints, got {t.shape[0]}")
        bspline = scipy.interpolate.make_interp_spline(
            t, p, k=5, bc_type=([(1, v[0]), (2, a[0])], [(1, v[-1]), (2, a[-1])]))
        return cls(t, _pieces_from_derivatives(lambda x, nu: bspline(x, nu), t, 5))


class CubicSpline(PiecewisePolynomial):
    """Cubic spline through the waypoint positions (C2), clamped to the first and last waypoint
    velocities. Interior velocities and all accelerations are outputs (the paper's comparison)."""

    @classmethod
    def from_waypoints(cls, traj):
        """Build from a :class:`~industrial_motion.timing.trajectory.JointTrajectory` with K >= 2 points."""
        t, p, v, _ = _waypoint_arrays(traj)
        if t.shape[0] < 2:
            raise InvalidInput(f"a cubic spline needs at least 2 waypoints, got {t.shape[0]}")
        spline = scipy.interpolate.CubicSpline(t, p, bc_type=((1, v[0]), (1, v[-1])))
        return cls(t, _pieces_from_derivatives(lambda x, nu: spline(x, nu), t, 3))


class LinearInterpolation(PiecewisePolynomial):
    """Piecewise-linear positions between waypoints (C0): velocity jumps at knots, acceleration zero
    inside segments (an impulse at each knot, which sampling does not show)."""

    @classmethod
    def from_waypoints(cls, traj):
        """Build from a :class:`~industrial_motion.timing.trajectory.JointTrajectory` with K >= 2 points."""
        t, p, _, _ = _waypoint_arrays(traj)
        if t.shape[0] < 2:
            raise InvalidInput(f"linear interpolation needs at least 2 waypoints, got {t.shape[0]}")
        slope = np.diff(p, axis=0) / np.diff(t)[:, None]
        return cls(t, np.stack([p[:-1], slope], axis=1))
