#!/usr/bin/env python3
"""Run every test of the package and print one summary line ``N passed, N failed``.

1. pytest on test/unit (no ROS master; tests needing root skip themselves only when not root).
2. rostest on every test/*.test file (each starts its own roscore and nodes).

Exit status is non-zero when anything failed, or when a stage ran no test at all.
Usage: test/run_all.py [--unit-only | --ros-only] [-k EXPR] [test/foo.test ...]
"""
import argparse
import glob
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RESULTS = os.path.join(REPO, "test-results")


def junit_counts(path):
    """Return (passed, failed, skipped) counted from a JUnit XML file."""
    root = ET.parse(path).getroot()
    passed = failed = skipped = 0
    for case in root.iter("testcase"):
        tags = {child.tag for child in case}
        if tags & {"failure", "error"}:
            failed += 1
        elif "skipped" in tags:
            skipped += 1
        else:
            passed += 1
    return passed, failed, skipped


def print_failures(path):
    """Print the message of every failed test case of a JUnit XML file (rostest hides them)."""
    for case in ET.parse(path).getroot().iter("testcase"):
        for child in case:
            if child.tag in ("failure", "error"):
                text = (child.get("message") or "") + "\n" + (child.text or "")
                print(f"FAILED {case.get('classname')}.{case.get('name')}:\n{text.strip()[:3000]}")


def without_nanobind_leak_report(text):
    """``text`` without the leak report OMPL's nanobind bindings print at interpreter exit (third-party
    objects still alive at shutdown, not a test result), replaced by one line."""
    kept, dropped = [], 0
    for line in text.splitlines(keepends=True):
        if line.startswith(("nanobind:", " - leaked", " - ... skipped", "See https://nanobind")):
            dropped += 1
        else:
            kept.append(line)
    if dropped:
        kept.append(f"(pytest: {dropped} lines of nanobind's leak report at interpreter exit, from OMPL's bindings, "
                    "left out)\n")
    return "".join(kept)


def run_pytest(extra):
    xml = os.path.join(RESULTS, "pytest.xml")
    if os.path.exists(xml):
        os.remove(xml)
    cmd = [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "--junitxml", xml,
           os.path.join(REPO, "test", "unit")] + extra
    proc = subprocess.Popen(cmd, cwd=REPO, stderr=subprocess.PIPE, text=True)
    _, err = proc.communicate()
    rc = proc.returncode
    sys.stderr.write(without_nanobind_leak_report(err))
    if not os.path.exists(xml):
        return 0, 1, 0
    passed, failed, skipped = junit_counts(xml)
    if rc != 0 and failed == 0:  # collection error, no tests (exit 5), crash
        failed = 1
    return passed, failed, skipped


def run_rostest(test_file):
    name = os.path.splitext(os.path.basename(test_file))[0]
    out_dir = os.path.join(RESULTS, "rostest", name)  # fresh per run: only this run's files count
    shutil.rmtree(out_dir, ignore_errors=True)
    os.makedirs(out_dir)
    env = dict(os.environ, ROS_TEST_RESULTS_DIR=out_dir)
    print(f"--- rostest {name}", flush=True)
    # no --text: with it the test nodes write no JUnit XML; their output goes to the ROS log.
    rc = subprocess.call(["rostest", "industrial_motion", os.path.basename(test_file)],
                         cwd=REPO, env=env)
    passed = failed = skipped = 0
    for xml in sorted(glob.glob(os.path.join(out_dir, "**", "*.xml"), recursive=True)):
        if os.path.basename(xml).startswith("rostest-"):
            continue  # the wrapper summary duplicates the per-node results
        try:
            p, f, s = junit_counts(xml)
            if f:
                print_failures(xml)
        except ET.ParseError:
            p, f, s = 0, 1, 0
        passed, failed, skipped = passed + p, failed + f, skipped + s
    if rc != 0 and failed == 0:
        failed = 1
    if passed + failed == 0:
        failed = 1
    print(f"--- rostest {name}: {passed} passed, {failed} failed", flush=True)
    return passed, failed, skipped


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--unit-only", action="store_true")
    ap.add_argument("--ros-only", action="store_true")
    ap.add_argument("-k", default=None, help="pytest -k expression")
    ap.add_argument("tests", nargs="*", help="rostest files to run (default: test/*.test)")
    args = ap.parse_args()
    os.makedirs(RESULTS, exist_ok=True)
    totals = [0, 0, 0]
    if not args.ros_only and not args.tests:
        extra = ["-k", args.k] if args.k else []
        for i, n in enumerate(run_pytest(extra)):
            totals[i] += n
    if not args.unit_only:
        files = args.tests or sorted(glob.glob(os.path.join(REPO, "test", "*.test")))
        for test_file in files:
            for i, n in enumerate(run_rostest(test_file)):
                totals[i] += n
    passed, failed, skipped = totals
    line = f"{passed} passed, {failed} failed"
    if skipped:
        line += f", {skipped} skipped"
    print(line)
    return 1 if failed or passed == 0 else 0


if __name__ == "__main__":
    sys.exit(main())
