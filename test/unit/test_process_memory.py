"""process_memory.keep_freed_memory: freed numpy arrays stay in the process and are reused without page faults.

Each case runs in a child interpreter (mallopt is process-wide): 100 rounds of eight 1 MiB arrays made and
dropped together, the pattern of the time parameterization's temporaries, counting minor page faults.
"""
import subprocess
import sys

from industrial_motion.process_memory import keep_freed_memory

ROUNDS_SCRIPT = """
import resource, sys
import numpy as np
if sys.argv[1] == "keep":
    from industrial_motion.process_memory import keep_freed_memory
    print(keep_freed_memory(), file=sys.stderr)
def batch():
    arrays = [np.ones(1 << 17) for _ in range(8)]  # 8 x 1 MiB
    return sum(float(a[0]) for a in arrays)
batch()  # the first touch of the pages faults in any case
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(100):
    batch()
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""
PAGES_PER_ROUND = 8 * (1 << 20) // 4096


def _faults(mode):
    out = subprocess.run([sys.executable, "-c", ROUNDS_SCRIPT, mode], capture_output=True, text=True, check=True)
    return int(out.stdout.strip()), out.stderr


def test_freed_arrays_are_reused_without_page_faults():
    faults, log = _faults("keep")
    assert "freed memory kept for reuse" in log
    assert faults < 0.05 * 100 * PAGES_PER_ROUND, f"{faults} minor faults in 100 rounds of 8 MiB"


def test_with_glibc_defaults_the_same_rounds_fault_page_by_page():
    # the measurement above can see what it rules out: glibc's defaults return the 8 MiB each round
    faults, _ = _faults("defaults")
    assert faults > 0.5 * 100 * PAGES_PER_ROUND, f"only {faults} minor faults in 100 rounds of 8 MiB"


def test_the_result_says_what_was_set():
    assert keep_freed_memory(32 << 20, 128 << 20) == \
        "freed memory kept for reuse (mmap threshold 32 MiB, trim threshold 128 MiB)"
