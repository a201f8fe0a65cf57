"""Forward kinematics: a vectorised numpy implementation over N configurations (KDL reference: :mod:`.kdl`).

The numpy FK precomputes, once per model (:func:`build_fk_tables`, at load), every joint's fixed placement and axis.  For a revolute
joint with placement ``F`` (rotation ``F_R``, translation ``F_p``) and unit axis ``a`` (skew matrix
``K``), Rodrigues' formula gives the joint's local rotation

.. math:: F_R \\, R(a, q) = (F_R + F_R K^2) + \\sin q \\, (F_R K) - \\cos q \\, (F_R K^2)

so a batch of N configurations costs one ``sin``/``cos`` per joint and a stacked 3x3 product.
Fixed joints are folded into the next movable joint's placement (and the tail into a constant
tip offset) for :func:`fk_batch`; :func:`link_poses_batch` keeps every link.

Poses are (4, 4) homogeneous ``base_M_link`` matrices, metres; joint values rad (m prismatic).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from industrial_motion.errors import InvalidInput


@dataclass(frozen=True, eq=False)
class _JointTable:
    """Per-joint constants of the numpy FK (see module docstring)."""

    index: int  # position in q, -1 for fixed
    revolute: bool
    rot_const: np.ndarray  # (3, 3) F_R + F_R K^2 (revolute) or F_R
    rot_sin: np.ndarray  # (3, 3) F_R K
    rot_cos: np.ndarray  # (3, 3) F_R K^2
    trans: np.ndarray  # (3,) F_p
    axis_parent: np.ndarray  # (3,) F_R a, the axis in the parent link frame (prismatic motion)
    sparse_const: tuple = ()  # the same as row-major float tuples, |x| < SPARSE_ENTRY set to 0
    sparse_sin: tuple = ()
    sparse_cos: tuple = ()
    sparse_trans: tuple = ()
    sparse_axis: tuple = ()


@dataclass(frozen=True, eq=False)
class FkTables:
    """Precomputed FK constants of a RobotModel.

    Attributes
    ----------
    folded : tuple of _JointTable, one per movable joint, fixed joints folded into the next one.
    tail : (4, 4) array, the fixed transform from the last movable joint's child to the tip.
    links : tuple of _JointTable, one per chain joint (fixed joints included), for link poses.
    """

    folded: tuple
    tail: np.ndarray
    links: tuple
    folded_stack: "_Stack"  # the folded tables stacked for single-configuration evaluation
    links_stack: "_Stack"  # the per-link tables stacked (fixed joints: constant transforms)


@dataclass(frozen=True, eq=False)
class _Stack:
    """Joint tables as (J, 4, 4) homogeneous parts: local(q) = const + sin q sin_part - cos q cos_part + q linear."""

    index: np.ndarray  # (J,) position in q; fixed joints point at 0 with zero q-dependent parts
    const: np.ndarray
    sin_part: np.ndarray
    cos_part: np.ndarray
    linear: np.ndarray
    any_prismatic: bool
    axis: np.ndarray  # (J, 3) joint axis in the parent frame (F_R a), zeros for fixed joints
    trans: np.ndarray  # (J, 3) placement translation F_p
    revolute: np.ndarray  # (J,) bool


def _stack(tables):
    count = len(tables)
    const = np.zeros((count, 4, 4))
    sin_part = np.zeros((count, 4, 4))
    cos_part = np.zeros((count, 4, 4))
    linear = np.zeros((count, 4, 4))
    index = np.zeros(count, dtype=int)
    for k, t in enumerate(tables):
        const[k, :3, :3] = t.rot_const
        const[k, :3, 3] = t.trans
        const[k, 3, 3] = 1.0
        if t.index >= 0:
            index[k] = t.index
            if t.revolute:
                sin_part[k, :3, :3] = t.rot_sin
                cos_part[k, :3, :3] = t.rot_cos
            else:
                linear[k, :3, 3] = t.axis_parent
    # a fixed joint has cos_part = 0 and sin_part = 0, so it ignores q[index]
    axis = np.array([t.axis_parent for t in tables]).reshape(count, 3)
    trans = np.array([t.trans for t in tables]).reshape(count, 3)
    revolute = np.array([t.revolute and t.index >= 0 for t in tables], dtype=bool)
    return _Stack(index, const, sin_part, cos_part, linear, bool(np.any(linear)), axis, trans, revolute)


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _table(index, kind, placement, axis):
    rot = placement[:3, :3]
    trans = placement[:3, 3].copy()
    if kind == "revolute":
        k = _skew(axis)
        k2 = k @ k
        parts = (rot + rot @ k2, rot @ k, rot @ k2)
    else:
        parts = (rot.copy(), np.zeros((3, 3)), np.zeros((3, 3)))
    axis_parent = rot @ axis
    sparse = [tuple(_snap(x) for x in a.ravel()) for a in (*parts, trans, axis_parent)]
    return _JointTable(index, kind == "revolute", *parts, trans, axis_parent, *sparse)


def build_fk_tables(chain_joints) -> FkTables:
    """The FK constants of a chain (``RobotModel.chain_joints``); the model builds them once, at load."""
    folded = []
    links = []
    pending = np.eye(4)
    for j in chain_joints:
        links.append(_table(j.index, j.type, j.parent_M_joint, j.axis))
        placement = pending @ j.parent_M_joint
        if j.type == "fixed":
            pending = placement
        else:
            folded.append(_table(j.index, j.type, placement, j.axis))
            pending = np.eye(4)
    return FkTables(tuple(folded), pending, tuple(links), _stack(folded), _stack(links))


def check_configurations(model, q, name="Q") -> np.ndarray:
    """Validate joint vectors: shape (n,) or (N, n), finite.  Returns a float array.

    Raises
    ------
    InvalidInput
        Wrong last dimension, NaN or inf.
    """
    q = np.asarray(q, dtype=float)
    n = model.n_joints
    if q.ndim not in (1, 2) or q.shape[-1] != n:
        raise InvalidInput(f"{name} has shape {q.shape}, expected (..., {n}) for joints {model.joint_names}")
    finite = np.isfinite(q)
    if not finite.all():
        where = np.argwhere(~finite)[0]
        raise InvalidInput(f"{name}{list(where)} = {q[tuple(where)]} ({model.joint_names[where[-1]]}) is not finite")
    return q


#: Table entries below this magnitude are exact zeros for the batched FK (cos(pi/2) = 6e-17 in
#: URDF rpy values), which lets it skip them; the change is below double-precision resolution.
SPARSE_ENTRY = 1e-15


#: Batches of at most this many configurations are evaluated as stacked (N, 4, 4) products
#: (:func:`_stacked_chain`); larger ones by the structure-of-arrays walk (:func:`_walk`). The walk
#: costs ~0.35 ms of Python bookkeeping whatever N is, the stacked products ~40 us + 1.8 us per
#: configuration: measured crossover on the IRB 120 between N = 128 (0.28 vs 0.47 ms) and N = 256
#: (0.65 vs 0.55 ms), so single configurations (OMPL's state validity check) take ~0.04 ms instead of ~0.4 ms.
STACKED_BATCH_MAX = 128


def _snap(x):
    x = float(x)
    return 0.0 if abs(x) < SPARSE_ENTRY else x


def _is_zero(x):
    return isinstance(x, float) and x == 0.0


def _mul(coef, x):
    """coef * x for a float coef and a float or (N,) array x, skipping zeros and ones."""
    if coef == 0.0 or _is_zero(x):
        return 0.0
    if coef == 1.0:
        return x
    if coef == -1.0:
        return -x
    return coef * x


def _add(a, b):
    if _is_zero(a):
        return b
    if _is_zero(b):
        return a
    return a + b


def _matmul_entries(r, l):
    """Row-major 3x3 product of entry lists (floats or (N,) arrays), skipping zero terms."""
    out = []
    for i in range(3):
        for k in range(3):
            total = 0.0
            for j in range(3):
                a, b = r[3 * i + j], l[3 * j + k]
                if _is_zero(a) or _is_zero(b):
                    continue
                term = a * b if not (isinstance(a, float) and a == 1.0) else b
                total = _add(total, term)
            out.append(total)
    return out


def _rotate_entries(r, v):
    """r (3x3 entries) @ v (3 entries: floats or arrays)."""
    out = []
    for i in range(3):
        total = 0.0
        for j in range(3):
            a, b = r[3 * i + j], v[j]
            if _is_zero(a) or _is_zero(b):
                continue
            total = _add(total, a * b if not (isinstance(a, float) and a == 1.0) else b)
        out.append(total)
    return out


def _walk(tables, Q, on_joint=None, on_step=None):
    """Structure-of-arrays walk over ``tables`` for N configurations Q (N, n).

    The rotation is kept as 9 entries and the position as 3, each a float (constant over the
    batch, e.g. an exact 0 or 1) or an (N,) array, so a joint about a coordinate axis costs a
    handful of (N,) products instead of a stacked (N, 3, 3) matmul.  ``on_joint(table, R, p)``
    is called before each movable joint (its frame is the parent's composed with the
    placement), ``on_step(k, R, p)`` after each table.  Returns the final (R, p).
    """
    rot = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    pos = [0.0, 0.0, 0.0]
    for k, t in enumerate(tables):
        if on_joint is not None and t.index >= 0:
            on_joint(t, rot, pos)
        trans = list(t.sparse_trans)
        if t.index >= 0 and t.revolute:
            qcol = Q[:, t.index]
            s, c = np.sin(qcol), np.cos(qcol)
            local = [_add(_add(k0, _mul(ks, s)), _mul(-kc, c)) for k0, ks, kc in zip(t.sparse_const, t.sparse_sin, t.sparse_cos)]
        else:
            local = list(t.sparse_const)
            if t.index >= 0:  # prismatic: slide along the axis
                qcol = Q[:, t.index]
                trans = [_add(tr, _mul(a, qcol)) for tr, a in zip(trans, t.sparse_axis)]
        pos = [_add(p, d) for p, d in zip(pos, _rotate_entries(rot, trans))]
        rot = _matmul_entries(rot, local)
        if on_step is not None:
            on_step(k, rot, pos)
    return rot, pos


def _write_pose(out, rot, pos):
    """Write entry lists into out (N, 4, 4) (floats broadcast)."""
    for i in range(3):
        for k in range(3):
            out[:, i, k] = rot[3 * i + k]
        out[:, i, 3] = pos[i]
    out[:, 3, :3] = 0.0
    out[:, 3, 3] = 1.0


def fk_batch(model, Q) -> np.ndarray:
    """Tip poses of N configurations at once.

    Parameters
    ----------
    model : RobotModel
    Q : (N, n) array, rad (a single (n,) vector gives a single (4, 4) pose)

    Returns
    -------
    (N, 4, 4) array, ``base_M_tip`` (m).
    """
    Q = check_configurations(model, Q)
    single = Q.ndim == 1
    Q = np.atleast_2d(Q)
    tables = model.fk_tables
    if Q.shape[0] <= STACKED_BATCH_MAX:
        out = _stacked_chain(tables.folded_stack, Q)[:, -1] @ tables.tail
        return out[0] if single else out
    rot, pos = _walk(tables.folded, Q)
    tail = tables.tail
    tail_rot = [_snap(x) for x in tail[:3, :3].ravel()]
    pos = [_add(p, d) for p, d in zip(pos, _rotate_entries(rot, [_snap(x) for x in tail[:3, 3]]))]
    rot = _matmul_entries(rot, tail_rot)
    out = np.empty((Q.shape[0], 4, 4))
    _write_pose(out, rot, pos)
    return out[0] if single else out


def _single_locals(stack, q):
    """(J, 4, 4) local transforms of the joints in ``stack`` for one configuration q (n,)."""
    values = q[stack.index]
    local = stack.const + np.sin(values)[:, None, None] * stack.sin_part - np.cos(values)[:, None, None] * stack.cos_part
    if stack.any_prismatic:
        local += values[:, None, None] * stack.linear
    return local


def _single_chain(stack, q):
    """Cumulative transforms (J + 1, 4, 4): identity, then after each joint of ``stack``."""
    local = _single_locals(stack, q)
    out = np.empty((local.shape[0] + 1, 4, 4))
    out[0] = np.eye(4)
    acc = out[0]
    for k in range(local.shape[0]):
        acc = out[k + 1] = acc @ local[k]
    return out


def _stacked_chain(stack, Q):
    """Cumulative transforms (N, J + 1, 4, 4) for configurations Q (N, n): identity, then after each joint.

    The batched form of :func:`_single_chain` (one (N, J, 4, 4) build of the local transforms, then J
    stacked 4x4 products), used for batches up to STACKED_BATCH_MAX.
    """
    values = Q[:, stack.index]
    local = (stack.const + np.sin(values)[:, :, None, None] * stack.sin_part
             - np.cos(values)[:, :, None, None] * stack.cos_part)
    if stack.any_prismatic:
        local += values[:, :, None, None] * stack.linear
    out = np.empty((Q.shape[0], local.shape[1] + 1, 4, 4))
    out[:, 0] = np.eye(4)
    for k in range(local.shape[1]):
        np.matmul(out[:, k], local[:, k], out=out[:, k + 1])
    return out


def joint_axes(model, q):
    """World axes (n, 3), points on the axes (n, 3) and tip position (3,) for one configuration."""
    q = model.check_configuration(q)
    tables = model.fk_tables
    stack = tables.folded_stack
    chain = _single_chain(stack, q)
    rot = chain[:-1, :3, :3]
    axes = np.matmul(rot, stack.axis[:, :, None])[:, :, 0]
    origins = np.matmul(rot, stack.trans[:, :, None])[:, :, 0] + chain[:-1, :3, 3]
    tip = chain[-1, :3, :3] @ tables.tail[:3, 3] + chain[-1, :3, 3]
    return axes, origins, tip


def fk(model, q) -> np.ndarray:
    """Tip pose ``base_M_tip`` (4, 4) of one configuration q (n,) rad.

    Same tables as :func:`fk_batch`; for one configuration the local transforms of all joints
    are built in one vectorised step and multiplied as 4x4 matrices.
    """
    q = model.check_configuration(q)
    tables = model.fk_tables
    local = _single_locals(tables.folded_stack, q)
    acc = local[0]
    for k in range(1, local.shape[0]):
        acc = acc @ local[k]
    return acc @ tables.tail


def link_poses_batch(model, Q) -> np.ndarray:
    """Poses of every chain link (``model.link_names``) for N configurations.

    Returns
    -------
    (N, L, 4, 4) array, ``base_M_link``; index 0 is the base link (identity).
    """
    Q = np.atleast_2d(check_configurations(model, Q))
    tables = model.fk_tables
    if Q.shape[0] <= STACKED_BATCH_MAX:
        return _stacked_chain(tables.links_stack, Q)
    out = np.empty((Q.shape[0], len(model.link_names), 4, 4))
    out[:, 0] = np.eye(4)

    def record(k, rot, pos):
        _write_pose(out[:, k + 1], rot, pos)

    _walk(tables.links, Q, on_step=record)
    return out


def link_poses(model, q) -> np.ndarray:
    """Poses (L, 4, 4) of ``model.link_names`` in the base frame for one configuration q (n,)."""
    q = model.check_configuration(q)
    return _single_chain(model.fk_tables.links_stack, q)


def joint_axes_batch(model, Q):
    """World axes and origins of the movable joints, and the tip position, for N configurations.

    Returns
    -------
    axes : (N, n, 3) unit vectors in the base frame.
    origins : (N, n, 3) points on the axes (the joint frames' origins), m.
    tip : (N, 3) tip position, m.
    """
    Q = np.atleast_2d(check_configurations(model, Q))
    tables = model.fk_tables
    if Q.shape[0] <= STACKED_BATCH_MAX:
        stack = tables.folded_stack
        chain = _stacked_chain(stack, Q)
        rot = chain[:, :-1, :3, :3]
        axes = (rot @ stack.axis[:, :, None])[..., 0]
        origins = (rot @ stack.trans[:, :, None])[..., 0] + chain[:, :-1, :3, 3]
        tip = (chain[:, -1, :3, :3] @ tables.tail[:3, 3]) + chain[:, -1, :3, 3]
        return axes, origins, tip
    n_conf = Q.shape[0]
    axes = np.empty((n_conf, model.n_joints, 3))
    origins = np.empty((n_conf, model.n_joints, 3))

    def record(t, rot, pos):
        # joint frame = parent frame composed with the placement; the axis does not move with q
        axis = _rotate_entries(rot, t.sparse_axis)
        origin = [_add(p, d) for p, d in zip(pos, _rotate_entries(rot, t.sparse_trans))]
        for i in range(3):
            axes[:, t.index, i] = axis[i]
            origins[:, t.index, i] = origin[i]

    rot, pos = _walk(tables.folded, Q, on_joint=record)
    tip_offset = _rotate_entries(rot, [_snap(x) for x in tables.tail[:3, 3]])
    tip = np.empty((n_conf, 3))
    for i in range(3):
        tip[:, i] = _add(pos[i], tip_offset[i])
    return axes, origins, tip
