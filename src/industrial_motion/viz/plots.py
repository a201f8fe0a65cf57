"""Result plots of a motion experiment (matplotlib, Agg canvas, PNG files).

Each plot has a ``*_figure`` function that builds a :class:`matplotlib.figure.Figure` from numpy
arrays or :class:`industrial_motion.viz.series.MotionSeries` (so tests can read back what was drawn) and a ``plot_*`` function that writes it to a
PNG file (``dpi`` keyword, default DPI) and returns the file name. Figures are made with the
object-oriented API on an Agg canvas, never through pyplot's global state, so this works headless
and from any thread.

Inputs are SI (rad, m, s); the plots show degrees, millimetres and microseconds where those read
better, and say so on the axes. Time axes show the motions side by side, each in its own time,
without the idle time between them (:func:`motion_offsets`). Every figure names its tolerance and
marks PASS or FAIL in its title.

- :func:`plot_joint_tracking`: joint angles, set vs. actual (paper Fig. 8a).
- :func:`plot_tcp_path`: TCP path, set vs. actual in 3D with the ideal line / arc (paper Fig. 8b).
- :func:`plot_interpolation_comparison`: velocity, acceleration and jerk of several interpolations
  of the same waypoints (quintic vs. cubic vs. linear: the paper's smoothness claim, §III).
- :func:`plot_tracking_error`: joint following error and TCP tracking error over time.
- :func:`plot_cycle_histogram`: bus cycle period histogram with its statistics.
"""
from __future__ import annotations

import os
from typing import Sequence

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from industrial_motion.errors import InvalidInput

DPI = 130                      # dots per inch of the PNG files
SET_COLOR = "#1f5fbf"          # planned / set values
ACTUAL_COLOR = "#e8590c"       # executed / actual values (ABB-like orange)
IDEAL_COLOR = "#2b2b2b"        # ideal geometric line / arc
METHOD_COLORS = ("#1f5fbf", "#e8590c", "#2f9e44", "#7048e8", "#c2255c")
RAD_TO_DEG = 180.0 / np.pi
M_TO_MM = 1e3
S_TO_US = 1e6
S_TO_MS = 1e3


def _figure(width_in, height_in):
    fig = Figure(figsize=(width_in, height_in), dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _save(fig, filename, dpi=DPI):
    directory = os.path.dirname(os.path.abspath(filename))
    os.makedirs(directory, exist_ok=True)
    fig.savefig(filename, dpi=dpi)
    return filename


def _array(name, value, ndim, width=None):
    a = np.asarray(value, dtype=float)
    if a.ndim != ndim or (width is not None and a.shape[-1] != width):
        want = "(M,)" if ndim == 1 else f"(M, {width if width is not None else 'n'})"
        raise InvalidInput(f"{name} must have shape {want}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise InvalidInput(f"{name} contains NaN or inf")
    return a


def _same_length(name_t, t, name_x, x):
    if len(t) != len(x):
        raise InvalidInput(f"{name_x} has {len(x)} rows but {name_t} has {len(t)} samples")


def _joint_labels(joint_names, n):
    if joint_names is None:
        return [f"joint {i + 1}" for i in range(n)]
    if len(joint_names) != n:
        raise InvalidInput(f"joint_names has {len(joint_names)} names for {n} joints")
    return list(joint_names)


FAIL_COLOR = "#c92a2a"
GAP_FRACTION = 0.03            # width of the removed idle time between two motions, fraction of the total


def _grid_shape(n):
    cols = 3 if n > 4 else min(n, 2)
    return int(np.ceil(n / cols)), cols


def _mark(passed):
    return "PASS" if passed else "FAIL"


def motion_offsets(motions):
    """x offset (s) of each motion on a time axis that leaves out the idle time between motions.

    Motion k is drawn at ``offset[k] + t`` (t from its own start); consecutive motions are separated by
    a gap of GAP_FRACTION of the summed durations (the removed idle time, hatched on the axes)."""
    durations = np.array([max(m.duration, 1e-3) for m in motions])
    gap = GAP_FRACTION * max(durations.sum(), 1e-3)
    return np.concatenate([[0.0], np.cumsum(durations + gap)[:-1]]), gap


def _nice_step(span, ticks):
    raw = span / max(ticks, 1)
    mag = 10.0 ** np.floor(np.log10(raw))
    return mag * min((1, 2, 2.5, 5, 10), key=lambda f: abs(f * mag - raw))


def _motion_axis(ax, motions, offsets, gap, label=True, tick_axis=True):
    """Ticks in each motion's own time, hatched gaps, and (``label``) numbered motion names at the top,
    staggered in two rows where a name is wider than its motion, red with FAILED for a failed one."""
    total = offsets[-1] + max(motions[-1].duration, 1e-3)
    step = _nice_step(total, 10)
    ticks, names = [], []
    for m, off in zip(motions, offsets):
        local = np.arange(0.0, max(m.duration, 1e-3) - 0.3 * step, step)
        ticks += list(off + local)
        names += [f"{x:g}" for x in local]
        ax.axvspan(off + m.duration, off + m.duration + gap, facecolor="#f1f3f5", hatch="///", edgecolor="#ced4da",
                   lw=0, zorder=0)
    if tick_axis:
        ax.set_xticks(ticks)
        ax.set_xticklabels(names, fontsize=7)
    ax.set_xlim(-0.5 * gap, total + 0.5 * gap)
    if not label:
        return
    row = 0
    for k, (m, off) in enumerate(zip(motions, offsets)):
        text = f"{k + 1}. {m.name}" + ("" if m.succeeded else f" ({m.result})")
        wide = len(text) * 0.0065 * total > m.duration   # about 0.65 % of the axis per character at 7 pt
        row = (row + 1) % 2 if wide else 0
        ax.text(off + 0.5 * m.duration, 1.01 + 0.07 * row, text, transform=ax.get_xaxis_transform(), ha="center",
                va="bottom", fontsize=7, color="#495057" if m.succeeded else FAIL_COLOR,
                fontweight="normal" if m.succeeded else "bold")


def _motion_xlabel(ax):
    ax.set_xlabel("time within each motion [s] (idle time between motions left out, hatched)", fontsize=8)


def _check_motions(motions):
    motions = [m for m in motions if m.has_samples]
    if not motions:
        raise InvalidInput("motions has no motion with setpoints and joint_states in its window: nothing to plot")
    return motions


# --- Fig. 8a ------------------------------------------------------------------------------------
def joint_tracking_figure(motions, joint_names=None, tolerance=None, title="Joint angles: set vs. actual"):
    """Joint angles, set vs. actual, one panel per joint, the motions side by side (paper Fig. 8a).

    Parameters
    ----------
    motions : sequence of viz.series.MotionSeries (those without samples are left out)
    joint_names : n names, or None
    tolerance : rad, the following-error bound named in the title with its pass/fail mark, or None

    Returns
    -------
    Figure; panel ``i`` holds, per motion, a "set" line (q_set, degrees) then an "actual" line
    (q_actual, degrees), drawn at the motion's offset (:func:`motion_offsets`).
    """
    motions = _check_motions(motions)
    n = motions[0].q_set.shape[1]
    labels = _joint_labels(joint_names, n)
    offsets, gap = motion_offsets(motions)
    rows, cols = _grid_shape(n)
    fig = _figure(4.6 * cols, 2.7 * rows + 1.2)
    axes = fig.subplots(rows, cols, squeeze=False).ravel()
    for i in range(n):
        ax = axes[i]
        for k, (m, off) in enumerate(zip(motions, offsets)):
            ax.plot(off + m.t_set, m.q_set[:, i] * RAD_TO_DEG, color=SET_COLOR, lw=1.8, label="set" if k == 0 else None)
            ax.plot(off + m.t, m.q_actual[:, i] * RAD_TO_DEG, color=ACTUAL_COLOR, lw=1.1, ls="--",
                    label="actual (measured)" if k == 0 else None)
        _motion_axis(ax, motions, offsets, gap, label=i < cols)
        ax.set_title(labels[i], fontsize=10, pad=26)
        ax.set_ylabel("angle [deg]")
        ax.grid(True, alpha=0.35)
    for ax in axes[n:]:
        ax.set_visible(False)
    for ax in axes[(rows - 1) * cols:n]:
        _motion_xlabel(ax)
    if tolerance is not None:
        err = max(float(np.max(np.abs(m.following_error))) for m in motions)
        title += (f" — max following error {np.rad2deg(err):.3f}°, tolerance {np.rad2deg(tolerance):.2f}°: "
                  f"{_mark(err <= tolerance)}")
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    return fig


def plot_joint_tracking(motions, filename, joint_names=None, tolerance=None, title="Joint angles: set vs. actual",
                        dpi=DPI):
    """Write :func:`joint_tracking_figure` to ``filename`` (PNG); returns the filename."""
    return _save(joint_tracking_figure(motions, joint_names, tolerance, title), filename, dpi)


# --- Fig. 8b ------------------------------------------------------------------------------------
def tcp_path_figure(motions, ideal_paths, planned_tolerance=None, executed_tolerance=None,
                    title="TCP path: set vs. actual"):
    """TCP path in 3D (ideal, set, actual) and, magnified, each point's distance from the ideal path (paper Fig. 8b).

    Parameters
    ----------
    motions : MotionSeries of the LIN / CIRC motions (set_deviation / actual_deviation are drawn)
    ideal_paths : sequence of (label, (P, 3) m) polylines of the ideal line / arc, one per motion
    planned_tolerance, executed_tolerance : m, bounds for the set and the actual deviation (title, dashed lines)

    Returns
    -------
    Figure: axes 0 (3D, mm): per motion the ideal polyline (wide, light), "set" and "actual"; axes 1:
    per motion set_deviation then actual_deviation in µm over the motions' time axis.
    """
    motions = _check_motions(motions)
    ideal = [(label, _array(f"ideal_paths[{label!r}]", pts, 2, 3)) for label, pts in ideal_paths]
    fig = _figure(13.0, 6.2)
    gs = fig.add_gridspec(1, 2, width_ratios=(1.1, 1.0), left=0.02, right=0.98, bottom=0.2, top=0.86, wspace=0.18)
    _draw_tcp_positions(fig.add_subplot(gs[0], projection="3d"), motions, ideal)
    _draw_path_deviation(fig.add_subplot(gs[1]), motions, planned_tolerance, executed_tolerance)
    fig.suptitle(title)
    return fig


def _draw_tcp_positions(ax, motions, ideal):
    """3D axes of :func:`tcp_path_figure`: the ideal polylines (wide, light), set and actual TCP, in mm, equal scales."""
    for label, pts in ideal:
        pm = pts * M_TO_MM
        ax.plot(pm[:, 0], pm[:, 1], pm[:, 2], color=IDEAL_COLOR, lw=6.0, alpha=0.22, label=label)
    for k, m in enumerate(motions):
        s, a = m.p_set * M_TO_MM, m.p_actual * M_TO_MM
        ax.plot(s[:, 0], s[:, 1], s[:, 2], color=SET_COLOR, lw=1.4, label="set (FK of the setpoints)" if k == 0 else None)
        ax.plot(a[:, 0], a[:, 1], a[:, 2], color=ACTUAL_COLOR, lw=1.0, ls="--",
                label="actual (FK of the measured positions)" if k == 0 else None)
    everything = np.concatenate([m.p_set for m in motions] + [m.p_actual for m in motions] +
                                [p for _, p in ideal]) * M_TO_MM
    lo, hi = everything.min(axis=0), everything.max(axis=0)
    centre, half = 0.5 * (lo + hi), max(0.5 * np.max(hi - lo), 1.0)
    for setter, c in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), centre):
        setter(c - half, c + half)
    ax.set_xlabel("x [mm]")
    ax.set_ylabel("y [mm]")
    ax.set_zlabel("z [mm]")
    ax.set_title("TCP position (base frame); the ideal path is the wide grey line", fontsize=9)
    ax.legend(loc="upper left", bbox_to_anchor=(0.0, -0.02), fontsize=8, ncol=2, frameon=False)


def _draw_path_deviation(ax_dev, motions, planned_tolerance, executed_tolerance):
    """Deviation axes of :func:`tcp_path_figure`: set and actual distance from the ideal path in µm over the
    motions' time axis, each tolerance (m) as a PASS/FAIL mark in the title and a dotted line where in view."""
    offsets, gap = motion_offsets(motions)
    worst_set = worst_act = 0.0
    for k, (m, off) in enumerate(zip(motions, offsets)):
        ds, da = m.set_deviation * 1e6, m.actual_deviation * 1e6
        worst_set, worst_act = max(worst_set, float(np.max(ds))), max(worst_act, float(np.max(da)))
        ax_dev.plot(off + m.t_set, ds, color=SET_COLOR, lw=1.2, label="set" if k == 0 else None)
        ax_dev.plot(off + m.t, da, color=ACTUAL_COLOR, lw=1.0, label="actual" if k == 0 else None)
    marks = []
    for name, worst, tol, color in (("set", worst_set, planned_tolerance, SET_COLOR),
                                    ("actual", worst_act, executed_tolerance, ACTUAL_COLOR)):
        if tol is not None:
            marks.append(f"{name} max {worst:.1f} µm ≤ {tol * 1e6:g} µm: {_mark(worst <= tol * 1e6)}")
            if tol * 1e6 <= 2.0 * max(worst_set, worst_act):   # draw a bound only where it is in view
                ax_dev.axhline(tol * 1e6, color=color, lw=0.9, ls=":", label=f"{name} tolerance {tol * 1e6:g} µm")
    _motion_axis(ax_dev, motions, offsets, gap)
    _motion_xlabel(ax_dev)
    ax_dev.set_ylabel("distance from the ideal line / arc [µm]")
    ax_dev.set_title("Deviation from the ideal path, magnified" + ("\n" + "; ".join(marks) if marks else ""),
                     fontsize=9, pad=22)
    ax_dev.grid(True, alpha=0.35)
    ax_dev.legend(loc="upper left", bbox_to_anchor=(0.0, -0.13), fontsize=8, ncol=4, frameon=False)


def plot_tcp_path(motions, filename, ideal_paths, planned_tolerance=None, executed_tolerance=None,
                  title="TCP path: set vs. actual", dpi=DPI):
    """Write :func:`tcp_path_figure` to ``filename`` (PNG); returns the filename."""
    return _save(tcp_path_figure(motions, ideal_paths, planned_tolerance, executed_tolerance, title), filename, dpi)


# --- smoothness comparison -----------------------------------------------------------------------
def _check_methods(methods, impulses):
    """{label: (t, v, a, j)} validated, and the joint count n."""
    data = {}
    n = None
    for label, (t, v, a, j) in methods.items():
        t = _array(f"methods[{label!r}] t", t, 1)
        v = _array(f"methods[{label!r}] velocities", v, 2, n)
        n = v.shape[1]
        a = None if a is None else _array(f"methods[{label!r}] accelerations", a, 2, n)
        j = None if j is None else _array(f"methods[{label!r}] jerks", j, 2, n)
        for name, x in (("velocities", v), ("accelerations", a), ("jerks", j)):
            if x is not None:
                _same_length(f"methods[{label!r}] t", t, f"methods[{label!r}] {name}", x)
        if (a is None or j is None) and label not in impulses:
            raise InvalidInput(f"methods[{label!r}] has no accelerations / jerks and no impulses entry")
        data[label] = (t, v, a, j)
    return data, n


def _draw_impulses(ax, row, tk, dv, color):
    """Arrows for Dirac impulses of area ``dv`` (K,) at ``tk`` (K,) s: acceleration (row 1) or, as up / down
    doublets, jerk (row 2); their height is a fixed share of the axis (not to scale)."""
    lo, hi = ax.get_ylim()
    reach = 0.85 if row == 1 else 0.45      # share of the axis above / below 0 an arrow spans
    size = np.where(dv > 0, reach * max(hi, 0.0), reach * min(lo, 0.0)) * (dv != 0)
    for tt, h in zip(tk, size):
        if h == 0:
            continue
        # jerk: the derivative of an impulse, a doublet (up then down for a positive jump)
        ends = [(tt, h)] if row == 1 else [(tt - 0.004, h), (tt + 0.004, -h)]
        for x, y in ends:
            ax.annotate("", xy=(x, y), xytext=(x, 0.0),
                        arrowprops=dict(arrowstyle="-|>", color=color, lw=0.9, mutation_scale=7))
    ax.set_ylim(lo, hi)


def interpolation_comparison_figure(methods, joint_names=None, waypoint_times=None, joints=None,
                                    title="Interpolation of the same waypoints", impulses=None, max_jerk=None):
    """Velocity, acceleration and jerk per joint for several interpolations of the same waypoints.

    Parameters
    ----------
    methods : mapping label -> (t (M,) s, velocities (M, n) rad/s, accelerations (M, n) rad/s^2,
        jerks (M, n) rad/s^3), e.g. {"quintic": ..., "cubic": ..., "linear": ...}; accelerations and jerks
        may be None for a method whose are impulses (see ``impulses``)
    joint_names : n names or None
    waypoint_times : (K,) s, drawn as light vertical lines (where the knots are)
    joints : indices of the joints to show (default all)
    impulses : mapping label -> (times (K,) s, velocity jumps (K, n) rad/s): a method whose velocity
        jumps at the knots has an acceleration of Dirac impulses (area = the jump) and a jerk of their
        derivatives; they are drawn as arrows (not to scale) instead of a line at 0
    max_jerk : (n,) rad/s^3, per joint: drawn as dashed limits in the jerk row, each panel with its own
        joint's value written on it; the legend marks each method PASS/FAIL against its joints' limits

    Returns
    -------
    Figure with a 3 x len(joints) grid: rows velocity, acceleration, jerk; one line per method (no
    acceleration / jerk line for the impulse methods). The legend gives each method's peak |jerk|.
    """
    if not methods:
        raise InvalidInput("methods is empty: need at least one interpolation to plot")
    impulses = dict(impulses or {})
    data, n = _check_methods(methods, impulses)
    labels = _joint_labels(joint_names, n)
    joints = list(range(n)) if joints is None else [int(i) for i in joints]
    for i in joints:
        if not 0 <= i < n:
            raise InvalidInput(f"joints index {i} outside [0, {n})")
    fig = _figure(3.4 * len(joints) + 0.8, 8.2)
    axes = fig.subplots(3, len(joints), sharex=True, squeeze=False)
    limit = None if max_jerk is None else np.asarray(max_jerk, float)
    for m, (label, (t, v, a, j)) in enumerate(data.items()):
        text = _method_legend_text(label, j, joints, limit, label in impulses)
        for row, series in enumerate((v, a, j)):
            for col, i in enumerate(joints):
                if series is not None:
                    axes[row, col].plot(t, series[:, i], color=METHOD_COLORS[m % len(METHOD_COLORS)],
                                        lw=1.3 if m == 0 else 1.0, label=text if (row, col) == (0, 0) else None)
    for col, i in enumerate(joints):
        _draw_impulses_and_jerk_limit(axes[1:, col], i, data, impulses, limit)
        axes[0, col].set_title(labels[i], fontsize=10)
        axes[2, col].set_xlabel("time [s]")
        for row in range(3):
            ax = axes[row, col]
            ax.grid(True, alpha=0.35)
            if waypoint_times is not None:
                for tk in np.asarray(waypoint_times, dtype=float):
                    ax.axvline(tk, color="#adb5bd", lw=0.6, zorder=0)
    for row, (name, unit) in enumerate((("velocity", "rad/s"), ("acceleration", "rad/s²"), ("jerk", "rad/s³"))):
        axes[row, 0].set_ylabel(f"{name} [{unit}]")
    handles, names = axes[0, 0].get_legend_handles_labels()
    h2, n2 = axes[2, 0].get_legend_handles_labels()
    fig.legend(handles + h2, names + n2, loc="lower center", ncol=2, fontsize=8, frameon=False)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0.08 + 0.018 * ((len(names) + len(n2) + 1) // 2), 1, 1))
    return fig


def _method_legend_text(label, jerks, joints, limit, is_impulse):
    """Legend entry of one method: its peak |jerk| (rad/s³) over ``joints`` and, with the jerk ``limit``
    (n,) rad/s³ of each joint, the largest ratio of a joint's peak |jerk| to that joint's own limit and
    PASS/FAIL; an impulse method says its acceleration and jerk are impulses."""
    if is_impulse:
        return f"{label}: impulses of acceleration and jerk at the knots (arrows, not to scale)"
    peak = np.abs(jerks[:, joints]).max(axis=0)
    text = f"{label} (peak |jerk| {peak.max():.3g} rad/s³"
    if limit is not None:
        ratio = peak / limit[joints]
        text += f", peak / limit {ratio.max():.2f}: {_mark(bool(np.all(ratio <= 1.0)))}"
    return text + ")"


def _draw_impulses_and_jerk_limit(axes, i, data, impulses, limit):
    """On the acceleration and jerk axes (2,) of joint i: the impulse methods' arrows (after the lines, so
    they reach the top of the lines' scale) and, on the jerk axes, the limit ±limit[i] rad/s³ dashed and
    written on the panel (each joint has its own limit)."""
    for row, ax in zip((1, 2), axes):
        lo, hi = ax.get_ylim()
        for m, label in enumerate(data):
            if label in impulses:
                tk, dv = (np.asarray(x, float) for x in impulses[label])
                _draw_impulses(ax, row, tk, dv[:, i], METHOD_COLORS[m % len(METHOD_COLORS)])
        if row == 2 and limit is not None:
            for sign in (1, -1):
                ax.axhline(sign * limit[i], color=FAIL_COLOR, lw=0.9, ls="--",
                           label="jerk limit of the panel's joint (value on the panel)"
                           if sign == 1 else None)
            ax.set_ylim(min(lo, -1.15 * limit[i]), max(hi, 1.15 * limit[i]))
            ax.text(0.02, limit[i], f"limit ±{limit[i]:.1f} rad/s³", transform=ax.get_yaxis_transform(),
                    ha="left", va="bottom", fontsize=7, color=FAIL_COLOR)


def plot_interpolation_comparison(methods, filename, joint_names=None, waypoint_times=None, joints=None,
                                  title="Interpolation of the same waypoints", impulses=None, max_jerk=None, dpi=DPI):
    """Write :func:`interpolation_comparison_figure` to ``filename`` (PNG); returns the filename."""
    return _save(interpolation_comparison_figure(methods, joint_names, waypoint_times, joints, title, impulses,
                                                 max_jerk), filename, dpi)


# --- tracking error --------------------------------------------------------------------------------
def tracking_error_figure(motions, joint_names=None, following_tolerance=None, tcp_tolerance=None,
                          title="Tracking error (actual − set)"):
    """Following error per joint and the TCP tracking error over the motions' time axis.

    Parameters
    ----------
    motions : sequence of MotionSeries (following_error (K, n) rad, tcp_error (K,) m are drawn)
    following_tolerance : rad, tcp_tolerance : m — bounds in the panel titles with their pass/fail marks

    Returns
    -------
    Figure: axes 0, per motion one line per joint (mdeg); axes 1, per motion the TCP error (mm), dotted
    for a PTP (not judged: a PTP is judged by its joint following error); the tcp_tolerance mark is
    of the LIN / CIRC.
    """
    motions = _check_motions(motions)
    n = motions[0].following_error.shape[1]
    labels = _joint_labels(joint_names, n)
    offsets, gap = motion_offsets(motions)
    fig = _figure(11.0, 7.2)
    axes = fig.subplots(2, 1, squeeze=False)[:, 0]
    fe = np.max([np.abs(m.following_error).max(axis=0) for m in motions], axis=0)
    # The TCP bound applies to the Cartesian motions (a PTP's contract is its joint path: its TCP lag
    # is the servo lag at speed), as in the report: a PTP's TCP error is drawn dotted, labelled not judged.
    judged_max = max((float(np.max(m.tcp_error)) for m in motions if m.is_cartesian), default=None)
    unjudged_max = max((float(np.max(m.tcp_error)) for m in motions if not m.is_cartesian), default=None)
    labelled = set()
    for k, (m, off) in enumerate(zip(motions, offsets)):
        for i in range(n):
            axes[0].plot(off + m.t, m.following_error[:, i] * RAD_TO_DEG * 1e3, lw=1.0,
                         color=METHOD_COLORS[i % len(METHOD_COLORS)] if i < len(METHOD_COLORS) else "#868e96",
                         label=f"{labels[i]} (max {fe[i] * RAD_TO_DEG * 1e3:.2f} mdeg)" if k == 0 else None)
        tcp_label = None
        if m.is_cartesian not in labelled:
            labelled.add(m.is_cartesian)
            tcp_label = (f"TCP, LIN / CIRC (max {judged_max * M_TO_MM:.3f} mm)" if m.is_cartesian else
                         f"TCP, PTP: not judged (max {unjudged_max * M_TO_MM:.3f} mm)")
        axes[1].plot(off + m.t, m.tcp_error * M_TO_MM, color=ACTUAL_COLOR, lw=1.1, ls="-" if m.is_cartesian else ":",
                     label=tcp_label)
    cartesian = judged_max is not None
    tcp_checked = judged_max if cartesian else 0.0
    for ax, (name, worst, tol, unit, scale) in zip(axes, (
            ("joint following error", fe.max(), following_tolerance, "mdeg", RAD_TO_DEG * 1e3),
            ("TCP tracking error of LIN / CIRC", tcp_checked, tcp_tolerance if cartesian else None, "mm",
             M_TO_MM))):
        _motion_axis(ax, motions, offsets, gap)
        ax.grid(True, alpha=0.35)
        ax.set_ylabel(f"{name.split(' of ')[0]} [{unit}]")
        head = name[0].upper() + name[1:]
        if tol is not None:
            head += f": max {worst * scale:.4g} {unit}, tolerance {tol * scale:.4g} {unit}: {_mark(worst <= tol)}"
        ax.set_title(head, fontsize=9, pad=22, color="black" if tol is None or worst <= tol else FAIL_COLOR)
        ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=7, frameon=False)
    _motion_xlabel(axes[1])
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def plot_tracking_error(motions, filename, joint_names=None, following_tolerance=None, tcp_tolerance=None,
                        title="Tracking error (actual − set)", dpi=DPI):
    """Write :func:`tracking_error_figure` to ``filename`` (PNG); returns the filename."""
    return _save(tracking_error_figure(motions, joint_names, following_tolerance, tcp_tolerance, title), filename, dpi)


# --- bus cycle ------------------------------------------------------------------------------------
def cycle_statistics(periods):
    """Statistics of measured cycle periods (s): dict of mean, std, min, max, p99, p99.9 (s) and count."""
    p = _array("periods", periods, 1)
    if len(p) == 0:
        raise InvalidInput("periods is empty")
    return {"count": int(len(p)), "mean": float(p.mean()), "std": float(p.std()), "min": float(p.min()),
            "max": float(p.max()), "p99": float(np.percentile(p, 99)), "p99.9": float(np.percentile(p, 99.9))}


def cycle_histogram_figure(periods, nominal_period, title="Bus cycle period", miss_factor=2.0, bus_timeout=None):
    """Histogram of measured bus cycle periods with the nominal period and statistics.

    Parameters
    ----------
    periods : (K,) s, time between consecutive cycle starts
    nominal_period : float, s (e.g. 0.001)
    miss_factor : a period longer than this x nominal is a deadline miss (dotted line); deadline misses
        are counted in the title, not judged (a host stall the bus survives)
    bus_timeout : s, the longest period allowed (the bus timeout): the title compares the longest
        period with it and marks PASS / FAIL; None = no mark

    Returns
    -------
    Figure with one axes, x in microseconds, log-scale counts.
    """
    p = _array("periods", periods, 1)
    if not np.isfinite(nominal_period) or nominal_period <= 0:
        raise InvalidInput(f"nominal_period={nominal_period} s, must be positive")
    stats = cycle_statistics(p)
    us = p * S_TO_US
    fig = _figure(8.0, 4.2)
    ax = fig.subplots()
    ax.hist(us, bins=min(120, max(10, int(np.sqrt(len(us))))), color=SET_COLOR, alpha=0.85, log=True)
    ax.axvline(nominal_period * S_TO_US, color=ACTUAL_COLOR, lw=1.5, ls="--",
               label=f"nominal {nominal_period * S_TO_US:.0f} µs")
    misses = int(np.count_nonzero(p > miss_factor * nominal_period))
    ax.axvline(miss_factor * nominal_period * S_TO_US, color=FAIL_COLOR, lw=1.2, ls=":",
               label=f"deadline miss beyond {miss_factor:g} × nominal (counted, not judged)")
    title += f"\n{misses} deadline misses (counted)"
    passed = bus_timeout is None or stats["max"] <= bus_timeout
    if bus_timeout is not None:
        title += (f"; longest period {stats['max'] * S_TO_MS:.3g} ms, bus timeout {bus_timeout * S_TO_MS:.3g} ms: "
                  f"{_mark(passed)}")
    text = "\n".join([f"cycles  {stats['count']}",
                      f"mean    {stats['mean'] * S_TO_US:9.2f} µs",
                      f"std     {stats['std'] * S_TO_US:9.2f} µs",
                      f"min     {stats['min'] * S_TO_US:9.2f} µs",
                      f"max     {stats['max'] * S_TO_US:9.2f} µs",
                      f"p99.9   {stats['p99.9'] * S_TO_US:9.2f} µs"])
    ax.text(0.98, 0.95, text, transform=ax.transAxes, ha="right", va="top", family="monospace", fontsize=8,
            bbox=dict(boxstyle="round", facecolor="white", alpha=0.85, edgecolor="#ced4da"))
    ax.set_xlabel("cycle period [µs]")
    ax.set_ylabel("count")
    ax.grid(True, alpha=0.35)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title, fontsize=10, color="black" if passed else FAIL_COLOR)
    fig.tight_layout()
    return fig


def plot_cycle_histogram(periods, nominal_period, filename, title="Bus cycle period", miss_factor=2.0,
                         bus_timeout=None, dpi=DPI):
    """Write :func:`cycle_histogram_figure` to ``filename`` (PNG); returns the filename."""
    return _save(cycle_histogram_figure(periods, nominal_period, title, miss_factor, bus_timeout), filename, dpi)


__all__: Sequence[str] = [
    "motion_offsets", "joint_tracking_figure", "plot_joint_tracking", "tcp_path_figure", "plot_tcp_path",
    "interpolation_comparison_figure", "plot_interpolation_comparison", "tracking_error_figure",
    "plot_tracking_error", "cycle_statistics", "cycle_histogram_figure", "plot_cycle_histogram",
]
