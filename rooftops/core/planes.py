"""Area-weighted plane fits from accumulated moments.

The per-face passes that every stage repeats (moments summed per region, the
mean shift of face normals, weighted medians per region) are compiled
kernels (numba): one pass over the faces each, without numpy's temporaries,
in parallel over runs of faces, each summed in face order into its own
per-region array, the runs added in order (:func:`rooftops.core.order.run_count`:
the floats are the same whatever the thread count).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from rooftops.core.order import add_runs, run_count, run_range

#: a plane fit of fewer faces than this is no plane model, however well it fits
MIN_PLANE_FACES = 6


@dataclass
class Moments:
    """Area moments per region, enough for an exact area-weighted plane fit.

    area (r,), first (r, 3) = ∫x dA, second (r, 3, 3) = ∫x xᵀ dA
    """

    area: np.ndarray
    first: np.ndarray
    second: np.ndarray

    @staticmethod
    def of_faces(vertices: np.ndarray, faces: np.ndarray, areas: np.ndarray) -> "PackedMoments":
        """Exact moments of the triangles faces (m, 3) of vertices (n, 3), of areas (m,):
        ∫x xᵀ dA = A/12 (9 x̄ x̄ᵀ + a aᵀ + b bᵀ + c cᵀ) for corners a, b, c, in the rows
        of :meth:`packed` (one compiled pass, no (m, 3, 3) temporaries)."""
        return Moments.of_packed(_face_packed(np.ascontiguousarray(vertices, dtype=np.float64),
                                              np.ascontiguousarray(faces, dtype=np.int64),
                                              np.ascontiguousarray(areas, dtype=np.float64)))

    @staticmethod
    def of_packed(packed: np.ndarray) -> "PackedMoments":
        """Moments of the (10, r) rows of :meth:`packed` (kept as they are)."""
        return PackedMoments(packed)

    def packed(self) -> np.ndarray:
        """(10, r) contiguous rows area, first x y z, second xx xy xz yy yz zz."""
        out = np.empty((10, len(self.area)))
        out[0] = self.area
        out[1:4] = self.first.T
        for row, (i, j) in enumerate(_UPPER, start=4):
            out[row] = self.second[:, i, j]
        return out

    def reduce(self, label: np.ndarray, n: int) -> "Moments":
        """Sum face moments per label (0..n-1)."""
        return _reduce_packed(self.packed(), label, n)


_UPPER = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]


class PackedMoments(Moments):
    """:class:`Moments` kept as their (10, r) packed rows: area and first are views of
    them, second (r, 3, 3) is built when asked for (per face it is only ever summed, so a
    mesh's face moments hold 80 bytes a face, not 152)."""

    def __init__(self, packed: np.ndarray):
        if packed.ndim != 2 or packed.shape[0] != 10:
            raise ValueError(f"PackedMoments: packed rows must be (10, r), got {packed.shape}")
        self._rows = packed
        self.area = packed[0]
        self.first = packed[1:4].T

    @property
    def second(self) -> np.ndarray:
        return self._rows[[4, 5, 6, 5, 7, 8, 6, 8, 9]].T.reshape(-1, 3, 3)

    def packed(self) -> np.ndarray:
        return self._rows


@numba.njit(cache=True, nogil=True, parallel=True)
def _face_packed(vertices, faces, areas):
    out = np.empty((10, len(faces)))
    for f in numba.prange(len(faces)):
        a, b, c = faces[f, 0], faces[f, 1], faces[f, 2]
        area = areas[f]
        w = area / 12.0
        x = (vertices[a, 0] + vertices[b, 0] + vertices[c, 0]) / 3.0
        y = (vertices[a, 1] + vertices[b, 1] + vertices[c, 1]) / 3.0
        z = (vertices[a, 2] + vertices[b, 2] + vertices[c, 2]) / 3.0
        out[0, f], out[1, f], out[2, f], out[3, f] = area, area * x, area * y, area * z
        out[4, f] = w * (9.0 * (x * x) + _corner_products(vertices, a, b, c, 0, 0))
        out[5, f] = w * (9.0 * (x * y) + _corner_products(vertices, a, b, c, 0, 1))
        out[6, f] = w * (9.0 * (x * z) + _corner_products(vertices, a, b, c, 0, 2))
        out[7, f] = w * (9.0 * (y * y) + _corner_products(vertices, a, b, c, 1, 1))
        out[8, f] = w * (9.0 * (y * z) + _corner_products(vertices, a, b, c, 1, 2))
        out[9, f] = w * (9.0 * (z * z) + _corner_products(vertices, a, b, c, 2, 2))
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _corner_products(vertices, a, b, c, i, j):
    """a_i a_j + b_i b_j + c_i c_j for the corners a, b, c."""
    return vertices[a, i] * vertices[a, j] + vertices[b, i] * vertices[b, j] + vertices[c, i] * vertices[c, j]


@numba.njit(cache=True, nogil=True, parallel=True)
def _packed_sums(packed, label, n):
    """(n, rows) sums of the packed rows (rows, m) per label (m,)."""
    rows, m = packed.shape
    runs = run_count(m, n)
    part = np.zeros((runs, n, rows))
    for c in numba.prange(runs):
        lo, hi = run_range(c, runs, m)
        for f in range(lo, hi):
            lab = label[f]
            for r in range(rows):
                part[c, lab, r] += packed[r, f]
    return add_runs(part)


def _reduce_packed(packed, label, n) -> Moments:
    """:class:`Moments` (n regions) of the packed (10, m) rows summed per label (m,)."""
    return _packed_moments(_packed_sums(np.asarray(packed, dtype=np.float64), np.asarray(label, dtype=np.int64),
                                        int(n)), n)


def _packed_moments(sums, n) -> Moments:
    """:class:`Moments` of n regions from their summed packed rows (n, 10)."""
    return Moments(sums[:, 0], sums[:, 1:4], sums[:, [4, 5, 6, 5, 7, 8, 6, 8, 9]].reshape(n, 3, 3))


@numba.njit(cache=True, nogil=True, parallel=True)
def _band_sums(packed, label, n, centres, normal, offset, agree, band):
    """(n, rows) sums of the packed rows (rows, m) per label (m,) over the faces of ``agree``
    (m,) whose centre (m, 3) lies within ``band`` of its label's plane (normal (n, 3),
    offset (n,); the distance in :func:`label_dot`'s order), and those faces (m,) bool."""
    rows, m = packed.shape
    runs = run_count(m, n)
    part = np.zeros((runs, n, rows))
    inlier = np.zeros(m, dtype=np.bool_)
    for c in numba.prange(runs):
        lo, hi = run_range(c, runs, m)
        for f in range(lo, hi):
            if agree[f]:
                lab = label[f]
                d = ((centres[f, 0] * normal[lab, 0] + centres[f, 2] * normal[lab, 2]) + centres[f, 1] * normal[lab, 1]
                     - offset[lab])
                if abs(d) <= band:
                    inlier[f] = True
                    for r in range(rows):
                        part[c, lab, r] += packed[r, f]
    return add_runs(part), inlier


def plane_fit(area, first, second):
    """Area-weighted least-squares planes from moments (broadcasts over leading axes).

    Returns unit normal (..., 3), centroid (..., 3) and RMS distance (...).
    """
    mu, cov = _centroid_covariance(area, first, second)
    w, v = np.linalg.eigh(cov)
    return v[..., :, 0], mu, np.sqrt(np.maximum(w[..., 0], 0.0))


def _centroid_covariance(area, first, second):
    """Centroids (..., 3) and area-weighted covariances (..., 3, 3) from moments."""
    area = np.maximum(np.asarray(area, float), 1e-300)
    mu = first / area[..., None]
    return mu, second / area[..., None, None] - mu[..., :, None] * mu[..., None, :]


def normal_error_deg(area, first, second, count, sigma):
    """Standard error (degrees) of the normals of least-squares planes from their moments
    (broadcasts over leading axes): ``atan(sigma / sqrt(count * lambda_1))``, with
    ``lambda_1`` the smaller in-plane variance of the surface (the middle eigenvalue of
    its covariance), ``count`` the independent samples (faces) and ``sigma`` the noise
    of their distances to the plane.  A small plane of a clean mesh is well determined;
    a patch of the same size on a noisy mesh, or a narrow strip, is not.
    """
    spread = np.maximum(_in_plane_variance(area, first, second), 1e-300)
    return np.degrees(np.arctan(np.asarray(sigma, float) / np.sqrt(np.maximum(count, 1) * spread)))


def plane_width(area, first, second):
    """Width (...) of surfaces from their moments (broadcasts over leading axes): that of the
    rectangle of the same smaller in-plane variance ``lambda_1``, ``sqrt(12 lambda_1)``.  Unlike
    the mean width 2 A / P it does not see the zigzag of mesh edges along a border: a 1.5 m
    wide dormer slope of a coarse mesh is 1.5 m wide."""
    return np.sqrt(12.0 * np.maximum(_in_plane_variance(area, first, second), 0.0))


def _in_plane_variance(area, first, second):
    """(...) the smaller in-plane variance ``lambda_1`` of surfaces from their moments: the
    middle eigenvalue of their area-weighted covariance."""
    _, cov = _centroid_covariance(area, first, second)
    return np.linalg.eigvalsh(cov)[..., 1]


def well_determined(count, area, first, second, rms, floor: float, max_error_deg: float) -> np.ndarray:
    """Whether planes fitted to few faces are well determined all the same (broadcasts over
    leading axes): at least :data:`MIN_PLANE_FACES` faces and a normal standard error
    (:func:`normal_error_deg`, noise their RMS with the ``floor``) of at most
    ``max_error_deg`` (0: never).  The small dormer slopes of a coarse mesh are; the
    fragments a noisy dense mesh breaks into, of the same face count, are not."""
    if max_error_deg <= 0:
        return np.zeros(np.shape(count), dtype=bool)
    error = normal_error_deg(area, first, second, count, np.hypot(rms, floor))
    return (np.asarray(count) >= MIN_PLANE_FACES) & (error <= max_error_deg)


@numba.njit(cache=True, nogil=True, parallel=True)
def _weighted_median(values, weights, label, k, mask):
    m = len(values)
    every = len(mask) == 0
    # the faces of each label together (a counting sort by label; the faces off the mask
    # left out), then a selection in each label's own slice, labels in parallel
    end = np.zeros(k + 1, dtype=np.int64)
    has = np.zeros(k, dtype=np.bool_)
    for f in range(m):
        has[label[f]] = True
        if every or mask[f]:
            end[label[f] + 1] += 1
    for i in range(k):
        end[i + 1] += end[i]
    fill = end[:-1].copy()
    val = np.empty(end[k])
    wgt = np.empty(end[k])
    for f in range(m):
        if every or mask[f]:
            p = fill[label[f]]
            val[p] = values[f]
            wgt[p] = weights[f]
            fill[label[f]] += 1
    out = np.zeros(k)
    for i in numba.prange(k):
        if end[i + 1] > end[i]:
            out[i] = _select_half(val, wgt, end[i], end[i + 1])
        elif has[i]:  # faces, none on the mask
            out[i] = np.inf
    return out


@numba.njit(cache=True, nogil=True)
def _select_half(val, wgt, lo, hi):
    """The smallest value v of val[lo:hi] whose values <= v hold at least half the weight
    of wgt[lo:hi] (values finite or +inf), in expected linear time with no sort: a
    histogram of the values over their range (n / 4 bins, at most 2048) finds the bin where the
    running weight reaches half, that bin's values move to the front of the slice, and
    the search goes on among them (the slices are reordered in place).  Long slices are
    first narrowed to the values around the weighted median of an even sample of them
    (one pass: a few per cent of the values stay, whatever their spread)."""
    need = 0.0
    for i in range(lo, hi):
        need += wgt[i]
    need *= 0.5  # the weight still to reach within val[lo:hi]
    while True:
        n = hi - lo
        if n > _SAMPLE_MIN:
            k, below = _narrow(val, wgt, lo, hi, need)
            if k > lo:  # the answer lies among the k - lo values moved to the front
                if val[lo] == val[k - 1] and _all_equal(val, lo, k):
                    return val[lo]
                need -= below
                if k < hi:
                    hi = k
                    continue
        if n <= 32:
            order = np.argsort(val[lo:hi], kind="mergesort") + lo
            run = 0.0
            for i in order:
                run += wgt[i]
                if run >= need:
                    return val[i]
            return val[order[-1]]
        vmin, vmax = np.inf, -np.inf
        for i in range(lo, hi):
            x = val[i]
            if x < np.inf:
                vmin = min(vmin, x)
                vmax = max(vmax, x)
        if not vmax > vmin:  # one finite value (and infinities), or none
            finite = 0.0
            for i in range(lo, hi):
                if val[i] < np.inf:
                    finite += wgt[i]
            return vmin if vmax == vmin and finite >= need else np.inf
        bins = min(n // 4, 2048)  # a histogram that stays in the cache
        scale = bins / (vmax - vmin)
        mass = np.zeros(bins + 1)  # the last bin: the infinities
        count = np.zeros(bins + 1, dtype=np.int64)
        for i in range(lo, hi):
            b = _bin(val[i], vmin, scale, bins)
            mass[b] += wgt[i]
            count[b] += 1
        run = 0.0
        c = 0
        for c in range(bins + 1):
            if count[c] and run + mass[c] >= need:
                break
            run += mass[c]
        if c == bins:
            return np.inf
        need -= run
        k = lo
        for i in range(lo, hi):
            if _bin(val[i], vmin, scale, bins) == c:
                val[i], val[k] = val[k], val[i]
                wgt[i], wgt[k] = wgt[k], wgt[i]
                k += 1
        hi = k


@numba.njit(cache=True, nogil=True)
def _all_equal(val, lo, hi):
    for i in range(lo + 1, hi):
        if val[i] != val[lo]:
            return False
    return True


#: slices longer than this are narrowed by a sample first; the sample's size
_SAMPLE_MIN, _SAMPLE = 8192, 1024


@numba.njit(cache=True, nogil=True)
def _narrow(val, wgt, lo, hi, need):
    """Move the values of val[lo:hi] in a window around the weighted median of an even
    sample of them to the front (carrying wgt), when the running weight reaches ``need``
    inside it: returns the window's end and the weight below it; (lo, 0) when the window
    misses (the slice is then only reordered)."""
    n = hi - lo
    step = n // _SAMPLE
    sv = np.empty(_SAMPLE)
    sw = np.empty(_SAMPLE)
    for j in range(_SAMPLE):
        sv[j], sw[j] = val[lo + j * step], wgt[lo + j * step]
    order = np.argsort(sv)
    total = sw.sum()
    if not total > 0:
        return lo, 0.0
    # the sample values where its running weight crosses half -/+ 3 / sqrt(sample)
    margin = 3.0 / np.sqrt(_SAMPLE)
    want = need / (total * n / _SAMPLE)  # the fraction of the slice's weight to reach, estimated
    a_at, b_at, run = -1, -1, 0.0
    for j in range(_SAMPLE):
        run += sw[order[j]]
        if a_at < 0 and run >= (want - margin) * total:
            a_at = j
        if run >= (want + margin) * total:
            b_at = j
            break
    if a_at < 0 or b_at < 0:
        return lo, 0.0
    wlo, whi = sv[order[a_at]], sv[order[b_at]]
    below = 0.0
    inside = 0.0
    k = lo
    for i in range(lo, hi):
        x = val[i]
        if x < wlo:
            below += wgt[i]
        elif x <= whi:
            inside += wgt[i]
            val[i], val[k] = val[k], x
            wgt[i], wgt[k] = wgt[k], wgt[i]
            k += 1
    if below < need <= below + inside:
        return k, below
    return lo, 0.0


@numba.njit(cache=True, nogil=True, inline="always")
def _bin(x, vmin, scale, bins):
    return min(int((x - vmin) * scale), bins - 1) if x < np.inf else bins


def weighted_median(values, weights, label, k: int, mask=None) -> np.ndarray:
    """(k,) weighted median of ``values`` (m,) per label 0..k-1 (0 for empty labels): the
    smallest of each label's values whose values at or below it hold at least half the
    label's weight (expected linear time: a selection per label, no sort).  ``mask``
    (m,) bool: only its faces count, as if the others had the value +inf and no weight
    (+inf for a label with faces but none on the mask)."""
    label = np.asarray(label, dtype=np.int64)
    if len(label) and (label.min() < 0 or label.max() >= k):
        raise ValueError(f"weighted_median: labels must lie in 0..{k - 1}")
    values = np.asarray(values, dtype=np.float64)
    mask = np.zeros(0, dtype=np.bool_) if mask is None else np.asarray(mask, dtype=np.bool_)
    if np.isnan(values[mask] if len(mask) else values).any():
        raise ValueError("weighted_median: values must not be NaN")
    return _weighted_median(values, np.asarray(weights, dtype=np.float64), label, int(k), mask)


def _mode_normals(label, n, normals, area):
    """(n, 3) a start for the mean shift near each region's largest mode of face normals:
    the mean normal of its faces in the direction cell (a grid of 0.4 on the unit
    normal's coordinates, about 23°) that holds most of its area."""
    cell = np.clip(np.rint(np.asarray(normals) * 2.5).astype(np.int64) + 3, 0, 6)
    key = np.asarray(label, np.int64) * 343 + cell[:, 0] * 49 + cell[:, 1] * 7 + cell[:, 2]
    keys, inverse = np.unique(key, return_inverse=True)
    region = keys // 343
    mass = np.bincount(inverse, weights=area, minlength=len(keys))
    order = np.lexsort((-mass, region))
    first = order[np.r_[True, region[order][1:] != region[order][:-1]]]  # each region's heaviest cell
    best = np.full(n, -1)
    best[region[first]] = first
    w = area * (inverse == best[label])
    s = area_normal_sums(label, n, w, normals)
    return s / np.maximum(np.linalg.norm(s, axis=1), 1e-300)[:, None]


@numba.njit(cache=True, nogil=True, parallel=True)
def _shifted_sums(label, n, weight, normals, est, cos_min):
    """(n, 3) sums of weight (m,) x normals (m, 3) per label (m,) over the faces whose
    normal's dot product with their label's ``est`` (n, 3) is at least ``cos_min``."""
    m = len(label)
    runs = run_count(m, n)
    part = np.zeros((runs, n, 3))
    for c in numba.prange(runs):
        lo, hi = run_range(c, runs, m)
        for f in range(lo, hi):
            lab = label[f]
            if normals[f, 0] * est[lab, 0] + normals[f, 1] * est[lab, 1] + normals[f, 2] * est[lab, 2] >= cos_min:
                w = weight[f]
                part[c, lab, 0] += w * normals[f, 0]
                part[c, lab, 1] += w * normals[f, 1]
                part[c, lab, 2] += w * normals[f, 2]
    return add_runs(part)


def area_normal_sums(label, n: int, area, normals) -> np.ndarray:
    """(n, 3) Σ area x normal over the faces of each label 0..n-1 (label (m,), area (m,),
    normals (m, 3)), in one pass."""
    return _shifted_sums(np.asarray(label, dtype=np.int64), int(n), np.asarray(area, dtype=np.float64),
                         np.ascontiguousarray(normals, dtype=np.float64), np.zeros((int(n), 3)), -np.inf)


def label_dot(x: np.ndarray, normal: np.ndarray, label: np.ndarray, offset: np.ndarray | None = None) -> np.ndarray:
    """(m,) x[i] · normal[label[i]] (minus ``offset[label[i]]`` when given), for x (m, 3),
    normal (r, 3) and label (m,): the distance of points to their region's plane.  The same
    floats as ``np.einsum("ij,ij->i", x, normal[label]) - offset[label]`` (x and z added
    first, then y: einsum's order), without the (m, 3) gather."""
    x = np.ascontiguousarray(x, dtype=np.float64)
    normal = np.ascontiguousarray(normal, dtype=np.float64)
    label = np.asarray(label, dtype=np.int64)
    if offset is None:
        return _label_dot(x, normal, label, np.zeros(0), False)
    return _label_dot(x, normal, label, np.ascontiguousarray(offset, dtype=np.float64), True)


@numba.njit(cache=True, nogil=True, parallel=True)
def _label_dot(x, normal, label, offset, subtract):
    out = np.empty(len(label))
    for i in numba.prange(len(label)):
        lab = label[i]
        d = (x[i, 0] * normal[lab, 0] + x[i, 2] * normal[lab, 2]) + x[i, 1] * normal[lab, 1]
        out[i] = d - offset[lab] if subtract else d
    return out


def robust_planes(label, n, face_moments: Moments, normals, centres, max_angle_deg: float, sigma: float | None = None,
                  iterations: int = 3, floor: float = 0.0, start: str = "mean"):
    """Plane models of regions that a minority of foreign faces does not tilt.

    label (m,) region per face 0..n-1; face_moments the faces' :class:`Moments`;
    normals (m, 3) face normals, oriented consistently within a region;
    centres (m, 3) face centroids.  The dominant normal of each region is found
    by mean shift on its face normals (kernels 30°, 20°, then
    ``max_angle_deg``); the plane is the least-squares fit of the faces whose
    normal agrees with it and lie within 3 noise levels of the plane (``iterations``
    times, starting from the dominant normal and the agreeing faces' area-weighted
    median offset along it).  The noise level is ``sigma`` (None: the
    median over the regions of the agreeing faces' median absolute deviation from
    that start, x 1.4826) combined with ``floor`` (exact meshes have none).
    ``start`` is where the mean shift starts: "mean", the region's mean normal, or
    "mode", the mean normal of its most populated direction cell (:func:`_mode_normals`:
    of a slope and a wall of about the same area in one region, the mean lies on
    neither, and the shift from it settles on the bent faces between them).

    Returns normal (n, 3), offset (n,), rms (n,) of the inliers, inlier (m,)
    bool, inlier_share (n,) (inlier area / region area) and the sigma used.
    """
    label = np.asarray(label, dtype=np.int64)
    area = np.asarray(face_moments.area, dtype=np.float64)
    normals = np.ascontiguousarray(normals, dtype=np.float64)

    def mean_normal(est, angle):
        # the area-weighted mean normal of the faces within ``angle`` of est (all: None)
        cos_min = -np.inf if angle is None else np.cos(np.radians(angle))
        s = _shifted_sums(label, n, area, normals, est, cos_min)
        return s / np.maximum(np.linalg.norm(s, axis=1), 1e-300)[:, None]

    if start not in ("mean", "mode"):
        raise ValueError(f"robust_planes: start must be 'mean' or 'mode', got {start!r}")
    est = mean_normal(np.zeros((n, 3)), None) if start == "mean" else _mode_normals(label, n, normals, area)
    for angle in (30.0, 20.0, max_angle_deg):
        new = mean_normal(est, angle)
        est = np.where((np.linalg.norm(new, axis=1) > 0.5)[:, None], new, est)
    cos_own = label_dot(normals, est, label)
    agree = cos_own >= np.cos(np.radians(max_angle_deg))

    packed = np.asarray(face_moments.packed(), dtype=np.float64)
    centres = np.ascontiguousarray(centres, dtype=np.float64)

    def fit(normal, offset):
        # the agreeing faces within the band of the plane alone (the others would add
        # zeros), found and summed in one pass
        sums, inlier = _band_sums(packed, label, n, centres, np.ascontiguousarray(normal, dtype=np.float64),
                                  np.ascontiguousarray(offset, dtype=np.float64), agree, band)
        mom = _packed_moments(sums, n)
        normal, mu, rms = plane_fit(mom.area, mom.first, mom.second)
        normal *= np.where(np.einsum("ij,ij->i", normal, est) < 0, -1.0, 1.0)[:, None]
        return normal, np.einsum("ij,ij->i", normal, mu), rms, mom.area, inlier

    total = np.maximum(np.bincount(label, weights=area, minlength=n), 1e-300)
    # start from the dominant normal and the area-weighted median offset of the agreeing
    # faces along it: of two parallel levels in one region (a step) the fit then settles
    # on the larger one (a least-squares start would tilt through both)
    normal = est
    along = label_dot(centres, normal, label)
    offset = weighted_median(along, area, label, n, mask=agree)
    rms, in_area = np.zeros(n), np.bincount(label, weights=area * agree, minlength=n)
    if sigma is None:
        dist = along - offset[label]
        measured = np.sqrt(weighted_median(dist**2, area, label, n, mask=agree))
        ok = (in_area >= 0.5 * total) & np.isfinite(measured)
        ok = ok if ok.any() else np.isfinite(measured)
        # median over the regions of their median absolute deviation -> standard deviation
        sigma = 1.4826 * float(np.median(measured[ok])) if ok.any() else 0.0
    band = 3.0 * np.hypot(sigma, floor)
    inlier = agree
    for _ in range(iterations):
        normal, offset, rms, in_area, inlier = fit(normal, offset)
    return normal, offset, rms, inlier, in_area / total, sigma
