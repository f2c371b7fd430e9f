"""Stable orderings of large arrays.

numpy's stable sort of float64 is a merge sort, several times slower than its
vectorised quicksort; :func:`stable_argsort` gives the stable order from the
quicksort's, its runs of equal values put in index order by one compiled pass.
"""

from __future__ import annotations

import numba
import numpy as np


def stable_argsort(values: np.ndarray) -> np.ndarray:
    """(m,) int64, the order of ``np.argsort(values, kind="stable")`` for values (m,)
    (NaNs last, in index order, as numpy puts them)."""
    values = np.asarray(values)
    if values.ndim != 1:
        raise ValueError(f"stable_argsort: values must be (m,), got {values.shape}")
    if not np.issubdtype(values.dtype, np.floating):  # numpy sorts integers by radix already
        return np.argsort(values, kind="stable").astype(np.int64, copy=False)
    values = values.astype(np.float64, copy=False)
    order = np.argsort(values, kind="quicksort").astype(np.int64, copy=False)
    _ties_in_order(values, order)
    return order


@numba.njit(cache=True, nogil=True)
def _ties_in_order(values, by_value):
    """Put each run of equal values of the order ``by_value`` (m,) in index order, in place."""
    m = len(values)
    seen = np.zeros(m, dtype=np.bool_)
    i = 0
    while i < m:
        j = i + 1
        x = values[by_value[i]]
        while j < m and (values[by_value[j]] == x or (np.isnan(x) and np.isnan(values[by_value[j]]))):
            j += 1
        if 1 < j - i <= 32:  # a short run: an insertion sort
            for p in range(i + 1, j):
                f = by_value[p]
                q = p - 1
                while q >= i and by_value[q] > f:
                    by_value[q + 1] = by_value[q]
                    q -= 1
                by_value[q + 1] = f
        elif j - i > 32:
            lo, hi = by_value[i:j].min(), by_value[i:j].max()
            if hi - lo <= 8 * (j - i):  # a dense run (a plane of equal angles): read back in order
                for p in range(i, j):
                    seen[by_value[p]] = True
                p = i
                for f in range(lo, hi + 1):
                    if seen[f]:
                        by_value[p] = f
                        p += 1
                        seen[f] = False
            elif j - i <= 4096:
                by_value[i:j] = np.sort(by_value[i:j])
            else:
                _radix_ids(by_value[i:j], lo, hi)
        i = j


@numba.njit(cache=True, nogil=True)
def _radix_ids(ids, lo, hi):
    """Sort distinct ids in lo..hi in place (an LSD radix sort by 16-bit digits of id - lo)."""
    tmp = np.empty_like(ids)
    count = np.empty(65537, dtype=np.int64)
    shift = 0
    while (hi - lo) >> shift:
        count[:] = 0
        for x in ids:
            count[((x - lo) >> shift & 65535) + 1] += 1
        for d in range(65536):
            count[d + 1] += count[d]
        for x in ids:
            d = (x - lo) >> shift & 65535
            tmp[count[d]] = x
            count[d] += 1
        ids[:] = tmp
        shift += 16
