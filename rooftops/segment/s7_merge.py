"""Region merging on the region adjacency graph (ALGORITHM.md §5).

Edge weight between adjacent regions i and j::

    D_ij  = DC_ij * N_ij * S_ij
    DC_ij = |c_i - c_ij| + |c_j - c_ij|

c_i, c_j  region curvature values, (|K_min|, |K_max|) x radius (dimensionless),
          area-weighted as regions merge; c_ij the mean boundary curvature of
          the vertices on the edges the two regions share (the real boundary),
          from the full tensor including sharp edges.
N_ij      nesting: 1 - L_ij / (2 min(P_i, P_j)), where L_ij is the length of
          the common border and P the perimeters.  From 1 (touching at a
          point) down to 0.5 (one region enclosed by the other): a long
          common border makes a merge cheaper.
S_ij      size: min(1, min(A_i, A_j) / A_ref), A_ref an area in m²
          (``small_area``): merges that absorb a small region
          are cheaper, so small patches go first.

The pair with the smallest D_ij is merged until the smallest exceeds
``threshold`` or ``target_regions`` remain.  The optional planarity guard
refuses a merge of two trusted regions (each with at least ``guard_min_faces``
faces, or fewer whose robust plane is well determined) whose planes differ by more
than ``guard_angle_deg`` or whose merged
plane has an RMS above a limit (an absolute part, scale-relative, and a part
relative to the two regions' own RMS, for noisy meshes); an untrusted region must lie
on the plane of the trusted one it joins.  Afterwards regions below
``min_region_faces`` faces, and slivers, join their cheapest neighbour unless a
well-determined small plane that is no crease's chamfer (:func:`_robust_small_planes`), boundary
rectification moves boundary faces to the adjacent region whose plane fits
them better, and faces standing off their region's plane split off into
regions of their own (:func:`split_outliers`).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass, fields

import numba
import numpy as np

from rooftops.config import MergeConfig
from rooftops.core.mesh import Mesh
from rooftops.core.order import unique_inverse
from rooftops.core.planes import (MIN_PLANE_FACES, Moments, label_dot, plane_fit, plane_width, robust_planes,
                                  well_determined)
from rooftops.core.topology import face_centres, face_components, region_boundaries


@dataclass(frozen=True)
class MergeResult:
    label: np.ndarray  # (m,) final region per face, 0..r-1
    value: np.ndarray  # (r, 2) region curvature values
    merges: int
    refused_by_guard: int


def merge_regions(
    mesh: Mesh,
    labels: np.ndarray,
    values: np.ndarray,
    *,
    boundary_curvature: np.ndarray,
    normals: np.ndarray | None = None,
    measured_vertices: np.ndarray | None = None,
    threshold: float = 0.25,
    target_regions: int = 0,
    small_area: float = 10.0,
    guard: bool = True,
    guard_angle_deg: float = 12.0,
    guard_rms_factor: float = 0.35,
    guard_rms_ratio: float = 1.5,
    guard_min_faces: int = 30,
    min_region_faces: int = 30,
    small_plane_normal_error_deg: float = 3.0,
    min_width_factor: float = 2.0,
    rectify_iterations: int = 24,
    planar_fraction: float = 0.8,
    outlier_cost: float = 9.0,
    smoothness: float = 1.0,
    rectify_sigma_factor: float = 0.1,
    rectify_normal_weight: float = 0.02,
    split_host_share: float = 0.4,
    split_sigmas: float = 3.0,
    split_min_area: float = 1.0,
    bent_sigmas: float = 2.5,
    bent_min_rms: float = 0.01,
) -> MergeResult:
    """Greedy RAG merging, small-region clean-up and boundary rectification.

    labels   : (m,) region per face of ``mesh`` from growing, 0..r-1
    values   : (r, 2) region curvature values (dimensionless)
    boundary_curvature : (n, 2) per-vertex boundary curvature (dimensionless)
    normals  : (m, 3) face normals (filtered on noisy meshes); geometric if None
    measured_vertices : (n, 3) the measured vertex positions when
        ``mesh.vertices`` are denoised ones; rectification judges faces by
        them (unbiased at creases)
    The other options are those of :class:`~rooftops.config.MergeConfig`;
    lengths are factors of ``mesh.median_edge_length``.

    With rectification on, the merging runs twice: rectification dissolves
    the bands of bent faces that dense or noisy meshes leave along creases
    (they fit neither plane, so the guard keeps them apart), after which the
    pieces of one plane that the band separated can meet and merge.
    """
    options = locals()
    config = MergeConfig(**{f.name: options[f.name] for f in fields(MergeConfig)})
    label = np.asarray(labels, dtype=np.int64)
    value = np.asarray(values, float)
    normals = mesh.face_normals if normals is None else normals
    if label.shape != (len(mesh.faces),) or value.ndim != 2 or value.shape[1] != 2 or len(value) <= label.max():
        raise ValueError(f"merge_regions: labels (m,) 0..r-1 and values (r, 2), got {label.shape}, {value.shape}")
    if boundary_curvature.shape != (len(mesh.vertices), 2):
        raise ValueError(f"merge_regions: boundary_curvature must be ({len(mesh.vertices)}, 2), got {boundary_curvature.shape}")
    topo, areas, scale = mesh.topology, mesh.face_areas, mesh.median_edge_length
    face_moments = mesh.face_moments
    # faces are judged by their centroids from the measured vertices
    judged = mesh.face_centres if measured_vertices is None else face_centres(measured_vertices, mesh.faces)
    args = (mesh.edge_lengths, topo, areas, boundary_curvature, scale, config, face_moments, normals, judged)
    label, value, merges, refused = _greedy(label, value, *args)
    if config.rectify_iterations:
        label = rectify(label, judged, topo, normals, face_moments, scale, config)
        label, value, m2, r2 = _greedy(*_compact(label, value), *args)
        merges, refused = merges + m2, refused + r2
        label = rectify(label, judged, topo, normals, face_moments, scale, config)
        for _ in range(2 if config.split_sigmas > 0 else 0):  # twice: a split can reveal the next level
            before = int(label.max())
            label, value = split_outliers(label, value, judged, topo, normals, face_moments,
                                          mesh.edge_lengths, scale, config)
            label, value = split_bent(label, value, judged, normals, face_moments, scale, config)
            if int(label.max()) == before:
                break
            label = rectify(label, judged, topo, normals, face_moments, scale, config)
    label, value = _compact(label, value)
    area = np.bincount(label, weights=areas)
    order = np.argsort(-area, kind="stable")
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    return MergeResult(rank[label], value[order], merges, refused)


def _compact(label, value):
    """Renumber labels to 0..k-1 (keeping their values)."""
    uniq, label = unique_inverse(label)
    return label, value[uniq]


def _small_plane(count, area, first, second, rms, floor, config: MergeConfig):
    """Whether regions of fewer faces than the face-count rules ask (count, area (r,),
    first (r, 3), second (r, 3, 3), their plane RMS (r,)) are planes all the same: at least
    ``split_min_area`` of surface and well determined
    (:func:`~rooftops.core.planes.well_determined`, ``small_plane_normal_error_deg``)."""
    return (np.asarray(area) >= config.split_min_area) & well_determined(
        count, area, first, second, rms, floor, config.small_plane_normal_error_deg)


def _robust_small_planes(label, r, count, area, perimeter, face_moments, normals, centres, scale,
                         config: MergeConfig) -> np.ndarray:
    """(r,) whether each region that the clean-up would join to a neighbour (fewer faces than
    ``min_region_faces`` or ``guard_min_faces``, or a mean width 2 A / P, count, area and
    perimeter (r,), under ``min_width_factor`` edges) is a plane all the same, judged on its robust plane
    (:func:`~rooftops.core.planes.robust_planes`): ``planar_fraction`` of its area on it, and
    its inliers a well-determined small plane (:func:`_small_plane`) at least
    ``min_width_factor`` edges wide (:func:`~rooftops.core.planes.plane_width`).  A dormer
    slope of a mesh of 37 cm edges is one: 32 faces, 1.43 m wide as sqrt(12 lambda_1) where 2 A / P
    (the zigzag of its border) gives 0.75 m; so is one of 10 faces that took a face of its
    cheek while growing, which tilts its plain fit.  The bands of bent faces along a crease are not: too narrow, or
    (along a bent crease) no plane."""
    ok = np.zeros(r, dtype=bool)
    if config.small_plane_normal_error_deg <= 0:
        return ok
    min_width = config.min_width_factor * scale
    few = (count < max(config.guard_min_faces, config.min_region_faces)) | (2.0 * area < min_width * perimeter)
    candidate = few & (count >= MIN_PLANE_FACES) & (area >= config.split_min_area)
    small = np.flatnonzero(candidate)
    if not len(small):
        return ok
    at = np.flatnonzero(candidate[label])
    index = np.full(r, -1, dtype=np.int64)
    index[small] = np.arange(len(small))
    sub = index[label[at]]
    packed = face_moments.packed().take(at, axis=1)
    floor = config.rectify_sigma_factor * scale
    _, _, rms, inlier, share, _ = robust_planes(sub, len(small), Moments.of_packed(packed), normals[at], centres[at],
                                                config.guard_angle_deg, floor=floor)
    kept = np.flatnonzero(inlier)
    mom = Moments.of_packed(packed.take(kept, axis=1)).reduce(sub[kept], len(small))
    n_in = np.bincount(sub[kept], minlength=len(small))
    ok[small] = ((share >= config.planar_fraction) & (plane_width(mom.area, mom.first, mom.second) >= min_width)
                 & _small_plane(n_in, mom.area, mom.first, mom.second, rms, floor, config))
    return ok


def _greedy(label, value, lengths, topo, areas, boundary_value, scale, config, face_moments, normals, centres):
    """One pass of greedy merging plus the small-region clean-up.

    Returns face labels (indices into the returned values), region values,
    and the numbers of merges and guard refusals.
    """
    r = int(label.max()) + 1
    value = np.asarray(value, float).copy()
    mom = face_moments.reduce(label, r)
    count = np.bincount(label, minlength=r)
    ri, rj, length, vsum, vcount, perimeter = region_boundaries(label, topo, boundary_value, lengths)
    # regions whose plane the guard trusts: enough faces, or fewer that determine it well
    small_plane = _robust_small_planes(label, r, count, mom.area, perimeter, face_moments, normals, centres, scale,
                                       config)
    trusted = (count >= config.guard_min_faces) | small_plane

    # the region adjacency graph: adj[i][k] is the pair's index into the arrays of its
    # common border (length, boundary-curvature sum (2,) and count), which merge as regions do
    adj: list[dict] = [dict() for _ in range(r)]
    for p, (a, b) in enumerate(zip(ri.tolist(), rj.tolist())):
        adj[a][b] = p
        adj[b][a] = p
    border = np.asarray(length, float).copy()
    curv_sum = np.asarray(vsum, float).copy()
    curv_count = np.asarray(vcount, float).copy()

    a_ref = config.small_area
    max_cos = np.cos(np.radians(config.guard_angle_deg))
    rms_limit = config.guard_rms_factor * scale
    alive = np.ones(r, dtype=bool)
    version = np.zeros(r, dtype=np.int64)
    # a refused pair stays refused until one of its regions changes: refused_at[p] is the
    # sum of the two regions' versions when the guard refused it (-1: never)
    refused_at = np.full(len(border), -1, dtype=np.int64)
    normal, _, rms = plane_fit(mom.area, mom.first, mom.second)

    def cheapest(i):
        """(D, k): region i's cheapest neighbour k over the pairs not refused (k = -1: none)."""
        nb = adj[i]
        if not nb:
            return math.inf, -1
        ks = np.fromiter(nb.keys(), np.int64, len(nb))
        ps = np.fromiter(nb.values(), np.int64, len(nb))
        return _cheapest(i, ks, ps, value, perimeter, mom.area, border, curv_sum, curv_count, a_ref, refused_at, version)

    def off_plane(j, i):
        """Mean squared distance of region j's surface to region i's plane."""
        n = normal[i]
        d = float(n @ mom.first[i]) / max(mom.area[i], 1e-300)
        return float(n @ mom.second[j] @ n - 2.0 * d * (n @ mom.first[j]) + d * d * mom.area[j]) / max(mom.area[j], 1e-300)

    def guarded(i, j):
        if not config.guard:
            return False
        # the reference plane is the trusted one, or of two the one of more faces
        first = trusted[i] > trusted[j] or (trusted[i] == trusted[j] and count[i] >= count[j])
        big, small = (i, j) if first else (j, i)
        if not trusted[big]:
            return False
        tol = lambda k: rms_limit**2 + config.guard_rms_ratio**2 * rms[k] ** 2  # noqa: E731
        # a small region (too small for a trustworthy normal) must lie on the big one's plane
        if off_plane(small, big) > tol(big):
            return True
        if not trusted[small]:
            return False
        # (not the reverse: a smaller plane's extrapolation over the big one is unreliable)
        if abs(float(normal[i] @ normal[j])) < max_cos:
            return True
        a_i, a_j = mom.area[i], mom.area[j]
        _, _, merged_rms = plane_fit(a_i + a_j, mom.first[i] + mom.first[j], mom.second[i] + mom.second[j])
        own = (a_i * rms[i] ** 2 + a_j * rms[j] ** 2) / max(a_i + a_j, 1e-300)
        return float(merged_rms) ** 2 > rms_limit**2 + config.guard_rms_ratio**2 * own

    parent = np.arange(r)
    regions, merges, refused = r, 0, 0
    target = max(config.target_regions, 1)

    def absorb(i, j):
        """Merge region j into i."""
        a_i, a_j = mom.area[i], mom.area[j]
        value[i] = (value[i] * a_i + value[j] * a_j) / max(a_i + a_j, 1e-300)
        perimeter[i] += perimeter[j] - 2.0 * border[adj[i][j]]
        mom.area[i] += a_j
        mom.first[i] += mom.first[j]
        mom.second[i] += mom.second[j]
        count[i] += count[j]
        trusted[i] = trusted[i] or trusted[j] or count[i] >= config.guard_min_faces
        small_plane[i] = small_plane[i] or small_plane[j]
        del adj[i][j]
        del adj[j][i]
        for k, p in adj[j].items():
            del adj[k][j]
            q = adj[i].get(k)
            if q is None:  # j's border with k becomes i's
                adj[i][k] = adj[k][i] = q = p
            else:
                border[q] += border[p]
                curv_sum[q] += curv_sum[p]
                curv_count[q] += curv_count[p]
            refused_at[q] = -1
        adj[j] = {}
        alive[j] = False
        parent[j] = i
        n_i, _, rms_i = plane_fit(mom.area[i], mom.first[i], mom.second[i])
        normal[i], rms[i] = n_i, rms_i
        version[i] += 1
        version[j] += 1

    # Greedy merging, exact, with one heap entry per region: its cheapest pair when the
    # region last changed.  A pair's weight changes only when one of its regions does, and
    # then that region's fresh entry holds it, so the smallest key never exceeds the
    # cheapest pair's weight; a popped region whose pairs have since grown dearer than the
    # next key goes back with its current cheapest.  A merge costs one pass over the merged
    # region's neighbours (compiled), not a heap push per neighbour: on a fragmented noisy
    # mesh a roof region absorbs thousands of pieces, each with hundreds of neighbours.
    heap = []

    def push(i):
        d, k = cheapest(i)
        if k >= 0:
            heapq.heappush(heap, (d, i, version[i]))

    for i in range(r):
        push(i)
    while heap and regions > target:
        _, i, v = heapq.heappop(heap)
        if not alive[i] or v != version[i]:
            continue
        d, k = cheapest(i)
        if k < 0:
            continue
        if heap and d > heap[0][0]:
            heapq.heappush(heap, (d, i, v))
            continue
        if d > config.threshold:
            break
        a, b = (i, k) if i < k else (k, i)
        if guarded(a, b):
            refused += 1
            refused_at[adj[a][b]] = version[a] + version[b]
            heapq.heappush(heap, (d, i, v))  # its next cheapest pair at the next pop
            continue
        absorb(a, b)
        regions -= 1
        merges += 1
        push(a)

    # small regions, and slivers narrower than min_width (mean width 2 A / P),
    # join their cheapest neighbour whatever the distance
    refused_at[:] = -1  # whatever the guard refused
    min_width = config.min_width_factor * scale

    floor = config.rectify_sigma_factor * scale

    bend = math.radians(config.guard_angle_deg)

    def chamfer(i):
        """Whether region i's plane lies between those of two trusted neighbours (within the
        guard angle of their arc): the band of bent faces along the crease between them."""
        near = [k for k in adj[i] if trusted[k]]
        to = {k: math.acos(min(1.0, abs(float(normal[i] @ normal[k])))) for k in near}
        return any(to[j] + to[k] <= math.acos(min(1.0, abs(float(normal[j] @ normal[k])))) + bend
                   for a, j in enumerate(near) for k in near[a + 1:])

    def too_small(i):
        if small_plane[i] and not chamfer(i):
            return False
        if 2.0 * mom.area[i] < min_width * perimeter[i]:
            return True
        if count[i] >= config.min_region_faces:
            return False
        return not _small_plane(count[i], mom.area[i], mom.first[i], mom.second[i], rms[i], floor, config)

    for i in np.argsort(count, kind="stable"):
        if not alive[i] or not too_small(i) or not adj[i]:
            continue
        absorb(cheapest(i)[1], i)
        merges += 1

    # resolve the union-find and renumber by decreasing area
    root = parent.copy()
    while True:
        nxt = root[root]
        if np.array_equal(nxt, root):
            break
        root = nxt
    return root[label], value, merges, refused


@numba.njit(cache=True, nogil=True)
def _cheapest(i, ks, ps, value, perimeter, area, border, curv_sum, curv_count, a_ref, refused_at, version):
    """(D_ik, k) of region i's cheapest neighbour among ks (q,) over pairs ps (q,), skipping
    the pairs the guard refused since their regions last changed; ties go to the smaller
    k; (inf, -1) when none is left.  value (r, 2), perimeter and area (r,); the pairs'
    border length, boundary-curvature sum (p, 2) and count (p,)."""
    best, best_k = np.inf, -1
    for t in range(len(ks)):
        k, p = ks[t], ps[t]
        if refused_at[p] == version[i] + version[k]:
            continue
        c = max(curv_count[p], 1.0)
        c0, c1 = curv_sum[p, 0] / c, curv_sum[p, 1] / c
        dc = (math.sqrt((value[i, 0] - c0) ** 2 + (value[i, 1] - c1) ** 2)
              + math.sqrt((value[k, 0] - c0) ** 2 + (value[k, 1] - c1) ** 2))
        n_ik = 1.0 - border[p] / (2.0 * max(min(perimeter[i], perimeter[k]), 1e-300))
        s_ik = min(1.0, min(area[i], area[k]) / a_ref) if a_ref > 0 else 1.0
        w = dc * n_ik * s_ik
        if w < best or (w == best and k < best_k):
            best, best_k = w, k
    return best, best_k


def rectify(label, centre, topo, normals, face_moments: Moments, scale, config: MergeConfig):
    """Boundary rectification by iterated conditional modes on plane models.

    label (m,) region per face; centre (m, 3) face centroids; normals (m, 3).

    The thesis dropped the boundary rectification of Lavoué et al. (2005);
    this is a planar version of it.  Every *planar* region (at least
    ``guard_min_faces`` faces on its plane, or fewer that determine it well:
    :func:`_small_plane`; and ``planar_fraction`` of its area) is a plane model; the plane is robust
    (:func:`rooftops.core.planes.robust_planes`: the dominant normal, then the
    faces that agree with it within ``guard_angle_deg`` and lie within 3 noise
    levels), so a strip of a neighbour's faces does not tilt it.  Each face on
    a region border takes, among its own and its neighbours' labels, the one
    with the lowest cost::

        (d / sigma)^2 + w_n (1 - |n_f . n_L|) / (1 - cos guard_angle)
            + smoothness * (number of its 3 neighbours with another label)

    d is the distance of the face centroid to the plane, sigma a small
    scale-relative floor (``rectify_sigma_factor``) combined with the planes'
    median RMS (the noise level).  A non-planar label costs ``outlier_cost`` instead of the data
    term, so the bent bands that noisy or rounded creases leave dissolve
    into the planes beside them, and borders settle where the planes meet.
    Plane fits are refreshed every few passes.  The passes stop when no
    face moves, or when a pass returns to the labels of two passes back (all
    border faces move at once, and a few on a tie between two planes flip
    with every pass: the rest would only repeat the two states).
    """
    label = label.copy()
    nb = topo.neighbour
    max_cos = np.cos(np.radians(config.guard_angle_deg))
    before = None  # the labels two passes back: a pass that returns to them ends the loop
    for it in range(config.rectify_iterations):
        if it % 4 == 0:
            r = int(label.max()) + 1
            normal, offset, rms, inlier, share, _ = robust_planes(
                label, r, face_moments, normals, centre, config.guard_angle_deg, floor=config.rectify_sigma_factor * scale)
            count = np.bincount(label, weights=inlier, minlength=r)
            enough = count >= config.guard_min_faces
            small = np.flatnonzero(~enough & (count >= MIN_PLANE_FACES))
            if len(small) and config.small_plane_normal_error_deg > 0:
                # the smaller ones are plane models when their inliers determine the plane well
                at = np.flatnonzero(inlier & np.isin(label, small))
                mom = Moments.of_packed(face_moments.packed().take(at, axis=1)).reduce(label[at], r)
                floor = config.rectify_sigma_factor * scale
                enough[small] = _small_plane(count[small], mom.area[small], mom.first[small], mom.second[small],
                                             rms[small], floor, config)
            planar = (share >= config.planar_fraction) & enough
            noise = float(np.median(rms[planar])) if planar.any() else 0.0
            sigma = np.sqrt((config.rectify_sigma_factor * scale) ** 2 + noise**2)
        new, moved = _icm_pass(label, nb, centre, normals, normal, offset, planar, sigma,
                               config.rectify_normal_weight, 1.0 - max_cos, config.outlier_cost, config.smoothness)
        if moved == 0:
            break
        # a few faces on a tie between two planes flip back and forth with every pass
        # (each pass moves all border faces at once): when a pass returns to the labels of
        # two passes back, further passes only repeat the two
        previous, label = label, new
        if before is not None and np.array_equal(label, before):
            break
        before = previous
    return label


@numba.njit(cache=True, nogil=True, parallel=True)
def _icm_pass(label, nb, centre, normals, normal, offset, planar, sigma, normal_weight, one_minus_cos, outlier_cost,
              smoothness):
    """One pass of :func:`rectify`: the labels (m,) after every border face took its
    cheapest label of its own and its neighbours' (all faces judged on the labels before
    the pass), and how many faces moved."""
    out = label.copy()
    moved = 0
    for f in numba.prange(len(label)):
        own = label[f]
        # the candidates: its own label and its neighbours' (-1: no neighbour), as scalars
        # (an array per face would be an allocation per face)
        c1 = label[nb[f, 0]] if nb[f, 0] >= 0 else -1
        c2 = label[nb[f, 1]] if nb[f, 1] >= 0 else -1
        c3 = label[nb[f, 2]] if nb[f, 2] >= 0 else -1
        if not ((c1 >= 0 and c1 != own) or (c2 >= 0 and c2 != own) or (c3 >= 0 and c3 != own)):
            continue
        best, best_label, best_cost, own_cost = 0, own, np.inf, np.inf
        for i in range(4):
            c = own if i == 0 else (c1 if i == 1 else (c2 if i == 2 else c3))
            if c < 0:
                continue
            if planar[c]:
                # dot products in np.einsum's order (x and z, then y)
                dist = ((centre[f, 0] * normal[c, 0] + centre[f, 2] * normal[c, 2]) + centre[f, 1] * normal[c, 1]
                        - offset[c])
                facing = abs((normals[f, 0] * normal[c, 0] + normals[f, 2] * normal[c, 2])
                             + normals[f, 1] * normal[c, 1])
                data = (dist / sigma) ** 2 + normal_weight * (1.0 - facing) / one_minus_cos
            else:
                data = outlier_cost
            same = (c1 == c) + (c2 == c) + (c3 == c)
            cost = data + smoothness * (3 - same)
            if i == 0:
                own_cost = cost
            if cost < best_cost:
                best, best_label, best_cost = i, c, cost
        if best > 0 and best_cost < own_cost:
            out[f] = best_label
            moved += 1
    return out, moved


def split_outliers(label, value, centre, topo, normals, face_moments: Moments, lengths, scale, config: MergeConfig):
    """Give the faces that stand off a plane region's robust plane a region of their own.

    Faces of a region with a dominant plane (its robust plane, see
    :func:`rectify`, holds ``split_host_share`` of its area) farther than
    ``split_sigmas`` noise levels from that plane, connected within the region, become a new
    region when they cover ``split_min_area``, ``guard_min_faces`` faces and a
    mean width (2 area / perimeter) of ``min_width_factor`` edges, and are a
    plane model themselves: the small planes (dormer cheeks, bay roofs, a
    lower annex, one level of a stepped roof) that the merging gave to a large
    neighbour.  Bands of bent faces at creases lie on the plane and stay.
    Returns labels and values (new regions take their host's value).
    """

    r = int(label.max()) + 1
    # normals agree within twice the guard angle: on noisy meshes the filtered normals of one plane spread wide
    angle = 2.0 * config.guard_angle_deg
    floor = config.rectify_sigma_factor * scale
    normal, offset, _, inlier, share, noise = robust_planes(label, r, face_moments, normals, centre, angle, floor=floor)
    count = np.bincount(label, weights=inlier, minlength=r)
    # a host has a dominant plane (two levels of a step: the larger holds half or so)
    host_ok = (share >= config.split_host_share) & (count >= config.guard_min_faces)
    sigma = float(np.hypot(floor, noise))
    dist = label_dot(centre, normal, label, offset)
    out = host_ok[label] & (np.abs(dist) > config.split_sigmas * sigma)
    if not out.any():
        return label, value
    # components of off-plane faces, within one region and on one side of its plane
    nb = topo.neighbour
    m = len(label)
    comp_o = face_components(nb, np.where(out, 2 * label + (dist > 0), -1))[out]
    c = int(comp_o.max()) + 1
    cface = np.full(m, -1)
    cface[out] = comp_o
    area = np.bincount(comp_o, weights=face_moments.area[out], minlength=c)
    n_faces = np.bincount(comp_o, minlength=c)
    # perimeter: face edges whose neighbour is in another component (or none)
    edge_len = lengths[topo.face_edges]
    other = np.where(nb >= 0, cface[np.maximum(nb, 0)], -2) != cface[:, None]
    perimeter = np.bincount(cface[out], weights=(edge_len * other)[out].sum(axis=1), minlength=c)
    keep = (area >= config.split_min_area) & (n_faces >= config.guard_min_faces)
    keep &= 2.0 * area >= config.min_width_factor * scale * perimeter
    if not keep.any():
        return label, value
    new_id = np.full(c, -1)
    new_id[keep] = r + np.arange(int(keep.sum()))
    moved = out & keep[np.maximum(cface, 0)]
    host = label.copy()
    label = label.copy()
    label[moved] = new_id[cface[moved]]
    # the new regions must be plane models themselves, or they go back
    n2 = int(label.max()) + 1
    _, _, _, inlier2, share2, _ = robust_planes(label, n2, face_moments, normals, centre, angle, sigma=sigma)
    count2 = np.bincount(label, weights=inlier2, minlength=n2)
    bad = (share2 < config.planar_fraction) | (count2 < config.guard_min_faces)
    back = moved & bad[label]
    label[back] = host[back]
    hosts = np.zeros(n2, dtype=np.int64)
    hosts[label[moved & ~back]] = host[moved & ~back]
    value = np.concatenate([value, value[hosts[r:]]]) if n2 > r else value
    return _compact(label, value)


def split_bent(label, value, centre, normals, face_moments: Moments, scale, config: MergeConfig,
               iterations: int = 6):
    """Split regions that are two planes meeting at a shallow crease into the two.

    label (m,) region per face; centre (m, 3) face centroids; normals (m, 3).

    On a coarse noisy mesh two slopes a few degrees apart (the two pitches of a
    mansard or a bent roof, 5-8 degrees) grow into one region: the normal test
    of the growing allows them and the crease leaves no curvature band the
    clusters see.  Such a region stands out by its plane's RMS: above
    ``bent_sigmas`` x the noise (the median plane RMS of the regions of
    ``guard_min_faces`` faces or more, most of them single planes; at least
    ``bent_min_rms``).  Its faces are parted by their normals
    along the direction in which they spread most, then by distance to the two
    planes fitted to the parts (k-planes, ``iterations`` rounds).  The split stands when
    both parts cover ``split_min_area`` and ``guard_min_faces`` faces, neither
    part's RMS is above the flag, and the two planes' RMS is at most half the
    one plane's; boundary rectification (:func:`rectify`) then settles the
    border on the crease.  Returns labels and values (the new region takes its
    host's value).
    """
    if config.bent_sigmas <= 0:
        return label, value
    r = int(label.max()) + 1
    count = np.bincount(label, minlength=r)
    whole = face_moments.reduce(label, r)
    _, _, rms_whole = plane_fit(whole.area, whole.first, whole.second)
    trusted = count >= config.guard_min_faces
    if not trusted.any():
        return label, value
    limit = config.bent_sigmas * max(float(np.median(rms_whole[trusted])), config.bent_min_rms)
    flagged = (rms_whole > limit) & (count >= 2 * config.guard_min_faces) & (whole.area >= 2 * config.split_min_area)
    if not flagged.any():
        return label, value
    at = np.flatnonzero(flagged[label])
    lab = label[at]
    k = np.full(r, -1)
    k[flagged] = np.arange(int(flagged.sum()))
    g = k[lab]  # the flagged region of each face, 0..f-1
    nf = int(flagged.sum())
    sub_moments = Moments.of_packed(face_moments.packed().take(at, axis=1))
    area = sub_moments.area
    n = normals[at]
    # first parting: the normals' side of their mean along the direction they spread most
    mean = np.stack([np.bincount(g, weights=area * n[:, d], minlength=nf) for d in range(3)], axis=1)
    mean /= np.maximum(np.linalg.norm(mean, axis=1), 1e-300)[:, None]
    t = n - mean[g]
    cov = np.stack([np.bincount(g, weights=area * t[:, i] * t[:, j], minlength=nf)
                    for i in range(3) for j in range(3)], axis=1).reshape(nf, 3, 3)
    axis = np.linalg.eigh(cov)[1][:, :, 2]
    side = (np.einsum("ij,ij->i", t, axis[g]) > 0).astype(np.int64)
    x = centre[at]
    for _ in range(iterations):
        mom = sub_moments.reduce(2 * g + side, 2 * nf)
        normal, mu, rms_part = plane_fit(mom.area, mom.first, mom.second)
        d = np.stack([np.abs(np.einsum("ij,ij->i", x - mu[2 * g + c], normal[2 * g + c])) for c in (0, 1)], axis=1)
        new = np.argmin(d, axis=1)
        if np.array_equal(new, side):
            break
        side = new
    else:  # the last round moved faces: the parts' fits of the final sides
        mom = sub_moments.reduce(2 * g + side, 2 * nf)
        _, _, rms_part = plane_fit(mom.area, mom.first, mom.second)
    n_part = np.bincount(2 * g + side, minlength=2 * nf).reshape(nf, 2)
    a_part, rms_part = mom.area.reshape(nf, 2), rms_part.reshape(nf, 2)
    two = np.sqrt((a_part * rms_part**2).sum(axis=1) / np.maximum(a_part.sum(axis=1), 1e-300))
    ok = (n_part >= config.guard_min_faces).all(axis=1) & (a_part >= config.split_min_area).all(axis=1)
    ok &= (rms_part <= limit).all(axis=1) & (two <= 0.5 * rms_whole[flagged])
    if not ok.any():
        return label, value
    new_id = np.full(nf, -1)
    new_id[ok] = r + np.arange(int(ok.sum()))
    move = ok[g] & (side == 1)
    label = label.copy()
    label[at[move]] = new_id[g[move]]
    value = np.concatenate([value, value[np.flatnonzero(flagged)[ok]]])
    return label, value
