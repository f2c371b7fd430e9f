"""Feature-preserving normal filtering for noisy (photogrammetric) meshes.

Face normals from the most planar nearby patch (in the spirit of robust
normal estimation by neighbourhood selection), refined by bilateral
filtering (Zheng et al., "Bilateral normal filtering for mesh denoising",
TVCG 2011) over the faces that share a vertex.  The filtered normals drive the sharp-edge test and the
curvature tensor, while plane fits keep the measured vertex positions
(moving vertices to match the normals, as Sun et al. 2007 do, folds
triangles at this noise level).  It is not part of the thesis's method: on a noisy mesh
every edge looks "sharp" to a dihedral-angle test, so the sharp-feature
stage needs normals with the noise taken out.  In ``auto`` mode it runs only
on meshes whose median dihedral angle shows such noise; clean meshes pass
through unchanged.
"""

from __future__ import annotations

from dataclasses import fields

import numba
import numpy as np

from rooftops.config import DenoiseConfig
from rooftops.core.geodesic import GeodesicBalls
from rooftops.core.mesh import Mesh
from rooftops.core.order import insertion_sort
from rooftops.core.topology import dihedral_angles, edge_cosines, face_centres


def _median_dihedral(mesh: Mesh, normals) -> float:
    """Median unsigned dihedral angle over manifold edges, in degrees."""
    topo = mesh.topology
    beta = np.abs(dihedral_angles(normals, mesh.vertices, mesh.faces, topo))[topo.manifold]
    return float(np.degrees(np.median(beta))) if len(beta) else 0.0


def vertex_noise(mesh: Mesh, max_samples: int = 200_000) -> float:
    """Robust standard deviation (m) of the vertices' noise across the surface.

    Each vertex's distance to the least-squares plane of its 1-ring
    neighbours (the vertex itself left out); the median absolute distance x
    1.4826 (a Gaussian's sigma), corrected for the ring plane's own offset
    error (sigma^2 / k over k neighbours).  Creases and corners are a minority
    of the vertices and leave the median alone; 0 on a clean piecewise-planar
    mesh.  Up to ``max_samples`` vertices are used, evenly spread over the
    vertex order (deterministic).
    """
    n = len(mesh.vertices)
    edges = mesh.topology.edges  # unique vertex pairs
    src, dst = np.r_[edges[:, 0], edges[:, 1]], np.r_[edges[:, 1], edges[:, 0]]
    step = max(1, n // max_samples)
    if step > 1:
        keep = src % step == 0
        src, dst = src[keep], dst[keep]
    k = np.bincount(src, minlength=n)
    rows = np.flatnonzero(k >= 4)
    if not len(rows):
        return 0.0
    x = mesh.vertices - mesh.vertices[rows].mean(axis=0)
    xd = x.take(dst, axis=0)  # (take: row gathers several times faster than fancy indexing)
    sums = np.stack([np.bincount(src, weights=c, minlength=n) for c in
                     (*xd.T, *np.einsum("ei,ej->eij", xd, xd).reshape(-1, 9).T)], axis=1)[rows]
    k = k[rows].astype(np.float64)
    mu = sums[:, :3] / k[:, None]
    cov = sums[:, 3:].reshape(-1, 3, 3) / k[:, None, None] - np.einsum("ni,nj->nij", mu, mu)
    normal = np.linalg.eigh(cov)[1][:, :, 0]
    d = np.abs(np.einsum("ij,ij->i", x.take(rows, axis=0) - mu, normal))
    return float(1.4826 * np.median(d) / np.sqrt(1.0 + 1.0 / np.median(k)))


def patch_centres(vertices: np.ndarray, spacing: float) -> np.ndarray:
    """(c,) sorted vertex ids, one per occupied cell of a grid of ``spacing``: the
    vertex nearest its cell's centre (ties: the lowest id)."""
    lo = vertices.min(axis=0)
    cell = np.floor((vertices - lo) / spacing).astype(np.int64)
    key = np.ravel_multi_index(cell.T, tuple(cell.max(axis=0) + 1))
    off = vertices - lo - (cell + 0.5) * spacing
    order = np.lexsort((np.einsum("ij,ij->i", off, off), key))
    first = np.ones(len(order), dtype=bool)
    first[1:] = key[order[1:]] != key[order[:-1]]
    return np.sort(order[first])


def patch_normals(mesh: Mesh, radius: float, sigma: float = 0.0, spacing: float = 0.5, *, passes: int = 3,
                  sigmas: float = 3.0):
    """Robust face normals (m, 3) from the most planar nearby patch, and
    vertices (n, 3) projected onto their best patch's plane.

    The patches are centred on a subsample of the vertices: the vertex
    nearest the centre of each cell of a grid of ``spacing`` x ``radius``
    (:func:`patch_centres`; one vertex in 8-12 on a noisy mesh, where a
    patch per vertex cost tens of seconds on a 100k-face mesh and gave no
    better normals).  A patch holds the vertices reached within ``radius``
    along the mesh and its centre's 1-ring (:mod:`rooftops.core.geodesic`,
    with ``ring``, the other-sheet test on the vertex normals smoothed: where the triangles are larger than the radius, on
    uneven meshes, a ball alone would hold its centre by itself and no
    plane), with its least-squares plane and residual
    (smallest covariance eigenvalue).  Each vertex adopts, among the
    patches that hold it, the one with the lowest residual plus squared
    distance of the vertex to the patch plane, and each face the best of its
    three vertices' -- near a crease that is a patch lying wholly on the
    face's own side, so the crease stays sharp while the noise is averaged
    over the whole patch.  Projecting every vertex onto the plane of its
    best patch removes the noise across the surface the same way.  A face
    off its patch's plane whose own normal contradicts it beyond the face's
    noise (``sigmas`` of its normal error) takes a neighbour face's patch that
    fits it better, in up to ``passes`` passes, or keeps its own normal (the
    border faces of a small walled roof on a coarse mesh, whose corners'
    patches all lie on the walls).
    """
    from rooftops.segment.s4_curvature import ball_radius

    vertices, faces = mesh.vertices, mesh.faces
    n = len(vertices)
    vnormal = mesh.vertex_face_matrix @ (mesh.face_normals * mesh.face_areas[:, None])
    # which side of the surface a vertex is on, for the other-sheet test of the ball: the
    # vertex normals smoothed twice over the rings (single noisy normals flip: at a third
    # of an edge of noise half the balls would "catch another sheet" and be walked)
    vf = mesh.vertex_face_matrix
    side = vf @ (vf.T @ (vf @ (vf.T @ vnormal)))
    radius = ball_radius(mesh, radius)
    balls = GeodesicBalls(vertices, mesh.topology.edges, radius, ring=True, sheet=side)
    centres = patch_centres(vertices, spacing * radius) if spacing > 0 else np.arange(n)
    held = balls.cover(centres)
    if not held.all():  # vertices no patch holds (cut off by the walk) centre patches of their own
        centres = np.union1d(centres, np.flatnonzero(~held))
    x = vertices - vertices.mean(axis=0)
    pairs = np.einsum("ni,nj->nij", x, x).reshape(n, 9)
    # the patch sums of x, x xᵀ and the vertex normals in one walk of each patch
    sums, count = balls.sums(centres, np.concatenate([x, pairs, vnormal], axis=1))
    del pairs
    mu = sums[:, :3] / count[:, None]
    cov = sums[:, 3:12].reshape(-1, 3, 3) / count[:, None, None] - np.einsum("ni,nj->nij", mu, mu)
    values, vectors = np.linalg.eigh(cov)
    normal, residual = vectors[:, :, 0], values[:, 0]
    # orient each patch plane along the patch's summed face normals (single
    # noisy faces may be folded over; the patch sum is not)
    normal *= np.where(np.einsum("ij,ij->i", normal, sums[:, 12:]) < 0, -1.0, 1.0)[:, None]
    # best patch among those that hold each vertex: the patch residual plus the squared
    # distance of the vertex to that plane, so that a vertex keeps to patches on its own
    # side of a crease (the first such patch on ties)
    best = balls.best(centres, x, mu, normal, residual)
    # each face takes the best of its three vertices' patches by residual plus the squared
    # distance of the face's centroid to the patch plane beyond what the noise explains
    # (3 sigma / sqrt 3): a face whose corners all lie on a crease keeps to a patch on its own side
    centroid = face_centres(x, faces)

    def cost(f, cand):  # faces f, their (len f, k) candidate patches -> residual + squared excess, the excess
        off = np.abs(np.einsum("fkj,fkj->fk", centroid[f, None, :] - mu.take(cand, axis=0), normal.take(cand, axis=0)))
        excess = np.maximum(off - np.sqrt(3.0) * sigma, 0.0)
        return residual[cand] + excess**2, excess

    rows = np.arange(len(faces))
    cand = best[faces]
    score, excess = cost(slice(None), cand)
    k = np.argmin(score, axis=1)
    pick, pick_score, pick_excess = cand[rows, k], score[rows, k], excess[rows, k]
    # a face that lies off the plane of every patch its corners chose, and whose own normal
    # disagrees with that plane's beyond its noise (the border faces of a small roof between
    # walls on a coarse mesh: each corner's best patch lies on a wall), takes the patch of a
    # neighbour face that fits it better, a few passes in from the plane's inside.  A face's
    # normal error at vertex noise sigma is sigma sqrt(sum |e|²) / 2A over its edges e (2 sigma
    # / L for an equilateral face of edge L), at least the median face's; where 3 of it reach
    # 90 degrees (dense, noisy meshes) no face's own normal can contradict its patch and
    # nothing moves.
    squared = (mesh.edge_lengths.take(mesh.topology.face_edges) ** 2).sum(axis=1)
    error = sigmas * sigma * np.sqrt(squared) / np.maximum(2.0 * mesh.face_areas, 1e-300)
    error = np.maximum(error, np.median(error))  # a large face among small ones is judged as they are
    min_cos = np.where(error < 0.5 * np.pi, np.cos(np.minimum(error, 0.5 * np.pi)), -np.inf)
    own = mesh.face_normals
    nb = mesh.topology.neighbour
    for _ in range(passes):
        off = np.flatnonzero((pick_excess > 0) & (np.einsum("ij,ij->i", own, normal.take(pick, axis=0)) < min_cos))
        if not len(off):
            break
        cand = np.where(nb[off] >= 0, pick[np.maximum(nb[off], 0)], pick[off, None])
        score, excess = cost(off, cand)
        k = np.argmin(score, axis=1)
        at = np.arange(len(off))
        better = score[at, k] < pick_score[off]
        if not better.any():
            break
        f = off[better]
        pick[f], pick_score[f], pick_excess[f] = cand[at, k][better], score[at, k][better], excess[at, k][better]
    face_normal = normal.take(pick, axis=0)
    # a face that no patch of its own or its neighbours' fits (a roof strip too narrow for a
    # patch of its own between walls) keeps its own normal, right within its noise
    wrong = (pick_excess > 0) & (np.einsum("ij,ij->i", own, face_normal) < min_cos)
    face_normal[wrong] = own[wrong]
    normal_best = normal.take(best, axis=0)
    offset = np.einsum("ij,ij->i", x - mu.take(best, axis=0), normal_best)
    projected = vertices - offset[:, None] * normal_best
    return face_normal, projected


#: faces around a vertex of more than this many faces are neighbours of each other only
#: across edges in the bilateral filtering (a fan of 20,000 slivers would make 4e8 pairs)
MAX_VALENCE = 64


def _face_neighbours(mesh: Mesh, areas: np.ndarray, sigma_spatial: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The faces that share a vertex with each face (itself included), through vertices
    of at most :data:`MAX_VALENCE` faces, and the faces across its edges: a CSR pattern
    (indptr (m + 1,), sorted indices (nnz,)) and the spatial weights (nnz,) of the
    bilateral filter, areas_j exp(-|c_i - c_j|² / 2 sigma_spatial²) for face centres c."""
    faces = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    vf = mesh.vertex_face_matrix  # the faces of each vertex (the patch normals built it)
    vstart, vfaces = vf.indptr.astype(np.int64), vf.indices.astype(np.int64)
    counts = _pattern(faces, vstart, vfaces, mesh.topology.neighbour, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64))
    indptr = np.zeros(len(faces) + 1, dtype=np.int64)
    np.cumsum(counts, out=indptr[1:])
    indices = np.empty(indptr[-1], dtype=np.int64)
    _pattern(faces, vstart, vfaces, mesh.topology.neighbour, indptr, indices)
    ws = _spatial_weights(indptr, indices, np.ascontiguousarray(mesh.face_centres), np.asarray(areas, dtype=np.float64),
                          2.0 * sigma_spatial**2)
    return indptr, indices, ws


@numba.njit(cache=True, nogil=True, parallel=True)
def _pattern(faces, vstart, vfaces, nb, indptr, indices):
    """Per face, its distinct neighbours of :func:`_face_neighbours` in ascending order:
    their counts (m,) when ``indptr`` is empty, else written to ``indices`` at ``indptr``."""
    m = len(faces)
    counts = np.zeros(m, dtype=np.int64)
    chunks = min(m, 64)
    for chunk in numba.prange(chunks):
        buf = np.empty(3 * MAX_VALENCE + 4, dtype=np.int64)
        for f in range(chunk * m // chunks, (chunk + 1) * m // chunks):
            buf[0] = f
            k = 1
            for c in range(3):
                if nb[f, c] >= 0:
                    buf[k] = nb[f, c]
                    k += 1
                v = faces[f, c]
                if vstart[v + 1] - vstart[v] <= MAX_VALENCE:
                    for p in range(vstart[v], vstart[v + 1]):
                        buf[k] = vfaces[p]
                        k += 1
            insertion_sort(buf, 0, k)  # a few dozen faces
            u = 0
            for i in range(k):
                if i == 0 or buf[i] != buf[i - 1]:
                    if len(indptr):
                        indices[indptr[f] + u] = buf[i]
                    u += 1
            counts[f] = u
    return counts


@numba.njit(cache=True, nogil=True, parallel=True)
def _spatial_weights(indptr, indices, centre, areas, two_sigma2):
    ws = np.empty(len(indices))
    for i in numba.prange(len(indptr) - 1):
        for p in range(indptr[i], indptr[i + 1]):
            j = indices[p]
            d0, d1, d2 = centre[i, 0] - centre[j, 0], centre[i, 1] - centre[j, 1], centre[i, 2] - centre[j, 2]
            # x and z added first, then y: the order of np.einsum's, whose weights these were
            ws[p] = areas[j] * np.exp(-((d0 * d0 + d2 * d2) + d1 * d1) / two_sigma2)
    return ws


@numba.njit(cache=True, nogil=True, parallel=True)
def _bilateral(indptr, indices, ws, normals, iterations, inv_two_sigma2):
    """``iterations`` passes of n_i <- normalised sum over the faces j of row i of the
    pattern (indptr, indices) of ws_ij exp(-|n_i - n_j|² inv_two_sigma2) n_j; (m, 3)."""
    m = len(normals)
    cur = normals.copy()
    nxt = np.empty_like(cur)
    for _ in range(iterations):
        for i in numba.prange(m):
            a0, a1, a2 = cur[i, 0], cur[i, 1], cur[i, 2]
            s0 = s1 = s2 = 0.0
            for p in range(indptr[i], indptr[i + 1]):
                j = indices[p]
                d0, d1, d2 = a0 - cur[j, 0], a1 - cur[j, 1], a2 - cur[j, 2]
                w = ws[p] * np.exp(-(d0 * d0 + d1 * d1 + d2 * d2) * inv_two_sigma2)
                s0 += w * cur[j, 0]
                s1 += w * cur[j, 1]
                s2 += w * cur[j, 2]
            norm = max(np.sqrt(s0 * s0 + s1 * s1 + s2 * s2), 1e-300)
            nxt[i, 0], nxt[i, 1], nxt[i, 2] = s0 / norm, s1 / norm, s2 / norm
        cur, nxt = nxt, cur
    return cur


def patch_radius(mesh: Mesh, config: DenoiseConfig) -> float:
    """(radius (m) of the plane patches of :func:`patch_normals` on ``mesh``, the vertex noise sigma (m)).

    A least-squares plane over a disc of radius r holding N = rho pi r² vertices
    with noise sigma has a slope error of 2 sigma / (r sqrt(N)) per axis; the
    radius is the one where that is ``config.normal_error_deg``, with sigma from
    :func:`vertex_noise` and rho the vertices per m², kept within
    [``min_patch_radius_factor``, ``max_patch_radius_factor``] median edges.
    """
    scale = mesh.median_edge_length
    sigma = vertex_noise(mesh)
    r = np.sqrt(2.0 * sigma / (np.radians(config.normal_error_deg) * np.sqrt(np.pi * mesh.vertex_density)))
    return float(np.clip(r, config.min_patch_radius_factor * scale, config.max_patch_radius_factor * scale)), sigma


def filter_normals(
    mesh: Mesh,
    *,
    mode: str = "auto",
    auto_threshold_deg: float = 6.0,
    normal_error_deg: float = 1.5,
    min_patch_radius_factor: float = 1.5,
    max_patch_radius_factor: float = 4.0,
    patch_spacing_factor: float = 0.5,
    normal_iterations: int = 5,
    sigma_spatial: float = 2.0,
    sigma_normal: float = 0.2,
    propagation_passes: int = 3,
    propagation_sigmas: float = 3.0,
) -> tuple[Mesh, np.ndarray, dict]:
    """Geometry for the analysis: (mesh, face normals (m, 3), info dict).

    ``mesh`` itself and its geometric normals when it is clean (or ``mode``
    is off); on a noisy mesh, ``mesh.with_vertices`` of the vertices of
    :func:`patch_normals` and its normals refined by a few bilateral
    iterations.  The options are those of :class:`~rooftops.config.DenoiseConfig`
    (lengths x ``mesh.median_edge_length``).
    """
    options = locals()
    config = DenoiseConfig(**{f.name: options[f.name] for f in fields(DenoiseConfig)})
    scale = mesh.median_edge_length
    normals, topo = mesh.face_normals, mesh.topology
    cos = edge_cosines(normals, topo)[topo.manifold]
    # median angle > threshold  <=>  more than half the edges bend more than it
    noisy = np.mean(cos < np.cos(np.radians(config.auto_threshold_deg))) > 0.5 if len(cos) else False
    med = float(np.degrees(np.arccos(np.clip(np.median(cos[:: max(1, len(cos) // 100_000)]), -1, 1)))) if len(cos) else 0.0
    apply = config.mode == "on" or (config.mode == "auto" and noisy)
    info = {"applied": bool(apply), "median_dihedral_deg": med}
    if not apply:
        return mesh, normals, info
    areas = mesh.face_areas  # of the measured faces
    radius, sigma = patch_radius(mesh, config)
    info.update(patch_radius=radius, vertex_noise=sigma)
    normals, projected = patch_normals(mesh, radius, sigma, config.patch_spacing_factor,
                                       passes=config.propagation_passes, sigmas=config.propagation_sigmas)
    denoised = mesh.with_vertices(projected)
    indptr, indices, ws = _face_neighbours(denoised, areas, config.sigma_spatial * scale)
    # the bilateral iterations (compiled: one pass over the pattern each, the range kernel
    # exp(-|n_i - n_j|² / 2 sigma_normal²) computed as it goes, nothing (nnz,) kept)
    normals = _bilateral(indptr, indices, ws, np.ascontiguousarray(normals), int(config.normal_iterations),
                         1.0 / (2.0 * config.sigma_normal**2))
    info["filtered_median_dihedral_deg"] = _median_dihedral(denoised, normals)
    return denoised, normals, info
