"""Kinematics on BOTH robots: FK (numpy vs KDL), Jacobian, singularities, IK round trips, errors.

Oracles: KDL's FK and Jacobian solvers (independent C++ code path from the same URDF),
finite differences of FK, the configuration that generated each random pose.
"""

import math

import numpy as np
import pytest

from industrial_motion.errors import InvalidInput, RobotModelError, UnreachablePose
from industrial_motion.model.kinematics import (
    fk,
    fk_batch,
    fk_kdl,
    jacobian,
    jacobian_batch,
    link_poses,
    link_poses_batch,
    manipulability,
    singularity,
    solve_ik,
    solve_ik_batch,
)
from industrial_motion.model.kinematics.fk import STACKED_BATCH_MAX, joint_axes_batch
from industrial_motion.model.kinematics.kdl import jacobian_kdl, link_poses_kdl
from industrial_motion.model.kinematics.ik_analytic import AnalyticIk
from industrial_motion.model.kinematics.opw_geometry import NotOrthoParallel
from industrial_motion.model.kinematics.ik_kdl import KdlIk
from industrial_motion.model.kinematics.pose import pose_errors
from industrial_motion.model.robot import load_robot, robot_paths

ROBOTS = ("irb120", "ur5")
ROUND_TRIP_POSES = 1000
ROUND_TRIP_TOLERANCE = 1e-9  # m and rad
#: s, budget of a KDL solve expected to succeed: it bounds only poses that need random restarts,
#: and is generous because one attempt took 0.45 s at load average 27-32 on 2 CPUs.
KDL_TEST_BUDGET = 5.0


@pytest.fixture(scope="module", params=ROBOTS)
def model(request):
    return load_robot(*robot_paths(request.param))


def random_configurations(model, count, seed):
    return np.random.default_rng(seed).uniform(model.lower, model.upper, (count, model.n_joints))


# ------------------------------------------------------------------------------------------ FK


def test_batched_fk_equals_kdl_to_1e12(model):
    q = random_configurations(model, 1000, 1)
    poses = fk_batch(model, q)
    reference = np.array([fk_kdl(model, qi) for qi in q])
    assert np.abs(poses - reference).max() < 1e-12


def test_single_fk_equals_kdl_to_1e12(model):
    for qi in random_configurations(model, 200, 2):
        assert np.abs(fk(model, qi) - fk_kdl(model, qi)).max() < 1e-12


def test_link_poses_equal_kdl_segment_poses(model):
    q = random_configurations(model, 50, 3)
    batch = link_poses_batch(model, q)
    assert batch.shape == (50, len(model.link_names), 4, 4)
    for k in range(50):
        assert np.abs(batch[k] - link_poses_kdl(model, q[k])).max() < 1e-12
        assert np.abs(link_poses(model, q[k]) - batch[k]).max() < 1e-14
    np.testing.assert_allclose(batch[:, -1], fk_batch(model, q), atol=1e-14)


@pytest.mark.parametrize("count", [1, 2, STACKED_BATCH_MAX, STACKED_BATCH_MAX + 1])
def test_small_and_large_batches_of_fk_link_poses_and_axes_equal_kdl(model, count):
    # Batches up to STACKED_BATCH_MAX take the stacked-product path, larger ones the walk: both against KDL.
    q = random_configurations(model, count, 10 + count)
    picks = np.unique(np.linspace(0, count - 1, 5).astype(int))
    links = link_poses_batch(model, q)
    np.testing.assert_allclose(fk_batch(model, q)[picks], [fk_kdl(model, q[k]) for k in picks], atol=1e-12)
    np.testing.assert_allclose(links[picks], [link_poses_kdl(model, q[k]) for k in picks], atol=1e-12)
    axes, origins, tip = joint_axes_batch(model, q)
    jac = jacobian_batch(model, q[picks])
    np.testing.assert_allclose(jac, [jacobian_kdl(model, q[k]) for k in picks], atol=1e-12)
    np.testing.assert_allclose(tip, fk_batch(model, q)[:, :3, 3], atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(axes, axis=2), 1.0, atol=1e-12)
    np.testing.assert_allclose(jac[:, 3:], np.swapaxes(axes[picks], 1, 2), atol=1e-12)  # angular rows = axes
    assert origins.shape == (count, model.n_joints, 3)


def test_fk_batch_returns_homogeneous_transforms(model):
    poses = fk_batch(model, random_configurations(model, 100, 4))
    rot = poses[:, :3, :3]
    np.testing.assert_allclose(np.swapaxes(rot, 1, 2) @ rot, np.broadcast_to(np.eye(3), rot.shape), atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)
    np.testing.assert_array_equal(poses[:, 3], np.broadcast_to([0, 0, 0, 1.0], (100, 4)))


# ------------------------------------------------------------------------------------ Jacobian


def test_jacobian_equals_kdl(model):
    for qi in random_configurations(model, 100, 5):
        assert np.abs(jacobian(model, qi) - jacobian_kdl(model, qi)).max() < 1e-12


def test_jacobian_matches_finite_differences_of_fk(model):
    from industrial_motion.model.rotations import rotvec as rotation_log

    h = 1e-6
    for qi in random_configurations(model, 10, 6):
        jac = jacobian(model, qi)
        base = fk(model, qi)
        for i in range(model.n_joints):
            dq = np.zeros(model.n_joints)
            dq[i] = h
            plus, minus = fk(model, qi + dq), fk(model, qi - dq)
            v = (plus[:3, 3] - minus[:3, 3]) / (2 * h)
            w = base[:3, :3] @ (rotation_log(base[:3, :3].T @ plus[:3, :3]) - rotation_log(base[:3, :3].T @ minus[:3, :3])) / (2 * h)
            np.testing.assert_allclose(jac[:3, i], v, atol=1e-8)
            np.testing.assert_allclose(jac[3:, i], w, atol=1e-8)


def test_jacobian_batch_equals_single(model):
    q = random_configurations(model, 20, 7)
    batch = jacobian_batch(model, q)
    for k in range(20):
        np.testing.assert_allclose(batch[k], jacobian(model, q[k]), atol=1e-14)


def test_manipulability_is_sqrt_det_j_jt(model):
    for qi in random_configurations(model, 20, 8):
        jac = jacobian(model, qi)
        assert manipulability(model, qi) == pytest.approx(math.sqrt(abs(np.linalg.det(jac @ jac.T))), rel=1e-9, abs=1e-15)


def _wrist_singular(model):
    q = model.mid_limits().copy()
    q[1], q[2] = 0.3, -0.6
    q[4] = 0.0  # axes 4 and 6 aligned on both robots
    return q


def _elbow_singular(model):
    q = model.mid_limits().copy()
    q[1], q[4] = 0.2, 0.7
    if model.derived.analytic_ik is not None:
        q[2] = model.derived.analytic_ik.geometry.psi3  # forearm stretched in line with the upper arm
    else:
        q[2] = 0.0  # UR5: axes 2, 3, 4 coplanar
    return q


def _shoulder_singular(model):
    """A configuration on the shoulder singularity, found by 1-D minimisation of the pattern distance."""
    from scipy.optimize import minimize_scalar

    q = model.mid_limits().copy()
    q[2], q[4] = -0.9 if model.derived.analytic_ik is not None else 1.2, 0.7

    def distance(q2):
        qq = q.copy()
        qq[1] = q2
        return singularity(model, qq).shoulder_distance

    result = minimize_scalar(distance, bounds=(-1.9, 1.9), method="bounded", options={"xatol": 1e-12})
    q[1] = result.x
    return q


@pytest.mark.parametrize("kind, make", [("wrist", _wrist_singular), ("elbow", _elbow_singular), ("shoulder", _shoulder_singular)])
def test_singular_configurations_are_recognised_and_rank_deficient(model, kind, make):
    q = make(model)
    report = singularity(model, q)
    assert kind in report.kinds, report
    assert report.singular
    # independent check: the Jacobian loses rank there
    assert np.linalg.svd(jacobian(model, q), compute_uv=False)[-1] < 1e-5
    assert manipulability(model, q) < 1e-6


def test_random_configurations_are_mostly_regular(model):
    q = random_configurations(model, 200, 9)
    reports = [singularity(model, qi) for qi in q]
    regular = [r for r in reports if not r.singular]
    assert len(regular) > 180
    for r in regular:
        assert r.sigma_min >= 1e-3 and r.manipulability > 0


# ------------------------------------------------------------------------------------------ IK


def test_analytic_ik_supports_only_the_spherical_wrist_robot(model):
    if model.name == "abb_irb120":
        assert model.derived.analytic_ik is not None
    else:
        assert model.derived.analytic_ik is None
        assert "no spherical wrist" in model.derived.no_analytic_ik_reason
        with pytest.raises(NotOrthoParallel, match="no analytic IK: axes 4, 5, 6 do not meet in one point"):
            AnalyticIk(model)
        assert issubclass(NotOrthoParallel, RobotModelError)


def test_solve_ik_round_trip_on_1000_random_reachable_poses(model):
    """FK(IK(x)) = x to 1e-9 m / 1e-9 rad from a mid-limits seed.

    IRB 120: analytic nearest branch.  UR5: KDL LMA + Gauss-Newton polish with seeded random
    restarts (solve_ik's fallback), with KDL_TEST_BUDGET per pose.
    """
    q = random_configurations(model, ROUND_TRIP_POSES, 10)
    poses = fk_batch(model, q)
    seed = model.mid_limits()
    solutions = np.array([solve_ik(model, p, seed, timeout=KDL_TEST_BUDGET) for p in poses])
    dp, dr = pose_errors(fk_batch(model, solutions), poses)
    worst = int(np.argmax(np.maximum(dp, dr)))
    assert dp.max() < ROUND_TRIP_TOLERANCE and dr.max() < ROUND_TRIP_TOLERANCE, (
        f"worst pose from q = {q[worst].tolist()}: {dp[worst]:.3g} m, {dr[worst]:.3g} rad"
    )
    assert model.within_limits(solutions).all()


@pytest.mark.parametrize("q5", [0.0, 1e-12, -1e-10, 1e-8, -1e-6, 1e-4])
def test_solve_ik_round_trip_at_and_near_the_wrist_singularity(model, q5):
    """At q5 -> 0 q4 and q6 are ill-conditioned individually; their sum must still be exact."""
    q = random_configurations(model, 100 if model.derived.analytic_ik is not None else 20, 21)
    q[:, 4] = q5
    poses = fk_batch(model, q)
    solutions = np.array([solve_ik(model, p, model.mid_limits(), timeout=KDL_TEST_BUDGET) for p in poses])
    dp, dr = pose_errors(fk_batch(model, solutions), poses)
    assert dp.max() < ROUND_TRIP_TOLERANCE and dr.max() < ROUND_TRIP_TOLERANCE, (dp.max(), dr.max())


def test_solve_ik_round_trip_with_the_elbow_stretched(model):
    q = random_configurations(model, 100 if model.derived.analytic_ik is not None else 20, 22)
    q[:, 2] = model.derived.analytic_ik.geometry.psi3 if model.derived.analytic_ik is not None else 0.0
    poses = fk_batch(model, q)
    solutions = np.array([solve_ik(model, p, model.mid_limits(), timeout=KDL_TEST_BUDGET) for p in poses])
    dp, dr = pose_errors(fk_batch(model, solutions), poses)
    assert dp.max() < ROUND_TRIP_TOLERANCE and dr.max() < ROUND_TRIP_TOLERANCE, (dp.max(), dr.max())


def test_solve_ik_from_the_generating_configuration_returns_it(model):
    q = random_configurations(model, 100, 11)
    for qi in q:
        np.testing.assert_allclose(solve_ik(model, fk(model, qi), qi), qi, atol=1e-8)


def test_solve_ik_batch_matches_round_trip(model):
    q = random_configurations(model, 100, 12)
    poses = fk_batch(model, q)
    sol, found = solve_ik_batch(model, poses, np.broadcast_to(model.mid_limits(), q.shape), timeout=KDL_TEST_BUDGET)
    assert found.all()
    dp, dr = pose_errors(fk_batch(model, sol), poses)
    assert dp.max() < ROUND_TRIP_TOLERANCE and dr.max() < ROUND_TRIP_TOLERANCE


@pytest.fixture(scope="module")
def irb120():
    return load_robot(*robot_paths("irb120"))


#: The robots with a spherical wrist, the analytic solver's domain (the UR5 is refused:
#: test_analytic_ik_supports_only_the_spherical_wrist_robot).
ANALYTIC_ROBOTS = ("irb120",)


@pytest.fixture(scope="module", params=ANALYTIC_ROBOTS)
def analytic_model(request):
    return load_robot(*robot_paths(request.param))


def test_analytic_every_flagged_branch_is_an_exact_solution_within_limits(analytic_model):
    model = analytic_model
    ik = model.derived.analytic_ik
    q = random_configurations(model, ROUND_TRIP_POSES, 13)
    poses = fk_batch(model, q)
    sol, valid = ik.solve_batch(poses)
    n, b, _ = sol.shape
    assert b == ik.n_solutions == 8 * ik.n_slots_per_branch
    flat = sol[valid]
    dp, dr = pose_errors(fk_batch(model, flat), np.repeat(poses, b, axis=0)[valid.ravel()])
    assert dp.max() < ROUND_TRIP_TOLERANCE and dr.max() < ROUND_TRIP_TOLERANCE
    assert model.within_limits(flat).all()


def test_analytic_solutions_contain_the_generating_configuration(analytic_model):
    model = analytic_model
    ik = model.derived.analytic_ik
    q = random_configurations(model, ROUND_TRIP_POSES, 14)
    sol, valid = ik.solve_batch(fk_batch(model, q))
    gap = np.where(valid, np.abs(sol - q[:, None, :]).max(axis=2), np.inf).min(axis=1)
    assert gap.max() < 1e-8


def test_analytic_branches_are_distinct_and_reported_by_branch_of(analytic_model):
    model = analytic_model
    ik = model.derived.analytic_ik
    q = random_configurations(model, 200, 15)
    for qi in q:
        s = ik.solve(fk(model, qi))
        assert ik.branch_of(qi) == s.branch[np.argmin(np.where(s.valid, np.abs(s.q - qi).max(axis=1), np.inf))]
        for k in np.flatnonzero(s.valid):
            assert ik.branch_of(s.q[k]) == s.branch[k]


def test_analytic_returns_eight_branches_for_a_dexterous_pose(analytic_model):
    model = analytic_model
    ik = model.derived.analytic_ik
    # a pose in front of the robot, away from every singularity: all 8 branches exist geometrically
    pose = fk(model, np.array([0.3, 0.2, -0.4, 0.5, 0.8, 0.1]))
    s = ik.solve(pose)
    exists = ~np.isnan(s.q).any(axis=1)
    assert set(s.branch[exists]) == set(range(8))
    dp, dr = pose_errors(fk_batch(model, s.q[exists]), np.repeat(pose[None], exists.sum(), axis=0))
    assert dp.max() < 1e-12 and dr.max() < 1e-9


@pytest.mark.parametrize("side", ["lower", "upper"])
def test_analytic_ik_accepts_solutions_exactly_on_a_joint_limit(analytic_model, side):
    """Limits are inclusive (LIMIT_TOLERANCE): a pose made with a joint exactly on its limit is solved
    by every entry point, with that joint returned on the limit (800 poses per joint and side)."""
    model, ik = analytic_model, analytic_model.derived.analytic_ik
    limit = model.lower if side == "lower" else model.upper
    for j in range(model.n_joints):
        q = random_configurations(model, 800, 40 + j)
        q[:, j] = limit[j]
        poses = fk_batch(model, q)
        sol, valid = ik.solve_batch(poses, q)
        gap = np.where(valid, np.abs(sol - q[:, None, :]).max(axis=2), np.inf).min(axis=1)
        assert np.count_nonzero(gap > 1e-7) == 0, f"joint {j + 1} at its {side} limit"
        nearest, found = ik.nearest_batch(poses, q)
        assert found.all() and model.within_limits(nearest, 0.0).all()
        np.testing.assert_allclose(nearest, q, atol=1e-7)
        for k in range(0, 800, 40):
            np.testing.assert_allclose(ik.nearest(poses[k], q[k]), q[k], atol=1e-7)
            single = ik.solve(poses[k])
            assert np.any(single.valid & (np.abs(single.q - q[k]).max(axis=1) < 1e-7))


def test_analytic_lists_every_2pi_equivalent_of_joint_6_within_limits(analytic_model):
    model = analytic_model
    ik = model.derived.analytic_ik
    q = np.array([0.3, 0.2, -0.4, 0.5, 0.8, 0.1])
    s = ik.solve(fk(model, q))
    same = s.valid & (np.abs(s.q[:, :5] - q[:5]).max(axis=1) < 1e-9)
    # joint 6 spans ±400°: 0.1, 0.1 + 2π and 0.1 - 2π are all inside
    np.testing.assert_allclose(np.sort(s.q[same, 5]), [0.1 - 2 * np.pi, 0.1, 0.1 + 2 * np.pi], atol=1e-9)


def test_analytic_nearest_returns_the_closest_valid_solution(analytic_model):
    model = analytic_model
    ik = model.derived.analytic_ik
    rng = np.random.default_rng(16)
    for qi in random_configurations(model, 100, 17):
        pose = fk(model, qi)
        seed = rng.uniform(model.lower, model.upper)
        s = ik.solve(pose)
        expected = s.q[s.valid][np.argmin(np.sum((s.q[s.valid] - seed) ** 2, axis=1))]
        np.testing.assert_allclose(ik.nearest(pose, seed), expected, atol=1e-9)


def test_analytic_single_and_batched_agree(analytic_model):
    model = analytic_model
    ik = model.derived.analytic_ik
    q = random_configurations(model, 100, 18)
    poses = fk_batch(model, q)
    qb, vb = ik.solve_batch(poses)
    for k in range(100):
        s = ik.solve(poses[k])
        np.testing.assert_array_equal(s.valid, vb[k])
        np.testing.assert_allclose(s.q[s.valid], qb[k][vb[k]], atol=1e-12)


def test_analytic_wrist_singular_pose_keeps_the_seed_q4(analytic_model):
    model = analytic_model
    ik = model.derived.analytic_ik
    q = np.array([0.2, 0.1, -0.3, 0.4, 0.0, 0.6])  # q5 = 0: only q4 + q6 is determined
    seed = np.array([0.2, 0.1, -0.3, 1.0, 0.0, 0.0])
    sol = ik.nearest(fk(model, q), seed)
    assert sol[3] == pytest.approx(1.0, abs=1e-12)
    assert sol[3] + sol[5] == pytest.approx(q[3] + q[5], abs=1e-9)
    dp, dr = pose_errors(fk(model, sol)[None], fk(model, q)[None])
    assert dp[0] < 1e-12 and dr[0] < 1e-9


@pytest.mark.parametrize("solver", ["nr_jl", "lma", "lma_polish"])
def test_kdl_solutions_respect_joint_limits_and_tolerance(model, solver):
    ik = KdlIk(model, solver, 1e-5, 1e-5)
    q = random_configurations(model, 50, 19)
    poses = fk_batch(model, q)
    solved = 0
    for pose in poses:
        result = ik.solve(pose, model.mid_limits(), timeout=KDL_TEST_BUDGET)
        if result.success:
            solved += 1
            assert model.within_limits(result.q)
            dp, dr = pose_errors(fk(model, result.q)[None], pose[None])
            assert dp[0] <= 1e-5 and dr[0] <= 1e-5
    assert solved >= 40  # measured on 300 poses: NR_JL 97-100 %, LMA 100 % with a 50 ms budget


def test_nr_jl_meets_a_1e10_tolerance_from_a_nearby_seed_without_restarts(model):
    # KDL's NR_JL stops when its diff rounds the rotation error to zero (up to ~5e-7 rad left):
    # the Gauss-Newton polish brings it within 1e-10 m / rad in the first attempt.
    ik = KdlIk(model, "nr_jl", 1e-10, 1e-10)
    q = random_configurations(model, 30, 21)
    poses = fk_batch(model, q)
    first_attempt = 0
    for pose, qi in zip(poses, q):
        result = ik.solve(pose, np.clip(qi + 0.05, model.lower, model.upper), timeout=KDL_TEST_BUDGET)
        assert result.success and model.within_limits(result.q)
        dp, dr = pose_errors(fk(model, result.q)[None], pose[None])
        assert dp[0] <= 1e-10 and dr[0] <= 1e-10
        first_attempt += result.attempts == 1
    assert first_attempt >= 27  # measured: 29/30 (IRB 120) and 30/30 (UR5) without a restart


def _pose_reachable_only_outside_limits(model):
    """FK of a configuration beyond joint 1's limit whose other branches also violate a limit."""
    ik = model.derived.analytic_ik
    rng = np.random.default_rng(20)
    for _ in range(2000):
        q = rng.uniform(model.lower, model.upper)
        q[0] = rng.uniform(model.upper[0] + 0.05, np.pi)
        pose = fk(model, q)
        if not ik.solve(pose).valid.any():
            return pose
    raise AssertionError("no such pose found")


def test_pose_reachable_only_outside_limits_is_unreachable_for_every_solver(model):
    if model.derived.analytic_ik is None:
        # UR5 limits are ±360°: every reachable pose has a solution inside; use a far pose instead
        pose = fk(model, np.zeros(6))
        pose[:3, 3] = [0.0, 0.0, 3.0]
    else:
        pose = _pose_reachable_only_outside_limits(model)
    with pytest.raises(UnreachablePose):
        solve_ik(model, pose, model.mid_limits(), timeout=0.02)
    for solver in ("nr_jl", "lma"):
        result = KdlIk(model, solver).solve(pose, model.mid_limits(), timeout=0.02)
        assert result.q is None and not result.success and result.attempts >= 1


def test_analytic_limit_failure_says_limits_and_distance_zero(analytic_model):
    model = analytic_model
    pose = _pose_reachable_only_outside_limits(model)
    with pytest.raises(UnreachablePose, match="outside the joint limits") as info:
        solve_ik(model, pose, model.mid_limits())
    assert info.value.distance == 0.0


def test_unreachable_pose_reports_its_distance_from_the_workspace(model):
    target = np.eye(4)
    target[:3, 3] = [2.0, 0.0, 0.29 if model.name == "abb_irb120" else 0.089159]
    if model.derived.analytic_ik is not None:
        # wrist centre = tool position - 72 mm along tool z (identity: +z); reach from axis 2 =
        # 270 mm + hypot(302, 70) mm (ABB dimensions)
        wrist = target[:3, 3] + np.array([0, 0, -0.072]) - np.array([0, 0, 0.29])
        expected = math.hypot(wrist[0], wrist[2]) - (0.27 + math.hypot(0.302, 0.07))
        with pytest.raises(UnreachablePose, match="out of reach") as info:
            solve_ik(model, target, model.mid_limits())
        assert info.value.distance == pytest.approx(expected, abs=1e-12)
    else:
        with pytest.raises(UnreachablePose) as info:
            solve_ik(model, target, model.mid_limits(), timeout=0.02)
        assert info.value.distance is None  # not known for the iterative solver


# -------------------------------------------------------------------------------- input errors


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_fk_rejects_non_finite_joint_values(model, bad):
    q = model.mid_limits().copy()
    q[2] = bad
    with pytest.raises(InvalidInput, match=r"not finite"):
        fk(model, q)
    with pytest.raises(InvalidInput, match=r"not finite"):
        fk_batch(model, np.vstack([model.mid_limits(), q]))
    with pytest.raises(InvalidInput, match=r"not finite"):
        jacobian(model, q)


def test_fk_rejects_wrong_joint_count(model):
    with pytest.raises(InvalidInput, match="shape"):
        fk(model, np.zeros(5))
    with pytest.raises(InvalidInput, match="shape"):
        fk_batch(model, np.zeros((3, 7)))


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_ik_rejects_non_finite_pose_and_seed(model, bad):
    pose = fk(model, model.mid_limits())
    broken = pose.copy()
    broken[1, 3] = bad
    with pytest.raises(InvalidInput, match=r"\[1, 3\].*not finite"):
        solve_ik(model, broken, model.mid_limits())
    seed = model.mid_limits().copy()
    seed[0] = bad
    with pytest.raises(InvalidInput, match="seed.*not finite"):
        solve_ik(model, pose, seed)


def test_ik_rejects_a_non_rotation_matrix(model):
    pose = fk(model, model.mid_limits())
    pose[:3, :3] *= 1.1
    with pytest.raises(InvalidInput, match="not a proper rotation"):
        solve_ik(model, pose, model.mid_limits())
    mirrored = fk(model, model.mid_limits())
    mirrored[:3, 0] *= -1
    with pytest.raises(InvalidInput, match="det"):
        solve_ik(model, mirrored, model.mid_limits())


def _modified_irb120():
    """The IRB 120 URDF changed in every way the analytic parameters depend on."""
    import yaml

    from industrial_motion.model.robot import load_robot_from_xml

    urdf_path, config_path = robot_paths("irb120")
    xml = open(urdf_path).read()
    edits = [
        # tilted mounting: axis 1 not along base z, canonical frame not the base frame
        ('<origin xyz="0 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>', '<origin xyz="0.1 -0.05 0.02" rpy="0.3 -0.2 0.5"/>\n    <axis xyz="0 0 1"/>'),
        # shoulder offsets a1 (along x) and b (lateral, along axis 2), flipped axis 2
        ('<origin xyz="0 0 0.29" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>', '<origin xyz="0.07 0.04 0.29" rpy="0 0 0"/>\n    <axis xyz="0 -1 0"/>'),
        # (axis 3 keeps +y, so u3 = -u2)
        # wrist bent at q = 0 (psi5 != 0) and wrist frame rotated about axis 4
        ('<origin xyz="0.302 0 0" rpy="0 0 0"/>', '<origin xyz="0.302 0 0" rpy="0.7 0 0"/>'),
        # (the flange offset stays along the rotated axis 6, so axes 4, 5, 6 still meet)
        ('<origin xyz="0.072 0 0" rpy="0 0 0"/>', '<origin xyz="%.17g 0 %.17g" rpy="0 0.4 0"/>' % (0.072 * math.cos(0.4), -0.072 * math.sin(0.4))),
        # tool offset and rotation
        ('<origin xyz="0 0 0" rpy="0 1.5707963267948966 0"/>', '<origin xyz="0.01 0.02 0.1" rpy="0.1 1.2 0.3"/>'),
    ]
    for old, new in edits:
        assert xml.count(old) == 1, old
        xml = xml.replace(old, new)
    with open(config_path) as f:
        config = yaml.safe_load(f)
    return load_robot_from_xml(xml, config)


def test_analytic_parameters_are_derived_from_the_urdf_not_typed_in():
    model = _modified_irb120()
    ik = model.derived.analytic_ik
    assert ik is not None
    g = ik.geometry
    assert g.axis3_sign == -1.0 and abs(g.psi5) > 0.1 and abs(g.wrist_zero[1]) > 0.01
    q = random_configurations(model, 500, 23)
    poses = fk_batch(model, q)
    sol, valid = ik.solve_batch(poses)
    dp, dr = pose_errors(fk_batch(model, sol[valid]), np.repeat(poses, sol.shape[1], axis=0)[valid.ravel()])
    assert dp.max() < ROUND_TRIP_TOLERANCE and dr.max() < ROUND_TRIP_TOLERANCE
    gap = np.where(valid, np.abs(sol - q[:, None, :]).max(axis=2), np.inf).min(axis=1)
    assert gap.max() < 1e-8
    for k in range(50):
        s = solve_ik(model, poses[k], model.mid_limits())
        dp, dr = pose_errors(fk(model, s)[None], poses[k][None])
        assert dp[0] < ROUND_TRIP_TOLERANCE and dr[0] < ROUND_TRIP_TOLERANCE


def test_analytic_solver_refuses_a_wrist_whose_axes_do_not_meet():
    import yaml

    from industrial_motion.model.robot import load_robot_from_xml

    urdf_path, config_path = robot_paths("irb120")
    xml = open(urdf_path).read().replace('<origin xyz="0.072 0 0" rpy="0 0 0"/>', '<origin xyz="0.072 0.01 0" rpy="0 0 0"/>')
    model = load_robot_from_xml(xml, yaml.safe_load(open(config_path)))
    assert model.derived.analytic_ik is None
    # solve_ik falls back to KDL for it
    pose = fk(model, np.array([0.1, 0.2, -0.3, 0.4, 0.5, 0.6]))
    q = solve_ik(model, pose, model.mid_limits(), timeout=KDL_TEST_BUDGET)
    dp, dr = pose_errors(fk(model, q)[None], pose[None])
    assert dp[0] < ROUND_TRIP_TOLERANCE and dr[0] < ROUND_TRIP_TOLERANCE
