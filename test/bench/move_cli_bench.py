#!/usr/bin/env python3
"""Wall time of `move` invocations that end before ROS (usage error, --help, no master), against the bare
Python start-up of the same interpreter: prints a table (median and max of N runs, s) and the load average.

  python3 test/bench/move_cli_bench.py [N]
"""
import os
import statistics
import subprocess
import sys
import time

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MOVE = os.path.join(REPO, "scripts", "move")
CASES = (("python3 -c pass", [sys.executable, "-c", "pass"]),
         ("move ptp (usage error)", [sys.executable, MOVE, "ptp", "0", "0"]),
         ("move lin --help", [sys.executable, MOVE, "lin", "--help"]),
         ("move lin ... (no master)", [sys.executable, MOVE, "lin", "0", "0", "0.1", "--relative"]))


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 10
    env = dict(os.environ, ROS_MASTER_URI="http://127.0.0.1:1")
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} CPUs, {n} runs each")
    print(f"{'invocation':28s} {'median s':>9s} {'max s':>7s}")
    for name, cmd in CASES:
        times = []
        for _ in range(n):
            t0 = time.perf_counter()
            subprocess.run(cmd, capture_output=True, env=env)
            times.append(time.perf_counter() - t0)
        print(f"{name:28s} {statistics.median(times):9.3f} {max(times):7.3f}")


if __name__ == "__main__":
    main()
