"""The entry point of the time parameterization (paper §III.C): joint waypoints and limits in, a timed
path out — :func:`time_parameterize`, jerk-limited (:mod:`industrial_motion.timing.jerk`) or
time-optimal under velocity and acceleration limits (:mod:`industrial_motion.timing.topp`).
"""
from dataclasses import dataclass
from functools import cached_property
from typing import Optional, Tuple, Union

import numpy as np

from industrial_motion.errors import InvalidInput
from industrial_motion.timing.constraints import (JointAccelerationConstraint, JointVelocityConstraint,
                                                  PathConstraint)
from industrial_motion.timing.grid import BoundaryStateOffPath, GridSolution, make_grid
from industrial_motion.timing.jerk import SmoothedPathTrajectory, knot_waypoints, solve_jerk_limited
from industrial_motion.timing.path import GeometricPath, chord_tangent
from industrial_motion.timing.spline import validate_scaling
from industrial_motion.timing.topp import solve_fastest
from industrial_motion.timing.trajectory import (JointTrajectory, PathTrajectory, as_finite_array, as_positive_limits,
                                                 sample_at_period)

#: Number of grid intervals over the whole path, about (each waypoint interval gets at least one).
DEFAULT_GRID_INTERVALS = 250
#: Largest angle between a requested boundary velocity and the path tangent, rad.
TANGENT_TOLERANCE = 1e-3


@dataclass(frozen=True)
class TimedPath:
    """Result of :func:`time_parameterize`.

    Attributes
    ----------
    trajectory : PathTrajectory or SmoothedPathTrajectory (jerk-limited) — the continuous,
        limit-compliant trajectory to sample
    waypoints : JointTrajectory — the input waypoints with time_from_start, velocities and
        accelerations (acceleration at a waypoint: mean of its two one-sided values); computed on first
        access (a sequence, which samples :attr:`trajectory`, never needs it)
    joint_names : tuple of str
    path : GeometricPath
    constraints : tuple of PathConstraint, scaled as used
    solution : GridSolution
    max_velocity, max_acceleration : (n,) arrays, the scaled joint limits, rad/s, rad/s²
    max_jerk : (n,) array, rad/s³, the scaled jerk limits of a jerk-limited timing, else None
    """

    trajectory: Union[PathTrajectory, SmoothedPathTrajectory]
    joint_names: Tuple[str, ...]
    path: GeometricPath
    constraints: Tuple[PathConstraint, ...]
    solution: GridSolution
    max_velocity: np.ndarray
    max_acceleration: np.ndarray
    grid_intervals: int = DEFAULT_GRID_INTERVALS
    max_jerk: Optional[np.ndarray] = None
    knot_index: Optional[np.ndarray] = None

    @cached_property
    def waypoints(self) -> JointTrajectory:
        if self.max_jerk is not None:
            return knot_waypoints(self.trajectory, self.joint_names)
        return _waypoints_at_knots(self.path, self.solution, self.knot_index, self.joint_names)

    @property
    def duration(self):
        """Duration of the motion, s."""
        return self.trajectory.duration

    def sampled_waypoints(self, period):
        """The continuous trajectory sampled every ``period`` s from its start, as timed waypoints.

        For a trajectory message to a fine interpolator running at the same period: sampled on the
        same grid, it reproduces these (limit-compliant) samples exactly. Between sparse waypoints
        any re-interpolation overshoots, because the time-optimal acceleration steps; the bench
        measures QuinticSegments through the waypoints of :attr:`waypoints` exceeding the
        acceleration limit.

        Returns
        -------
        JointTrajectory
            ``ceil(duration / period) + 1`` points, the last at ``duration``.
        """
        s = sample_at_period(self.trajectory, period)
        return JointTrajectory(self.joint_names, s.t - s.t[0], s.positions, s.velocities,
                               s.accelerations)


def _boundary_tangent(name, velocity, waypoints, at_end):
    """Unit path tangent to clamp at a boundary with non-zero ``velocity`` ((n,) rad/s)."""
    speed = float(np.linalg.norm(velocity))
    if speed == 0.0:
        return None
    direction = velocity / speed
    chord = chord_tangent(waypoints, at_end)
    if float(direction @ chord) <= 0.0:
        raise BoundaryStateOffPath(f"{name} = {np.array2string(velocity, precision=4)} rad/s points away from "
                                   f"the path (its {'last' if at_end else 'first'} segment goes along "
                                   f"{np.array2string(chord, precision=4)})")
    return direction


def _path_speed_from(name, velocity, tangent):
    """Path speed ṡ for a joint velocity along ``tangent`` (n,), checking it is along the path."""
    norm_t2 = float(tangent @ tangent)
    sd = float(velocity @ tangent) / norm_t2
    residual = np.linalg.norm(velocity - sd * tangent)
    if residual > TANGENT_TOLERANCE * max(np.linalg.norm(velocity), 1e-12) or sd < 0.0:
        raise BoundaryStateOffPath(f"{name} = {np.array2string(velocity, precision=4)} rad/s is not along the "
                                   f"path tangent {np.array2string(tangent, precision=4)}")
    return sd


def time_parameterize(waypoints, model_or_limits, velocity_scaling=1.0, acceleration_scaling=1.0,
                      cartesian=None, start_velocity=None, end_velocity=None, start_acceleration=None,
                      constraints=(), grid_intervals=DEFAULT_GRID_INTERVALS, jerk_limited=False):
    """Timing of a joint path within joint (and Cartesian) limits: time-optimal under v / a, or jerk-limited.

    Parameters
    ----------
    waypoints : (K, n) array, rad, K >= 2, consecutive waypoints distinct
    model_or_limits : RobotModel (its ``limits``) or JointLimits
    velocity_scaling, acceleration_scaling : float in (0, 1] — multiply the joint limits and the
        Cartesian max_trans_vel / max_rot_vel and max_trans_acc / max_trans_dec (MoveIt / Pilz);
        acceleration_scaling also multiplies the jerk limits
    cartesian : CartesianConstraint, optional — LIN / CIRC limits (commanded speed ``v`` is not scaled)
    start_velocity, end_velocity : (n,) array, rad/s, optional (default rest) — must be along the
        path; the spline is clamped tangent to them
    start_acceleration : (n,) array, rad/s², optional — its component along the path tangent is
        imposed on the first grid interval (the normal component is set by the path curvature)
    constraints : sequence of PathConstraint — further constraints
    grid_intervals : int — about this many grid intervals (at least one per waypoint interval)
    jerk_limited : bool — also within ``max_jerk``, rest to rest (:mod:`industrial_motion.timing.jerk`)

    Returns
    -------
    TimedPath

    Raises
    ------
    InvalidInput
        NaN/inf, mismatched joint counts, limits ≤ 0, scaling outside (0, 1], coincident waypoints,
        a jerk-limited timing with a boundary velocity / acceleration or without finite jerk limits.
    UnreachableSpeed
        A boundary speed the limits cannot honour (asked to pass at speed where a stop is needed).
    BoundaryStateOffPath
        A boundary velocity / acceleration not along the path.
    """
    q = as_finite_array("waypoints", waypoints, shape=(None, None))
    n = q.shape[1]
    vs = validate_scaling("velocity_scaling", velocity_scaling)
    acs = validate_scaling("acceleration_scaling", acceleration_scaling)
    limits = getattr(model_or_limits, "limits", model_or_limits)
    vmax, amax, jmax = _scaled_limits(limits, n, vs, acs, jerk_limited)
    names = tuple(limits.joint_names)
    if len(names) != n:
        raise InvalidInput(f"waypoints have {n} joints but joint_names has {len(names)}")
    v0, v1, a0 = _boundary_inputs(n, start_velocity, end_velocity, start_acceleration, jerk_limited)
    if q.shape[0] < 2:
        raise InvalidInput(f"waypoints has {q.shape[0]} point(s); a path needs at least 2")
    path, sd0, sd1, u_first = _path_through(q, v0, v1, a0)
    all_constraints = [JointVelocityConstraint(vmax), JointAccelerationConstraint(amax)]
    all_constraints.extend(c.scaled(vs, acs) for c in ((cartesian,) if cartesian else ()) + tuple(constraints))
    grid, knot_index = make_grid(path.knots, grid_intervals)
    if jerk_limited:
        trajectory, solution = solve_jerk_limited(path, all_constraints, grid, vmax, amax, jmax)
    else:
        solution = solve_fastest(path, all_constraints, grid, sd0 ** 2, sd1 ** 2, u_first)
        trajectory = PathTrajectory(path, solution)
    return TimedPath(trajectory, names, path, tuple(all_constraints), solution, vmax, amax, int(grid_intervals),
                     jmax, knot_index)


def _boundary_inputs(n, start_velocity, end_velocity, start_acceleration, jerk_limited):
    """Boundary velocities (n,) rad/s (rest by default) and start acceleration (n,) rad/s² or None."""
    v0 = np.zeros(n) if start_velocity is None else as_finite_array("start_velocity", start_velocity, shape=(n,))
    v1 = np.zeros(n) if end_velocity is None else as_finite_array("end_velocity", end_velocity, shape=(n,))
    a0 = None if start_acceleration is None else as_finite_array("start_acceleration", start_acceleration,
                                                                  shape=(n,))
    if jerk_limited and (np.any(v0 != 0.0) or np.any(v1 != 0.0) or a0 is not None):
        raise InvalidInput("the jerk-limited timing is rest to rest: start_velocity, end_velocity and "
                           "start_acceleration must be left unset (use jerk_limited=False)")
    return v0, v1, a0


def _scaled_limits(limits, n, velocity_scaling, acceleration_scaling, jerk_limited):
    """Scaled (max_velocity, max_acceleration, max_jerk or None) (n,) arrays of ``limits``."""
    vmax_raw = np.asarray(limits.max_velocity, dtype=float)
    amax_raw = np.asarray(limits.max_acceleration, dtype=float)
    if vmax_raw.shape != (n,) or amax_raw.shape != (n,):
        raise InvalidInput(f"waypoints have {n} joints but the limits have {vmax_raw.shape} velocity and "
                           f"{amax_raw.shape} acceleration entries")
    vmax = as_positive_limits("max_velocity", vmax_raw, n) * velocity_scaling
    amax = as_positive_limits("max_acceleration", amax_raw, n) * acceleration_scaling
    if not jerk_limited:
        return vmax, amax, None
    jerk = getattr(limits, "max_jerk", None)
    jerk = np.full(n, np.inf) if jerk is None else np.asarray(jerk, dtype=float)
    if jerk.shape != (n,) or not np.all(np.isfinite(jerk)):
        raise InvalidInput(f"jerk-limited timing needs {n} finite max_jerk values, got {jerk}")
    return vmax, amax, as_positive_limits("max_jerk", jerk, n) * acceleration_scaling


def _path_through(q, v0, v1, a0):
    """GeometricPath through ``q`` tangent to the boundary velocities, the boundary path speeds
    (ṡ0, ṡ1, rad/s) and the start path acceleration (rad/s², or None)."""
    t_start = _boundary_tangent("start_velocity", v0, q, at_end=False)
    t_end = _boundary_tangent("end_velocity", v1, q, at_end=True)
    path = GeometricPath(q, start_tangent=t_start, end_tangent=t_end)
    tangent0 = path(np.zeros(1), 1)[0]
    tangent1 = path(np.array([path.length]), 1)[0]
    sd0 = _path_speed_from("start_velocity", v0, tangent0)
    sd1 = _path_speed_from("end_velocity", v1, tangent1)
    u_first = None
    if a0 is not None:
        normal = path(np.zeros(1), 2)[0] * sd0 ** 2
        u_first = float((a0 - normal) @ tangent0 / (tangent0 @ tangent0))
    return path, sd0, sd1, u_first


def _waypoints_at_knots(path, solution, knot_index, names):
    """JointTrajectory at the waypoints: times, q'ṡ and the mean one-sided q'u + q''ṡ²."""
    s = path.knots
    x = solution.x[knot_index]
    sd = np.sqrt(np.maximum(x, 0.0))
    u = solution.u
    u_right = np.append(u, u[-1])[knot_index]
    u_left = np.concatenate([u[:1], u])[knot_index]
    d1 = path(s, 1)
    d2 = path(s, 2)
    acc = d1 * (0.5 * (u_left + u_right))[:, None] + d2 * x[:, None]
    return JointTrajectory(names, solution.times[knot_index], path.waypoints.copy(), d1 * sd[:, None], acc)
