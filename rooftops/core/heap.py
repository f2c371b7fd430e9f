"""The process heap: freed large arrays kept for reuse.

glibc hands every allocation above its mmap threshold (128 KiB at first, rising to
32 MiB as large blocks are freed) straight back to the kernel when it is freed, so
a segmentation that allocates and frees arrays of hundreds of MiB, stage after
stage, has the kernel fault every page of each one in afresh (about a quarter
of the run on a mesh of a million faces, in a fresh process).  Raising the
thresholds keeps the freed blocks in the heap for the next stage; the peak
resident memory stays what the live arrays need.  An application setting
(the CLI calls it), not a library one; a no-op where the C library is not glibc.
"""

from __future__ import annotations

import ctypes
import ctypes.util

#: mallopt parameters (malloc.h)
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3

#: blocks up to this size come from the heap, and the heap keeps up to this much free at its top
KEEP_BYTES = 1 << 30


def keep_freed_memory(keep_bytes: int = KEEP_BYTES) -> bool:
    """Keep freed blocks of up to ``keep_bytes`` for reuse (glibc ``mallopt``).  Returns
    whether the C library took the setting."""
    name = ctypes.util.find_library("c")
    try:
        libc = ctypes.CDLL(name) if name else None
        mallopt = libc.mallopt if libc is not None else None
    except (OSError, AttributeError):
        return False
    if mallopt is None:
        return False
    return bool(mallopt(_M_MMAP_THRESHOLD, int(keep_bytes))) and bool(mallopt(_M_TRIM_THRESHOLD, int(keep_bytes)))
