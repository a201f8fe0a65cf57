"""Motion sequences: Pilz's radius rules, blends inside their spheres, stops, branch and limit errors naming the item."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from industrial_motion.errors import InvalidInput, JointLimitViolation, MoveItErrorCode, PathInvalid
from industrial_motion.model.kinematics import fk, solve_ik
from industrial_motion.model.robot import load_robot_by_name
from industrial_motion.planning.blend import SAGITTA_FRACTION, CartesianBlend, bezier5, cut_parameter
from industrial_motion.planning.cartesian import line_waypoints
from industrial_motion.planning.cartesian import circle_through
from industrial_motion.planning.collision import CollisionScene
from industrial_motion.planning.generators import AuxMode, MotionRequest, MotionType
from industrial_motion.planning.joint_path import DEFAULT_POSITION_TOLERANCE, BranchChange, joint_path
from industrial_motion.planning.sequence import (BlendFailed, BlendJointLimit, BlendRadiusTooLarge, LastBlendRadiusNotZero,
                                                 NegativeBlendRadius, OverlappingBlendRadii, SequenceItem,
                                                 SequencePlanner)

Q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.0])


@pytest.fixture(scope="module")
def model():
    return load_robot_by_name("irb120")


@pytest.fixture(scope="module")
def planner(model):
    return SequencePlanner(model, CollisionScene(model))


def offset(model, d, q=Q0):
    pose = fk(model, q)
    pose[:3, 3] += d
    return pose


def lin(model, d, radius, q_start=None, speed=0.25):
    return SequenceItem(MotionRequest(MotionType.LIN, q_start, base_M_goal=offset(model, d), tcp_speed=speed), radius)


def square(model, radius):
    """Three LINs of 0.15 m around a square in the y-z plane, corners blended with ``radius``."""
    return [lin(model, [0, 0.15, 0], radius, Q0), lin(model, [0, 0.15, -0.15], radius), lin(model, [0, 0, -0.15], 0.0)]


def assert_guarantees(model, plan):
    g = plan.guarantees
    assert g.max_blend_ratio <= 1.0 + 1e-6
    assert g.max_outside_deviation <= 1e-5
    assert g.stamps_increasing and np.all(np.diff(plan.trajectory.times) > 0)
    assert g.limits.ok and g.position_excess == 0.0
    q = plan.trajectory.positions
    assert np.all(q >= model.lower) and np.all(q <= model.upper)


def test_blended_square_stays_in_the_spheres_keeps_speed_and_is_faster_than_stopping(model, planner):
    blended = planner.plan(square(model, 0.02))
    stopped = planner.plan(square(model, 0.0))
    assert_guarantees(model, blended)
    assert len(blended.guarantees.blends) == 2 and blended.stops == 0 and stopped.stops == 2
    for blend in blended.guarantees.blends:
        assert 0.9 < blend.distance_ratio <= 1.0 + 1e-6
        assert blend.speed_ratio > 0.5  # flows through the corner, no stop
    assert blended.duration < stopped.duration
    # The corners themselves are cut: the TCP never comes within 5 mm of them.
    tcp = blended.tcp_poses[:, :3, 3]
    for d in ([0, 0.15, 0], [0, 0.15, -0.15]):
        assert np.min(np.linalg.norm(tcp - offset(model, d)[:3, 3], axis=1)) > 0.005
    np.testing.assert_allclose(blended.tcp_poses[-1], offset(model, [0, 0, -0.15]), atol=1e-6)


def test_radius_zero_in_the_middle_stops_at_the_programmed_point(model, planner):
    items = square(model, 0.02)
    items[0] = SequenceItem(items[0].request, 0.0)
    plan = planner.plan(items)
    assert_guarantees(model, plan)
    assert plan.stops == 1 and len(plan.guarantees.blends) == 1
    corner = offset(model, [0, 0.15, 0])[:3, 3]
    k = int(np.argmin(np.linalg.norm(plan.tcp_poses[:, :3, 3] - corner, axis=1)))
    assert np.linalg.norm(plan.tcp_poses[k, :3, 3] - corner) < 1e-6
    assert np.max(np.abs(plan.trajectory.velocities[k])) < 1e-9


def test_lin_to_circ_blend(model, planner):
    start = fk(model, Q0)[:3, 3]
    circ = MotionRequest(MotionType.CIRC, None, base_M_goal=offset(model, [0, 0.2, -0.1]),
                         aux_point=start + [0, 0.15, -0.03], aux_mode=AuxMode.INTERIM, tcp_speed=0.2)
    plan = planner.plan([lin(model, [0, 0.1, 0], 0.03, Q0, speed=0.2), SequenceItem(circ, 0.0)])
    assert_guarantees(model, plan)
    (blend,) = plan.guarantees.blends
    assert "items[0] (LIN)-items[1] (CIRC)" in blend.label and blend.speed_ratio > 0.5
    # After the blend the TCP is back on the programmed arc.
    arc = circle_through(start + [0, 0.1, 0], start + [0, 0.15, -0.03], start + [0, 0.2, -0.1])
    tail = plan.tcp_poses[-200:, :3, 3]
    assert np.max(arc.distance(tail)) < 1e-5


def test_overlapping_radii_name_both_items(model, planner):
    items = square(model, 0.08)  # 0.08 + 0.08 > 0.15 on items[1]
    with pytest.raises(OverlappingBlendRadii, match=r"items\[0\] \(LIN\) and items\[1\] \(LIN\)") as err:
        planner.plan(items)
    assert err.value.code == MoveItErrorCode.INVALID_MOTION_PLAN and err.value.item == 1


def test_radius_larger_than_the_next_segment_names_the_item(model, planner):
    items = [lin(model, [0, 0.2, 0], 0.12, Q0), lin(model, [0, 0.2, -0.1], 0.0)]
    with pytest.raises(BlendRadiusTooLarge, match=r"items\[1\] \(LIN\): blend radius 0.12 m.* reaches 0.1 m from "
                                                  r"it at most") as err:
        planner.plan(items)
    assert err.value.item == 1 and err.value.code == MoveItErrorCode.INVALID_MOTION_PLAN


def test_radius_larger_than_a_ptp_reaches_names_the_item_and_its_reach(model, planner):
    goal = Q0 + np.array([0.05, 0.0, 0.0, 0.0, 0.0, 0.0])
    reach = np.linalg.norm(fk(model, goal)[:3, 3] - fk(model, Q0)[:3, 3])
    items = [SequenceItem(MotionRequest(MotionType.PTP, Q0, goal_position=goal), 0.2),
             lin(model, [0.0, 0.1, 0.0], 0.0, None)]
    with pytest.raises(BlendRadiusTooLarge, match=rf"items\[0\] \(PTP\): blend radius 0.2 m.* reaches "
                                                  rf"{reach:.4g} m from it at most") as err:
        planner.plan(items)
    assert err.value.item == 0


def test_radius_rules_without_geometry(model, planner):
    with pytest.raises(LastBlendRadiusNotZero, match=r"items\[1\] \(LIN\)"):
        planner.plan([lin(model, [0, 0.1, 0], 0.01, Q0), lin(model, [0, 0.1, -0.1], 0.01)])
    with pytest.raises(NegativeBlendRadius, match=r"items\[0\] \(LIN\): blend_radius = -0.01"):
        planner.plan([lin(model, [0, 0.1, 0], -0.01, Q0), lin(model, [0, 0.1, -0.1], 0.0)])


def test_joint_space_blend_that_would_leave_the_joint_limits_is_an_error(model, planner):
    # PTP 1 turns joint_1 onto its upper limit, PTP 2 then bends the wrist: the Bézier from the first path
    # (heading up joint_1) to the second cuts the corner beyond the limit.
    upper = model.upper[0]
    q_corner = np.array([upper - 1e-6, 0.2, 0.1, 0.0, 0.8, 0.0])
    items = [SequenceItem(MotionRequest(MotionType.PTP, q_corner - [0.3, 0, 0, 0, 0, 0], goal_position=q_corner), 0.01),
             SequenceItem(MotionRequest(MotionType.PTP, None, goal_position=q_corner + [0, 0, 0, 0, 0.6, 0]), 0.0)]
    with pytest.raises(BlendJointLimit, match=r"blend items\[0\] \(PTP\)-items\[1\] \(PTP\): joint_1 reaches "
                                              r"[\d.]+ rad on the joint-space blend curve, beyond its upper limit") as err:
        planner.plan(items)
    assert isinstance(err.value, JointLimitViolation) and err.value.code == MoveItErrorCode.INVALID_ROBOT_STATE
    # Stopped at the corner, the same motions are fine.
    planner.plan([SequenceItem(items[0].request, 0.0), items[1]])


def test_a_ptp_blended_into_a_ptp_that_turns_back_is_a_blend_error_naming_the_item(model, planner):
    # found by a new user: the blend's ends coincided and the timing raised an unlabelled InvalidInput
    a, b = np.array([0.3, 0.2, 0.1, 0.0, 0.5, 0.0]), np.array([0.5, 0.1, 0.1, 0.0, 0.6, 0.0])
    items = [SequenceItem(MotionRequest(MotionType.PTP, a, goal_position=b), 0.02),
             SequenceItem(MotionRequest(MotionType.PTP, None, goal_position=a), 0.0)]
    with pytest.raises(BlendFailed, match=r"blend items\[0\] \(PTP\)-items\[1\] \(PTP\): items\[1\] \(PTP\) turns "
                                          r"back .*give items\[0\] \(PTP\) blend_radius 0") as err:
        planner.plan(items)
    assert err.value.item == 0 and err.value.code == MoveItErrorCode.PLANNING_FAILED  # as every BlendFailed
    assert planner.plan([SequenceItem(items[0].request, 0.0), items[1]]).duration > 0.0  # stopping there plans


def test_ptp_to_lin_blend_in_joint_space(model, planner):
    q_corner = np.array([0.3, 0.2, 0.1, 0.0, 0.8, 0.0])
    goal = fk(model, q_corner)
    goal[:3, 3] += [0, 0, 0.1]
    items = [SequenceItem(MotionRequest(MotionType.PTP, q_corner - [0.3, 0, 0, 0, 0, 0], goal_position=q_corner), 0.03),
             SequenceItem(MotionRequest(MotionType.LIN, None, base_M_goal=goal, tcp_speed=0.2), 0.0)]
    plan = planner.plan(items)
    assert_guarantees(model, plan)
    (blend,) = plan.guarantees.blends
    assert 0.5 < blend.distance_ratio <= 1.0 + 1e-6 and blend.min_speed > 0.02


def test_branch_change_inside_an_item_names_the_item(model, planner):
    # joint_4 would have to pass its upper limit on the start branch (test_path's line), after a blended LIN.
    qa, qb = np.array([0, 0.3, 0.2, 1.5, 0.8, 0]), np.array([0, 0.3, 0.2, 2.95, 0.8, 0])
    before = fk(model, qa)
    before[:3, 3] -= [0.0, 0.0, 0.05]
    q_start = solve_ik(model, before, qa)
    items = [SequenceItem(MotionRequest(MotionType.LIN, q_start, base_M_goal=fk(model, qa), tcp_speed=0.2), 0.01),
             SequenceItem(MotionRequest(MotionType.LIN, None, base_M_goal=fk(model, qb), tcp_speed=0.2), 0.0)]
    with pytest.raises(BranchChange, match=r"items\[1\] \(LIN\): waypoint \d+: the start branch \d leaves the joint "
                                           r"limits") as err:
        planner.plan(items)
    assert isinstance(err.value, PathInvalid) and err.value.item == 1


def test_bezier_matches_the_derivatives_of_its_control_polygon():
    control = np.random.default_rng(0).normal(size=(6, 3))
    np.testing.assert_allclose(bezier5(control, [0.0, 1.0]), control[[0, 5]], atol=1e-12)
    np.testing.assert_allclose(bezier5(control, [0.0], 1)[0], 5 * (control[1] - control[0]), atol=1e-12)
    np.testing.assert_allclose(bezier5(control, [1.0], 2)[0], 20 * (control[5] - 2 * control[4] + control[3]),
                               atol=1e-12)
    h = 1e-5
    numeric = (bezier5(control, [0.3 + h]) - bezier5(control, [0.3 - h])) / (2 * h)
    np.testing.assert_allclose(bezier5(control, [0.3], 1), numeric, atol=1e-6)


def test_example_program_loads_and_plans_blended(model, planner):
    import os
    from industrial_motion.planning.program import load_program

    path = os.path.join(os.path.dirname(__file__), "..", "..", "config", "programs", "rectangle_circ.yaml")
    items = load_program(path, model)
    assert [i.request.motion_type for i in items] == [MotionType.LIN, MotionType.LIN, MotionType.CIRC, MotionType.LIN]
    assert [i.blend_radius for i in items] == [0.02, 0.02, 0.02, 0.0]
    plan = planner.plan(items)
    assert_guarantees(model, plan)
    assert len(plan.guarantees.blends) == 3
    np.testing.assert_allclose(plan.tcp_poses[-1], fk(model, Q0), atol=1e-6)  # the loop closes


@pytest.mark.parametrize("item, message", [
    ({"type": "LIN", "offset": [0, 0.1, 0], "colour": 1}, r"items\[0\] has unknown keys \['colour'\]"),
    ({"type": "LIN"}, r"items\[0\] needs exactly one of joints, position or offset"),
    ({"type": "SPLINE", "offset": [0, 0.1, 0]}, r"items\[0\].type = 'SPLINE' must be PTP, LIN or CIRC"),
    ({"type": "LIN", "offset": [0, 0.1]}, r"items\[0\].offset = \[0, 0.1\] must be 3 finite numbers"),
    ({"type": "CIRC", "offset": [0, 0.1, 0]}, r"items\[0\] \(CIRC\) needs exactly one of interim"),
    ({"type": "LIN", "offset": [0, 0.1, 0], "blend_radius": "big"}, r"items\[0\].blend_radius = 'big' must be"),
    ({"type": "LIN", "offset": [0, 0.1, 0], "speed": -0.2}, r"items\[0\].speed = -0.2 must be >= 0 m/s"),
    ({"type": "LIN", "offset": [0, 0.1, 0], "blend_radius": "1e-4"},
     r"items\[0\].blend_radius = '1e-4' must be a finite number \(YAML read it as text: write 0.0001, with a"),
    ({"type": "LIN", "offset": [0, "1e-1", 0]},
     r"items\[0\].offset = \[0, '1e-1', 0\] must be 3 finite numbers \(YAML read '1e-1' as text: write 0.1,"),
    ({"type": "LIN", "offset": [0, True, 0]}, r"items\[0\].offset = \[0, True, 0\] must be 3 finite numbers$"),
    ({"type": "LIN", "offset": [0, 0.1, 0], "velocity_scaling": -0.5},
     r"items\[0\].velocity_scaling = -0.5 must lie in \(0, 1\]"),
])
def test_program_errors_name_the_item_and_field(model, item, message):
    from industrial_motion.planning.program import ProgramError, program_items

    with pytest.raises(ProgramError, match=message):
        program_items({"start": list(Q0), "items": [item]}, model)


def test_a_start_of_the_wrong_size_is_named_with_the_values_given(model):
    from industrial_motion.planning.program import ProgramError, program_items

    with pytest.raises(ProgramError, match=r"start = \[0.3, 0.2, 0.1, 0.0, 0.5\] must be 6 finite joint values"):
        program_items({"start": [0.3, 0.2, 0.1, 0.0, 0.5], "items": [{"type": "LIN", "offset": [0, 0.1, 0]}]}, model)


def test_a_nan_in_a_goal_pose_names_the_item_and_the_core_field(model, planner):
    bad = lin(model, [0, 0.1, 0], 0.0)
    bad.request.base_M_goal[1, 3] = np.nan
    with pytest.raises(InvalidInput, match=r"items\[1\] \(LIN\): base_M_goal\[1, 3\] = nan is not finite") as err:
        planner.plan([lin(model, [0, 0.05, 0], 0.01, Q0), bad])
    assert err.value.item == 1


def test_speed_plot_shows_the_stops_that_blending_removes(model, planner, tmp_path):
    from industrial_motion.viz.sequence_plot import blend_spans, plot_sequence_speed, sequence_speed_figure, tcp_speed

    blended = planner.plan(square(model, 0.02))
    stopped = planner.plan(square(model, 0.0))
    spans = blend_spans(blended)
    assert len(spans) == 2 and all(a < b for a, b in spans)
    fig = sequence_speed_figure(blended.trajectory.times, tcp_speed(model, blended.trajectory),
                                stopped.trajectory.times, tcp_speed(model, stopped.trajectory), spans, 0.25)
    (ax,) = fig.axes
    stopped_line, blended_line = [line for line in ax.get_lines() if line.get_label() != "programmed speed"][:2]
    t, v = blended_line.get_data()
    inside = np.zeros_like(t, dtype=bool)
    for a, b in spans:
        inside |= (t >= a) & (t <= b)
    assert np.min(v[inside]) > 100.0  # mm/s: no stop in a blend
    t_stop, v_stop = stopped_line.get_data()
    middle = (t_stop > 0.2) & (t_stop < t_stop[-1] - 0.2)
    assert np.min(v_stop[middle]) < 1.0  # the stopped run halts at its junctions
    out = plot_sequence_speed(model, blended, stopped, str(tmp_path / "speed.png"), programmed_speed=0.25)
    assert (tmp_path / "speed.png").stat().st_size > 10000 and out.endswith("speed.png")


def test_program_becomes_a_plan_sequence_request(model):
    import os
    from industrial_motion.planning.program import load_program
    from industrial_motion.ros.conversions import matrix_from_pose
    from industrial_motion.ros.sequence_service import sequence_request

    items = load_program(os.path.join(os.path.dirname(__file__), "..", "..", "config", "programs",
                                      "rectangle_circ.yaml"), model)
    req = sequence_request(items, model.joint_names, model.base_link, execute=True)
    assert req.execute and list(req.start_state.position) == list(Q0)
    assert [m.motion_type for m in req.items] == [1, 1, 2, 1]
    assert [m.blend_radius for m in req.items] == [0.02, 0.02, 0.02, 0.0]
    for msg, item in zip(req.items, items):
        assert msg.goal_pose.header.frame_id == model.base_link
        np.testing.assert_allclose(matrix_from_pose(msg.goal_pose.pose), item.request.base_M_goal, atol=1e-12)
    p = req.items[2].circ_aux_point
    np.testing.assert_allclose([p.x, p.y, p.z], items[2].request.aux_point)


def _program(q0, rows):
    """Items from (type, goal position m, goal rotation vector rad, blend radius m) rows, the first from ``q0``."""
    items = []
    for k, (kind, p, rotvec, radius) in enumerate(rows):
        goal = np.eye(4)
        goal[:3, :3], goal[:3, 3] = Rotation.from_rotvec(rotvec).as_matrix(), p
        items.append(SequenceItem(MotionRequest(kind, np.array(q0) if k == 0 else None, base_M_goal=goal,
                                                tcp_speed=0.25), radius))
    return items


# random programs of test/bench/sequence_bench.py (seed 0) that found three defects
PTP_LIN_BULGE = ([0.8774426138524964, 0.30013754241449336, 0.059649695298455485, -0.43949462338753803,
                  1.2968581182227006, 0.00300515390572631],
                 [(MotionType.PTP, [0.23419391205846724, 0.13580175003468628, 0.4436434747942532],
                   [-1.229068046117033, 2.6795982801009046, -0.6055330220631542], 0.05713266611080182),
                  (MotionType.LIN, [0.17685856917165782, -0.0044664208848000375, 0.3857504748448003],
                   [-1.3140152293144332, 2.651032369572405, -0.6134887224839131], 0.05951135370750826),
                  (MotionType.PTP, [0.21661299872146766, 0.035622636126144434, 0.5053407820623077],
                   [-1.3437459566103305, 2.6403958691943705, -0.6161718694381783], 0.0)])
TIGHT_LIN_BLEND = ([-0.5763673017723681, 0.19994980168451565, 0.12136075413557096, 0.5407293425781384,
                    0.8954607865273747, -0.9458801706577673],
                   [(MotionType.LIN, [0.43110381221982447, -0.11291133994789235, 0.4657355559719579],
                     [0.09733790568116746, 2.5660313214376913, 0.20896558540193852], 0.005861245857184437),
                    (MotionType.LIN, [0.28420950043807075, -0.2021451519384806, 0.5205925673532859],
                     [0.15591123442149057, 2.5655458321475417, 0.22616499808691973], 0.04496558250063283),
                    (MotionType.LIN, [0.3669972897808262, -0.1581474178040406, 0.5551626484941993],
                     [-0.07230518665991793, 2.560976307825987, 0.15869770852726847], 0.0)])
PTP_VERTEX_NEAR_BLEND = ([-0.8847153597087509, 0.23275006336148324, 0.2615788756555592, 0.018446507600271334,
                          0.629181281600413, -0.6133786406465509],
                         [(MotionType.PTP, [0.13569141369236515, -0.3795534777138819, 0.5189831385911694],
                           [0.41315223912648164, 2.742178924742536, -0.4113735387905598], 0.0614652120494837),
                          (MotionType.LIN, [0.12171627874066668, -0.32607642386524144, 0.6438893178218256],
                           [0.724494261679109, 2.6521587855170177, -0.34961093838836693], 0.019257768442696856),
                          (MotionType.PTP, [0.01608592386539813, -0.22709564334096222, 0.6907553520100909],
                           [0.6469371997400384, 2.6779232094927123, -0.36557213489786794], 0.026819994538661476),
                          (MotionType.LIN, [0.0874029294543075, -0.19718485864783186, 0.5168173926383143],
                           [0.6781513899823788, 2.6678280078275973, -0.35919553376704644], 0.06606581074739053),
                          (MotionType.PTP, [-0.03615995864409481, -0.21525183491046512, 0.5940173175741577],
                           [0.3507032441846733, 2.7560570371085262, -0.4230415932259161], 0.05030932385725318),
                          (MotionType.LIN, [-0.09122359935132847, -0.174991894618163, 0.6825951743678529],
                           [0.08829310105979103, 2.7998716584990238, -0.46957073791358783], 0.0)])


def test_a_joint_space_blend_keeps_the_tcp_in_its_sphere_between_its_samples_too(model, planner):
    # accepted on its samples, this PTP-LIN blend's TCP went 18 µm beyond its 57 mm sphere on the 1 kHz result
    # (GuaranteeViolated): the sphere is now checked on a denser sampling of the Bézier
    plan = planner.plan(_program(*PTP_LIN_BULGE))
    assert_guarantees(model, plan)
    assert len(plan.guarantees.blends) == 2


def _zigzag(model):
    """Three LINs of 100 mm turning by 160° at both corners, 10 mm blends (a new user's program)."""
    q0 = [0.0, 0.3, 0.3, 0.0, 0.9, 0.0]
    pose, rows = fk(model, np.array(q0)), []
    for k in range(3):
        pose = pose.copy()
        pose[:3, 3] += [0.1 * np.sin(np.deg2rad(10.0)), (-1) ** k * 0.1 * np.cos(np.deg2rad(10.0)), 0.0]
        rows.append((MotionType.LIN, pose[:3, 3].copy(), Rotation.from_matrix(pose[:3, :3]).as_rotvec(),
                     0.01 if k < 2 else 0.0))
    return q0, rows


@pytest.mark.parametrize("program, worst", [(TIGHT_LIN_BLEND, 1.05), (PTP_VERTEX_NEAR_BLEND, 1.05), ("zigzag", 1.15)])
def test_a_sharp_blend_or_short_knot_interval_costs_time_locally_not_a_multiple_of_the_stopped_sequence(
        model, planner, program, worst):
    # a 6 mm blend's jerk ratio of 1590 in the first round slowed 20 mm of path to 2.5 % of its speed (3.97 s
    # against 1.93 s stopped at every junction); a PTP vertex 0.25 mrad from a blend's end made a knot interval
    # whose narrow jerk peak (119x) the final uniform stretch paid for on the whole motion (16.7 s against 3.3 s).
    # Then the rounds still tightened the whole path span the window drew from at full speed: 2.35 s against
    # 1.93 s, 3.68 s against 3.33 s, and the zig-zag 2.55 s against 1.52 s stopped; the span at the reduced
    # speed: 1.88, 3.31 and 1.64 s
    q0, rows = _zigzag(model) if program == "zigzag" else program
    blended = planner.plan(_program(q0, rows))
    stopped = planner.plan(_program(q0, [row[:3] + (0.0,) for row in rows]))
    assert_guarantees(model, blended)
    assert blended.duration <= worst * stopped.duration


@pytest.mark.parametrize("radius", [0.005, 0.01, 0.05])
def test_a_blend_is_sampled_densest_where_it_curves_so_its_ik_needs_no_refinement(model, radius):
    # (a short blend's 32 uniform segments are dense enough; a long one's samples crowd where it curves)
    # sampled uniformly, the IK of a blend needed 12 refining insertions on average (a second IK round and
    # checks); the samples now keep each chord's sagitta within SAGITTA_FRACTION of the 0.01 mm tolerance
    first = line_waypoints(offset(model, [0, 0, 0]), offset(model, [0, 0.15, 0]), 0.002)
    second = line_waypoints(offset(model, [0, 0.15, 0]), offset(model, [0, 0.15, -0.15]), 0.002)
    blend = CartesianBlend.between(first, second, cut_parameter(first, radius, True),
                                   cut_parameter(second, radius, False), radius, 0.002, 0.02)
    t = blend.parameter(blend.u)
    inner = t[:-1, None] + np.diff(t)[:, None] * np.linspace(0.0, 1.0, 41)[None]
    points = bezier5(blend.control, inner.ravel()).reshape(len(t) - 1, 41, 3)
    chord = (points[:, -1:] - points[:, :1]) / np.linalg.norm(points[:, -1:] - points[:, :1], axis=2, keepdims=True)
    rel = points - points[:, :1]
    sagitta = np.linalg.norm(rel - np.sum(rel * chord, axis=2, keepdims=True) * chord, axis=2).max()
    steps = np.diff(blend.u) * blend.length
    assert sagitta <= SAGITTA_FRACTION * DEFAULT_POSITION_TOLERANCE * 1.01
    assert steps.max() <= 0.002 + 1e-12
    assert (steps.max() > 1.5 * steps.min()) == (radius == 0.05)
    jp = joint_path(model, blend, solve_ik(model, blend.poses[0], Q0))
    assert jp.inserted == 0 and jp.max_position_deviation <= DEFAULT_POSITION_TOLERANCE


def test_items_blended_with_a_slower_scaled_one_and_a_capped_speed_are_warned_about(model, planner):
    # a blended stretch is timed once, with the smallest scaling of its items: say so instead of slowing silently
    items = [lin(model, [0, 0.1, 0], 0.01, Q0), lin(model, [0, 0.1, -0.1], 0.01, speed=7.0),
             SequenceItem(MotionRequest(MotionType.LIN, None, base_M_goal=offset(model, [0, 0.0, -0.1]),
                                        velocity_scaling=0.1), 0.0)]
    plan = planner.plan(items)
    vmax = model.cartesian_limits.max_trans_vel
    assert plan.warnings == (
        f"items[1] (LIN): tcp_speed 7 m/s is above cartesian_limits.max_trans_vel {vmax:g} m/s: capped to {vmax:g} m/s",
        "items[0] (LIN), items[1] (LIN) are timed with the velocity_scaling 0.1 of items[2] (LIN): items blended "
        "together are timed as one motion, with the smallest scaling among them (a stop, blend_radius 0, between "
        "items[2] (LIN) and the items blended with it keeps theirs)")
    assert plan.guarantees.blends[1].programmed_speed == min(0.25, vmax)   # the capped speed, not 7 m/s
    assert planner.plan(square(model, 0.02)).warnings == ()


def test_a_lin_blended_into_a_lin_that_turns_back_is_a_blend_error_naming_the_item(model, planner):
    # as for two PTP: the blend would be a hairpin through rest inside the sphere
    with pytest.raises(BlendFailed, match=r"items\[1\] \(LIN\) turns back along items\[0\] \(LIN\): .*give "
                                          r"items\[0\] \(LIN\) blend_radius 0") as err:
        planner.plan([lin(model, [0, 0.1, 0], 0.02, Q0), lin(model, [0, 0.0, 0], 0.0)])
    assert err.value.item == 0
