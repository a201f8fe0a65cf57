"""Every benchmark under test/bench/ imports: its names from the package and from the other benches
and test fixtures still exist (a bench is run by hand, so nothing else notices when a rename breaks one).

Each bench is imported in a fresh interpreter with test/bench on sys.path, as ``python3 test/bench/X.py``
runs it; ``main()`` is not called (every bench guards it with ``if __name__ == "__main__"``).
"""
import glob
import os
import subprocess
import sys

import pytest

BENCH_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bench")
BENCHES = sorted(os.path.splitext(os.path.basename(p))[0] for p in glob.glob(os.path.join(BENCH_DIR, "*.py")))


def test_benches_found():
    assert "jerk_bench" in BENCHES and "timing_robustness_bench" in BENCHES, BENCHES


@pytest.mark.parametrize("name", BENCHES)
def test_bench_imports(name):
    code = f"import sys; sys.path.insert(0, {BENCH_DIR!r}); import {name}; assert callable({name}.main)"
    proc = subprocess.run([sys.executable, "-c", code], cwd=BENCH_DIR, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, f"test/bench/{name}.py does not import:\n{proc.stderr[-3000:]}"
