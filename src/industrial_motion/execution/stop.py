"""Speed-scaling profiles: stops along the path and speed-override changes with bounded jerk.

The executor plays a trajectory ``p(tau)`` in a time ``tau`` with ``d tau / dt = s`` (the speed
scaling, UR's scaled joint_trajectory_controller). With ``p' = dp/dtau`` etc. the joints follow

.. math::

    \\dot q = p' s,\\qquad \\ddot q = p'' s^2 + p' \\dot s,\\qquad
    \\dddot q = p''' s^3 + 3 p'' s \\dot s + p' \\ddot s

so the path never changes; a stop is ``s -> 0``. :class:`ScalingProfile` moves ``s`` from
``(s0, ds0)`` to ``(target, 0)`` time-optimally with ``|ds| <= rate`` and ``|dds| <= accel``
(a trapezoid in ``ds``, an S-curve in ``s``): ``ds`` is continuous, so ``q̈`` is continuous and
``q⃛`` bounded. :func:`feasible_profile` shrinks ``rate`` / ``accel`` until the joint
accelerations and jerks of every bus cycle of the profile are within the limits
(joint_trajectory_controller's stop_trajectory_builder does the same job with a fixed ramp).
"""
import math
from dataclasses import dataclass
from typing import Callable, Tuple

import numpy as np

#: Factor applied to ``rate`` / ``accel`` after a candidate profile violated a limit (dimensionless).
SHRINK_RATIO = 0.8
#: Candidate profiles tried before the one with the smallest excess is used.
SEARCH_STEPS = 60
#: Jerk is checked at bus cycles; between them it may differ by the path's own variation over one
#: cycle. The search keeps this fraction of the jerk limit (dimensionless).
JERK_SEARCH_MARGIN = 0.99
#: s, longest profile the search evaluates: a slower one is never needed by a path within the limits,
#: and one that cannot be helped (a state already beyond them) keeps the best found so far.
MAX_SEARCH_DURATION = 5.0
#: A scaling difference at or below this is no change (dimensionless).
SCALE_EPS = 1e-12


@dataclass(frozen=True)
class ScalingProfile:
    """Speed scaling ``s(t)``, ``t >= 0`` s: three phases of constant ``dds`` (1/s^2), then ``target``.

    Attributes
    ----------
    s0, ds0 : float, 1 and 1/s, state at t = 0
    target : float, final scaling factor
    durations : (3,) tuple of float, s
    accelerations : (3,) tuple of float, 1/s^2 (``dds`` of each phase)
    """

    s0: float
    ds0: float
    target: float
    durations: Tuple[float, float, float]
    accelerations: Tuple[float, float, float]

    @classmethod
    def constant(cls, s):
        """``s`` for ever."""
        return cls(float(s), 0.0, float(s), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))

    @classmethod
    def time_optimal(cls, s0, ds0, target, rate, accel):
        """Fastest profile from ``(s0, ds0)`` to ``(target, 0)`` with ``|ds| <= rate``, ``|dds| <= accel``.

        ``|ds0|`` above ``rate`` is first brought down to ``rate``. Closed form of the double
        integrator (accelerate, cruise, decelerate), in the direction ``sigma`` of the target
        after a full brake.
        """
        s0, ds0, target, rate, accel = (float(x) for x in (s0, ds0, target, rate, accel))
        brake = ds0 * abs(ds0) / (2.0 * accel)
        rest = target - s0 - brake
        if abs(rest) <= SCALE_EPS:
            sigma = math.copysign(1.0, ds0) if ds0 else 1.0
        else:
            sigma = math.copysign(1.0, rest)
        distance = sigma * (target - s0)   # >= the signed brake distance
        u0 = sigma * ds0                   # speed towards the target
        if u0 > rate:                      # too fast: decelerate to the rate first
            peak = rate
            first = (u0 - rate) / accel, -accel
        else:
            peak = min(rate, math.sqrt(max(accel * distance + 0.5 * u0 * u0, 0.0)))
            first = (peak - u0) / accel, accel
        covered = (peak * peak - u0 * u0) / (2.0 * first[1]) if first[0] > 0 else 0.0
        cruise = max(distance - covered - peak * peak / (2.0 * accel), 0.0) / peak if peak > 0 else 0.0
        return cls(s0, ds0, target, (max(first[0], 0.0), cruise, peak / accel),
                   (sigma * first[1], 0.0, -sigma * accel))

    @property
    def duration(self):
        """s until ``s`` rests at ``target``."""
        return float(sum(self.durations))

    def sample(self, t):
        """``s``, ``ds``, ``dds`` and ``integral_0^t s`` at times ``t`` ((M,) array, s)."""
        t = np.asarray(t, dtype=float)
        s_knot, v_knot, i_knot, t_knot = [self.s0], [self.ds0], [0.0], [0.0]
        for d, a in zip(self.durations, self.accelerations):
            s, v, i = s_knot[-1], v_knot[-1], i_knot[-1]
            s_knot.append(s + v * d + 0.5 * a * d * d)
            v_knot.append(v + a * d)
            i_knot.append(i + s * d + 0.5 * v * d * d + a * d ** 3 / 6.0)
            t_knot.append(t_knot[-1] + d)
        # The end state is exact: the closed form lands on (target, 0) up to rounding.
        s_knot[-1], v_knot[-1] = self.target, 0.0
        phase = np.clip(np.searchsorted(np.array(t_knot), t, side="right") - 1, 0, 3)
        acc = np.array(self.accelerations + (0.0,))[phase]
        dt = t - np.array(t_knot)[phase]
        s0, v0, i0 = (np.array(x)[phase] for x in (s_knot, v_knot, i_knot))
        s = s0 + v0 * dt + 0.5 * acc * dt * dt
        ds = v0 + acc * dt
        integral = i0 + s0 * dt + 0.5 * v0 * dt * dt + acc * dt ** 3 / 6.0
        return s, ds, acc, integral


def joint_motion(path_derivatives, s, ds, dds):
    """Joint velocity, acceleration, jerk ((M, n) each) from ``p', p'', p'''`` and the scaling rows."""
    vt, at, jt = path_derivatives
    s, ds, dds = s[:, None], ds[:, None], dds[:, None]
    return vt * s, at * s * s + vt * ds, jt * s ** 3 + 3.0 * at * s * ds + vt * dds


def feasible_profile(sample_path: Callable, tau0, s0, ds0, target, rate, accel, period,
                     max_acceleration, max_jerk) -> ScalingProfile:
    """Fastest tried :class:`ScalingProfile` whose bus-cycle rows keep ``|q̈| <= max_acceleration``
    and ``|q⃛| <= max_jerk`` (both (n,), rad/s^2 and rad/s^3; inf = unlimited).

    Parameters
    ----------
    sample_path : callable, ``tau (M,) -> (p', p'', p''')`` each (M, n)
    tau0 : float, s, path time at t = 0
    s0, ds0, target : the scaling state at t = 0 and its target
    rate, accel : float, 1/s and 1/s^2, the fastest profile tried
    period : float, s, bus cycle

    Where the path itself, played at the profile's ``s``, is beyond a limit (a plan that is not
    jerk-limited), the bound there is the path's own value: the profile adds nothing to it.
    Each violated candidate shrinks ``accel`` (a jerk excess while ``dds != 0``) or both bounds
    (an acceleration excess, or a jerk excess from ``ds``) by :data:`SHRINK_RATIO`. A state already
    beyond the limits cannot be helped: after :data:`SEARCH_STEPS` the candidate with the smallest
    excess is used, as it is once the candidates get longer than :data:`MAX_SEARCH_DURATION`.
    """
    if abs(target - s0) <= SCALE_EPS and abs(ds0) <= SCALE_EPS:
        return ScalingProfile.constant(target)
    amax = np.asarray(max_acceleration, dtype=float)
    jmax = np.asarray(max_jerk, dtype=float) * JERK_SEARCH_MARGIN
    best, best_excess = None, np.inf
    for _ in range(SEARCH_STEPS):
        profile = ScalingProfile.time_optimal(s0, ds0, target, rate, accel)
        if profile.duration > MAX_SEARCH_DURATION:
            return profile if best is None else best
        m = int(math.ceil(profile.duration / period)) + 2
        # Bus cycles, plus both sides of each switch of dds (the jerk steps there; the first cycle's
        # jerk is the mean over it, up to the value right after the start).
        switches = np.cumsum((0.0,) + profile.durations)
        t = np.concatenate([period * np.arange(1, m + 1), switches, np.maximum(switches - 1e-12, 0.0)])
        s, ds, dds, integral = profile.sample(t)
        path = sample_path(tau0 + integral)
        _, qdd, qddd = joint_motion(path, s, ds, dds)
        # Where the path alone (played at s) is beyond a limit, the profile may not add to it.
        _, path_acc, path_jerk = joint_motion(path, s, np.zeros_like(s), np.zeros_like(s))
        acc_excess = np.max(np.abs(qdd) / np.maximum(amax, np.abs(path_acc)), axis=1)
        jerk_excess = np.max(np.abs(qddd) / np.maximum(jmax, np.abs(path_jerk)), axis=1)
        excess = max(float(acc_excess.max()), float(jerk_excess.max()))
        if not math.isfinite(excess):
            excess = math.inf
        if excess <= 1.0:
            return profile
        if best is None or excess < best_excess:
            best, best_excess = profile, excess
        if acc_excess.max() > 1.0 or dds[int(np.argmax(jerk_excess))] == 0.0:
            rate *= SHRINK_RATIO
        accel *= SHRINK_RATIO
    return best
