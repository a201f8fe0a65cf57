"""Stops along a timed path: the fastest stop that stays on the geometric path (a cancelled LIN
ends on its line). Braking reuses the motion's own grid and tightening factors, which keeps it
inside the controllable sets of the motion it stops, so it is always feasible.
"""
import numpy as np

from industrial_motion.errors import InvalidInput, TimingError
from industrial_motion.timing.grid import GridSolution, UnreachableSpeed, times_from
from industrial_motion.timing.topp import solve_brake
from industrial_motion.timing.trajectory import PathTrajectory

#: A stop that starts within this fraction of an interval before a grid point starts at that point.
STOP_MERGE_FRACTION = 1e-6


def stop_along_path(timed_path, t):
    """Fastest stop that stays on the path of ``timed_path`` from its state at time ``t``.

    The path speed is reduced as fast as every constraint of ``timed_path`` allows (greedy maximal
    braking over a grid of the same resolution); the joints never leave the C2 path, so a cancelled
    LIN ends on its line.

    Parameters
    ----------
    timed_path : TimedPath
    t : float, s (same time base as ``timed_path.trajectory``)

    Returns
    -------
    PathTrajectory
        Starting at ``t`` in the state of ``timed_path.trajectory`` (position and velocity; the
        acceleration steps, as at any grid point), ending at rest on the path, holding after.
    """
    traj = timed_path.trajectory
    t = float(t)
    if not np.isfinite(t):
        raise InvalidInput(f"stop time t = {t} s is not finite")
    if t >= traj.end_time:
        if np.any(traj.end_state.velocity != 0.0):
            raise UnreachableSpeed(f"stop at t = {t} s: the path ends at t = {traj.end_time} s with "
                                   f"non-zero speed, no path is left to stop on")
        return _resting(traj, traj.end_time, traj.grid[-1])
    t = max(t, traj.start_time)
    s, sd = traj.path_state(np.array([t]))[:2]
    s0, x0 = float(s[0]), float(sd[0]) ** 2
    if x0 == 0.0:
        return _resting(traj, t, s0)
    path = timed_path.path
    # brake on the motion's own grid and tightening factors: from a state inside its controllable
    # sets, maximal braking interval by interval never leaves them (TOPP-RA's controllability)
    grid0 = timed_path.solution.grid
    scale0 = timed_path.solution.scale
    j = int(np.clip(np.searchsorted(grid0, s0, side="right") - 1, 0, grid0.shape[0] - 2))
    if grid0[j + 1] - s0 <= STOP_MERGE_FRACTION * (grid0[j + 1] - grid0[j]) and j + 2 < grid0.shape[0]:
        j += 1  # s0 sits on the next grid point: the stop starts with that point's interval
    grid = np.concatenate([[s0], grid0[j + 1:]])
    # the partial first interval is new: its limits are the true ones (the motion met them at every
    # point); the remaining intervals keep the motion's tightening factors
    scale = np.concatenate([[1.0], scale0[j + 1:]])
    try:
        solution = solve_brake(path, timed_path.constraints, grid, x_start=x0, scale=scale)
    except (UnreachableSpeed, TimingError):
        solution = _follow_then_brake(timed_path, j, s0, x0)
    return PathTrajectory(path, solution, t0=t)


def _follow_then_brake(timed_path, j, s0, x0):
    """Braking inside the partial interval ``j`` is not verifiable: follow the motion from ``s0``
    (path speed² ``x0``) to its next grid point and brake from there in its controllable sets; where
    that braking cannot be verified either, follow one more interval, and so on. The motion itself
    ends at rest within its limits, so following it to its end is the last resort: never a failure."""
    motion = timed_path.solution
    grid0, n_points = motion.grid, motion.grid.shape[0]
    for m in range(j + 1, n_points - 1):
        try:
            rest = solve_brake(timed_path.path, timed_path.constraints, grid0[m:], x_start=float(motion.x[m]),
                               scale=motion.scale[m:])
            break
        except (UnreachableSpeed, TimingError):
            continue
    else:
        m = n_points - 1
        rest = GridSolution(grid0[m:], motion.x[m:], np.zeros(0), np.zeros(1), 0, np.ones(0))
    grid = np.concatenate([[s0], grid0[j + 1:m], rest.grid])
    x = np.concatenate([[x0], motion.x[j + 1:m], rest.x])
    u = np.concatenate([motion.u[j:m], rest.u])
    scale = np.concatenate([[1.0], motion.scale[j + 1:m], rest.scale])
    return GridSolution(grid, x, u, times_from(grid, x), rest.rounds, scale)


def _resting(traj, t, s):
    """A zero-duration PathTrajectory at rest at path point ``s`` (rad) from time ``t`` (s) on."""
    solution = GridSolution(np.array([s, s]), np.zeros(2), np.zeros(1), np.zeros(2), 0, np.ones(1))
    return PathTrajectory(traj.path, solution, t0=t)
