"""Process-wide glibc ``malloc`` settings for the processes that plan and time motions.

The planner and the trajectory server build and drop numpy arrays of 0.1-2 MB by the thousand (the
Fourier-Motzkin pairs of the time parameterization's grid, the 0.25 ms verification samples of a jerk-limited
timing). glibc serves every block above its ``M_MMAP_THRESHOLD`` (128 KiB at start, raised up to 32 MiB as such
blocks are freed) with a fresh ``mmap`` and gives freed memory at the top of the heap back to the kernel above
``M_TRIM_THRESHOLD``: each new array then page-faults again, page by page. On a virtual machine a minor fault
can cost several microseconds: planning 40 random 4-item blended sequences took 465,000 minor faults with
glibc's defaults and 20,000 with the settings below, for the same results; the process's peak memory grew by
3 MB. The time that saves depends on the host: 17 % of the planning time in one hour of this VM, nothing
measurable in another (``test/bench/sequence_bench.py`` and its ``--malloc-defaults``, docs/sequences.md).

A program that plans with the core API in a process of its own gets the same by calling
:func:`keep_freed_memory` once at its start.

:func:`keep_freed_memory` sets both thresholds once (``mallopt(3)``), so freed blocks stay in the process and
are reused. It is the non-realtime half of the usual realtime memory set-up (``mallopt`` plus ``mlockall``,
see :func:`industrial_motion.hardware.process.lock_memory`): memory is kept, not locked.
"""
import ctypes
import ctypes.util

#: mallopt(3) parameters (malloc.h).
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3
#: Blocks up to this size come from the heap, not from a fresh mmap, bytes.
MMAP_THRESHOLD = 64 << 20
#: Free memory at the top of the heap kept for reuse instead of being returned to the kernel, bytes.
TRIM_THRESHOLD = 256 << 20


def keep_freed_memory(mmap_threshold: int = MMAP_THRESHOLD, trim_threshold: int = TRIM_THRESHOLD) -> str:
    """Set glibc's ``M_MMAP_THRESHOLD`` and ``M_TRIM_THRESHOLD`` (bytes) for this process; returns what was
    done, for the log (a libc without ``mallopt``, e.g. musl, is left alone and said so)."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c"))
        mallopt = libc.mallopt
    except (OSError, AttributeError, TypeError) as exc:
        return f"malloc settings left at their defaults (no mallopt: {exc})"
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    if mallopt(M_MMAP_THRESHOLD, mmap_threshold) != 1 or mallopt(M_TRIM_THRESHOLD, trim_threshold) != 1:
        return "malloc settings left at their defaults (mallopt refused them)"
    return f"freed memory kept for reuse (mmap threshold {mmap_threshold >> 20} MiB, trim threshold " \
           f"{trim_threshold >> 20} MiB)"
