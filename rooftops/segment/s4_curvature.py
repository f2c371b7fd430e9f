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

import numpy as np
import scipy.sparse as sp

from rooftops.config import CurvatureConfig
from rooftops.core.geodesic import GeodesicBalls
from rooftops.core.mesh import Mesh
from rooftops.core.topology import cross3, dihedral_angles, vertex_adjacency, vertex_face_matrix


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


def neighbourhood_sums(mesh: Mesh, radius: float, vnormal: np.ndarray, values: np.ndarray, *,
                       neighbourhood: str = "geodesic", rings: int = 2) -> np.ndarray:
    """Σ over u in B(v) of values[u], (n, k), for every vertex v.

    Geodesic: B(v) holds the vertices reached from v along mesh edges without
    leaving the ball of ``radius``: the Euclidean ball except where it also
    catches another sheet of the surface (vertices whose normals ``vnormal``
    (n, 3) point away from v's), and there the walk; the sums are taken ball
    by ball as each is gathered (:class:`rooftops.core.geodesic.GeodesicBalls`: no
    n x n matrix, no list of vertex pairs).  ``neighbourhood="ring"``: the
    ``rings``-ring instead (a sparse product).
    """
    n = len(mesh.vertices)
    if neighbourhood == "ring":
        return _rings(mesh, np.arange(n), rings) @ values
    balls = GeodesicBalls(mesh.vertices, mesh.topology.edges, ball_radius(mesh, radius), sheet=vnormal)
    return balls.sums(np.arange(n), values)[0]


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


#: the (i, j) of the packed symmetric 3 x 3 entries (xx, xy, xz, yy, yz, zz)
_UPPER = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _full(t6: np.ndarray) -> np.ndarray:
    xx, xy, xz, yy, yz, zz = t6.T
    return np.stack([xx, xy, xz, xy, yy, yz, xz, yz, zz], axis=1).reshape(-1, 3, 3)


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
    areas = mesh.face_areas
    n = len(vertices)
    radius = ball_radius(mesh, config.radius_factor * mesh.median_edge_length) if config.neighbourhood == "geodesic" else np.inf
    # the incidence matrix and the edge vectors are built here, not cached on the mesh: the
    # later stages do not use them, and the neighbourhood sums need the memory
    vf = vertex_face_matrix(faces, n)
    vnormal = vf @ (normals * areas[:, None])
    vnormal /= np.maximum(np.linalg.norm(vnormal, axis=1), 1e-300)[:, None]
    vertex_area = (vf @ areas) / 3.0
    del vf

    beta = dihedral_angles(normals, vertices, faces, topo)
    length = mesh.edge_lengths
    unit = (vertices[topo.edges[:, 1]] - vertices[topo.edges[:, 0]]) / np.maximum(length, 1e-300)[:, None]
    smooth = np.where(sharp_edge, 0.0, beta) * length
    e = len(topo.edges)
    half = sp.csr_matrix(
        (np.full(2 * e, 0.5), (topo.edges.reshape(-1), np.repeat(np.arange(e), 2))), shape=(n, e)
    )
    # per vertex (n, 13): half of each incident edge's smooth and sharp tensor (6 + 6), and
    # a third of each incident face's area; one (e,) component at a time (no (e, 12) tensors)
    per_vertex = np.empty((n, 13))
    sharp_part = beta * length - smooth
    del beta
    for col, (weight, (i, j)) in enumerate((w, ij) for w in (smooth, sharp_part) for ij in _UPPER):
        per_vertex[:, col] = half @ (weight * (unit[:, i] * unit[:, j]))
    per_vertex[:, 12] = vertex_area
    del unit, smooth, sharp_part, half
    # one pass over the neighbourhoods: the 12 tensor sums and area(B)
    summed = neighbourhood_sums(mesh, radius, vnormal, per_vertex, neighbourhood=config.neighbourhood,
                                rings=config.rings)
    del per_vertex
    area = np.maximum(summed[:, 12], 1e-300)
    t_smooth = summed[:, :6] / area[:, None]
    t_full = t_smooth + summed[:, 6:12] / area[:, None]

    tensor = _full(t_full) if config.include_sharp_edges else _full(t_smooth)
    k_min, k_max, d_min, d_max = principal(tensor, vnormal)
    if config.include_sharp_edges:
        boundary = np.stack([np.abs(k_min), np.abs(k_max)], axis=1)
    else:
        bmin, bmax, _, _ = principal(_full(t_full), vnormal)
        boundary = np.stack([np.abs(bmin), np.abs(bmax)], axis=1)
    return Curvature(k_min, k_max, d_min, d_max, vnormal, boundary, float(radius))


def tangent_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (n, 3) spanning the plane normal to each ``normal``."""
    helper = np.where(np.abs(normal[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
    e1 = cross3(normal, helper)
    e1 /= np.linalg.norm(e1, axis=1)[:, None]
    return e1, cross3(normal, e1)


def principal(tensor: np.ndarray, vnormal: np.ndarray):
    """Principal curvatures and directions from (n, 3, 3) tensors.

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
    e1, e2 = tangent_basis(vnormal)
    a = np.einsum("ni,nij,nj->n", e1, tensor, e1)
    b = np.einsum("ni,nij,nj->n", e1, tensor, e2)
    c = np.einsum("ni,nij,nj->n", e2, tensor, e2)
    mean, half = 0.5 * (a + c), np.sqrt(0.25 * (a - c) ** 2 + b * b)
    l1, l2 = mean + half, mean - half
    # eigenvector of l1 at angle phi in the (e1, e2) basis
    phi = 0.5 * np.arctan2(2.0 * b, a - c)
    v1 = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2
    v2 = cross3(vnormal, v1)
    big1 = np.abs(l1) >= np.abs(l2)
    k_max = np.where(big1, l1, l2)
    k_min = np.where(big1, l2, l1)
    d_min = np.where(big1[:, None], v1, v2)  # eigenvector of the larger |eigenvalue|
    d_max = np.where(big1[:, None], v2, v1)
    return k_min, k_max, d_min, d_max
