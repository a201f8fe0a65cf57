"""Validation of (4, 4) pose inputs and the pose error used by every IK solver."""

from __future__ import annotations

import math

import numpy as np

from industrial_motion.errors import InvalidInput
from industrial_motion.model import rotations

#: Largest deviation of R^T R from the identity accepted for a pose's rotation block.
ROTATION_ORTHONORMALITY_TOLERANCE = 1e-6


def check_pose(a_M_b, name: str = "pose") -> np.ndarray:
    """Validate a homogeneous transform: shape (4, 4), finite, proper rotation, last row (0, 0, 0, 1).

    Returns the pose as a float array.  Plain-float checks keep this under a few µs (it runs in
    every IK call).

    Raises
    ------
    InvalidInput
    """
    m = np.asarray(a_M_b, dtype=float)
    if m.shape != (4, 4):
        raise InvalidInput(f"{name} has shape {m.shape}, expected (4, 4)")
    rows = m.tolist()
    isfinite = math.isfinite
    for i in range(4):
        for k in range(4):
            if not isfinite(rows[i][k]):
                raise InvalidInput(f"{name}[{i}, {k}] = {rows[i][k]} is not finite")
    if rows[3] != [0.0, 0.0, 0.0, 1.0]:
        raise InvalidInput(f"{name} last row is {rows[3]}, expected [0, 0, 0, 1]")
    c0 = (rows[0][0], rows[1][0], rows[2][0])
    c1 = (rows[0][1], rows[1][1], rows[2][1])
    c2 = (rows[0][2], rows[1][2], rows[2][2])

    def dot(a, b):
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]

    dev = max(abs(dot(c0, c0) - 1.0), abs(dot(c1, c1) - 1.0), abs(dot(c2, c2) - 1.0),
              abs(dot(c0, c1)), abs(dot(c0, c2)), abs(dot(c1, c2)))
    cross = (c0[1] * c1[2] - c0[2] * c1[1], c0[2] * c1[0] - c0[0] * c1[2], c0[0] * c1[1] - c0[1] * c1[0])
    det = dot(cross, c2)
    if dev > ROTATION_ORTHONORMALITY_TOLERANCE or det <= 0:
        raise InvalidInput(
            f"{name} rotation is not a proper rotation: |R^T R - I| = {dev:.3g} "
            f"(limit {ROTATION_ORTHONORMALITY_TOLERANCE:g}), det = {det:.6g}"
        )
    return m


def check_poses(poses, name: str = "poses") -> np.ndarray:
    """Validate (N, 4, 4) transforms as :func:`check_pose` does, vectorised."""
    m = np.asarray(poses, dtype=float)
    if m.ndim != 3 or m.shape[1:] != (4, 4):
        raise InvalidInput(f"{name} has shape {m.shape}, expected (N, 4, 4)")
    finite = np.isfinite(m)
    if not finite.all():
        where = tuple(int(x) for x in np.argwhere(~finite)[0])
        raise InvalidInput(f"{name}[{where[0]}, {where[1]}, {where[2]}] = {m[where]} is not finite")
    rot = m[:, :3, :3]
    dev = np.abs(np.swapaxes(rot, 1, 2) @ rot - np.eye(3)).max(axis=(1, 2))
    det = np.linalg.det(rot)
    bad = np.flatnonzero((dev > ROTATION_ORTHONORMALITY_TOLERANCE) | (det <= 0))
    if bad.size:
        k = int(bad[0])
        raise InvalidInput(
            f"{name}[{k}] rotation is not a proper rotation: |R^T R - I| = {dev[k]:.3g} "
            f"(limit {ROTATION_ORTHONORMALITY_TOLERANCE:g}), det = {det[k]:.6g}"
        )
    return m


def pose_error(a_M_b, a_M_target):
    """(position error m, orientation error rad) between two poses: |p - p_t| and the angle of R^T R_t."""
    a = np.asarray(a_M_b)
    b = np.asarray(a_M_target)
    dp = float(math.sqrt(float(((a[:3, 3] - b[:3, 3]) ** 2).sum())))
    return dp, rotations.relative_angle(a[:3, :3], b[:3, :3])


def pose_errors(poses_a, poses_b):
    """Vectorised :func:`pose_error` over (N, 4, 4) arrays -> ((N,) m, (N,) rad)."""
    a = np.asarray(poses_a)
    b = np.asarray(poses_b)
    dp = np.linalg.norm(a[:, :3, 3] - b[:, :3, 3], axis=1)
    return dp, np.atleast_1d(rotations.relative_angle(a[:, :3, :3], b[:, :3, :3]))
