#!/usr/bin/env python3
"""Stops and speed-override changes of the trajectory server's executor on the IRB 120: peak jerk and
acceleration ÷ limit and the TCP's distance from the path, over random cases (prints a table; no asserts).

Each case: a goal of 11 points on a rest-to-rest quintic from a random start to a random goal within
the joint position limits (duration chosen so that its peaks are 30-98 % of the joint v / a / j limits
of config/robot.yaml), run by ``TrajectoryExecutor`` at 1 kHz with the whole goal in one chunk, then at
a random cycle one of: a cancel, an empty trajectory (control_msgs' stop), a tolerance abort, or a
``~speed_scaling`` change to a random value in [0.1, 1.0] (alone, or followed by one of the stops
during its S-curve). Oracles, independent of the executor's own formulas: joint accelerations and
jerks are backward differences of the streamed velocities / accelerations at 1 ms; the path is the
joint-space segment start → goal (a quintic moves every joint in proportion), and the TCP distance is
|FK(q) - FK(path point nearest q)| (KDL-free: the project's FK, tested against KDL elsewhere).

Run: ``source deps/env.sh && python3 test/bench/stop_override_bench.py [cases]``   (default 1000)
"""
import collections
import os
import sys
import time

import numpy as np

from industrial_motion.errors import FollowJointTrajectoryErrorCode as Code
from industrial_motion.execution.config import ControllerConfig
from industrial_motion.execution.executor import TrajectoryExecutor
from industrial_motion.execution.goal import GoalPoint, TrajectoryGoal
from industrial_motion.model.kinematics import fk_batch
from industrial_motion.model.robot import load_robot, robot_paths

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "unit"))
from fixtures import played_stream  # noqa: E402

PERIOD = 1e-3  # s, bus period
CASES = 1000
#: The whole goal in one chunk: the played stream is the rows setpoint_rows returned.
CONFIG = ControllerConfig(period=PERIOD, lookahead=6.0, chunk_duration=0.1)
KINDS = ("cancel", "empty", "abort", "override", "override + cancel", "override + empty", "override + abort")


def quintic_goal(names, q0, delta, duration, k=11):
    """Rest-to-rest quintic q0 + delta·(10σ³ - 15σ⁴ + 6σ⁵), σ = t / duration, as ``k`` goal points."""
    pts = []
    for t in np.linspace(0.0, duration, k):
        s = t / duration
        pts.append(GoalPoint(float(t), tuple(q0 + delta * (10 * s**3 - 15 * s**4 + 6 * s**5)),
                             tuple(delta * (30 * s**2 - 60 * s**3 + 30 * s**4) / duration),
                             tuple(delta * (60 * s - 180 * s**2 + 120 * s**3) / duration**2)))
    return TrajectoryGoal(tuple(names), tuple(pts))


def random_motion(rng, limits):
    """(q0, delta, duration): quintic peaks 15/8 Δ/T, 10/√3 Δ/T², 60 Δ/T³ at 30-98 % of the limits."""
    lo, hi = limits.lower + 0.05, limits.upper - 0.05
    q0 = rng.uniform(lo, hi)
    duration = rng.uniform(0.5, 2.0)
    room = np.minimum.reduce([limits.max_velocity * duration / 1.875, limits.max_acceleration * duration**2 / 5.7735,
                              limits.max_jerk * duration**3 / 60.0])
    delta = room * rng.uniform(0.3, 0.98, q0.shape[0]) * np.where(rng.random(q0.shape[0]) < 0.5, -1.0, 1.0)
    delta = np.clip(q0 + delta, lo, hi) - q0
    return q0, delta, duration


def tcp_off_path_mm(model, positions, q0, delta):
    """Largest TCP distance (mm) of ``positions`` from the TCP path of the segment q0 → q0 + delta."""
    lam = np.clip((positions - q0) @ delta / (delta @ delta), 0.0, 1.0)
    tcp = fk_batch(model, positions)[:, :3, 3]
    on_path = fk_batch(model, q0 + np.outer(lam, delta))[:, :3, 3]
    return 1e3 * float(np.max(np.linalg.norm(tcp - on_path, axis=1)))


def run_case(model, seed):
    """One random case: (kind, peak |jerk| / limit, peak |a| / limit, TCP mm off the path, at rest)."""
    rng = np.random.default_rng(seed)
    q0, delta, duration = random_motion(rng, model.limits)
    names = model.joint_names
    ex = TrajectoryExecutor(names, model.limits, CONFIG, 0, q0)
    chunks = [ex.setpoint_rows(0)]
    gid = ex.submit(quintic_goal(names, q0, delta, duration), 0)
    chunks.append(ex.setpoint_rows(0))
    kind = KINDS[seed % len(KINDS)]
    cycle = int(rng.integers(5, int(duration / PERIOD)))
    if kind.startswith("override"):
        ex.set_speed_scaling(float(rng.uniform(0.1, 1.0)), cycle)
        chunks.append(ex.setpoint_rows(cycle))
        cycle += int(rng.integers(1, 400))  # a stop during (or after) the S-curve of the override
    stop = kind.split(" + ")[-1]
    if stop == "cancel":
        ex.cancel(gid, cycle)
    elif stop == "empty":
        ex.submit(TrajectoryGoal(tuple(names), ()), cycle)
    elif stop == "abort":
        ex.abort(cycle, Code.PATH_TOLERANCE_VIOLATED, "bench")
    chunks.append(ex.setpoint_rows(cycle))
    # the rest of the motion: an override alone plays to its end (at 0.1 scaling, 10x its duration)
    for c in range(cycle + 1, cycle + int((10.0 * duration + 1.0) / PERIOD), 50):
        chunks.append(ex.setpoint_rows(c))
    p, v, a = played_stream([rows for rows in chunks if rows is not None])
    acc = np.max(np.abs(np.diff(v, axis=0)) / PERIOD / model.limits.max_acceleration)
    jerk = np.max(np.abs(np.diff(a, axis=0)) / PERIOD / model.limits.max_jerk)
    return kind, float(jerk), float(acc), tcp_off_path_mm(model, p, q0, delta), bool(np.all(np.abs(v[-1]) <= 1e-9))


def main():
    cases = int(sys.argv[1]) if len(sys.argv) > 1 else CASES
    model = load_robot(*robot_paths())
    rows = collections.defaultdict(list)
    t0 = time.process_time()
    for seed in range(cases):
        kind, jerk, acc, off, rest = run_case(model, seed)
        rows[kind].append((jerk, acc, off, rest))
    cpu = time.process_time() - t0
    print(f"{cases} random stops / speed-override changes on the IRB 120 (executor at 1 kHz, jerk limits "
          f"{np.round(model.limits.max_jerk, 1).tolist()} rad/s^3); {cpu:.1f} s CPU")
    print(f"| {'case':<18} | {'n':>5} | {'peak jerk / limit':>17} | {'peak acc / limit':>16} | "
          f"{'TCP off path mm':>15} | {'ends at rest':>12} |")
    print(f"|{'-' * 20}|{'-' * 7}|{'-' * 19}|{'-' * 18}|{'-' * 17}|{'-' * 14}|")
    everything = []
    for kind in KINDS:
        r = np.array(rows[kind], dtype=float).reshape(-1, 4)
        everything.append(r)
        print(f"| {kind:<18} | {r.shape[0]:>5} | {r[:, 0].max(initial=0):>17.6f} | {r[:, 1].max(initial=0):>16.6f} | "
              f"{r[:, 2].max(initial=0):>15.2e} | {int(r[:, 3].sum()):>5} / {r.shape[0]:<4} |")
    r = np.concatenate(everything)
    print(f"| {'all':<18} | {r.shape[0]:>5} | {r[:, 0].max():>17.6f} | {r[:, 1].max():>16.6f} | "
          f"{r[:, 2].max():>15.2e} | {int(r[:, 3].sum()):>5} / {r.shape[0]:<4} |")
    print("goal: peak jerk / limit <= 1 and peak acc / limit <= 1 (1e-6 relative), TCP <= 0.01 mm off the path")


if __name__ == "__main__":
    main()
