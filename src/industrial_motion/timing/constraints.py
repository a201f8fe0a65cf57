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
from industrial_motion.model.kinematics.jacobian import jacobian_batch
from industrial_motion.timing.short_axis import max_along
from industrial_motion.timing.trajectory import as_finite_array, as_positive_limits

#: Path step of the central difference of the TCP velocity along the path, rad (error ~1e-10 relative).
TWIST_STEP = 1e-5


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
            return 1.0 / max_along(terms, axis=1)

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

    With ``model`` (the planner's way), ``σ'(s) = |J_v(q(s)) q'(s)|`` and ``θ'(s) = |J_ω(q(s)) q'(s)|``
    are the true TCP speed and rotation speed per unit path speed of the timed joint path (the
    geometric Jacobian), so the cruise is at the commanded speed exactly. Without it, ``σ(s)`` (TCP
    path length) and ``θ(s)`` (cumulative rotation angle) are estimated by C2 cubic splines through
    their values at the joint waypoints (plain arrays; the estimate is off by up to a few 0.1 %
    between waypoints). The centripetal acceleration of a CIRC is left to the joint acceleration
    limits.

    Parameters
    ----------
    tcp_path_length : (K,) array, m — cumulative TCP path length at each joint waypoint
        (``s_i`` of the Cartesian path), non-decreasing, first value arbitrary
    max_speed : float, m/s, > 0 — commanded TCP speed (not scaled by velocity scaling)
    max_trans_vel, max_trans_acc, max_trans_dec : float, m/s, m/s², m/s², > 0
    max_rot_vel : float, rad/s, > 0
    rotation_angle : (K,) array, rad, optional — cumulative TCP rotation angle at each waypoint
        (no rotation limit when omitted)
    model : RobotModel, optional — evaluate the TCP twist along the path with its Jacobian

    Raises
    ------
    InvalidInput
        Limits ≤ 0, NaN/inf, decreasing path length.
    """

    name = "Cartesian"

    def __init__(self, tcp_path_length, max_speed, max_trans_vel, max_trans_acc, max_trans_dec,
                 max_rot_vel, rotation_angle=None, model=None):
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
        self.model = model
        self._bound_to = None
        self._twist_at = (None, None)

    @classmethod
    def from_limits(cls, tcp_path_length, max_speed, cartesian_limits, rotation_angle=None, model=None):
        """Build from a ``robot.CartesianLimits`` (max_trans_vel, max_trans_acc, max_trans_dec,
        max_rot_vel)."""
        c = cartesian_limits
        return cls(tcp_path_length, max_speed, c.max_trans_vel, c.max_trans_acc, c.max_trans_dec,
                   c.max_rot_vel, rotation_angle, model)

    @classmethod
    def from_joint_path(cls, joint_path, max_speed, cartesian_limits, model=None):
        """Build from a ``path.JointPath`` of a LIN / CIRC (its ``s`` (K,) m and ``angle`` (K,) rad);
        with ``model`` (RobotModel) the limits use the true TCP twist along the path."""
        return cls.from_limits(joint_path.s, max_speed, cartesian_limits, joint_path.angle, model)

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

    def _twist(self, path, s):
        """True TCP twist per unit path speed at ``s`` ((P,) rad): linear ``J_v q'`` (P, 3) m/rad,
        its derivative along the path ``d(J_v q')/ds`` (P, 3) m/rad² (central difference of step
        ``TWIST_STEP``), angular ``J_w q'`` (P, 3) rad/rad. Cached for the last ``s``."""
        if self._twist_at[0] is s:
            return self._twist_at[1]
        base = getattr(path, "base", path)
        h = TWIST_STEP
        pts = np.concatenate([s, np.clip(s - h, 0.0, base.length), np.clip(s + h, 0.0, base.length)])
        jac = jacobian_batch(self.model, base(pts, 0))
        twist = np.einsum("pij,pj->pi", jac, base(pts, 1))
        p = s.shape[0]
        lo, hi = pts[p:2 * p], pts[2 * p:]
        dv = (twist[2 * p:, :3] - twist[p:2 * p, :3]) / np.where(hi > lo, hi - lo, 1.0)[:, None]
        out = (twist[:p, :3], dv, twist[:p, 3:])
        self._twist_at = (s, out)
        return out

    def _sigma_derivatives(self, path, s):
        """σ'(s) (P,) m/rad, σ''(s) (P,) m/rad², θ'(s) (P,) rad/rad or None: of the true TCP motion
        with a model, else of the splines through the waypoint values."""
        if self.model is not None:
            v, dv, w = self._twist(path, s)
            speed = np.linalg.norm(v, axis=1)
            with np.errstate(invalid="ignore", divide="ignore"):
                dspeed = np.where(speed > 0.0, np.einsum("pi,pi->p", v, dv) / speed, np.linalg.norm(dv, axis=1))
            return speed, dspeed, (None if self.rotation_angle is None else np.linalg.norm(w, axis=1))
        dsigma, ddsigma, dtheta = self._splines(path)
        return dsigma(s), ddsigma(s), None if dtheta is None else dtheta(s)

    def speed_terms(self, path, s):
        dsigma, _, dtheta = self._sigma_derivatives(path, s)
        terms = [(dsigma / self.speed_limit) ** 2]
        if dtheta is not None:
            terms.append((dtheta / self.max_rot_vel) ** 2)
        return np.stack(terms, axis=1)

    def rows(self, path, s):
        dsigma, ddsigma, _ = self._sigma_derivatives(path, s)
        a = dsigma[:, None]
        b = ddsigma[:, None]
        return ConstraintRows(a, b, np.full_like(a, -self.max_trans_dec), np.full_like(a, self.max_trans_acc))

    def scaled(self, velocity_scaling, acceleration_scaling):
        out = CartesianConstraint(self.tcp_path_length, self.max_speed,
                                  self.max_trans_vel * velocity_scaling,
                                  self.max_trans_acc * acceleration_scaling,
                                  self.max_trans_dec * acceleration_scaling,
                                  self.max_rot_vel * velocity_scaling, self.rotation_angle, self.model)
        return out

    def tcp_speed(self, path, s, sd):
        """TCP speed σ'(s) ṡ (m/s) at path points ``s`` with path speeds ``sd`` (for checks)."""
        return np.abs(self._sigma_derivatives(path, s)[0]) * sd
