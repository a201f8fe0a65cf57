#!/usr/bin/env python3
"""Benchmark of blended motion sequences on the IRB 120: random programs, their guarantees, speed and time.

Each program has 3-6 items of one mix (LIN/LIN, LIN/CIRC, CIRC/LIN, PTP/LIN: the item types alternate), starts
at a random configuration of the IRB 120's usual workspace (joint 5 bent 0.6-1.4 rad), and turns at every
junction by a corner angle drawn in 10-170° (angle between the incoming and outgoing directions) with segments
of 80-200 mm. The tool orientation turns by up to ±15° about the tool axis per item. A CIRC goes through an
interim point offset sideways from its chord (sagitta 15-40 % of the chord). Blend radii are drawn in 5-100 mm
and, as a programmer would, limited to 45 % of the shorter neighbouring segment so neighbouring radii cannot
overlap; the last item stops.

Printed: success rate with every failure counted by its typed exception; the guarantees on the 1 kHz samples
(max TCP distance from the junction ÷ radius inside blends, max TCP deviation outside, joint limit violations,
strictly increasing stamps); the minimum TCP speed in each blend ÷ the programmed speed and ÷ the speed bound
(the smallest TCP speed of the maximum velocity curve over the blend: the curvature, joint and Cartesian limits
allow no more at that point); the cycle time blended vs stopped at every junction; the planning time of 4-item
LIN/CIRC sequences (median, p95).

The process keeps freed memory for reuse, as the motion_planner node does (industrial_motion.process_memory);
--malloc-defaults measures with glibc's defaults.

Usage: test/bench/sequence_bench.py [--n 1000] [--seed 0] [--timing-n 40] [--malloc-defaults]
"""
import argparse
import collections
import time

import numpy as np
from scipy.spatial.transform import Rotation

from industrial_motion.errors import MotionError
from industrial_motion.model.kinematics import fk
from industrial_motion.model.robot import load_robot_by_name
from industrial_motion.planning.collision import CollisionScene
from industrial_motion.planning.generators import AuxMode, MotionRequest, MotionType
from industrial_motion.planning.sequence import SequenceItem, SequencePlanner
from industrial_motion.process_memory import keep_freed_memory

MIXES = {"LIN/LIN": (MotionType.LIN, MotionType.LIN), "LIN/CIRC": (MotionType.LIN, MotionType.CIRC),
         "CIRC/LIN": (MotionType.CIRC, MotionType.LIN), "PTP/LIN": (MotionType.PTP, MotionType.LIN)}
START_LOW = np.array([-1.0, -0.3, -0.3, -0.6, 0.6, -1.0])
START_HIGH = np.array([1.0, 0.5, 0.4, 0.6, 1.4, 1.0])
SPEED = 0.25  # m/s, commanded TCP speed of every LIN / CIRC
STOPPED = "stopped variant: "  # failure key prefix of a success whose items stopped at every junction failed


def _perpendicular(rng, d):
    v = rng.normal(size=3)
    v -= (v @ d) * d
    return v / np.linalg.norm(v)


def random_program(rng, model, n_items, mix):
    """(items with radii, the same items stopped, corner angles in degrees)."""
    q0 = rng.uniform(START_LOW, START_HIGH)
    pose = fk(model, q0)
    direction = _perpendicular(rng, np.array([0.0, 0.0, 1.0])) if rng.random() < 0.5 else _unit(rng.normal(size=3))
    lengths = rng.uniform(0.08, 0.2, n_items)
    requests, angles = [], []
    for k in range(n_items):
        if k:
            angle = np.deg2rad(rng.uniform(10.0, 170.0))
            axis = _perpendicular(rng, direction)
            direction = Rotation.from_rotvec(angle * np.cross(direction, axis) / np.linalg.norm(
                np.cross(direction, axis))).apply(direction)
            angles.append(np.rad2deg(angle))
        goal = pose.copy()
        goal[:3, 3] += lengths[k] * direction
        goal[:3, :3] = goal[:3, :3] @ Rotation.from_rotvec([0, 0, np.deg2rad(rng.uniform(-15, 15))]).as_matrix()
        kind = MIXES[mix][k % 2]
        aux = None
        if kind == MotionType.CIRC:
            side = _perpendicular(rng, direction)
            aux = 0.5 * (pose[:3, 3] + goal[:3, 3]) + rng.uniform(0.15, 0.4) * lengths[k] * side
        requests.append(MotionRequest(kind, q0 if k == 0 else None, base_M_goal=goal, aux_point=aux,
                                      aux_mode=AuxMode.INTERIM, tcp_speed=SPEED))
        pose = goal
    radii = [min(rng.uniform(0.005, 0.1), 0.45 * min(lengths[k], lengths[k + 1])) for k in range(n_items - 1)]
    blended = [SequenceItem(r, radius) for r, radius in zip(requests, radii + [0.0])]
    stopped = [SequenceItem(r, 0.0) for r in requests]
    return blended, stopped, angles


def _unit(v):
    return v / np.linalg.norm(v)


def _pct(values, q):
    return float(np.percentile(values, q)) if len(values) else float("nan")


def run(n, seed, timing_n):
    model = load_robot_by_name("irb120")
    scene = CollisionScene(model)
    planner = SequencePlanner(model, scene, measure_speed_bounds=True)
    rng = np.random.default_rng(seed)
    failures = collections.Counter()
    per_mix = collections.Counter()
    ok_mix = collections.Counter()
    blend_ratio, outside, speed_prog, speed_bound, speed_joint, cycle = [], [], [], [], [], []
    limit_violations = stamps_bad = 0
    for _ in range(n):
        mix = list(MIXES)[rng.integers(len(MIXES))]
        blended, stopped, _ = random_program(rng, model, int(rng.integers(3, 7)), mix)
        per_mix[mix] += 1
        try:
            plan = planner.plan(blended)
        except MotionError as err:
            failures[type(err).__name__] += 1
            continue
        ok_mix[mix] += 1
        g = plan.guarantees
        blend_ratio.append(g.max_blend_ratio)
        outside.append(g.max_outside_deviation)
        limit_violations += int(not g.limits.ok or g.position_excess > 0.0)
        stamps_bad += int(not g.stamps_increasing)
        for b in g.blends:
            if np.isfinite(b.programmed_speed) and "(PTP)" not in b.label:
                speed_prog.append(b.speed_ratio)
                speed_bound.append(b.min_speed / min(b.speed_bound, b.programmed_speed))
            elif np.isfinite(b.programmed_speed):
                speed_joint.append(b.speed_ratio)
        try:
            cycle.append((plan.duration, planner.plan(stopped).duration))
        except MotionError as err:
            failures[STOPPED + type(err).__name__] += 1
    return dict(n=n, failures=failures, per_mix=per_mix, ok_mix=ok_mix, blend_ratio=blend_ratio, outside=outside,
                speed_prog=speed_prog, speed_bound=speed_bound, speed_joint=speed_joint, cycle=cycle, limit_violations=limit_violations,
                stamps_bad=stamps_bad, timing=planning_times(model, scene, rng, timing_n))


def planning_times(model, scene, rng, count):
    """Wall and CPU time of plan() for ``count`` successful random 4-item LIN/CIRC sequences, blended and
    stopped at every junction (= the items planned one by one), s: rows (wall, cpu, wall stopped, cpu stopped)."""
    planner = SequencePlanner(model, scene)
    times = []
    while len(times) < count:
        blended, stopped, _ = random_program(rng, model, 4, ["LIN/LIN", "LIN/CIRC"][len(times) % 2])
        row = []
        try:
            for items in (blended, stopped):
                t0, c0 = time.perf_counter(), time.process_time()
                planner.plan(items)
                row += [time.perf_counter() - t0, time.process_time() - c0]
        except MotionError:
            continue
        times.append(row)
    return times


def report(r):
    ok = len(r["blend_ratio"])
    print(f"\nsequence_bench: {r['n']} random programs of 3-6 items (IRB 120), blend radii 5-100 mm, "
          f"corners 10-170°\n")
    print(f"| metric | value |\n| --- | --- |")
    print(f"| success | {ok} / {r['n']} ({100.0 * ok / r['n']:.1f} %) |")
    for mix in MIXES:
        print(f"| success {mix} | {r['ok_mix'][mix]} / {r['per_mix'][mix]} |")
    for kind, count in r["failures"].most_common():
        if kind.startswith(STOPPED):  # a success whose stopped variant failed: no cycle-time row for it
            print(f"| of the successes, failed when stopped at every junction: {kind[len(STOPPED):]} | {count} |")
        else:
            print(f"| failure {kind} | {count} |")
    print(f"| max TCP distance from junction / radius inside blends | {max(r['blend_ratio'], default=np.nan):.6f} |")
    print(f"| max TCP deviation outside blends | {max(r['outside'], default=np.nan) * 1e3:.5f} mm |")
    print(f"| sequences with a joint limit exceeded at 1 kHz | {r['limit_violations']} |")
    print(f"| sequences with strictly increasing stamps | {100.0 * (ok - r['stamps_bad']) / max(ok, 1):.1f} % |")
    sp, sb = np.array(r["speed_prog"]), np.array(r["speed_bound"])
    print(f"| LIN/CIRC-LIN/CIRC blends (Cartesian) | {len(sp)} |")
    print(f"| min TCP speed in blend / programmed: min, p5, median | {_pct(sp, 0):.3f}, {_pct(sp, 5):.3f}, "
          f"{_pct(sp, 50):.3f} |")
    print(f"| blends at >= 80 % of programmed speed | {100.0 * np.mean(sp >= 0.8):.1f} % |")
    print(f"| min TCP speed in blend / min(programmed, MVC bound): min, p5, median | {_pct(sb, 0):.3f}, "
          f"{_pct(sb, 5):.3f}, {_pct(sb, 50):.3f} |")
    print(f"| blends at >= 80 % of min(programmed, MVC bound) | {100.0 * np.mean(sb >= 0.8):.1f} % |")
    sj = np.array(r["speed_joint"])
    print(f"| PTP-LIN blends (joint space) | {len(sj)} |")
    print(f"| min TCP speed in PTP-LIN blend / LIN speed: min, p5, median | {_pct(sj, 0):.3f}, {_pct(sj, 5):.3f}, "
          f"{_pct(sj, 50):.3f} |")
    cyc = np.array(r["cycle"])
    if len(cyc):
        print(f"| cycle time blended / stopped ({len(cyc)} programs): median, min, max | "
              f"{np.median(cyc[:, 0] / cyc[:, 1]):.3f}, "
              f"{np.min(cyc[:, 0] / cyc[:, 1]):.3f}, {np.max(cyc[:, 0] / cyc[:, 1]):.3f} |")
        print(f"| cycle time total blended vs stopped | {cyc[:, 0].sum():.1f} s vs {cyc[:, 1].sum():.1f} s |")
    t = np.array(r["timing"]) * 1e3
    for column, what in ((0, "wall"), (1, "CPU"), (2, "wall, stopped at every junction"),
                         (3, "CPU, stopped at every junction")):
        print(f"| planning time 4-item LIN/CIRC ({len(t)}), {what}: median, p95 | {np.median(t[:, column]):.0f} ms, "
              f"{np.percentile(t[:, column], 95):.0f} ms |")


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--n", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timing-n", type=int, default=40)
    parser.add_argument("--malloc-defaults", action="store_true",
                        help="leave glibc's malloc thresholds alone (the planner node sets them: process_memory)")
    args = parser.parse_args()
    print("malloc:", "glibc defaults" if args.malloc_defaults else keep_freed_memory())
    report(run(args.n, args.seed, args.timing_n))


if __name__ == "__main__":
    main()
