"""Area-weighted plane fits from accumulated moments."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Moments:
    """Area moments per region, enough for an exact area-weighted plane fit.

    area (r,), first (r, 3) = ∫x dA, second (r, 3, 3) = ∫x xᵀ dA
    """

    area: np.ndarray
    first: np.ndarray
    second: np.ndarray

    @staticmethod
    def of_faces(triangles: np.ndarray, areas: np.ndarray) -> "Moments":
        """Exact moments of triangles (m, 3, 3)."""
        centre = triangles.mean(axis=1)
        second = (areas / 12.0)[:, None, None] * (
            9.0 * np.einsum("mi,mj->mij", centre, centre) + np.einsum("mki,mkj->mij", triangles, triangles)
        )
        return Moments(areas.copy(), areas[:, None] * centre, second)

    def reduce(self, label: np.ndarray, n: int) -> "Moments":
        """Sum face moments per label (0..n-1)."""
        area = np.bincount(label, weights=self.area, minlength=n)
        first = np.stack([np.bincount(label, weights=self.first[:, d], minlength=n) for d in range(3)], axis=1)
        upper = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2)]
        six = np.stack([np.bincount(label, weights=self.second[:, i, j], minlength=n) for i, j in upper], axis=1)
        second = six[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(n, 3, 3)
        return Moments(area, first, second)


def plane_fit(area, first, second):
    """Area-weighted least-squares planes from moments (broadcasts over leading axes).

    Returns unit normal (..., 3), centroid (..., 3) and RMS distance (...).
    """
    area = np.maximum(np.asarray(area, float), 1e-300)
    mu = first / area[..., None]
    cov = second / area[..., None, None] - mu[..., :, None] * mu[..., None, :]
    w, v = np.linalg.eigh(cov)
    return v[..., :, 0], mu, np.sqrt(np.maximum(w[..., 0], 0.0))


def weighted_median(values, weights, label, k: int) -> np.ndarray:
    """(k,) weighted median of ``values`` (m,) per label 0..k-1 (0 for empty labels)."""
    order = np.lexsort((values, label))
    lab, w = label[order], weights[order]
    cum = np.cumsum(w)
    start = np.searchsorted(lab, np.arange(k))
    end = np.searchsorted(lab, np.arange(k), side="right")
    base = np.where(start > 0, cum[np.maximum(start - 1, 0)], 0.0)
    half = base + 0.5 * np.where(end > start, cum[np.maximum(end - 1, 0)] - base, 0.0)
    pos = np.minimum(np.searchsorted(cum, half), np.maximum(end - 1, 0))
    return np.where(end > start, values[order][np.minimum(pos, len(order) - 1)], 0.0)


def robust_planes(label, n, face_moments: Moments, normals, centres, max_angle_deg: float, sigma: float | None = None,
                  iterations: int = 3, floor: float = 0.0):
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

    Returns normal (n, 3), offset (n,), rms (n,) of the inliers, inlier (m,)
    bool, inlier_share (n,) (inlier area / region area) and the sigma used.
    """
    label = np.asarray(label)
    area = face_moments.area

    def mean_normal(w):
        s = np.stack([np.bincount(label, weights=w * normals[:, d], minlength=n) for d in range(3)], axis=1)
        return s / np.maximum(np.linalg.norm(s, axis=1), 1e-300)[:, None]

    est = mean_normal(area)
    cos_own = np.einsum("ij,ij->i", normals, est[label])
    for angle in (30.0, 20.0, max_angle_deg):
        inlier = cos_own >= np.cos(np.radians(angle))
        new = mean_normal(area * inlier)
        est = np.where((np.linalg.norm(new, axis=1) > 0.5)[:, None], new, est)
        cos_own = np.einsum("ij,ij->i", normals, est[label])
    agree = cos_own >= np.cos(np.radians(max_angle_deg))

    def fit(mask):
        w = mask.astype(float)
        mom = Moments(area * w, face_moments.first * w[:, None], face_moments.second * w[:, None, None]).reduce(label, n)
        normal, mu, rms = plane_fit(mom.area, mom.first, mom.second)
        normal *= np.where(np.einsum("ij,ij->i", normal, est) < 0, -1.0, 1.0)[:, None]
        return normal, np.einsum("ij,ij->i", normal, mu), rms, mom.area

    total = np.maximum(np.bincount(label, weights=area, minlength=n), 1e-300)
    # start from the dominant normal and the area-weighted median offset of the agreeing
    # faces along it: of two parallel levels in one region (a step) the fit then settles
    # on the larger one (a least-squares start would tilt through both)
    normal = est
    along = np.einsum("ij,ij->i", centres, normal[label])
    offset = weighted_median(np.where(agree, along, np.inf), area * agree, label, n)
    rms, in_area = np.zeros(n), np.bincount(label, weights=area * agree, minlength=n)
    if sigma is None:
        dist = along - offset[label]
        measured = np.sqrt(weighted_median(np.where(agree, dist**2, np.inf), area * agree, label, n))
        ok = (in_area >= 0.5 * total) & np.isfinite(measured)
        ok = ok if ok.any() else np.isfinite(measured)
        # median over the regions of their median absolute deviation -> standard deviation
        sigma = 1.4826 * float(np.median(measured[ok])) if ok.any() else 0.0
    band = 3.0 * np.hypot(sigma, floor)
    inlier = agree
    for _ in range(iterations):
        dist = np.einsum("ij,ij->i", centres, normal[label]) - offset[label]
        inlier = agree & (np.abs(dist) <= band)
        normal, offset, rms, in_area = fit(inlier)
    return normal, offset, rms, inlier, in_area / total, sigma
