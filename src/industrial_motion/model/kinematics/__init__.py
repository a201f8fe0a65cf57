"""Kinematics of a RobotModel: FK (KDL + batched numpy), Jacobian, IK (analytic / KDL).

API::

    fk(model, q) -> (4, 4)            fk_batch(model, Q (N, n)) -> (N, 4, 4)
    link_poses(model, q) -> (L, 4, 4) link_poses_batch(model, Q) -> (N, L, 4, 4)
    jacobian(model, q) -> (6, n)      manipulability(model, q) -> float
    solve_ik(model, base_M_tip, seed) -> (n,)   raises UnreachablePose
"""

from industrial_motion.model.kinematics.fk import fk, fk_batch, link_poses, link_poses_batch
from industrial_motion.model.kinematics.ik import solve_ik, solve_ik_batch
from industrial_motion.model.kinematics.kdl import fk_kdl
from industrial_motion.model.kinematics.ik_analytic import AnalyticIk, IkSolutions
from industrial_motion.model.kinematics.ik_kdl import KdlIk, KdlIkResult
from industrial_motion.model.kinematics.jacobian import (
    SingularityReport,
    jacobian,
    jacobian_batch,
    manipulability,
    manipulability_batch,
    singularity,
)

__all__ = [
    "fk",
    "fk_batch",
    "fk_kdl",
    "link_poses",
    "link_poses_batch",
    "jacobian",
    "jacobian_batch",
    "manipulability",
    "manipulability_batch",
    "singularity",
    "SingularityReport",
    "solve_ik",
    "solve_ik_batch",
    "AnalyticIk",
    "IkSolutions",
    "KdlIk",
    "KdlIkResult",
]
