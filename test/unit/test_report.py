"""viz/report: deviation, following error, cycle statistics and the report documents.

Oracles: closed-form point-to-line and point-to-circle distances written here (not the
cartesian.py curves), constructed following errors, and the PNG bytes decoded from the HTML.
"""
import base64
import re

import numpy as np
import pytest

from industrial_motion.errors import InvalidInput
from industrial_motion.model.kinematics import fk_batch
from industrial_motion.model.robot import load_robot, robot_paths
from industrial_motion.viz.report import (IdealGeometry, MotionRecord, cycle_report, load_motion_record,
                                          motion_metrics, save_motion_record)
from industrial_motion.viz.report_document import write_report

PNG_1x1 = base64.b64decode("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAYAAAAfFcSJAAAADUlEQVR42mP8z8BQDwAEhQGAhKmMIQAAAABJRU5ErkJggg==")


@pytest.fixture(scope="module")
def model():
    return load_robot(*robot_paths("irb120"))


def line_distance(p, a, b):
    d = (b - a) / np.linalg.norm(b - a)
    s = np.clip((p - a) @ d, 0, np.linalg.norm(b - a))
    return np.linalg.norm(p - (a + s[:, None] * d), axis=1)


def test_line_distance_is_the_perpendicular_offset():
    a, b = np.array([0.3, -0.2, 0.3]), np.array([0.3, 0.1, 0.3])
    g = IdealGeometry("line", a, b)
    p = np.array([[0.3, 0.0, 0.3 + 0.002], [0.3 + 0.001, -0.1, 0.3], [0.3, 0.15, 0.3]])
    np.testing.assert_allclose(g.distance(p), [0.002, 0.001, 0.05], atol=1e-12)
    assert g.describe() == "line 300.0 mm"


def test_arc_through_three_points_measures_the_radial_and_plane_offset():
    c, r = np.array([0.4, 0.0, 0.3]), 0.1
    pts = [c + r * np.array([np.cos(a), np.sin(a), 0.0]) for a in (0.0, 0.8, 1.6)]
    g = IdealGeometry("arc", pts[0], pts[2], pts[1])
    off = np.array([c + (r + 0.003) * np.array([np.cos(0.4), np.sin(0.4), 0.0]),
                    c + r * np.array([np.cos(1.0), np.sin(1.0), 0.0]) + [0, 0, 0.004]])
    np.testing.assert_allclose(g.distance(off), [0.003, 0.004], atol=1e-12)
    poly = g.polyline()
    np.testing.assert_allclose(np.linalg.norm(poly - c, axis=1), r, atol=1e-12)
    np.testing.assert_allclose(poly[[0, -1]], [pts[0], pts[2]], atol=1e-12)


def test_arc_without_interim_point_is_rejected():
    with pytest.raises(ValueError, match="interim"):
        IdealGeometry("arc", np.zeros(3), np.ones(3))


def _record(model, q, t, ideal, result_code=0, t_start=None, t_end=None):
    return MotionRecord("lin", "LIN", ideal, t - t[0], q, fk_batch(model, q)[:, :3, 3], t[0] if t_start is None
                        else t_start, t[-1] if t_end is None else t_end, result_code, "", 1, "ok", 0.01,
                        float(t[-1] - t[0]), 0.1, tuple(model.joint_names), np.zeros_like(q), np.zeros_like(q))


def test_metrics_against_independent_distance_and_a_constructed_following_error(model):
    t = 50.0 + 0.001 * np.arange(1500)
    s = np.linspace(0.0, 1.0, len(t))[:, None]
    q_set = np.array([-0.6, 0.7, 0.1, 0.0, 0.7, -0.6]) + s * np.array([0.5, -0.2, 0.15, 0.1, 0.2, 0.3])
    p_set = fk_batch(model, q_set)[:, :3, 3]
    ideal = IdealGeometry("line", p_set[0], p_set[-1])
    offset = np.array([1e-3, -2e-3, 0.5e-3, 0.0, 3e-3, -1e-3])          # rad, actual - set
    t_act = t[::2]                                                     # on set samples: interpolation exact
    q_act = q_set[::2] + offset
    m = motion_metrics(model, _record(model, q_set, t, ideal), t, q_set, t_act, q_act)
    assert m.planned_deviation_max == pytest.approx(line_distance(p_set, p_set[0], p_set[-1]).max(), abs=1e-12)
    p_act = fk_batch(model, q_act)[:, :3, 3]
    assert m.executed_deviation_max == pytest.approx(line_distance(p_act, p_set[0], p_set[-1]).max(), abs=1e-12)
    np.testing.assert_allclose(m.following_error_max, np.abs(offset), atol=1e-12)
    assert m.planned_deviation_max > 1e-3          # the joint-space straight line is not a TCP line
    assert m.executed_duration == pytest.approx(t[-1] - t[0])
    assert (m.setpoints, m.joint_states) == (len(t), len(t_act)) and m.succeeded


def test_samples_outside_the_motion_window_are_not_counted(model):
    t = 10.0 + 0.001 * np.arange(1000)
    q = np.tile(np.array([0.0, 0.3, 0.2, 0.0, 0.5, 0.0]), (len(t), 1))
    q_act = q.copy()
    q_act[:100, 1] += 0.05                                            # before the window
    rec = _record(model, q, t, IdealGeometry("none", np.zeros(3), np.zeros(3)), t_start=t[200], t_end=t[900])
    m = motion_metrics(model, rec, t, q, t, q_act)
    np.testing.assert_allclose(m.following_error_max, 0.0, atol=1e-15)
    assert np.isnan(m.planned_deviation_max) and np.isnan(m.executed_deviation_max)
    assert m.setpoints == 701


def test_rejected_or_unplanned_motions_have_no_measurements(model):
    t = 0.001 * np.arange(10)
    q = np.zeros((10, 6))
    rec = _record(model, q, t, IdealGeometry("none", np.zeros(3), np.zeros(3)), result_code=-1)
    m = motion_metrics(model, rec, t, q, t, q)
    assert np.all(np.isnan(m.following_error_max)) and np.isnan(m.executed_duration) and not m.succeeded


def test_cycle_report_statistics_come_from_the_measured_periods_and_counters_from_the_status():
    rng = np.random.default_rng(7)
    periods = rng.permutation(np.r_[np.full(990, 0.001), np.full(7, 0.0015), [0.0021, 0.0035, 0.0002]])
    c = cycle_report("ethercat", 0.001, cycle=[100, 110, 120, 1100], periods=periods, deadline_misses=[5, 5, 6, 7],
                     lost_frames=[0, 1, 1, 3], underrun_count=[1, 1, 1, 1], missing_periods=4)
    assert (c.cycles, c.lost_frames, c.underruns, c.hardware_deadline_misses) == (1000, 3, 0, 2)
    assert c.measured_periods == 1000 and c.missing_periods == 4
    # Sorted oracle: 1 short period, 990 nominal, 7 at 1.5 ms, then 2.1 and 3.5 ms.
    ordered = np.sort(periods)
    assert c.period_p50 == 0.001 and c.period_max == 0.0035
    assert c.period_p99 == pytest.approx(ordered[989] + 0.01 * (ordered[990] - ordered[989]))
    assert c.period_p999 == pytest.approx(ordered[998] + 0.001 * (ordered[999] - ordered[998]))
    assert c.period_mean == pytest.approx(periods.sum() / 1000)
    assert c.jitter_max == pytest.approx(0.0025)
    assert c.deadline_misses == 2                                          # 2.1 and 3.5 ms > 2 x 1 ms


def test_cycle_report_without_periods_reports_no_statistics_and_rejects_bad_periods():
    c = cycle_report("sim", 0.001, cycle=[0, 50], periods=[], deadline_misses=[0, 0], lost_frames=[0, 0],
                     underrun_count=[0, 0])
    assert c.measured_periods == 0 and np.isnan(c.period_p99) and c.deadline_misses == 0
    with pytest.raises(InvalidInput, match="periods"):
        cycle_report("sim", 0.001, cycle=[0], periods=[0.001, -0.001], deadline_misses=[0], lost_frames=[0],
                     underrun_count=[0])


def test_record_survives_save_and_load(model, tmp_path):
    t = 0.001 * np.arange(20)
    q = np.random.default_rng(1).normal(size=(20, 6)) * 0.1
    rec = _record(model, q, t, IdealGeometry("arc", np.zeros(3), np.array([0.2, 0, 0]), np.array([0.1, 0.1, 0])))
    back = load_motion_record(save_motion_record(str(tmp_path / "r.npz"), rec))
    np.testing.assert_array_equal(back.planned_positions, rec.planned_positions)
    np.testing.assert_array_equal(back.ideal.interim, rec.ideal.interim)
    assert (back.name, back.result_code, back.joint_names, back.t_end) == (rec.name, 0, rec.joint_names, rec.t_end)


def test_report_documents_hold_the_numbers_and_embed_the_images(model, tmp_path):
    t = 50.0 + 0.001 * np.arange(300)
    q = np.zeros((300, 6)) + np.linspace(0, 0.2, 300)[:, None] * [1, 0, 0, 0, 0, 0] + [0, 0.3, 0.2, 0, 0.5, 0]
    p = fk_batch(model, q)[:, :3, 3]
    m = motion_metrics(model, _record(model, q, t, IdealGeometry("line", p[0], p[-1])), t, q, t, q + 1e-4)
    failed = motion_metrics(model, _record(model, q, t, IdealGeometry("line", p[0], p[-1]), result_code=-4), t, q, t, q)
    png = tmp_path / "fig.png"
    png.write_bytes(PNG_1x1)
    cycles = cycle_report("sim", 0.001, cycle=[0, 1000], periods=np.r_[np.full(998, 0.001), 0.0031, 0.0002],
                          deadline_misses=[0, 0], lost_frames=[0, 0], underrun_count=[0, 0])
    md_path, html_path = write_report(str(tmp_path / "out"), [m, failed], cycles, images=[("Fig", str(png))],
                                      facts=[("hardware", "sim")], skipped=["circ"])
    md = open(md_path).read()
    assert "SUCCESSFUL (0)" in md and "PATH_TOLERANCE_VIOLATED (-4)" in md
    assert "1 of 3 motions SUCCESSFUL" in md and "circ" in md
    assert f"{m.planned_deviation_max * 1e6:.3f}" in md
    assert f"{1e-4 * 180 / np.pi * 1e3:.2f}" in md                   # following error in mdeg
    assert "](../fig.png)" in md
    assert "| measured cycle periods (hardware/cycle_periods: every exchange the loop ran, a lost frame's too) | 1000 |" in md
    assert "| period max | 3100.00 µs |" in md and "| deadline misses (period > 2 × nominal) | 1 |" in md
    html = open(html_path).read()
    data = re.findall(r"src='data:image/png;base64,([^']+)'", html)
    assert len(data) == 1 and base64.b64decode(data[0]) == PNG_1x1
    assert "fig.png" not in html                                       # self-contained


def test_tcp_tracking_is_the_error_at_the_same_instant_and_the_maximum_of_the_plotted_series(model):
    # actual lags the set by 200 ms along the same path: every actual TCP lies on the set path, so a
    # distance-to-the-path metric would say ~0, while the error at the same instant is large
    from industrial_motion.viz.series import motion_series

    t = 50.0 + 0.001 * np.arange(1500)
    s = np.linspace(0.0, 1.0, len(t))[:, None]
    q_set = np.array([-0.6, 0.7, 0.1, 0.0, 0.7, -0.6]) + s * np.array([0.5, -0.2, 0.15, 0.1, 0.2, 0.3])
    lag = 200
    q_act = np.vstack([np.repeat(q_set[:1], lag, axis=0), q_set[:-lag]])
    rec = _record(model, q_set, t, IdealGeometry("none", np.zeros(3), np.zeros(3)))
    series = motion_series(model, rec, "SUCCESSFUL", t, q_set, t, q_act)
    m = motion_metrics(model, rec, t, q_set, t, q_act, series=series)
    p_set, p_act = fk_batch(model, q_set)[:, :3, 3], fk_batch(model, q_act)[:, :3, 3]
    assert m.tcp_tracking_max == pytest.approx(np.linalg.norm(p_act - p_set, axis=1).max(), rel=1e-9)
    assert m.tcp_tracking_max > 0.01                                  # m: 200 ms behind, not 0.005 µm
    assert m.tcp_tracking_max == series.tcp_error.max()
    np.testing.assert_array_equal(m.following_error_max, np.abs(series.following_error).max(axis=0))
    np.testing.assert_allclose(m.following_error_max, np.abs(q_act - q_set).max(axis=0), atol=1e-12)


def test_peak_jerk_and_the_tolerance_checks_mark_each_number(model, tmp_path):
    from industrial_motion.viz.report import Tolerances, tolerances_for

    t = 50.0 + 0.001 * np.arange(1000)
    tau = (t - t[0]) / (t[-1] - t[0])
    q = np.zeros((1000, 6)) + [0, 0.3, 0.2, 0, 0.5, 0]
    q[:, 0] = 0.2 * tau ** 3                                           # jerk 6 * 0.2 / T^3 = 1.2 / 0.999^3
    rec = _record(model, q, t, IdealGeometry("none", np.zeros(3), np.zeros(3)))
    acc = np.zeros_like(q)
    acc[:, 0] = 1.2 * tau / (t[-1] - t[0]) ** 2                         # d2q/dt2, rad/s^2 (closed form)
    rec = MotionRecord(**{**rec.__dict__, "planned_accelerations": acc})
    m = motion_metrics(model, rec, t, q, t, q + [0.05, 0, 0, 0, 0, 0])
    assert m.peak_jerk[0] == pytest.approx(1.2 / 0.999 ** 3, rel=0.02)
    tol = tolerances_for(model, {"path_tolerance": 0.02})
    np.testing.assert_array_equal(tol.max_jerk, model.limits.max_jerk)
    checks = tol.checks(m)
    assert checks["following error"] == (pytest.approx(0.05), 0.02, False)
    assert checks["peak jerk / limit"][2] is True
    assert "planned deviation" not in checks                          # a PTP has no ideal path: no check
    cycles = cycle_report("sim", 0.001, cycle=[0, 1000], periods=np.full(1000, 0.001), deadline_misses=[0, 0],
                          lost_frames=[0, 0], underrun_count=[0, 0])
    md = open(write_report(str(tmp_path), [m], cycles, tolerances=tol)[0]).read()
    assert "FAIL: TCP tracking error" in md and "following error 0.05 rad > 0.02 rad" in md
    assert "## Tolerances" in md and "## Bus cycle: PASS" in md
    assert Tolerances().checks(m)["following error"][2] is True       # 0.05 rad < the default 0.1 rad


def _lagging_motion(model, motion_type, lag=200):
    """MotionMetrics of a SUCCESSFUL ``motion_type`` whose actual lags the set by ``lag`` ms (200 ms: TCP error
    > 10 mm, following error well inside 0.1 rad; 0: the actual is 10 µrad off the set, a few µm at the TCP)."""
    t = 50.0 + 0.001 * np.arange(1500)
    s = np.linspace(0.0, 1.0, len(t))[:, None]
    q_set = np.array([-0.6, 0.7, 0.1, 0.0, 0.7, -0.6]) + s * np.array([0.5, -0.2, 0.15, 0.1, 0.2, 0.3])
    q_act = np.vstack([np.repeat(q_set[:1], lag, axis=0), q_set[:len(t) - lag]]) if lag else q_set + 1e-5
    rec = _record(model, q_set, t, IdealGeometry("none", np.zeros(3), np.zeros(3)))
    rec = MotionRecord(**{**rec.__dict__, "name": motion_type.lower(), "motion_type": motion_type})
    return motion_metrics(model, rec, t, q_set, t, q_act)


def _quiet_cycles(**counters):
    """CycleReport of 1000 nominal 1 ms cycles, status counters overridden by ``counters`` ((2,) series)."""
    series = {"deadline_misses": [0, 0], "lost_frames": [0, 0], "underrun_count": [0, 0], **counters}
    return cycle_report("ethercat", 0.001, cycle=[0, 1000], periods=np.full(1000, 0.001), **series)


def test_a_ptp_is_judged_by_its_following_error_and_shows_its_tcp_tracking_error_as_not_judged(model, tmp_path):
    from industrial_motion.viz.report import TCP_TRACKING, Tolerances
    from industrial_motion.viz.report_document import NOT_JUDGED_MARK, motion_summary

    ptp, lin = _lagging_motion(model, "PTP"), _lagging_motion(model, "LIN")
    tol = Tolerances()
    assert ptp.tcp_tracking_max > 10 * tol.executed_deviation          # far over the 1 mm bound ...
    assert TCP_TRACKING not in tol.checks(ptp) and tol.not_judged(ptp) == (TCP_TRACKING,)
    assert tol.passed(ptp)                                             # ... but a PTP is judged by its joints
    assert tol.checks(lin)[TCP_TRACKING][2] is False and tol.not_judged(lin) == () and not tol.passed(lin)
    md = open(write_report(str(tmp_path), [ptp, lin], _quiet_cycles(), tolerances=tol)[0]).read()
    rows = {r.split(" | ")[0].lstrip("| "): r for r in md.splitlines() if r.startswith("| ptp |") or r.startswith("| lin |")}
    tracking = f"{ptp.tcp_tracking_max * 1e6:.3f}"
    assert f"| ({tracking}){NOT_JUDGED_MARK} |" in rows["ptp"] and "| PASS |" in rows["ptp"]
    assert f"| {lin.tcp_tracking_max * 1e6:.3f} |" in rows["lin"] and "FAIL: TCP tracking error" in rows["lin"]
    assert f"\n{NOT_JUDGED_MARK} Shown in parentheses, not judged: a PTP is judged by its joint following error" in md
    assert "| executed deviation from the ideal line / arc and TCP tracking error of LIN / CIRC (demo acceptance" in md
    entry = motion_summary(ptp, tol)
    assert set(entry["checks"]) == {"following error"} and entry["checks"]["following error"]["passed"] is True
    assert entry["not_judged"] == [TCP_TRACKING] and entry["passed"] is True
    assert entry["tcp_tracking_max"] == pytest.approx(ptp.tcp_tracking_max)
    entry = motion_summary(lin, tol)
    assert entry["checks"][TCP_TRACKING] == {"value": pytest.approx(lin.tcp_tracking_max), "bound": 1e-3,
                                             "passed": False}
    assert entry["not_judged"] == [] and entry["passed"] is False


def test_every_number_shown_next_to_a_pass_is_within_its_stated_bound(model, tmp_path):
    from industrial_motion.viz.report import Tolerances

    tol = Tolerances()
    metrics = [_lagging_motion(model, "PTP"), _lagging_motion(model, "LIN"), _lagging_motion(model, "CIRC", lag=0)]
    md = open(write_report(str(tmp_path), metrics, _quiet_cycles(), tolerances=tol)[0]).read()
    lines = md.splitlines()
    first = lines.index("## Motions") + 2
    last = first + next(k for k, line in enumerate(lines[first:]) if not line.startswith("|"))

    def table_cells(line):
        return [c.strip() for c in line.strip("|").split("|")]

    header, rows = table_cells(lines[first]), [table_cells(r) for r in lines[first + 2:last]]
    bounds_um = {"planned dev. [µm]": tol.planned_deviation * 1e6, "executed dev. [µm]": tol.executed_deviation * 1e6,
                 "TCP tracking error [µm]": tol.executed_deviation * 1e6}
    fe_column = next(h for h in header if h.startswith("max following error"))
    judged = 0
    for row in rows:
        cells = dict(zip(header, row))
        if cells["checks"] != "PASS":
            continue
        for column, bound in bounds_um.items():
            if re.fullmatch(r"[0-9.]+", cells[column]):          # a shown, judged number (not n/a, not "(...)†")
                assert float(cells[column]) <= bound, (cells["motion"], column, cells[column])
                judged += 1
        assert all(float(e) <= np.rad2deg(tol.following_error) * 1e3 for e in cells[fe_column].split(" / "))
    assert [r[4] for r in rows][0::2] == ["PASS", "PASS"] and rows[1][4].startswith("FAIL: TCP tracking error")
    assert judged == 1 and re.fullmatch(r"\([0-9.]+\)†", rows[0][10])   # the CIRC's tracking; the PTP's is "(...)†"


def test_the_bus_survives_host_stalls_and_fails_on_a_fault_an_underrun_or_a_gap_over_the_bus_timeout(model, tmp_path):
    from industrial_motion.viz.report import Tolerances, tolerances_for
    from industrial_motion.viz.report_document import cycle_summary

    tol = tolerances_for(model, None, {"bus_timeout": 0.2})
    assert tol.bus_timeout == 0.2 and Tolerances().bus_timeout == 0.2     # config/ethercat.yaml's default
    # deadline misses, lost frames and a 150 ms stall: counted and shown, the bus passes
    stalled = cycle_report("ethercat", 0.001, cycle=[0, 1000], periods=np.r_[np.full(997, 0.001), 0.0035, 0.15, 0.0025],
                           deadline_misses=[0, 4], lost_frames=[0, 7], underrun_count=[0, 0])
    assert stalled.deadline_misses == 3 and tol.bus_passed(stalled)
    entry = cycle_summary(stalled, tol)
    assert entry["passed"] is True and entry["verdict"] == "PASS" and entry["failures"] == []
    assert entry["checks"]["longest cycle period"] == {"value": 0.15, "bound": 0.2, "passed": True}
    assert (entry["deadline_misses"], entry["hardware_deadline_misses"], entry["lost_frames"]) == (3, 4, 7)
    md = open(write_report(str(tmp_path / "stall"), [], stalled, tolerances=tol)[0]).read()
    assert "## Bus cycle: PASS" in md and "| deadline misses (period > 2 × nominal) | 3 |" in md
    assert "| lost frames | 7 |" in md and "counted, not judged" in md
    assert "| bus: longest cycle period and longest gap without valid process data" in md and "| 200 ms |" in md
    # a fault, an underrun, a gap longer than the bus timeout: each fails the bus and says why
    faulted = cycle_report("ethercat", 0.001, cycle=[0, 1000], periods=np.full(1000, 0.001), deadline_misses=[0, 0],
                           lost_frames=[0, 0], underrun_count=[0, 0], faults=("j3_drive: FAULT 0x8611",))
    underrun = _quiet_cycles(underrun_count=[2, 5])
    down = cycle_report("ethercat", 0.001, cycle=[0, 1000], periods=np.r_[np.full(999, 0.001), 0.25],
                        deadline_misses=[0, 1], lost_frames=[0, 0], underrun_count=[0, 0])
    # every exchange on time, but 250 ms without a valid reply (the cycle counter held: lost frames)
    held = cycle_report("ethercat", 0.001, cycle=[0, 1000], periods=np.full(1250, 0.001), deadline_misses=[0, 0],
                        lost_frames=[0, 250], underrun_count=[0, 0], longest_gap=[0.002, 0.25])
    assert held.longest_gap == 0.25
    for cycles, failure in ((faulted, "faults 1 > 0"), (underrun, "setpoint underruns 3 > 0"),
                            (down, "longest cycle period 250 ms > 200 ms"),
                            (held, "longest gap without valid data 250 ms > 200 ms")):
        entry = cycle_summary(cycles, tol)
        assert entry["passed"] is False and entry["failures"] == [failure] and entry["verdict"] == "FAIL: " + failure
        md = open(write_report(str(tmp_path / "fail"), [], cycles, tolerances=tol)[0]).read()
        assert f"## Bus cycle: FAIL: {failure}" in md and f"; bus cycle: FAIL: {failure}" in md
