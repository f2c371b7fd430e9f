"""The compiled kernels' runtime, loaded once per process before the work is timed.

The first call of any cached numba kernel in a process loads numba's typing and
target registries (about 0.3 s), and the first parallel kernel starts the thread
pool.  Both are fixed costs of the process, paid whatever the mesh size; without
this they land in whichever stage runs first (the intake), and its timing reads as
if it were slow.  The CLI and the speed benchmarks call :func:`warm_up` once,
before they read the mesh, and report its time as start-up.
"""

from __future__ import annotations

import time

import numba
import numpy as np


@numba.njit(cache=True, nogil=True, parallel=True)
def _touch(x):
    out = np.empty_like(x)
    for i in numba.prange(len(x)):
        out[i] = x[i] + 1.0
    return out


def warm_up() -> float:
    """Load numba's runtime and start its thread pool; returns the seconds it took."""
    t = time.perf_counter()
    _touch(np.zeros(4 * numba.get_num_threads()))
    return time.perf_counter() - t
