"""Edge topology of a triangle mesh as flat arrays (trimesh-style, vectorised).

Edge slot k of face f is the edge opposite corner k, i.e. the edge between
corners (k+1) % 3 and (k+2) % 3.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp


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
    faces = np.asarray(faces, dtype=np.int64)
    m = len(faces)
    slots = slot_edges(faces).reshape(-1, 2)  # half-edge h = 3 * face + slot
    lo, hi = np.minimum(slots[:, 0], slots[:, 1]), np.maximum(slots[:, 0], slots[:, 1])
    n = int(faces.max()) + 1
    keys = lo * n + hi
    # the order of a stable sort of the keys: a quicksort, then each run of equal keys
    # (the half-edges of one edge) put in index order by one sort of unique keys
    order = np.argsort(keys)
    sk = keys[order]
    new = np.ones(len(sk), dtype=bool)
    new[1:] = sk[1:] != sk[:-1]
    in_run = np.zeros(len(sk), dtype=bool)
    in_run[1:] = ~new[1:]
    in_run[:-1] |= ~new[1:]
    pos = np.flatnonzero(in_run)
    h = len(sk)
    order[pos] = np.sort(np.cumsum(new)[pos] * h + order[pos]) % h
    starts = np.flatnonzero(new)
    count = np.diff(np.append(starts, h))
    first = order[starts]
    edges = np.stack([lo[first], hi[first]], axis=1)
    inverse = np.empty(h, dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    face_edges = inverse.reshape(m, 3)
    # manifold edges: their two half-edges are consecutive in sorted order
    edge_faces = np.full((len(edges), 2), -1, dtype=np.int64)
    man = count == 2
    edge_faces[man, 0] = first[man] // 3
    edge_faces[man, 1] = order[starts[man] + 1] // 3
    a = edge_faces[face_edges, 0]
    b = edge_faces[face_edges, 1]
    own = np.arange(m)[:, None]
    neighbour = np.where(a == own, b, a)
    neighbour[~man[face_edges]] = -1
    # int32 where every index fits (half the memory: the topology is kept while a mesh lives)
    index = np.int32 if max(n, h) < 2**31 else np.int64
    return Topology(*(x.astype(index, copy=False) for x in (edges, face_edges, count, edge_faces, neighbour)))


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (k, 3) arrays (several times faster than np.cross)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def face_centres(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Centroids (m, 3) of the faces (the same floats as ``vertices[faces].mean(axis=1)``,
    without its (m, 3, 3) temporary)."""
    return (vertices[faces[:, 0]] + vertices[faces[:, 1]] + vertices[faces[:, 2]]) / 3.0


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals (m, 3) and areas (m,) of the faces."""
    v0, v1, v2 = vertices[faces[:, 0]], vertices[faces[:, 1]], vertices[faces[:, 2]]
    cross = cross3(v1 - v0, v2 - v0)
    norm = np.linalg.norm(cross, axis=1)
    normals = cross / np.maximum(norm, 1e-300)[:, None]
    return normals, 0.5 * norm


def vertex_face_matrix(faces: np.ndarray, n_vertices: int, weights: np.ndarray | None = None) -> sp.csr_matrix:
    """Sparse (n, m) incidence of vertices and faces (optionally weighted per face)."""
    m = len(faces)
    data = np.ones(3 * m) if weights is None else np.repeat(weights, 3)
    return sp.csr_matrix((data, (faces.reshape(-1), np.repeat(np.arange(m), 3))), shape=(n_vertices, m))


def vertex_adjacency(edges: np.ndarray, n_vertices: int) -> sp.csr_matrix:
    """Symmetric boolean (n, n) vertex adjacency from (e, 2) edges."""
    e = len(edges)
    data = np.ones(2 * e, dtype=bool)
    rows = np.concatenate([edges[:, 0], edges[:, 1]])
    cols = np.concatenate([edges[:, 1], edges[:, 0]])
    return sp.csr_matrix((data, (rows, cols)), shape=(n_vertices, n_vertices))


def dihedral_angles(normals: np.ndarray, vertices: np.ndarray, faces: np.ndarray, topo: Topology) -> np.ndarray:
    """Signed dihedral angle (e,) between face normals at manifold edges.

    Positive on convex edges, negative on concave ones, 0 on boundary and
    non-manifold edges.  The sign comes from the normals alone — convex when
    (n0 x n1) points along the edge as face 0 traverses it — so it stays
    right on noisy geometry with filtered normals.
    """
    beta = np.zeros(len(topo.edges))
    man = np.flatnonzero(topo.manifold)
    f0, f1 = topo.edge_faces[man, 0], topo.edge_faces[man, 1]
    n0, n1 = normals[f0], normals[f1]
    cos = np.clip(np.einsum("ij,ij->i", n0, n1), -1.0, 1.0)
    angle = np.arccos(cos)
    slot = np.argmax(topo.face_edges[f0] == man[:, None], axis=1)
    start = faces[f0, (slot + 1) % 3]
    end = faces[f0, (slot + 2) % 3]
    d = np.einsum("ij,ij->i", cross3(n0, n1), vertices[end] - vertices[start])
    beta[man] = np.where(d >= 0, angle, -angle)
    return beta


def region_boundaries(label: np.ndarray, topo: Topology, vertex_value: np.ndarray, lengths: np.ndarray,
                      perimeter_lengths: np.ndarray | None = None):
    """Per adjacent region pair (i < j): common border length, and the sum and
    count of the boundary vertices' values.  Also per-region perimeter (r,), summed
    over ``perimeter_lengths`` (e,) (default ``lengths``: a footprint's perimeter
    sums horizontal edge lengths).
    """
    r = int(label.max()) + 1
    ef = topo.edge_faces
    man = topo.manifold
    li = np.where(man, label[np.maximum(ef[:, 0], 0)], -1)
    lj = np.where(man, label[np.maximum(ef[:, 1], 0)], -1)
    cross = man & (li != lj)
    perimeter = np.zeros(r)
    # border edges: mesh boundary, non-manifold, and edges between regions
    m_faces = np.repeat(np.arange(len(topo.face_edges)), 3)
    edge_ids = topo.face_edges.reshape(-1)
    border = ~man[edge_ids] | cross[edge_ids]
    np.add.at(perimeter, label[m_faces[border]], (lengths if perimeter_lengths is None else perimeter_lengths)[edge_ids[border]])
    a, b = np.minimum(li[cross], lj[cross]), np.maximum(li[cross], lj[cross])
    key = a * r + b
    uniq, inv = np.unique(key, return_inverse=True)
    length = np.bincount(inv, weights=lengths[cross])
    ends = topo.edges[cross]
    vsum = np.stack([np.bincount(inv, weights=vertex_value[ends, d].sum(axis=1)) for d in range(vertex_value.shape[1])], axis=1)
    vcount = np.bincount(inv) * 2.0
    return uniq // r, uniq % r, length, vsum, vcount, perimeter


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
    out[inside] = np.unique(comp[inside], return_inverse=True)[1]
    return out
