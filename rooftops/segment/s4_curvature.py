"""Normal-cycle curvature tensor (Cohen-Steiner & Morvan 2003), ALGORITHM.md §2.

For every vertex v and neighbourhood B(v)::

    T(v) = 1/area(B) * sum_{e in B} beta(e) * |e ∩ B| * ê êᵀ

B(v) is either the geodesic disk of radius r — the vertices reached from v by
walking mesh edges without leaving the ball of radius r — or the n-ring.  An
edge counts with the share of its two endpoints that lie in B(v) (the whole
length inside, half at the rim), and area(B) is the sum of the barycentric
vertex areas in B(v), so both sums are one sum over B(v) of per-vertex
"half-star" sums: the compiled walk of :mod:`rooftops.core.geodesic`
accumulates them ball by ball (the rings: a sparse product ``R @ star``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np
import scipy.sparse as sp

from rooftops.config import CurvatureConfig
from rooftops.core.geodesic import GeodesicBalls
from rooftops.core.mesh import Mesh
from rooftops.core.order import run_range
from rooftops.core.topology import dihedral_angles, vertex_adjacency


@dataclass(frozen=True)
class Curvature:
    """Per-vertex principal curvatures and directions.

    k_min, k_max : (n,) principal curvatures, |k_min| <= |k_max| (signed:
        positive on convex parts for outward-facing normals)
    d_min, d_max : (n, 3) unit principal directions of k_min and k_max
    normal       : (n, 3) the vertex normal whose tangent plane holds the directions
    boundary     : (n, 2) (|k_min|, |k_max|) of the tensor *with* sharp edges,
        the curvature used for region boundaries in merging
    radius       : the neighbourhood radius used (inf for ring neighbourhoods)
    """

    k_min: np.ndarray
    k_max: np.ndarray
    d_min: np.ndarray
    d_max: np.ndarray
    normal: np.ndarray
    boundary: np.ndarray
    radius: float

    @property
    def features(self) -> np.ndarray:
        """(n, 2) (|k_min|, |k_max|), the classification feature."""
        return np.stack([np.abs(self.k_min), np.abs(self.k_max)], axis=1)


#: a ball holds about this many vertices at most on average (:func:`ball_radius`): the
#: balls of the default radii hold 20-130 on a mesh whose median edge is its spacing
MAX_BALL_VERTICES = 400


def ball_radius(mesh: Mesh, radius: float) -> float:
    """``radius`` capped where a ball would hold over :data:`MAX_BALL_VERTICES` vertices
    on average (rho pi r², rho the used vertices per m² of surface): on a fan of
    slivers around one vertex the median edge is a spoke and a ball of a few median
    edges holds the whole mesh, every stage built on balls quadratic in its size."""
    return float(min(radius, np.sqrt(MAX_BALL_VERTICES / (np.pi * mesh.vertex_density))))


def _rings(mesh: Mesh, starts, steps):
    """Rows ``starts`` of the ``steps``-ring neighbourhood matrix, (len(starts), n),
    by a breadth-first walk along mesh edges in sparse set algebra."""
    n = len(mesh.vertices)
    k = len(starts)
    adj = vertex_adjacency(mesh.topology.edges, n).astype(np.float32)
    reached = sp.csr_matrix((np.ones(k, dtype=np.float32), (np.arange(k), starts)), shape=(k, n))
    frontier = reached
    for _ in range(steps):
        cand = (frontier @ adj).tocsr()
        cand.data[:] = 1.0
        cand = (cand - cand.multiply(reached)).tocsr()
        cand.eliminate_zeros()
        if cand.nnz == 0:
            break
        reached = (reached + cand).tocsr()
        frontier = cand
    reached.data[:] = 1.0
    return reached


def curvature_tensor(
    mesh: Mesh,
    *,
    sharp_edges: np.ndarray,
    normals: np.ndarray | None = None,
    neighbourhood: str = "geodesic",
    radius_factor: float = 2.5,
    rings: int = 2,
    include_sharp_edges: bool = False,
) -> Curvature:
    """Principal curvatures and directions of every vertex of ``mesh``.

    sharp_edges : (e,) bool over ``mesh.topology.edges``
    normals     : (m, 3) face normals (e.g. filtered ones); geometric if None
    neighbourhood, radius_factor (x ``mesh.median_edge_length``), rings,
    include_sharp_edges : :class:`~rooftops.config.CurvatureConfig`
    """
    config = CurvatureConfig(neighbourhood=neighbourhood, radius_factor=radius_factor, rings=rings,
                             include_sharp_edges=include_sharp_edges)
    vertices, faces, topo = mesh.vertices, mesh.faces, mesh.topology
    normals = mesh.face_normals if normals is None else normals
    sharp_edge = np.asarray(sharp_edges, dtype=bool)
    if sharp_edge.shape != (len(topo.edges),):
        raise ValueError(f"curvature_tensor: sharp_edges must be ({len(topo.edges)},) bool, got {sharp_edge.shape}")
    if normals.shape != faces.shape:
        raise ValueError(f"curvature_tensor: normals must be ({len(faces)}, 3), got {normals.shape}")
    radius = ball_radius(mesh, config.radius_factor * mesh.median_edge_length) if config.neighbourhood == "geodesic" else np.inf
    beta = dihedral_angles(normals, vertices, faces, topo)
    # per vertex (n, 13): half of each incident edge's smooth and sharp tensor (6 + 6), and
    # a third of each incident face's area; and the area-weighted vertex normals
    vnormal, per_vertex = _vertex_terms(np.ascontiguousarray(vertices, dtype=np.float64),
                                        np.ascontiguousarray(faces, dtype=np.int64), topo.edges,
                                        np.ascontiguousarray(normals, dtype=np.float64), mesh.face_areas,
                                        beta, mesh.edge_lengths, sharp_edge)
    del beta
    # one pass over the neighbourhoods: the 12 tensor sums and area(B)
    if config.neighbourhood == "ring":
        summed = _rings(mesh, np.arange(len(vertices)), config.rings) @ per_vertex
    else:
        balls = GeodesicBalls(vertices, topo.edges, radius, sheet=vnormal)
        terms = balls.relabel(per_vertex)
        del per_vertex  # (n, 13): one copy at a time
        # the sums over the geodesic balls, taken ball by ball as each is gathered (no n x n matrix)
        summed = balls.sums(np.arange(len(vertices)), terms, relabelled=True)[0]
        del balls, terms
    area = np.maximum(summed[:, 12], 1e-300)
    t_smooth = summed[:, :6] / area[:, None]
    t_full = t_smooth + summed[:, 6:12] / area[:, None]

    k_min, k_max, d_min, d_max = principal(t_full if config.include_sharp_edges else t_smooth, vnormal)
    if config.include_sharp_edges:
        boundary = np.stack([np.abs(k_min), np.abs(k_max)], axis=1)
    else:
        bmin, bmax, _, _ = principal(t_full, vnormal)
        boundary = np.stack([np.abs(bmin), np.abs(bmax)], axis=1)
    return Curvature(k_min, k_max, d_min, d_max, vnormal, boundary, float(radius))


def _vertex_terms(vertices, faces, edges, normals, areas, beta, length, sharp):
    """Area-weighted unit vertex normals (n, 3) and the per-vertex terms (n, 13) of
    :func:`curvature_tensor`, each vertex's sums taken in face and in edge order
    (in parallel over ranges of vertices: the same floats whatever the thread count)."""
    # the thread count comes in as an argument: read inside, it would keep numba from caching the kernel
    return _vertex_sums(vertices, faces, edges, normals, areas, beta, length, sharp, numba.get_num_threads())


@numba.njit(cache=True, nogil=True, parallel=True)
def _vertex_sums(vertices, faces, edges, normals, areas, beta, length, sharp, threads):
    n = len(vertices)
    vnormal = np.zeros((n, 3))
    out = np.zeros((n, 13))
    # each thread reads every face and edge and adds only to its own vertices (lo..hi)
    for t in numba.prange(threads):
        lo, hi = run_range(t, threads, n)
        for f in range(len(faces)):
            for k in range(3):
                v = faces[f, k]
                if lo <= v < hi:
                    for d in range(3):
                        vnormal[v, d] += normals[f, d] * areas[f]
                    out[v, 12] += areas[f]
        for v in range(lo, hi):
            norm = max(np.sqrt(vnormal[v, 0] * vnormal[v, 0] + vnormal[v, 1] * vnormal[v, 1]
                               + vnormal[v, 2] * vnormal[v, 2]), 1e-300)
            for d in range(3):
                vnormal[v, d] /= norm
            out[v, 12] /= 3.0
        unit = np.empty(3)
        for e in range(len(edges)):
            a, b = edges[e, 0], edges[e, 1]
            mine_a, mine_b = lo <= a < hi, lo <= b < hi
            if not (mine_a or mine_b):
                continue
            scale = max(length[e], 1e-300)
            for d in range(3):
                unit[d] = (vertices[b, d] - vertices[a, d]) / scale
            smooth = 0.0 if sharp[e] else beta[e] * length[e]
            sharp_part = beta[e] * length[e] - smooth
            col = 0
            for i in range(3):
                for j in range(i, 3):
                    t_s = 0.5 * (smooth * (unit[i] * unit[j]))
                    t_p = 0.5 * (sharp_part * (unit[i] * unit[j]))
                    if mine_a:
                        out[a, col] += t_s
                        out[a, col + 6] += t_p
                    if mine_b:
                        out[b, col] += t_s
                        out[b, col + 6] += t_p
                    col += 1
    return vnormal, out


def principal(tensor: np.ndarray, vnormal: np.ndarray):
    """Principal curvatures and directions from symmetric tensors packed (n, 6) as
    xx, xy, xz, yy, yz, zz.

    The tensor is restricted to the tangent plane of the vertex normal and
    the 2 x 2 problem solved in closed form.  (Picking "the eigenvector most
    aligned with the normal" from the 3 x 3 problem, as ALGORITHM.md puts
    it, is ill-posed where a principal curvature is 0 — a cylinder or a
    plane — because the normal's eigenvalue is 0 too; this gives the same
    answer where that choice is well-posed.)  Of the two tangent
    eigenvectors, the one of the eigenvalue of larger magnitude is the
    direction of *minimal* curvature and vice versa (directions swap).

    Returns k_min, k_max (n,) with |k_min| <= |k_max|, d_min, d_max (n, 3).
    """
    return _principal(np.ascontiguousarray(tensor, dtype=np.float64), np.ascontiguousarray(vnormal, dtype=np.float64))


@numba.njit(cache=True, nogil=True, inline="always")
def _form(x0, x1, x2, t00, t01, t02, t11, t12, t22, y0, y1, y2):
    """xᵀ T y for a symmetric T, summed row by row (the order of np.einsum("ni,nij,nj->n"))."""
    s = 0.0
    s += (x0 * t00) * y0
    s += (x0 * t01) * y1
    s += (x0 * t02) * y2
    s += (x1 * t01) * y0
    s += (x1 * t11) * y1
    s += (x1 * t12) * y2
    s += (x2 * t02) * y0
    s += (x2 * t12) * y1
    s += (x2 * t22) * y2
    return s


@numba.njit(cache=True, nogil=True, parallel=True)
def _principal(t6, vnormal):
    n = len(t6)
    k_min, k_max = np.empty(n), np.empty(n)
    d_min, d_max = np.empty((n, 3)), np.empty((n, 3))
    for v in numba.prange(n):
        n0, n1, n2 = vnormal[v, 0], vnormal[v, 1], vnormal[v, 2]
        t00, t01, t02, t11, t12, t22 = t6[v, 0], t6[v, 1], t6[v, 2], t6[v, 3], t6[v, 4], t6[v, 5]
        # a tangent basis e1, e2 of the plane normal to the vertex normal: e1 = n x helper
        h0, h1 = (1.0, 0.0) if abs(n0) < 0.9 else (0.0, 1.0)
        a0 = n1 * 0.0 - n2 * h1
        a1 = n2 * h0 - n0 * 0.0
        a2 = n0 * h1 - n1 * h0
        norm = np.sqrt(a0 * a0 + a1 * a1 + a2 * a2)
        a0, a1, a2 = a0 / norm, a1 / norm, a2 / norm
        b0 = n1 * a2 - n2 * a1
        b1 = n2 * a0 - n0 * a2
        b2 = n0 * a1 - n1 * a0
        a = _form(a0, a1, a2, t00, t01, t02, t11, t12, t22, a0, a1, a2)
        b = _form(a0, a1, a2, t00, t01, t02, t11, t12, t22, b0, b1, b2)
        c = _form(b0, b1, b2, t00, t01, t02, t11, t12, t22, b0, b1, b2)
        mean, half = 0.5 * (a + c), np.sqrt(0.25 * (a - c) ** 2 + b * b)
        l1, l2 = mean + half, mean - half
        # eigenvector of l1 at angle phi in the (e1, e2) basis
        phi = 0.5 * np.arctan2(2.0 * b, a - c)
        cp, sp_ = np.cos(phi), np.sin(phi)
        v0, v1, v2 = cp * a0 + sp_ * b0, cp * a1 + sp_ * b1, cp * a2 + sp_ * b2
        w0 = n1 * v2 - n2 * v1
        w1 = n2 * v0 - n0 * v2
        w2 = n0 * v1 - n1 * v0
        if abs(l1) >= abs(l2):  # d_min: the eigenvector of the larger |eigenvalue|
            k_max[v], k_min[v] = l1, l2
            d_min[v, 0], d_min[v, 1], d_min[v, 2] = v0, v1, v2
            d_max[v, 0], d_max[v, 1], d_max[v, 2] = w0, w1, w2
        else:
            k_max[v], k_min[v] = l2, l1
            d_min[v, 0], d_min[v, 1], d_min[v, 2] = w0, w1, w2
            d_max[v, 0], d_max[v, 1], d_max[v, 2] = v0, v1, v2
    return k_min, k_max, d_min, d_max
