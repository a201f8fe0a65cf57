"""Constraints of the time parameterization, separate from the algorithm (toppra's ``constraint/``).

With ``x = ṡ²`` and ``u = s̈`` every limit here is linear in ``(u, x)`` (Pham & Pham 2018):

* joint velocity   ``q'_j(s)² x ≤ v_j²``                          (:class:`JointVelocityConstraint`)
* joint accel.     ``-a_j ≤ q'_j(s) u + q''_j(s) x ≤ a_j``        (:class:`JointAccelerationConstraint`)
* TCP speed, rotation speed and TCP path acceleration along a LIN / CIRC
  (:class:`CartesianConstraint`).
"""
from dataclasses import dataclass

import numpy as np
import scipy.interpolate

from industrial_motion.errors import InvalidInput
from industrial_motion.model import rotations
from industrial_motion.timing.trajectory import as_finite_array, as_positive_limits


@dataclass(frozen=True)
class ConstraintRows:
    """Second-order rows ``lower ≤ a(s) s̈ + b(s) ṡ² ≤ upper`` at P path points, r rows each.

    Attributes
    ----------
    a, b, lower, upper : (P, r) arrays (units of the constrained quantity; ``lower ≤ 0 ≤ upper``)
    """

    a: np.ndarray
    b: np.ndarray
    lower: np.ndarray
    upper: np.ndarray


class PathConstraint:
    """A limit on the motion along a path, linear in ``(s̈, ṡ²)`` (toppra's constraint objects).

    Subclasses implement :meth:`speed_terms` (first order: ``c_k(s) ṡ² ≤ 1``, from which
    :meth:`speed_bound` gives ``ṡ² ≤ bound(s)``) and / or :meth:`rows` (second order), and
    :meth:`scaled` (velocity / acceleration scaling factors).
    """

    name = "constraint"

    def speed_terms(self, path, s):
        """First-order terms (P, m) ``c(s) ≥ 0`` of the constraint ``c_k(s) ṡ² ≤ 1`` (e.g.
        ``(q'_j / v_j)²``), or None when the constraint has no first-order part."""
        return None

    def speed_bound(self, path, s):
        """Upper bound (P,) of ``ṡ²`` at path points ``s`` ((P,) rad); ``inf`` where unbounded."""
        terms = self.speed_terms(path, s)
        if terms is None:
            return np.full(np.shape(s)[0], np.inf)
        with np.errstate(divide="ignore"):
            return 1.0 / np.max(terms, axis=1)

    def rows(self, path, s):
        """:class:`ConstraintRows` at ``s`` ((P,) rad), or None when there is no second-order row."""
        return None

    def scaled(self, velocity_scaling, acceleration_scaling):
        """The same constraint with its limits multiplied by the scaling factors."""
        return self


class JointVelocityConstraint(PathConstraint):
    """``|q̇_j| = |q'_j(s)| ṡ ≤ max_velocity_j`` for every joint.

    Parameters
    ----------
    max_velocity : (n,) array, rad/s, > 0
    """

    name = "joint velocity"

    def __init__(self, max_velocity):
        self.max_velocity = as_positive_limits("max_velocity", max_velocity, np.size(max_velocity))

    def speed_terms(self, path, s):
        return (path(s, 1) / self.max_velocity) ** 2

    def scaled(self, velocity_scaling, acceleration_scaling):
        return JointVelocityConstraint(self.max_velocity * velocity_scaling)


class JointAccelerationConstraint(PathConstraint):
    """``|q̈_j| = |q'_j(s) s̈ + q''_j(s) ṡ²| ≤ max_acceleration_j`` for every joint.

    Parameters
    ----------
    max_acceleration : (n,) array, rad/s², > 0
    """

    name = "joint acceleration"

    def __init__(self, max_acceleration):
        self.max_acceleration = as_positive_limits("max_acceleration", max_acceleration,
                                                   np.size(max_acceleration))

    def rows(self, path, s):
        a = path(s, 1)
        b = path(s, 2)
        upper = np.broadcast_to(self.max_acceleration, a.shape)
        return ConstraintRows(a, b, -upper, upper)

    def scaled(self, velocity_scaling, acceleration_scaling):
        return JointAccelerationConstraint(self.max_acceleration * acceleration_scaling)


class CartesianConstraint(PathConstraint):
    """Cartesian limits of a LIN / CIRC along the joint path.

    * TCP speed ``σ'(s) ṡ ≤ min(max_speed, max_trans_vel)`` — ``max_speed`` is the commanded
      speed ``v`` of the paper; in the cruise phase of a LIN the TCP moves at exactly this speed
      unless a joint limit binds;
    * rotation speed ``θ'(s) ṡ ≤ max_rot_vel``;
    * TCP path acceleration (rate of change of TCP speed, as Pilz's trapezoidal LIN profile)
      ``-max_trans_dec ≤ σ'(s) s̈ + σ''(s) ṡ² ≤ max_trans_acc``.

    ``σ(s)`` (TCP path length) and ``θ(s)`` (cumulative rotation angle) are C2 cubic splines through
    their values at the joint waypoints, so the module works on plain arrays; the centripetal
    acceleration of a CIRC is left to the joint acceleration limits.

    Parameters
    ----------
    tcp_path_length : (K,) array, m — cumulative TCP path length at each joint waypoint
        (``s_i`` of the Cartesian path), non-decreasing, first value arbitrary
    max_speed : float, m/s, > 0 — commanded TCP speed (not scaled by velocity scaling)
    max_trans_vel, max_trans_acc, max_trans_dec : float, m/s, m/s², m/s², > 0
    max_rot_vel : float, rad/s, > 0
    rotation_angle : (K,) array, rad, optional — cumulative TCP rotation angle at each waypoint
        (no rotation limit when omitted)

    Raises
    ------
    InvalidInput
        Limits ≤ 0, NaN/inf, decreasing path length.
    """

    name = "Cartesian"

    def __init__(self, tcp_path_length, max_speed, max_trans_vel, max_trans_acc, max_trans_dec,
                 max_rot_vel, rotation_angle=None):
        self.tcp_path_length = as_finite_array("tcp_path_length", tcp_path_length, shape=(None,))
        if np.any(np.diff(self.tcp_path_length) < 0.0):
            i = int(np.argmax(np.diff(self.tcp_path_length) < 0.0))
            raise InvalidInput(f"tcp_path_length must not decrease: tcp_path_length[{i + 1}] = "
                               f"{self.tcp_path_length[i + 1]} < tcp_path_length[{i}] = {self.tcp_path_length[i]}")
        self.rotation_angle = (None if rotation_angle is None else
                               as_finite_array("rotation_angle", rotation_angle,
                                               shape=self.tcp_path_length.shape))
        limits = dict(max_speed=max_speed, max_trans_vel=max_trans_vel, max_trans_acc=max_trans_acc,
                      max_trans_dec=max_trans_dec, max_rot_vel=max_rot_vel)
        for key, value in limits.items():
            value = float(value)
            if not (np.isfinite(value) and value > 0.0):
                raise InvalidInput(f"{key} = {value} must be a finite value > 0")
            setattr(self, key, value)
        self._bound_to = None

    @classmethod
    def from_limits(cls, tcp_path_length, max_speed, cartesian_limits, rotation_angle=None):
        """Build from a ``robot.CartesianLimits`` (max_trans_vel, max_trans_acc, max_trans_dec,
        max_rot_vel)."""
        c = cartesian_limits
        return cls(tcp_path_length, max_speed, c.max_trans_vel, c.max_trans_acc, c.max_trans_dec,
                   c.max_rot_vel, rotation_angle)

    @classmethod
    def from_joint_path(cls, joint_path, max_speed, cartesian_limits):
        """Build from a ``path.JointPath`` of a LIN / CIRC (its ``s`` (K,) m and ``angle`` (K,) rad)."""
        return cls.from_limits(joint_path.s, max_speed, cartesian_limits, joint_path.angle)

    @classmethod
    def from_poses(cls, base_M_tcp, max_speed, cartesian_limits):
        """Build from the TCP pose at each joint waypoint ((K, 4, 4)): path length = cumulative chord
        length, rotation angle = cumulative angle of the relative rotations."""
        poses = as_finite_array("base_M_tcp", base_M_tcp, shape=(None, 4, 4))
        p = poses[:, :3, 3]
        length = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
        r = poses[:, :3, :3]
        angle = np.concatenate([[0.0], np.cumsum(rotations.relative_angle(r[:-1], r[1:]))])
        return cls.from_limits(length, max_speed, cartesian_limits, angle)

    @property
    def speed_limit(self):
        """Binding TCP speed limit, m/s: min(commanded speed, max_trans_vel)."""
        return min(self.max_speed, self.max_trans_vel)

    def _splines(self, path):
        path = getattr(path, "base", path)
        if self._bound_to is not path:
            if self.tcp_path_length.shape[0] != path.knots.shape[0]:
                raise InvalidInput(f"tcp_path_length has {self.tcp_path_length.shape[0]} values for a path "
                                   f"of {path.knots.shape[0]} waypoints")
            sigma = scipy.interpolate.CubicSpline(path.knots, self.tcp_path_length)
            theta = (None if self.rotation_angle is None
                     else scipy.interpolate.CubicSpline(path.knots, self.rotation_angle))
            self._cache = (sigma.derivative(1), sigma.derivative(2),
                           None if theta is None else theta.derivative(1))
            self._bound_to = path
        return self._cache

    def speed_terms(self, path, s):
        dsigma, _, dtheta = self._splines(path)
        terms = [(dsigma(s) / self.speed_limit) ** 2]
        if dtheta is not None:
            terms.append((dtheta(s) / self.max_rot_vel) ** 2)
        return np.stack(terms, axis=1)

    def rows(self, path, s):
        dsigma, ddsigma, _ = self._splines(path)
        a = dsigma(s)[:, None]
        b = ddsigma(s)[:, None]
        return ConstraintRows(a, b, np.full_like(a, -self.max_trans_dec), np.full_like(a, self.max_trans_acc))

    def scaled(self, velocity_scaling, acceleration_scaling):
        out = CartesianConstraint(self.tcp_path_length, self.max_speed,
                                  self.max_trans_vel * velocity_scaling,
                                  self.max_trans_acc * acceleration_scaling,
                                  self.max_trans_dec * acceleration_scaling,
                                  self.max_rot_vel * velocity_scaling, self.rotation_angle)
        return out

    def tcp_speed(self, path, s, sd):
        """TCP speed σ'(s) ṡ (m/s) at path points ``s`` with path speeds ``sd`` (for checks)."""
        dsigma, _, _ = self._splines(path)
        return np.abs(dsigma(s)) * sd
