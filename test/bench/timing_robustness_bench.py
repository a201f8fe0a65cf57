#!/usr/bin/env python3
"""Robustness of the time parameterization: random valid joint paths and random stops along them.

Paths (IRB 120 limits from config/robot.yaml, seeded): random walks of 2-200 waypoints inside the
joint position limits, each step 0.01-0.5 rad long in a random direction, with corners up to 180°
(a quarter of the paths turn back on their last step: a full reversal). Each path is timed by
``time_parameterize`` (the acceleration-only solver, or with ``--jerk`` the jerk-limited one), then stopped by
``stop_along_path`` at a uniformly random instant. The table gives the count of failures per
exception kind (0 expected) and the CPU time per path.

Run: ``source deps/env.sh && python3 test/bench/timing_robustness_bench.py [paths] [--jerk]``
"""
import collections
import multiprocessing
import sys
import time

import numpy as np

from industrial_motion.model.robot import load_robot, robot_paths
from industrial_motion.timing.stop import stop_along_path
from industrial_motion.timing.parameterize import time_parameterize

PATHS = 10000
WORKERS = 2


def random_walk(rng, limits):
    """A random walk of 2-200 waypoints within the position limits (corners up to 180°)."""
    k = int(rng.integers(2, 201))
    lo, hi = limits.lower, limits.upper
    q = [rng.uniform(lo + 0.1 * (hi - lo), hi - 0.1 * (hi - lo))]
    direction = rng.normal(size=lo.shape[0])
    for _ in range(k - 1):
        turn = rng.uniform(0.0, np.pi)  # corner angle up to 180°
        other = rng.normal(size=lo.shape[0])
        other -= (other @ direction) / (direction @ direction) * direction
        d = np.cos(turn) * direction / np.linalg.norm(direction) + np.sin(turn) * other / np.linalg.norm(other)
        step = rng.uniform(0.01, 0.5) * d
        nxt = np.clip(q[-1] + step, lo, hi)
        if np.linalg.norm(nxt - q[-1]) < 1e-3:
            nxt = np.clip(q[-1] - step, lo, hi)
        q.append(nxt)
        direction = q[-1] - q[-2]
    return np.array(q)


def run_one(job):
    """Time and stop random path ``seed``: (failure kind or None, message, CPU s) per call."""
    seed, jerk_limited = job
    rng = np.random.default_rng(seed)
    q = random_walk(rng, MODEL.limits)
    out = {}
    t0 = time.process_time()
    try:
        tp = time_parameterize(q, MODEL, jerk_limited=jerk_limited)
        out["time_parameterize"] = (None, "", time.process_time() - t0)
    except Exception as exc:  # noqa: BLE001 - the bench counts every failure by kind
        out["time_parameterize"] = (type(exc).__name__, str(exc)[:200], time.process_time() - t0)
        return seed, out
    t1 = time.process_time()
    try:
        stop_along_path(tp, float(rng.uniform(0.0, tp.duration)))
        out["stop_along_path"] = (None, "", time.process_time() - t1)
    except Exception as exc:  # noqa: BLE001
        out["stop_along_path"] = (type(exc).__name__, str(exc)[:200], time.process_time() - t1)
    return seed, out


MODEL = load_robot(*robot_paths())


def main():
    paths = int(sys.argv[1]) if len(sys.argv) > 1 else PATHS
    jerk_limited = "--jerk" in sys.argv
    failures = {"time_parameterize": collections.Counter(), "stop_along_path": collections.Counter()}
    calls = collections.Counter()
    cpu = collections.defaultdict(float)
    examples = {}
    wall = time.perf_counter()
    with multiprocessing.Pool(WORKERS) as pool:
        for seed, out in pool.imap_unordered(run_one, [(seed, jerk_limited) for seed in range(paths)],
                                              chunksize=16):
            for name, (kind, msg, dt) in out.items():
                calls[name] += 1
                cpu[name] += dt
                if kind is not None:
                    failures[name][kind] += 1
                    examples.setdefault((name, kind), (seed, msg))
    wall = time.perf_counter() - wall
    solver = "jerk-limited" if jerk_limited else "acceleration-only"
    print(f"{solver} solver, {paths} random joint paths (2-200 waypoints, corners up to 180 deg), IRB 120 limits; "
          f"{WORKERS} processes, {wall:.0f} s wall")
    print(f"| {'call':<20} | {'calls':>6} | {'failures':>8} | {'by kind':<40} | {'CPU ms / call':>13} |")
    print(f"|{'-' * 22}|{'-' * 8}|{'-' * 10}|{'-' * 42}|{'-' * 15}|")
    for name, counter in failures.items():
        kinds = ", ".join(f"{k}: {v}" for k, v in counter.items()) or "-"
        print(f"| {name:<20} | {calls[name]:>6} | {sum(counter.values()):>8} | {kinds:<40} | "
              f"{1e3 * cpu[name] / max(calls[name], 1):>13.2f} |")
    for (name, kind), (seed, msg) in sorted(examples.items()):
        print(f"  first {name} {kind}: seed {seed}: {msg}")


if __name__ == "__main__":
    main()
