#!/usr/bin/env python3
"""rostest node of test/demo.test: a short demo (sim hardware, LIN/CIRC at 0.25 m/s) end to end.

Checks: demo_run exits 0 and prints the results directory; the bag closes and holds the four
recorded topics (hardware/cycle_periods too); a plan, a snapshot PNG per motion (rendered after the run); the six plots
(sequence_speed.png too); report.md / report.html / summary.json; the numbers are sane (every motion SUCCESSFUL,
LIN/CIRC within 0.1 mm of the ideal line/arc planned and 1 mm executed, durations close to the planned ones, ~1 ms
bus cycles, one measured period per bus cycle behind the cycle statistics and the histogram); the blended
sequence (PTP to its start, the program, then PTP home): judged like a LIN (planned / executed deviation and TCP
tracking error), three blends within their 20 mm, shorter blended than stopped at every junction, one line per
blend printed by the demo and the report's section with its blends table.
"""
import glob
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import unittest

import rosbag
import rostest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
TCP_SPEED = 0.25                   # m/s, the short version
PLOTS = ("joint_tracking", "tcp_path", "interpolation_comparison", "tracking_error", "sequence_speed",
         "cycle_histogram")
MOTION_TYPES = ["PTP", "LIN", "CIRC", "PTP", "SEQUENCE", "PTP"]   # the last six: home -> start ... -> home
BLEND_RADIUS = 0.02                # m, every blend of config/programs/rectangle_circ.yaml
TOPICS = {"joint_states", "hardware/setpoints", "hardware/status", "hardware/cycle_periods",
          "trajectory_server/state"}
MAX_PLANNED_DEVIATION = 1e-4       # m, LIN/CIRC setpoints vs. ideal geometry (planner tolerance is 10 µm)
MAX_EXECUTED_DEVIATION = 1e-3      # m, measured TCP vs. ideal geometry on the simulated drives
MAX_FOLLOWING_ERROR = 0.05         # rad, per joint (trajectory_server's path tolerance is 0.1 rad)
MAX_EXTRA_DURATION = 1.0           # s, executed - planned (start latency, goal settling)
#: Cycles by which the measured periods may differ from the status' cycle span: the first and the
#: last hardware/cycle_periods message (10 Hz, ~100 periods each) straddle the recording's ends.
PERIOD_COUNT_SLACK = 300


class DemoEndToEnd(unittest.TestCase):
    @classmethod
    def setUpClass(cls):
        cls.root = tempfile.mkdtemp(prefix="demo_test_")
        cls.proc = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "demo_run"), "--hardware", "sim",
                                   "--results-root", cls.root, "--tcp-speed", str(TCP_SPEED), "--timeout", "600"],
                                  stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        print(cls.proc.stdout)
        found = re.findall(r"^results: (\S+)", cls.proc.stdout, flags=re.M)
        cls.results = found[-1] if found else None

    @classmethod
    def tearDownClass(cls):
        shutil.rmtree(cls.root, ignore_errors=True)

    def test_demo_run_succeeds_and_prints_the_results_directory(self):
        self.assertEqual(self.proc.returncode, 0, self.proc.stdout[-3000:])
        self.assertIsNotNone(self.results)
        self.assertTrue(self.results.startswith(self.root) and os.path.isdir(self.results))
        self.assertTrue(self.proc.stdout.startswith("hardware:=sim as requested"), self.proc.stdout[:200])
        self.assertNotIn("FAILED:", self.proc.stdout)

    def test_bag_is_closed_and_holds_set_and_actual_values(self):
        bag_path = os.path.join(self.results, "demo.bag")
        self.assertFalse(os.path.exists(bag_path + ".active"))
        with rosbag.Bag(bag_path) as bag:
            info = bag.get_type_and_topic_info().topics
        self.assertTrue(TOPICS <= {t.lstrip("/") for t in info}, sorted(info))
        counts = {t.lstrip("/"): v.message_count for t, v in info.items()}
        self.assertGreater(counts["joint_states"], 1000)
        self.assertGreater(counts["hardware/setpoints"], 10)
        self.assertGreater(counts["hardware/cycle_periods"], 10)

    def test_every_result_file_is_there(self):
        plans = glob.glob(os.path.join(self.results, "plans", "*.npz"))
        snaps = glob.glob(os.path.join(self.results, "snapshots", "*.png"))
        self.assertGreaterEqual(len(plans), 4)
        self.assertEqual(len(snaps), len(plans))
        for name in PLOTS:
            self.assertTrue(os.path.exists(os.path.join(self.results, "plots", name + ".png")), name)
        for png in snaps + [os.path.join(self.results, "plots", n + ".png") for n in PLOTS]:
            with open(png, "rb") as f:
                self.assertEqual(f.read(8), b"\x89PNG\r\n\x1a\n", png)
            self.assertGreater(os.path.getsize(png), 10_000, png)
        for name in ("report.md", "report.html", "summary.json", "motions.json"):
            self.assertTrue(os.path.exists(os.path.join(self.results, name)), name)
        with open(os.path.join(self.results, "report.html")) as f:
            html = f.read()
        self.assertEqual(html.count("data:image/png;base64,"), len(PLOTS) + len(snaps))

    def test_report_numbers_are_sane(self):
        with open(os.path.join(self.results, "summary.json")) as f:
            summary = json.load(f)
        motions = summary["motions"]
        self.assertEqual([m["motion_type"] for m in motions][-6:], MOTION_TYPES)
        for m in motions:
            self.assertEqual(m["result_code"], 0, m)
            self.assertGreaterEqual(m["executed_duration"], m["planned_duration"] * 0.99, m)
            self.assertLess(m["executed_duration"], m["planned_duration"] + MAX_EXTRA_DURATION, m)
            self.assertLess(max(m["following_error_max"]), MAX_FOLLOWING_ERROR, m)
            self.assertGreater(max(m["following_error_max"]), 0.0, m)   # measured, not copied from the set
            self.assertTrue(m["checks"]["following error"]["passed"], m)
            self.assertEqual(len(m["peak_jerk"]), 6, m)
        for m in motions:
            if m["motion_type"] in ("LIN", "CIRC", "SEQUENCE"):
                self.assertLess(m["planned_deviation_max"], MAX_PLANNED_DEVIATION, m)
                self.assertLess(m["executed_deviation_max"], MAX_EXECUTED_DEVIATION, m)
                # LIN at 0.25 m/s over 250 mm: about a second, not less than length / speed
                self.assertGreater(m["planned_duration"], 0.2 / TCP_SPEED, m)
            else:
                self.assertIsNone(m["planned_deviation_max"], m)
            self.assertTrue(m["passed"], m)
        cycles = summary["cycles"]
        self.assertEqual(cycles["hardware"], "sim")
        self.assertGreater(cycles["cycles"], 3000)
        self.assertAlmostEqual(cycles["period_mean"], 0.001, delta=0.0001)
        # The statistics and the histogram come from per-cycle data: one period per bus cycle, no gap.
        self.assertEqual(cycles["missing_periods"], 0)
        self.assertAlmostEqual(cycles["measured_periods"], cycles["cycles"], delta=PERIOD_COUNT_SLACK)
        self.assertLessEqual(cycles["period_p50"], cycles["period_p99"])
        self.assertLessEqual(cycles["period_p99"], cycles["period_p999"])
        self.assertLessEqual(cycles["period_p999"], cycles["period_max"])
        self.assertLessEqual(cycles["deadline_misses"], cycles["measured_periods"])
        with open(os.path.join(self.results, "report.md")) as f:
            md = f.read()
        for m in motions:
            self.assertIn(m["name"], md)
        self.assertIn(f"| measured cycle periods (hardware/cycle_periods: every exchange the loop ran, a lost frame's too) | "
                      f"{cycles['measured_periods']} |", md)

    def test_the_blended_sequence_is_judged_and_faster_than_stopping_at_every_junction(self):
        with open(os.path.join(self.results, "summary.json")) as f:
            (m,) = [m for m in json.load(f)["motions"] if m["motion_type"] == "SEQUENCE"]
        seq = m["sequence"]
        self.assertEqual(len(seq["blends"]), 3, seq)
        for k, b in enumerate(seq["blends"], start=1):
            self.assertAlmostEqual(b["radius"], BLEND_RADIUS)
            self.assertLessEqual(b["max_distance"], BLEND_RADIUS * (1 + 1e-6), b)
            self.assertGreater(b["max_distance"], 0.5 * BLEND_RADIUS, b)          # it did reach into the sphere
            self.assertGreater(b["min_speed"], 0.3 * b["programmed_speed"], b)   # flowed through, no stop
            self.assertAlmostEqual(b["programmed_speed"], TCP_SPEED)
            self.assertTrue(m["checks"][f"blend {k} TCP distance from its junction"]["passed"], m["checks"])
        for judged in ("planned deviation", "executed deviation", "TCP tracking error", "following error"):
            self.assertTrue(m["checks"][judged]["passed"], m["checks"])
        self.assertEqual(m["not_judged"], [])
        self.assertLess(seq["planned_duration_blended"], seq["planned_duration_stopped"], seq)
        self.assertAlmostEqual(seq["cycle_time_saved"], seq["planned_duration_stopped"] - m["planned_duration"])
        self.assertEqual(len(re.findall(r"^\[demo\] \[\d/\d\] sequence \(SEQUENCE\): blend [123]: radius 20.0 mm, TCP at "
                                        r"most [0-9.]+ mm from the junction, slowest TCP speed [0-9.]+ m/s",
                                        self.proc.stdout, flags=re.M)), 3, self.proc.stdout[-4000:])
        with open(os.path.join(self.results, "report.md")) as f:
            md = f.read()
        self.assertIn("## Blended sequence: sequence (4 items (LIN, LIN, CIRC, LIN), blends 20 / 20 / 20 mm)", md)
        self.assertIn("### TCP speed along the sequence: blended vs stopped at every junction", md)
        self.assertIn(f"stopped at every junction {seq['planned_duration_stopped']:.3f} s", md)


if __name__ == "__main__":
    rostest.rosrun("industrial_motion", "demo_end_to_end", DemoEndToEnd)
