#!/usr/bin/env python3
"""EtherCAT master cycle at 1 kHz against 6 virtual drives while a trajectory runs.

Creates a veth pair, runs the emulated chain (config/virtual_drives.yaml) in a child process on
one end (its threads SCHED_FIFO 90, above the master's cycle thread, which busy-polls for the reply:
real drives need no CPU) and :class:`EthercatMaster` (config/ethercat.yaml, IRB 120 limits) on the
other, in its own cycle process (hardware.process, as the ethercat_master node runs it). After bring-up a
streamer thread feeds the setpoint buffer the way trajectory_server does (200 ms chunks, 1 s
lookahead) with a smooth motion of every joint (A (1 - cos 2 pi f t), 1.26 rad/s peak). Measured
over --duration s: cycle start-to-start period p50/p99/p99.9/max, gaps without valid process data
(> 2 ms, > 10 ms, longest), lost frames, deadline misses, bus / drive faults, steps beyond the
velocity limit, underruns, delivery margin of the chunks, frame round trip, cycle work time, CPU
of the bench (ROS side), the cycle process / its cycle thread and the emulator, tracking error. Needs root (veth, raw sockets, SCHED_FIFO).

Usage: test/bench/bus_cycle_bench.py [--duration 60] [--no-realtime-emulator]
"""
import argparse
import os
import sys
import threading
import time

import numpy as np
import psutil

from industrial_motion.ethercat.config import load_config
from industrial_motion.ethercat.faults import FaultCause
from industrial_motion.hardware.interface import SetpointChunkData
from industrial_motion.hardware.process import HardwareProcess, default_cpu
from industrial_motion.ethercat.virtual import veth
from industrial_motion.ethercat.virtual.bus_process import VirtualBusProcess
from industrial_motion.model.robot import load_robot_by_name

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
EMULATOR_PRIORITY = 90       # SCHED_FIFO, above the master's cycle thread (80): it polls for the reply
AMPLITUDE = 0.5              # rad
FREQUENCY = 0.4              # Hz -> peak velocity 2 pi f A = 1.26 rad/s, acceleration 3.2 rad/s^2
CHUNK = 0.2                  # s of setpoints per chunk
LOOKAHEAD = 1.0              # s kept queued: ordinary processes of a loaded 2-core VM stall 0.1-0.4 s


def stream(master, start, stop_event, errors):
    """Write chunks of q(t) = start + A (1 - cos(2 pi f t)) ahead of the bus, like trajectory_server."""
    period = master.period
    names = master.joint_names
    rows = int(round(CHUNK / period))
    first = master.status().cycle + 50
    cycle0 = first
    phase = np.linspace(0.0, np.pi / 3, len(start))  # joints out of phase
    next_first = first
    while not stop_event.is_set():
        now = master.status().cycle
        if next_first - now < LOOKAHEAD / period:
            c = np.arange(next_first, next_first + rows)
            t = (c - cycle0)[:, None] * period
            w = 2 * np.pi * FREQUENCY
            q = start + AMPLITUDE * (1 - np.cos(w * t + 0 * phase)) * np.cos(phase)
            v = AMPLITUDE * w * np.sin(w * t) * np.cos(phase)
            master.write_chunk(SetpointChunkData(1, int(next_first), period, names, q, v, None))
            next_first += rows
        state = master.read()
        tt = (state.cycle - cycle0) * period
        if tt > 1.0:
            expected = start + AMPLITUDE * (1 - np.cos(2 * np.pi * FREQUENCY * tt)) * np.cos(phase)
            errors.append(float(np.max(np.abs(expected - state.position))))
        time.sleep(0.01)


BUS_CAUSES = (FaultCause.NO_FRAME, FaultCause.WORKING_COUNTER, FaultCause.PROCESS_DATA_TIMEOUT, FaultCause.SLAVE_STATE)


def thread_cpu(pid, tid):
    for t in psutil.Process(pid).threads():
        if t.id == tid:
            return t.user_time + t.system_time
    return 0.0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="s of measurement (default 60)")
    ap.add_argument("--no-realtime-emulator", action="store_true", help="leave the emulator at SCHED_OTHER")
    args = ap.parse_args()
    if os.geteuid() != 0:
        sys.exit("needs root (veth pair, raw sockets, SCHED_FIFO)")
    tag = f"{os.getpid() % 100000:05d}"
    pair = veth.create(f"ecatb{tag}m", f"ecatb{tag}s")
    bus = None
    master = None
    try:
        bus = VirtualBusProcess.from_config(os.path.join(REPO, "config", "virtual_drives.yaml"), pair.slave_if).start()
        if not args.no_realtime_emulator:
            for tid in os.listdir(f"/proc/{bus.pid}/task"):
                os.sched_setscheduler(int(tid), os.SCHED_FIFO, os.sched_param(EMULATOR_PRIORITY))
        config = load_config(os.path.join(REPO, "config", "ethercat.yaml"), interface=pair.master_if)
        model = load_robot_by_name("irb120")
        master = HardwareProcess("industrial_motion.ethercat.master:EthercatMaster",
                                 (config, model.limits.reordered(config.joint_names)), cpu=default_cpu())
        master.start()
        start = master.read().position
        stop_event, errors = threading.Event(), []
        streamer = threading.Thread(target=stream, args=(master, start, stop_event, errors), daemon=True)
        streamer.start()
        time.sleep(1.5)  # motion under way
        master.call("reset_timing")
        cycle_tid = master.call("cycle_thread_native_id")
        me, child = psutil.Process(os.getpid()), psutil.Process(master.pid)
        cpu0, child0, cycle_cpu0, emu0, wall0 = (sum(me.cpu_times()[:2]), sum(child.cpu_times()[:2]),
                                                 thread_cpu(master.pid, cycle_tid), bus.process_cpu_time(),
                                                 time.monotonic())
        while time.monotonic() - wall0 < args.duration and master.call("fault") is None:
            time.sleep(0.05)  # a fault ends the measurement: the table covers the motion only
        wall = time.monotonic() - wall0
        cpu, child_cpu, cycle_cpu, emu = (sum(me.cpu_times()[:2]) - cpu0, sum(child.cpu_times()[:2]) - child0,
                                          thread_cpu(master.pid, cycle_tid) - cycle_cpu0,
                                          bus.process_cpu_time() - emu0)
        t = master.call("timing")
        periods = master.cycle_periods_since(0).periods
        rtt, work = master.call("frame_timing")
        st = master.status()
        fault = master.call("fault")
        realtime = master.call("realtime")
        late, aliased, drained = (master.call("late_replies"), master.call("aliased_replies"),
                                  master.call("drained_frames"))
        emulator = bus.stats()
        drive_errors = [s.error_code for s in bus.snapshot() if s.error_code]
        stop_event.set()
        streamer.join()
        nominal = config.cycle_period
        err = np.abs(periods - nominal)
        print(f"bus_cycle_bench: {len(config.slaves)} virtual drives, cycle {nominal * 1e3:.3f} ms, {wall:.1f} s "
              f"({t.cycles} cycles), {realtime}, {master.setup}, emulator "
              f"{'SCHED_OTHER' if args.no_realtime_emulator else f'SCHED_FIFO {EMULATOR_PRIORITY}'}")
        rows = [
            ("cycle period p50", f"{t.p50 * 1e6:9.1f} us"),
            ("cycle period p99", f"{t.p99 * 1e6:9.1f} us"),
            ("cycle period p99.9", f"{t.p999 * 1e6:9.1f} us"),
            ("cycle period max", f"{t.max * 1e6:9.1f} us"),
            ("|period - 1 ms| p99", f"{np.percentile(err, 99) * 1e6:9.1f} us"),
            ("|period - 1 ms| max (jitter)", f"{t.jitter_max * 1e6:9.1f} us"),
            ("gaps > 2 ms / > 10 ms", f"{st.gaps_over_2ms:9d} / {st.gaps_over_10ms}  (since start)"),
            ("longest gap without valid data", f"{st.longest_gap * 1e3:9.1f} ms (fault above {config.bus_timeout * 1e3:.0f} ms)"),
            ("lost frames (WKC / no frame / not used)", f"{t.lost_frames:9d}"),
            ("  of which replies not used: late / echo", f"{late:9d} / {aliased}  (DC time lags / other outputs echoed)"),
            ("late replies dropped from the socket", f"{drained:9d}  (after a reply from the past)"),
            ("deadline misses (> 0.5 ms late)", f"{t.deadline_misses:9d}"),
            ("frame round trip p50 / p99 / max", f"{np.percentile(rtt, 50) * 1e6:.0f} / {np.percentile(rtt, 99) * 1e6:.0f} / "
                                                 f"{rtt.max() * 1e6:.0f} us"),
            ("cycle work p50 / p99 / max", f"{np.percentile(work, 50) * 1e6:.0f} / {np.percentile(work, 99) * 1e6:.0f} / "
                                           f"{work.max() * 1e6:.0f} us"),
            ("CPU bench process (ROS side)", f"{100 * cpu / wall:9.1f} % of one core"),
            ("CPU cycle process", f"{100 * child_cpu / wall:9.1f} % of one core"),
            ("CPU cycle thread", f"{100 * cycle_cpu / wall:9.1f} % of one core"),
            ("CPU emulator process", f"{100 * emu / wall:9.1f} % of one core"),
            ("emulator frames received / answered", f"{emulator.frames_received} / {emulator.frames_answered} "
                                                    f"(since its start)"),
            ("emulator processing mean / max", f"{emulator.processing_time_mean * 1e6:.0f} / "
                                               f"{emulator.processing_time_max * 1e6:.0f} us"),
            ("tracking error max (10 ms samples)", f"{max(errors) * 1e3:9.3f} mrad" if errors else "n/a"),
            ("bus faults", f"{int(fault is not None and fault.cause in BUS_CAUSES):9d}"
                           + (f"  (ended the measurement at {wall:.1f} s: {st.fault_message})" if st.fault else "")),
            ("drive faults (0x603F != 0 at the end)", f"{len(drive_errors):9d}  {[hex(c) for c in drive_errors]}"),
            ("steps beyond the velocity limit", f"{int(fault is not None and fault.cause is FaultCause.STEP_LIMIT) + drive_errors.count(0x8612):9d}"
                                                "  (master refusals + drive 0x8612)"),
            ("underruns", f"{st.underrun_count:9d}"),
            ("delivery margin min / last", f"{st.delivery_margin_min:9d} / {st.delivery_margin_last} cycles"),
        ]
        width = max(len(r[0]) for r in rows)
        print("-" * (width + 22))
        for name, value in rows:
            print(f"{name:<{width}}  {value}")
        return 1 if st.fault else 0
    finally:
        if master is not None:
            master.stop()
        if bus is not None:
            bus.stop()
        veth.remove(pair)


if __name__ == "__main__":
    sys.exit(main())
