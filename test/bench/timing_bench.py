#!/usr/bin/env python3
"""Benchmark of the time parameterization and the fine interpolation.

Cases (IRB 120 limits from config/robot.yaml): a 500 mm LIN, a 180° CIRC (radius 0.15 m), an OMPL
RRTConnect PTP path resampled to 10 waypoints around the obstacles of config/scene.yaml, and 100
seeded random 6-joint paths (4-12 waypoints). On each, the same geometric path (not-a-knot cubic
spline through the waypoints, parameterised by joint arc length) is timed by

* ours: industrial_motion.timing.parameterize.time_parameterize (joint limits only, so the three agree on the problem);
* TOPP-RA (toppra 0.6.10) with its default gridpoints and default parametrizer (spline);
* TOPP-RA with ParametrizeConstAccel.

Each trajectory is sampled at 1 kHz; the table gives duration ÷ TOPP-RA default's, the worst
relative velocity / acceleration excess over the limits (0 = compliant), and the computation time
(process CPU time, best of 3, path construction included for both).
Then: LIN TCP cruise speed with the Cartesian constraint; quintic vs. cubic vs. linear interpolation
of the timed waypoints (peak jerk, acceleration jump at knots); sampling throughput of a 10 s,
6-joint trajectory at 1 kHz.

Run: ``cd /work/main && source deps/env.sh && python3 test/bench/timing_bench.py``
"""
import logging
import os
import sys
import time

import numpy as np
import toppra
import toppra.algorithm
import toppra.constraint

from industrial_motion.model.kinematics.jacobian import jacobian_batch
from industrial_motion.model.robot import load_robot, robot_paths
from industrial_motion.timing.spline import CubicSpline, LinearInterpolation, QuinticSegments, QuinticSpline
from industrial_motion.timing.constraints import CartesianConstraint
from industrial_motion.timing.parameterize import time_parameterize
from industrial_motion.timing.trajectory import check_limits, sample_at_period

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "unit"))
from fixtures import irb120_circ, irb120_lin  # noqa: E402

PERIOD = 1e-3  # s, servo period
RANDOM_PATHS = 100
REPEATS = 3  # wall time = best of REPEATS

logging.getLogger("toppra").setLevel(logging.ERROR)


def best_time(fn, repeats=REPEATS):
    """Best-of-``repeats`` CPU time of ``fn()`` (process CPU clock: the machine is shared, so
    wall time would mostly measure the other processes), and its result."""
    best = np.inf
    out = None
    for _ in range(repeats):
        t0 = time.process_time()
        out = fn()
        best = min(best, time.process_time() - t0)
    return best, out


def violation(vel, acc, vmax, amax):
    return (max(0.0, float(np.max(np.abs(vel) / vmax)) - 1.0),
            max(0.0, float(np.max(np.abs(acc) / amax)) - 1.0))


def run_ours(q, model):
    elapsed, tp = best_time(lambda: time_parameterize(q, model))
    s = sample_at_period(tp.trajectory, PERIOD)
    check = check_limits(s, model.max_velocity, model.max_acceleration)
    return dict(duration=tp.duration, time=elapsed, vviol=check.velocity_violation,
                aviol=check.acceleration_violation, timed=tp)


def run_toppra(q, knots, model, parametrizer):
    vmax, amax = model.max_velocity, model.max_acceleration

    def solve():
        path = toppra.SplineInterpolator(knots, q)
        pc_vel = toppra.constraint.JointVelocityConstraint(np.vstack([-vmax, vmax]).T)
        pc_acc = toppra.constraint.JointAccelerationConstraint(np.vstack([-amax, amax]).T)
        kwargs = {} if parametrizer is None else dict(parametrizer=parametrizer)
        inst = toppra.algorithm.TOPPRA([pc_vel, pc_acc], path, **kwargs)
        return inst.compute_trajectory()

    elapsed, traj = best_time(solve)
    if traj is None:
        return dict(duration=np.nan, time=elapsed, vviol=np.nan, aviol=np.nan)
    t = np.arange(0.0, traj.duration, PERIOD)
    vv, av = violation(traj(t, 1), traj(t, 2), vmax, amax)
    return dict(duration=float(traj.duration), time=elapsed, vviol=vv, aviol=av)


def compare(name, q, model):
    ours = run_ours(q, model)
    knots = ours["timed"].path.knots
    ta_def = run_toppra(q, knots, model, None)
    ta_ca = run_toppra(q, knots, model, "ParametrizeConstAccel")
    return name, ours, ta_def, ta_ca


def ompl_case(model):
    """The OMPL PTP case, planned with OMPL's RNG seeded (ompl.util.RNG.setSeed(1), before any planner exists), so
    that every run of a benchmark times the same path (unseeded, the jerk bench's worst ratio moved 1.206-1.306)."""
    from ompl import util as ou

    from industrial_motion.planning.collision import CollisionScene
    from industrial_motion.planning.ompl_planner import OmplPlanner
    ou.RNG.setSeed(1)
    scene_path = os.path.join(os.path.dirname(robot_paths()[1]), "scene.yaml")
    scene = CollisionScene.from_config(model, scene_path=scene_path)
    planner = OmplPlanner(scene)
    q_start = np.array([-1.2, 0.3, 0.2, 0.0, 0.6, 0.0])
    q_goal = np.array([1.2, 0.4, -0.1, 0.5, -0.6, 1.0])
    result = planner.plan(q_start, q_goal, allow_straight=False, time_limit=2.0)
    w = result.waypoints
    # resample the polyline to 10 waypoints at uniform joint arc length (vertices kept if already 10)
    if w.shape[0] != 10:
        seg = np.linalg.norm(np.diff(w, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        targets = np.linspace(0.0, arc[-1], 10)
        w = np.stack([np.interp(targets, arc, w[:, j]) for j in range(w.shape[1])], axis=1)
    return w, result


def random_paths(model, count=RANDOM_PATHS, seed=0):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(count):
        k = int(rng.integers(4, 13))
        q0 = rng.uniform(model.lower * 0.5, model.upper * 0.5)
        steps = rng.normal(0.0, 0.4, (k - 1, 6))
        out.append(np.vstack([q0, q0 + np.cumsum(steps, axis=0)]))
    return out


def row(name, ours, ta_def, ta_ca):
    ref = ta_def["duration"]
    return (f"{name:<22} {ours['duration'] / ref:8.4f} {ta_ca['duration'] / ref:8.4f} "
            f"{ours['vviol']:9.2e} {ours['aviol']:9.2e} {ta_def['vviol']:9.2e} {ta_def['aviol']:9.2e} "
            f"{ta_ca['vviol']:9.2e} {ta_ca['aviol']:9.2e} {ours['time'] * 1e3:8.2f} {ta_def['time'] * 1e3:8.2f} "
            f"{ta_ca['time'] * 1e3:8.2f}")


def main():
    model = load_robot(*robot_paths())
    print(f"robot {model.name}: max_velocity {np.round(model.max_velocity, 3)} rad/s, "
          f"max_acceleration {np.round(model.max_acceleration, 2)} rad/s^2; sampled at {1 / PERIOD:.0f} Hz")
    lin, _, _ = irb120_lin(model)
    circ, _ = irb120_circ(model)
    ompl_w, ompl_result = ompl_case(model)
    print(f"LIN 500 mm: {lin.positions.shape[0]} joint waypoints; CIRC 180° r=0.15 m: {circ.positions.shape[0]}; "
          f"OMPL {ompl_result.planner}: {ompl_result.waypoints.shape[0]} vertices -> 10 waypoints")
    print()
    header = (f"{'case':<22} {'T/T_ta':>8} {'Tca/T_ta':>8} {'our vV':>9} {'our vA':>9} {'ta vV':>9} {'ta vA':>9} "
              f"{'taCA vV':>9} {'taCA vA':>9} {'our ms':>8} {'ta ms':>8} {'taCA ms':>8}")
    print("Duration ratio to TOPP-RA default; worst relative velocity (vV) / acceleration (vA) excess at 1 kHz;")
    print("CPU time (best of 3). ta = toppra default parametrizer, taCA = toppra ParametrizeConstAccel.")
    print(header)
    print("-" * len(header))
    results = [compare("LIN 500 mm", lin.positions, model), compare("CIRC 180 deg", circ.positions, model),
               compare("OMPL PTP 10 wp", ompl_w, model)]
    for r in results:
        print(row(*r))
    rand = [compare(f"random {i}", q, model) for i, q in enumerate(random_paths(model))]
    ratio = np.array([o["duration"] / d["duration"] for _, o, d, _ in rand])
    ratio_ca = np.array([c["duration"] / d["duration"] for _, _, d, c in rand])
    ours_v = np.array([[o["vviol"], o["aviol"]] for _, o, _, _ in rand])
    def_v = np.array([[d["vviol"], d["aviol"]] for _, _, d, _ in rand])
    ca_v = np.array([[c["vviol"], c["aviol"]] for _, _, _, c in rand])
    t_ours = np.array([o["time"] for _, o, _, _ in rand])
    t_def = np.array([d["time"] for _, _, d, _ in rand])
    t_ca = np.array([c["time"] for _, _, _, c in rand])
    print(f"{'100 random: median':<22} {np.median(ratio):8.4f} {np.median(ratio_ca):8.4f} "
          f"{np.median(ours_v[:, 0]):9.2e} {np.median(ours_v[:, 1]):9.2e} {np.median(def_v[:, 0]):9.2e} "
          f"{np.median(def_v[:, 1]):9.2e} {np.median(ca_v[:, 0]):9.2e} {np.median(ca_v[:, 1]):9.2e} "
          f"{np.median(t_ours) * 1e3:8.2f} {np.median(t_def) * 1e3:8.2f} {np.median(t_ca) * 1e3:8.2f}")
    print(f"{'100 random: worst':<22} {ratio.max():8.4f} {ratio_ca.max():8.4f} "
          f"{ours_v[:, 0].max():9.2e} {ours_v[:, 1].max():9.2e} {def_v[:, 0].max():9.2e} "
          f"{def_v[:, 1].max():9.2e} {ca_v[:, 0].max():9.2e} {ca_v[:, 1].max():9.2e} "
          f"{t_ours.max() * 1e3:8.2f} {t_def.max() * 1e3:8.2f} {t_ca.max() * 1e3:8.2f}")
    print(f"random paths: ours <= 1.01 x TOPP-RA in {np.sum(ratio <= 1.01)}/100, zero violations (ours, 1e-6 rel) in "
          f"{np.sum(np.all(ours_v <= 1e-6, axis=1))}/100, TOPP-RA default violating in "
          f"{np.sum(np.any(def_v > 1e-6, axis=1))}/100, ConstAccel violating in {np.sum(np.any(ca_v > 1e-6, axis=1))}/100; "
          f"ours faster in {np.sum(t_ours <= t_def)}/100 (vs default), {np.sum(t_ours <= t_ca)}/100 (vs ConstAccel)")
    print()

    # ------------------------------------------------------------------ LIN with Cartesian limits
    print("LIN 500 mm with the Cartesian constraint (TCP speed from the Jacobian of the sampled joints):")
    print(f"{'v (m/s)':>8} {'duration s':>10} {'cruise v':>10} {'max v':>10} {'|err| %':>8} {'joint vV':>9} "
          f"{'joint vA':>9} {'ms':>7}  binding")
    for v in (0.25, 0.5, 1.0, 2.0):
        cart = CartesianConstraint.from_limits(lin.s, v, model.cartesian_limits, lin.angle)
        elapsed, tp = best_time(lambda: time_parameterize(lin.positions, model, cartesian=cart))
        s = sample_at_period(tp.trajectory, PERIOD)
        twist = np.einsum("kij,kj->ki", jacobian_batch(model, s.positions), s.velocities)
        speed = np.linalg.norm(twist[:, :3], axis=1)
        cruise = speed[speed >= 0.999 * speed.max()]
        check = check_limits(s, model.max_velocity, model.max_acceleration)
        cruise_v = float(np.median(cruise))
        print(f"{v:8.2f} {tp.duration:10.4f} {cruise_v:10.6f} {speed.max():10.6f} "
              f"{abs(cruise_v - v) / v * 100:8.4f} {check.velocity_violation:9.2e} {check.acceleration_violation:9.2e} "
              f"{elapsed * 1e3:7.2f}  {'TCP speed v' if speed.max() >= 0.999 * v else 'joint limits (v unreachable)'}")
    print()

    # ------------------------------------------------------------------ smoothness of the interpolation
    print("Interpolation of the timed waypoints (paper's smoothness comparison): peak |jerk| (rad/s^3), largest")
    print("acceleration jump at a knot (rad/s^2; linear: its velocity jumps, the acceleration is an impulse),")
    print("velocity jump at a knot (rad/s), worst relative velocity / acceleration excess over the limits at 1 kHz")
    print(f"{'case':<16} {'interp':<16} {'peak jerk':>12} {'acc jump':>12} {'vel jump':>10} {'vV':>9} {'vA':>9}")
    for name, (_, ours, _, _) in (("OMPL PTP 10 wp", results[2]), ("LIN 500 mm", results[0])):
        wp = ours["timed"].waypoints
        for label, cls in (("quintic segs", QuinticSegments), ("quintic spline", QuinticSpline),
                           ("cubic spline", CubicSpline), ("linear", LinearInterpolation)):
            traj = cls.from_waypoints(wp)
            s = sample_at_period(traj, PERIOD)
            check = check_limits(s, model.max_velocity, model.max_acceleration)
            acc_jump = float(np.abs(traj.knot_jumps(2)).max()) if cls is not LinearInterpolation else np.inf
            print(f"{name:<16} {label:<16} {np.abs(s.jerks).max():12.4g} {acc_jump:12.4g} "
                  f"{np.abs(traj.knot_jumps(1)).max():10.3g} {check.velocity_violation:9.2e} "
                  f"{check.acceleration_violation:9.2e}")
        tr = ours["timed"].trajectory
        s = sample_at_period(tr, PERIOD)
        check = check_limits(s, model.max_velocity, model.max_acceleration)
        inner = tr.times[1:-1]
        left = tr.sample(inner - 1e-9).accelerations
        right = tr.sample(inner + 1e-9).accelerations
        print(f"{name:<16} {'TOPP q(s(t))':<16} {np.abs(s.jerks).max():12.4g} {np.abs(right - left).max():12.4g} "
              f"{0.0:10.3g} {check.velocity_violation:9.2e} {check.acceleration_violation:9.2e}")
    print("(TOPP q(s(t)): the continuous trajectory time_parameterize returns; its acceleration steps at grid points,")
    print(" the jerk column is the largest jerk inside grid intervals.)")
    print()

    # ------------------------------------------------------------------ sampling throughput
    rng = np.random.default_rng(7)
    k = 41
    times = np.linspace(0.0, 10.0, k)
    from industrial_motion.timing.trajectory import JointTrajectory
    wp = JointTrajectory(model.joint_names, times, np.cumsum(rng.normal(0, 0.1, (k, 6)), axis=0),
                         rng.normal(0, 0.2, (k, 6)), rng.normal(0, 0.5, (k, 6)))
    segs = QuinticSegments.from_waypoints(wp)
    t_seg, s = best_time(lambda: sample_at_period(segs, PERIOD), repeats=20)
    slow = time_parameterize(np.vstack([q for q in random_paths(model, 1, seed=3)[0]]), model,
                             velocity_scaling=0.2, acceleration_scaling=0.2)
    t_topp, s2 = best_time(lambda: sample_at_period(slow.trajectory, PERIOD, slow.trajectory.start_time,
                                                    slow.trajectory.start_time + 10.0), repeats=20)
    print("Fine-interpolation throughput, 10 s x 6 joints at 1 kHz (pos, vel, acc, jerk; CPU time, best of 20):")
    print(f"  QuinticSegments (40 segments): {len(s.t)} samples in {t_seg * 1e3:.2f} ms")
    print(f"  TOPP PathTrajectory ({slow.solution.grid.shape[0] - 1} grid intervals, {slow.duration:.1f} s long): "
          f"{len(s2.t)} samples in {t_topp * 1e3:.2f} ms")


if __name__ == "__main__":
    main()
