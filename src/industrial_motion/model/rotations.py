"""Rotations, on ``scipy.spatial.transform.Rotation``: the one place that converts between rotation
matrices, quaternions (x, y, z, w, geometry_msgs order), URDF roll-pitch-yaw and rotation vectors,
and measures rotation angles.

Every function takes stacks: a ``(..., 3, 3)`` array of matrices gives ``(...)`` angles or
``(..., 3)`` vectors. Angles are in rad; scipy computes them from the quaternion
(``2 atan2(|v|, |w|)``), which is accurate near 0 and near π, unlike ``arccos((tr R - 1) / 2)``.
"""
import numpy as np
from scipy.spatial.transform import Rotation

from industrial_motion.errors import InvalidInput

#: A quaternion whose norm is below this (dimensionless) has no orientation to normalise.
MIN_QUATERNION_NORM = 1e-9


def _rotations(base_R_b):
    """scipy Rotation of a (3, 3) or (N, 3, 3) stack, and the leading shape to give back."""
    r = np.asarray(base_R_b, dtype=float)
    lead = r.shape[:-2]
    return Rotation.from_matrix(r.reshape(-1, 3, 3)), lead


def angle(base_R_b):
    """Rotation angle in [0, π] of each matrix of ``base_R_b`` ((..., 3, 3)) -> (...) rad."""
    rot, lead = _rotations(base_R_b)
    out = rot.magnitude().reshape(lead)
    return float(out) if out.ndim == 0 else out


def relative_angle(base_R_a, base_R_b):
    """Angle (rad, [0, π]) of the rotation taking orientation ``a`` to ``b``: the geodesic distance on
    SO(3), ``angle(R_aᵀ R_b)``, for (..., 3, 3) stacks -> (...)."""
    ra = np.asarray(base_R_a, dtype=float)
    rb = np.asarray(base_R_b, dtype=float)
    return angle(np.swapaxes(ra, -1, -2) @ rb)


def rotvec(base_R_b):
    """Rotation vector (axis · angle, rad) of each matrix ((..., 3, 3)) -> (..., 3): the log map of SO(3)."""
    rot, lead = _rotations(base_R_b)
    return rot.as_rotvec().reshape(lead + (3,))


def relative_rotvec(base_R_a, base_R_b):
    """Rotation vector of ``R_aᵀ R_b`` ((..., 3, 3) stacks) -> (..., 3), in frame a."""
    ra = np.asarray(base_R_a, dtype=float)
    return rotvec(np.swapaxes(ra, -1, -2) @ np.asarray(base_R_b, dtype=float))


def quaternion_from_matrix(base_R_b):
    """Unit quaternion (x, y, z, w) of a rotation matrix ((3, 3) -> (4,), or (N, 3, 3) -> (N, 4))."""
    rot, lead = _rotations(base_R_b)
    return rot.as_quat().reshape(lead + (4,))


def matrix_from_quaternion(xyzw):
    """(3, 3) rotation matrix of a quaternion (x, y, z, w), normalised first.

    Raises
    ------
    InvalidInput
        The norm is not finite or below :data:`MIN_QUATERNION_NORM`.
    """
    q = np.asarray(xyzw, dtype=float).reshape(4)
    norm = float(np.linalg.norm(q))
    if not np.isfinite(norm) or norm < MIN_QUATERNION_NORM:
        raise InvalidInput(f"orientation quaternion (x, y, z, w) = ({q[0]}, {q[1]}, {q[2]}, {q[3]}) has norm "
                           f"{norm}, expected a finite norm >= {MIN_QUATERNION_NORM:g}")
    return Rotation.from_quat(q / norm).as_matrix()


def rpy_matrix(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """(3, 3) rotation of URDF ``rpy`` (rad): fixed axes X, then Y, then Z, ``R = Rz(yaw) Ry(pitch) Rx(roll)``."""
    return Rotation.from_euler("xyz", [roll, pitch, yaw]).as_matrix()
