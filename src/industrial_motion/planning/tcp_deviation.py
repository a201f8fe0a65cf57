"""Measured TCP path error: FK of recorded joint states against the ideal line / arc / polyline.

Used by the ``move`` command, the rostests and the latency bench to report how far the executed
TCP path (forward kinematics of the *actual* joint states) is from the commanded geometry.
"""
from dataclasses import dataclass

import numpy as np

from industrial_motion.errors import InvalidInput
from industrial_motion.model.kinematics import fk_batch
from industrial_motion.model.kinematics.pose import pose_error

#: m², floor of a polyline segment's squared length (a repeated vertex is a zero-length segment).
MIN_SEGMENT_LENGTH2 = 1e-300


@dataclass(frozen=True)
class TcpDeviation:
    """Distance of executed TCP positions from an ideal curve.

    Attributes
    ----------
    max : float, m
    mean : float, m
    samples : int
        Number of joint states evaluated.
    final_position_error : float, m
        |p_tcp(last state) - p_goal|.
    final_orientation_error : float, rad
        Rotation angle between the last TCP orientation and the goal orientation.
    """

    max: float
    mean: float
    samples: int
    final_position_error: float
    final_orientation_error: float


def polyline_distance(points, vertices):
    """Distance (M,) in m of ``points`` (M, 3) from the polyline through ``vertices`` (K, 3)."""
    points = np.atleast_2d(points)
    a, b = vertices[:-1], vertices[1:]
    if len(a) == 0:
        return np.linalg.norm(points - vertices[0], axis=1)
    d = b - a
    length2 = np.maximum(np.einsum("ij,ij->i", d, d), MIN_SEGMENT_LENGTH2)
    t = np.clip(np.einsum("mkj,kj->mk", points[:, None, :] - a[None], d) / length2, 0.0, 1.0)
    closest = a[None] + t[..., None] * d[None]
    return np.min(np.linalg.norm(points[:, None, :] - closest, axis=2), axis=1)


def tcp_deviation(model, joint_positions, distance, base_M_goal):
    """Deviation of the TCP path of ``joint_positions`` (M, n) rad.

    Parameters
    ----------
    model : RobotModel
    joint_positions : (M, n) array, rad — recorded actual joint states
    distance : callable (M, 3) -> (M,) m — distance to the ideal curve (e.g. ``LineSegment.distance``,
        ``CircularArc.distance`` or a :func:`polyline_distance` closure)
    base_M_goal : (4, 4) array — goal pose

    Raises
    ------
    InvalidInput
        ``joint_positions`` holds no joint state.
    """
    joint_positions = np.asarray(joint_positions, dtype=float)
    if joint_positions.ndim != 2 or joint_positions.shape[0] == 0:
        raise InvalidInput(f"joint_positions has shape {joint_positions.shape}, expected (M, n) with M >= 1 "
                           "recorded joint states")
    poses = fk_batch(model, joint_positions)
    dist = np.asarray(distance(poses[:, :3, 3]))
    position_error, orientation_error = pose_error(poses[-1], base_M_goal)
    return TcpDeviation(float(dist.max()), float(dist.mean()), int(len(dist)), position_error, orientation_error)
