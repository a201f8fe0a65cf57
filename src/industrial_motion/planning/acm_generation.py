"""Generation of the allowed-collision matrix by sampling, as the MoveIt Setup Assistant does
(``scripts/generate_collision_matrix`` writes config/collision_matrix*.yaml with it)."""
from dataclasses import dataclass

import numpy as np

from industrial_motion.errors import InvalidInput
from industrial_motion.model.kinematics import link_poses_batch
from industrial_motion.planning.acm import AllowedCollisionMatrix, adjacent_link_pairs
from industrial_motion.planning.collision import CollisionScene

ALWAYS_IN_COLLISION_FRACTION = 0.95  # MoveIt Setup Assistant: colliding in >= 95 % of the samples = "Always"
DEFAULT_ACM_SAMPLES = 10_000  # random configurations sampled by generate_allowed_collision_matrix


@dataclass(frozen=True)
class AcmGeneration:
    """What :func:`generate_allowed_collision_matrix` found: the ACM and the collision count of every pair."""

    acm: AllowedCollisionMatrix
    samples: int
    seed: int
    collision_counts: dict  # frozenset(link pair) -> number of colliding samples


def generate_allowed_collision_matrix(model, samples=DEFAULT_ACM_SAMPLES, seed=0,
                                      always_fraction=ALWAYS_IN_COLLISION_FRACTION, default_q=None):
    """Allowed-collision matrix found by sampling, as the MoveIt Setup Assistant computes it.

    1. "Adjacent": links joined by a joint (:func:`adjacent_link_pairs`).
    2. "Default": pairs colliding at the default configuration (zeros clipped to the limits, or ``default_q``).
    3. "Always": pairs colliding in at least ``always_fraction`` of ``samples`` uniform random configurations
       within the joint limits.
    4. "Never": pairs colliding in none of them.
    Pairs that collide sometimes stay checked.

    Parameters
    ----------
    samples : int
        Random configurations, >= 10,000 recommended (MoveIt's default density is 10,000).
    seed : int
        Seed of the numpy generator (the result is reproducible).
    """
    if samples < 1:
        raise InvalidInput(f"samples must be >= 1, got {samples}")
    scene = CollisionScene(model, acm=AllowedCollisionMatrix())
    names = [s.name for s in scene.robot_shapes]
    links = sorted(set(names), key=list(model.link_names).index)
    acm = AllowedCollisionMatrix()
    for a, b in adjacent_link_pairs(model, scene.robot_shapes):
        acm.disable(a, b, "Adjacent")

    def colliding_link_pairs(q):
        return {frozenset((c.body1, c.body2)) for c in scene.contacts(q)}

    q0 = np.clip(np.zeros(len(model.joint_names)), model.lower, model.upper) if default_q is None else default_q
    for pair in colliding_link_pairs(q0):
        if not acm.allowed(*pair):
            acm.disable(*sorted(pair), "Default")
    rng = np.random.default_rng(seed)
    Q = rng.uniform(model.lower, model.upper, size=(samples, len(model.joint_names)))
    counts = {frozenset((a, b)): 0 for i, a in enumerate(links) for b in links[i + 1:]}
    for q_chunk in np.array_split(Q, max(1, samples // 500)):
        link_poses = link_poses_batch(model, q_chunk)
        m_self, _ = scene._candidates(link_poses)
        for k in np.flatnonzero(m_self.any(axis=1)):
            poses = link_poses[k, scene._shape_link] @ scene._shape_offset
            found = {frozenset((c.body1, c.body2)) for c in scene._contacts(poses, m_self[k],
                                                                             np.zeros(0, bool), False)}
            for pair in found:
                counts[pair] += 1
    for pair, count in counts.items():
        if acm.allowed(*pair):
            continue
        if count >= always_fraction * samples:
            acm.disable(*sorted(pair), "Always")
        elif count == 0:
            acm.disable(*sorted(pair), "Never")
    return AcmGeneration(acm, samples, seed, counts)
