"""What a plan achieved, for the PlanMotion response: TCP path length, peak TCP speed, and the
warnings of the speed rule (srv/PlanMotion.srv).

The rule: a LIN/CIRC is never rejected for a speed it can be planned at more slowly, and never
slowed down silently. A commanded TCP speed above ``cartesian_limits.max_trans_vel`` is capped to
it; a plan whose peak TCP speed stays below the (capped) commanded speed says why, from the
planned trajectory itself: a joint at its (scaled) velocity limit, the rotation at
``max_rot_vel``, or a path too short to reach the speed within the joint or Cartesian acceleration
and jerk limits.
Every such warning states the achieved peak speed. A motion sequence (:func:`sequence_warnings`) says the
same of a capped speed, and which items it timed with another item's scaling.
"""
from dataclasses import dataclass
from typing import Optional, Tuple

import numpy as np

from industrial_motion.model.kinematics import fk_batch
from industrial_motion.model.rotations import relative_angle

#: The peak TCP speed counts as reaching the commanded speed above this fraction of it.
SPEED_REACHED_FRACTION = 0.99
#: A joint counts as at its velocity limit above this fraction of its scaled max_velocity.
AT_LIMIT_FRACTION = 0.98


@dataclass(frozen=True)
class PlanSummary:
    """path_length : float, m — TCP path length of the sampled trajectory
    max_tcp_speed : float, m/s — peak TCP speed (finite differences of the FK of the samples)
    warnings : tuple of str — the speed rule's notes (empty when the plan meets the request)
    """

    path_length: float
    max_tcp_speed: float
    warnings: Tuple[str, ...] = ()


def _tcp_speeds(model, trajectory):
    """Per-interval TCP translation speed (m/s) and rotation speed (rad/s) of a sampled trajectory."""
    poses = fk_batch(model, trajectory.positions)
    dt = np.diff(np.asarray(trajectory.times, dtype=float))
    dt = np.where(dt > 0.0, dt, np.inf)
    dp = np.linalg.norm(np.diff(poses[:, :3, 3], axis=0), axis=1)
    da = relative_angle(poses[:-1, :3, :3], poses[1:, :3, :3])
    return dp, dp / dt, da / dt


def _slow_cause(model, trajectory, k, rot_speed, velocity_scaling, path_length):
    """Why the TCP peaks below the commanded speed, judged at the peak interval ``k``."""
    limits = model.limits
    qd = np.abs(np.asarray(trajectory.velocities, dtype=float)[k:k + 2]).max(axis=0)
    ratio = qd / (np.asarray(limits.max_velocity) * velocity_scaling)
    j = int(np.argmax(ratio))
    if ratio[j] >= AT_LIMIT_FRACTION:
        return (f"{model.joint_names[j]} at its velocity limit {limits.max_velocity[j] * velocity_scaling:.4g} rad/s"
                f" (max_velocity x velocity_scaling {velocity_scaling:g})")
    if rot_speed >= AT_LIMIT_FRACTION * model.cartesian_limits.max_rot_vel:
        return f"the TCP rotation at cartesian_limits.max_rot_vel {model.cartesian_limits.max_rot_vel:.4g} rad/s"
    return f"the acceleration and jerk limits (joint or Cartesian) over the {path_length:.4g} m path"


def summarize(model, trajectory, commanded_speed: Optional[float], velocity_scaling: float) -> PlanSummary:
    """PlanSummary of a sampled JointTrajectory (times (K,), positions/velocities (K, n)).

    ``commanded_speed`` (m/s) is the LIN/CIRC TCP speed asked for (the config default when the
    request gave 0), None for PTP (no speed rule).
    """
    if len(trajectory.times) < 2:
        return PlanSummary(0.0, 0.0)
    dp, speed, rot_speed = _tcp_speeds(model, trajectory)
    length = float(dp.sum())
    k = int(np.argmax(speed))
    peak = float(speed[k])
    if commanded_speed is None:
        return PlanSummary(length, peak)
    warnings = []
    vmax = model.cartesian_limits.max_trans_vel
    target = commanded_speed
    if commanded_speed > vmax:
        target = vmax
        warnings.append(f"tcp_speed {commanded_speed:g} m/s is above cartesian_limits.max_trans_vel {vmax:g} m/s: "
                        f"capped to {vmax:g} m/s; achieved peak {peak:.4g} m/s")
    if peak < SPEED_REACHED_FRACTION * target:
        cause = _slow_cause(model, trajectory, k, float(rot_speed[k]), velocity_scaling, length)
        warnings.append(f"TCP speed limited by {cause}: achieved peak {peak:.4g} m/s of the commanded "
                        f"{target:g} m/s")
    return PlanSummary(length, peak, tuple(warnings))


#: The reason in a sequence warning about a shared scaling (``move`` points to it).
SHARED_SCALING = "items blended together are timed as one motion, with the smallest scaling among them"


def sequence_warnings(model, labels, requests, stretches, default_speed, default_scaling):
    """Warnings of a motion sequence (srv/PlanSequence.srv ``warnings``).

    ``labels`` / ``requests``: the items' names (``items[k] (LIN)``) and MotionRequests; ``stretches``: the item
    indices of each part between two stops, which is timed once; ``default_speed`` (m/s) and ``default_scaling``
    stand for a 0 in a request. A LIN / CIRC ``tcp_speed`` above ``cartesian_limits.max_trans_vel`` is capped to
    it; the items of a stretch share its smallest velocity and acceleration scaling (the timing of one joint
    path has one set of limits), so an item with a larger one is named.
    """
    out = []
    vmax = model.cartesian_limits.max_trans_vel
    for label, request in zip(labels, requests):
        speed = float(request.tcp_speed) or default_speed
        if label.endswith("(PTP)") or speed <= vmax:
            continue
        out.append(f"{label}: tcp_speed {speed:g} m/s is above cartesian_limits.max_trans_vel {vmax:g} m/s: "
                   f"capped to {vmax:g} m/s")
    for members in stretches:
        for name in ("velocity_scaling", "acceleration_scaling"):
            value = {k: float(getattr(requests[k], name)) or default_scaling for k in members}
            low = min(members, key=lambda k: value[k])
            faster = [labels[k] for k in members if value[k] > value[low]]
            if faster:
                out.append(f"{', '.join(faster)} {'is' if len(faster) == 1 else 'are'} timed with the {name} "
                           f"{value[low]:g} of {labels[low]}: {SHARED_SCALING} (a stop, blend_radius 0, between "
                           f"{labels[low]} and the items blended with it keeps theirs)")
    return out
