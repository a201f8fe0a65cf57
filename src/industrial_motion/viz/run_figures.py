"""The figures of a demo run, all drawn from the run's :class:`industrial_motion.viz.series.MotionSeries`
(the same arrays the report's numbers are the maxima of), plus the per-motion snapshots.

:func:`run_figures` writes into ``plot_dir``: joint_tracking.png (paper Fig. 8a), tcp_path.png
(Fig. 8b), interpolation_comparison.png (the smoothness claim of §III), tracking_error.png,
sequence_speed.png (a blended sequence's TCP speed, blended vs stopped at every junction) and
cycle_histogram.png; :func:`run_snapshots` one PNG per motion into ``snapshot_dir``.
"""
from __future__ import annotations

import os

import numpy as np

from industrial_motion.viz import plots

INTERPOLATIONS = ("quintic segments (pos, vel, acc at the knots)", "quintic spline (C4)", "cubic spline (C2)",
                  "linear (C0)")
SHOWN_JOINTS = 3        # the interpolation comparison shows the joints that move most


def _interpolation_figure(model, record, knot_spacing, tolerances, path):
    from industrial_motion.timing.spline import CubicSpline, LinearInterpolation, QuinticSegments, QuinticSpline
    from industrial_motion.timing.trajectory import JointTrajectory, sample_at_period

    names = list(model.joint_names)
    k = max(1, int(round(knot_spacing / max(np.median(np.diff(record.planned_times)), 1e-6))))
    idx = np.unique(np.r_[np.arange(0, len(record.planned_times), k), len(record.planned_times) - 1])
    knots = JointTrajectory(record.joint_names, record.planned_times[idx], record.planned_positions[idx],
                            record.planned_velocities[idx], record.planned_accelerations[idx])
    methods, impulses = {}, {}
    for label, cls in zip(INTERPOLATIONS, (QuinticSegments, QuinticSpline, CubicSpline, LinearInterpolation)):
        s = sample_at_period(cls.from_waypoints(knots), model.servo_period)
        if cls is LinearInterpolation:
            # piecewise-constant velocity: its acceleration is a Dirac impulse of the velocity jump at each knot
            seg_v = np.diff(knots.positions, axis=0) / np.diff(knots.times)[:, None]
            jumps = np.diff(np.vstack([np.zeros(len(names)), seg_v, np.zeros(len(names))]), axis=0)
            impulses[label] = (knots.times, jumps)
            methods[label] = (s.t, s.velocities, None, None)
        else:
            methods[label] = (s.t, s.velocities, s.accelerations, s.jerks)
    moving = sorted(np.argsort(-np.ptp(record.planned_positions, axis=0))[:SHOWN_JOINTS].tolist())
    caption = (f"Quintic vs. cubic vs. linear interpolation of the same {len(idx)} waypoints of the {record.name} "
               f"(every {knot_spacing:.2f} s), each joint's jerk limit dashed")
    plots.plot_interpolation_comparison(
        methods, path, joint_names=names, waypoint_times=knots.times, joints=moving, impulses=impulses,
        max_jerk=tolerances.max_jerk,
        title=f"Same {len(idx)} waypoints of the {record.motion_type}: {len(methods)} interpolations")
    return caption, path


#: Caption (and title) of the figure of a blended sequence.
SEQUENCE_SPEED_CAPTION = "TCP speed along the sequence: blended vs stopped at every junction"


def _sequence_figures(model, records, series, plot_dir):
    """[(caption, png)] of :data:`SEQUENCE_SPEED_CAPTION` for each planned sequence: sequence_speed.png (then
    sequence_speed_2.png, ...)."""
    from industrial_motion.viz.sequence_plot import plot_sequence_speeds
    from industrial_motion.viz.sequence_report import sequence_speeds

    images = []
    for r, s in zip(records, series):
        if r.sequence is None or len(r.planned_times) < 2:
            continue
        speeds = sequence_speeds(model, r, s)
        name = "sequence_speed.png" if not images else f"sequence_speed_{len(images) + 1}.png"
        measured = "and measured on the executed run " if len(speeds.t_measured) else ""
        caption = (f"{SEQUENCE_SPEED_CAPTION} ({r.name}: planned blended {speeds.t_blended[-1]:.2f} s {measured}"
                   f"vs planned stopped {speeds.t_stopped[-1]:.2f} s; blends shaded)")
        images.append((caption, plot_sequence_speeds(speeds, os.path.join(plot_dir, name))))
    return images


def run_figures(model, records, series, cycles, plot_dir, tolerances, knot_spacing=0.15):
    """Write the run's plots; returns [(caption, png path)].

    Parameters
    ----------
    records : MotionRecord of every motion; series : their MotionSeries, same order
    cycles : viz.report.CycleReport; tolerances : viz.report.Tolerances
    """
    from industrial_motion.viz.report import DEADLINE_MISS_FACTOR

    os.makedirs(plot_dir, exist_ok=True)
    names = list(model.joint_names)
    images = []
    shown = [s for s in series if s.has_samples]
    if shown:
        images.append(("Joint angles, set vs. actual, each motion in its own time (paper Fig. 8a)",
                       plots.plot_joint_tracking(shown, os.path.join(plot_dir, "joint_tracking.png"), names,
                                                 tolerance=tolerances.following_error)))
        cart = [(r, s) for r, s in zip(records, series) if s.has_samples and r.ideal.kind in ("line", "arc")]
        if cart:
            ideal = [(f"ideal {r.ideal.kind} ({r.name})", r.ideal.polyline()) for r, _ in cart]
            images.append(("TCP path of the LIN and CIRC: ideal, set, actual; deviation magnified (paper Fig. 8b)",
                           plots.plot_tcp_path([s for _, s in cart], os.path.join(plot_dir, "tcp_path.png"), ideal,
                                               tolerances.planned_deviation, tolerances.executed_deviation,
                                               title="TCP path of the LIN and CIRC: set vs. actual")))
        images.append(("Tracking error: joint following error and TCP tracking error, per motion",
                       plots.plot_tracking_error(shown, os.path.join(plot_dir, "tracking_error.png"), names,
                                                 tolerances.following_error, tolerances.executed_deviation)))
    images += _sequence_figures(model, records, series, plot_dir)
    planned = [r for r in records if r.planned_accelerations is not None and len(r.planned_times) > 3]
    comparison = next((r for r in planned if r.motion_type == "CIRC"), None) or \
        next((r for r in planned if r.motion_type == "LIN"), None) or (planned[0] if planned else None)
    if comparison is not None:
        images.append(_interpolation_figure(model, comparison, knot_spacing, tolerances,
                                            os.path.join(plot_dir, "interpolation_comparison.png")))
    if cycles.measured_periods:
        images.append((f"Bus cycle period: every measured cycle of the run ({cycles.measured_periods} periods, "
                       "hardware/cycle_periods)",
                       plots.plot_cycle_histogram(cycles.periods, cycles.period,
                                                  os.path.join(plot_dir, "cycle_histogram.png"),
                                                  title=f"Bus cycle start-to-start period ({cycles.hardware})",
                                                  miss_factor=DEADLINE_MISS_FACTOR,
                                                  bus_timeout=tolerances.bus_timeout)))
    return images


def run_snapshots(model, records, series, scene_path, snapshot_dir, width=800, height=600):
    """Render one snapshot per planned motion after the run; returns [(caption, png path)] and the seconds per image."""
    import time

    from industrial_motion.viz.motion_snapshots import SnapshotInfo, render_motion_snapshot
    from industrial_motion.viz.gl_renderer import OffscreenRenderer
    from industrial_motion.viz.snapshot import RobotVisual, load_scene_shapes

    scene = load_scene_shapes(scene_path) if scene_path else []
    visual = RobotVisual(model)
    out, seconds = [], []
    with OffscreenRenderer() as renderer:
        for k, (r, s) in enumerate(zip(records, series), start=1):
            if len(r.planned_positions) == 0:
                continue
            detail = f"{r.tcp_speed * 1e3:.0f} mm/s" if r.tcp_speed > 0 else ""
            info = SnapshotInfo(k, r.name, r.motion_type, s.result, s.succeeded, detail)
            path = os.path.join(snapshot_dir, f"{k}_{r.name}.png")
            t0 = time.monotonic()
            render_motion_snapshot(renderer, model, r.planned_positions, s.q_actual, scene, info, path, width, height,
                                   visual)
            seconds.append(time.monotonic() - t0)
            verdict = "SUCCESSFUL" if s.succeeded else f"FAILED ({s.result})"
            out.append((f"Snapshot {k}: {r.name} ({r.motion_type}), {verdict}: planned path blue, executed orange",
                        path))
    return out, seconds


__all__ = ["run_figures", "run_snapshots"]
