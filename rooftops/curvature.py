"""Normal-cycle curvature tensor (Cohen-Steiner & Morvan 2003), ALGORITHM.md §2.

For every vertex v and neighbourhood B(v)::

    T(v) = 1/area(B) * sum_{e in B} beta(e) * |e ∩ B| * ê êᵀ

B(v) is either the geodesic disk of radius r — the vertices reached from v by
walking mesh edges without leaving the ball of radius r — or the n-ring.  An
edge counts with the share of its two endpoints that lie in B(v) (the whole
length inside, half at the rim), and area(B) is the sum of the barycentric
vertex areas in B(v), so both sums are one sparse product ``R @ star``
of the neighbourhood matrix R with per-vertex "half-star" sums.  There is no
per-vertex Python loop.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .config import CurvatureConfig
from .topology import Topology, dihedral_angles, vertex_adjacency, vertex_face_matrix


@dataclass(frozen=True)
class Curvature:
    """Per-vertex principal curvatures and directions.

    k_min, k_max : (n,) principal curvatures, |k_min| <= |k_max| (signed:
        positive on convex parts for outward-facing normals)
    d_min, d_max : (n, 3) unit principal directions of k_min and k_max
    normal       : (n, 3) the tensor's normal direction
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


def neighbourhoods(vertices: np.ndarray, topo: Topology, config: CurvatureConfig, radius: float) -> sp.csr_matrix:
    """Boolean-valued (n, n) matrix: row v holds the vertices of B(v)."""
    n = len(vertices)
    adj = vertex_adjacency(topo.edges, n).astype(np.float32)
    reached = sp.identity(n, dtype=np.float32, format="csr")
    frontier = reached
    steps = config.rings if config.neighbourhood == "ring" else 64
    for _ in range(steps):
        cand = (frontier @ adj).tocsr()
        cand.data[:] = 1.0
        # drop what is reached already
        cand = (cand - cand.multiply(reached)).tocsr()
        cand.eliminate_zeros()
        if config.neighbourhood == "geodesic" and cand.nnz:
            rows = np.repeat(np.arange(n), np.diff(cand.indptr))
            d2 = np.einsum("ij,ij->i", vertices[cand.indices] - vertices[rows], vertices[cand.indices] - vertices[rows])
            cand.data[d2 > radius * radius] = 0.0
            cand.eliminate_zeros()
        if cand.nnz == 0:
            break
        reached = (reached + cand).tocsr()
        frontier = cand
    reached.data[:] = 1.0
    return reached


def _sym6(vectors: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """(e, 6) weight * ê êᵀ as (xx, xy, xz, yy, yz, zz)."""
    x, y, z = vectors.T
    return weight[:, None] * np.stack([x * x, x * y, x * z, y * y, y * z, z * z], axis=1)


def _full(t6: np.ndarray) -> np.ndarray:
    xx, xy, xz, yy, yz, zz = t6.T
    return np.stack([xx, xy, xz, xy, yy, yz, xz, yz, zz], axis=1).reshape(-1, 3, 3)


def curvature_tensor(
    vertices: np.ndarray,
    faces: np.ndarray,
    topo: Topology,
    normals: np.ndarray,
    areas: np.ndarray,
    sharp_edge: np.ndarray,
    config: CurvatureConfig = CurvatureConfig(),
    scale: float = 1.0,
) -> Curvature:
    """Principal curvatures and directions of every vertex.

    vertices (n, 3), faces (m, 3), normals/areas of the faces (m, 3)/(m,),
    sharp_edge (e,) bool, scale: the median edge length (radius unit).
    """
    n = len(vertices)
    radius = config.radius_factor * scale if config.neighbourhood == "geodesic" else np.inf
    reached = neighbourhoods(vertices, topo, config, radius)

    beta = dihedral_angles(normals, vertices, faces, topo)
    vec = vertices[topo.edges[:, 1]] - vertices[topo.edges[:, 0]]
    unit = vec / np.maximum(np.linalg.norm(vec, axis=1), 1e-300)[:, None]
    length = np.linalg.norm(vec, axis=1)
    smooth = np.where(sharp_edge, 0.0, beta) * length
    parts = np.concatenate([_sym6(unit, smooth), _sym6(unit, beta * length - smooth)], axis=1)
    e = len(topo.edges)
    half = sp.csr_matrix(
        (np.full(2 * e, 0.5), (topo.edges.reshape(-1), np.repeat(np.arange(e), 2))), shape=(n, e)
    )
    summed = reached @ (half @ parts)  # (n, 12)

    vf = vertex_face_matrix(faces, n)
    vertex_area = (vf @ areas) / 3.0
    area = np.maximum(reached @ vertex_area, 1e-300)
    t_smooth = summed[:, :6] / area[:, None]
    t_full = t_smooth + summed[:, 6:] / area[:, None]

    vnormal = vf @ (normals * areas[:, None])
    vnormal /= np.maximum(np.linalg.norm(vnormal, axis=1), 1e-300)[:, None]
    tensor = _full(t_full) if config.include_sharp_edges else _full(t_smooth)
    k_min, k_max, d_min, d_max, normal = principal(tensor, vnormal)
    bmin, bmax, *_ = principal(_full(t_full), vnormal)
    return Curvature(k_min, k_max, d_min, d_max, normal, np.stack([np.abs(bmin), np.abs(bmax)], axis=1), float(radius))


def principal(tensor: np.ndarray, vnormal: np.ndarray):
    """Principal curvatures from (n, 3, 3) tensors, given vertex normals (n, 3).

    The eigenvector most aligned with the vertex normal is the normal; of the
    two others, the eigenvector of the eigenvalue of larger magnitude is the
    direction of *minimal* curvature and vice versa (directions swap).
    """
    values, vectors = np.linalg.eigh(tensor)  # vectors[:, :, k] is eigenvector k
    align = np.abs(np.einsum("nik,ni->nk", vectors, vnormal))
    inormal = np.argmax(align, axis=1)
    rows = np.arange(len(tensor))
    others = np.array([[1, 2], [0, 2], [0, 1]])[inormal]
    la, lb = values[rows, others[:, 0]], values[rows, others[:, 1]]
    va, vb = vectors[rows, :, others[:, 0]], vectors[rows, :, others[:, 1]]
    a_big = np.abs(la) >= np.abs(lb)
    k_max = np.where(a_big, la, lb)
    k_min = np.where(a_big, lb, la)
    d_min = np.where(a_big[:, None], va, vb)  # eigenvector of the larger |eigenvalue|
    d_max = np.where(a_big[:, None], vb, va)
    return k_min, k_max, d_min, d_max, vectors[rows, :, inormal]
