"""PyKDL conversions and KDL's FK / Jacobian: the reference the numpy kinematics is tested against.

Debian ships no ``kdl_parser_py``, so :func:`kdl_chain_from_joints` does the URDF -> KDL conversion
the way ``kdl_parser`` does in C++.  KDL solver objects keep internal state and are not thread
safe: the functions here use the calling thread's solvers, owned by the model's derived data
(:meth:`industrial_motion.model.kinematics.derived.DerivedKinematics.kdl`).

Poses are (4, 4) homogeneous matrices, metres; joint values rad (m prismatic).
"""

from __future__ import annotations

import numpy as np


def kdl_chain_from_joints(chain_joints):
    """PyKDL.Chain of the given ChainJoint sequence (kdl_parser's URDF -> KDL mapping).

    Segment i is named after ``chain_joints[i].child_link``; its joint is
    ``Joint(name, F.p, F.M * axis, RotAxis | TransAxis)`` and ``f_tip = F`` with ``F`` the URDF
    origin, so ``segment.pose(q) = F * Rot(axis, q)`` (URDF semantics); fixed joints become
    ``Joint.Fixed`` segments.
    """
    import PyKDL

    chain = PyKDL.Chain()
    for j in chain_joints:
        frame = kdl_frame(j.parent_M_joint)
        if j.type == "fixed":
            joint = PyKDL.Joint(j.name, PyKDL.Joint.Fixed)
        else:
            axis = frame.M * PyKDL.Vector(*(float(a) for a in j.axis))
            kind = PyKDL.Joint.RotAxis if j.type == "revolute" else PyKDL.Joint.TransAxis
            joint = PyKDL.Joint(j.name, frame.p, axis, kind)
        chain.addSegment(PyKDL.Segment(j.child_link, joint, frame))
    return chain


def kdl_frame(a_M_b):
    """PyKDL.Frame of a (4, 4) homogeneous matrix."""
    import PyKDL

    m = np.asarray(a_M_b, dtype=float)
    rot = PyKDL.Rotation(*(float(x) for x in m[:3, :3].ravel()))
    return PyKDL.Frame(rot, PyKDL.Vector(float(m[0, 3]), float(m[1, 3]), float(m[2, 3])))


def matrix_from_kdl_frame(frame) -> np.ndarray:
    """(4, 4) homogeneous matrix of a PyKDL.Frame."""
    out = np.eye(4)
    for i in range(3):
        for k in range(3):
            out[i, k] = frame.M[i, k]
        out[i, 3] = frame.p[i]
    return out


def jnt_array(q):
    """PyKDL.JntArray of a (n,) vector."""
    import PyKDL

    arr = PyKDL.JntArray(len(q))
    for i, v in enumerate(q):
        arr[i] = float(v)
    return arr


def fk_kdl(model, q) -> np.ndarray:
    """Tip pose (4, 4) by KDL's ChainFkSolverPos_recursive (the reference for the numpy FK)."""
    import PyKDL

    q = model.check_configuration(q)
    frame = PyKDL.Frame()
    model.derived.kdl().fk.JntToCart(jnt_array(q), frame)
    return matrix_from_kdl_frame(frame)


def link_poses_kdl(model, q) -> np.ndarray:
    """Poses (L, 4, 4) of ``model.link_names`` by KDL (segment k ends in link k + 1)."""
    import PyKDL

    q = model.check_configuration(q)
    solver = model.derived.kdl().fk
    arr = jnt_array(q)
    out = np.empty((len(model.link_names), 4, 4))
    out[0] = np.eye(4)
    for k in range(1, len(model.link_names)):
        frame = PyKDL.Frame()
        solver.JntToCart(arr, frame, k)
        out[k] = matrix_from_kdl_frame(frame)
    return out


def jacobian_kdl(model, q) -> np.ndarray:
    """(6, n) Jacobian by KDL's ChainJntToJacSolver (reference point: tip, base frame axes)."""
    import PyKDL

    q = model.check_configuration(q)
    jac = PyKDL.Jacobian(model.n_joints)
    model.derived.kdl().jacobian.JntToJac(jnt_array(q), jac)
    return np.array([[jac[r, c] for c in range(model.n_joints)] for r in range(6)])
