"""Tests of the result plots (industrial_motion.viz.plots): files are written, and what is drawn
is the data given (read back from the figure's artists), in the units the axes say."""
import dataclasses

import numpy as np
import pytest
from PIL import Image

from industrial_motion.errors import InvalidInput
from industrial_motion.viz import plots

N = 6
T = np.linspace(0.0, 2.0, 401)
Q_SET = np.stack([0.3 * np.sin(T + i) for i in range(N)], axis=1)


def _png_ok(path, min_w=300, min_h=200):
    img = np.asarray(Image.open(path).convert("RGB"))
    assert img.shape[0] >= min_h and img.shape[1] >= min_w
    # not blank: a good share of non-white pixels and several colours
    assert np.mean(np.any(img < 245, axis=2)) > 0.02
    assert len(np.unique(img.reshape(-1, 3), axis=0)) > 50
    return img


def _series(name, duration, q_offset=0.0, succeeded=True, ideal_dev=None, n=N):
    """A MotionSeries with set = sin, actual = set + 1e-3 cos(3t), timed from its start."""
    from industrial_motion.viz.series import MotionSeries

    t = np.linspace(0.0, duration, int(duration * 200) + 1)
    q_set = np.stack([0.3 * np.sin(t + i) + q_offset for i in range(n)], axis=1)
    q_act = q_set + 1e-3 * np.cos(3 * t)[:, None]
    p = np.stack([0.4 + 0.1 * t, 0.05 * t, 0.3 + 0 * t], axis=1)
    dev = np.full(len(t), np.nan) if ideal_dev is None else np.full(len(t), ideal_dev)
    return MotionSeries(name, "LIN", "SUCCESSFUL" if succeeded else "PATH_TOLERANCE_VIOLATED", succeeded, duration,
                        t, q_set, p, t, q_act, q_set, q_act - q_set, p + [0, 0, 2e-4], p, np.full(len(t), 2e-4),
                        dev, dev + 2e-4 if ideal_dev is not None else dev, np.zeros(0), np.zeros((0, n)))


MOTIONS = [_series("ptp", 1.0), _series("lin", 2.0, 0.1), _series("circ", 0.5, 0.2, succeeded=False)]


def test_motion_offsets_leave_out_the_idle_time_and_keep_each_motion_whole():
    offsets, gap = plots.motion_offsets(MOTIONS)
    np.testing.assert_allclose(offsets, [0.0, 1.0 + gap, 3.0 + 2 * gap])
    assert gap == pytest.approx(plots.GAP_FRACTION * 3.5)


def test_joint_tracking_plot_draws_each_motion_at_its_offset_in_degrees(tmp_path):
    fig = plots.joint_tracking_figure(MOTIONS, [f"joint_{i + 1}" for i in range(N)], tolerance=0.1)
    offsets, _ = plots.motion_offsets(MOTIONS)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == N
    for i, ax in enumerate(visible):
        lines = ax.get_lines()
        assert len(lines) == 2 * len(MOTIONS)
        for k, m in enumerate(MOTIONS):
            set_line, act_line = lines[2 * k], lines[2 * k + 1]
            np.testing.assert_allclose(set_line.get_xdata(), offsets[k] + m.t_set)
            np.testing.assert_allclose(set_line.get_ydata(), np.degrees(m.q_set[:, i]))
            np.testing.assert_allclose(act_line.get_ydata(), np.degrees(m.q_actual[:, i]))
        assert ax.get_title() == f"joint_{i + 1}"
    assert "tolerance 5.73°: PASS" in fig._suptitle.get_text()
    # the failed motion's label is drawn in red and names the result
    labels = [t for t in visible[0].texts if "circ" in t.get_text()]
    assert labels and "PATH_TOLERANCE_VIOLATED" in labels[0].get_text()
    _png_ok(plots.plot_joint_tracking(MOTIONS, str(tmp_path / "a" / "joints.png"), dpi=60))


def test_joint_tracking_marks_fail_when_the_following_error_exceeds_the_tolerance():
    fig = plots.joint_tracking_figure(MOTIONS, tolerance=1e-4)
    assert fig._suptitle.get_text().endswith("FAIL")


def test_tcp_path_plot_draws_ideal_set_actual_and_the_magnified_deviation(tmp_path):
    motions = [_series("lin", 1.0, ideal_dev=5e-6), _series("circ", 1.0, ideal_dev=5e-6)]
    ideal = [("ideal line (lin)", motions[0].p_set), ("ideal arc (circ)", motions[1].p_set)]
    fig = plots.tcp_path_figure(motions, ideal, planned_tolerance=1e-5, executed_tolerance=1e-3)
    ax3d, ax_dev = fig.axes[:2]
    lines3d = ax3d.get_lines()
    assert lines3d[0].get_linewidth() > lines3d[2].get_linewidth()      # the ideal is the wide line under set
    xs, ys, zs = lines3d[2].get_data_3d()
    np.testing.assert_allclose(np.stack([xs, ys, zs], 1), motions[0].p_set * 1e3)
    dev = [ln for ln in ax_dev.get_lines() if len(ln.get_xdata()) == len(motions[0].t)]
    np.testing.assert_allclose(dev[0].get_ydata(), 5.0)       # µm: set deviation
    np.testing.assert_allclose(dev[1].get_ydata(), 205.0)     # µm: actual deviation
    title = ax_dev.get_title()
    assert "set max 5.0 µm ≤ 10 µm: PASS" in title and "actual max 205.0 µm ≤ 1000 µm: PASS" in title
    _png_ok(plots.plot_tcp_path(motions, str(tmp_path / "tcp.png"), ideal, dpi=60))


def _poly_derivatives(coeffs, t):
    """v, a, j of sum c_k t^k per joint."""
    c = np.asarray(coeffs, dtype=float)
    p = np.polynomial.polynomial
    return tuple(np.stack([p.polyval(t, p.polyder(ci, d)) for ci in c], 1) for d in (1, 2, 3))


def test_interpolation_comparison_draws_each_method_per_joint_and_quantity(tmp_path):
    quintic = _poly_derivatives([[0, 0, 0, 10, -15, 6]] * N, T / 2.0)
    cubic = _poly_derivatives([[0, 0, 3, -2]] * N, T / 2.0)
    methods = {"quintic": (T,) + quintic, "cubic": (T,) + cubic}
    fig = plots.interpolation_comparison_figure(methods, waypoint_times=[0.0, 1.0, 2.0], joints=[0, 2])
    axes = np.array(fig.axes).reshape(3, 2)
    for row in range(3):
        for col, joint in enumerate((0, 2)):
            lines = [ln for ln in axes[row, col].get_lines() if len(ln.get_xdata()) == len(T)]
            assert len(lines) == 2
            np.testing.assert_allclose(lines[0].get_ydata(), quintic[row][:, joint])
            np.testing.assert_allclose(lines[1].get_ydata(), cubic[row][:, joint])
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[0].startswith("quintic (peak |jerk| 60") and labels[1].startswith("cubic (peak |jerk| 12")
    _png_ok(plots.plot_interpolation_comparison(methods, str(tmp_path / "smooth.png"), joints=[0, 1], dpi=60))


def test_interpolation_comparison_draws_impulses_for_linear_and_the_jerk_limit():
    quintic = _poly_derivatives([[0, 0, 0, 10, -15, 6]] * N, T / 2.0)
    linear_v = np.where(T < 1.0, 0.5, 1.0)[:, None] * np.ones(N)
    methods = {"quintic": (T,) + quintic, "linear": (T, linear_v, None, None)}
    jumps = np.array([[0.5] * N, [0.5] * N, [-1.0] * N])
    fig = plots.interpolation_comparison_figure(methods, joints=[0], impulses={"linear": ([0.0, 1.0, 2.0], jumps)},
                                                max_jerk=np.full(N, 100.0))
    axes = np.array(fig.axes).reshape(3, 1)
    # no zero line for the linear acceleration: one arrow per knot instead, pointing the jump's way
    assert len([ln for ln in axes[1, 0].get_lines() if len(ln.get_xdata()) == len(T)]) == 1
    arrows = [a for a in axes[1, 0].texts if hasattr(a, "arrow_patch")]
    assert len(arrows) == 3 and arrows[2].xy[1] < 0 < arrows[0].xy[1]
    limits = [ln.get_ydata()[0] for ln in axes[2, 0].get_lines() if len(ln.get_xdata()) == 2]
    assert sorted(limits) == [-100.0, 100.0]
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[0].startswith("quintic (peak |jerk| 60") and labels[0].endswith("PASS)")
    assert "impulses" in labels[1]


def test_each_jerk_panel_states_its_own_joints_limit_and_the_legend_judges_each_joint_against_its_own():
    # quintic jerk 60 rad/s^3 on every joint (see above): within joint 2's 100, over joint 0's 50
    quintic = _poly_derivatives([[0, 0, 0, 10, -15, 6]] * N, T / 2.0)
    limits = np.array([50.0, 75.0, 100.0] + [200.0] * (N - 3))
    fig = plots.interpolation_comparison_figure({"quintic": (T,) + quintic}, joints=[0, 2], max_jerk=limits)
    axes = np.array(fig.axes).reshape(3, 2)
    for col, joint in enumerate((0, 2)):
        dashed = sorted(ln.get_ydata()[0] for ln in axes[2, col].get_lines() if len(ln.get_xdata()) == 2)
        assert dashed == [-limits[joint], limits[joint]]
        written = [t.get_text() for t in axes[2, col].texts if not hasattr(t, "arrow_patch")]
        assert written == [f"limit ±{limits[joint]:.1f} rad/s³"]
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert labels[0].endswith("peak / limit 1.20: FAIL)")          # 60 / 50 on joint 0
    assert not any("±50" in label or "±100" in label for label in labels)   # no one limit for every panel
    fig = plots.interpolation_comparison_figure({"quintic": (T,) + quintic}, joints=[2], max_jerk=limits)
    assert [t.get_text() for t in fig.legends[0].get_texts()][0].endswith("peak / limit 0.60: PASS)")


def test_tracking_error_plot_shows_joint_error_in_mdeg_and_tcp_error_in_mm_with_marks(tmp_path):
    fig = plots.tracking_error_figure(MOTIONS, following_tolerance=0.1, tcp_tolerance=1e-3)
    offsets, _ = plots.motion_offsets(MOTIONS)
    first = fig.axes[0].get_lines()[0]
    np.testing.assert_allclose(first.get_xdata(), offsets[0] + MOTIONS[0].t)
    np.testing.assert_allclose(first.get_ydata(), np.degrees(MOTIONS[0].following_error[:, 0]) * 1e3)
    np.testing.assert_allclose(fig.axes[1].get_lines()[0].get_ydata(), MOTIONS[0].tcp_error * 1e3)
    assert fig.axes[0].get_title().endswith("PASS") and fig.axes[1].get_title().endswith("PASS")
    fig = plots.tracking_error_figure(MOTIONS, tcp_tolerance=1e-4)
    assert fig.axes[1].get_title().endswith("FAIL")
    _png_ok(plots.plot_tracking_error(MOTIONS, str(tmp_path / "err.png"), dpi=60))


def test_tracking_error_plot_judges_the_tcp_of_lin_and_circ_and_shows_a_ptps_as_not_judged():
    ptp = dataclasses.replace(MOTIONS[0], motion_type="PTP", tcp_error=np.full(len(MOTIONS[0].t), 9e-3))
    fig = plots.tracking_error_figure([ptp, MOTIONS[1]], tcp_tolerance=1e-3)
    lines = fig.axes[1].get_lines()
    assert [ln.get_linestyle() for ln in lines] == [":", "-"]              # the PTP's dotted, the LIN's solid
    labels = [t.get_text() for t in fig.axes[1].get_legend().get_texts()]
    assert labels == ["TCP, PTP: not judged (max 9.000 mm)", "TCP, LIN / CIRC (max 0.200 mm)"]
    assert fig.axes[1].get_title() == "TCP tracking error of LIN / CIRC: max 0.2 mm, tolerance 1 mm: PASS"


def test_cycle_histogram_counts_every_cycle_and_reports_statistics(tmp_path):
    rng = np.random.default_rng(3)
    periods = 1e-3 + rng.normal(0.0, 5e-6, 5000)
    periods[100] = 1.4e-3
    stats = plots.cycle_statistics(periods)
    assert stats["count"] == 5000 and stats["max"] == pytest.approx(1.4e-3)
    fig = plots.cycle_histogram_figure(periods, 1e-3)
    counts = sum(p.get_height() for p in fig.axes[0].patches)
    assert counts == 5000
    text = fig.axes[0].texts[0].get_text()
    assert "max" in text and "1400.00" in text
    assert fig.axes[0].get_title().endswith("0 deadline misses (counted)")
    _png_ok(plots.plot_cycle_histogram(periods, 1e-3, str(tmp_path / "cycle.png"), dpi=60))


def test_cycle_histogram_counts_deadline_misses_and_judges_only_the_longest_period_against_the_bus_timeout():
    periods = np.full(1000, 1e-3)
    periods[[10, 20]] = 2.5e-3, 0.15                    # two deadline misses, a 150 ms host stall: survived
    title = plots.cycle_histogram_figure(periods, 1e-3, bus_timeout=0.2).axes[0].get_title()
    assert "2 deadline misses (counted)" in title and title.endswith("longest period 150 ms, bus timeout 200 ms: PASS")
    periods[30] = 0.25                                  # longer than the bus timeout: the bus was down
    title = plots.cycle_histogram_figure(periods, 1e-3, bus_timeout=0.2).axes[0].get_title()
    assert title.endswith("longest period 250 ms, bus timeout 200 ms: FAIL")


def test_bad_inputs_are_rejected_naming_the_field():
    with pytest.raises(InvalidInput, match="nothing to plot"):
        plots.joint_tracking_figure([dataclasses.replace(MOTIONS[0], t=np.zeros(0))])
    with pytest.raises(InvalidInput, match="ideal_paths"):
        plots.tcp_path_figure(MOTIONS[:1], [("ideal", np.zeros((4, 2)))])
    with pytest.raises(InvalidInput, match="linear"):
        plots.interpolation_comparison_figure({"linear": (T, Q_SET, None, None)})
    with pytest.raises(InvalidInput, match="nominal_period"):
        plots.cycle_histogram_figure(np.full(10, 1e-3), 0.0)
