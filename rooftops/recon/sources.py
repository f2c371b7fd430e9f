"""Source views of the dense stage: which views pair up with each reference
view (:func:`select_sources`), and the depths each view is expected to see
(:func:`depth_ranges`).

Pairs are scored on the points both views see (the sparse points; without
them a grid of pseudo points on the views' expected depths, from where the
optical axes converge, :func:`axis_points`): per point, a weight of the
triangulation angle (1 in ``TRIANGULATION_BAND_DEG``, Gaussian falloff
outside), summed, times the cosine between the optical axes, the resolution
ratio of the two views on the points, and a rectifiability factor (baselines
close to the reference optical axis cannot be rectified without stretching
the image).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rooftops.core.camera import project
from rooftops.recon.views import View, grid_points, optical_axis

#: triangulation angles (degrees) between the two optical centres seen from a scene
#: point that get the full weight; below and above, Gaussian falloffs of these widths
#: (steep below: a pair without baseline gives nothing)
TRIANGULATION_BAND_DEG = (5.0, 40.0)
TRIANGULATION_SIGMA_DEG = (1.5, 10.0)
#: pairs whose median triangulation angle on the expected scene is below this are not rectified
MIN_TRIANGULATION_DEG = 1.0
#: pairs whose optical axes differ by more than this never pair up
MAX_VIEW_ANGLE_DEG = 75.0
#: pairs whose baseline is within this angle of the reference optical axis are not
#: rectifiable (the epipole lies in or near the image); the factor rises linearly
#: from 0 there to 1 at RECTIFY_FULL_ANGLE_DEG
MIN_BASELINE_AXIS_ANGLE_DEG = 50.0
RECTIFY_FULL_ANGLE_DEG = 70.0
#: a pair needs at least this many shared points and this share of the reference's,
#: each counted with its triangulation-angle weight
MIN_SHARED_POINTS = 10
MIN_SHARED_FRACTION = 0.05
#: at most this many sparse points are used for the selection (an even subsample)
MAX_SELECTION_POINTS = 20000
#: pseudo points without a sparse model: a grid of this many x this many pixels per view
PSEUDO_GRID = 16

# --- depth ranges -----------------------------------------------------------------------

#: a view's expected depths: these percentiles of its visible sparse points ...
DEPTH_PERCENTILES = (1.0, 99.0)
#: ... widened by this share at both ends
DEPTH_MARGIN = 0.15
#: views seeing fewer sparse points than this use the fallback range
MIN_VIEW_POINTS = 20
#: views seeing too few points: their extreme (or median) depths divided / multiplied by this
FALLBACK_DEPTH_FACTOR = 1.5
#: pseudo points without a sparse model (:func:`axis_points`): optical axes at least
#: this angle apart that pass within this share of their length of each other
MIN_CONVERGENCE_ANGLE_DEG = 5.0
CONVERGENCE_TOLERANCE = 0.05
#: lengths below this count as zero (unit vectors, normalised image coordinates)
EPS = 1e-6


def axis_points(views: Sequence[View]) -> np.ndarray:
    """(k, 3) pseudo scene points without a sparse model: for every pair of views
    whose optical axes make at least MIN_CONVERGENCE_ANGLE_DEG, the midpoint of
    the closest approach of the two axis rays when it lies in front of both
    cameras, at least the baseline away from both, and the rays pass within
    CONVERGENCE_TOLERANCE x that distance of each other (the views look at the
    same place).  Empty when no axes
    converge (e.g. a nadir-only flight)."""
    centres = np.array([v.pose.centre for v in views])
    axes = np.array([optical_axis(v.pose) for v in views])
    i, j = np.triu_indices(len(views), 1)
    d1, d2 = axes[i], axes[j]
    w0 = centres[i] - centres[j]
    b = np.einsum("nk,nk->n", d1, d2)
    denom = 1.0 - b * b
    ok = denom >= np.sin(np.radians(MIN_CONVERGENCE_ANGLE_DEG)) ** 2
    safe = np.where(ok, denom, 1.0)
    d = np.einsum("nk,nk->n", d1, w0)
    e = np.einsum("nk,nk->n", d2, w0)
    s = (b * e - d) / safe
    t = (e - b * d) / safe
    p1 = centres[i] + s[:, None] * d1
    p2 = centres[j] + t[:, None] * d2
    gap = np.linalg.norm(p1 - p2, axis=1)
    base = np.linalg.norm(w0, axis=1)
    ok &= (base > 0) & (np.minimum(s, t) >= base) & (gap <= CONVERGENCE_TOLERANCE * np.minimum(s, t))
    return 0.5 * (p1[ok] + p2[ok])


def depth_ranges(views: Sequence[View], points3d: np.ndarray | None = None) -> np.ndarray:
    """(n, 2) expected (min, max) camera z per view.

    The points are points3d (m, 3) (the sparse model) or, without them,
    :func:`axis_points`.  A view seeing at least MIN_VIEW_POINTS of them gets
    their DEPTH_PERCENTILES widened by DEPTH_MARGIN; one seeing fewer (but
    some) their extreme depths, and one seeing none the median camera z of all
    the points in front of it, divided / multiplied by FALLBACK_DEPTH_FACTOR.
    Raises ValueError when there are no points at all or none lies in front of
    a view.
    """
    pts = axis_points(views) if points3d is None or not len(points3d) else np.asarray(points3d, float).reshape(-1, 3)
    if not len(pts):
        raise ValueError("no sparse points and the optical axes do not converge: dense stereo needs points3d")
    out = np.zeros((len(views), 2))
    for k, v in enumerate(views):
        z, _, inside = project(v.camera, v.pose, pts)
        if inside.sum() >= MIN_VIEW_POINTS:
            lo, hi = np.percentile(z[inside], DEPTH_PERCENTILES)
            out[k] = lo * (1.0 - DEPTH_MARGIN), hi * (1.0 + DEPTH_MARGIN)
        elif inside.any():
            out[k] = z[inside].min() / FALLBACK_DEPTH_FACTOR, z[inside].max() * FALLBACK_DEPTH_FACTOR
        elif (z > 0).any():
            med = float(np.median(z[z > 0]))
            out[k] = med / FALLBACK_DEPTH_FACTOR, med * FALLBACK_DEPTH_FACTOR
        else:
            raise ValueError(f"{v.name}: no scene point lies in front of the camera")
    return out



def _pseudo_points(views: Sequence[View], ranges: np.ndarray) -> np.ndarray:
    """(n * PSEUDO_GRID^2, 3) world points: per view a pixel grid at the geometric
    mean of its expected depth range."""
    return np.concatenate([grid_points(v, [np.sqrt(lo * hi)], PSEUDO_GRID) for v, (lo, hi) in zip(views, ranges)])


def _angle_weight(theta_deg: np.ndarray) -> np.ndarray:
    """Weight (same shape) of triangulation angles: 1 in the band, Gaussian outside."""
    lo, hi = TRIANGULATION_BAND_DEG
    below = np.clip(lo - theta_deg, 0.0, None) / TRIANGULATION_SIGMA_DEG[0]
    above = np.clip(theta_deg - hi, 0.0, None) / TRIANGULATION_SIGMA_DEG[1]
    return np.exp(-0.5 * (below + above) ** 2)


def pair_scores(views: Sequence[View], points3d: np.ndarray | None = None) -> np.ndarray:
    """(n, n) source score of view s (column) for reference view r (row); 0 = unusable.

    See the module docstring (step 2).  Without points3d, pseudo points on the
    views' fallback depth ranges stand in for the sparse model.
    """
    n = len(views)
    if points3d is not None and len(points3d):
        pts = np.asarray(points3d, float).reshape(-1, 3)
        if len(pts) > MAX_SELECTION_POINTS:
            pts = pts[np.linspace(0, len(pts) - 1, MAX_SELECTION_POINTS).round().astype(int)]
    else:
        pts = _pseudo_points(views, depth_ranges(views, None))
    centres = np.array([v.pose.centre for v in views])
    axes = np.array([optical_axis(v.pose) for v in views])
    focal = np.array([0.5 * (v.camera.fx + v.camera.fy) for v in views])
    visible = np.stack([project(v.camera, v.pose, pts)[2] for v in views])  # (n, m)
    scores = np.zeros((n, n))
    for r in range(n):
        seen = np.flatnonzero(visible[r])
        shared = visible[:, seen]  # (n, k)
        count = shared.sum(axis=1)
        cand = np.flatnonzero(count >= MIN_SHARED_POINTS)
        cand = cand[cand != r]
        if len(seen) == 0 or len(cand) == 0:
            continue
        p = pts[seen]  # (k, 3)
        shared, count = shared[cand], count[cand]  # (c, k), (c,)
        to_c = centres[cand, None, :] - p[None]  # (c, k, 3)
        dist = np.linalg.norm(to_c, axis=2)  # (c, k)
        unit = to_c / np.maximum(dist[..., None], EPS)
        own = centres[r] - p
        own_dist = np.linalg.norm(own, axis=1)  # (k,)
        own /= np.maximum(own_dist, EPS)[:, None]
        cos = np.clip(np.einsum("ckd,kd->ck", unit, own), -1.0, 1.0)
        weight = _angle_weight(np.degrees(np.arccos(cos)))
        gsd = dist / focal[cand, None]  # (c, k) metres per pixel
        own_gsd = (own_dist / focal[r])[None]
        ratio = np.minimum(gsd, own_gsd) / np.maximum(gsd, own_gsd)
        resolution = np.where(shared, ratio, 0.0).sum(axis=1) / count
        overlap = np.where(shared, weight, 0.0).sum(axis=1)
        view_cos = axes[cand] @ axes[r]
        view_factor = np.where(view_cos >= np.cos(np.radians(MAX_VIEW_ANGLE_DEG)), np.clip(view_cos, 0.0, 1.0), 0.0)
        base = centres[cand] - centres[r]
        blen = np.linalg.norm(base, axis=1)
        baxis = np.degrees(np.arccos(np.clip(np.abs(base @ axes[r]) / np.maximum(blen, EPS), 0.0, 1.0)))
        rect = np.clip((baxis - MIN_BASELINE_AXIS_ANGLE_DEG) / (RECTIFY_FULL_ANGLE_DEG - MIN_BASELINE_AXIS_ANGLE_DEG), 0.0, 1.0)
        # shared points, weighted by their triangulation angles
        enough = (overlap >= MIN_SHARED_POINTS) & (overlap >= MIN_SHARED_FRACTION * len(seen))
        scores[r, cand] = overlap * view_factor * resolution * rect * enough
    return scores


def select_sources(views: Sequence[View], points3d: np.ndarray | None, num_sources: int) -> dict[int, list[int]]:
    """Source view indices per reference view index, best first.

    views       : the views (:func:`load_views`)
    points3d    : (m, 3) sparse points (co-visibility by projection), or None
                  (pseudo points on the views' expected depths: frusta overlap)
    num_sources : at most this many sources per view (fewer where fewer score > 0)

    The score (:func:`pair_scores`) prefers triangulation angles in
    TRIANGULATION_BAND_DEG, similar viewing directions, similar resolution,
    rectifiable baselines and large overlap; ties go to the lower index.
    """
    scores = pair_scores(views, points3d)
    out = {}
    for r in range(len(views)):
        order = np.argsort(-scores[r], kind="stable")
        out[r] = [int(s) for s in order[:num_sources] if scores[r, s] > 0]
    return out

