"""A :class:`~.bus.VirtualBus` in a child process of its own, with the same control methods.

The child locks its memory (``mlockall``) when it runs at a realtime priority and turns the cyclic
garbage collector off, so the emulator never competes with the master for an interpreter lock or
stalls its reply path on a collection, as real drives never share the master's CPU.
"""
import ctypes
import gc
import multiprocessing
import os
import signal
import threading
import time

from .bus import VirtualBus
from .config import load_drive_descriptions

MCL_CURRENT, MCL_FUTURE = 1, 2  # sys/mman.h


def _lock_memory():
    """mlockall(MCL_CURRENT | MCL_FUTURE) so no page fault stalls the reply path; False if refused."""
    libc = ctypes.CDLL(None, use_errno=True)
    return libc.mlockall(MCL_CURRENT | MCL_FUTURE) == 0


def _bus_process_main(drives, ifname, seed, realtime_priority, netns, conn):
    # Ctrl-C in a terminal reaches the whole process group: the drives' power is the parent's to cut
    # (``stop``, or the pipe closing), so the master can still disable them while it shuts down
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    bus = VirtualBus(drives, ifname, seed=seed, realtime_priority=realtime_priority)
    if realtime_priority:
        _lock_memory()
    # the process exists for the bus: the reply path makes no reference cycles, so the cyclic
    # collector (whose full passes stop the bus thread for milliseconds) is off
    gc.freeze()
    gc.disable()
    try:
        bus.start(netns=netns)
        conn.send(("ok", os.getpid()))
    except Exception as exc:  # reported to the controlling process, which raises it
        conn.send(("error", repr(exc)))
        return
    cpu0 = time.process_time()
    try:
        while True:
            method, args, kwargs = conn.recv()
            if method == "stop":
                break
            try:
                if method == "process_cpu_time":
                    result = time.process_time() - cpu0
                else:
                    result = getattr(bus, method)(*args, **kwargs)
                conn.send(("ok", result))
            except Exception as exc:  # returned to the controlling process and re-raised there
                conn.send(("error", exc))
    finally:
        bus.stop()
        conn.send(("ok", None))


class VirtualBusProcess:
    """A :class:`VirtualBus` running in a child process, with the same control methods.

    Used by tests and the benchmark so the emulator never competes with the master for the
    interpreter lock, as real drives never share the master's CPU.
    """

    def __init__(self, drives, ifname, seed=0, realtime_priority=None, netns=None):
        self.drives = list(drives)
        self.ifname = ifname
        self.netns = netns
        self.seed = seed
        self.realtime_priority = realtime_priority
        self._proc = None
        self._conn = None
        self._lock = threading.Lock()

    @classmethod
    def from_config(cls, path, ifname, seed=0, realtime_priority=None, netns=None):
        return cls(load_drive_descriptions(path), ifname, seed=seed, realtime_priority=realtime_priority, netns=netns)

    def start(self, timeout=20.0):
        ctx = multiprocessing.get_context("spawn")
        parent, child = ctx.Pipe()
        self._proc = ctx.Process(target=_bus_process_main, args=(self.drives, self.ifname, self.seed, self.realtime_priority, self.netns, child),
                                 name=f"virtual-bus-{self.ifname}", daemon=True)
        self._proc.start()
        self._conn = parent
        if not parent.poll(timeout):
            self._proc.kill()
            raise TimeoutError(f"virtual bus process on {self.ifname} did not start within {timeout} s")
        status, value = parent.recv()
        if status != "ok":
            self._proc.join(1.0)
            raise OSError(f"virtual bus process on {self.ifname} failed to start: {value}")
        self.pid = value
        return self

    def _call(self, method, *args, **kwargs):
        with self._lock:
            self._conn.send((method, args, kwargs))
            status, value = self._conn.recv()
        if status == "error":
            raise value
        return value

    def inject(self, kind, slave=0, value=0.0, error_code=0):
        return self._call("inject", kind, slave=slave, value=value, error_code=error_code)

    def snapshot(self):
        return self._call("snapshot")

    def register(self, slave, address, length):
        return self._call("register", slave, address, length)

    def stats(self):
        return self._call("stats")

    def latency(self):
        return self._call("latency")

    def process_cpu_time(self):
        """CPU time (s) of the whole bus process since start."""
        return self._call("process_cpu_time")

    def stop(self):
        if self._proc is None:
            return
        try:
            with self._lock:
                self._conn.send(("stop", (), {}))
                if self._conn.poll(5.0):
                    self._conn.recv()
        except (BrokenPipeError, EOFError, OSError):
            pass
        self._proc.join(5.0)
        if self._proc.is_alive():
            self._proc.kill()
            self._proc.join(1.0)
        self._proc = None

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()


__all__ = ["VirtualBusProcess"]
