"""The OPW parameters of an ortho-parallel 6R arm with a spherical wrist, derived from its URDF.

Every length and angle :class:`industrial_motion.model.kinematics.ik_analytic.AnalyticIk` uses is
read from the joint axes and origins at q = 0 in a canonical frame (z along axis 1, y along
axis 2, origin on axis 1), never typed in; the derivation and the formulas are in
:mod:`industrial_motion.model.kinematics.ik_analytic`.  Lengths m, angles rad.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from industrial_motion.errors import RobotModelError
from industrial_motion.model.kinematics.fk import fk, joint_axes_batch
from industrial_motion.model.kinematics.jacobian import closest_points

#: Geometric tests of the structure (axes perpendicular / parallel / intersecting), m or sine.
STRUCTURE_TOLERANCE = 1e-9


@dataclass(frozen=True)
class OpwGeometry:
    """Parameters derived from the URDF (canonical frame: z = axis 1, y = axis 2, origin on axis 1).

    Lengths in m.  ``base_M_canon`` maps canonical coordinates to the base frame.
    """

    base_M_canon: np.ndarray  # (4, 4)
    wrist_zero: np.ndarray  # (3,) W0, canonical
    axis2_point: np.ndarray  # (2,) (x, z) of axis 2, canonical
    axis3_sign: float  # u3 . u2
    p23: np.ndarray  # (2,) axis 2 -> axis 3 in the xz plane
    w3: np.ndarray  # (2,) axis 3 -> W0 in the xz plane
    tip_to_wrist: np.ndarray  # (3,) d: W = p + R d, tip frame
    wrist_basis: np.ndarray  # (3, 3) E = [u4, u5, u4 x u5], canonical
    psi5: float  # u6 = Rot(u5, psi5) u4
    orientation_const: np.ndarray  # (3, 3) K = R_M^T Rot(u5, psi5) E, canonical
    psi3: float
    rho3: float
    k3_offset: float  # (|p23|^2 + |w3|^2) / 2


def _rot(axis, angle):
    axis = np.asarray(axis, dtype=float)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


class NotOrthoParallel(RobotModelError):
    """The robot is not an ortho-parallel 6R arm with a spherical wrist: it has no analytic IK."""


def _not_opw(model, why):
    return NotOrthoParallel(f"robot {model.name!r} has no analytic IK: {why}")


def _zero_axes(model):
    """Joint axes (6, 3) and points on them (6, 3) at q = 0 of a 6R model; NotOrthoParallel otherwise."""
    if model.n_joints != 6:
        raise _not_opw(model, f"{model.n_joints} joints, not 6")
    if any(j.type != "revolute" for j in model.chain_joints if j.index >= 0):
        raise _not_opw(model, "not every joint is revolute")
    axes, origins, _ = joint_axes_batch(model, np.zeros((1, 6)))
    return axes[0], origins[0]


def _spherical_wrist_centre(model, u, o):
    """The point W0 where axes 4, 5, 6 meet, after checking the ortho-parallel structure."""
    tol = STRUCTURE_TOLERANCE
    if abs(float(u[0] @ u[1])) > tol:
        raise _not_opw(model, "axes 1 and 2 are not perpendicular")
    if np.linalg.norm(np.cross(u[1], u[2])) > tol:
        raise _not_opw(model, "axes 2 and 3 are not parallel")
    for a, b in ((3, 4), (4, 5)):
        if abs(float(u[a] @ u[b])) > tol:
            raise _not_opw(model, f"axes {a + 1} and {b + 1} are not perpendicular")
    c45 = closest_points(o[3], u[3], o[4], u[4], tol)
    c56 = closest_points(o[4], u[4], o[5], u[5], tol)
    if c45[0] is None or c56[0] is None:
        raise _not_opw(model, "wrist axes are parallel")
    if max(np.linalg.norm(c45[0] - c45[1]), np.linalg.norm(c56[0] - c56[1]), np.linalg.norm(c45[1] - c56[0])) > tol:
        raise _not_opw(model, "axes 4, 5, 6 do not meet in one point (no spherical wrist)")
    return c45[1]


def derive_geometry(model) -> OpwGeometry:
    """The OPW parameters of ``model``, derived from its joint axes at q = 0 (module docstring).

    Raises
    ------
    NotOrthoParallel
        Naming the structural test the model fails (joint count or type, axes not perpendicular /
        parallel, no spherical wrist).
    """
    u, o = _zero_axes(model)
    wrist0 = _spherical_wrist_centre(model, u, o)
    # canonical frame: z = u1, y = u2, x = y x z, origin = foot of axis 1 on the common normal with axis 2
    z, y = u[0], u[1]
    x = np.cross(y, z)
    c12 = closest_points(o[0], u[0], o[1], u[1], STRUCTURE_TOLERANCE)
    origin = c12[0]
    rot = np.column_stack([x, y, z])
    base_M_canon = np.eye(4)
    base_M_canon[:3, :3] = rot
    base_M_canon[:3, 3] = origin

    def canon(p):
        return rot.T @ (p - origin)

    p2, p3, w0 = canon(o[1]), canon(o[2]), canon(wrist0)
    p23 = np.array([p3[0] - p2[0], p3[2] - p2[2]])
    w3 = np.array([w0[0] - p3[0], w0[2] - p3[2]])
    if np.linalg.norm(p23) < STRUCTURE_TOLERANCE or np.linalg.norm(w3) < STRUCTURE_TOLERANCE:
        raise _not_opw(model, "axes 2 and 3 coincide or the wrist centre lies on axis 3")
    tip0 = fk(model, np.zeros(6))
    tip_to_wrist = tip0[:3, :3].T @ (wrist0 - tip0[:3, 3])
    u4, u5, u6 = rot.T @ u[3], rot.T @ u[4], rot.T @ u[5]
    psi5 = math.atan2(float(np.cross(u4, u6) @ u5), float(u4 @ u6))
    basis = np.column_stack([u4, u5, np.cross(u4, u5)])
    r_m = rot.T @ tip0[:3, :3]
    a3 = float(p23 @ w3)
    b3 = float(p23[0] * w3[1] - p23[1] * w3[0])
    return OpwGeometry(
        base_M_canon=base_M_canon,
        wrist_zero=w0,
        axis2_point=np.array([p2[0], p2[2]]),
        axis3_sign=float(np.sign(u[2] @ u[1])),
        p23=p23,
        w3=w3,
        tip_to_wrist=tip_to_wrist,
        wrist_basis=basis,
        psi5=psi5,
        orientation_const=r_m.T @ _rot(u5, psi5) @ basis,
        psi3=math.atan2(b3, a3),
        rho3=float(np.linalg.norm(p23) * np.linalg.norm(w3)),
        k3_offset=0.5 * float(p23 @ p23 + w3 @ w3),
    )
