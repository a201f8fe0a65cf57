#!/usr/bin/env python3
"""1 kHz pysoem process-data cycles against the virtual drives over a veth pair.

Creates its own veth pair (``vdrvb<pid>m`` / ``...s``), starts the emulator in a child process,
brings a pysoem master to OP with DC (SYNC0 1 ms), enables every drive in CSP and runs
``--duration`` seconds of cycles (send_processdata / receive_processdata) commanding a sine on
every axis. Prints: frames sent, frames lost (no answer or WKC below the expected value),
round-trip time of send+receive p50 / p99 / p99.9 / max, the emulator's own receive->send time
(p50 / p99 / p99.9 / max from its ring of the last 65,536 frames), and the emulator process CPU use.
Run it once quietly and once under ``stress-ng --cpu 2`` to see what host load does. Needs root.

Usage: virtual_bus_bench.py [--duration 60] [--slaves 6] [--period 0.001] [--rt PRIO]
"""
import argparse
import math
import os
import struct
import sys
import time

import numpy as np

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(REPO, "src"))

import pysoem  # noqa: E402

from industrial_motion.ethercat.virtual import veth  # noqa: E402
from industrial_motion.ethercat.virtual.bus_process import VirtualBusProcess  # noqa: E402
from industrial_motion.ethercat.virtual.config import load_drive_descriptions  # noqa: E402

RX = struct.Struct("<HiB")
TX = struct.Struct("<HiiiHb")
RECEIVE_TIMEOUT_US = 2000
SINE_AMPLITUDE = 0.2  # rad
SINE_FREQUENCY = 0.5  # Hz


def run(duration, n_slaves, period, rt_priority=None):
    tag = f"{os.getpid() % 100000:05d}"
    master_if, slave_if = f"vdrvb{tag}m", f"vdrvb{tag}s"
    drives = load_drive_descriptions(os.path.join(REPO, "config", "virtual_drives.yaml"))[:n_slaves]
    pair = veth.create(master_if, slave_if)
    bus = None
    master = None
    try:
        bus = VirtualBusProcess(drives, slave_if, realtime_priority=rt_priority).start()
        if rt_priority:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(rt_priority))
        master = pysoem.Master()
        master.open(master_if)
        found = master.config_init()
        if found != n_slaves:
            raise RuntimeError(f"config_init found {found} slaves, expected {n_slaves}")
        master.config_map()
        master.config_dc()
        for s in master.slaves:
            s.dc_sync(1, int(period * 1e9))
        if master.state_check(pysoem.SAFEOP_STATE, 500_000) != pysoem.SAFEOP_STATE:
            raise RuntimeError("slaves did not reach SAFE-OP")
        master.state = pysoem.OP_STATE
        master.write_state()
        for _ in range(200):
            master.send_processdata()
            master.receive_processdata(RECEIVE_TIMEOUT_US)
            time.sleep(period)
            if master.state_check(pysoem.OP_STATE, 1000) == pysoem.OP_STATE:
                break
        else:
            raise RuntimeError("slaves did not reach OP")
        expected = master.expected_wkc
        counts_per_rad = [d.servo.counts_per_revolution * d.servo.gear_ratio / (2 * math.pi) for d in drives]
        start = [TX.unpack(bytes(s.input))[1] for s in master.slaves]
        for cw in (0x0006, 0x0007, 0x000F):
            for s, p in zip(master.slaves, start):
                s.output = RX.pack(cw, p, 8)
            for _ in range(5):
                master.send_processdata()
                master.receive_processdata(RECEIVE_TIMEOUT_US)
                time.sleep(period)

        n = int(round(duration / period))
        rtt = np.zeros(n)
        lost = 0
        bus_cpu0 = bus.process_cpu_time()
        stats0 = bus.stats()
        t0 = time.perf_counter()
        for k in range(n):
            t = k * period
            offset = SINE_AMPLITUDE * math.sin(2 * math.pi * SINE_FREQUENCY * t)
            for s, p, c in zip(master.slaves, start, counts_per_rad):
                s.output = RX.pack(0x000F, p + int(offset * c), 8)
            a = time.perf_counter_ns()
            master.send_processdata()
            wkc = master.receive_processdata(RECEIVE_TIMEOUT_US)
            rtt[k] = (time.perf_counter_ns() - a) * 1e-3
            if wkc < expected:
                lost += 1
            wait = t0 + (k + 1) * period - time.perf_counter()
            if wait > 0:
                time.sleep(wait)
        wall = time.perf_counter() - t0
        bus_cpu = bus.process_cpu_time() - bus_cpu0
        stats = bus.stats()
        latency = bus.latency()
        faults = [f"{s.position}:{s.cia402_state}:0x{s.error_code:04X}:{s.al_state_name}:0x{s.al_status_code:04X}"
                  for s in bus.snapshot() if s.cia402_state != "OPERATION_ENABLED"]
    finally:
        if master is not None:
            master.close()
        if bus is not None:
            bus.stop()
        veth.remove(pair)

    answered = stats.frames_answered - stats0.frames_answered
    sched = f"SCHED_FIFO {rt_priority}" if rt_priority else "SCHED_OTHER"
    print(f"virtual bus: {n_slaves} drives, {n} cycles at {1 / period:.0f} Hz ({wall:.1f} s wall), "
          f"master and emulator {sched}, load average {os.getloadavg()[0]:.2f}")
    print("| metric | value |")
    print("|---|---|")
    print(f"| frames sent / answered by emulator | {n} / {answered} |")
    print(f"| frames lost (no answer or WKC < {expected}) | {lost} |")
    print(f"| round trip send+receive p50 | {np.percentile(rtt, 50):.0f} us |")
    print(f"| round trip p99 | {np.percentile(rtt, 99):.0f} us |")
    print(f"| round trip p99.9 | {np.percentile(rtt, 99.9):.0f} us |")
    print(f"| round trip max | {rtt.max():.0f} us |")
    print(f"| emulator receive->send mean / max (whole run) | {stats.processing_time_mean * 1e6:.0f} us / "
          f"{stats.processing_time_max * 1e6:.0f} us |")
    print("| emulator receive->send p50 / p99 / p99.9 / max (last 65,536 frames) | "
          + " / ".join(f"{v * 1e6:.0f}" for v in latency) + " us |")
    print(f"| emulator CPU (process) | {100 * bus_cpu / wall:.1f} % of one core |")
    print(f"| drives not in OPERATION_ENABLED at the end | {len(faults)} {faults if faults else ''} |")
    return lost


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--duration", type=float, default=60.0, help="seconds of cyclic exchange (default 60)")
    parser.add_argument("--slaves", type=int, default=6, help="number of virtual drives (default 6)")
    parser.add_argument("--period", type=float, default=0.001, help="cycle period, s (default 0.001)")
    parser.add_argument("--rt", type=int, default=None, metavar="PRIO",
                        help="run master loop and emulator thread with SCHED_FIFO priority PRIO")
    args = parser.parse_args()
    if os.geteuid() != 0:
        sys.exit("virtual_bus_bench.py needs root (veth pair, raw sockets)")
    run(args.duration, args.slaves, args.period, args.rt)


if __name__ == "__main__":
    main()
