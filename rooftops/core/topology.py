"""Edge topology and per-face geometry of a triangle mesh as flat arrays, by compiled passes (numba).

Edge slot k of face f is the edge opposite corner k, i.e. the edge between
corners (k+1) % 3 and (k+2) % 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse as sp

from rooftops.core.order import add_runs, insertion_sort, run_count, run_range, unique_inverse


@dataclass(frozen=True)
class Topology:
    """edges        : (e, 2) sorted vertex pairs
    face_edges   : (m, 3) edge index of each face's slot k (opposite corner k)
    edge_count   : (e,) number of faces on each edge (1 boundary, 2 manifold, >2 non-manifold)
    edge_faces   : (e, 2) the two faces of manifold edges, -1 elsewhere
    neighbour    : (m, 3) face across slot k (-1 on boundary / non-manifold edges)

    The arrays are int32 when every vertex, face and half-edge index fits in it, else int64.
    """

    edges: np.ndarray
    face_edges: np.ndarray
    edge_count: np.ndarray
    edge_faces: np.ndarray
    neighbour: np.ndarray

    @property
    def manifold(self) -> np.ndarray:
        return self.edge_count == 2


def slot_edges(faces: np.ndarray) -> np.ndarray:
    """(m, 3, 2) vertex pairs of each face's three slots (slot k is opposite corner k)."""
    return faces[:, [[1, 2], [2, 0], [0, 1]]]


def topology(faces: np.ndarray) -> Topology:
    """The edge topology of faces (m, 3): the edges in order of their (low, high) vertex
    pair, each face's edges, and the faces on each edge.  Compiled passes: the
    half-edges bucketed by their low vertex (a counting sort), each bucket sorted by the
    high vertex (a stable insertion sort: the order of a stable sort of the pair keys),
    the runs of equal pairs numbered as edges."""
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    m = len(faces)
    n = int(faces.max()) + 1 if m else 0
    lo, hi = _half_edges(faces)
    start = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.bincount(lo, minlength=n), out=start[1:])
    order = _bucket(lo, hi, start, numba.get_num_threads())
    # int32 where every index fits (half the memory: the topology is kept while a mesh lives)
    like = index_like(max(n, 3 * m))
    first, edge = _number_edges(order, lo, hi, like)
    edges, count, edge_faces = _edge_arrays(order, first, lo, hi, like)
    face_edges = edge.reshape(m, 3)
    return Topology(edges, face_edges, count, edge_faces, _neighbours(face_edges, count, edge_faces, like))


def index_like(largest: int) -> np.ndarray:
    """An empty int32 array where every index up to ``largest`` fits in int32, else int64:
    the kernels' output index type (half the memory of int64 for the arrays a mesh keeps)."""
    return np.zeros(0, dtype=np.int32 if largest < 2**31 else np.int64)


#: buckets longer than this are sorted by a merge sort, not by insertion
_INSERTION_MAX = 32


@numba.njit(cache=True, nogil=True, parallel=True)
def _half_edges(faces):
    """(3m,) low and high vertex of half-edge h = 3 face + slot."""
    m = len(faces)
    lo = np.empty(3 * m, dtype=np.int64)
    hi = np.empty(3 * m, dtype=np.int64)
    for f in numba.prange(m):
        for k in range(3):
            a, b = faces[f, (k + 1) % 3], faces[f, (k + 2) % 3]
            lo[3 * f + k] = min(a, b)
            hi[3 * f + k] = max(a, b)
    return lo, hi


@numba.njit(cache=True, nogil=True, parallel=True)
def _bucket(lo, hi, start, threads):
    """The half-edges in the order of a stable sort of their (lo, hi) pairs: a counting
    sort by lo in parallel over ranges of lo (each thread reads every half-edge and fills
    only its own buckets, in half-edge order), then each bucket sorted by hi."""
    n = len(start) - 1
    order = np.empty(len(lo), dtype=np.int64)
    for t in numba.prange(threads):
        first, last = run_range(t, threads, n)
        fill = start[first:last].copy()
        for i in range(len(lo)):
            v = lo[i]
            if first <= v < last:
                order[fill[v - first]] = i
                fill[v - first] += 1
    for v in numba.prange(n):
        a, b = start[v], start[v + 1]
        if b - a > _INSERTION_MAX:
            run = order[a:b].copy()
            order[a:b] = run[np.argsort(hi[run], kind="mergesort")]
            continue
        for i in range(a + 1, b):
            x = order[i]
            key = hi[x]
            j = i - 1
            while j >= a and hi[order[j]] > key:
                order[j + 1] = order[j]
                j -= 1
            order[j + 1] = x
    return order


@numba.njit(cache=True, nogil=True, parallel=True)
def _number_edges(order, lo, hi, like):
    """The runs of equal (lo, hi) pairs of the sorted half-edges numbered as edges: each
    edge's first position in ``order`` (e,) int64, and each half-edge's edge (3m,) of
    ``like``'s dtype (the runs marked in parallel, numbered by a running count)."""
    h = len(order)
    new = np.empty(h, dtype=np.bool_)
    for i in numba.prange(h):
        x = order[i]
        new[i] = i == 0 or hi[x] != hi[order[i - 1]] or lo[x] != lo[order[i - 1]]
    number = np.empty(h, dtype=np.int64)
    ne = 0
    for i in range(h):
        ne += new[i]
        number[i] = ne - 1
    first = np.empty(ne, dtype=np.int64)
    edge = np.empty(h, dtype=like.dtype)
    for i in numba.prange(h):
        edge[order[i]] = number[i]
        if new[i]:
            first[number[i]] = i
    return first, edge


@numba.njit(cache=True, nogil=True, parallel=True)
def _edge_arrays(order, first, lo, hi, like):
    ne, h = len(first), len(order)
    edges = np.empty((ne, 2), dtype=like.dtype)
    count = np.empty(ne, dtype=like.dtype)
    edge_faces = np.full((ne, 2), -1, dtype=like.dtype)
    for e in numba.prange(ne):
        i = first[e]
        end = first[e + 1] if e + 1 < ne else h
        x = order[i]
        edges[e, 0] = lo[x]
        edges[e, 1] = hi[x]
        count[e] = end - i
        if end - i == 2:
            edge_faces[e, 0] = x // 3
            edge_faces[e, 1] = order[i + 1] // 3
    return edges, count, edge_faces


@numba.njit(cache=True, nogil=True, parallel=True)
def _neighbours(face_edges, count, edge_faces, like):
    neighbour = np.full(face_edges.shape, -1, dtype=like.dtype)
    for f in numba.prange(len(face_edges)):
        for k in range(3):
            e = face_edges[f, k]
            if count[e] == 2:
                a = edge_faces[e, 0]
                neighbour[f, k] = edge_faces[e, 1] if a == f else a
    return neighbour


def split_topology(topo: Topology, faces: np.ndarray, split: np.ndarray, n_vertices: int) -> Topology:
    """The topology of faces (m, 3) after the faces ``split`` (s,) are split at new centre
    vertices n_vertices + j (1 -> 3: face split[j] = (a, b, c) becomes (a, b, C), and
    (b, c, C), (c, a, C) are appended at m + j and m + s + j), from the topology of the
    faces before: the same arrays as :func:`topology` of the split faces, without its
    sort (the new edges (v, C) sort after v's old ones, the old edges keep their order)."""
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    split = np.asarray(split, dtype=np.int64)
    n = int(n_vertices) + len(split)
    like = index_like(max(n, 3 * (len(faces) + 2 * len(split))))
    edges, face_edges, count, edge_faces = _split_edges(
        faces, split, int(n_vertices), topo.edges, topo.face_edges, topo.edge_count, topo.edge_faces, like)
    return Topology(edges, face_edges, count, edge_faces, _neighbours(face_edges, count, edge_faces, like))


@numba.njit(cache=True, nogil=True, parallel=True)
def _split_edges(faces, split, n, edges, face_edges, count, edge_faces, like):
    m, s, e = len(faces), len(split), len(edges)
    # new edges per vertex (one per split face on it), and where each bucket's edges start
    new = np.zeros(n + 1, dtype=np.int64)
    for j in range(s):
        for k in range(3):
            new[faces[split[j], k] + 1] += 1
    for v in range(n):
        new[v + 1] += new[v]
    # old edge i -> i + (new edges in the buckets before its low vertex's); bucket v's new
    # edges follow its old ones: they start after the old edges up to v and the new before v
    old = np.empty(e, dtype=np.int64)
    for i in numba.prange(e):
        old[i] = i + new[edges[i, 0]]
    upto = np.zeros(n + 1, dtype=np.int64)  # old edges in the buckets up to v
    for i in range(e):
        upto[edges[i, 0] + 1] += 1
    for v in range(n):
        upto[v + 1] += upto[v]
    fill = upto[1:] + new[:-1]
    total = e + 3 * s
    out_edges = np.empty((total, 2), dtype=like.dtype)
    out_count = np.empty(total, dtype=like.dtype)
    out_faces = np.full((total, 2), -1, dtype=like.dtype)
    for i in numba.prange(e):
        out_edges[old[i], 0], out_edges[old[i], 1] = edges[i, 0], edges[i, 1]
        out_count[old[i]] = count[i]
    # the sub-face that takes over each slot of a split face (slot 2 keeps the face)
    host = np.full(m, -1, dtype=np.int64)
    for j in range(s):
        host[split[j]] = j
    m2 = m + 2 * s
    out_fe = np.empty((m2, 3), dtype=like.dtype)
    # new edges (v, C_j), j ascending within each bucket
    vc = np.empty((s, 3), dtype=np.int64)  # edge of (corner k of split face j, C_j)
    for j in range(s):
        for k in range(3):
            v = faces[split[j], k]
            vc[j, k] = fill[v]
            out_edges[fill[v], 0] = v
            out_edges[fill[v], 1] = n + j
            out_count[fill[v]] = 2
            fill[v] += 1
    for j in range(s):
        f, g, h = split[j], m + j, m + s + j
        a, b, c = vc[j, 0], vc[j, 1], vc[j, 2]
        out_faces[a, 0], out_faces[a, 1] = f, h  # (a, C): faces (a, b, C) and (c, a, C)
        out_faces[b, 0], out_faces[b, 1] = f, g  # (b, C): (a, b, C) and (b, c, C)
        out_faces[c, 0], out_faces[c, 1] = g, h  # (c, C): (b, c, C) and (c, a, C)
        out_fe[f, 0], out_fe[f, 1], out_fe[f, 2] = b, a, old[face_edges[f, 2]]
        out_fe[g, 0], out_fe[g, 1], out_fe[g, 2] = c, b, old[face_edges[f, 0]]
        out_fe[h, 0], out_fe[h, 1], out_fe[h, 2] = a, c, old[face_edges[f, 1]]
    for f in numba.prange(m):
        if host[f] < 0:
            for k in range(3):
                out_fe[f, k] = old[face_edges[f, k]]
    # the two faces of the old manifold edges, each replaced by its sub-face, in face order
    for i in numba.prange(e):
        if count[i] != 2:
            continue
        pair0 = pair1 = -1
        for t in range(2):
            f = np.int64(edge_faces[i, t])
            j = host[f]
            if j >= 0:
                k = 0
                while face_edges[f, k] != i:
                    k += 1
                f = f if k == 2 else (m + j if k == 0 else m + s + j)
            if t == 0:
                pair0 = f
            else:
                pair1 = f
        out_faces[old[i], 0], out_faces[old[i], 1] = min(pair0, pair1), max(pair0, pair1)
    return out_edges, out_fe, out_count, out_faces


def corner_sums(values: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) or (m, c): the sums of vertex values (n,) or (n, c) over each face's three corners
    (the same floats as ``values[faces].sum(axis=1)``: (a + b) + c)."""
    values = np.asarray(values, dtype=np.float64)
    out = _corner_sums(np.ascontiguousarray(values.reshape(len(values), -1)),
                       np.ascontiguousarray(faces, dtype=np.int64))
    return out[:, 0] if values.ndim == 1 else out


@numba.njit(cache=True, nogil=True, parallel=True)
def _corner_sums(values, faces):
    out = np.empty((len(faces), values.shape[1]))
    for f in numba.prange(len(faces)):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        for j in range(values.shape[1]):
            out[f, j] = (values[a, j] + values[b, j]) + values[c, j]
    return out


def face_centres(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Centroids (m, 3) of the faces (the same floats as ``vertices[faces].mean(axis=1)``)."""
    return _face_centres(np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(faces, dtype=np.int64))


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (m, 3) and areas (m,) of the faces."""
    return _face_normals(np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(faces, dtype=np.int64))


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) triangle areas of vertices (n, 3), faces (m, 3): those of :func:`face_normals`,
    in one pass that writes no normals."""
    return _face_areas(np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(faces, dtype=np.int64))


@numba.njit(cache=True, nogil=True, parallel=True)
def _face_centres(vertices, faces):
    out = np.empty((len(faces), 3))
    for f in numba.prange(len(faces)):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        for d in range(3):
            out[f, d] = (vertices[a, d] + vertices[b, d] + vertices[c, d]) / 3.0
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _cross(vertices, a, b, c):
    """(b - a) x (c - a) of the corners a, b, c."""
    ux, uy, uz = vertices[b, 0] - vertices[a, 0], vertices[b, 1] - vertices[a, 1], vertices[b, 2] - vertices[a, 2]
    wx, wy, wz = vertices[c, 0] - vertices[a, 0], vertices[c, 1] - vertices[a, 1], vertices[c, 2] - vertices[a, 2]
    return uy * wz - uz * wy, uz * wx - ux * wz, ux * wy - uy * wx


@numba.njit(cache=True, nogil=True, parallel=True)
def _face_normals(vertices, faces):
    m = len(faces)
    normals = np.empty((m, 3))
    areas = np.empty(m)
    for f in numba.prange(m):
        x, y, z = _cross(vertices, faces[f, 0], faces[f, 1], faces[f, 2])
        norm = np.sqrt(x * x + y * y + z * z)
        d = max(norm, 1e-300)
        normals[f, 0] = x / d
        normals[f, 1] = y / d
        normals[f, 2] = z / d
        areas[f] = 0.5 * norm
    return normals, areas


@numba.njit(cache=True, nogil=True, parallel=True)
def _face_areas(vertices, faces):
    """(m,) the areas of :func:`_face_normals` (the same floats), without the normals."""
    areas = np.empty(len(faces))
    for f in numba.prange(len(faces)):
        x, y, z = _cross(vertices, faces[f, 0], faces[f, 1], faces[f, 2])
        areas[f] = 0.5 * np.sqrt(x * x + y * y + z * z)
    return areas


def vertex_face_matrix(faces: np.ndarray, n_vertices: int, weights: np.ndarray | None = None) -> sp.csr_matrix:
    """Sparse (n, m) incidence of vertices and faces (optionally weighted per face)."""
    m = len(faces)
    data = np.ones(3 * m) if weights is None else np.repeat(weights, 3)
    return sp.csr_matrix((data, (faces.reshape(-1), np.repeat(np.arange(m), 3))), shape=(n_vertices, m))


def vertex_neighbours(edges: np.ndarray, n_vertices: int) -> tuple[np.ndarray, np.ndarray]:
    """The neighbours of each vertex along (e, 2) edges (int32 or int64) as CSR arrays, indptr
    (n + 1,) int64 and indices (nnz,), each row's columns sorted, no duplicates (one compiled
    counting sort: the pattern of :func:`vertex_adjacency`); the indices are int32 where
    the vertex ids fit in it, else int64."""
    edges = np.asarray(edges)
    edges = np.ascontiguousarray(edges, dtype=edges.dtype if edges.dtype in (np.int32, np.int64) else np.int64)
    like = index_like(n_vertices)
    return _adjacency(edges.reshape(-1, 2), int(n_vertices), numba.get_num_threads(), like)


def vertex_adjacency(edges: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Symmetric boolean (n, n) vertex adjacency from (e, 2) edges (canonical CSR)."""
    indptr, indices = vertex_neighbours(edges, n_vertices)
    return sp.csr_matrix((np.ones(len(indices), dtype=bool), indices, indptr), shape=(n_vertices, n_vertices))


@numba.njit(cache=True, nogil=True, parallel=True)
def _adjacency(edges, n, threads, like):
    # a counting sort in parallel over ranges of vertices (each thread reads every edge and
    # fills only its own vertices' rows: the rows as a serial pass fills them)
    start = np.zeros(n + 1, dtype=np.int64)
    for t in numba.prange(threads):
        lo, hi = run_range(t, threads, n)
        for e in range(len(edges)):
            a, b = edges[e, 0], edges[e, 1]
            if lo <= a < hi:
                start[a + 1] += 1
            if lo <= b < hi:
                start[b + 1] += 1
    for v in range(n):
        start[v + 1] += start[v]
    cols = np.empty(start[n], dtype=like.dtype)
    distinct = np.zeros(n + 1, dtype=np.int64)
    for t in numba.prange(threads):
        lo, hi = run_range(t, threads, n)
        fill = start[lo:hi].copy()
        for e in range(len(edges)):
            a, b = edges[e, 0], edges[e, 1]
            if lo <= a < hi:
                cols[fill[a - lo]] = b
                fill[a - lo] += 1
            if lo <= b < hi:
                cols[fill[b - lo]] = a
                fill[b - lo] += 1
        for v in range(lo, hi):  # each row sorted, its distinct columns counted
            a, b = start[v], start[v + 1]
            row = cols[a:b]
            if b - a > 32:
                row[:] = np.sort(row)
            else:
                insertion_sort(row, 0, b - a)
            for i in range(b - a):
                if i == 0 or row[i] != row[i - 1]:
                    distinct[v + 1] += 1
    for v in range(n):
        distinct[v + 1] += distinct[v]
    out = np.empty(distinct[n], dtype=like.dtype)
    for v in numba.prange(n):
        a, b = start[v], start[v + 1]
        p = distinct[v]
        for i in range(a, b):
            if i == a or cols[i] != cols[i - 1]:
                out[p] = cols[i]
                p += 1
    return distinct, out


def edge_cosines(normals: np.ndarray, topo: Topology) -> np.ndarray:
    """(e,) cosine of the angle between the two face normals (m, 3) of each manifold edge
    (x and z added first, then y: the order of ``np.einsum("ij,ij->i")``); NaN on boundary
    and non-manifold edges."""
    return _edge_cosines(np.ascontiguousarray(normals, dtype=np.float64), topo.edge_count, topo.edge_faces)


@numba.njit(cache=True, nogil=True, parallel=True)
def _edge_cosines(normals, count, edge_faces):
    cos = np.full(len(count), np.nan)
    for e in numba.prange(len(count)):
        if count[e] == 2:
            a, b = edge_faces[e, 0], edge_faces[e, 1]
            cos[e] = (normals[a, 0] * normals[b, 0] + normals[a, 2] * normals[b, 2]) + normals[a, 1] * normals[b, 1]
    return cos


def dihedral_angles(normals: np.ndarray, vertices: np.ndarray, faces: np.ndarray, topo: Topology) -> np.ndarray:
    """Signed dihedral angle (e,) between face normals at manifold edges.

    Positive on convex edges, negative on concave ones, 0 on boundary and
    non-manifold edges.  The sign comes from the normals alone — convex when
    (n0 x n1) points along the edge as face 0 traverses it — so it stays
    right on noisy geometry with filtered normals.
    """
    return _dihedral(np.ascontiguousarray(normals, dtype=np.float64), np.ascontiguousarray(vertices, dtype=np.float64),
                     np.ascontiguousarray(faces, dtype=np.int64), topo.edge_count, topo.edge_faces, topo.face_edges)


@numba.njit(cache=True, nogil=True, parallel=True)
def _dihedral(normals, vertices, faces, count, edge_faces, face_edges):
    beta = np.zeros(len(count))
    for e in numba.prange(len(count)):
        if count[e] != 2:
            continue
        f0, f1 = edge_faces[e, 0], edge_faces[e, 1]
        ax, ay, az = normals[f0, 0], normals[f0, 1], normals[f0, 2]
        bx, by, bz = normals[f1, 0], normals[f1, 1], normals[f1, 2]
        # the dot products add x and z first, then y: the order of np.einsum's, whose
        # angles these were
        angle = np.arccos(min(max((ax * bx + az * bz) + ay * by, -1.0), 1.0))
        slot = 0
        while face_edges[f0, slot] != e:
            slot += 1
        start, end = faces[f0, (slot + 1) % 3], faces[f0, (slot + 2) % 3]
        d = (((ay * bz - az * by) * (vertices[end, 0] - vertices[start, 0])
              + (ax * by - ay * bx) * (vertices[end, 2] - vertices[start, 2]))
             + (az * bx - ax * bz) * (vertices[end, 1] - vertices[start, 1]))
        beta[e] = angle if d >= 0 else -angle
    return beta


def region_z_range(vertices: np.ndarray, faces: np.ndarray, label: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(k,), (k,): the least and greatest height (z) of the vertices of each region's faces
    (vertices (n, 3), faces (m, 3), label (m,) 0..k-1, -1: none); +inf / -inf for empty regions."""
    label = np.asarray(label, dtype=np.int64)
    if len(label) != len(faces) or (len(label) and label.max() >= k):
        raise ValueError(f"region_z_range: labels must be ({len(faces)},) in -1..{k - 1}")
    return _z_range(np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(faces, dtype=np.int64),
                    label, int(k))


@numba.njit(cache=True, nogil=True)
def _z_range(vertices, faces, label, k):
    lo = np.full(k, np.inf)
    hi = np.full(k, -np.inf)
    for f in range(len(faces)):
        r = label[f]
        if r >= 0:
            for j in range(3):
                z = vertices[faces[f, j], 2]
                lo[r] = min(lo[r], z)
                hi[r] = max(hi[r], z)
    return lo, hi


def region_boundaries(label: np.ndarray, topo: Topology, vertex_value: np.ndarray, lengths: np.ndarray,
                      perimeter_lengths: np.ndarray | None = None):
    """Per adjacent region pair (i < j): common border length, and the sum and
    count of the boundary vertices' values.  Also per-region perimeter (r,), summed
    over ``perimeter_lengths`` (e,) (default ``lengths``: a footprint's perimeter
    sums horizontal edge lengths).
    """
    label = np.asarray(label, dtype=np.int64)
    r = int(label.max()) + 1
    # border edges: mesh boundary, non-manifold, and edges between regions
    key, perimeter = _borders(label, r, topo.edge_count, topo.edge_faces, topo.face_edges,
                              np.asarray(lengths if perimeter_lengths is None else perimeter_lengths, dtype=np.float64))
    cross = np.flatnonzero(key >= 0)
    uniq, inv = unique_inverse(key[cross])
    length = np.bincount(inv, weights=lengths[cross])
    ends = topo.edges[cross]
    vsum = np.stack([np.bincount(inv, weights=vertex_value[ends, d].sum(axis=1)) for d in range(vertex_value.shape[1])], axis=1)
    vcount = np.bincount(inv) * 2.0
    return uniq // r, uniq % r, length, vsum, vcount, perimeter


@numba.njit(cache=True, nogil=True, parallel=True)
def _borders(label, r, count, edge_faces, face_edges, plen):
    """(e,) key i r + j (i < j) of the edges between regions i and j (-1 elsewhere), and
    the regions' perimeters (r,): their faces' border edges (boundary, non-manifold,
    between regions), summed in half-edge order over runs of faces (:func:`rooftops.core.order.run_count`)."""
    key = np.full(len(count), -1, dtype=np.int64)
    for e in numba.prange(len(count)):
        if count[e] == 2:
            li, lj = label[edge_faces[e, 0]], label[edge_faces[e, 1]]
            if li != lj:
                key[e] = min(li, lj) * r + max(li, lj)
    m = len(face_edges)
    runs = run_count(m, r)
    part = np.zeros((runs, r))
    for c in numba.prange(runs):
        lo, hi = run_range(c, runs, m)
        for f in range(lo, hi):
            for k in range(3):
                e = face_edges[f, k]
                if count[e] != 2 or key[e] >= 0:
                    part[c, label[f]] += plen[e]
    return key, add_runs(part)


def face_components(neighbour: np.ndarray, group: np.ndarray, joins: np.ndarray | None = None) -> np.ndarray:
    """(m,) component id per face, 0..c-1, of the faces with ``group`` >= 0 joined across
    their edges to neighbours of the same group; -1 where ``group`` < 0.

    neighbour : (m, 3) face across each edge (-1 on borders), :attr:`Topology.neighbour`
    group     : (m,) int; ids are numbered by their lowest face.
    joins     : (m, 3) bool, whether each edge may join its two faces (None: every edge)
    """
    from scipy.sparse.csgraph import connected_components

    m = len(group)
    f, e = np.nonzero(neighbour >= 0 if joins is None else (neighbour >= 0) & joins)
    g = neighbour[f, e]
    link = (group[f] >= 0) & (group[f] == group[g])
    graph = sp.coo_matrix((np.ones(int(link.sum())), (f[link], g[link])), shape=(m, m))
    _, comp = connected_components(graph, directed=False)
    inside = group >= 0
    out = np.full(m, -1, dtype=np.int64)
    out[inside] = unique_inverse(comp[inside])[1]
    return out
