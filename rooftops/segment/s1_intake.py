"""Stage 1, intake: repair a mesh for segmentation while keeping the input face order.

Merges duplicate vertices, drops zero-area and duplicate faces and moves the
mesh to a local origin, remembering how every input face maps to a kept face
so that outputs line up with the input file face by face.  The kept mesh is
renumbered along a space-filling curve (:func:`rooftops.core.order.spatial_order`),
its faces by their vertices: the later stages read it in runs of memory, and
the result does not depend on the order of the input's vertices and faces.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from rooftops.config import IntakeConfig
from rooftops.core.georef import Georeference
from rooftops.core.mesh import Mesh, MeshError, face_areas, median_edge_length, unique_rows
from rooftops.core.order import lexsort_rows, spatial_order, take


@dataclass(frozen=True)
class Intake:
    """Result of :func:`intake`.

    mesh        : the repaired mesh
    face_source : (m,) index of the input face each kept face comes from
    input_to_kept : (m_in,) kept face that stands for each input face
        (itself, its duplicate twin, or the neighbour of a dropped degenerate face)
    input_vertices, input_faces : the input arrays as read (world coordinates)
    georeference : the input's :class:`~rooftops.core.georef.Georeference` (None: metric,
        unreferenced); the outputs carry it on
    """

    mesh: Mesh
    face_source: np.ndarray
    input_to_kept: np.ndarray
    input_vertices: np.ndarray
    input_faces: np.ndarray
    stats: dict
    georeference: Georeference | None = None


_UP_ROTATIONS = {
    "z": np.eye(3),
    # y-up (glTF convention) to z-up: (x, y, z) -> (x, -z, y)
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),
}


def intake(
    vertices, faces, *, merge_tolerance: float = 1e-6, min_face_area: float = 1e-10, up: str = "z", name: str = "mesh",
    georeference: Georeference | None = None,
) -> Intake:
    """Repair a mesh for segmentation without losing the input face order.

    vertices : (n, 3) world coordinates (float64 kept throughout)
    faces    : (m, 3) vertex indices
    merge_tolerance, min_face_area : :class:`~rooftops.config.IntakeConfig`
    up       : "z" or "y", the up axis of the input
    name     : the mesh's name in error messages
    georeference : the input's georeference (None: metric, unreferenced); one of
        arbitrary scale (method "none") is refused with
        :class:`~rooftops.core.georef.ScaleUnknownError` naming ``name`` and the remedy
    Returns the repaired :class:`Mesh` (its ``median_edge_length`` that of
    the input faces) and the maps back to the input.
    """
    if georeference is not None:
        georeference.require_metric(name)
    config = IntakeConfig(merge_tolerance=merge_tolerance, min_face_area=min_face_area)
    if up not in _UP_ROTATIONS:
        raise MeshError(f"{name}: up must be one of {sorted(_UP_ROTATIONS)}, got {up!r}")
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise MeshError(f"{name}: vertices must be an (n, 3) array, got shape {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise MeshError(f"{name}: the mesh has no triangle faces")
    faces = np.ascontiguousarray(faces, dtype=np.int64)
    if len(vertices) == 0 or not _indices_valid(faces, len(vertices)):
        raise MeshError(f"{name}: face indices refer to vertices that do not exist")
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise MeshError(f"{name}: {int(bad.sum())} vertices have NaN or infinite coordinates (first: #{int(np.argmax(bad))})")

    rotation = _UP_ROTATIONS[up]
    origin = _used_min(np.ascontiguousarray(vertices), faces)  # of the vertices a face uses
    local = vertices - origin
    if up != "z":
        local = local @ rotation.T

    # scale for tolerances: median edge length of the input
    scale = median_edge_length(local, faces)
    if scale == 0.0:
        raise MeshError(f"{name}: all faces are degenerate (zero size)")

    # merge duplicate vertices on a quantised grid
    tol = config.merge_tolerance * scale
    keys = np.round(local / tol).astype(np.int64) if tol > 0 else local
    first, vmap = unique_rows(keys)
    # the merged vertices numbered along a space-filling curve (cells of the median edge), and
    # below the faces by their vertices: every later pass reads the mesh in runs of memory
    # (a mesher's order scatters a face's corners over the whole mesh), and the segmentation
    # does not depend on the order of the input's vertices and faces
    merged = take(local, first)
    along = spatial_order(merged, scale)
    rank = np.empty(len(along), dtype=np.int64)
    rank[along] = np.arange(len(along))
    new_vertices, vmap = take(merged, along), take(rank, vmap)
    del merged, along, rank
    f, sorted_f, repeated = _remap(faces, vmap)

    # drop degenerate faces (repeated vertex or zero area) and duplicates
    degenerate = repeated | (face_areas(new_vertices, f) <= config.min_face_area * scale**2)
    order = lexsort_rows(sorted_f)  # the faces by vertex triple, ties in face order
    twin = _twins(sorted_f, order, degenerate)
    keep = (~degenerate) & (twin == np.arange(len(f)))
    if not keep.any():
        raise MeshError(f"{name}: all faces are degenerate (zero area)")
    kept = order if keep.all() else order[keep[order]]  # the kept faces by vertex triple
    kept_faces = take(f, kept)
    kept_index = np.full(len(f), -1, dtype=np.int64)
    kept_index[kept] = np.arange(len(kept))
    if keep.all():  # nothing to drop (a clean mesh): every face is its own
        input_to_kept = kept_index
    else:
        input_to_kept = np.where(degenerate, -1, kept_index[twin])
        # degenerate faces stand in for a kept face sharing one of their vertices
        lost = np.flatnonzero(input_to_kept < 0)
        if len(lost):
            vertex_face = np.full(len(new_vertices), -1, dtype=np.int64)
            vertex_face[kept_faces.reshape(-1)] = np.repeat(np.arange(len(kept_faces)), 3)
            cand = vertex_face[f[lost]]
            best = cand.max(axis=1)
            best[best < 0] = 0  # isolated degenerate face: any valid label will do
            input_to_kept[lost] = best

    # drop vertices no kept face uses
    used_v = np.zeros(len(new_vertices), dtype=bool)
    used_v[kept_faces.reshape(-1)] = True
    if not used_v.all():
        renumber = np.cumsum(used_v) - 1
        new_vertices, kept_faces = new_vertices[used_v], renumber[kept_faces]
    mesh = Mesh(
        vertices=new_vertices,
        faces=kept_faces,
        origin=origin,
        rotation=rotation,
        scale=scale,
    )
    if len(mesh.faces) < 2:
        raise MeshError(f"{name}: a mesh of {len(mesh.faces)} triangle cannot be segmented (need at least 2)")
    stats = {
        "input_vertices": int(len(vertices)),
        "input_faces": int(len(faces)),
        "merged_vertices": int(len(vertices) - len(new_vertices)),
        "dropped_degenerate_faces": int(degenerate.sum()),
        "dropped_duplicate_faces": int((~degenerate & ~keep).sum()),
        "vertices": int(len(mesh.vertices)),
        "faces": int(len(mesh.faces)),
        "median_edge_length": scale,
    }
    return Intake(mesh, kept, input_to_kept, vertices, faces, stats, georeference)


@numba.njit(cache=True, nogil=True)
def _indices_valid(faces, n):
    """Whether every vertex index of faces (m, 3) lies in 0..n-1."""
    for i in range(faces.shape[0]):
        for j in range(3):
            if faces[i, j] < 0 or faces[i, j] >= n:
                return False
    return True


@numba.njit(cache=True, nogil=True)
def _used_min(vertices, faces):
    """(3,) the least coordinates of the vertices (n, 3) that faces (m, 3), m > 0, use."""
    used = np.zeros(len(vertices), dtype=np.bool_)
    for i in range(faces.shape[0]):
        for j in range(3):
            used[faces[i, j]] = True
    lo = np.full(3, np.inf)
    for u in range(len(vertices)):
        if used[u]:
            for c in range(3):
                lo[c] = min(lo[c], vertices[u, c])
    return lo


@numba.njit(cache=True, nogil=True, parallel=True)
def _remap(faces, vmap):
    """The faces (m, 3) on the merged vertices ``vmap[faces]``, each face's vertex triple
    in ascending order, and whether a face repeats a vertex (m,)."""
    m = len(faces)
    f = np.empty((m, 3), dtype=np.int64)
    s = np.empty((m, 3), dtype=np.int64)
    repeated = np.empty(m, dtype=np.bool_)
    for i in numba.prange(m):
        a, b, c = vmap[faces[i, 0]], vmap[faces[i, 1]], vmap[faces[i, 2]]
        f[i, 0], f[i, 1], f[i, 2] = a, b, c
        repeated[i] = a == b or b == c or c == a
        if a > b:
            a, b = b, a
        if b > c:
            b, c = c, b
        if a > b:
            a, b = b, a
        s[i, 0], s[i, 1], s[i, 2] = a, b, c
    return f, s, repeated


@numba.njit(cache=True, nogil=True)
def _twins(triple, order, degenerate):
    """(m,) the face that stands for each face of the faces with its vertex triple
    (triples (m, 3), ``order`` the faces by triple, ties in face order): the first of
    them that is not degenerate, else the first."""
    m = len(order)
    twin = np.empty(m, dtype=np.int64)
    i = 0
    while i < m:
        a = order[i]
        j = i + 1
        while j < m and triple[order[j], 0] == triple[a, 0] and triple[order[j], 1] == triple[a, 1] \
                and triple[order[j], 2] == triple[a, 2]:
            j += 1
        best = a
        for p in range(i, j):
            if not degenerate[order[p]]:
                best = order[p]
                break
        for p in range(i, j):
            twin[order[p]] = best
        i = j
    return twin
