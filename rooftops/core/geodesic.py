"""Geodesic balls of a triangle mesh, gathered and summed by compiled kernels (numba).

The geodesic ball B(s) of a start vertex s and radius r holds the vertices
reached from s along mesh edges, in at most ``steps`` edges, without leaving
the Euclidean ball of radius r around s (a vertex u is entered when
``|x_u - x_s|² <= r²``).  That set is the Euclidean ball itself except where
the ball also catches another sheet of the surface (a thin parapet, the far
side of a steep ridge).  So, given per-vertex ``sheet`` normals, a ball is
the Euclidean one (a grid of cells of r finds it) unless it holds a vertex
whose sheet normal points away from its start's (negative dot product), and
then it is walked; without them every ball is walked.  With ``ring`` the
1-ring of s belongs to the ball as well, wherever its vertices lie (a walk
goes on only from those inside).

Each ball is gathered into a work array and what a caller wants of it (the
sum of per-vertex values, its members, the best of several balls for each
vertex) is taken before the next, so no (starts x vertices) matrix or list of
vertex pairs is built: balls of 400 vertices around each of a million
vertices are 4e8 pairs, 3 GiB as int64 pairs.  The balls of different starts
are independent and are gathered in parallel (``numba.prange``, chunks of
starts); every result is the same whatever the thread count.  The vertices
are relabelled cell by cell of the grid first, so that a ball's vertices lie
in a few runs of memory (twice as fast on a noisy million-face mesh as in a
mesher's order).

:class:`GeodesicBalls` holds a mesh's balls of one radius; its methods take
the starts.
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from rooftops.core.order import column_range, lexsort_rows, take
from rooftops.core.topology import index_like, vertex_neighbours

#: a walk takes at most this many edges from its start (a ball of a few median edges
#: is crossed in a handful; the limit only bounds walks along slivers)
WALK_STEPS = 64

#: parallel chunks of starts per thread (each chunk allocates two (n,) int64 work arrays:
#: a fixed count, not a fixed size, or their cost would grow with the square of the mesh)
CHUNKS_PER_THREAD = 4


def _chunks(k: int) -> int:
    return max(1, min(k, CHUNKS_PER_THREAD * numba.get_num_threads()))


@numba.njit(cache=True, nogil=True)
def _walk(s, g, stamp, queue):
    """The walked ball of s into ``queue[:count]`` (s first, then breadth-first, then with
    ``ring`` the 1-ring vertices outside the Euclidean ball); ``stamp`` (n,) marks the
    vertices seen from s (stamp s).  Returns count."""
    indptr, indices, vertices, r2, steps, ring = g[0], g[1], g[2], g[3], g[4], g[5]
    n = len(stamp)
    x0, y0, z0 = vertices[s, 0], vertices[s, 1], vertices[s, 2]
    stamp[s] = s
    queue[0] = s
    head, tail, outside, depth = 0, 1, 0, 0
    while head < tail and depth < steps:
        level_end = tail
        while head < level_end:
            v = queue[head]
            head += 1
            for p in range(indptr[v], indptr[v + 1]):
                u = indices[p]
                if stamp[u] == s:
                    continue
                stamp[u] = s
                dx, dy, dz = vertices[u, 0] - x0, vertices[u, 1] - y0, vertices[u, 2] - z0
                if not (dx * dx + dy * dy + dz * dz > r2):
                    queue[tail] = u
                    tail += 1
                elif ring and depth == 0:  # a member the walk does not go on from: kept at the back
                    outside += 1
                    queue[n - outside] = u
        depth += 1
    for q in range(outside):  # forward: the target never runs ahead of the source
        queue[tail + q] = queue[n - outside + q]
    return tail + outside


@numba.njit(cache=True, nogil=True)
def _gather(s, g, stamp, queue, near):
    """The ball of s into ``queue[:count]``; returns count (see the module docstring).
    ``near`` (19,) int64 caches the vertex ranges of the cells around the last start's
    cell (near[0]: that cell's key, -1: none; then up to 9 (first, end) pairs, -1 ends):
    the starts come cell by cell, so the grid is searched once per cell."""
    indptr, indices, vertices, r2, ring, sheet = g[0], g[1], g[2], g[3], g[5], g[6]
    if len(sheet) == 0:
        return _walk(s, g, stamp, queue)
    keys, ptr, cell, dims = g[7], g[8], g[9], g[10]
    x0, y0, z0 = vertices[s, 0], vertices[s, 1], vertices[s, 2]
    a0, a1, a2 = sheet[s, 0], sheet[s, 1], sheet[s, 2]
    cx, cy, cz = cell[s, 0], cell[s, 1], cell[s, 2]
    own = (cx * dims[1] + cy) * dims[2] + cz
    if near[0] != own:
        near[0] = own
        p = 1
        for ix in range(max(cx - 1, 0), min(cx + 2, dims[0])):
            for iy in range(max(cy - 1, 0), min(cy + 2, dims[1])):
                column = (ix * dims[1] + iy) * dims[2]
                near[p] = ptr[np.searchsorted(keys, column + max(cz - 1, 0))]
                near[p + 1] = ptr[np.searchsorted(keys, column + min(cz + 1, dims[2] - 1), side="right")]
                p += 2
        if p < len(near):
            near[p] = -1
    count = 0
    opposed = False
    for p in range(1, len(near), 2):
        if near[p] < 0:
            break
        for u in range(near[p], near[p + 1]):
                dx, dy, dz = vertices[u, 0] - x0, vertices[u, 1] - y0, vertices[u, 2] - z0
                if not (dx * dx + dy * dy + dz * dz > r2):
                    queue[count] = u
                    count += 1
                    if a0 * sheet[u, 0] + a1 * sheet[u, 1] + a2 * sheet[u, 2] < 0:
                        opposed = True
    if opposed:  # another sheet in the ball: the walk decides
        return _walk(s, g, stamp, queue)
    if ring:
        for p in range(indptr[s], indptr[s + 1]):
            u = indices[p]
            dx, dy, dz = vertices[u, 0] - x0, vertices[u, 1] - y0, vertices[u, 2] - z0
            if dx * dx + dy * dy + dz * dz > r2:
                queue[count] = u
                count += 1
    return count


@numba.njit(cache=True, nogil=True, parallel=True)
def _ball_sums(g, starts, values, dest, rowptr, chunks):
    """(k, c) sums of values (n, c) over the balls of ``starts`` (k,) and (k,) member counts,
    those of ball i in row ``dest[i]`` (a permutation of 0..k-1), and, where ``rowptr``
    (k + 1,) is given (else empty), the members as CSR columns (rowptr[-1],) (row i the
    ball of ``starts[i]``, in gathering order)."""
    n, c = values.shape
    k = len(starts)
    out = np.zeros((k, c))
    count = np.zeros(k, dtype=np.int64)
    fill = len(rowptr) == k + 1
    cols = np.empty(rowptr[-1] if fill else 0, dtype=np.int64)
    size = (k + chunks - 1) // chunks
    for chunk in numba.prange(chunks):
        stamp = np.full(n, -1, dtype=np.int64)
        queue = np.empty(n, dtype=np.int64)
        near = np.full(19, -1, dtype=np.int64)
        for i in range(chunk * size, min(k, (chunk + 1) * size)):
            m = _gather(starts[i], g, stamp, queue, near)
            row = dest[i]
            for q in range(m):
                u = queue[q]
                for j in range(c):
                    out[row, j] += values[u, j]
            count[row] = m
            if fill:
                cols[rowptr[i]:rowptr[i] + m] = queue[:m]
    return out, count, cols


@numba.njit(cache=True, nogil=True)
def _best_plane(g, starts, x, mu, normal, residual, index):
    """(n,) for every vertex u the ball i (of those holding it) of the least
    ``residual[i] + ((x[u] - mu[i]) . normal[i])²``, on ties the one of the least
    ``index[i]`` (the caller's order of the starts); -1 where no ball holds u.  One ball
    after another (a vertex's minimum is over the balls of many starts)."""
    n = len(g[2])
    best = np.full(n, -1, dtype=np.int64)
    cost = np.full(n, np.inf)
    stamp = np.full(n, -1, dtype=np.int64)
    queue = np.empty(n, dtype=np.int64)
    near = np.full(19, -1, dtype=np.int64)
    for i in range(len(starts)):
        m = _gather(starts[i], g, stamp, queue, near)
        for q in range(m):
            u = queue[q]
            d = ((x[u, 0] - mu[i, 0]) * normal[i, 0] + (x[u, 1] - mu[i, 1]) * normal[i, 1]
                 + (x[u, 2] - mu[i, 2]) * normal[i, 2])
            e = residual[i] + d * d
            if e < cost[u] or (e == cost[u] and index[i] < index[best[u]]):
                cost[u] = e
                best[u] = i
    return best


@numba.njit(cache=True, nogil=True, parallel=True)
def _cells(v, lo, size):
    """(n, 3) the grid cell of each vertex of v (n, 3): floor((v - lo) / size)."""
    out = np.empty((len(v), 3), dtype=np.int64)
    for i in numba.prange(len(v)):
        for c in range(3):
            out[i, c] = np.int64(np.floor((v[i, c] - lo[c]) / size))
    return out


class GeodesicBalls:
    """The geodesic balls of radius ``radius`` of one mesh (vertices (n, 3), edges (e, 2)),
    around any starts: ``steps``, ``ring`` and ``sheet`` ((n, 3) normals for the
    other-sheet test; None: every ball walked) as in the module docstring.  Built once
    (the graph and vertices relabelled cell by cell of a grid of cells of the radius, and
    the grid: sorted cell keys, each cell's first vertex, each vertex's cell, the grid's
    size), asked as often as needed."""

    def __init__(self, vertices: np.ndarray, edges: np.ndarray, radius: float, *, steps: int = WALK_STEPS,
                 ring: bool = False, sheet: np.ndarray | None = None):
        v = np.asarray(vertices, dtype=np.float64)
        n = len(v)
        if sheet is not None and np.shape(sheet) != (n, 3):
            raise ValueError(f"geodesic balls: sheet normals must be ({n}, 3), got {np.shape(sheet)}")
        cell = _cells(np.ascontiguousarray(v), column_range(v)[0], radius if radius > 0 else 1.0) if n else \
            np.zeros((0, 3), dtype=np.int64)
        self.label = lexsort_rows(cell) if n else np.zeros(0, dtype=np.int64)  # new label -> vertex
        self.rank = np.empty(n, dtype=np.int64)
        self.rank[self.label] = np.arange(n)
        rank = self.rank.astype(index_like(n).dtype)  # the graph in int32 where it fits
        indptr, indices = vertex_neighbours(take(rank, np.asarray(edges).reshape(-1)).reshape(-1, 2), n)
        del rank
        cell = take(cell, self.label)
        dims = cell.max(axis=0) + 1 if n else np.ones(3, dtype=np.int64)
        key = (cell[:, 0] * dims[1] + cell[:, 1]) * dims[2] + cell[:, 2]
        first = np.flatnonzero(np.r_[True, key[1:] != key[:-1]]) if n else np.zeros(0, dtype=np.int64)
        sheet32 = np.zeros((0, 3), dtype=np.float32) if sheet is None else \
            take(np.asarray(sheet, dtype=np.float32), self.label)
        self.n = n
        self.g = (indptr, indices, take(v, self.label),
                  float(radius) ** 2, int(steps), bool(ring), sheet32, np.ascontiguousarray(key[first]),
                  np.r_[first, n].astype(np.int64), np.ascontiguousarray(cell), dims.astype(np.int64))

    def _starts(self, starts):
        """The starts in the new labels, sorted (ball i is the caller's start order[i]), and order."""
        starts = np.asarray(starts, dtype=np.int64)
        if len(starts) == self.n and np.array_equal(starts, np.arange(self.n)):  # every vertex
            return np.arange(self.n), self.label
        starts = take(self.rank, starts)
        order = np.argsort(starts, kind="stable")
        return starts[order], order

    def relabel(self, values: np.ndarray) -> np.ndarray:
        """``values`` (n, ...) of the vertices in the balls' own vertex order (row i: vertex
        ``label[i]``): what :meth:`sums` takes with ``relabelled=True`` (a caller that frees
        its own array then holds one copy, not two)."""
        return take(np.asarray(values, dtype=np.float64), self.label)

    def sums(self, starts: np.ndarray, values: np.ndarray, *, relabelled: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Sums (k, c) of ``values`` (n, c) over the balls of ``starts`` (k,), and the balls'
        member counts (k,) int64, in the order of ``starts``; ``relabelled``: ``values``
        are already in the balls' vertex order (:meth:`relabel`)."""
        values = np.asarray(values)
        if values.ndim != 2 or len(values) != self.n:
            raise ValueError(f"geodesic balls: values must be ({self.n}, c), got {values.shape}")
        walk, order = self._starts(starts)
        vals = np.ascontiguousarray(values, dtype=np.float64) if relabelled else self.relabel(values)
        sums, count, _ = self._sums(walk, vals, order)
        return sums, count

    def _sums(self, walk, values, dest, rowptr=np.zeros(0, dtype=np.int64)):
        return _ball_sums(self.g, walk, values, dest, rowptr, _chunks(len(walk)))

    def members(self, starts: np.ndarray) -> sp.csr_matrix:
        """(k, n) CSR of ones (float32, indices sorted): row i the ball of ``starts[i]``.  For
        tests and small row sets: the sums and the best ball need no matrix."""
        walk, order = self._starts(starts)
        none, same = np.zeros((self.n, 0)), np.arange(len(walk))
        _, count, _ = self._sums(walk, none, same)
        ptr = np.zeros(len(count) + 1, dtype=np.int64)
        np.cumsum(count, out=ptr[1:])
        _, _, cols = self._sums(walk, none, same, ptr)
        at = np.lexsort((self.label[cols], np.repeat(order, count)))
        rowptr = np.zeros(len(count) + 1, dtype=np.int64)
        rowptr[1:][order] = count
        np.cumsum(rowptr, out=rowptr)
        return sp.csr_matrix((np.ones(len(cols), dtype=np.float32), self.label[cols][at], rowptr),
                             shape=(len(count), self.n))

    def best(self, starts: np.ndarray, x: np.ndarray, mu: np.ndarray, normal: np.ndarray,
             residual: np.ndarray) -> np.ndarray:
        """(n,) for each vertex the ball (index into ``starts``) among those that hold it
        whose plane (centroid ``mu`` (k, 3), unit ``normal`` (k, 3), ``residual`` (k,))
        fits it best: the least residual plus squared distance of ``x[u]`` (n, 3) to the
        plane, the first ball on ties; -1 where no ball holds the vertex."""
        walk, order = self._starts(starts)
        planes = [np.ascontiguousarray(np.asarray(a, dtype=np.float64)[order]) for a in (mu, normal, residual)]
        x = np.ascontiguousarray(np.asarray(x, dtype=np.float64)[self.label])
        best = _best_plane(self.g, walk, x, *planes, order)
        out = np.full(self.n, -1, dtype=np.int64)
        out[self.label] = np.where(best >= 0, order[np.maximum(best, 0)], -1)
        return out

    def cover(self, starts: np.ndarray) -> np.ndarray:
        """(n,) bool: the vertices that a ball of ``starts`` holds (:meth:`best` of planes
        that fit every vertex alike)."""
        k = len(starts)
        return self.best(starts, np.zeros((self.n, 3)), np.zeros((k, 3)), np.zeros((k, 3)), np.zeros(k)) >= 0
