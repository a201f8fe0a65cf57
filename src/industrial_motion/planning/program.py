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

from industrial_motion.errors import InvalidInput
from industrial_motion.model.kinematics import fk
from industrial_motion.model.rotations import rpy_matrix
from industrial_motion.planning.generators import AuxMode, MotionRequest, MotionType
from industrial_motion.planning.sequence import SequenceItem

ITEM_KEYS = {"type", "joints", "position", "rpy", "offset", "rotate_rpy", "interim", "centre", "interim_offset",
             "centre_offset", "speed", "velocity_scaling", "acceleration_scaling", "blend_radius"}


class ProgramError(InvalidInput):
    """A program file or one of its items is malformed."""


def _vector(item, key, k, size):
    value = item[key]
    try:
        v = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ProgramError(f"items[{k}].{key} = {value!r} must be {size} numbers") from None
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ProgramError(f"items[{k}].{key} = {value!r} must be {size} finite numbers")
    return v


def _number(item, key, k, default=0.0):
    value = item.get(key, default)
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ProgramError(f"items[{k}].{key} = {value!r} must be a finite number")
    return float(value)


def _goal(item, k, previous, n_joints):
    """(goal joints or None, goal pose or None) of item k; ``previous`` is the previous goal pose."""
    given = [key for key in ("joints", "position", "offset") if key in item]
    if len(given) != 1:
        raise ProgramError(f"items[{k}] needs exactly one of joints, position or offset, got {given or 'none'}")
    if given[0] == "joints":
        return _vector(item, "joints", k, n_joints), None
    pose = previous.copy()
    if given[0] == "position":
        pose[:3, 3] = _vector(item, "position", k, 3)
        if "rpy" in item:
            pose[:3, :3] = rpy_matrix(*_vector(item, "rpy", k, 3))
    else:
        pose[:3, 3] = previous[:3, 3] + _vector(item, "offset", k, 3)
        if "rotate_rpy" in item:
            pose[:3, :3] = previous[:3, :3] @ rpy_matrix(*_vector(item, "rotate_rpy", k, 3))
    return None, pose


def _aux(item, k, start_point):
    given = [key for key in ("interim", "centre", "interim_offset", "centre_offset") if key in item]
    if len(given) != 1:
        raise ProgramError(f"items[{k}] (CIRC) needs exactly one of interim, centre, interim_offset or "
                           f"centre_offset, got {given or 'none'}")
    key = given[0]
    point = _vector(item, key, k, 3) + (start_point if key.endswith("_offset") else 0.0)
    return point, AuxMode.CENTER if key.startswith("centre") else AuxMode.INTERIM


def program_items(program, model, q_start=None):
    """SequenceItems of a parsed program (dict); the start is ``program['start']`` or ``q_start`` (rad)."""
    if not isinstance(program, dict) or not isinstance(program.get("items"), list) or not program["items"]:
        raise ProgramError("a program is a mapping with a non-empty list 'items'")
    q_start = program.get("start", q_start)
    try:
        q_start = None if q_start is None else np.asarray(q_start, dtype=float)
    except (TypeError, ValueError):
        raise ProgramError(f"start = {q_start!r} must be {model.n_joints} numbers, rad") from None
    if q_start is None or q_start.shape != (model.n_joints,) or not np.all(np.isfinite(q_start)):
        raise ProgramError(f"the program needs a start configuration of {model.n_joints} finite joint values, rad "
                           f"(start: [...] or the caller's current state), got {q_start!r}")
    previous = fk(model, q_start)
    items = []
    for k, item in enumerate(program["items"]):
        if not isinstance(item, dict):
            raise ProgramError(f"items[{k}] = {item!r} must be a mapping")
        unknown = sorted(set(item) - ITEM_KEYS)
        if unknown:
            raise ProgramError(f"items[{k}] has unknown keys {unknown} (known: {sorted(ITEM_KEYS)})")
        kind = str(item.get("type", "")).upper()
        if kind not in MotionType.__members__:
            raise ProgramError(f"items[{k}].type = {item.get('type')!r} must be PTP, LIN or CIRC")
        goal_q, goal_pose = _goal(item, k, previous, model.n_joints)
        aux, mode = _aux(item, k, previous[:3, 3]) if kind == "CIRC" else (None, AuxMode.INTERIM)
        request = MotionRequest(MotionType[kind], q_start if k == 0 else None, goal_q, goal_pose,
                                aux, mode, _number(item, "speed", k), _number(item, "velocity_scaling", k),
                                _number(item, "acceleration_scaling", k))
        items.append(SequenceItem(request, _number(item, "blend_radius", k)))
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
