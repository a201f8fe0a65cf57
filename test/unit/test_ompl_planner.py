"""OMPL joint-space planning around scene obstacles."""
import itertools

import numpy as np
import pytest
from ompl import util as ou

from industrial_motion.planning.acm import config_dir
from industrial_motion.planning.collision import CollisionScene, Obstacle, load_scene_yaml
from industrial_motion.errors import InvalidInput, MoveItErrorCode, UnreachablePose
from industrial_motion.model.kinematics import fk
from industrial_motion.planning.ompl_planner import (
    FINAL_CHECK_FACTOR, GoalInCollision, GoalOutOfLimits, OmplPlanner, PlanningTimeout, StartInCollision,
    StartOutOfLimits, unwrap_into_limits)
from industrial_motion.model.robot import load_robot, robot_paths

ou.RNG.setSeed(1)  # before any OMPL random generator exists: the planners' sampling is reproducible
SCENE = config_dir() + "/scene.yaml"
DEMO = load_scene_yaml(SCENE)["raw"]["demo_ptp"]
HOME, START = np.array(DEMO["home"]), np.array(DEMO["start"])


@pytest.fixture(scope="module")
def model():
    return load_robot(*robot_paths("irb120"))


@pytest.fixture
def scene(model):
    return CollisionScene.from_config(model, SCENE)


def assert_collision_free(scene, waypoints, step=0.001):
    """Independent fine check: every 1 mrad along the polyline, one batched query per segment."""
    for a, b in zip(waypoints[:-1], waypoints[1:]):
        m = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        states = a + np.outer(np.linspace(0, 1, m + 1), b - a)
        assert not scene.in_collision_batch(states).any()


def test_demo_start_pose_matches_the_scene_description(model):
    pose = fk(model, START)
    np.testing.assert_allclose(pose[:3, 3], DEMO["start_position"], atol=1e-6)
    np.testing.assert_allclose(pose[:3, 2], [0, 0, -1], atol=1e-6)


def test_rrtconnect_finds_a_path_around_the_box_blocking_the_straight_segment(scene):
    straight = scene.check_motion(HOME, START)
    assert not straight.valid
    assert {c.body2 for c in scene.contacts(straight.q_collision)} == {"box"}
    result = OmplPlanner(scene).plan(HOME, START)
    assert result.planner == "RRTConnect"
    np.testing.assert_array_equal(result.waypoints[0], HOME)
    np.testing.assert_allclose(result.waypoints[-1], START, atol=1e-12)
    assert len(result.waypoints) >= 3
    assert result.final_check_resolution == pytest.approx(scene.motion_resolution * FINAL_CHECK_FACTOR)
    assert_collision_free(scene, result.waypoints)
    # the path goes around the box: without it the straight segment is taken
    scene.remove_obstacle("box")
    assert OmplPlanner(scene).plan(HOME, START).planner == "straight"


def test_simplified_path_is_not_longer_than_the_raw_path(scene):
    result = OmplPlanner(scene).plan(HOME, START)
    length = lambda w: np.sum(np.linalg.norm(np.diff(w, axis=0), axis=1))
    assert len(result.waypoints) <= len(result.raw_waypoints)
    assert length(result.waypoints) <= length(result.raw_waypoints) + 1e-12
    assert_collision_free(scene, result.raw_waypoints)
    dense = result.densify(0.01)
    assert np.max(np.abs(np.diff(dense, axis=0))) <= 0.01 + 1e-12
    np.testing.assert_array_equal(dense[[0, -1]], result.waypoints[[0, -1]])


def test_free_ptp_is_the_straight_segment_without_a_sampling_planner(scene):
    q_goal = HOME + np.array([0.3, 0.2, 0.1, 0.2, 0.3, 0.4])
    assert scene.check_motion(HOME, q_goal).valid
    result = OmplPlanner(scene).plan(HOME, q_goal)
    assert result.planner == "straight" and result.planning_time == 0.0
    np.testing.assert_array_equal(result.waypoints, np.stack([HOME, q_goal]))
    forced = OmplPlanner(scene).plan(HOME, q_goal, allow_straight=False)
    assert forced.planner == "RRTConnect"
    assert_collision_free(scene, forced.waypoints)


@pytest.mark.parametrize("name,time_limit", [("PRM", 2.0), ("BITstar", 2.0)])
def test_planner_chosen_by_name_finds_a_path_around_the_box(scene, name, time_limit):
    result = OmplPlanner(scene).plan(HOME, START, planner=name, time_limit=time_limit)
    assert result.planner == name
    np.testing.assert_allclose(result.waypoints[[0, -1]], np.stack([HOME, START]), atol=1e-12)
    assert_collision_free(scene, result.waypoints)


@pytest.mark.parametrize("name", ["RRT", "RRTstar", "PRMstar"])
def test_planner_chosen_by_name_plans_with_the_sampling_planner_when_asked(scene, name):
    # single-tree RRT and RRT* (rewiring: many motion checks) are slow around the box: an open problem
    q_goal = HOME + np.array([0.3, 0.2, 0.1, 0.2, 0.3, 0.4])
    result = OmplPlanner(scene).plan(HOME, q_goal, planner=name, time_limit=2.0, allow_straight=False)
    assert result.planner == name
    np.testing.assert_allclose(result.waypoints[[0, -1]], np.stack([HOME, q_goal]), atol=1e-12)
    assert_collision_free(scene, result.waypoints)


def _branch_blocking_sphere(model, scene, q_block, q_free):
    """A small sphere that collides with q_block and is >= 1 cm from the robot at q_free (grid search)."""
    from industrial_motion.model.kinematics import link_poses

    elbow = link_poses(model, q_block)[3]
    for dx, dy, dz in itertools.product(np.linspace(-0.09, 0.09, 19), repeat=3):
        centre = elbow[:3, 3] + elbow[:3, :3] @ np.array([dx, dy, dz])
        m = np.eye(4)
        m[:3, 3] = centre
        probe = Obstacle("probe", "sphere", (0.005,), m)
        scene.add_obstacle(probe)
        block = scene.in_collision(q_block)
        clear = scene.closest_pair(q_free)
        scene.remove_obstacle("probe")
        if block and clear[0] > 0.01:
            return probe
    raise AssertionError("no separating probe found")


def test_cartesian_goal_takes_the_collision_free_branch_nearest_the_start(model, scene):
    scene.remove_obstacle("box")
    q_goal = np.array([0.2, 1.2, -1.5, 0.3, 1.0, 0.0])
    pose = fk(model, q_goal)
    sol = model.derived.analytic_ik.solve(pose)
    branches = sorted(set(sol.branch[sol.valid].tolist()))
    assert len(branches) == 2
    planner = OmplPlanner(scene)
    q_near, b_near = planner.goal_from_pose(pose, HOME)
    np.testing.assert_allclose(fk(model, q_near), pose, atol=1e-9)
    others = [q for q, b, v in zip(sol.q, sol.branch, sol.valid) if v and b != b_near]
    q_other = min(others, key=lambda q: np.linalg.norm(q - HOME))
    assert np.linalg.norm(q_near - HOME) <= np.linalg.norm(q_other - HOME)
    scene.add_obstacle(_branch_blocking_sphere(model, scene, q_near, q_other))
    result = planner.plan(HOME, base_M_goal=pose)
    assert result.goal_branch != b_near
    np.testing.assert_allclose(fk(model, result.waypoints[-1]), pose, atol=1e-9)
    assert not scene.in_collision(result.waypoints[-1])
    # every branch blocked: a typed failure
    scene.add_obstacle(Obstacle("probe2", "sphere", (0.01,), fk(model, q_goal)))
    with pytest.raises(GoalInCollision, match=r"goal pose position .* m: all \d+ IK solutions within the limits are "
                                              r"in collision"):
        planner.plan(HOME, base_M_goal=pose)


def test_unreachable_cartesian_goal(scene):
    pose = np.eye(4)
    pose[:3, 3] = [1.5, 0.0, 0.3]
    with pytest.raises(UnreachablePose, match=r"goal pose position \[1.5, 0.0, 0.3\] m has no IK solution within "
                                              r"the joint limits: pose out of reach: wrist centre is [0-9.]+ m outside "
                                              r"its reachable set") as err:
        OmplPlanner(scene).plan(HOME, base_M_goal=pose)
    # the IRB 120 reaches 0.58 m: the wrist centre 1.5 m out is about 0.9 m beyond it
    assert 0.5 < err.value.distance < 1.5, err.value.distance


def test_typed_failures_say_which(model, scene):
    planner = OmplPlanner(scene)
    inside_table = np.array([0.0, 1.9, 0.0, 0.0, 0.0, 0.0])
    assert {c.body2 for c in scene.contacts(inside_table)} == {"table"}
    with pytest.raises(StartInCollision, match=r"start configuration \[.*\] is in collision: .*table") as err:
        planner.plan(inside_table, START)
    assert err.value.code == MoveItErrorCode.START_STATE_IN_COLLISION
    with pytest.raises(GoalInCollision, match=r"goal configuration \[.*\] is in collision: .*table") as err:
        planner.plan(START, inside_table)
    assert err.value.code == MoveItErrorCode.GOAL_IN_COLLISION
    beyond = HOME.copy()
    beyond[1] = 2.0
    with pytest.raises(StartOutOfLimits, match=r"start joint joint_2 = 2.000000 rad is beyond its upper limit 1.919860 rad"):
        planner.plan(beyond, START)
    beyond[1] = -2.0
    with pytest.raises(GoalOutOfLimits, match=r"goal joint joint_2 = -2.000000 rad is beyond its lower limit -1.919860 rad"):
        planner.plan(HOME, beyond)
    with pytest.raises(PlanningTimeout, match=r"RRTConnect found no solution within the time limit of 0.0001 s") as err:
        planner.plan(HOME, START, time_limit=1e-4)
    assert err.value.code == MoveItErrorCode.TIMED_OUT


def test_argument_errors(scene):
    planner = OmplPlanner(scene)
    with pytest.raises(InvalidInput, match=r"planner 'RRTfoo' is not one of \["):
        planner.plan(HOME, START, planner="RRTfoo")
    with pytest.raises(InvalidInput, match="time_limit must be a finite value > 0 s, got 0.0"):
        planner.plan(HOME, START, time_limit=0.0)
    with pytest.raises(InvalidInput, match="plan needs exactly one goal"):
        planner.plan(HOME)
    with pytest.raises(InvalidInput, match=r"start joint has shape \(5,\), expected \(6,\)"):
        planner.plan(HOME[:5], START)
    with pytest.raises(InvalidInput, match="goal joint contains NaN or inf"):
        planner.plan(HOME, np.full(6, np.nan))


def test_unwrap_into_limits_picks_the_equivalent_nearest_the_reference():
    lower, upper = np.array([-np.pi, -7.0]), np.array([np.pi, 7.0])
    np.testing.assert_allclose(unwrap_into_limits([0.1, 0.1], [0.0, 6.0], lower, upper), [0.1, 0.1 + 2 * np.pi])
    np.testing.assert_allclose(unwrap_into_limits([0.1, 0.1], [0.0, -6.0], lower, upper), [0.1, 0.1 - 2 * np.pi])
    assert unwrap_into_limits([0.1, 0.1], [0, 0], np.array([1.0, -7]), np.array([2.0, 7])) is None


def test_final_fine_recheck_falls_back_to_the_raw_path_then_fails(scene, monkeypatch):
    from industrial_motion.planning.ompl_planner import SimplifiedPathInCollision

    planner = OmplPlanner(scene)
    calls = []
    original = type(scene).check_path

    def reject_first(self, Q, resolution=None):
        calls.append(resolution)
        return 0 if len(calls) == 1 else original(self, Q, resolution)  # the simplified path "collides"

    monkeypatch.setattr(type(scene), "check_path", reject_first)
    result = planner.plan(HOME, START)
    assert not result.simplified and calls[0] == pytest.approx(scene.motion_resolution * FINAL_CHECK_FACTOR)
    np.testing.assert_array_equal(result.waypoints, result.raw_waypoints)
    monkeypatch.setattr(type(scene), "check_path", lambda self, Q, resolution=None: 0)
    with pytest.raises(SimplifiedPathInCollision, match=r"RRTConnect path failed the final collision re-check at "
                                                        r"0.005 rad \(simplified and raw\)"):
        planner.plan(HOME, START)


def test_a_planner_path_that_does_not_join_start_and_goal_is_rejected(scene, monkeypatch):
    from ompl import geometric as og

    from industrial_motion.planning import ompl_planner
    from industrial_motion.errors import PlanningFailed

    monkeypatch.setitem(ompl_planner.PLANNERS, "AORRTC", og.AORRTC)  # returns a zero-length path (wheel 2.0.1)
    q_goal = HOME + np.array([0.3, 0.2, 0.1, 0.2, 0.3, 0.4])
    with pytest.raises(PlanningFailed, match=r"AORRTC returned a path that does not join the start and the goal"):
        OmplPlanner(scene).plan(HOME, q_goal, planner="AORRTC", time_limit=0.3, allow_straight=False)
