"""viz/sequence_report: the demo's blended sequence — programmed path, blend spans, TCP speeds, the record, the
report's entry and the speed figure's inputs.

Oracles: closed-form distances to a line / quarter circle written here, blend spans counted by hand on a
sampled L-shaped path, TCP speeds by central differences of the FK (not the Jacobian), and a constructed
run whose setpoints start a known time after the goal was sent.
"""
import dataclasses
import json

import numpy as np
import pytest
import yaml

from industrial_motion.errors import InvalidInput
from industrial_motion.model.kinematics import fk, fk_batch
from industrial_motion.model.robot import load_robot, robot_paths
from industrial_motion.planning.acm import config_dir
from industrial_motion.planning.generators import AuxMode, MotionRequest, MotionType
from industrial_motion.planning.program import program_items
from industrial_motion.planning.sequence import SequenceItem
from industrial_motion.viz.report import (MotionRecord, Tolerances, blend_check_name, cycle_report,
                                          load_motion_record, motion_metrics, save_motion_record)
from industrial_motion.viz.report_document import motion_summary, write_report
from industrial_motion.planning.cartesian import circle_through
from industrial_motion.viz.sequence_report import (SEQUENCE, SEQUENCE_WITH_PTP, BlendResult, PathSegment,
                                                   ProgrammedPath, SequenceRecord, arc_distance, blend_spans,
                                                   cycle_time_saving, first_motion_time, programmed_path,
                                                   sequence_motion_type, sequence_speeds, tcp_speed_of_joints,
                                                   tcp_speed_of_positions)
from industrial_motion.viz.series import motion_series

Q_START = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.0])


@pytest.fixture(scope="module")
def model():
    return load_robot(*robot_paths("irb120"))


def l_path(radius=0.02):
    """(0,0,0) -> (0.1,0,0) -> (0.1,0.1,0): two LINs blended with ``radius`` at the corner."""
    a, b, c = np.zeros(3), np.array([0.1, 0.0, 0.0]), np.array([0.1, 0.1, 0.0])
    return ProgrammedPath((PathSegment("line", a, b), PathSegment("line", b, c)), (radius,), ("LIN", "LIN"))


def test_the_motion_type_says_whether_the_tcp_path_is_judged():
    assert sequence_motion_type(["LIN", "circ", "LIN"]) == SEQUENCE
    assert sequence_motion_type(["LIN", "PTP"]) == SEQUENCE_WITH_PTP
    with pytest.raises(InvalidInput, match="item_types"):
        sequence_motion_type([])


def test_arc_distance_is_radial_on_the_arc_and_to_the_nearer_end_off_it():
    r = 0.1
    arc = circle_through(np.array([r, 0, 0]), np.array([r, r, 0]) / np.sqrt(2), np.array([0, r, 0]))  # quarter
    pts = np.array([[0.2, 0.0, 0.0], [0.15, 0.15, 0.03], [-0.1, 0.0, 0.0], [0.0, -0.05, 0.0]])
    expected = [0.1, np.hypot(0.03, np.hypot(0.15, 0.15) - r), np.hypot(0.1, 0.1),   # (-0.1,0,0): end (0, r, 0)
                np.hypot(0.1, 0.05)]                                                 # (0,-0.05,0): end (r, 0, 0)
    np.testing.assert_allclose(arc_distance(arc, pts), expected, atol=1e-12)
    assert arc.distance(pts[2:3])[0] == pytest.approx(0.0, abs=1e-12)   # the full circle would say 0


def test_the_programmed_path_distance_leaves_the_blend_spheres_out():
    path = l_path(0.02)
    pts = np.array([[0.05, 0.003, 0.0], [0.095, 0.001, 0.0], [0.103, 0.06, 0.0], [0.05, 0.0, -0.004]])
    d = path.distance(pts)
    np.testing.assert_allclose(d[[0, 2, 3]], [0.003, 0.003, 0.004], atol=1e-12)
    assert np.isnan(d[1])                                     # 5.1 mm from the corner: inside the 20 mm sphere
    stopped = dataclasses.replace(path, radii=(0.0,))
    assert stopped.distance(pts[1:2])[0] == pytest.approx(0.001, abs=1e-12)
    with_ptp = ProgrammedPath((path.segments[0], PathSegment("none", path.segments[1].start, path.segments[1].goal)),
                              (0.0,), ("LIN", "PTP"))
    assert np.all(np.isnan(with_ptp.distance(pts)))
    assert path.describe() == "2 items (LIN, LIN), blends 20 mm"
    np.testing.assert_array_equal(path.junctions, [[0.1, 0.0, 0.0]])


def test_a_programmed_path_names_its_bad_fields():
    a, b = np.zeros(3), np.ones(3)
    with pytest.raises(InvalidInput, match="radii"):
        ProgrammedPath((PathSegment("line", a, b),), (0.01,), ("LIN",))
    with pytest.raises(InvalidInput, match="radii"):
        ProgrammedPath((PathSegment("line", a, b), PathSegment("line", b, a)), (-0.01,), ("LIN", "LIN"))
    with pytest.raises(InvalidInput, match="interim"):
        PathSegment("arc", a, b)
    with pytest.raises(InvalidInput, match="kind"):
        PathSegment("spline", a, b)


def test_the_programmed_path_of_the_rectangle_program_follows_its_offsets(model):
    with open(f"{config_dir()}/programs/rectangle_circ.yaml") as f:
        program = yaml.safe_load(f)
    path = programmed_path(model, program_items(program, model))
    p0 = fk(model, Q_START)[:3, 3]
    offsets = np.cumsum([i["offset"] for i in program["items"]], axis=0)
    np.testing.assert_allclose([s.goal for s in path.segments], p0 + offsets, atol=1e-12)
    np.testing.assert_allclose(path.segments[2].interim, p0 + offsets[1] + [-0.04, -0.075, 0.0], atol=1e-12)
    assert path.item_types == ("LIN", "LIN", "CIRC", "LIN") and path.radii == (0.02, 0.02, 0.02)


def test_a_centre_circ_gets_the_arc_midpoint_as_its_interim(model):
    p0 = fk(model, Q_START)
    goal, centre = p0.copy(), p0[:3, 3] + [0.0, 0.05, 0.0]
    goal[:3, 3] = centre + [0.05, 0.0, 0.0]                   # quarter circle: the start is -y of the centre, the goal +x
    req = MotionRequest(MotionType.CIRC, Q_START, base_M_goal=goal, aux_point=centre, aux_mode=AuxMode.CENTER)
    (seg,) = programmed_path(model, [SequenceItem(req, 0.0)]).segments
    np.testing.assert_allclose(np.linalg.norm(seg.interim - centre), 0.05, atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(seg.interim - seg.start), np.linalg.norm(seg.interim - seg.goal),
                               atol=1e-12)
    with pytest.raises(InvalidInput, match="start_position"):
        programmed_path(model, [SequenceItem(dataclasses.replace(req, start_position=None), 0.0)])


def test_blend_spans_are_the_runs_of_samples_inside_each_sphere_counted_by_hand():
    xs = [[0.01 * i, 0.0, 0.0] for i in range(11)] + [[0.1, 0.01 * i, 0.0] for i in range(1, 11)]
    t = np.arange(len(xs), dtype=float)                       # s, one sample per second
    # within 25 mm of (0.1, 0, 0): x = 0.08, 0.09, 0.10 (samples 8-10) and y = 0.01, 0.02 (samples 11, 12)
    assert blend_spans(t, xs, [[0.1, 0.0, 0.0]], [0.025]) == [(8.0, 12.0)]
    assert blend_spans(t, xs, [[0.1, 0.0, 0.0]], [0.0]) == []
    back = xs + xs[::-1]                                      # the path comes back: only the first visit counts
    assert blend_spans(np.arange(len(back), dtype=float), back, [[0.1, 0.0, 0.0]], [0.025]) == [(8.0, 12.0)]
    with pytest.raises(InvalidInput, match="radii"):
        blend_spans(t, xs, [[0.1, 0.0, 0.0]], [0.02, 0.02])


def test_tcp_speed_of_positions_is_the_difference_quotient_and_drops_repeated_stamps():
    t = np.array([0.0, 0.01, 0.01, 0.02, 0.03, 0.05])
    p = np.zeros((6, 3))
    p[:, 1] = 0.2 * t                                         # 0.2 m/s along y
    t_out, v = tcp_speed_of_positions(t, p)
    np.testing.assert_array_equal(t_out, [0.0, 0.01, 0.02, 0.03, 0.05])
    np.testing.assert_allclose(v, 0.2, rtol=1e-12)
    with pytest.raises(InvalidInput, match="decrease"):
        tcp_speed_of_positions(t[::-1], p)
    with pytest.raises(InvalidInput, match="tcp_positions"):
        tcp_speed_of_positions(t, p[:3])


def test_tcp_speed_of_joints_matches_central_differences_of_the_fk(model):
    rng = np.random.default_rng(4)
    q = Q_START + rng.uniform(-0.3, 0.3, (5, 6))
    qd = rng.uniform(-0.5, 0.5, (5, 6))
    h = 1e-6
    oracle = np.linalg.norm(fk_batch(model, q + h * qd)[:, :3, 3] - fk_batch(model, q - h * qd)[:, :3, 3], axis=1) / (2 * h)
    np.testing.assert_allclose(tcp_speed_of_joints(model, q, qd), oracle, rtol=1e-6)
    with pytest.raises(InvalidInput, match="velocities"):
        tcp_speed_of_joints(model, q, qd[:, :3])


def test_first_motion_time_is_the_last_sample_at_the_start():
    q = np.zeros((6, 2))
    q[3:, 1] = [1e-3, 2e-3, 3e-3]
    assert first_motion_time(np.arange(6) * 0.5, q) == 1.0
    assert np.isnan(first_motion_time(np.arange(6) * 0.5, np.zeros((6, 2))))


def _plan(model, duration, stroke, delay=0.0, period=0.001):
    """A smooth joint-1 stroke (rad) over ``duration`` s after ``delay`` s at rest: (t, q, qd)."""
    t = np.arange(0.0, delay + duration + 1e-9, period)
    s = np.clip((t - delay) / duration, 0.0, 1.0)
    q = np.tile(Q_START, (len(t), 1))
    q[:, 0] += stroke * (1 - np.cos(np.pi * s)) / 2
    qd = np.zeros_like(q)
    qd[:, 0] = np.where((t >= delay) & (t <= delay + duration), stroke * np.pi / (2 * duration) * np.sin(np.pi * s), 0)
    return t, q, qd


def _sequence_record(model, t_start=100.0, delay=0.4):
    """A 'sequence' of one joint-1 stroke, its stopped plan 0.2 s longer; the run sends the goal at ``t_start``
    and the setpoints start moving ``delay`` s later (the measured positions are the setpoints)."""
    t, q, qd = _plan(model, 1.0, 0.3)
    ts, qs, qds = _plan(model, 1.2, 0.3)
    p = fk_batch(model, q)[:, :3, 3]
    k = len(p) // 4                                           # joint 1 turns the TCP on a circle about the base z
    path = ProgrammedPath((PathSegment("arc", p[0], p[2 * k], p[k]), PathSegment("arc", p[2 * k], p[-1], p[3 * k])),
                          (0.01,), ("CIRC", "CIRC"))
    seq = SequenceRecord(ts, qs, qds, float(ts[-1]), (BlendResult(0.01, 0.00999, 0.08, 0.1),), 2e-9)
    record = MotionRecord("sequence", SEQUENCE, path, t, q, p, t_start, t_start + delay + 1.1, 0, "", 1, "ok", 0.2,
                          float(t[-1]), 0.1, tuple(model.joint_names), qd, np.gradient(qd, t, axis=0), seq)
    t_run, q_run, _ = _plan(model, 1.0, 0.3, delay=delay)
    return record, t_start + t_run, q_run


def test_the_speed_figure_inputs_line_up_the_measured_run_with_the_plan(model):
    record, t_run, q_run = _sequence_record(model)
    series = motion_series(model, record, "SUCCESSFUL", t_run, q_run, t_run[::4], q_run[::4])
    speeds = sequence_speeds(model, record, series)
    tcp = fk_batch(model, record.planned_positions)[:, :3, 3]
    oracle = np.r_[0.0, np.linalg.norm(tcp[2:] - tcp[:-2], axis=1) / 0.002, 0.0]   # central differences of FK
    np.testing.assert_allclose(speeds.speed_blended, oracle, atol=2e-4)
    assert speeds.t_stopped[-1] == pytest.approx(1.2)
    # the measured run starts 0.4 s after the goal: shifted onto the plan, its peak is the plan's at 0.5 s
    assert speeds.t_measured[np.argmax(speeds.speed_measured)] == pytest.approx(0.5, abs=0.005)
    assert speeds.t_measured[0] >= -0.25 and speeds.t_measured[-1] <= 1.25      # not all the 0.4 s wait before it
    np.testing.assert_allclose(np.interp(speeds.t_measured, record.planned_times, oracle)[5:-5],
                               speeds.speed_measured[5:-5], atol=5e-3 * oracle.max())   # differences over 8 ms
    inside = np.flatnonzero(np.linalg.norm(tcp - record.ideal.junctions[0], axis=1) < 0.01)
    assert speeds.spans == ((record.planned_times[inside[0]], record.planned_times[inside[-1]]),)
    assert speeds.programmed_speed == 0.1
    unexecuted = dataclasses.replace(record, result_code=None)
    assert len(sequence_speeds(model, unexecuted, motion_series(model, unexecuted, "NOT_EXECUTED", t_run, q_run,
                                                                t_run, q_run)).t_measured) == 0
    with pytest.raises(InvalidInput, match="no sequence"):
        sequence_speeds(model, dataclasses.replace(record, sequence=None), series)


def test_a_sequence_record_survives_save_and_load(model, tmp_path):
    record, _, _ = _sequence_record(model)
    back = load_motion_record(save_motion_record(str(tmp_path / "5_sequence.npz"), record))
    assert back.ideal.as_json() == record.ideal.as_json()
    np.testing.assert_array_equal(back.sequence.stopped_positions, record.sequence.stopped_positions)
    assert back.sequence.blends == record.sequence.blends and back.sequence.stopped_duration == pytest.approx(1.2)
    assert back.motion_type == SEQUENCE


def test_the_sequence_is_judged_like_a_lin_and_each_blend_within_its_radius(model, tmp_path):
    record, t_run, q_run = _sequence_record(model)
    m = motion_metrics(model, record, t_run, q_run, t_run, q_run + 1e-5)
    checks = Tolerances().checks(m)
    assert {"planned deviation", "executed deviation", "TCP tracking error", blend_check_name(1)} <= set(checks)
    assert checks[blend_check_name(1)] == (0.00999, 0.01, True) and Tolerances().not_judged(m) == ()
    wide = dataclasses.replace(m, blends=(BlendResult(0.01, 0.0101, 0.08, 0.1),))
    assert checks["planned deviation"][0] < 1e-9 and checks["executed deviation"][0] < 1e-4
    assert not Tolerances().passed(wide) and Tolerances().passed(m)
    summary = json.loads(json.dumps(motion_summary(m, Tolerances())))
    seq = summary["sequence"]
    assert seq["planned_duration_stopped"] - seq["planned_duration_blended"] == pytest.approx(0.2)
    assert seq["cycle_time_saved_fraction"] == pytest.approx(0.2 / 1.2)
    assert seq["blends"][0]["speed_ratio"] == pytest.approx(0.8) and seq["blends"][0]["inside_sphere"]
    cycles = cycle_report("sim", 0.001, cycle=[0, 10], periods=np.full(10, 0.001), deadline_misses=[0, 0],
                          lost_frames=[0, 0], underrun_count=[0, 0])
    md = open(write_report(str(tmp_path), [m], cycles)[0]).read()
    assert "## Blended sequence: sequence (2 items (CIRC, CIRC), blends 10 mm)" in md
    assert "| 1 | 10.0 | 9.990 | 0.9990 | PASS | 80.0 | 100.0 | 0.800 |" in md
    assert "the blends save 0.200 s (16.7 %)" in md


def test_cycle_time_saving_is_stopped_minus_blended():
    assert cycle_time_saving(5.0, 6.0) == (pytest.approx(1.0), pytest.approx(1 / 6))
    assert all(np.isnan(cycle_time_saving(5.0, float("nan"))))


def test_the_figure_draws_the_measured_speed_in_mm_per_s_and_names_bad_arrays(model, tmp_path):
    from industrial_motion.viz.sequence_plot import MEASURED_LABEL, plot_sequence_speeds, sequence_speed_figure

    record, t_run, q_run = _sequence_record(model)
    speeds = sequence_speeds(model, record, motion_series(model, record, "SUCCESSFUL", t_run, q_run, t_run, q_run))
    fig = sequence_speed_figure(speeds.t_blended, speeds.speed_blended, speeds.t_stopped, speeds.speed_stopped,
                                speeds.spans, speeds.programmed_speed, t_measured=speeds.t_measured,
                                speed_measured=speeds.speed_measured)
    lines = {line.get_label(): line for line in fig.axes[0].get_lines()}
    t, v = lines[MEASURED_LABEL].get_data()
    np.testing.assert_allclose(v, speeds.speed_measured * 1e3)
    np.testing.assert_allclose(lines["programmed speed"].get_ydata(), 100.0)
    assert len(fig.axes[0].patches) == 1                                  # the one blend, shaded
    with pytest.raises(InvalidInput, match="speed_measured"):
        sequence_speed_figure(speeds.t_blended, speeds.speed_blended, speeds.t_stopped, speeds.speed_stopped,
                              t_measured=speeds.t_measured, speed_measured=speeds.speed_measured[:-1])
    png = plot_sequence_speeds(speeds, str(tmp_path / "sequence_speed.png"))
    assert (tmp_path / "sequence_speed.png").stat().st_size > 10000 and png.endswith("sequence_speed.png")


def test_blend_spans_from_the_junction_spheres_are_the_planner_s_blend_pieces(model):
    from industrial_motion.planning.collision import CollisionScene
    from industrial_motion.planning.sequence import SequencePlanner
    from industrial_motion.viz import sequence_plot

    with open(f"{config_dir()}/programs/rectangle_circ.yaml") as f:
        items = program_items(yaml.safe_load(f), model)
    plan = SequencePlanner(model, CollisionScene(model)).plan(items)
    path = programmed_path(model, items)
    spans = blend_spans(plan.trajectory.times, plan.tcp_poses[:, :3, 3], path.junctions, path.radii)
    pieces = sequence_plot.blend_spans(plan)                     # from the planner's piece of each sample
    assert len(spans) == len(pieces) == 3
    np.testing.assert_allclose(spans, pieces, atol=0.0021)      # s: a sample or two at each sphere's boundary
