#!/usr/bin/env python3
"""Benchmark of the jerk-limited timing against the acceleration-only optimum, TOPP-RA and MoveIt-style
Ruckig smoothing, on the same geometric paths.

Paths (IRB 120 limits of config/robot.yaml, jerk limits ``max_jerk``): the timing bench's 500 mm LIN,
180° CIRC and OMPL PTP path, and 100 seeded random 6-joint paths (4-12 waypoints). Methods:

* acc-only: ``time_parameterize(q, model)`` (time-optimal under v / a; the reference duration);
* jerk-limited: ``time_parameterize(q, model, jerk_limited=True)``;
* TOPP-RA (toppra 0.6.10), default spline parametrizer, v / a constraints (it has no jerk limit);
* Ruckig smoothing (ruckig 0.19.4, free single-target API) of the acc-only trajectory as MoveIt's
  ``RuckigSmoothing`` does it: one Ruckig profile per waypoint segment, from the state at waypoint
  i to the state at waypoint i + 1 (positions, velocities, accelerations of the timed waypoints,
  target accelerations clipped to the limit), within v / a / j, concatenated.

Each result is sampled at 1 kHz: failures (Ruckig: a segment target it cannot reach), duration ÷ acc-only (median, worst), CPU time per path (median),
paths with a v / a violation beyond 1e-6 relative, and the worst ``max |Δq''| / (j · 1 ms)`` (the
jerk the drives see at 1 kHz and the acceleration continuity at once; ≤ 1 is within the jerk limit).
Then LIN / CIRC at 0.1 / 0.25 / 0.5 / 1.0 m/s (jerk-limited, true-TCP-speed Cartesian constraint):
cruise speed error over the middle 30-70 % of the motion and peak TCP jerk (second difference of the
TCP velocity at 1 kHz), where "binds" marks the cases whose joint / Cartesian acceleration limits leave
no cruise at mid-path.

Run: ``source deps/env.sh && python3 test/bench/jerk_bench.py``
"""
import logging
import time

import numpy as np
import ruckig
import toppra
import toppra.algorithm
import toppra.constraint

from industrial_motion.model.kinematics.jacobian import jacobian_batch
from industrial_motion.model.robot import load_robot, robot_paths
from industrial_motion.timing.constraints import CartesianConstraint
from industrial_motion.timing.parameterize import time_parameterize
from industrial_motion.timing.trajectory import sample_at_period
from timing_bench import irb120_circ, irb120_lin, ompl_case, random_paths

PERIOD = 1e-3  # s
VIOLATION_RTOL = 1e-6

logging.getLogger("toppra").setLevel(logging.ERROR)


def cpu(fn):
    t0 = time.process_time()
    out = fn()
    return time.process_time() - t0, out


def measure(t, pos, vel, acc, limits):
    """(v/a violation beyond VIOLATION_RTOL?, worst max|Δq''| / (j·Δt)) of 1 kHz samples."""
    over = (np.max(np.abs(vel) / limits.max_velocity) > 1 + VIOLATION_RTOL or
            np.max(np.abs(acc) / limits.max_acceleration) > 1 + VIOLATION_RTOL)
    dacc = np.abs(np.diff(acc, axis=0)) / (limits.max_jerk * np.diff(t)[:, None])
    return over, float(dacc.max(initial=0.0))


def run_ours(q, model, jerk_limited):
    elapsed, tp = cpu(lambda: time_parameterize(q, model, jerk_limited=jerk_limited))
    s = sample_at_period(tp.trajectory, PERIOD)
    return tp, dict(duration=tp.duration, time=elapsed) | dict(zip(("over", "dacc"), measure(
        s.t, s.positions, s.velocities, s.accelerations, model.limits)))


def run_toppra(q, knots, model):
    vmax, amax = model.max_velocity, model.max_acceleration

    def solve():
        path = toppra.SplineInterpolator(knots, q)
        inst = toppra.algorithm.TOPPRA([toppra.constraint.JointVelocityConstraint(np.vstack([-vmax, vmax]).T),
                                        toppra.constraint.JointAccelerationConstraint(np.vstack([-amax, amax]).T)],
                                       path)
        return inst.compute_trajectory()

    elapsed, traj = cpu(solve)
    t = np.append(np.arange(0.0, traj.duration, PERIOD), traj.duration)
    return dict(duration=float(traj.duration), time=elapsed) | dict(zip(("over", "dacc"), measure(
        t, traj(t, 0), traj(t, 1), traj(t, 2), model.limits)))


def run_ruckig(timed, model):
    """MoveIt-style Ruckig smoothing of the acc-only timed waypoints, one profile per segment."""
    lim = model.limits
    wp = timed.waypoints
    n = wp.positions.shape[1]

    def solve():
        otg = ruckig.Ruckig(n)
        inp = ruckig.InputParameter(n)
        inp.max_velocity, inp.max_acceleration, inp.max_jerk = lim.max_velocity, lim.max_acceleration, lim.max_jerk
        pieces = []
        for i in range(wp.positions.shape[0] - 1):
            inp.current_position, inp.current_velocity = wp.positions[i], wp.velocities[i]
            inp.current_acceleration = np.clip(wp.accelerations[i], -lim.max_acceleration, lim.max_acceleration)
            inp.target_position, inp.target_velocity = wp.positions[i + 1], wp.velocities[i + 1]
            inp.target_acceleration = np.clip(wp.accelerations[i + 1], -lim.max_acceleration, lim.max_acceleration)
            traj = ruckig.Trajectory(n)
            otg.calculate(inp, traj)
            pieces.append(traj)
            # the next segment starts where this one really ends
            wp.positions[i + 1], wp.velocities[i + 1], wp.accelerations[i + 1] = (
                np.array(x) for x in traj.at_time(traj.duration)[:3])
        return pieces

    try:
        elapsed, pieces = cpu(solve)
    except ruckig.RuckigError:  # a target state it cannot reach within the limits: MoveIt fails then
        return dict(duration=np.nan, time=np.nan, over=False, dacc=np.nan, failed=True)
    starts = np.concatenate([[0.0], np.cumsum([p.duration for p in pieces])])
    t = np.append(np.arange(0.0, starts[-1], PERIOD), starts[-1])
    idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(pieces) - 1)
    states = [pieces[k].at_time(min(tt - starts[k], pieces[k].duration))[:3] for tt, k in zip(t, idx)]
    pos, vel, acc = (np.array([s[m] for s in states]) for m in range(3))
    return dict(duration=float(starts[-1]), time=elapsed) | dict(zip(("over", "dacc"), measure(
        t, pos, vel, acc, model.limits)))


def cartesian_rows(model):
    print("\nLIN 500 mm / CIRC 180° r = 0.15 m, jerk-limited, true TCP speed")
    print(f"| {'case':<10} | {'v m/s':>6} | {'cruise error %':>14} | {'peak TCP jerk m/s³':>18} | "
          f"{'max|Δq′′|/(j·1ms)':>18} | {'CPU s':>6} |")
    print(f"|{'-' * 12}|{'-' * 8}|{'-' * 16}|{'-' * 20}|{'-' * 20}|{'-' * 8}|")
    for name, jp in (("LIN", irb120_lin(model)[0]), ("CIRC", irb120_circ(model)[0])):
        for v in (0.1, 0.25, 0.5, 1.0):
            cart = CartesianConstraint.from_joint_path(jp, v, model.cartesian_limits, model)
            elapsed, tp = cpu(lambda: time_parameterize(jp.positions, model, cartesian=cart, jerk_limited=True))
            s = sample_at_period(tp.trajectory, PERIOD)
            twist = np.einsum("kij,kj->ki", jacobian_batch(model, s.positions), s.velocities)[:, :3]
            speed = np.linalg.norm(twist, axis=1)
            mid = (s.t > 0.3 * tp.duration) & (s.t < 0.7 * tp.duration)
            err = 100.0 * float(np.max(np.abs(speed[mid] / v - 1.0)))
            note = "" if err <= 0.1 else " binds"
            jerk = np.linalg.norm(np.diff(twist, 2, axis=0), axis=1).max() / PERIOD ** 2
            dacc = measure(s.t, s.positions, s.velocities, s.accelerations, model.limits)[1]
            print(f"| {name:<10} | {v:>6.2f} | {err:>8.4f}{note:<6} | {jerk:>18.2f} | {dacc:>18.4f} | "
                  f"{elapsed:>6.2f} |")


def main():
    model = load_robot(*robot_paths())
    cases = [("LIN", irb120_lin(model)[0].positions), ("CIRC", irb120_circ(model)[0].positions),
             ("OMPL PTP", ompl_case(model)[0])]
    cases += [(f"random {i}", q) for i, q in enumerate(random_paths(model))]
    results = {"acc-only": [], "jerk-limited": [], "TOPP-RA": [], "Ruckig smoothing": []}
    for _, q in cases:
        fast, r_fast = run_ours(q, model, False)
        results["acc-only"].append(r_fast)
        results["jerk-limited"].append(run_ours(q, model, True)[1])
        results["TOPP-RA"].append(run_toppra(q, fast.path.knots, model))
        results["Ruckig smoothing"].append(run_ruckig(fast, model))
    reference = np.array([r["duration"] for r in results["acc-only"]])
    print(f"{len(cases)} paths (LIN, CIRC, OMPL PTP, {len(cases) - 3} random), IRB 120 limits, sampled at 1 kHz")
    print(f"| {'method':<16} | {'failures':>8} | {'duration ÷ acc-only median':>26} | {'worst':>6} | {'CPU ms median':>13} | "
          f"{'v/a violating paths':>19} | {'worst max|Δq′′|/(j·1ms)':>23} |")
    print(f"|{'-' * 18}|{'-' * 10}|{'-' * 28}|{'-' * 8}|{'-' * 15}|{'-' * 21}|{'-' * 25}|")
    for name, rows in results.items():
        ok = [k for k, r in enumerate(rows) if not r.get("failed")]
        ratio = np.array([rows[k]["duration"] for k in ok]) / reference[ok]
        print(f"| {name:<16} | {len(rows) - len(ok):>8d} | {np.median(ratio):>26.4f} | {ratio.max():>6.3f} | "
              f"{1e3 * np.median([rows[k]['time'] for k in ok]):>13.1f} | "
              f"{sum(rows[k]['over'] for k in ok):>19d} | {max(rows[k]['dacc'] for k in ok):>23.3f} |")
    cartesian_rows(model)


if __name__ == "__main__":
    main()
