"""The documents of a demo run: ``report.md``, a self-contained ``report.html`` (images embedded) and the
summary.json entries of each motion and of the bus, from the numbers and tolerances of
:mod:`industrial_motion.viz.report`. Pure core: dataclasses in, files and dicts out (no rospy)."""
from __future__ import annotations

import base64
import html
import os
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from industrial_motion.viz.report import (BUS_FAULTS, BUS_UNDERRUNS, DEADLINE_MISS_FACTOR, JERK_LIMIT_SLACK,
                                          LONGEST_GAP, LONGEST_PERIOD, PLAN_NAMES, RAD_TO_DEG, TCP_TRACKING,
                                          CycleReport, MotionMetrics, Tolerances, blend_check_name, mark,
                                          result_name)
from industrial_motion.planning.sequence_check import BLEND_RTOL
from industrial_motion.viz.sequence_report import cycle_time_saving


def _um(x):
    return "n/a" if not np.isfinite(x) else f"{x * 1e6:.3f}"


def _s(x):
    return "n/a" if not np.isfinite(x) else f"{x:.3f}"


#: Marks a number that is shown but not judged (Tolerances.not_judged); the footnote says why.
NOT_JUDGED_MARK = "†"
NOT_JUDGED_NOTE = (f"{NOT_JUDGED_MARK} Shown in parentheses, not judged: a PTP is judged by its joint following "
                   "error; its TCP lags the set TCP by the servo lag along the joint path (several mm at speed). "
                   "The TCP tracking error is judged for LIN / CIRC only.")


def _check_value(quantity, x):
    """A checked value or bound as the report writes it: the jerk ratio bare, rad, counts, ms, else mm."""
    if quantity.startswith("peak jerk"):
        return f"{x:.2f}"
    if quantity == "following error":
        return f"{x:.4g} rad"
    if quantity in (BUS_FAULTS, BUS_UNDERRUNS):
        return f"{int(x)}"
    if quantity in (LONGEST_PERIOD, LONGEST_GAP):
        return f"{x * 1e3:.4g} ms"
    return f"{x * 1e3:.4g} mm"


def check_failures(checks):
    """["<quantity> <value> > <bound>", ...] of the failed checks of Tolerances.checks or bus_checks."""
    return [f"{k} {_check_value(k, v)} > {_check_value(k, b)}" for k, (v, b, ok) in checks.items() if not ok]


def verdict_text(checks):
    """"PASS" or "FAIL: <quantity> <value> > <bound>; ..." of Tolerances.checks or Tolerances.bus_checks."""
    failures = check_failures(checks)
    return mark(False) + ": " + "; ".join(failures) if failures else mark(True)


def _motion_rows(metrics: Sequence[MotionMetrics], tolerances=None):
    header = ["motion", "type", "geometry", "result", "checks", "planned [s]", "executed [s]", "planning [ms]",
              "planned dev. [µm]", "executed dev. [µm]", "TCP tracking error [µm]", "max following error [mdeg]",
              "peak jerk [rad/s³]"]
    tolerances = tolerances or Tolerances()
    rows = []
    for m in metrics:
        fe = "n/a" if not np.all(np.isfinite(m.following_error_max)) else \
            " / ".join(f"{e * RAD_TO_DEG * 1e3:.2f}" for e in m.following_error_max)
        jerk = "n/a" if m.peak_jerk is None or not np.all(np.isfinite(m.peak_jerk)) else \
            " / ".join(f"{j:.0f}" for j in m.peak_jerk)
        tracking = _um(m.tcp_tracking_max)
        if TCP_TRACKING in tolerances.not_judged(m):
            tracking = f"({tracking}){NOT_JUDGED_MARK}"
        result = f"{result_name(m.result_code)} ({m.result_code})" if m.result_code is not None else \
            f"plan {PLAN_NAMES.get(m.plan_error_code, m.plan_error_code)} ({m.plan_error_code})"
        checks = verdict_text(tolerances.checks(m)) if m.succeeded else mark(False) + ": " + result
        rows.append([m.name, m.motion_type + (f" @ {m.tcp_speed * 1e3:.0f} mm/s" if m.tcp_speed > 0 else ""),
                     m.geometry, result, checks, _s(m.planned_duration), _s(m.executed_duration),
                     f"{m.planning_time * 1e3:.1f}", _um(m.planned_deviation_max), _um(m.executed_deviation_max),
                     tracking, fe, jerk])
    return header, rows


def _percent(x):
    return "n/a" if not np.isfinite(x) else f"{x * 100:.1f} %"


@dataclass(frozen=True)
class _SequenceSection:
    """What the report shows of one blended sequence: a heading, lines (durations) and the blends table."""

    heading: str
    lines: tuple
    blends: tuple           # (header, rows)


def _sequence_sections(metrics: Sequence[MotionMetrics], tolerances: Tolerances):
    """A :class:`_SequenceSection` per motion with blends: planned blended vs stopped duration (the saving),
    executed duration; per blend its radius, largest TCP distance from the junction (PASS / FAIL within the
    radius), slowest TCP speed against the programmed speed (shown, not judged)."""
    out = []
    for m in metrics:
        if not m.blends and not np.isfinite(m.stopped_duration):
            continue
        saved, fraction = cycle_time_saving(m.planned_duration, m.stopped_duration)
        lines = (f"Planned duration blended {_s(m.planned_duration)} s vs stopped at every junction "
                 f"{_s(m.stopped_duration)} s (the same items with every blend_radius 0, planned, not executed): "
                 f"the blends save {_s(saved)} s ({_percent(fraction)}) of the cycle time; executed blended "
                 f"{_s(m.executed_duration)} s.",
                 "Each blend's largest TCP distance from its junction is judged against its radius; its slowest "
                 "TCP speed against the programmed speed is shown, not judged (curvature and the joint limits "
                 "slow a blend). Outside the blend spheres the sequence is judged like a LIN (planned and executed "
                 "deviation from the programmed LIN / CIRC, TCP tracking error).")
        checks = tolerances.checks(m)
        rows = []
        for k, b in enumerate(m.blends, start=1):
            _, _, ok = checks.get(blend_check_name(k), (None, None, b.inside_sphere))
            rows.append([str(k), f"{b.radius * 1e3:.1f}", f"{b.max_distance * 1e3:.3f}", f"{b.distance_ratio:.4f}",
                         mark(ok), f"{b.min_speed * 1e3:.1f}",
                         "n/a" if not np.isfinite(b.programmed_speed) else f"{b.programmed_speed * 1e3:.1f}",
                         "n/a" if not np.isfinite(b.speed_ratio) else f"{b.speed_ratio:.3f}"])
        header = ["blend", "radius [mm]", "max TCP distance from the junction [mm]", "distance / radius", "check",
                  "min TCP speed [mm/s]", "programmed [mm/s]", "min / programmed"]
        out.append(_SequenceSection(f"Blended sequence: {m.name} ({m.geometry})", lines, (header, rows)))
    return tuple(out)


def _sequence_json(m: MotionMetrics):
    """summary.json ``sequence`` entry of a motion with blends (SI: s, m, m/s; None = n/a), else None."""
    if not m.blends and not np.isfinite(m.stopped_duration):
        return None
    saved, fraction = cycle_time_saving(m.planned_duration, m.stopped_duration)
    return {"planned_duration_blended": _json_number(m.planned_duration),
            "planned_duration_stopped": _json_number(m.stopped_duration),
            "cycle_time_saved": _json_number(saved), "cycle_time_saved_fraction": _json_number(fraction),
            "blends": [{"radius": _json_number(b.radius), "max_distance": _json_number(b.max_distance),
                        "distance_ratio": _json_number(b.distance_ratio), "min_speed": _json_number(b.min_speed),
                        "programmed_speed": _json_number(b.programmed_speed),
                        "speed_ratio": _json_number(b.speed_ratio), "inside_sphere": b.inside_sphere}
                       for b in m.blends]}


def _tolerance_rows(t: Tolerances, joint_names=None):
    jerk = "none" if t.max_jerk is None else (
        " / ".join(f"{j * (1 + JERK_LIMIT_SLACK):.1f}" for j in t.max_jerk) + " rad/s³"
        + (f" ({' / '.join(joint_names)})" if joint_names else "")
        + f" = the limits {' / '.join(f'{j:.1f}' for j in t.max_jerk)} + {JERK_LIMIT_SLACK:.0%}")
    return [("following error, per joint (trajectory server path tolerance)",
             f"{t.following_error:.4g} rad = {np.rad2deg(t.following_error):.2f}°"),
            ("planned deviation from the ideal line / arc (planner tolerance)", f"{t.planned_deviation * 1e6:.1f} µm"),
            ("executed deviation from the ideal line / arc and TCP tracking error of LIN / CIRC (demo acceptance; "
             "a PTP is judged by its joint following error)", f"{t.executed_deviation * 1e3:.1f} mm"),
            ("blended sequence of LIN / CIRC: judged like a LIN outside its blend spheres (the deviations from "
             "the programmed line / arc, TCP tracking error); each blend's largest TCP distance from its junction "
             "(the planner's, on its samples)",
             f"the blend radius (+{BLEND_RTOL:g} relative); its slowest TCP speed: shown, not judged"),
            (f"peak jerk of the plan (robot limit, +{JERK_LIMIT_SLACK:.0%} for the finite differences it is measured "
             "with)", jerk),
            ("bus: faults (bus or drive) and setpoint underruns", "0"),
            ("bus: longest cycle period and longest gap without valid process data (hardware/status) "
             "(bus_timeout of config/ethercat.yaml: no valid process data for longer is a bus fault)",
             f"{t.bus_timeout * 1e3:.0f} ms"),
            (f"bus: deadline misses (period > {DEADLINE_MISS_FACTOR:g} × nominal), lost frames",
             "counted, not judged (host stalls are survived)")]


def _cycle_rows(c: CycleReport):
    def us(x):
        return "n/a" if not np.isfinite(x) else f"{x * 1e6:.2f} µs"

    return [("hardware", c.hardware), ("nominal period", f"{c.period * 1e6:.0f} µs"),
            ("bus cycles counted (hardware/status: cycles with valid process data, the clock of execution)",
             str(c.cycles)),
            ("measured cycle periods (hardware/cycle_periods: every exchange the loop ran, a lost frame's too)",
             str(c.measured_periods)),
            ("periods not recorded (gaps)", str(c.missing_periods)),
            ("period mean", us(c.period_mean)), ("period p50", us(c.period_p50)), ("period p99", us(c.period_p99)),
            ("period p99.9", us(c.period_p999)), ("period max", us(c.period_max)),
            ("jitter max |period − nominal|", us(c.jitter_max)),
            (f"deadline misses (period > {DEADLINE_MISS_FACTOR:g} × nominal)", str(c.deadline_misses)),
            ("deadline misses reported by the hardware (EtherCAT: a cycle that started more than half a period after its "
             "deadline; sim: a resynchronisation after a stall)", str(c.hardware_deadline_misses)),
            ("lost frames", str(c.lost_frames)), ("setpoint underruns", str(c.underruns)),
            ("longest gap without valid process data (hardware/status)",
             "n/a" if not np.isfinite(c.longest_gap) else f"{c.longest_gap * 1e3:.1f} ms"),
            ("faults", "; ".join(c.faults) or "none")]


def _json_number(x):
    """``x`` as a JSON number (a count stays an integer), None when it is None or not finite (n/a)."""
    if isinstance(x, (int, np.integer)) and not isinstance(x, bool):
        return int(x)
    return None if x is None or not np.isfinite(x) else float(x)


def _json_checks(checks):
    """Tolerances.checks / bus_checks as JSON: {quantity: {"value", "bound", "passed"}}."""
    return {k: {"value": _json_number(v), "bound": _json_number(b), "passed": ok} for k, (v, b, ok) in checks.items()}


def motion_summary(m: MotionMetrics, tolerances: Tolerances):
    """summary.json entry of one motion: its numbers (SI: m, rad, s; None = n/a); ``checks``, the checks
    applied to it with their pass/fail; ``not_judged``, the numbers shown but not judged for its type;
    ``passed``, SUCCESSFUL and every check passed; ``sequence``, of a blended sequence its durations blended vs
    stopped and its blends (else None)."""
    return {"name": m.name, "motion_type": m.motion_type, "result_code": m.result_code,
            "result": result_name(m.result_code), "plan_error_code": m.plan_error_code,
            "planned_duration": _json_number(m.planned_duration),
            "executed_duration": _json_number(m.executed_duration),
            "planned_deviation_max": _json_number(m.planned_deviation_max),
            "executed_deviation_max": _json_number(m.executed_deviation_max),
            "tcp_tracking_max": _json_number(m.tcp_tracking_max),
            "following_error_max": [_json_number(e) for e in m.following_error_max],
            "peak_jerk": [_json_number(j) for j in m.peak_jerk],
            "checks": _json_checks(tolerances.checks(m)), "not_judged": list(tolerances.not_judged(m)),
            "passed": tolerances.passed(m), "sequence": _sequence_json(m)}


def cycle_summary(c: CycleReport, tolerances: Tolerances):
    """summary.json entry of the bus: the statistics (s) and counters of ``c``; ``checks``, the bus checks
    with their pass/fail; ``passed``; ``failures``, "<quantity> <value> > <bound>" of each failed check;
    ``verdict``, the report's "PASS" / "FAIL: <failures>"."""
    checks = tolerances.bus_checks(c)
    return {"hardware": c.hardware, "period": c.period, "cycles": c.cycles, "measured_periods": c.measured_periods,
            "missing_periods": c.missing_periods, "period_mean": _json_number(c.period_mean),
            "period_p50": _json_number(c.period_p50), "period_p99": _json_number(c.period_p99),
            "period_p999": _json_number(c.period_p999), "period_max": _json_number(c.period_max),
            "jitter_max": _json_number(c.jitter_max), "deadline_misses": c.deadline_misses,
            "hardware_deadline_misses": c.hardware_deadline_misses, "lost_frames": c.lost_frames,
            "underruns": c.underruns, "faults": list(c.faults), "checks": _json_checks(checks),
            "passed": tolerances.bus_passed(c), "failures": check_failures(checks), "verdict": verdict_text(checks)}


def _md_table(header, rows):
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(str(x).replace("|", "\\|") for x in r) + " |" for r in rows]
    return "\n".join(lines)


def write_report(directory, metrics: Sequence[MotionMetrics], cycles: CycleReport, images=(), title="Demo report",
                 facts=(), joint_names=None, skipped=(), tolerances=None):
    """Write ``report.md`` and ``report.html`` (images base64-embedded) into ``directory``.

    Parameters
    ----------
    directory : str
    metrics : MotionMetrics of every motion, in execution order
    cycles : CycleReport
    images : sequence of (caption, PNG path); the Markdown links them relative to ``directory``
    facts : sequence of (label, value) lines for the run (date, hardware, robot, bag, ...)
    joint_names : names for the following-error column header
    skipped : names of the motions not attempted (after a failure); they count as not successful
    tolerances : Tolerances the "checks" column and the tolerance table use (defaults when None)

    Returns
    -------
    (md_path, html_path)
    """
    os.makedirs(directory, exist_ok=True)
    content = _report_content(metrics, cycles, title, facts, joint_names, skipped, tolerances or Tolerances())
    md_path = os.path.join(directory, "report.md")
    with open(md_path, "w") as f:
        f.write(_markdown(content, images, directory))
    html_path = os.path.join(directory, "report.html")
    with open(html_path, "w") as f:
        f.write(_html(content, images))
    return md_path, html_path


@dataclass(frozen=True)
class _ReportContent:
    """What the Markdown and the HTML report both show: the tables as (header, rows), the summary line."""

    title: str
    facts: tuple
    summary: str
    all_ok: bool
    motions: tuple
    notes: tuple            # paragraphs under the motions table
    sequences: tuple        # _SequenceSection of each blended sequence
    tolerances: tuple
    bus_verdict: str        # verdict_text of the bus checks
    cycles: tuple


def _report_content(metrics, cycles, title, facts, joint_names, skipped, tolerances):
    """The tables and lines of :func:`write_report`, checked against ``tolerances``."""
    header, rows = _motion_rows(metrics, tolerances)
    if joint_names:
        header[-2] = f"max following error [mdeg] ({' / '.join(joint_names)})"
    ok = sum(1 for m in metrics if m.succeeded)
    bus_verdict = verdict_text(tolerances.bus_checks(cycles))
    failed_checks = [m.name for m in metrics if m.succeeded and not tolerances.passed(m)]
    summary = f"{ok} of {len(metrics) + len(skipped)} motions SUCCESSFUL" + (
        f" (skipped after a failure: {', '.join(skipped)})" if skipped else "") + (
        f"; checks FAIL: {', '.join(failed_checks)}" if failed_checks else "; checks: PASS") + f"; bus cycle: {bus_verdict}"
    explanation = (
        "Every number is the maximum of a series over the motion's window (goal sent .. result), the series the "
        "figures below draw (a sequence's path deviations are not drawn: its TCP speed is). Planned deviation: FK of the played 1 kHz setpoints vs. the ideal line / arc; executed "
        "deviation: FK of the measured positions vs. the same; TCP tracking error: |TCP actual − TCP set| in "
        "the same cycle; following error: |q_actual − q_set| per measurement (hardware/status reports each position "
        "with its cycle: compared with the setpoint row of that cycle); peak jerk: of the "
        "planned trajectory, per joint. Bus-cycle statistics and histogram: every start-to-start cycle period the "
        "hardware measured during the recording (hardware/cycle_periods), deadline miss = period > "
        f"{DEADLINE_MISS_FACTOR:g} × nominal (counted, not judged: a host stall the bus survives).")
    footnotes = (NOT_JUDGED_NOTE,) if any(tolerances.not_judged(m) for m in metrics) else ()
    return _ReportContent(
        title=title, facts=tuple(facts), summary=summary,
        all_ok=ok == len(metrics) and not skipped and tolerances.bus_passed(cycles),
        motions=(header, rows), notes=footnotes + (explanation,), sequences=_sequence_sections(metrics, tolerances),
        tolerances=(["quantity", "bound"], _tolerance_rows(tolerances, joint_names)),
        bus_verdict=bus_verdict,
        cycles=(["quantity", "value"], _cycle_rows(cycles)))


def _markdown(c: _ReportContent, images, directory):
    """report.md: the facts, the three tables and the figures linked relative to ``directory``."""
    md = [f"# {c.title}", ""]
    md += [f"- **{k}**: {v}" for k, v in c.facts]
    md += [f"- **result**: {c.summary}", "", "## Motions", "", _md_table(*c.motions), ""]
    for paragraph in c.notes:
        md += [paragraph, ""]
    for section in c.sequences:
        md += [f"## {section.heading}", ""] + [x for line in section.lines for x in (line, "")]
        md += [_md_table(*section.blends), ""]
    md += ["## Tolerances", "", _md_table(*c.tolerances), "",
           f"## Bus cycle: {c.bus_verdict}", "", _md_table(*c.cycles), "",
           "## Figures", ""]
    for caption, path in images:
        md += [f"### {caption}", "", f"![{caption}]({os.path.relpath(path, directory)})", ""]
    return "\n".join(md)


def _html_table(head, body):
    esc = html.escape
    out = ["<table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in head) + "</tr>"]
    out += ["<tr>" + "".join(f"<td>{esc(str(x))}</td>" for x in r) + "</tr>" for r in body]
    return "\n".join(out + ["</table>"])


def _html(c: _ReportContent, images):
    """report.html: the content of :func:`_markdown` with the figures base64-embedded."""
    esc = html.escape
    parts = ["<!DOCTYPE html><html><head><meta charset='utf-8'><title>" + esc(c.title) + "</title>",
             "<style>body{font-family:sans-serif;max-width:1300px;margin:auto;padding:1em}"
             "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:4px 8px;"
             "font-size:13px}th{background:#f1f3f5}img{max-width:100%;border:1px solid #dee2e6}"
             ".fail{color:#c92a2a}</style></head><body>", f"<h1>{esc(c.title)}</h1><ul>"]
    parts += [f"<li><b>{esc(k)}</b>: {esc(str(v))}</li>" for k, v in c.facts]
    cls = "" if c.all_ok else " class='fail'"
    bus_cls = "" if c.bus_verdict == mark(True) else " class='fail'"
    parts += [f"<li{cls}><b>result</b>: {esc(c.summary)}</li></ul>", "<h2>Motions</h2>", _html_table(*c.motions),
              *(f"<p>{esc(paragraph)}</p>" for paragraph in c.notes),
              *(part for section in c.sequences for part in
                [f"<h2>{esc(section.heading)}</h2>", *(f"<p>{esc(x)}</p>" for x in section.lines),
                 _html_table(*section.blends)]),
              "<h2>Tolerances</h2>",
              _html_table(*c.tolerances), f"<h2{bus_cls}>Bus cycle: {esc(c.bus_verdict)}</h2>",
              _html_table(*c.cycles),
              "<h2>Figures</h2>"]
    for caption, path in images:
        with open(path, "rb") as f:
            data = base64.b64encode(f.read()).decode("ascii")
        parts.append(f"<h3>{esc(caption)}</h3><img alt='{esc(caption)}' src='data:image/png;base64,{data}'>")
    parts.append("</body></html>")
    return "\n".join(parts)


__all__ = ["write_report", "check_failures", "verdict_text", "motion_summary", "cycle_summary", "NOT_JUDGED_MARK",
           "NOT_JUDGED_NOTE"]
