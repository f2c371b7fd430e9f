"""The compiled kernels' runtime loaded before the timed work (rooftops.core.warmup)."""

import subprocess
import sys


def test_warm_up_starts_the_thread_pool_in_a_fresh_process():
    # numba.threading_layer() raises until a parallel kernel has run
    code = ("import numba; from rooftops.core.warmup import warm_up; t = warm_up(); "
            "print(numba.threading_layer(), t >= 0, warm_up() < t)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    layer, ran, second_faster = out.stdout.split()
    assert layer in ("omp", "workqueue", "tbb") and ran == "True" and second_faster == "True"
