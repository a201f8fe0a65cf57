#!/usr/bin/env python3
"""IK benchmark: solve rate and time per pose for each robot and solver.

Protocol (after TRAC-IK's benchmark): N random reachable poses per robot (FK of joint
configurations drawn uniformly within the limits, fixed generator seed), seed at mid-limits,
a pose counts as solved if FK(q) is within 1e-5 m and 1e-5 rad of it and q is within the
limits; iterative solvers get a 5 ms budget per pose (random restarts inside it).

Rows: KDL ChainIkSolverPos_NR_JL, KDL ChainIkSolverPos_LMA (both with restarts), the analytic
solver as a single call (``nearest``: the entry point ``solve_ik`` uses, and ``solve``: every
branch), and batched (``solve_batch`` over all N poses at once, time divided by N; median over
repeats).  Times per pose are wall clock (what a caller waits) and CPU time of this process
(what the solver costs when the machine is shared).  Reference (TRAC-IK README, ABB IRB 120): KDL 39.41 % at 3.08 ms, TRAC-IK 99.96 % at
0.24 ms.

Usage: python3 test/bench/ik_bench.py [--poses 10000] [--robots irb120 ur5]
"""

import argparse
import os
import statistics
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "..", "src"))

from industrial_motion.model.kinematics import fk_batch  # noqa: E402
from industrial_motion.model.kinematics.ik_kdl import KdlIk  # noqa: E402
from industrial_motion.model.kinematics.pose import pose_errors  # noqa: E402
from industrial_motion.model.robot import load_robot, robot_paths  # noqa: E402

TOLERANCE = 1e-5  # m and rad
BUDGET = 0.005  # s, iterative solvers
BATCH_REPEATS = 5
RANDOM_SEED = 42


def _solved(model, q, poses):
    ok = ~np.isnan(q).any(axis=1)
    ok &= model.within_limits(np.nan_to_num(q))
    dp, dr = pose_errors(fk_batch(model, np.nan_to_num(q)), poses)
    return ok & (dp <= TOLERANCE) & (dr <= TOLERANCE)


def _row(robot, solver, solved, times, cpu_times):
    times_us = np.asarray(times) * 1e6
    cpu_us = np.asarray(cpu_times) * 1e6
    return (robot, solver, f"{100.0 * np.mean(solved):.2f} %", f"{np.mean(times_us):.1f}", f"{np.median(times_us):.1f}",
            f"{np.mean(cpu_us):.1f}", f"{np.median(cpu_us):.1f}")


def _timed(call):
    """(result, wall s, CPU s) of one call."""
    w0, c0 = time.perf_counter(), time.process_time()
    result = call()
    return result, time.perf_counter() - w0, time.process_time() - c0


def bench_robot(name, n_poses):
    model = load_robot(*robot_paths(name))
    rng = np.random.default_rng(RANDOM_SEED)
    q_true = rng.uniform(model.lower, model.upper, (n_poses, model.n_joints))
    poses = fk_batch(model, q_true)
    seed = model.mid_limits()
    rows = []
    for solver, label in (("nr_jl", "KDL NR_JL (restarts, 5 ms)"), ("lma", "KDL LMA (restarts, 5 ms)")):
        ik = KdlIk(model, solver, TOLERANCE, TOLERANCE)
        q = np.full(q_true.shape, np.nan)
        times, cpu = [], []
        for k in range(n_poses):
            result, wall, used = _timed(lambda: ik.solve(poses[k], seed, BUDGET))
            times.append(wall)
            cpu.append(used)
            if result.q is not None:
                q[k] = result.q
        rows.append(_row(name, label, _solved(model, q, poses), times, cpu))
    if not model.derived.analytic_ik is not None:
        for label in ("analytic single call", "analytic batched"):
            rows.append((name, label, "n/a", "n/a (no spherical wrist)", "", "", ""))
        return rows
    ik = model.derived.analytic_ik
    q = np.full(q_true.shape, np.nan)
    times, cpu = [], []
    for k in range(n_poses):
        q[k], wall, used = _timed(lambda: ik.nearest(poses[k], seed))
        times.append(wall)
        cpu.append(used)
    rows.append(_row(name, "analytic single call (nearest)", _solved(model, q, poses), times, cpu))
    times, cpu = [], []
    first_valid = np.full(q_true.shape, np.nan)  # a pose is solved if a valid slot round-trips
    for k in range(n_poses):
        s, wall, used = _timed(lambda: ik.solve(poses[k]))
        times.append(wall)
        cpu.append(used)
        if s.valid.any():
            first_valid[k] = s.q[np.flatnonzero(s.valid)[0]]
    rows.append(_row(name, f"analytic single call (all {ik.n_solutions} slots)", _solved(model, first_valid, poses), times, cpu))
    per_pose, per_pose_cpu = [], []
    for _ in range(BATCH_REPEATS):
        (qb, valid), wall, used = _timed(lambda: ik.solve_batch(poses))
        per_pose.append(wall / n_poses)
        per_pose_cpu.append(used / n_poses)
    # a pose is solved if its nearest valid branch round-trips
    d = np.where(valid, np.sum((qb - seed) ** 2, axis=2), np.inf)
    best = qb[np.arange(n_poses), np.argmin(d, axis=1)]
    best[~valid.any(axis=1)] = np.nan
    solved = _solved(model, best, poses)
    rows.append((name, f"analytic batched (N={n_poses}, all slots)", f"{100.0 * np.mean(solved):.2f} %",
                 f"{np.mean(per_pose) * 1e6:.2f}", f"{statistics.median(per_pose) * 1e6:.2f}",
                 f"{np.mean(per_pose_cpu) * 1e6:.2f}", f"{statistics.median(per_pose_cpu) * 1e6:.2f}"))
    return rows


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--poses", type=int, default=10000)
    parser.add_argument("--robots", nargs="+", default=["irb120", "ur5"])
    args = parser.parse_args(argv)
    load_start = os.getloadavg()[0]
    rows = []
    for name in args.robots:
        rows.extend(bench_robot(name, args.poses))
    header = ("robot", "solver", "solve rate", "mean µs", "median µs", "CPU mean µs", "CPU median µs")
    widths = [max(len(str(r[i])) for r in rows + [header]) for i in range(len(header))]
    print(f"IK benchmark: {args.poses} random reachable poses per robot, tolerance {TOLERANCE:g} m / rad, "
          f"seed mid-limits, {BUDGET * 1e3:g} ms budget for KDL; load average {load_start:.2f} "
          f"on {os.cpu_count()} CPUs (start)")
    for r in [header] + rows:
        print("  ".join(str(c).ljust(w) for c, w in zip(r, widths)))
    print(f"load average at the end {os.getloadavg()[0]:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
