"""Motions shared by the unit tests and the benchmarks: each defined once.

Unit tests import it as ``fixtures`` (pytest puts test/unit on sys.path); the benchmarks in
test/bench add test/unit to sys.path first.  Poses are (4, 4) ``base_M_tip``, metres.
"""

import numpy as np

from industrial_motion.model.kinematics import fk, solve_ik
from industrial_motion.planning.cartesian import arc_waypoints, line_waypoints
from industrial_motion.planning.joint_path import joint_path

#: Waypoint spacing of the shared motions, m.
MAX_STEP = 0.005
#: Configuration whose tool orientation the LIN keeps, rad.
LIN_ORIENTATION_SEED = np.array([0.3, 0.2, 0.3, 0.1, 0.8, 0.2])
#: Configuration whose tool orientation the CIRC starts from, rad.
CIRC_ORIENTATION_SEED = np.array([0.0, 0.2, 0.3, 0.0, 0.9, 0.0])
#: Centre of the CIRC, m.
CIRC_CENTRE = np.array([0.40, 0.0, 0.35])


def irb120_lin(model, max_step=MAX_STEP):
    """A 500 mm LIN of the IRB 120 along -y at x = 0.35 m, z = 0.40 m: (JointPath, start, goal)."""
    start = fk(model, LIN_ORIENTATION_SEED)
    start[:3, 3] = [0.35, 0.25, 0.40]
    q0 = solve_ik(model, start, LIN_ORIENTATION_SEED)
    goal = start.copy()
    goal[:3, 3] += [0.0, -0.5, 0.0]
    return joint_path(model, line_waypoints(start, goal, max_step=max_step), q0), start, goal


def irb120_circ(model, max_step=MAX_STEP):
    """A 180° CIRC of radius 0.15 m about (0.40, 0, 0.35) m, axis -z, of the IRB 120: (JointPath, start)."""
    start = fk(model, CIRC_ORIENTATION_SEED)
    start[:3, 3] = [0.40, 0.15, 0.35]
    q0 = solve_ik(model, start, CIRC_ORIENTATION_SEED)
    arc = arc_waypoints(start, centre=CIRC_CENTRE, axis=np.array([0, 0, -1.0]), angle=np.pi, max_step=max_step)
    return joint_path(model, arc, q0), start


def played_stream(chunks):
    """Positions, velocities, accelerations (arrays by increasing cycle) that the hardware plays from
    executor chunks (SetpointRows) under the bridge rule, a chunk replaces every row from its first
    cycle on: an independent dict, not the hardware's SetpointBuffer (the oracle of the stop tests and
    test/bench/stop_override_bench.py)."""
    stream = {}
    for rows in chunks:
        for c in [c for c in stream if c >= rows.first_cycle]:
            del stream[c]
        for i in range(rows.positions.shape[0]):
            stream[rows.first_cycle + i] = rows.positions[i], rows.velocities[i], rows.accelerations[i]
    cycles = sorted(stream)
    return tuple(np.array([stream[c][i] for c in cycles]) for i in range(3))
