"""TCP speed along a motion sequence, blended vs stopped at every junction (matplotlib, Agg, PNG).

:func:`sequence_speed_figure` draws from arrays (time s, TCP speed m/s; shown in mm/s) with the blends of the
blended run shaded and, optionally, the measured speed of the executed blended run; :func:`plot_sequence_speed`
computes them from two :class:`~industrial_motion.planning.sequence.SequencePlan` of the same items and writes
the PNG, :func:`plot_sequence_speeds` from a demo run's
:class:`~industrial_motion.viz.sequence_report.SequenceSpeeds`.
"""
import numpy as np

from industrial_motion.viz.plots import ACTUAL_COLOR, SET_COLOR, M_TO_MM, _array, _figure, _same_length, _save
from industrial_motion.viz.sequence_report import tcp_speed_of_joints

MEASURED_COLOR = "#2f9e44"  # the measured speed of the executed blended run
#: Its legend entry: measured in wall time, so pauses of the bus (host stalls) show as a lag behind the plan.
MEASURED_LABEL = "blended, measured (wall time: bus pauses show as a lag)"

BLEND_COLOR = "#ffd8a8"  # shading of the blends


def tcp_speed(model, trajectory):
    """TCP speed (M,) m/s of a JointTrajectory: |v| of the twist J(q) q̇."""
    return tcp_speed_of_joints(model, trajectory.positions, trajectory.velocities)


def blend_spans(plan):
    """(start, end) times in s of each blend of a SequencePlan."""
    t = plan.trajectory.times
    spans = []
    for p, piece in enumerate(plan.pieces):
        mask = plan.piece_of_sample == p
        if piece.blend and np.any(mask):
            spans.append((float(t[mask][0]), float(t[mask][-1])))
    return spans


def sequence_speed_figure(t_blended, speed_blended, t_stopped, speed_stopped, spans=(), programmed_speed=None,
                          title="TCP speed along the sequence: blended vs stopped at every junction",
                          t_measured=None, speed_measured=None):
    """Figure with the two planned TCP speed curves over time (and the measured one of the executed blended run
    when ``t_measured`` / ``speed_measured`` are given and not empty); ``spans`` (start, end) s of the blends
    are shaded."""
    t_b, v_b = _array("t_blended", t_blended, 1), _array("speed_blended", speed_blended, 1)
    t_s, v_s = _array("t_stopped", t_stopped, 1), _array("speed_stopped", speed_stopped, 1)
    _same_length("t_blended", t_b, "speed_blended", v_b)
    _same_length("t_stopped", t_s, "speed_stopped", v_s)
    measured = t_measured is not None and len(t_measured) > 0
    if measured:
        t_m, v_m = _array("t_measured", t_measured, 1), _array("speed_measured", speed_measured, 1)
        _same_length("t_measured", t_m, "speed_measured", v_m)
    fig = _figure(8.0, 3.9)
    ax = fig.add_subplot(1, 1, 1)
    for k, (a, b) in enumerate(spans):
        ax.axvspan(a, b, color=BLEND_COLOR, alpha=0.6, lw=0, label="blend" if k == 0 else None)
    ax.plot(t_s, v_s * M_TO_MM, color=SET_COLOR, lw=1.2, label=f"stopped at junctions ({t_s[-1]:.2f} s)")
    ax.plot(t_b, v_b * M_TO_MM, color=ACTUAL_COLOR, lw=1.4, label=f"blended ({t_b[-1]:.2f} s)")
    if measured:
        ax.plot(t_m, v_m * M_TO_MM, color=MEASURED_COLOR, lw=0.9, alpha=0.85, label=MEASURED_LABEL)
    if programmed_speed is not None and np.isfinite(programmed_speed):
        ax.axhline(programmed_speed * M_TO_MM, color="#555555", lw=0.8, ls="--", label="programmed speed")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("TCP speed [mm/s]")
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=3)   # below: clear of the dips
    fig.tight_layout()
    return fig


def plot_sequence_speed(model, blended, stopped, filename, programmed_speed=None, dpi=None):
    """PNG of :func:`sequence_speed_figure` for two SequencePlans of the same items; returns ``filename``."""
    fig = sequence_speed_figure(blended.trajectory.times, tcp_speed(model, blended.trajectory),
                                stopped.trajectory.times, tcp_speed(model, stopped.trajectory),
                                blend_spans(blended), programmed_speed)
    return _save(fig, filename) if dpi is None else _save(fig, filename, dpi)


def plot_sequence_speeds(speeds, filename, dpi=None):
    """PNG of :func:`sequence_speed_figure` for a demo run's SequenceSpeeds (viz.sequence_report); returns
    ``filename``."""
    fig = sequence_speed_figure(speeds.t_blended, speeds.speed_blended, speeds.t_stopped, speeds.speed_stopped,
                                speeds.spans, speeds.programmed_speed, t_measured=speeds.t_measured,
                                speed_measured=speeds.speed_measured)
    return _save(fig, filename) if dpi is None else _save(fig, filename, dpi)
