"""Timed joint trajectories: the waypoint dataclass, samples, sampling at the servo period, limit checks.

Every continuous trajectory of the package (``spline.QuinticSegment``, ``spline.QuinticSegments``,
``spline.QuinticSpline``, ``spline.CubicSpline``, ``spline.LinearInterpolation``,
``timing.PathTrajectory``) has the same interface, that of ros_control's
joint_trajectory_controller segments:

* ``start_time``, ``end_time`` : float, s;
* ``sample(t)`` with ``t`` a float or an ``(M,)`` array, s -> :class:`TrajectorySamples`;
* before ``start_time`` it holds the start state, after ``end_time`` it holds the end state
  (position, velocity and acceleration of that boundary, jerk zero; a trajectory that ends at
  rest therefore holds its end position with zero velocity and acceleration).

:func:`sample_at_period` samples any of them on the servo grid (1 kHz) in one vectorised call.
"""
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from industrial_motion.errors import InvalidInput, JointLimitViolation

#: Relative tolerance of the sampled limit check (issue 4: every sample within limits to 1e-6).
LIMIT_CHECK_RTOL = 1e-6
#: Guard against floating-point drift when counting servo periods, in periods (dimensionless).
PERIOD_COUNT_EPS = 1e-9


def as_finite_array(name, value, shape=None, dtype=float):
    """Return ``value`` as a float array, raising :class:`InvalidInput` naming ``name`` if it has
    NaN/inf entries or a shape other than ``shape`` (``None`` entries of ``shape`` match any size)."""
    arr = np.asarray(value, dtype=dtype)
    if shape is not None:
        ok = arr.ndim == len(shape) and all(want is None or want == got
                                            for want, got in zip(shape, arr.shape))
        if not ok:
            raise InvalidInput(f"{name} has shape {arr.shape}, expected {tuple(shape)}")
    if not np.all(np.isfinite(arr)):
        bad = tuple(int(i) for i in np.argwhere(~np.isfinite(arr))[0])
        where = "[" + ", ".join(str(i) for i in bad) + "]" if bad else ""
        raise InvalidInput(f"{name}{where} = {arr[bad]} is not finite")
    return arr


def as_positive_limits(name, value, n):
    """Return an ``(n,)`` array of strictly positive finite limits, else raise :class:`InvalidInput`."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        arr = np.full(n, float(arr))
    arr = as_finite_array(name, arr, shape=(n,))
    if np.any(arr <= 0.0):
        j = int(np.argmax(arr <= 0.0))
        raise InvalidInput(f"{name}[{j}] = {arr[j]} must be > 0")
    return arr


@dataclass(frozen=True)
class KinematicState:
    """Position, velocity and acceleration of every joint at one instant.

    Attributes
    ----------
    position : (n,) array, rad
    velocity : (n,) array, rad/s
    acceleration : (n,) array, rad/s^2
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    @classmethod
    def at_rest(cls, position):
        """State at ``position`` ((n,) rad) with zero velocity and acceleration."""
        p = as_finite_array("position", position, shape=(None,))
        return cls(p, np.zeros_like(p), np.zeros_like(p))


@dataclass(frozen=True)
class TrajectorySamples:
    """Samples of a trajectory at times ``t``.

    Attributes
    ----------
    t : (M,) array, s
    positions : (M, n) array, rad
    velocities : (M, n) array, rad/s
    accelerations : (M, n) array, rad/s^2
    jerks : (M, n) array, rad/s^3
    """

    t: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    jerks: np.ndarray

    def state(self, i):
        """The :class:`KinematicState` of sample ``i``."""
        return KinematicState(self.positions[i], self.velocities[i], self.accelerations[i])

    def whole_periods(self, period):
        """These samples without the last one when it follows the one before by less than ``period``
        (s): the end, sampled after the last bus cycle (:func:`sample_at_period`). The trajectory
        server holds the end from the next cycle on and never plays the quintic of that short piece,
        whose rounding over a piece of 1e-7 s reads as a jerk of 10^7 rad/s^3."""
        if self.t.shape[0] < 3 or self.t[-1] - self.t[-2] >= period * (1.0 - 1e-6):
            return self
        return TrajectorySamples(self.t[:-1], self.positions[:-1], self.velocities[:-1], self.accelerations[:-1],
                                 self.jerks[:-1])


@dataclass(frozen=True)
class JointTrajectory:
    """Timed waypoints (trajectory_msgs/JointTrajectory without the header).

    Attributes
    ----------
    joint_names : tuple of str, length n
    times : (K,) array, s from the start of the trajectory (time_from_start), strictly increasing
    positions : (K, n) array, rad
    velocities : (K, n) array, rad/s
    accelerations : (K, n) array, rad/s^2

    Raises
    ------
    InvalidInput
        On mismatched shapes, NaN/inf, or times that do not strictly increase.
    """

    joint_names: Tuple[str, ...]
    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray

    def __post_init__(self):
        names = tuple(self.joint_names)
        object.__setattr__(self, "joint_names", names)
        n = len(names)
        times = as_finite_array("times", self.times, shape=(None,))
        k = times.shape[0]
        if k < 1:
            raise InvalidInput("times is empty: a trajectory needs at least one point")
        for field in ("positions", "velocities", "accelerations"):
            object.__setattr__(self, field, as_finite_array(field, getattr(self, field), shape=(k, n)))
        object.__setattr__(self, "times", times)
        dt = np.diff(times)
        if np.any(dt <= 0.0):
            i = int(np.argmax(dt <= 0.0))
            raise InvalidInput(f"times must strictly increase: times[{i + 1}] = {times[i + 1]} "
                               f"<= times[{i}] = {times[i]}")

    @property
    def duration(self):
        """Time of the last point, s."""
        return float(self.times[-1])

    def state(self, i):
        """The :class:`KinematicState` of waypoint ``i``."""
        return KinematicState(self.positions[i], self.velocities[i], self.accelerations[i])


def sample_at_period(traj, period, t0=None, t1=None):
    """Sample a continuous trajectory every ``period`` seconds, vectorised.

    Parameters
    ----------
    traj : continuous trajectory (``start_time``, ``end_time``, ``sample``)
    period : float, s, > 0 (the servo / bus period, 0.001 s at 1 kHz)
    t0, t1 : float, s, optional
        First and last time of the grid; default ``traj.start_time`` and ``traj.end_time``.
        The grid is ``t0 + k * period`` for every k with ``t0 + k * period <= t1``; the end time
        itself is sampled too when it does not fall on the grid, so the final state is always seen.

    Returns
    -------
    TrajectorySamples
        With ``M`` samples.
    """
    if not np.isfinite(period) or period <= 0.0:
        raise InvalidInput(f"period = {period} s must be a finite value > 0")
    t0 = traj.start_time if t0 is None else float(t0)
    t1 = traj.end_time if t1 is None else float(t1)
    if not (np.isfinite(t0) and np.isfinite(t1)) or t1 < t0:
        raise InvalidInput(f"sampling window [t0, t1] = [{t0}, {t1}] s is not a finite increasing interval")
    count = int(np.floor((t1 - t0) / period + PERIOD_COUNT_EPS)) + 1
    t = t0 + period * np.arange(count)
    if t1 - t[-1] > PERIOD_COUNT_EPS * period:
        t = np.append(t, t1)
    return traj.sample(t)


@dataclass(frozen=True)
class LimitCheck:
    """Worst ratio of |velocity| and |acceleration| to the limit over a set of samples.

    Attributes
    ----------
    velocity_ratio, acceleration_ratio : float
        max over samples and joints of |q̇_j| / max_velocity_j and |q̈_j| / max_acceleration_j.
    velocity_joint, acceleration_joint : int
        Joint index of each worst ratio.
    velocity_time, acceleration_time : float, s
        Time of each worst ratio.
    rtol : float
        Relative tolerance the check used.
    """

    velocity_ratio: float
    acceleration_ratio: float
    velocity_joint: int
    acceleration_joint: int
    velocity_time: float
    acceleration_time: float
    rtol: float

    @property
    def ok(self):
        """True when every sample is within the limits up to ``rtol``."""
        return self.velocity_ratio <= 1.0 + self.rtol and self.acceleration_ratio <= 1.0 + self.rtol

    @property
    def velocity_violation(self):
        """Relative excess of the worst velocity over its limit (0 when within)."""
        return max(0.0, self.velocity_ratio - 1.0)

    @property
    def acceleration_violation(self):
        """Relative excess of the worst acceleration over its limit (0 when within)."""
        return max(0.0, self.acceleration_ratio - 1.0)


def check_limits(samples, max_velocity, max_acceleration, rtol=LIMIT_CHECK_RTOL):
    """Compare sampled velocities and accelerations with per-joint limits.

    Parameters
    ----------
    samples : TrajectorySamples with ``M`` samples of ``n`` joints
    max_velocity : (n,) array, rad/s, > 0
    max_acceleration : (n,) array, rad/s^2, > 0
    rtol : float
        Relative tolerance (default 1e-6).

    Returns
    -------
    LimitCheck
    """
    n = samples.positions.shape[1]
    vmax = as_positive_limits("max_velocity", max_velocity, n)
    amax = as_positive_limits("max_acceleration", max_acceleration, n)
    rv = np.abs(samples.velocities) / vmax
    ra = np.abs(samples.accelerations) / amax
    iv = np.unravel_index(int(np.argmax(rv)), rv.shape)
    ia = np.unravel_index(int(np.argmax(ra)), ra.shape)
    return LimitCheck(float(rv[iv]), float(ra[ia]), int(iv[1]), int(ia[1]),
                      float(samples.t[iv[0]]), float(samples.t[ia[0]]), rtol)


def require_within_limits(samples, max_velocity, max_acceleration, joint_names=None,
                          rtol=LIMIT_CHECK_RTOL):
    """Raise :class:`JointLimitViolation` naming joint, time, value and limit if a sample exceeds a limit."""
    check = check_limits(samples, max_velocity, max_acceleration, rtol)
    if check.ok:
        return check
    vmax = np.broadcast_to(max_velocity, (samples.positions.shape[1],))
    amax = np.broadcast_to(max_acceleration, (samples.positions.shape[1],))
    if check.velocity_ratio > 1.0 + rtol:
        j = check.velocity_joint
        name = joint_names[j] if joint_names else f"joint {j}"
        raise JointLimitViolation(f"velocity of {name} at t = {check.velocity_time:.4f} s is "
                                  f"{check.velocity_ratio * vmax[j]:.6g} rad/s > limit {vmax[j]:.6g} rad/s")
    j = check.acceleration_joint
    name = joint_names[j] if joint_names else f"joint {j}"
    raise JointLimitViolation(f"acceleration of {name} at t = {check.acceleration_time:.4f} s is "
                              f"{check.acceleration_ratio * amax[j]:.6g} rad/s^2 > limit {amax[j]:.6g} rad/s^2")


def stack_samples(t, positions, velocities, accelerations, jerks):
    """Build :class:`TrajectorySamples` from arrays (no copy); ``t`` is made 1-D."""
    return TrajectorySamples(np.atleast_1d(np.asarray(t, dtype=float)), positions, velocities,
                             accelerations, jerks)


def sample_times(t):
    """Return ``t`` (float or array-like, s) as a finite 1-D float array, else raise :class:`InvalidInput`."""
    arr = np.atleast_1d(np.asarray(t, dtype=float))
    if arr.ndim != 1:
        raise InvalidInput(f"sample times have shape {arr.shape}, expected a scalar or (M,)")
    if not np.all(np.isfinite(arr)):
        raise InvalidInput(f"sample time {arr[~np.isfinite(arr)][0]} is not finite")
    return arr


def hold_outside(t, start_time, end_time, start_state: Optional[KinematicState],
                 end_state: Optional[KinematicState], samples_arrays):
    """Overwrite, in place, rows of ``samples_arrays`` (pos, vel, acc, jerk, each (M, n)) whose
    time is before ``start_time`` / after ``end_time`` with the held boundary state (jerk zero)."""
    pos, vel, acc, jerk = samples_arrays
    before = t < start_time
    after = t > end_time
    for mask, state in ((before, start_state), (after, end_state)):
        if np.any(mask):
            pos[mask] = state.position
            vel[mask] = state.velocity
            acc[mask] = state.acceleration
            jerk[mask] = 0.0


class SampledAtPeriod:
    """Mixin of the continuous trajectories (``start_time``, ``end_time``, ``sample``): their samples every
    ``period`` from start to end, computed once per period. The jerk-limited timing's fine-interpolation check
    and the planner both sample the final trajectory at the bus period."""

    def samples_every(self, period):
        """``sample_at_period(self, period)``, memoised; its arrays are read-only (shared)."""
        memo = self.__dict__.setdefault("_samples_every", {})
        if period not in memo:
            samples = sample_at_period(self, period)
            for array in (samples.t, samples.positions, samples.velocities, samples.accelerations, samples.jerks):
                array.setflags(write=False)
            memo[period] = samples
        return memo[period]


class PathTrajectory(SampledAtPeriod):
    """Continuous trajectory ``q(s(t))`` of a TOPP solution: ``s(t)`` piecewise constant acceleration
    on the grid, ``q`` the C2 joint path.

    .. math:: q̇ = q'(s) ṡ, \\quad q̈ = q'(s) s̈ + q''(s) ṡ^2, \\quad \\dddot q = q'''(s) ṡ^3 + 3 q''(s) ṡ s̈

    (the jerk is the one inside grid intervals; the acceleration steps at grid points).
    Holds the start state before ``start_time`` and the end state after ``end_time``.

    Parameters
    ----------
    path : GeometricPath
    solution : GridSolution
    t0 : float, s — time of the first grid point
    """

    def __init__(self, path, solution, t0=0.0):
        self.path = path
        self.solution = solution
        self.grid = solution.grid
        self.times = solution.times + float(t0)
        self.sd = np.sqrt(np.maximum(solution.x, 0.0))
        self.u = np.append(solution.u, 0.0)  # u of the last point only used for holding
        self.start_time = float(self.times[0])
        self.end_time = float(self.times[-1])
        self.start_state = self._grid_state(0, solution.u[0] if solution.u.size else 0.0)
        self.end_state = self._grid_state(-1, solution.u[-1] if solution.u.size else 0.0)

    def _grid_state(self, k, u):
        """Joint state at grid point ``k`` from its exact ``(s, ṡ)`` and the path acceleration ``u``."""
        s = self.grid[k:k + 1] if k >= 0 else self.grid[k:]
        sd = self.sd[k]
        d1 = self.path(s, 1)[0]
        return KinematicState(self.path(s, 0)[0], d1 * sd, d1 * u + self.path(s, 2)[0] * sd * sd)

    @property
    def duration(self):
        """``end_time - start_time``, s."""
        return self.end_time - self.start_time

    def path_state(self, t):
        """Path parameter, speed and acceleration (s rad, ṡ rad/s, s̈ rad/s²) at times ``t`` ((M,))."""
        t = np.clip(t, self.start_time, self.end_time)
        n_int = self.grid.shape[0] - 1
        idx = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, max(n_int - 1, 0))
        tau = t - self.times[idx]
        u = self.u[idx]
        sd = np.maximum(self.sd[idx] + u * tau, 0.0)
        s = np.clip(self.grid[idx] + self.sd[idx] * tau + 0.5 * u * tau * tau, self.grid[idx],
                    self.grid[np.minimum(idx + 1, n_int)])
        return s, sd, u

    def _evaluate(self, t):
        s, sd, u = self.path_state(t)
        d1 = self.path(s, 1)
        d2 = self.path(s, 2)
        sdc = sd[:, None]
        uc = u[:, None]
        pos = self.path(s, 0)
        vel = d1 * sdc
        acc = d1 * uc + d2 * sdc * sdc
        jerk = self.path(s, 3) * sdc ** 3 + 3.0 * d2 * sdc * uc
        return [pos, vel, acc, jerk]

    def sample(self, t):
        """Sample at times ``t`` (float or (M,) array, s) -> TrajectorySamples (rad, rad/s, rad/s², rad/s³)."""
        t = sample_times(t)
        arrays = self._evaluate(t)
        hold_outside(t, self.start_time, self.end_time, self.start_state, self.end_state, arrays)
        at_end = t >= self.end_time
        if np.any(at_end):
            arrays[0][at_end] = self.end_state.position
            arrays[1][at_end] = self.end_state.velocity
            arrays[2][at_end] = self.end_state.acceleration
            arrays[3][at_end] = 0.0
        return stack_samples(t, *arrays)
