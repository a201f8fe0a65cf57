"""Iterative inverse kinematics with KDL (as in the paper and MoveIt's KDL plugin).

Two KDL solvers are wrapped:

* ``ChainIkSolverPos_NR_JL``: Newton-Raphson on the pseudo-inverse velocity solver, joints
  clamped to their limits at each step, followed by the same Gauss-Newton polish as "lma_polish"
  when its result is not yet within the tolerances: NR_JL reports success once KDL's ``diff``
  rounds the rotation error to zero (measured on the IRB 120 and UR5: position errors 1e-16 to
  1e-12 m left with orientation errors 3e-11 to 5e-7 rad), so without the polish a tolerance
  below ~1e-6 rad is met only by chance, after many random restarts;
* ``"lma_polish"``: LMA to 1e-5, then Gauss-Newton steps on the numpy Jacobian with an exact
  rotation log map down to the requested tolerance — what
  :func:`~industrial_motion.model.kinematics.ik.solve_ik` uses where no analytic solver applies.
  KDL cannot itself converge below ~1e-6 rad: ``Rotation::GetRot`` (used by ``diff`` in both
  solvers) returns a zero rotation when the angle is below ``KDL::epsilon`` = 1e-6;
* ``ChainIkSolverPos_LMA``: Levenberg-Marquardt (ignores joint limits; solutions are mapped by
  ±2π into the limits where possible and rejected otherwise).  KDL's default weights are used
  (the PyKDL constructor taking the weight vector L crashes when the solver is destroyed), so
  its stopping threshold is scaled by ``LMA_ROTATION_WEIGHT`` to bound the orientation error too.

Each call starts from the seed, then restarts from configurations drawn uniformly within the
limits (a seeded generator: the same call gives the same answer) until a solution within the
tolerances is found or the time budget is spent — TRAC-IK's "KDL with random restarts" baseline.
A solution is accepted only if FK(q) matches the target within ``position_tolerance`` (m) and
``orientation_tolerance`` (rad) and q lies within the joint limits.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from industrial_motion.errors import InvalidInput
from industrial_motion.model.kinematics.fk import fk
from industrial_motion.model.kinematics.kdl import jnt_array, kdl_frame
from industrial_motion.model.kinematics.jacobian import jacobian
from industrial_motion.model import rotations
from industrial_motion.model.kinematics.pose import check_pose, pose_error
from industrial_motion.model.limits import LIMIT_TOLERANCE

#: Default time budget of one IK call, s (TRAC-IK / MoveIt default is 5 ms).
DEFAULT_TIMEOUT = 0.005
#: Default Cartesian tolerances of an accepted solution.
DEFAULT_POSITION_TOLERANCE = 1e-5  # m
DEFAULT_ORIENTATION_TOLERANCE = 1e-5  # rad
#: Iteration caps of one KDL attempt (KDL's defaults).
NR_JL_MAX_ITERATIONS = 100
LMA_MAX_ITERATIONS = 500
#: Ratio between the KDL stopping threshold and the acceptance tolerance (KDL tests per component).
KDL_EPS_FRACTION = 0.1
#: Smallest weight KDL's LMA may apply to an error component (its default orientation weight 0.01).
LMA_ROTATION_WEIGHT = 0.01
#: Joint increment (rad) below which one LMA attempt stops (KDL's default eps_joints).
LMA_EPS_JOINTS = 1e-15

#: "lma_polish": LMA to the coarse tolerance, then Gauss-Newton polish (quadratic convergence
#: from a nearby start); "nr_jl" is polished the same way from where NR_JL stops.
SOLVERS = ("nr_jl", "lma", "lma_polish")
#: Acceptance tolerance of the LMA stage of "lma_polish", m and rad.
LMA_STAGE_TOLERANCE = 1e-5
#: Gauss-Newton iterations of the polish stage (each squares the error from 1e-5: 2-3 suffice).
POLISH_ITERATIONS = 6


@dataclass(frozen=True)
class KdlIkResult:
    """Outcome of one KDL IK call.

    Attributes
    ----------
    q : (n,) array (rad) or None if no solution was found.
    attempts : int, KDL runs (1 = converged from the seed).
    elapsed : float, s.
    position_error : float, m, of the best attempt (inf if none ran).
    orientation_error : float, rad, of the best attempt.
    """

    q: np.ndarray | None
    attempts: int
    elapsed: float
    position_error: float
    orientation_error: float

    @property
    def success(self) -> bool:
        return self.q is not None


class KdlIk:
    """KDL position IK for a RobotModel with seeded random restarts and a time budget.

    Parameters
    ----------
    model : RobotModel
    solver : {"nr_jl", "lma", "lma_polish"}
    position_tolerance : float, m
    orientation_tolerance : float, rad
    """

    def __init__(
        self,
        model,
        solver: str = "nr_jl",
        position_tolerance: float = DEFAULT_POSITION_TOLERANCE,
        orientation_tolerance: float = DEFAULT_ORIENTATION_TOLERANCE,
    ):
        import PyKDL

        if solver not in SOLVERS:
            raise InvalidInput(f"solver {solver!r} is not one of {SOLVERS}")
        self.model = model
        self.solver_name = solver
        self.position_tolerance = float(position_tolerance)
        self.orientation_tolerance = float(orientation_tolerance)
        eps = KDL_EPS_FRACTION * min(self.position_tolerance, self.orientation_tolerance)
        chain = model.kdl_chain
        self._fk = PyKDL.ChainFkSolverPos_recursive(chain)
        self._nr = self._lma = None
        if solver == "nr_jl":
            self._vel = PyKDL.ChainIkSolverVel_pinv(chain)
            self._nr = PyKDL.ChainIkSolverPos_NR_JL(
                chain, jnt_array(model.lower), jnt_array(model.upper), self._fk, self._vel, NR_JL_MAX_ITERATIONS, eps
            )
        if solver in ("lma", "lma_polish"):
            lma_eps = eps if solver == "lma" else KDL_EPS_FRACTION * LMA_STAGE_TOLERANCE
            self._lma = PyKDL.ChainIkSolverPos_LMA(chain, lma_eps * LMA_ROTATION_WEIGHT, LMA_MAX_ITERATIONS,
                                                   LMA_EPS_JOINTS)
        self._two_pi = 2.0 * math.pi
        self._revolute = [j.type == "revolute" for j in model.chain_joints if j.index >= 0]

    def _into_limits(self, q):
        """Map q by multiples of 2π into the limits (revolute joints); None if impossible."""
        lower, upper = self.model.lower, self.model.upper
        out = q.copy()
        for i in range(len(q)):
            if out[i] < lower[i] - LIMIT_TOLERANCE or out[i] > upper[i] + LIMIT_TOLERANCE:
                if not self._revolute[i]:
                    return None
                k = math.ceil((lower[i] - LIMIT_TOLERANCE - out[i]) / self._two_pi)
                candidate = out[i] + k * self._two_pi
                if candidate > upper[i] + LIMIT_TOLERANCE:
                    return None
                out[i] = candidate
        return np.clip(out, lower, upper)

    def _attempt(self, guess, frame, q_out, target):
        """One KDL run from guess (+ polish for "lma_polish"); the result mapped into the limits, or None.

        KDL's return code is not used: the caller accepts a result only by its FK error.
        """
        n = self.model.n_joints
        solver = self._lma if self._lma is not None else self._nr
        solver.CartToJnt(jnt_array(guess), frame, q_out)
        q = np.array([q_out[i] for i in range(n)])
        if not np.all(np.isfinite(q)):
            return None
        q = self._into_limits(q)
        if q is None or self.solver_name == "lma":
            return q
        return self._polish(q, target)

    def _polish(self, q, target):
        """Gauss-Newton on the tip error [p_t - p; R log(R^T R_t)] with the geometric Jacobian.

        The rotation error is the exact log map (:func:`industrial_motion.model.rotations.relative_rotvec`), which KDL's ``diff`` is not
        below 1e-6 rad; returns q as soon as it is within both tolerances (no step when it already is).
        """
        for _ in range(POLISH_ITERATIONS):
            pose = fk(self.model, q)
            dp, dr = pose_error(pose, target)
            if dp <= self.position_tolerance and dr <= self.orientation_tolerance:
                return q
            error = np.concatenate([target[:3, 3] - pose[:3, 3], pose[:3, :3] @ rotations.relative_rotvec(pose[:3, :3], target[:3, :3])])
            step, *_ = np.linalg.lstsq(jacobian(self.model, q), error, rcond=None)
            q = self._into_limits(q + step)
            if q is None:
                return None
        return q

    def solve(self, base_M_tip, seed, timeout: float = DEFAULT_TIMEOUT, random_seed: int = 0) -> KdlIkResult:
        """Search a joint vector whose tip pose is ``base_M_tip``.

        Parameters
        ----------
        base_M_tip : (4, 4) array, target pose in the base frame (m).
        seed : (n,) array, rad, first initial guess.
        timeout : float, s, no new attempt starts after this budget.
        random_seed : int, seed of the restart generator.

        Returns
        -------
        KdlIkResult (``q`` None when nothing within the tolerances and limits was found).
        """
        import PyKDL

        target = check_pose(base_M_tip, "base_M_tip")
        seed = self.model.check_configuration(seed, "seed")
        frame = kdl_frame(target)
        n = self.model.n_joints
        q_out = PyKDL.JntArray(n)
        rng = None
        start = time.perf_counter()
        attempts = 0
        best = (math.inf, math.inf)
        guess = np.clip(seed, self.model.lower, self.model.upper)
        while True:
            attempts += 1
            q_in = self._attempt(guess, frame, q_out, target)
            if q_in is not None:
                dp, dr = pose_error(fk(self.model, q_in), target)
                if dp <= self.position_tolerance and dr <= self.orientation_tolerance:
                    return KdlIkResult(q_in, attempts, time.perf_counter() - start, dp, dr)
                if dp + dr < best[0] + best[1]:
                    best = (dp, dr)
            if time.perf_counter() - start >= timeout:
                return KdlIkResult(None, attempts, time.perf_counter() - start, *best)
            if rng is None:
                rng = np.random.default_rng(random_seed)
            guess = rng.uniform(self.model.lower, self.model.upper)
