#!/usr/bin/env python3
"""The virtual drives under a second, independent master: KickCAT 2.5 (its Python bindings).

Creates its own veth pair, starts the six emulated drives on one end and drives them with KickCAT
on the other: bring-up to OP, ``--cycles`` cycles of LRD and LWR, then the CiA 402 enable sequence
on drive 1. The working counters are read off the wire by a raw socket of this script on the
master end (KickCAT 2.5's error callback does not report a working counter above the expected
one). Prints one line per step, PASS or FAIL with the reason, and
the emulator's own counters (its error, if any, and every drive's state). Needs root.

Kept as a script rather than a test: KickCAT 2.5 itself mishandles SDO aborts and segmented
uploads (fixed upstream after 2.5, not on PyPI) and its default link timeout is 2 ms, so its
verdict on a loaded host is the master's as much as the slaves'.

Usage: kickcat_conformance.py [--cycles 2000] [--timeout-ms 10] [--rt PRIO]
"""
import argparse
import collections
import os
import socket
import struct
import sys
import threading
import time
from datetime import timedelta

REPO = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
sys.path.insert(0, os.path.join(REPO, "src"))
sys.path.insert(0, os.path.join(REPO, "test", "unit"))

import kickcat  # noqa: E402
from ethercat_frames import ETH_P_ECAT, LRD, LWR, PACKET_OUTGOING, parse  # noqa: E402

from industrial_motion.ethercat.virtual import veth  # noqa: E402
from industrial_motion.ethercat.virtual.bus_process import VirtualBusProcess  # noqa: E402
from industrial_motion.ethercat.virtual.config import load_drive_descriptions  # noqa: E402

RX = struct.Struct("<HiB")  # controlword, target position, mode of operation (RxPDO 0x1600)
TX = struct.Struct("<HiiiHb")  # statusword, position, velocity, following error, error code, mode
MODE_CSP = 8


class Steps:
    def __init__(self):
        self.failed = 0

    def check(self, name, ok, detail=""):
        print(f"{'PASS' if ok else 'FAIL'}  {name}" + (f": {detail}" if detail else ""))
        self.failed += 0 if ok else 1
        return ok


class WireCounter:
    """Counts (command, working counter) of every processed frame coming back on ``ifname``."""

    def __init__(self, ifname):
        self.counts = collections.Counter()
        self.sock = socket.socket(socket.AF_PACKET, socket.SOCK_RAW, socket.htons(ETH_P_ECAT))
        self.sock.bind((ifname, ETH_P_ECAT))
        self.sock.settimeout(0.1)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop.is_set():
            try:
                raw, addr = self.sock.recvfrom(2048)
            except socket.timeout:
                continue
            if addr[2] != PACKET_OUTGOING and raw[6] & 0x02:
                for cmd, _adp, _ado, _data, wkc in parse(raw):
                    self.counts[(cmd, wkc)] += 1

    def close(self):
        self.stop.set()
        self.thread.join()
        self.sock.close()


def cycle(bus, errors):
    bus.send_logical_read(lambda *_: errors.__setitem__("lrd", errors["lrd"] + 1))
    bus.send_logical_write(lambda *_: errors.__setitem__("lwr", errors["lwr"] + 1))
    bus.finalize_datagrams()
    bus.process_awaiting_frames()


def run(cycles, timeout_ms, period, rt):
    tag = f"{os.getpid() % 100000:05d}"
    pair = veth.create(f"vkick{tag}m", f"vkick{tag}s")
    drives = load_drive_descriptions(os.path.join(REPO, "config", "virtual_drives.yaml"))
    steps = Steps()
    emulator = VirtualBusProcess(drives, pair.slave_if, realtime_priority=rt).start()
    try:
        link = kickcat.create_link(pair.master_if, "")
        link.set_timeout(timedelta(milliseconds=timeout_ms))
        bus = kickcat.Bus(link)
        try:
            bus.init(timedelta(seconds=1))
            steps.check("init: slaves found", len(bus.slaves()) == len(drives), f"{len(bus.slaves())} slaves")
            bus.create_mapping()
            sizes = [(s.input_size, s.output_size) for s in bus.slaves()]
            steps.check("mapping from the SII: 17 B in / 7 B out per drive", set(sizes) == {(17, 7)}, str(sizes))
            bus.request_state(kickcat.State.SAFE_OP)
            bus.wait_for_state(kickcat.State.SAFE_OP, timedelta(seconds=2))
            steps.check("SAFE-OP", True)
            for s in bus.slaves():
                s.set_output_bytes(RX.pack(0, TX.unpack(s.input_data)[1] if s.input_data else 0, MODE_CSP))
            errors = {"lrd": 0, "lwr": 0}
            cycle(bus, errors)
            bus.request_state(kickcat.State.OPERATIONAL)
            bus.wait_for_state(kickcat.State.OPERATIONAL, timedelta(seconds=2), lambda: cycle(bus, errors))
            steps.check("OP", True)
            errors = {"lrd": 0, "lwr": 0}
            wire = WireCounter(pair.master_if)
            t0 = time.perf_counter()
            for k in range(cycles):
                cycle(bus, errors)
                wait = t0 + (k + 1) * period - time.perf_counter()
                if wait > 0:
                    time.sleep(wait)
            time.sleep(0.2)  # the counter's socket reads the last replies
            wire.close()
            n = len(drives)
            got = {name: {wkc: c for (cmd, wkc), c in wire.counts.items() if cmd == code}
                   for name, code in (("LRD", LRD), ("LWR", LWR))}
            steps.check(f"OP: {cycles} cycles, LRD WKC {n} and LWR WKC {n} on every cycle (on the wire)",
                        got == {"LRD": {n: cycles}, "LWR": {n: cycles}}, f"WKC: frames {got}")
            steps.check("OP: KickCAT's error callbacks", errors == {"lrd": 0, "lwr": 0}, str(errors))
            first = bus.slaves()[0]
            actual = TX.unpack(first.input_data)[1]
            for cw in (0x0006, 0x0007, 0x000F):
                first.set_output_bytes(RX.pack(cw, actual, MODE_CSP))
                for _ in range(10):
                    cycle(bus, errors)
                    time.sleep(period)
            status = TX.unpack(first.input_data)[0]
            steps.check("drive 1 enabled (statusword 0x0027 pattern)", status & 0x006F == 0x0027, f"0x{status:04X}")
        except Exception as exc:  # KickCAT raises its own error types; report and go on to the summary
            steps.check("KickCAT run", False, f"{type(exc).__name__}: {exc}")
        snap = emulator.snapshot()
        stats = emulator.stats()
        print(f"emulator: {stats.frames_received} frames, {stats.frames_answered} answered; drives "
              + ", ".join(f"{s.position}:{s.al_state_name}/{s.cia402_state}/0x{s.al_status_code:04X}" for s in snap))
    finally:
        emulator.stop()
        veth.remove(pair)
    print(f"{'all passed' if not steps.failed else f'{steps.failed} failed'}")
    return steps.failed


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--cycles", type=int, default=2000)
    parser.add_argument("--timeout-ms", type=float, default=10.0, help="KickCAT link timeout (its default: 2)")
    parser.add_argument("--period", type=float, default=0.001, help="cycle period, s")
    parser.add_argument("--rt", type=int, default=50, help="SCHED_FIFO priority of the emulator's bus thread")
    args = parser.parse_args()
    if os.geteuid() != 0:
        sys.exit("kickcat_conformance.py needs root (veth pair, raw sockets)")
    sys.exit(1 if run(args.cycles, args.timeout_ms, args.period, args.rt) else 0)


if __name__ == "__main__":
    main()
