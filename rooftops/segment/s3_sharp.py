"""Sharp edges and vertices, and the sharp-triangle enrichment (ALGORITHM.md §1).

An edge is sharp when its two face normals differ by more than the threshold;
boundary and non-manifold edges are sharp too.  A vertex on a sharp edge is
a sharp vertex.  Triangles whose three vertices are sharp cannot take a
curvature value, so they are split at their centroid (1 -> 3); the split is
undone at the end by :func:`undo_enrichment`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rooftops.config import SharpConfig
from rooftops.core.topology import Topology, face_normals, topology


@dataclass(frozen=True)
class Sharp:
    """edge   : (e,) bool, sharp edges
    vertex : (n,) bool, sharp vertices
    """

    edge: np.ndarray
    vertex: np.ndarray


def sharp_features(normals: np.ndarray, topo: Topology, n_vertices: int, config: SharpConfig = SharpConfig()) -> Sharp:
    """Sharp edges from face normals (m, 3) and the edge topology."""
    edge = ~topo.manifold
    man = np.flatnonzero(topo.manifold)
    cos = np.einsum("ij,ij->i", normals[topo.edge_faces[man, 0]], normals[topo.edge_faces[man, 1]])
    edge[man] = cos < np.cos(np.radians(config.angle_deg))
    vertex = np.zeros(n_vertices, dtype=bool)
    vertex[topo.edges[edge].reshape(-1)] = True
    return Sharp(edge, vertex)


@dataclass(frozen=True)
class Enrichment:
    """vertices, faces : the enriched mesh (added vertices appended)
    parent         : (m',) the original face each enriched face comes from
    n_added        : number of centroid vertices added
    """

    vertices: np.ndarray
    faces: np.ndarray
    parent: np.ndarray
    n_added: int


def enrich(vertices: np.ndarray, faces: np.ndarray, sharp_vertex: np.ndarray) -> Enrichment:
    """Split every face whose three vertices are sharp at its centroid."""
    split = sharp_vertex[faces].all(axis=1)
    idx = np.flatnonzero(split)
    m, n = len(faces), len(vertices)
    if len(idx) == 0:
        return Enrichment(vertices, faces, np.arange(m), 0)
    centre = n + np.arange(len(idx))
    new_vertices = np.concatenate([vertices, vertices[faces[idx]].mean(axis=1)])
    a, b, c = faces[idx, 0], faces[idx, 1], faces[idx, 2]
    # the first sub-triangle replaces the face in place, the others are appended
    new_faces = faces.copy()
    new_faces[idx] = np.stack([a, b, centre], axis=1)
    extra = np.concatenate([np.stack([b, c, centre], axis=1), np.stack([c, a, centre], axis=1)])
    parent = np.concatenate([np.arange(m), idx, idx])
    return Enrichment(new_vertices, np.concatenate([new_faces, extra]), parent, len(idx))


def undo_enrichment(labels: np.ndarray, areas: np.ndarray, parent: np.ndarray, n_faces: int) -> np.ndarray:
    """Label of each original face: the label carrying most of its sub-triangles' area.

    labels, areas, parent : (m',) per enriched face
    """
    if len(parent) == n_faces:
        return labels[:n_faces].copy()
    key = parent.astype(np.int64) * (int(labels.max()) + 1) + labels
    uniq, inv = np.unique(key, return_inverse=True)
    weight = np.bincount(inv, weights=areas)
    face, label = uniq // (int(labels.max()) + 1), uniq % (int(labels.max()) + 1)
    order = np.lexsort((-weight, face))  # per face, heaviest label first
    first = np.ones(len(order), dtype=bool)
    first[1:] = face[order][1:] != face[order][:-1]
    out = np.empty(n_faces, dtype=labels.dtype)
    out[face[order][first]] = label[order][first]
    return out


def enriched_mesh(vertices, faces, config: SharpConfig = SharpConfig(), normals=None, topo=None, areas=None):
    """Detect sharp features, enrich, and recompute them on the enriched mesh.

    normals : (m, 3) face normals to use (e.g. filtered ones); geometric if None.
    topo, areas : the faces' topology and areas, if already computed.
    Returns (Enrichment, Topology, normals, areas, Sharp) of the enriched mesh.
    The centroid vertices lie on no sharp edge, so the sharp edges stay the same.
    """
    if normals is None or areas is None:
        geometric, areas = face_normals(vertices, faces)
        normals = geometric if normals is None else normals
    topo = topology(faces) if topo is None else topo
    sharp = sharp_features(normals, topo, len(vertices), config)
    if not config.enrich:
        return Enrichment(vertices, faces, np.arange(len(faces)), 0), topo, normals, areas, sharp
    enr = enrich(vertices, faces, sharp.vertex)
    if enr.n_added == 0:
        return enr, topo, normals, areas, sharp
    normals = normals[enr.parent]  # sub-triangles are coplanar with their parent
    areas = face_normals(enr.vertices, enr.faces)[1]
    topo = topology(enr.faces)
    sharp = sharp_features(normals, topo, len(enr.vertices), config)
    return enr, topo, normals, areas, sharp
