"""Kinematic data derived from a RobotModel once, when it loads (Pinocchio's model / data split).

:class:`DerivedKinematics` holds what every later call would otherwise recompute from the chain:
the analytic IK solver and its OPW geometry (or the reason the arm has none), the singularity
structure, the arm length that scales the singularity measures, and the reference manipulability
that makes the LIN/CIRC singularity threshold robot independent.  The numpy FK tables are the
model's own field (:attr:`industrial_motion.model.robot.RobotModel.fk_tables`), built first
because everything here runs FK.

KDL solver objects keep internal state and are not thread safe: :meth:`DerivedKinematics.kdl`
gives each thread its own :class:`KdlSolvers`, built on the thread's first call.  This is the
only place KDL solvers are kept.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from industrial_motion.model.kinematics.fk import joint_axes_batch
from industrial_motion.model.kinematics.ik import KDL_ORIENTATION_TOLERANCE, KDL_POSITION_TOLERANCE
from industrial_motion.model.kinematics.ik_analytic import AnalyticIk
from industrial_motion.model.kinematics.opw_geometry import NotOrthoParallel
from industrial_motion.model.kinematics.ik_kdl import KdlIk
from industrial_motion.model.kinematics.jacobian import manipulability_batch, singularity_structure

#: Seeded uniform random configurations within the limits for the reference manipulability.
REFERENCE_SAMPLES = 2000
REFERENCE_RANDOM_SEED = 0


@dataclass(frozen=True, eq=False)
class KdlSolvers:
    """One thread's KDL solvers of a model.

    Attributes
    ----------
    fk : PyKDL.ChainFkSolverPos_recursive
    jacobian : PyKDL.ChainJntToJacSolver
    ik : KdlIk, LMA + Gauss-Newton polish at the IK fallback tolerances (1e-10 m / rad).
    """

    fk: object
    jacobian: object
    ik: KdlIk


class DerivedKinematics:
    """Derived kinematic data of one RobotModel (module docstring); read-only after construction.

    Attributes
    ----------
    analytic_ik : AnalyticIk or None (the arm is not ortho-parallel with a spherical wrist).
    no_analytic_ik_reason : str or None, why ``analytic_ik`` is None.
    singularity_structure : the singular patterns that apply to the arm, or None.
    arm_length : float, m, distance from joint 2 to the tip at q = 0.
    reference_manipulability : float, median Yoshikawa manipulability over
        :data:`REFERENCE_SAMPLES` seeded uniform configurations within the limits (m³ for a 6R arm).
    """

    def __init__(self, model):
        self._model = model
        try:
            self.analytic_ik = AnalyticIk(model)
            self.no_analytic_ik_reason = None
        except NotOrthoParallel as err:
            self.analytic_ik = None
            self.no_analytic_ik_reason = str(err)
        self.singularity_structure = singularity_structure(model)
        _, origins, tip = joint_axes_batch(model, np.zeros((1, model.n_joints)))
        self.arm_length = float(np.linalg.norm(tip[0] - origins[0, min(1, model.n_joints - 1)]))
        rng = np.random.default_rng(REFERENCE_RANDOM_SEED)
        samples = rng.uniform(model.lower, model.upper, size=(REFERENCE_SAMPLES, model.n_joints))
        self.reference_manipulability = float(np.median(manipulability_batch(model, samples)))
        self._per_thread = threading.local()

    def kdl(self) -> KdlSolvers:
        """The calling thread's KDL solvers of the model (built on the thread's first call)."""
        solvers = getattr(self._per_thread, "solvers", None)
        if solvers is None:
            import PyKDL

            chain = self._model.kdl_chain
            solvers = self._per_thread.solvers = KdlSolvers(
                PyKDL.ChainFkSolverPos_recursive(chain), PyKDL.ChainJntToJacSolver(chain),
                KdlIk(self._model, "lma_polish", KDL_POSITION_TOLERANCE, KDL_ORIENTATION_TOLERANCE))
        return solvers

    def ik_solver(self):
        """The solver of :func:`industrial_motion.model.kinematics.ik.solve_ik`: the analytic one
        (shared, immutable) or this thread's KDL fallback."""
        return self.analytic_ik if self.analytic_ik is not None else self.kdl().ik
