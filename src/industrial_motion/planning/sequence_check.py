"""Timing of a blended joint path and the guarantees of a motion sequence, measured on its 1 kHz samples.

* :class:`PieceSpeedConstraint`: the Cartesian limits of ``timing.constraints.CartesianConstraint`` with the
  TCP speed limit of each piece (the item's commanded speed; the smaller of the two in a blend) and no
  Cartesian limit on a PTP piece (as a single PTP).
* :func:`measure`: on the samples sent to the trajectory server (one per ``output_period``, 1 ms by default)
  the TCP distance from the junction inside each blend (÷ its radius, must be <= 1), the TCP distance from the
  programmed line / circle outside the blends (must be <= the path tolerance, 0.01 mm), strictly increasing
  time stamps, joint positions within limits and |q̇|, |q̈| within the scaled limits, and the smallest TCP
  speed inside each blend; :func:`require` raises :class:`GuaranteeViolated` if one of them fails.
"""
from dataclasses import dataclass
from typing import Tuple

import numpy as np

from industrial_motion.errors import PathInvalid
from industrial_motion.model.kinematics import fk_batch
from industrial_motion.model.kinematics.jacobian import jacobian_batch
from industrial_motion.planning.joint_path import DEFAULT_POSITION_TOLERANCE
from industrial_motion.timing.constraints import CartesianConstraint, ConstraintRows
from industrial_motion.timing.grid import point_speed_cap
from industrial_motion.timing.trajectory import LimitCheck, TrajectorySamples, check_limits

#: Relative round-off accepted on ``distance / radius`` inside a blend and on the joint position limits (rad).
BLEND_RTOL = 1e-6
POSITION_LIMIT_TOLERANCE = 1e-9
#: Waypoints of a blend at which its speed bound is evaluated.
BOUND_POINTS = 25


class GuaranteeViolated(PathInvalid):
    """A guarantee of the sequence does not hold on its samples (a defect, reported rather than sent)."""


class PieceSpeedConstraint(CartesianConstraint):
    """CartesianConstraint with a TCP speed limit per waypoint interval (inf = a PTP piece: no Cartesian limit).

    Parameters
    ----------
    tcp_path_length, rotation_angle : (K,) arrays, m and rad, cumulative at the joint waypoints
    interval_speed : (K-1,) array, m/s — commanded TCP speed of each waypoint interval (inf for PTP)
    cartesian_limits : robot.CartesianLimits
    """

    def __init__(self, tcp_path_length, rotation_angle, interval_speed, cartesian_limits):
        c = cartesian_limits
        super().__init__(tcp_path_length, c.max_trans_vel, c.max_trans_vel, c.max_trans_acc, c.max_trans_dec,
                         c.max_rot_vel, rotation_angle)
        self.interval_speed = np.asarray(interval_speed, dtype=float)
        self._limits = c

    def _interval(self, path, s):
        knots = getattr(path, "base", path).knots
        return np.clip(np.searchsorted(knots, s, side="right") - 1, 0, self.interval_speed.size - 1)

    def speed_terms(self, path, s):
        dsigma, _, dtheta = self._splines(path)
        speed = self.interval_speed[self._interval(path, s)]
        cartesian = np.isfinite(speed)
        limit = np.minimum(np.where(cartesian, speed, 1.0), self.max_trans_vel)
        terms = [np.where(cartesian, (dsigma(s) / limit) ** 2, 0.0),
                 np.where(cartesian, (dtheta(s) / self.max_rot_vel) ** 2, 0.0)]
        return np.stack(terms, axis=1)

    def rows(self, path, s):
        rows = super().rows(path, s)
        cartesian = np.isfinite(self.interval_speed[self._interval(path, s)])[:, None]
        return ConstraintRows(np.where(cartesian, rows.a, 0.0), np.where(cartesian, rows.b, 0.0), rows.lower,
                              rows.upper)

    def scaled(self, velocity_scaling, acceleration_scaling):
        out = PieceSpeedConstraint(self.tcp_path_length, self.rotation_angle, self.interval_speed, self._limits)
        out.max_trans_vel = self.max_trans_vel * velocity_scaling
        out.max_rot_vel = self.max_rot_vel * velocity_scaling
        out.max_trans_acc = self.max_trans_acc * acceleration_scaling
        out.max_trans_dec = self.max_trans_dec * acceleration_scaling
        return out


@dataclass(frozen=True)
class BlendReport:
    """What one blend did on the samples.

    Attributes
    ----------
    label : str
    radius : float, m
    max_distance : float, m — largest TCP distance from the junction inside the blend
    min_speed : float, m/s — smallest TCP speed inside the blend
    programmed_speed : float, m/s — smaller commanded speed of the blend's LIN / CIRC neighbours (inf or NaN
        between two PTP)
    speed_bound : float, m/s — Piece.speed_bound (NaN unless measured)
    """

    label: str
    radius: float
    max_distance: float
    min_speed: float
    programmed_speed: float
    speed_bound: float = float("nan")

    @property
    def distance_ratio(self):
        return self.max_distance / self.radius

    @property
    def speed_ratio(self):
        return self.min_speed / self.programmed_speed if np.isfinite(self.programmed_speed) else float("nan")


@dataclass(frozen=True)
class SequenceGuarantees:
    """The guarantees measured on the samples (module docstring).

    Attributes
    ----------
    blends : tuple of BlendReport
    max_outside_deviation : float, m — over the LIN / CIRC samples outside the blends
    worst_outside : str — label of the piece where it is largest
    stamps_increasing : bool
    position_excess : float, rad — largest joint position beyond a limit (0 when within)
    limits : LimitCheck — velocity and acceleration against the scaled limits
    samples : int
    """

    blends: Tuple[BlendReport, ...]
    max_outside_deviation: float
    worst_outside: str
    stamps_increasing: bool
    position_excess: float
    limits: LimitCheck
    samples: int

    @property
    def max_blend_ratio(self):
        return max((b.distance_ratio for b in self.blends), default=0.0)


def measure(model, samples, piece_index, pieces, max_velocity, max_acceleration, scale, tcp_poses=None):
    """The guarantees of ``samples`` (TrajectorySamples); ``piece_index`` (M,) the piece of each sample,
    ``scale`` (M, 2) the velocity and acceleration scaling each sample was timed with, ``tcp_poses``
    (M, 4, 4) the TCP pose of each sample (computed if not given)."""
    tcp = (fk_batch(model, samples.positions) if tcp_poses is None else tcp_poses)[:, :3, 3]
    blends, worst, worst_label = [], 0.0, ""
    for p, piece in enumerate(pieces):
        mask = piece_index == p
        if not np.any(mask):
            continue
        points = tcp[mask]
        if piece.blend:
            speed = np.linalg.norm(np.einsum("mij,mj->mi", jacobian_batch(model, samples.positions[mask])[:, :3],
                                             samples.velocities[mask]), axis=1)
            distance = float(np.max(np.linalg.norm(points - piece.junction, axis=1)))
            blends.append(BlendReport(piece.label, piece.radius, distance, float(speed.min()), piece.programmed_speed,
                                      piece.speed_bound))
        elif piece.distance is not None:
            deviation = float(np.max(piece.distance(points)))
            if deviation > worst:
                worst, worst_label = deviation, piece.label
    excess = np.maximum(samples.positions - model.upper, model.lower - samples.positions)
    unscaled = TrajectorySamples(samples.t, samples.positions, samples.velocities / scale[:, :1],
                                 samples.accelerations / scale[:, 1:], samples.jerks)
    return SequenceGuarantees(tuple(blends), worst, worst_label, bool(np.all(np.diff(samples.t) > 0.0)),
                              float(max(0.0, excess.max())), check_limits(unscaled, max_velocity, max_acceleration),
                              int(len(samples.t)))


def require(guarantees, tolerance=DEFAULT_POSITION_TOLERANCE):
    """Raise GuaranteeViolated naming the piece if a guarantee of ``guarantees`` fails."""
    g = guarantees
    for blend in g.blends:
        if blend.distance_ratio > 1.0 + BLEND_RTOL:
            raise GuaranteeViolated(f"{blend.label}: the TCP goes {blend.max_distance * 1e3:.4f} mm from the "
                                    f"junction, beyond the blend radius {blend.radius * 1e3:.4f} mm")
    if g.max_outside_deviation > tolerance:
        raise GuaranteeViolated(f"{g.worst_outside}: the TCP deviates {g.max_outside_deviation * 1e3:.4f} mm from "
                                f"the programmed path, more than {tolerance * 1e3:g} mm")
    if not g.stamps_increasing:
        raise GuaranteeViolated("the time stamps of the sequence do not strictly increase")
    if g.position_excess > POSITION_LIMIT_TOLERANCE or not g.limits.ok:
        raise GuaranteeViolated(f"a joint limit is exceeded on the samples: position by {g.position_excess:.3g} rad, "
                                f"velocity ratio {g.limits.velocity_ratio:.6f}, acceleration ratio "
                                f"{g.limits.acceleration_ratio:.6f}")


def speed_bound(model, timed, knots, points=BOUND_POINTS):
    """Smallest TCP speed (m/s) of the maximum velocity curve of ``timed`` (a TimedPath) at (up to ``points``
    of) ``knots`` (rad): what the curvature and the acceleration limits allow there (the benchmark's bound)."""
    s = knots[np.linspace(0, len(knots) - 1, min(points, len(knots))).astype(int)]
    x_cap = np.array([point_speed_cap(timed.path, timed.constraints, s[i:i + 1]) for i in range(len(s))])
    rate = np.linalg.norm(np.einsum("mij,mj->mi", jacobian_batch(model, timed.path(s))[:, :3], timed.path(s, 1)),
                          axis=1)
    return float(np.min(rate * np.sqrt(np.maximum(x_cap, 0.0))))
