"""The cyclic exchange in a process of its own, behind the bridge contract.

A ROS node's interpreter is shared by rospy's publisher, subscriber and timer threads; a cycle
thread in it waits for their GIL. :class:`HardwareProcess` therefore runs the hardware (the EtherCAT
master or the simulated drives, built by a factory) in a child process started as
``python3 -m industrial_motion.hardware.process``: no rospy is imported there. The child locks its
memory (``mlockall(MCL_CURRENT | MCL_FUTURE)``, no page fault in the cycle), pins the hardware's
cycle thread to a CPU when asked (only that thread), and the cycle thread sets its own SCHED_FIFO
priority; the thread serving the parent runs at a lower SCHED_FIFO priority.

Boundary:

* State out: a shared-memory block (:class:`StateBlock`, ``multiprocessing.shared_memory``) the
  cycle writes once per valid cycle under a sequence counter (seqlock: odd while writing). The
  parent reads it without a system call or a lock, at any rate.
* Setpoints in, status, cycle periods, reset and the other calls: a ``multiprocessing.connection``
  on a Unix socket in a directory only this user may enter, served by one thread of the child. A chunk is written into the child's
  :class:`~industrial_motion.hardware.buffer.SetpointBuffer` there, ahead of the cycle, so the
  transport never touches the cycle's timing. Exceptions raised in the child (``InvalidInput``,
  ``BringUpError``) are re-raised in the parent.

The child stops the hardware when the parent asks, or when the connection closes (parent gone);
it ignores SIGINT, which a terminal or roslaunch sends to the whole process group, so the stop is
always the hardware's own orderly one.
"""
import ctypes
import ctypes.util
import importlib
import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
from multiprocessing import connection, resource_tracker, shared_memory
from typing import Optional, Tuple

import numpy as np

from industrial_motion.errors import MotionError
from industrial_motion.hardware.interface import JointStateData

#: mlockall(2) flags (linux/mman.h).
MCL_CURRENT, MCL_FUTURE = 1, 2
#: s allowed for the child to import, build and start the hardware (bring-up included).
DEFAULT_START_TIMEOUT = 60.0
#: SCHED_FIFO priority of the child's serve thread: below the cycle threads (master 80, sim 70).
DEFAULT_SERVE_PRIORITY = 50
#: s allowed for the child to stop the hardware before it is killed.
STOP_TIMEOUT = 10.0


def default_cpu() -> Optional[int]:
    """The last CPU of a machine with more than one (the others keep the ROS nodes), else None."""
    cpus = sorted(os.sched_getaffinity(0))
    return cpus[-1] if len(cpus) > 1 else None


class HardwareProcessError(MotionError):
    """The hardware process could not be started, or it ended without being asked to."""


class StateBlock:
    """Shared-memory joint state with a sequence counter (one writer, any number of readers).

    Layout (float64 unless noted): ``seq`` (uint64), ``cycle``, ``stamp``, position (n),
    velocity (n), effort (n). :meth:`write` makes ``seq`` odd, copies, makes it even; :meth:`read`
    retries until it saw the same even ``seq`` before and after its copy.
    """

    def __init__(self, n, name=None):
        self.n = int(n)
        size = 8 * (3 + 3 * self.n)
        self._shm = shared_memory.SharedMemory(name=name, create=name is None, size=size)
        self._owner = name is None
        if not self._owner:
            # Attaching registers the block with this process's resource tracker too (CPython
            # 3.11), which would unlink it at exit under the owner's feet: only the owner tracks it.
            resource_tracker.unregister(self._shm._name, "shared_memory")
        self.name = self._shm.name
        self._seq = np.ndarray((1,), dtype=np.uint64, buffer=self._shm.buf, offset=0)
        self._data = np.ndarray((2 + 3 * self.n,), dtype=np.float64, buffer=self._shm.buf, offset=8)

    def write(self, state: JointStateData) -> None:
        """Publish ``state`` (the cycle thread; no allocation)."""
        n, d = self.n, self._data
        self._seq[0] += 1
        d[0] = state.cycle
        d[1] = state.stamp
        d[2:2 + n] = state.position
        d[2 + n:2 + 2 * n] = state.velocity
        d[2 + 2 * n:] = state.effort
        self._seq[0] += 1

    def read(self, joint_names) -> Optional[JointStateData]:
        """The last published state (None before the first)."""
        n = self.n
        while True:
            before = int(self._seq[0])
            if before & 1:
                continue
            d = self._data.copy()
            if int(self._seq[0]) == before:
                break
        if before == 0:
            return None
        return JointStateData(float(d[1]), int(d[0]), tuple(joint_names), d[2:2 + n], d[2 + n:2 + 2 * n],
                              d[2 + 2 * n:])

    def close(self):
        # numpy views must go before the buffer can be released
        del self._seq, self._data
        self._shm.close()
        if self._owner:
            self._shm.unlink()


def lock_memory() -> str:
    """mlockall(MCL_CURRENT | MCL_FUTURE); returns what was done, for the log."""
    libc = ctypes.CDLL(ctypes.util.find_library("c"), use_errno=True)
    if libc.mlockall(MCL_CURRENT | MCL_FUTURE) != 0:
        return f"memory not locked (mlockall: {os.strerror(ctypes.get_errno())})"
    return "memory locked"


class HardwareProcess:
    """A hardware (``HardwareInterface``) running in a child process; the bridge side of it.

    Parameters
    ----------
    factory : str
        ``"module:callable"`` that builds the hardware in the child from ``args`` / ``kwargs``
        (picklable: dataclasses, arrays, numbers).
    cpu : int, optional
        CPU the hardware's cycle thread is pinned to (``sched_setaffinity``); None leaves it alone.
    lock : bool
        mlockall in the child.
    serve_priority : int
        SCHED_FIFO priority of the child's thread that answers calls and takes chunks (0: off).
    """

    def __init__(self, factory, args=(), kwargs=None, cpu=None, lock=True, serve_priority=DEFAULT_SERVE_PRIORITY,
                 start_timeout=DEFAULT_START_TIMEOUT):
        self.factory = factory
        self._args = tuple(args)
        self._kwargs = dict(kwargs or {})
        self._cpu = cpu
        self._lock_memory = bool(lock)
        self._serve_priority = int(serve_priority)
        self._start_timeout = float(start_timeout)
        self._conn = None
        self._proc = None
        self._state = None
        self._call_lock = threading.Lock()
        self.joint_names: Tuple[str, ...] = ()
        self.period = 0.0
        #: What the child did about its scheduling (memory lock, affinity), for the log.
        self.setup = ""
        self.pid = None

    # ---------------------------------------------------------------- lifetime
    def start(self) -> None:
        """Start the child and the hardware in it (returns once the hardware runs).

        Raises
        ------
        HardwareProcessError, or what the hardware's ``start`` raised (e.g. BringUpError)
        """
        if self._proc is not None:
            return
        directory = tempfile.mkdtemp(prefix="im-hw-")  # mode 0700: only this user can connect
        address = os.path.join(directory, "socket")
        listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            listener.bind(address)
            listener.listen(1)
            listener.settimeout(self._start_timeout)
            env = dict(os.environ, IM_HARDWARE_ADDRESS=address)
            self._proc = subprocess.Popen([sys.executable, "-m", "industrial_motion.hardware.process"], env=env)
            self.pid = self._proc.pid
            try:
                sock, _ = listener.accept()
            except OSError as exc:
                self._kill()
                raise HardwareProcessError(f"hardware process {self.factory} did not connect within "
                                           f"{self._start_timeout} s: {exc}") from None
            sock.settimeout(None)
            self._conn = connection.Connection(sock.detach())
        finally:
            listener.close()
            if os.path.exists(address):
                os.unlink(address)
            os.rmdir(directory)
        self._conn.send((self.factory, self._args, self._kwargs, self._cpu, self._lock_memory, self._serve_priority))
        if not self._conn.poll(self._start_timeout):
            self._kill()
            raise HardwareProcessError(f"hardware process {self.factory} did not start within {self._start_timeout} s")
        reply = self._recv()
        if reply[0] == "error":
            self._proc.wait(STOP_TIMEOUT)
            self._proc = None
            raise reply[1]
        _, state_name, joint_names, period, setup = reply
        self.joint_names, self.period, self.setup = tuple(joint_names), float(period), setup
        self._state = StateBlock(len(self.joint_names), name=state_name)

    def stop(self) -> None:
        """Stop the hardware (its own orderly stop) and end the child."""
        if self._proc is None:
            return
        try:
            with self._call_lock:
                self._conn.send(("stop", None, ()))
                if self._conn.poll(STOP_TIMEOUT):
                    self._conn.recv()
        except (OSError, EOFError):
            pass
        try:
            self._proc.wait(STOP_TIMEOUT)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait()
        self._close()

    def _kill(self):
        self._proc.kill()
        self._proc.wait()
        self._proc = None

    def _close(self):
        if self._state is not None:
            self._state.close()
            self._state = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None
        self._proc = None

    # ---------------------------------------------------------------- the bridge contract
    def read(self) -> JointStateData:
        """Latest measured state from shared memory (no system call, no lock)."""
        state = self._state.read(self.joint_names)
        if state is None:
            n = len(self.joint_names)
            return JointStateData(0.0, 0, self.joint_names, np.zeros(n), np.zeros(n), np.zeros(n))
        return state

    def call(self, name, *args):
        """Call method ``name`` of the hardware in the child (or read attribute ``name`` when
        no argument is given and it is not callable); re-raises the child's exception."""
        with self._call_lock:
            if self._conn is None:
                raise HardwareProcessError(f"hardware process {self.factory} is not running")
            try:
                self._conn.send(("call", name, args))
            except OSError:  # the process ended or stop() closed the connection meanwhile (EPIPE, EBADF)
                code = self._proc.poll() if self._proc is not None else None
                raise HardwareProcessError(f"hardware process {self.factory} ended (exit code {code})") from None
            reply = self._recv()
        if reply[0] == "error":
            raise reply[1]
        return reply[1]

    def _recv(self):
        try:
            return self._conn.recv()
        except (EOFError, OSError):
            code = self._proc.poll() if self._proc is not None else None
            raise HardwareProcessError(f"hardware process {self.factory} ended (exit code {code})") from None

    def status(self):
        return self.call("status")

    def cycle_periods_since(self, cycle):
        return self.call("cycle_periods_since", cycle)

    def write_chunk(self, chunk):
        return self.call("write_chunk", chunk)


# -------------------------------------------------------------------- the child
def _serve(conn, hardware):
    """Answer the parent's calls until it asks to stop or goes away."""
    while True:
        try:
            op, name, args = conn.recv()
        except (EOFError, OSError):
            return
        if op == "stop":
            return
        try:
            value = getattr(hardware, name)
            result = value(*args) if callable(value) else value
            conn.send(("ok", result))
        except Exception as exc:  # handed to the parent, which raises it
            conn.send(("error", exc))


def _pin_cycle_thread(hardware, cpu) -> str:
    """Pin only the hardware's cycle thread (``cycle_thread_native_id``) to ``cpu``: the serve
    thread must stay free to run elsewhere, or a CPU busy with realtime threads starves it."""
    tid = getattr(hardware, "cycle_thread_native_id", None)
    if cpu is None or tid is None:
        return "cycle thread not pinned"
    try:
        os.sched_setaffinity(tid, {int(cpu)})
        return f"cycle thread pinned to CPU {cpu}"
    except OSError as exc:
        return f"cycle thread not pinned (sched_setaffinity: {exc.strerror})"


def _raise_serve_thread(priority) -> str:
    """SCHED_FIFO ``priority`` (below the cycle's) for the thread answering the parent and, inherited,
    every thread the hardware starts: no thread that takes the child's GIL may be preempted by an
    ordinary process while it holds it (the cycle thread would wait behind it); 0 leaves it alone."""
    if priority <= 0:
        return "serve thread SCHED_OTHER"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(int(priority)))
        return f"serve thread SCHED_FIFO {priority}"
    except OSError as exc:
        return f"serve thread SCHED_OTHER (SCHED_FIFO refused: {exc.strerror})"


def _child_main():
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    sock.connect(os.environ["IM_HARDWARE_ADDRESS"])
    conn = connection.Connection(sock.detach())
    factory, args, kwargs, cpu, lock, serve_priority = conn.recv()
    setup = [lock_memory()] if lock else []
    # Before the hardware starts its threads: they inherit it (the cycle thread raises itself higher).
    setup.append(_raise_serve_thread(serve_priority))
    state = None
    try:
        module, attr = factory.split(":")
        hardware = getattr(importlib.import_module(module), attr)(*args, **kwargs)
        state = StateBlock(len(hardware.joint_names))
        hardware.state_sink = state
        hardware.start()
        setup.append(_pin_cycle_thread(hardware, cpu))
    except BaseException as exc:
        conn.send(("error", exc))
        if state is not None:
            state.close()
        return
    conn.send(("ready", state.name, tuple(hardware.joint_names), float(hardware.period), ", ".join(setup)))
    try:
        _serve(conn, hardware)
    finally:
        hardware.stop()
        hardware.state_sink = None
        try:
            conn.send(("stopped", None))
        except OSError:
            pass
        state.close()


if __name__ == "__main__":
    _child_main()
