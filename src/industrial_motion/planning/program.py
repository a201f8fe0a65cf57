"""Robot programs in YAML: a list of PTP / LIN / CIRC motions with their parameters and blend radii, loaded
into :class:`~industrial_motion.planning.sequence.SequenceItem` (config/programs/*.yaml).

Format (SI units: m, rad, m/s; poses in the robot's base frame)::

    start: [0.0, 0.0, 0.0, 0.0, 0.5, 0.0]    # optional start configuration, rad (else the caller's)
    items:
      - {type: LIN, offset: [0.0, 0.15, 0.0], speed: 0.25, blend_radius: 0.02}
      - {type: LIN, position: [0.3, 0.15, 0.5], rpy: [3.14159, 0.0, 0.0], blend_radius: 0.02}
      - {type: CIRC, offset: [-0.12, 0.0, 0.0], interim_offset: [-0.06, -0.05, 0.0], blend_radius: 0.0}
      - {type: PTP, joints: [0.0, 0.0, 0.0, 0.0, 0.5, 0.0], velocity_scaling: 0.5}

Goals: ``joints`` (rad), or ``position`` (m) with an optional ``rpy`` (rad, URDF fixed-axis roll-pitch-yaw;
default: the orientation of the previous goal), or ``offset`` (m, from the previous goal's position, orientation
kept, optionally turned by ``rotate_rpy`` in the tool frame). CIRC: ``interim`` / ``centre`` (m) or
``interim_offset`` / ``centre_offset`` (m, from the item's start). Optional: ``speed`` (LIN / CIRC TCP speed,
m/s, 0 = default), ``velocity_scaling``, ``acceleration_scaling``, ``blend_radius`` (m, default 0).
Errors are :class:`ProgramError` naming ``items[k].field`` and the value.
"""
import numpy as np
import yaml

from industrial_motion.model.kinematics import fk
from industrial_motion.model.rotations import rpy_matrix
from industrial_motion.planning.generators import AuxMode, MotionRequest, MotionType
from industrial_motion.planning.program_format import (AUX_KEYS, GOAL_KEYS, ProgramError, check_number,
                                                       check_program_shape, text_number_hint)
from industrial_motion.planning.sequence import SequenceItem


def _vector(item, key, k, size):
    value = item[key]
    text = [v for v in value if isinstance(v, (str, bool))] if isinstance(value, (list, tuple)) else []
    if text:  # numpy would turn '1e-1' into 0.1 and True into 1.0
        raise ProgramError(f"items[{k}].{key} = {value!r} must be {size} finite numbers"
                           f"{text_number_hint(text[0], repr(text[0]))}")
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ProgramError(f"items[{k}].{key} = {value!r} must be {size} numbers") from None
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ProgramError(f"items[{k}].{key} = {value!r} must be {size} finite numbers")
    return v


def _goal(item, k, previous, n_joints):
    """(goal joints or None, goal pose or None) of item k; ``previous`` is the previous goal pose."""
    (given,) = [key for key in GOAL_KEYS if key in item]   # exactly one: check_program_shape
    if given == "joints":
        return _vector(item, "joints", k, n_joints), None
    pose = previous.copy()
    if given == "position":
        pose[:3, 3] = _vector(item, "position", k, 3)
        if "rpy" in item:
            pose[:3, :3] = rpy_matrix(*_vector(item, "rpy", k, 3))
    else:
        pose[:3, 3] = previous[:3, 3] + _vector(item, "offset", k, 3)
        if "rotate_rpy" in item:
            pose[:3, :3] = previous[:3, :3] @ rpy_matrix(*_vector(item, "rotate_rpy", k, 3))
    return None, pose


def _aux(item, k, start_point):
    (key,) = [key for key in AUX_KEYS if key in item]   # exactly one: check_program_shape
    point = _vector(item, key, k, 3) + (start_point if key.endswith("_offset") else 0.0)
    return point, AuxMode.CENTER if key.startswith("centre") else AuxMode.INTERIM


def program_items(program, model, q_start=None):
    """SequenceItems of a parsed program (dict); the start is ``program['start']`` or ``q_start`` (rad)."""
    kinds = check_program_shape(program)
    q_start = program.get("start", q_start)
    try:
        q_start = None if q_start is None else np.asarray(q_start, dtype=float)
    except (TypeError, ValueError):
        raise ProgramError(f"start = {q_start!r} must be {model.n_joints} numbers, rad") from None
    if q_start is None or q_start.shape != (model.n_joints,) or not np.all(np.isfinite(q_start)):
        given = program.get("start", None if q_start is None else q_start.tolist())
        raise ProgramError(f"start = {given!r} must be {model.n_joints} finite joint values, rad (the program's "
                           "start: [...] or the caller's current state)")
    previous = fk(model, q_start)
    items = []
    for k, (item, kind) in enumerate(zip(program["items"], kinds)):
        goal_q, goal_pose = _goal(item, k, previous, model.n_joints)
        aux, mode = _aux(item, k, previous[:3, 3]) if kind == "CIRC" else (None, AuxMode.INTERIM)
        request = MotionRequest(MotionType[kind], q_start if k == 0 else None, goal_q, goal_pose,
                                aux, mode, check_number(item, "speed", k), check_number(item, "velocity_scaling", k),
                                check_number(item, "acceleration_scaling", k))
        items.append(SequenceItem(request, check_number(item, "blend_radius", k)))
        previous = fk(model, goal_q) if goal_q is not None else goal_pose
    return items


def load_program(path, model, q_start=None):
    """SequenceItems of the YAML program file at ``path`` (module docstring)."""
    with open(path) as f:
        try:
            program = yaml.safe_load(f)
        except yaml.YAMLError as err:
            raise ProgramError(f"{path}: not valid YAML ({err})") from None
    try:
        return program_items(program, model, q_start)
    except ProgramError as err:
        raise ProgramError(f"{path}: {err}") from None
