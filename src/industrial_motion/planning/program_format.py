"""The shape of a robot program file (the format is in :mod:`industrial_motion.planning.program`), checked
with the standard library alone.

The ``move`` tool checks a program with this before it imports numpy, builds the robot model or connects to
ROS, so a malformed file is one line and exit status 2 within a few milliseconds. The values that need the
robot (joint counts, poses, the start configuration) are checked by ``program.program_items``, which calls
:func:`check_program_shape` first.
"""
import math

from industrial_motion.errors import InvalidInput

#: Motion types of a program item (``type``, any case).
MOTION_TYPES = ("PTP", "LIN", "CIRC")
#: Keys of a program item; exactly one goal key and, for a CIRC, exactly one aux key.
GOAL_KEYS = ("joints", "position", "offset")
AUX_KEYS = ("interim", "centre", "interim_offset", "centre_offset")
NUMBER_KEYS = ("speed", "velocity_scaling", "acceleration_scaling", "blend_radius")
ITEM_KEYS = frozenset(("type", "rpy", "rotate_rpy") + GOAL_KEYS + AUX_KEYS + NUMBER_KEYS)


class ProgramError(InvalidInput):
    """A program file or one of its items is malformed (the message names ``items[k].field`` and the value)."""


def _is_number(value):
    return not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)


def check_number(item, key, k, default=0.0):
    """``item[key]`` (default ``default``) as a float; ProgramError naming ``items[k].key`` unless finite."""
    value = item.get(key, default)
    if not _is_number(value):
        raise ProgramError(f"items[{k}].{key} = {value!r} must be a finite number{text_number_hint(value, 'it')}")
    return float(value)


def text_number_hint(value, name):
    """`` (YAML read <name> as text: write 0.0001, ...)`` for a string that is a finite number (PyYAML, YAML 1.1,
    reads ``1e-4`` without a decimal point as text), else ``""``."""
    try:
        number = float(value) if isinstance(value, str) else math.nan
    except ValueError:
        return ""
    return f" (YAML read {name} as text: write {number!r}, with a decimal point, for the number)" \
        if math.isfinite(number) else ""


def check_program_shape(program):
    """Raise ProgramError unless ``program`` (parsed YAML) is a mapping with a non-empty list ``items`` whose
    entries are mappings of known keys, a known ``type``, exactly one goal key, for a CIRC exactly one aux
    key, and finite numbers where numbers go. Returns the motion types, upper case, in item order."""
    if not isinstance(program, dict) or not isinstance(program.get("items"), list) or not program["items"]:
        got = (type(program).__name__ if not isinstance(program, dict) else
               "no 'items'" if "items" not in program else f"items = {program['items']!r}")
        raise ProgramError(f"a program is a mapping with a non-empty list 'items' (and an optional 'start'), got {got}")
    unknown = sorted(set(program) - {"start", "items"})
    if unknown:
        raise ProgramError(f"the program has unknown keys {unknown} (known: ['items', 'start'])")
    kinds = []
    for k, item in enumerate(program["items"]):
        if not isinstance(item, dict):
            raise ProgramError(f"items[{k}] = {item!r} must be a mapping")
        unknown = sorted(set(item) - ITEM_KEYS)
        if unknown:
            raise ProgramError(f"items[{k}] has unknown keys {unknown} (known: {sorted(ITEM_KEYS)})")
        kind = str(item.get("type", "")).upper()
        if kind not in MOTION_TYPES:
            raise ProgramError(f"items[{k}].type = {item.get('type')!r} must be PTP, LIN or CIRC")
        goals = [key for key in GOAL_KEYS if key in item]
        if len(goals) != 1:
            raise ProgramError(f"items[{k}] needs exactly one of joints, position or offset, got {goals or 'none'}")
        aux = [key for key in AUX_KEYS if key in item]
        if kind == "CIRC" and len(aux) != 1:
            raise ProgramError(f"items[{k}] (CIRC) needs exactly one of interim, centre, interim_offset or "
                               f"centre_offset, got {aux or 'none'}")
        if kind != "CIRC" and aux:
            raise ProgramError(f"items[{k}] ({kind}) has {aux[0]}, which only a CIRC takes")
        for key in NUMBER_KEYS:
            check_number(item, key, k)
        if check_number(item, "blend_radius", k) < 0:
            raise ProgramError(f"items[{k}].blend_radius = {item['blend_radius']!r} must be >= 0 m")
        if check_number(item, "speed", k) < 0:
            raise ProgramError(f"items[{k}].speed = {item['speed']!r} must be >= 0 m/s (0: the planner's default)")
        for key in ("velocity_scaling", "acceleration_scaling"):
            if not 0.0 <= check_number(item, key, k) <= 1.0:
                raise ProgramError(f"items[{k}].{key} = {item[key]!r} must lie in (0, 1] (0: the planner's default)")
        kinds.append(kind)
    return kinds


__all__ = ["ProgramError", "check_program_shape", "check_number", "text_number_hint", "MOTION_TYPES", "GOAL_KEYS", "AUX_KEYS", "ITEM_KEYS"]
