"""Stable orderings of large arrays, and gathers by them.

numpy's stable sorts are merge sorts (``np.lexsort``: one per column), several
times slower than its vectorised quicksort.  :func:`stable_argsort` gives the
stable order of values from the quicksort's, its runs of equal values put in
index order by one compiled pass; :func:`lexsort_rows` sorts integer rows by
counting and radix passes, linear in their number.  Sums per region over a pass
of a mesh's faces run in parallel over a fixed number of runs of faces
(:func:`run_count`), each in order, the runs added in order (:func:`add_runs`);
scatters into per-vertex arrays run in parallel over ranges of vertices, each
thread reading every item and writing only its own range (:func:`run_range`:
the order of a serial pass, whatever the thread count).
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
def insertion_sort(a, lo, hi):
    """Sort a[lo:hi] in place, ascending (stable): for the few dozen items of a bucket."""
    for i in range(lo + 1, hi):
        x = a[i]
        j = i - 1
        while j >= lo and a[j] > x:
            a[j + 1] = a[j]
            j -= 1
        a[j + 1] = x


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
        if 1 < j - i <= 32:  # a short run
            insertion_sort(by_value, i, j)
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


def lexsort_rows(a: np.ndarray) -> np.ndarray:
    """(n,) int64, the order of ``np.lexsort(a.T[::-1])`` for integer rows a (n, k): by the
    first column, ties by the next, the rest in row order.  An LSD radix sort (16-bit
    digits of each column's offset from its minimum), linear in n."""
    a = np.asarray(a)
    if a.ndim != 2 or not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"lexsort_rows: rows must be an (n, k) integer array, got {a.dtype} {a.shape}")
    a = np.ascontiguousarray(a, dtype=np.int64)
    if len(a) == 0:
        return np.zeros(0, dtype=np.int64)
    lo, hi = column_range(a)
    span = (hi - lo).astype(np.uint64)  # int64 differences fit uint64
    if a.shape[1] > 1 and span[0] < 4 * len(a):  # a dense first column (vertex ids): bucket by it
        return _bucket_rows(a, lo[0], int(span[0]))
    return _lexsort_rows(a, lo, span)


@numba.njit(cache=True, nogil=True)
def column_range(a):
    """(k,), (k,): the least and greatest value of each column of a (n, k), n > 0, in one
    pass over the rows (numpy's reductions along the long axis of thin rows are slow)."""
    lo = a[0].copy()
    hi = a[0].copy()
    for i in range(1, len(a)):
        for c in range(a.shape[1]):
            x = a[i, c]
            if x < lo[c]:
                lo[c] = x
            elif x > hi[c]:
                hi[c] = x
    return lo, hi


@numba.njit(cache=True, nogil=True)
def _bucket_rows(a, lo0, span0):
    """A counting sort by the first column, then each bucket by the others: insertion
    (short buckets) or :func:`_lexsort_rows` (long ones), both stable."""
    n, k = a.shape
    start = np.zeros(span0 + 2, dtype=np.int64)
    for i in range(n):
        start[a[i, 0] - lo0 + 1] += 1
    for b in range(span0 + 1):
        start[b + 1] += start[b]
    fill = start[:-1].copy()
    order = np.empty(n, dtype=np.int64)
    for i in range(n):
        b = a[i, 0] - lo0
        order[fill[b]] = i
        fill[b] += 1
    for b in range(span0 + 1):
        s, e = start[b], start[b + 1]
        if e - s > 64:
            rest = np.empty((e - s, k - 1), dtype=np.int64)
            for i in range(e - s):
                rest[i] = a[order[s + i], 1:]
            rlo = np.empty(k - 1, dtype=np.int64)
            rspan = np.empty(k - 1, dtype=np.uint64)
            for c in range(k - 1):
                rlo[c] = rest[:, c].min()
                rspan[c] = np.uint64(rest[:, c].max() - rlo[c])
            sub = _lexsort_rows(rest, rlo, rspan)
            order[s:e] = order[s:e][sub]
            continue
        for i in range(s + 1, e):
            x = order[i]
            j = i - 1
            while j >= s:
                y = order[j]
                greater = False
                for c in range(1, k):  # row y after row x in the other columns?
                    if a[y, c] != a[x, c]:
                        greater = a[y, c] > a[x, c]
                        break
                if not greater:
                    break
                order[j + 1] = y
                j -= 1
            order[j + 1] = x
    return order


@numba.njit(cache=True, nogil=True)
def _lexsort_rows(a, lo, span):
    n, k = a.shape
    order = np.arange(n)
    keys = np.empty(n, dtype=np.uint64)
    tmp_order = np.empty(n, dtype=np.int64)
    tmp_keys = np.empty(n, dtype=np.uint64)
    count = np.empty(65537, dtype=np.int64)
    for c in range(k - 1, -1, -1):  # least significant column first
        for i in range(n):
            keys[i] = np.uint64(a[order[i], c] - lo[c])
        shift = np.uint64(0)
        while shift < 64 and (span[c] >> shift) > 0:
            count[:] = 0
            for i in range(n):
                count[((keys[i] >> shift) & np.uint64(65535)) + 1] += 1
            if count.max() < n:  # a digit every row shares sorts nothing
                for d in range(65536):
                    count[d + 1] += count[d]
                for i in range(n):
                    d = (keys[i] >> shift) & np.uint64(65535)
                    tmp_order[count[d]] = order[i]
                    tmp_keys[count[d]] = keys[i]
                    count[d] += 1
                order, tmp_order = tmp_order, order
                keys, tmp_keys = tmp_keys, keys
            shift += np.uint64(16)
    return order


#: bits of a cell index per axis in :func:`spatial_order`'s codes (3 x 21 = 63: an int64)
MORTON_BITS = 21


def spatial_order(points: np.ndarray, cell: float) -> np.ndarray:
    """(n,) int64: an order of points (n, 3) along a Z-order (Morton) curve of cubic cells
    of size ``cell`` (doubled until the points' extent fits :data:`MORTON_BITS` bits per
    axis), the points of one cell in index order: points near each other in space come
    near each other in the order, so the passes over a mesh renumbered by it read
    memory in runs, not across the whole mesh.  Radix passes, linear in n."""
    points = np.ascontiguousarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"spatial_order: points must be (n, 3), got {points.shape}")
    if not cell > 0:
        raise ValueError(f"spatial_order: the cell size must be positive, got {cell}")
    if len(points) == 0:
        return np.zeros(0, dtype=np.int64)
    lo, hi = column_range(points)
    size = float(cell)
    while float((hi - lo).max()) / size >= 2**MORTON_BITS - 1:
        size *= 2.0
    return lexsort_rows(_morton_codes(points, lo, size)[:, None])


@numba.njit(cache=True, nogil=True, inline="always")
def _spread(x):
    """The 21 low bits of x moved to every third bit (bit i to bit 3 i)."""
    x &= 0x1FFFFF
    x = (x | (x << 32)) & 0x1F00000000FFFF
    x = (x | (x << 16)) & 0x1F0000FF0000FF
    x = (x | (x << 8)) & 0x100F00F00F00F00F
    x = (x | (x << 4)) & 0x10C30C30C30C30C3
    x = (x | (x << 2)) & 0x1249249249249249
    return x


@numba.njit(cache=True, nogil=True, parallel=True)
def _morton_codes(points, lo, size):
    out = np.empty(len(points), dtype=np.int64)
    for i in numba.prange(len(points)):
        x = np.int64((points[i, 0] - lo[0]) / size)
        y = np.int64((points[i, 1] - lo[1]) / size)
        z = np.int64((points[i, 2] - lo[2]) / size)
        out[i] = _spread(x) | (_spread(y) << 1) | (_spread(z) << 2)
    return out


def unique_inverse(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(a, return_inverse=True)`` for an integer array a (m,): the distinct
    values ascending (k,) and each item's index among them (m,) int64.  Labels span
    little more than their count, so a table over the span replaces numpy's sort."""
    a = np.asarray(a)
    if a.ndim != 1 or not np.issubdtype(a.dtype, np.integer):
        raise ValueError(f"unique_inverse: a must be an (m,) integer array, got {a.dtype} {a.shape}")
    if len(a) == 0:
        return a[:0].copy(), np.zeros(0, dtype=np.int64)
    lo, hi = column_range(a.reshape(-1, 1))
    span = int(hi[0]) - int(lo[0])
    if span > 4 * len(a) + 4096:  # sparse values: numpy's sort
        uniq, inverse = np.unique(a, return_inverse=True)
        return uniq, inverse.reshape(-1).astype(np.int64, copy=False)
    index, inverse = _table_inverse(np.ascontiguousarray(a, dtype=np.int64), int(lo[0]), span)
    return (index + lo[0]).astype(a.dtype), inverse


@numba.njit(cache=True, nogil=True)
def _table_inverse(a, lo, span):
    present = np.zeros(span + 1, dtype=np.int64)
    for x in a:
        present[x - lo] = 1
    k = 0
    for v in range(span + 1):
        if present[v]:
            present[v] = k
            k += 1
        else:
            present[v] = -1
    values = np.empty(k, dtype=np.int64)
    inverse = np.empty(len(a), dtype=np.int64)
    for v in range(span + 1):
        if present[v] >= 0:
            values[present[v]] = v
    for i in range(len(a)):
        inverse[i] = present[a[i] - lo]
    return values, inverse


def take(a: np.ndarray, index: np.ndarray) -> np.ndarray:
    """``a[index]`` for a (n,) or (n, c) and int index (k,): the rows gathered by a
    parallel compiled loop (numpy's fancy indexing of large arrays runs on one core, and
    several times slower on random rows); the same values, contiguous."""
    a = np.asarray(a)
    index = np.asarray(index)
    if not np.issubdtype(index.dtype, np.integer):
        index = index.astype(np.int64)
    if a.ndim not in (1, 2) or index.ndim != 1:
        raise ValueError(f"take: a must be (n,) or (n, c) and index (k,), got {a.shape} and {index.shape}")
    low = int(index.min()) if len(index) else 0
    if len(index) and (low < -len(a) or int(index.max()) >= len(a)):
        raise IndexError(f"take: index out of range for {len(a)} rows")
    index = np.where(index < 0, index + len(a), index) if low < 0 else index
    if len(index) < 65536 or not a.dtype.isnative or a.dtype.kind not in "biuf":
        return np.ascontiguousarray(a[index])
    a = np.ascontiguousarray(a)
    return _take(a.reshape(len(a), -1), index).reshape((len(index),) + a.shape[1:])


@numba.njit(cache=True, nogil=True, parallel=True)
def _take(a, index):
    out = np.empty((len(index), a.shape[1]), dtype=a.dtype)
    for i in numba.prange(len(index)):
        r = index[i]
        for j in range(a.shape[1]):
            out[i, j] = a[r, j]
    return out


#: a pass that sums per region is split into this many runs of faces at most (:func:`run_count`)
SUM_RUNS = 8


@numba.njit(cache=True, nogil=True, inline="always")
def run_count(m, n):
    """Runs for a parallel pass over m items that sums into n per-region rows: :data:`SUM_RUNS`,
    or fewer where a run's own (n, k) array would outweigh its 4 n items.  A count fixed by
    m and n, not by the threads, so the sums are the same floats on every machine."""
    return max(1, min(SUM_RUNS, m // max(4 * n, 1)))


@numba.njit(cache=True, nogil=True)
def add_runs(part):
    """(n, ...) the sum of the runs' arrays part (c, n, ...), added in run order."""
    out = part[0].copy()
    for c in range(1, len(part)):
        out += part[c]
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def run_range(c, runs, n):
    """(lo, hi): run c of ``runs`` equal runs of 0..n-1 (the items one run of a parallel sum
    takes, or the vertices one thread owns in a parallel scatter)."""
    size = -(-n // max(runs, 1))
    return c * size, min(n, (c + 1) * size)
