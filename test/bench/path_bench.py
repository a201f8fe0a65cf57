#!/usr/bin/env python3
"""Benchmark of the Cartesian-path and OMPL stack: prints one table.

- 500 mm LIN and 180° CIRC of radius 150 mm, 1 mm step, IRB 120, turned into a checked joint path
  (IK on one branch, limits, singularity, jump, deviation refinement, collisions against config/scene.yaml):
  median wall time over 20 runs, and the max TCP deviation of the linear joint interpolation from the ideal
  line / arc at 2,000 random intermediate points (geometric distance).
- OMPL RRTConnect from the demo home to the demo start around the scene box: planning time (solve only) and
  total time (checks, simplification and the fine re-check included), median over 20 runs; OMPL's RNG is seeded
  once (ompl.util.RNG.setSeed(1)), so the 20 runs use a reproducible sequence of 20 random streams.
Targets: path <= 20 ms, deviation <= 0.01 mm, RRTConnect median <= 100 ms.
"""
import os
import statistics
import sys
import time

import numpy as np
from ompl import util as ou
from scipy.spatial.transform import Rotation

from industrial_motion.planning.cartesian import arc_waypoints, line_waypoints
from industrial_motion.planning.acm import config_dir
from industrial_motion.planning.collision import CollisionScene, load_scene_yaml
from industrial_motion.model.kinematics import fk_batch
from industrial_motion.planning.ompl_planner import FINAL_CHECK_FACTOR, OmplPlanner
from industrial_motion.planning.joint_path import DEFAULT_ORIENTATION_TOLERANCE, DEFAULT_POSITION_TOLERANCE, joint_path
from industrial_motion.model.robot import load_robot, robot_paths

RUNS = 20
STEP = 0.001  # m
DOWN = Rotation.from_quat([0.0, 1.0, 0.0, 0.0]).as_matrix()  # tool z = -base z


def pose(p):
    m = np.eye(4)
    m[:3, :3] = DOWN
    m[:3, 3] = p
    return m


def time_path(model, scene, make_cartesian, q_start):
    """Median wall time and median process CPU time (s) of building the checked joint path."""
    wall, cpu, result = [], [], None
    for _ in range(RUNS):
        t0, c0 = time.perf_counter(), time.process_time()
        cart = make_cartesian()
        result = joint_path(model, cart, q_start, scene=scene)
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return (statistics.median(wall), statistics.median(cpu)), cart, result


def ms(times):
    return f"{times[0] * 1e3:.1f} / {times[1] * 1e3:.1f} ms"


def interpolation_deviation(model, cart, path, rng):
    t = rng.uniform(0, len(path.u) - 1, size=2000)
    k = np.floor(t).astype(int)
    q = path.positions[k] + (t - k)[:, None] * (path.positions[k + 1] - path.positions[k])
    return float(np.max(cart.curve.distance(fk_batch(model, q)[:, :3, 3])))


def main():
    model = load_robot(*robot_paths("irb120"))
    scene_path = os.path.join(config_dir(), "scene.yaml")
    scene = CollisionScene.from_config(model, scene_path)
    ik = model.derived.analytic_ik
    rng = np.random.default_rng(0)
    rows = []

    lin_start, lin_goal = pose([0.30, -0.25, 0.30]), pose([0.30, 0.25, 0.30])
    q_lin = ik.nearest(lin_start, np.zeros(6))
    t_lin, cart, path = time_path(model, scene, lambda: line_waypoints(lin_start, lin_goal, max_step=STEP), q_lin)
    rows.append(("LIN 500 mm, 1 mm step -> checked joint path", ms(t_lin), "<= 20 ms",
                 f"{len(cart.u)} waypoints (+{path.inserted} refined), max deviation "
                 f"{interpolation_deviation(model, cart, path, rng) * 1e3:.5f} mm (midpoints "
                 f"{path.max_position_deviation * 1e3:.5f} mm, {np.rad2deg(path.max_orientation_deviation):.1e} deg)"))

    coarse = lambda: line_waypoints(lin_start, shifted_goal, max_step=0.05, max_angle_step=0.2)
    shifted_goal = lin_goal.copy()
    shifted_goal[:3, :3] = Rotation.from_rotvec([0.0, 0.0, 0.6]).as_matrix() @ lin_goal[:3, :3]
    t_coarse, cart, path = time_path(model, scene, coarse, q_lin)
    rows.append(("LIN 500 mm + 34 deg, 50 mm step (refinement at work)", ms(t_coarse), "-",
                 f"{len(cart.u)} waypoints +{path.inserted} refined, max deviation "
                 f"{interpolation_deviation(model, cart, path, rng) * 1e3:.5f} mm (midpoints "
                 f"{path.max_position_deviation * 1e3:.5f} mm, {np.rad2deg(path.max_orientation_deviation):.1e} deg)"))

    centre = np.array([0.30, 0.10, 0.25])
    circ_start = pose(centre + [0.0, -0.15, 0.0])
    q_circ = ik.nearest(circ_start, np.zeros(6))
    make_circ = lambda: arc_waypoints(circ_start, pose(centre + [0.0, 0.15, 0.0]), max_step=STEP,
                                      interim=centre + [0.15, 0.0, 0.0])
    t_circ, cart, path = time_path(model, scene, make_circ, q_circ)
    rows.append(("CIRC 180 deg, R 150 mm, 1 mm step -> checked joint path", ms(t_circ), "<= 20 ms",
                 f"{len(cart.u)} waypoints (+{path.inserted} refined), max deviation "
                 f"{interpolation_deviation(model, cart, path, rng) * 1e3:.5f} mm (midpoints "
                 f"{path.max_position_deviation * 1e3:.5f} mm, {np.rad2deg(path.max_orientation_deviation):.1e} deg)"))

    demo = load_scene_yaml(scene_path)["raw"]["demo_ptp"]
    home, start = np.array(demo["home"]), np.array(demo["start"])
    ou.RNG.setSeed(1)
    planner = OmplPlanner(scene)
    plan_t, total_t, cpu_t, vertices = [], [], [], []
    for _ in range(RUNS):
        c0 = time.process_time()
        result = planner.plan(home, start, planner="RRTConnect", time_limit=1.0)
        cpu_t.append(time.process_time() - c0)
        plan_t.append(result.planning_time)
        total_t.append(result.total_time)
        vertices.append(len(result.waypoints))
    rows.append(("OMPL RRTConnect home -> start around the box (median of 20)",
                 f"{statistics.median(plan_t) * 1e3:.1f} ms", "<= 100 ms",
                 f"total incl. checks + simplification {statistics.median(total_t) * 1e3:.1f} ms wall / "
                 f"{statistics.median(cpu_t) * 1e3:.1f} ms CPU (max "
                 f"{max(total_t) * 1e3:.1f} ms), planning max {max(plan_t) * 1e3:.1f} ms, "
                 f"{min(vertices)}-{max(vertices)} vertices"))

    print(f"path_bench (IRB 120, config/scene.yaml; path tolerance {DEFAULT_POSITION_TOLERANCE * 1e3:g} mm / "
          f"{np.rad2deg(DEFAULT_ORIENTATION_TOLERANCE):g} deg; motion-check resolution {scene.motion_resolution:g} rad, "
          f"final re-check {scene.motion_resolution * FINAL_CHECK_FACTOR:g} rad; median of {RUNS} runs)")
    width = max(len(r[0]) for r in rows)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; time = median wall / median process CPU")
    print(f"{'case':<{width}}  {'time':>19}  {'target':>9}  details")
    for name, value, target, details in rows:
        print(f"{name:<{width}}  {value:>19}  {target:>9}  {details}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
