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
    s, sd, _ = traj.path_state(np.array([t]))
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
        if j + 2 >= grid0.shape[0]:
            raise
        # braking inside the partial interval is not verifiable: follow the motion to its next grid
        # point (at most one grid interval), then brake from there in its controllable sets
        x1 = float(timed_path.solution.x[j + 1])
        rest = solve_brake(path, timed_path.constraints, grid0[j + 1:], x_start=x1,
                           scale=scale0[j + 1:])
        u0 = float(timed_path.solution.u[j])
        head_grid = np.concatenate([[s0], rest.grid])
        head_x = np.concatenate([[x0], rest.x])
        head_u = np.concatenate([[u0], rest.u])
        solution = GridSolution(head_grid, head_x, head_u, times_from(head_grid, head_x), rest.rounds,
                                np.concatenate([[1.0], rest.scale]))
    return PathTrajectory(path, solution, t0=t)


def _resting(traj, t, s):
    """A zero-duration PathTrajectory at rest at path point ``s`` (rad) from time ``t`` (s) on."""
    solution = GridSolution(np.array([s, s]), np.zeros(2), np.zeros(1), np.zeros(2), 0, np.ones(1))
    return PathTrajectory(traj.path, solution, t0=t)
