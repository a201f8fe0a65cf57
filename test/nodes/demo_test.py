#!/usr/bin/env python3
"""rostest node of test/demo.test: a short demo (sim hardware, LIN/CIRC at 0.25 m/s) end to end.

Checks: demo_run exits 0 and prints the results directory; the bag closes and holds the four
recorded topics (hardware/cycle_periods too); a plan, a snapshot PNG per motion (rendered after the run); the five plots; report.md / report.html /
summary.json; the numbers are sane (every motion SUCCESSFUL, LIN/CIRC within 0.1 mm of the ideal
line/arc planned and 1 mm executed, durations close to the planned ones, ~1 ms bus cycles, one measured period per bus cycle behind the
cycle statistics and the histogram).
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
PLOTS = ("joint_tracking", "tcp_path", "interpolation_comparison", "tracking_error", "cycle_histogram")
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
        self.assertEqual([m["motion_type"] for m in motions][-4:], ["PTP", "LIN", "CIRC", "PTP"])
        for m in motions:
            self.assertEqual(m["result_code"], 0, m)
            self.assertGreaterEqual(m["executed_duration"], m["planned_duration"] * 0.99, m)
            self.assertLess(m["executed_duration"], m["planned_duration"] + MAX_EXTRA_DURATION, m)
            self.assertLess(max(m["following_error_max"]), MAX_FOLLOWING_ERROR, m)
            self.assertGreater(max(m["following_error_max"]), 0.0, m)   # measured, not copied from the set
            self.assertTrue(m["checks"]["following error"]["passed"], m)
            self.assertEqual(len(m["peak_jerk"]), 6, m)
        for m in motions:
            if m["motion_type"] in ("LIN", "CIRC"):
                self.assertLess(m["planned_deviation_max"], MAX_PLANNED_DEVIATION, m)
                self.assertLess(m["executed_deviation_max"], MAX_EXECUTED_DEVIATION, m)
                # LIN at 0.25 m/s over 250 mm: about a second, not less than length / speed
                self.assertGreater(m["planned_duration"], 0.2 / TCP_SPEED, m)
            else:
                self.assertIsNone(m["planned_deviation_max"], m)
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


if __name__ == "__main__":
    rostest.rosrun("industrial_motion", "demo_end_to_end", DemoEndToEnd)
