"""Allowed-collision matrix (SRDF ``<disable_collisions>`` semantics, MoveIt Setup Assistant reasons).

The matrix is data: pairs of bodies (robot links or obstacle names) whose collision is not checked,
each with its reason, read from and written to ``config/collision_matrix*.yaml``. It is generated
by :mod:`industrial_motion.planning.acm_generation` and applied by
:class:`industrial_motion.planning.collision.CollisionScene`.
"""
import os
from dataclasses import dataclass

import yaml

from industrial_motion.errors import InvalidInput
from industrial_motion.model.robot import PACKAGE_ROOT

ACM_REASONS = ("Adjacent", "Default", "Always", "Never", "User")


def config_dir():
    """This package's config/ directory (robot, scene and collision-matrix files)."""
    return os.path.join(PACKAGE_ROOT, "config")


def default_acm_path(robot_name):
    """config/collision_matrix.yaml for the IRB 120 (default robot), config/collision_matrix_<name>.yaml else."""
    default = robot_name in ("irb120", "abb_irb120")  # robot_paths() key or RobotModel.name of the IRB 120
    name = "collision_matrix.yaml" if default else f"collision_matrix_{robot_name}.yaml"
    return os.path.join(config_dir(), name)



@dataclass(frozen=True)
class DisabledPair:
    """One SRDF ``<disable_collisions link1= link2= reason=/>`` entry."""

    link1: str
    link2: str
    reason: str


class AllowedCollisionMatrix:
    """Pairs of bodies whose collisions are not checked (SRDF ``disable_collisions`` semantics).

    Names are robot links or obstacle names; a pair is unordered.
    """

    def __init__(self, disabled=()):
        self._reasons = {}
        for pair in disabled:
            self.disable(pair.link1, pair.link2, pair.reason)

    def disable(self, a, b, reason="User"):
        """Stop checking the pair (a, b); ``reason`` is one of :data:`ACM_REASONS`."""
        if reason not in ACM_REASONS:
            raise InvalidInput(f"ACM reason '{reason}' for ({a}, {b}) is not one of {ACM_REASONS}")
        self._reasons[frozenset((a, b))] = reason

    def enable(self, a, b):
        """Check the pair (a, b) again (no effect if it was checked)."""
        self._reasons.pop(frozenset((a, b)), None)

    def allowed(self, a, b):
        """True when the collision of ``a`` and ``b`` is not checked."""
        return frozenset((a, b)) in self._reasons

    def reason(self, a, b):
        """Why the pair (a, b) is not checked (one of :data:`ACM_REASONS`), or None if it is checked."""
        return self._reasons.get(frozenset((a, b)))

    @property
    def pairs(self):
        """Sorted list of DisabledPair."""
        out = [DisabledPair(*sorted(k), r) for k, r in self._reasons.items()]
        return sorted(out, key=lambda p: (p.link1, p.link2))

    @classmethod
    def load(cls, path):
        """Read a collision_matrix yaml (``disable_collisions: [{link1, link2, reason}, ...]``)."""
        with open(path) as stream:
            doc = yaml.safe_load(stream) or {}
        try:
            return cls(DisabledPair(str(e["link1"]), str(e["link2"]), str(e.get("reason", "User")))
                       for e in doc.get("disable_collisions", []))
        except KeyError as missing:
            raise InvalidInput(f"{path}: a disable_collisions entry lacks {missing}") from None

    def to_yaml(self, header=None):
        """YAML text with a ``disable_collisions`` list, as SRDF lists ``<disable_collisions/>``."""
        doc = dict(header or {})
        doc["disable_collisions"] = [{"link1": p.link1, "link2": p.link2, "reason": p.reason} for p in self.pairs]
        return yaml.safe_dump(doc, sort_keys=False, default_flow_style=None, width=120)


def adjacent_link_pairs(model, shapes):
    """Pairs of chain links with geometry joined by one joint, links without geometry skipped over.

    This is MoveIt Setup Assistant's "Adjacent": a link and the nearest ancestor that has geometry.
    ``shapes``: the robot's collision shapes (``CollisionScene.robot_shapes``), each with its link ``name``.
    """
    with_geometry = {s.name for s in shapes}
    pairs = []
    chain = list(model.link_names)
    for k, link in enumerate(chain):
        if link not in with_geometry:
            continue
        for parent in reversed(chain[:k]):
            if parent in with_geometry:
                pairs.append((parent, link))
                break
    return pairs
