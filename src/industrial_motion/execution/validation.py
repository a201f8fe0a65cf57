"""Validation of a FollowJointTrajectory goal before any motion (control_msgs result codes).

:func:`validate_goal` needs no clock: names, sizes, NaN/inf, times and tolerances are checked
and the points converted to arrays once, so the server reads the bus cycle only after this
(a long goal's validation can never cut off its own start). :func:`check_fine_interpolation`
rejects a fine interpolation beyond a position, velocity or acceleration limit, at every bus
cycle and at the peaks of each quintic segment between them, or beyond a jerk limit from one bus
cycle to the next.
"""
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.interpolate import CubicSpline as _ScipyCubicSpline

from industrial_motion.errors import FollowJointTrajectoryErrorCode as Code
from industrial_motion.errors import TrajectoryRejected
from industrial_motion.execution.goal import TrajectoryGoal
from industrial_motion.execution.tolerances import GoalTolerances, tolerances_from_goal
from industrial_motion.timing.trajectory import LIMIT_CHECK_RTOL

#: rad/s; a velocity at or below this counts as at rest.
VELOCITY_AT_REST = 1e-9


@dataclass(frozen=True)
class ValidatedGoal:
    """A goal whose fields passed :func:`validate_goal`, as arrays.

    Attributes
    ----------
    joint_index : (m,) int array, column of each goal joint in the executor's joints
    times : (K,) array, s, time_from_start, strictly increasing
    positions : (K, m) array, rad
    velocities, accelerations : (K, m) arrays or None (not given)
    tolerances : GoalTolerances
    start_time : float or None, s on the controller clock (None = now)
    """

    joint_index: np.ndarray
    times: np.ndarray
    positions: np.ndarray
    velocities: Optional[np.ndarray]
    accelerations: Optional[np.ndarray]
    tolerances: GoalTolerances
    start_time: Optional[float]

    @property
    def empty(self):
        """True for an empty trajectory (a stop request)."""
        return len(self.times) == 0


def _joint_index(names, joint_names):
    """Columns of ``names`` in ``joint_names``; INVALID_JOINTS naming an unknown or duplicate name."""
    for i, name in enumerate(names):
        if name not in joint_names:
            raise TrajectoryRejected(
                f"trajectory.joint_names[{i}] '{name}' is not a joint of this controller {list(joint_names)}",
                Code.INVALID_JOINTS)
        if names.index(name) != i:
            raise TrajectoryRejected(
                f"trajectory.joint_names[{i}] '{name}' duplicates joint_names[{names.index(name)}]",
                Code.INVALID_JOINTS)
    return np.array([joint_names.index(nm) for nm in names], dtype=int)


def _point_array(points, field_name, names):
    """(K, m) array of one JointTrajectoryPoint field, or None when no point has it."""
    k, m = len(points), len(names)
    rows = [getattr(pt, field_name) for pt in points]
    given = [len(r) > 0 for r in rows]
    if field_name != "positions":
        if not any(given) or k == 0:
            return None
        if not all(given):
            i = given.index(False)
            raise TrajectoryRejected(f"trajectory.points[{i}].{field_name} is empty while other points have "
                                     f"{field_name}", Code.INVALID_GOAL)
    sizes = np.fromiter((len(r) for r in rows), dtype=int, count=k)
    if np.any(sizes != m):
        i = int(np.argmax(sizes != m))
        raise TrajectoryRejected(f"trajectory.points[{i}].{field_name} has {sizes[i]} values, expected {m} "
                                 "(one per trajectory.joint_names)", Code.INVALID_GOAL)
    out = np.asarray(rows, dtype=float).reshape(k, m)
    bad = ~np.isfinite(out)
    if np.any(bad):
        i, j = np.unravel_index(int(np.argmax(bad)), bad.shape)
        raise TrajectoryRejected(f"trajectory.points[{i}].{field_name}[{j}] ({names[j]}) = {out[i, j]} is not "
                                 "finite", Code.INVALID_GOAL)
    return out


def _times(points):
    """(K,) time_from_start, finite, >= 0 and strictly increasing, else INVALID_GOAL naming the point."""
    times = np.array([float(pt.time_from_start) for pt in points], dtype=float)
    bad = ~np.isfinite(times) | (times < 0.0)
    if np.any(bad):
        i = int(np.argmax(bad))
        raise TrajectoryRejected(f"trajectory.points[{i}].time_from_start = {times[i]} s must be finite and >= 0",
                                 Code.INVALID_GOAL)
    step = np.diff(times) <= 0.0
    if np.any(step):
        i = int(np.argmax(step)) + 1
        raise TrajectoryRejected(
            f"trajectory.points[{i}].time_from_start = {times[i]:.6g} s is not greater than "
            f"points[{i - 1}].time_from_start = {times[i - 1]:.6g} s", Code.INVALID_GOAL)
    return times


def validate_goal(goal: TrajectoryGoal, joint_names, config) -> ValidatedGoal:
    """Check every field of ``goal`` (no clock involved) and convert its points to arrays.

    Raises
    ------
    TrajectoryRejected
        INVALID_JOINTS (unknown, duplicate or missing joint names) or INVALID_GOAL (sizes, NaN,
        times, tolerances), the message naming the field and value.
    """
    joint_names = tuple(joint_names)
    names = list(goal.joint_names)
    if len(goal.points) and not names:
        raise TrajectoryRejected("trajectory.joint_names is empty", Code.INVALID_JOINTS)
    index = _joint_index(names, joint_names)
    positions = _point_array(goal.points, "positions", names)
    velocities = _point_array(goal.points, "velocities", names)
    accelerations = _point_array(goal.points, "accelerations", names)
    times = _times(goal.points)
    if goal.start_time is not None and not math.isfinite(goal.start_time):
        raise TrajectoryRejected(f"trajectory.header.stamp {goal.start_time} is not finite", Code.INVALID_GOAL)
    tolerances = tolerances_from_goal(goal, joint_names, config)
    return ValidatedGoal(index, times, positions, velocities, accelerations, tolerances,
                         None if goal.start_time is None else float(goal.start_time))


def fill_derivatives(times, positions, velocities, accelerations, starts_at_rest, start_velocity):
    """Complete missing velocities/accelerations of the goal points (K,) for the quintic interpolation.

    The bridge from the current state is not part of this: it is the quintic from the desired state
    to the first point, so a point equal to the held position at the start means no motion before it.

    * Without velocities: those of a C2 cubic spline through the point positions, ending at rest;
      clamped to rest at the first point when the motion starts there from rest (``starts_at_rest``),
      otherwise clamped to ``start_velocity`` ((n,) rad/s) at the first knot (the caller then passes
      the desired state as that knot). One point: at rest.
    * Without accelerations: the spline's (no velocities given) or the central difference of the
      velocities; 0 at a last point at rest.
    """
    k, n = positions.shape
    if velocities is None:
        if k == 1:
            return np.zeros((1, n)), np.zeros((1, n))
        start_bc = (1, np.zeros(n)) if starts_at_rest else (1, np.asarray(start_velocity, dtype=float))
        spline = _ScipyCubicSpline(times, positions, axis=0, bc_type=(start_bc, (1, np.zeros(n))))
        velocities = spline(times, 1)
        velocities[-1] = 0.0  # clamped boundary, exactly
        if starts_at_rest:
            velocities[0] = 0.0
        if accelerations is None:
            accelerations = spline(times, 2)
            accelerations[-1] = 0.0
            if starts_at_rest:
                accelerations[0] = 0.0  # at rest there: nothing moves before the first point
    if accelerations is None:
        accelerations = np.gradient(velocities, times, axis=0) if k > 2 else np.zeros_like(velocities)
        accelerations[-1] = np.where(np.abs(velocities[-1]) <= VELOCITY_AT_REST, 0.0, accelerations[-1])
    return velocities, accelerations


def _real_roots(c):
    """Real roots of polynomials with ascending coefficients ``c`` ((R, 3) quadratics or (R, 4)
    cubics), as (R, 3) with NaN where there is none. Closed forms (quadratic formula; Cardano /
    trigonometric for the cubic), polished by two Newton steps; a vanishing leading coefficient
    falls back to the lower degree. Each polynomial is divided by its largest coefficient first (the
    roots stay): the powers of a tiny leading coefficient (a joint that barely moves) underflowed to 0."""
    c = np.asarray(c, dtype=float)
    roots = np.full((c.shape[0], 3), np.nan)
    c = c / (np.max(np.abs(c), axis=1) + 1e-300)[:, None]
    if c.shape[1] == 4:
        cubic = np.abs(c[:, 3]) > 1e-9
        a, b, cc, d = (c[cubic, i] for i in (3, 2, 1, 0))
        p = (3 * a * cc - b * b) / (3 * a * a)
        q = (2 * b ** 3 - 9 * a * b * cc + 27 * a * a * d) / (27 * a ** 3)
        shift = -b / (3 * a)
        three = 4 * p ** 3 + 27 * q * q < 0
        r = np.full((a.size, 3), np.nan)
        p3 = np.where(three, p, -1.0)                         # p < 0 whenever three roots are real
        m = 2 * np.sqrt(-p3 / 3)
        theta = np.arccos(np.clip(3 * q / (2 * p3) * np.sqrt(-3 / p3), -1.0, 1.0)) / 3
        for k in range(3):
            r[:, k] = np.where(three, m * np.cos(theta - 2 * np.pi * k / 3), np.nan)
        disc = np.sqrt(np.maximum(q * q / 4 + p ** 3 / 27, 0.0))
        r[:, 0] = np.where(three, r[:, 0], np.cbrt(-q / 2 + disc) + np.cbrt(-q / 2 - disc))
        r += shift[:, None]
        for _ in range(2):
            f = ((a[:, None] * r + b[:, None]) * r + cc[:, None]) * r + d[:, None]
            df = (3 * a[:, None] * r + 2 * b[:, None]) * r + cc[:, None]
            r = np.where(np.abs(df) > 0, r - f / np.where(np.abs(df) > 0, df, 1.0), r)
        roots[cubic] = r
        rest = ~cubic
        roots[rest, :2] = _real_roots(c[rest, :3])[:, :2]
        return roots
    quadratic = np.abs(c[:, 2]) > 1e-9
    a, b, cc = c[:, 2], c[:, 1], c[:, 0]
    disc = b * b - 4 * a * cc
    ok = quadratic & (disc >= 0)
    sq = np.sqrt(np.where(ok, disc, 0.0))
    den = np.where(ok, 2 * a, 1.0)
    roots[ok, 0] = ((-b - sq) / den)[ok]
    roots[ok, 1] = ((-b + sq) / den)[ok]
    linear = ~quadratic & (np.abs(b) > 1e-9)
    roots[linear, 0] = -cc[linear] / b[linear]
    return roots


def _segment_peaks(traj, t_from, order, period):
    """Times and values of the extrema (interior and knots) of derivative ``order`` (1 velocity, 2 acceleration)
    of each polynomial piece of ``traj`` that ends after ``t_from`` and spans more than one bus
    ``period`` (s): (times (P,), values (P, n)). Between the two setpoints of a piece of one period
    the drive interpolates, so only longer pieces play their own interior.

    Velocity extrema are roots of the (cubic) acceleration, acceleration extrema roots of the
    (quadratic) jerk, per piece and joint, all at once.
    """
    bp = traj.breakpoints
    n = traj.coefficients.shape[2]
    pieces = np.flatnonzero((bp[1:] > t_from) & (np.diff(bp) > period * (1.0 + 1e-9)))
    d = traj.degree
    if pieces.size == 0 or d < order + 2:
        return np.empty(0), np.empty((0, n))
    k = np.arange(order + 1, d + 1)
    factor = np.array([math.factorial(i) / math.factorial(i - order - 1) for i in k])
    der = traj.coefficients[pieces, order + 1:, :] * factor[None, :, None]   # (S, deg + 1, n)
    der = np.moveaxis(der, 2, 1).reshape(-1, d - order)                     # (S * n, deg + 1)
    if der.shape[1] > 4:
        raise ValueError(f"peak search supports pieces up to degree 5, got {d}")
    roots = _real_roots(der)
    seg = pieces[np.arange(der.shape[0]) // n]
    length = (bp[seg + 1] - bp[seg])[:, None]
    inside = np.isfinite(roots) & (roots > 0) & (roots < length)
    r_idx, c_idx = np.nonzero(inside)
    # Interior extrema and the knots themselves (a peak at a knot between two bus samples).
    times = np.concatenate([bp[seg[r_idx]] + roots[r_idx, c_idx], bp[pieces], bp[pieces + 1]])
    times = np.unique(times[times >= t_from])
    if times.size == 0:
        return times, np.empty((0, n))
    samples = traj.sample(times)
    return times, (samples.velocities if order == 1 else samples.accelerations)


def check_fine_interpolation(traj, t_from, t_goal, limits, config, joint_names):
    """Reject when ``traj`` from ``t_from`` (s) is beyond a position, velocity, acceleration or jerk limit.

    Checked at every bus cycle and at the velocity and acceleration peaks of every quintic piece
    longer than a bus period (so a client's sparse points cannot hide an overshoot between cycles;
    the points of a plan sampled at the bus period are the setpoints themselves). Jerk is what the
    drives play: the change of acceleration from one bus cycle to the next over the period, against
    ``limits.max_jerk`` (inf: not checked). The message names the joint, the time from the
    trajectory start ``t_goal`` and the value.

    Raises
    ------
    TrajectoryRejected
        INVALID_GOAL.
    """
    tau = np.arange(t_from, traj.end_time + config.period, config.period)
    samples = traj.sample(tau)
    v_peak_t, v_peak = _segment_peaks(traj, t_from, 1, config.period)
    a_peak_t, a_peak = _segment_peaks(traj, t_from, 2, config.period)
    v_times, v_values = np.concatenate([tau, v_peak_t]), np.vstack([samples.velocities, v_peak])
    a_times, a_values = np.concatenate([tau, a_peak_t]), np.vstack([samples.accelerations, a_peak])
    jerks = np.diff(samples.accelerations, axis=0) / config.period
    c = config
    # (quantity, times, values, excess over the allowed bound, limit named, which, unit)
    checks = (
        ("position", tau, samples.positions, samples.positions - limits.upper - c.position_limit_tolerance,
         limits.upper, "upper limit", "rad"),
        ("position", tau, samples.positions, limits.lower - samples.positions - c.position_limit_tolerance,
         limits.lower, "lower limit", "rad"),
        ("velocity", v_times, v_values, np.abs(v_values) - limits.max_velocity * (1 + c.velocity_limit_tolerance
                                                                                + LIMIT_CHECK_RTOL),
         limits.max_velocity, "limit", "rad/s"),
        ("acceleration", a_times, a_values, np.abs(a_values) - limits.max_acceleration * (
            1 + c.acceleration_limit_tolerance + LIMIT_CHECK_RTOL), limits.max_acceleration, "limit", "rad/s^2"),
        ("jerk (acceleration change per bus cycle)", tau[1:], jerks, np.abs(jerks) - limits.max_jerk * (
            1 + c.jerk_limit_tolerance + LIMIT_CHECK_RTOL), limits.max_jerk, "limit", "rad/s^3"),
    )
    for quantity, times, values, excess, limit, which, unit in checks:
        bad = excess > 0.0
        if np.any(bad):
            rows, cols = np.nonzero(bad)
            first = int(np.argmin(times[rows]))
            i, j = rows[first], cols[first]
            raise TrajectoryRejected(
                f"trajectory fine interpolation at t = {times[i] - t_goal:.4f} s from the trajectory start: "
                f"{joint_names[j]} {quantity} {values[i, j]:.9g} {unit} beyond its {which} "
                f"{limit[j]:.6g} {unit}", Code.INVALID_GOAL)
