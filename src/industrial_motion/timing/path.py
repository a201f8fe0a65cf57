"""The geometric path of the time parameterization: a C2 cubic spline ``q(s)`` through the joint
waypoints, parameterised by joint-space arc length ``s`` (rad). Its interface, ``path(s, order)``,
is toppra's: the constraints (:mod:`industrial_motion.timing.constraints`) and the solver
(:mod:`industrial_motion.timing.topp`) only evaluate it.
"""
import numpy as np
import scipy.interpolate

from industrial_motion.errors import InvalidInput
from industrial_motion.timing.trajectory import as_finite_array

#: Two consecutive waypoints closer than this in joint space are rejected, rad.
MIN_WAYPOINT_DISTANCE = 1e-9


class GeometricPath:
    """C2 geometric path through joint waypoints: cubic spline ``q(s)``, s = joint-space arc length.

    Parameters
    ----------
    waypoints : (K, n) array, rad, K >= 2, consecutive points distinct
    start_tangent, end_tangent : (n,) array, optional
        Clamp ``q'(0)`` / ``q'(L)`` (dimensionless, rad per rad of arc length); default
        ``not-a-knot`` ends (toppra's SplineInterpolator default). Used to make the path tangent to
        a non-zero start / end velocity.

    Attributes
    ----------
    waypoints : (K, n) array, rad
    knots : (K,) array, rad — arc length of each waypoint (the polyline's cumulative length)
    length : float, rad
    """

    def __init__(self, waypoints, start_tangent=None, end_tangent=None):
        q = as_finite_array("waypoints", waypoints, shape=(None, None))
        if q.shape[0] < 2:
            raise InvalidInput(f"waypoints has {q.shape[0]} point(s); a path needs at least 2")
        step = np.linalg.norm(np.diff(q, axis=0), axis=1)
        if np.any(step < MIN_WAYPOINT_DISTANCE):
            i = int(np.argmax(step < MIN_WAYPOINT_DISTANCE))
            raise InvalidInput(f"waypoints[{i}] and waypoints[{i + 1}] coincide (distance {step[i]:.3g} rad "
                               f"< {MIN_WAYPOINT_DISTANCE} rad)")
        self.waypoints = q
        self.knots = np.concatenate([[0.0], np.cumsum(step)])
        self.length = float(self.knots[-1])
        self.dof = q.shape[1]
        free_end = "not-a-knot" if q.shape[0] > 2 else (2, np.zeros(self.dof))
        bc_start = free_end if start_tangent is None else (1, np.asarray(start_tangent, dtype=float))
        bc_end = free_end if end_tangent is None else (1, np.asarray(end_tangent, dtype=float))
        if start_tangent is None and end_tangent is None:
            bc_start = bc_end = "not-a-knot"
        self.spline = scipy.interpolate.CubicSpline(self.knots, q, bc_type=(bc_start, bc_end))
        self._derivatives = [self.spline.derivative(k) for k in range(1, 4)]

    def __call__(self, s, order=0):
        """``d^order q / ds^order`` at ``s`` ((P,) array, rad) -> (P, n) (toppra's path interface)."""
        if order == 0:
            return self.spline(s)
        return self._derivatives[order - 1](s)


def chord_tangent(waypoints, at_end=False):
    """Unit direction (n,) of the first (or last) chord of ``waypoints`` (K, n)."""
    d = waypoints[-1] - waypoints[-2] if at_end else waypoints[1] - waypoints[0]
    return d / np.linalg.norm(d)
