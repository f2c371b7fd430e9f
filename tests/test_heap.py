"""core.heap: glibc keeps freed large blocks when asked (the CLI asks)."""

import platform
import subprocess
import sys

import pytest


@pytest.mark.skipif(platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only")
def test_freed_arrays_are_reused_without_new_page_faults():
    # in a fresh process: a 200 MiB array allocated, touched and freed ten times faults its
    # pages in every time by default, and once when the heap keeps the freed block
    code = """
import resource, sys
import numpy as np
from rooftops.core.heap import keep_freed_memory
if sys.argv[1] == "keep":
    assert keep_freed_memory()
before = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
for _ in range(10):
    a = np.ones(25_000_000)
    del a
print(resource.getrusage(resource.RUSAGE_SELF).ru_minflt - before)
"""
    faults = {mode: int(subprocess.run([sys.executable, "-c", code, mode], check=True, capture_output=True,
                                       text=True).stdout) for mode in ("default", "keep")}
    # (transparent huge pages make a fault cover 4 KiB or 2 MiB: compare the two runs)
    assert faults["keep"] * 5 < faults["default"], faults
