"""Geometric Jacobian, Yoshikawa manipulability and recognition of singular configurations.

The geometric Jacobian at the tip, in the base frame, rows ``[v; w]``: for a revolute joint i
with world axis :math:`z_i` through :math:`o_i`, column i is
:math:`[z_i \\times (p_{tip} - o_i);\\; z_i]`; for a prismatic joint :math:`[z_i; 0]`
(Siciliano et al., *Robotics*, Eq. 3.30).  KDL's ``ChainJntToJacSolver`` computes the same matrix
(reference point at the tip, base-frame axes); the unit tests use it as the oracle.

Singularity patterns of 6R arms (Siciliano §3.3) are recognised from the joint axes:

* wrist: the axes of joints 4 and 6 are parallel (joint 5 at its alignment angle);
* elbow: joint 2's axis, joint 3's axis and the elbow's distal point (wrist centre for a
  spherical wrist, joint 4's axis when it is parallel to joints 2 and 3) lie in one plane
  (arm stretched or folded);
* shoulder: the decoupling point (wrist centre, or the intersection of axes 5 and 6) lies on
  the cylinder of radius ``|lateral offset|`` around joint 1's axis, where the two shoulder
  solutions of the IK merge (on the axis itself when the offset is zero).

Any configuration whose smallest singular value of J is below ``SINGULAR_VALUE_TOLERANCE`` is
reported singular even when no named pattern matches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from industrial_motion.model.kinematics.fk import check_configurations, joint_axes, joint_axes_batch

#: Smallest singular value of J (units mixed m/rad, dimensionless in practice) below which a
#: configuration is called singular.
SINGULAR_VALUE_TOLERANCE = 1e-3

#: Sine of the angle between two joint axes below which they count as parallel (wrist pattern).
PARALLEL_AXES_TOLERANCE = 1e-3

#: Distance (m) of a point from a plane / cylinder below which the elbow / shoulder pattern holds.
PATTERN_DISTANCE_TOLERANCE = 1e-3

#: Distance (m) between lines below which they are taken to intersect (structure detection).
INTERSECTION_TOLERANCE = 1e-9

#: 1 - cos² of the angle between two line directions (dimensionless) below which they are parallel
#: and have no unique closest points.
PARALLEL_LINES_TOLERANCE = 1e-12


@dataclass(frozen=True)
class SingularityReport:
    """Singularity analysis of one configuration.

    Attributes
    ----------
    singular : bool
        True if any pattern holds or ``sigma_min < SINGULAR_VALUE_TOLERANCE``.
    kinds : frozenset of {"wrist", "elbow", "shoulder", "unclassified"}
    sigma_min : float, smallest singular value of the (6, n) Jacobian.
    manipulability : float, Yoshikawa ``sqrt(det(J J^T))``.
    wrist_sin : float or None, sine of the angle between axes 4 and 6.
    elbow_distance : float or None, m, distance of the elbow's distal point from the plane of axes 2, 3.
    shoulder_distance : float or None, m, distance of the decoupling point from the shoulder cylinder.
    """

    singular: bool
    kinds: frozenset
    sigma_min: float
    manipulability: float
    wrist_sin: float | None
    elbow_distance: float | None
    shoulder_distance: float | None


def jacobian_batch(model, Q) -> np.ndarray:
    """(N, 6, n) geometric Jacobians at the tip in the base frame, rows [v (m/s); w (rad/s)] per unit q̇."""
    Q = np.atleast_2d(check_configurations(model, Q))
    axes, origins, tip = joint_axes_batch(model, Q)
    jac = np.zeros((Q.shape[0], 6, model.n_joints))
    revolute = np.array([j.type == "revolute" for j in model.chain_joints if j.index >= 0])
    lever = tip[:, None, :] - origins
    jv = np.where(revolute[None, :, None], np.cross(axes, lever), axes)
    jw = np.where(revolute[None, :, None], axes, 0.0)
    jac[:, :3, :] = np.swapaxes(jv, 1, 2)
    jac[:, 3:, :] = np.swapaxes(jw, 1, 2)
    return jac


def jacobian(model, q) -> np.ndarray:
    """(6, n) geometric Jacobian of one configuration q (n,) rad, at the tip, base frame, rows [v; w]."""
    axes, origins, tip = joint_axes(model, q)
    revolute = model.fk_tables.folded_stack.revolute
    jac = np.empty((6, model.n_joints))
    ax, ay, az = axes.T
    lx, ly, lz = (tip - origins).T
    # z x (p_tip - o), written out: np.cross costs more than the arithmetic for (n, 3)
    jac[0], jac[1], jac[2] = ay * lz - az * ly, az * lx - ax * lz, ax * ly - ay * lx
    jac[3:] = axes.T
    if not revolute.all():
        jac[:3, ~revolute] = axes[~revolute].T
        jac[3:, ~revolute] = 0.0
    return jac


def manipulability_batch(model, Q) -> np.ndarray:
    """(N,) Yoshikawa manipulability sqrt(det(J J^T)) = product of the singular values of J."""
    sv = np.linalg.svd(jacobian_batch(model, Q), compute_uv=False)
    return np.prod(sv, axis=-1)


def manipulability(model, q) -> float:
    """Yoshikawa manipulability sqrt(det(J J^T)) of one configuration (0 at a singularity)."""
    q = model.check_configuration(q)
    return float(manipulability_batch(model, q[None, :])[0])


def closest_points(p1, u1, p2, u2, parallel_tolerance=PARALLEL_LINES_TOLERANCE):
    """Closest points of two lines (point, unit direction), m; (None, None) if parallel
    (``1 - (u1 . u2)^2 < parallel_tolerance``)."""
    w = p1 - p2
    b = float(u1 @ u2)
    denom = 1.0 - b * b
    if denom < parallel_tolerance:
        return None, None
    d, e = float(u1 @ w), float(u2 @ w)
    s = (b * e - d) / denom
    t = (e - b * d) / denom
    return p1 + s * u1, p2 + t * u2


@dataclass(frozen=True)
class _Structure:
    """Which points the singularity patterns of a 6R arm use (derived from the zero configuration).

    spherical_wrist: axes 4, 5, 6 meet (elbow distal point and decoupling point: the wrist centre).
    axis4_parallel_arm: axes 2, 3, 4 parallel (UR type: distal point on axis 4, decoupling point
    where axes 5 and 6 meet).
    """

    spherical_wrist: bool
    axis4_parallel_arm: bool


def singularity_structure(model):
    """The model's singularity _Structure, or None if no pattern applies (derived once, at load)."""
    result = None
    if model.n_joints == 6 and all(j.type == "revolute" for j in model.chain_joints if j.index >= 0):
        u, o, _ = joint_axes(model, np.zeros(6))
        if np.linalg.norm(np.cross(u[1], u[2])) < INTERSECTION_TOLERANCE:
            spherical = False
            c45 = closest_points(o[3], u[3], o[4], u[4])
            c56 = closest_points(o[4], u[4], o[5], u[5])
            if c45[0] is not None and c56[0] is not None:
                spherical = bool(
                    np.linalg.norm(c45[0] - c45[1]) < INTERSECTION_TOLERANCE
                    and np.linalg.norm(c56[0] - c56[1]) < INTERSECTION_TOLERANCE
                    and np.linalg.norm(c45[0] - c56[0]) < INTERSECTION_TOLERANCE
                )
            parallel4 = bool(np.linalg.norm(np.cross(u[1], u[3])) < INTERSECTION_TOLERANCE)
            if spherical or parallel4:
                result = _Structure(spherical, parallel4 and not spherical)
    return result


def singularity(model, q) -> SingularityReport:
    """Classify the configuration q (n,) rad as regular or singular (wrist / elbow / shoulder patterns).

    Patterns are evaluated for 6R arms with parallel axes 2 and 3 and either a spherical wrist or
    axis 4 parallel to them; other arms get only the singular-value test ("unclassified").
    """
    q = model.check_configuration(q)
    sv = np.linalg.svd(jacobian(model, q), compute_uv=False)
    kinds = set()
    wrist_sin = elbow_distance = shoulder_distance = None
    structure = model.derived.singularity_structure
    if structure is not None:
        u, o, _ = joint_axes(model, q)
        wrist_sin = float(np.linalg.norm(np.cross(u[3], u[5])))
        if wrist_sin < PARALLEL_AXES_TOLERANCE:
            kinds.add("wrist")
        if structure.spherical_wrist:
            distal = decoupling = closest_points(o[3], u[3], o[4], u[4])[0]
        else:
            distal = o[3]
            decoupling = closest_points(o[4], u[4], o[5], u[5])[0]
        # elbow: distal point in the plane through axis 2 that contains axis 3
        to3 = o[2] - o[1]
        to3 = to3 - (to3 @ u[1]) * u[1]
        normal = np.cross(u[1], to3)
        elbow_distance = float(abs((distal - o[1]) @ normal) / np.linalg.norm(normal))
        if elbow_distance < PATTERN_DISTANCE_TOLERANCE:
            kinds.add("elbow")
        # shoulder: distance of the decoupling point from axis 1 equals its (constant) offset
        # along axis 2, where the two shoulder IK roots merge
        rel = decoupling - o[0]
        radial = float(np.linalg.norm(rel - (rel @ u[0]) * u[0]))
        lateral = abs(float(rel @ u[1]))
        shoulder_distance = abs(radial - lateral)
        if shoulder_distance < PATTERN_DISTANCE_TOLERANCE:
            kinds.add("shoulder")
    sigma_min = float(sv[-1])
    if sigma_min < SINGULAR_VALUE_TOLERANCE and not kinds:
        kinds.add("unclassified")
    return SingularityReport(
        singular=bool(kinds),
        kinds=frozenset(kinds),
        sigma_min=sigma_min,
        manipulability=float(np.prod(sv)),
        wrist_sin=wrist_sin,
        elbow_distance=elbow_distance,
        shoulder_distance=shoulder_distance,
    )
