"""Sharp edges and vertices, and the sharp-triangle enrichment (ALGORITHM.md §1).

An edge is sharp when its two face normals differ by more than the threshold;
boundary and non-manifold edges are sharp too.  A vertex on a sharp edge is
a sharp vertex.  Triangles whose three vertices are sharp cannot take a
curvature value, so they are split at their centroid (1 -> 3); the split is
undone at the end by :func:`undo_enrichment`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from rooftops.config import SharpConfig
from rooftops.core.mesh import Mesh
from rooftops.core.topology import edge_cosines, face_areas, face_centres, split_topology


@dataclass(frozen=True)
class Sharp:
    """edge   : (e,) bool, sharp edges (indices of ``mesh.topology.edges``)
    vertex : (n,) bool, sharp vertices
    """

    edge: np.ndarray
    vertex: np.ndarray


def sharp_features(mesh: Mesh, *, normals: np.ndarray | None = None, angle_deg: float = 25.0) -> Sharp:
    """Sharp edges and vertices of ``mesh`` from face normals (m, 3) (default: the geometric ones)."""
    config = SharpConfig(angle_deg=angle_deg)
    topo = mesh.topology
    normals = mesh.face_normals if normals is None else np.asarray(normals, float)
    if normals.shape != mesh.faces.shape:
        raise ValueError(f"sharp_features: normals must be ({len(mesh.faces)}, 3), got {normals.shape}")
    # boundary and non-manifold edges are sharp (their cosine is NaN)
    edge = ~topo.manifold | (edge_cosines(normals, topo) < np.cos(np.radians(config.angle_deg)))
    vertex = np.zeros(len(mesh.vertices), dtype=bool)
    vertex[topo.edges[edge].reshape(-1)] = True
    return Sharp(edge, vertex)


@dataclass(frozen=True, eq=False)
class EnrichedMesh(Mesh):
    """A :class:`Mesh` whose sharp triangles are split at their centroid.

    vertices, faces : the enriched mesh (n + n_added, 3), (m + 2 n_added, 3);
        the centroid vertices are appended, the first sub-triangle of a split
        face takes its place and the other two are appended
    parent  : (m + 2 n_added,) the original face each enriched face comes from
    n_added : number of centroid vertices added
    """

    parent: np.ndarray = None
    n_added: int = 0

    @property
    def n_original(self) -> int:
        """Number of faces of the mesh before enrichment."""
        return len(self.faces) - 2 * self.n_added

    def undo(self, labels: np.ndarray) -> np.ndarray:
        """(m,) label of each original face from ``labels`` (m',) of the enriched faces (:func:`undo_enrichment`)."""
        return undo_enrichment(labels, self.face_areas, self.parent, self.n_original)


def _unchanged(mesh: Mesh) -> EnrichedMesh:
    """``mesh`` as an enriched mesh with nothing split (sharing its cached data)."""
    out = EnrichedMesh(mesh.vertices, mesh.faces, mesh.origin, mesh.rotation, scale=mesh.median_edge_length,
                       parent=np.arange(len(mesh.faces)), n_added=0)
    out.__dict__.update({k: v for k, v in mesh.__dict__.items() if k not in ("vertices", "faces", "origin", "rotation")})
    return out


def enrich(mesh: Mesh, sharp_vertices: np.ndarray) -> EnrichedMesh:
    """Split every face whose three vertices are sharp (``sharp_vertices`` (n,) bool) at its centroid.

    The result keeps ``mesh``'s frame and scale.
    """
    vertices, faces = mesh.vertices, mesh.faces
    split = sharp_vertices[faces].all(axis=1)
    idx = np.flatnonzero(split)
    m, n = len(faces), len(vertices)
    if len(idx) == 0:
        return _unchanged(mesh)
    centre = n + np.arange(len(idx))
    new_vertices = np.concatenate([vertices, face_centres(vertices, faces[idx])])
    a, b, c = faces[idx, 0], faces[idx, 1], faces[idx, 2]
    # the first sub-triangle replaces the face in place, the others are appended
    new_faces = faces.copy()
    new_faces[idx] = np.stack([a, b, centre], axis=1)
    extra = np.concatenate([np.stack([b, c, centre], axis=1), np.stack([c, a, centre], axis=1)])
    parent = np.concatenate([np.arange(m), idx, idx])
    out = EnrichedMesh(new_vertices, np.concatenate([new_faces, extra]), mesh.origin, mesh.rotation,
                       scale=mesh.median_edge_length, parent=parent, n_added=len(idx))
    out.__dict__["topology"] = split_topology(mesh.topology, faces, idx, n)  # the same arrays, without a sort
    # the areas of the faces not split are the mesh's (the same floats): only the sub-triangles' are new
    areas = np.concatenate([mesh.face_areas, np.empty(len(extra))])
    sub = np.r_[idx, np.arange(m, len(out.faces))]
    areas[sub] = face_areas(out.vertices, out.faces[sub])
    areas.flags.writeable = False  # as a mesh's cached data
    out.__dict__["face_areas"] = areas
    return out


_enrich = enrich


def undo_enrichment(labels: np.ndarray, areas: np.ndarray, parent: np.ndarray, n_faces: int) -> np.ndarray:
    """Label of each original face: the label carrying most of its sub-triangles' area
    (ties: the lowest label).

    labels, areas, parent : (m',) per enriched face; the first ``n_faces`` are the
    original faces (or their first sub-triangle), parent[i] = i there.
    """
    if len(parent) == n_faces:
        return labels[:n_faces].copy()
    return _undo(np.asarray(labels, dtype=np.int64), np.asarray(areas, dtype=np.float64),
                 np.asarray(parent, dtype=np.int64), n_faces).astype(labels.dtype, copy=False)


@numba.njit(cache=True, nogil=True)
def _undo(labels, areas, parent, n_faces):
    out = labels[:n_faces].copy()
    # the split faces, each with its sub-triangles' labels and summed areas (in face order)
    slot = np.full(n_faces, -1, dtype=np.int64)
    k = 0
    for i in range(n_faces, len(parent)):
        if slot[parent[i]] < 0:
            slot[parent[i]] = k
            k += 1
    lab = np.full((k, 3), -1, dtype=np.int64)
    weight = np.zeros((k, 3))
    used = np.zeros(k, dtype=np.int64)
    for i in range(len(parent)):
        p = parent[i]
        s = slot[p]
        if s < 0:
            continue
        j = 0
        while j < used[s] and lab[s, j] != labels[i]:
            j += 1
        if j == used[s]:
            if j == 3:
                raise ValueError("undo_enrichment: more than three sub-triangles of one face")
            lab[s, j] = labels[i]
            used[s] += 1
        weight[s, j] += areas[i]
    for p in range(n_faces):
        s = slot[p]
        if s < 0:
            continue
        best = 0
        for j in range(1, used[s]):
            if weight[s, j] > weight[s, best] or (weight[s, j] == weight[s, best] and lab[s, j] < lab[s, best]):
                best = j
        out[p] = lab[s, best]
    return out


def enriched_mesh(
    mesh: Mesh, *, normals: np.ndarray | None = None, angle_deg: float = 25.0, enrich: bool = True
) -> tuple[EnrichedMesh, np.ndarray, Sharp]:
    """Detect sharp features, enrich, and recompute them on the enriched mesh.

    normals : (m, 3) face normals to use (e.g. filtered ones); geometric if None.
    angle_deg, enrich : :class:`~rooftops.config.SharpConfig`
    Returns the :class:`EnrichedMesh`, its face normals (m', 3) (a split
    face's sub-triangles take its normal) and its :class:`Sharp` features.
    The centroid vertices lie on no sharp edge, so the sharp edges stay the same.
    """
    SharpConfig(angle_deg=angle_deg, enrich=enrich)
    normals = mesh.face_normals if normals is None else normals
    sharp = sharp_features(mesh, normals=normals, angle_deg=angle_deg)
    if not enrich:
        return _unchanged(mesh), normals, sharp
    enr = _enrich(mesh, sharp.vertex)
    if enr.n_added == 0:
        return enr, normals, sharp
    normals = normals[enr.parent]  # sub-triangles are coplanar with their parent
    sharp = sharp_features(enr, normals=normals, angle_deg=angle_deg)
    return enr, normals, sharp
