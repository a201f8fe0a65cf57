"""The single IK entry point: analytic where the robot allows it, KDL otherwise.

:func:`solve_ik` returns the analytic solution nearest to the seed for ortho-parallel arms with a
spherical wrist (exact, every branch considered) and otherwise runs KDL's ``ChainIkSolverPos_LMA`` to 1e-5, polished by
Gauss-Newton steps to 1e-10 (KDL stops resolving rotation errors below 1e-6 rad), from the seed, then from seeded random restarts,
within a time budget (:mod:`industrial_motion.model.kinematics.ik_kdl`).
"""

from __future__ import annotations

import numpy as np

from industrial_motion.errors import UnreachablePose
from industrial_motion.model.kinematics.ik_analytic import AnalyticIk

#: Time budget of the KDL fallback of :func:`solve_ik`, s.  Seeds from a neighbouring waypoint
#: converge in the first attempt; the budget only matters for far or unreachable targets.
KDL_FALLBACK_TIMEOUT = 0.05
#: Tolerances of the KDL fallback (the analytic solver is exact to rounding).
KDL_POSITION_TOLERANCE = 1e-10  # m
KDL_ORIENTATION_TOLERANCE = 1e-10  # rad


def solve_ik(model, base_M_tip, seed, timeout: float = KDL_FALLBACK_TIMEOUT) -> np.ndarray:
    """Joint vector (n,) rad reaching ``base_M_tip`` within the joint limits, near ``seed``.

    Parameters
    ----------
    model : RobotModel
    base_M_tip : (4, 4) array, target tip pose in the base frame (m).
    seed : (n,) array, rad. Analytic: the nearest valid branch to it is returned; KDL: the
        first initial guess.
    timeout : float, s, budget of the KDL fallback (ignored by the analytic solver).

    Raises
    ------
    UnreachablePose
        No solution within the joint limits; ``.distance`` (m) is the distance of the wrist
        centre from its reachable set where known (analytic solver), else None.
    InvalidInput
        NaN/inf or malformed pose / seed.
    """
    solver = model.derived.ik_solver()
    if isinstance(solver, AnalyticIk):
        return solver.nearest(base_M_tip, seed)
    result = solver.solve(base_M_tip, seed, timeout)
    if result.q is None:
        err = UnreachablePose(
            f"KDL LMA (+ Gauss-Newton polish) found no solution within the joint limits in {result.attempts} attempts "
            f"({result.elapsed * 1e3:.1f} ms of {timeout * 1e3:.1f} ms); best error "
            f"{result.position_error:.3g} m / {result.orientation_error:.3g} rad"
        )
        err.distance = None
        raise err
    return result.q


def solve_ik_batch(model, poses, seeds, timeout: float = KDL_FALLBACK_TIMEOUT):
    """IK of N poses (N, 4, 4) with seeds (N, n): returns q (N, n) rad and found (N,) bool.

    Rows where ``found`` is False hold NaN.  Vectorised for analytic robots.
    """
    solver = model.derived.ik_solver()
    seeds = np.asarray(seeds, dtype=float)
    if isinstance(solver, AnalyticIk):
        q, found = solver.nearest_batch(poses, seeds)
        return np.where(found[:, None], q, np.nan), found
    poses = np.asarray(poses, dtype=float)
    q = np.full(seeds.shape, np.nan)
    found = np.zeros(len(seeds), dtype=bool)
    for i in range(len(seeds)):
        result = solver.solve(poses[i], seeds[i], timeout)
        if result.q is not None:
            q[i], found[i] = result.q, True
    return q, found
