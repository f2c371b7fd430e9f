"""Scene points for the dense stage without a sparse model: SIFT matches of
the source pairs on their epipolar lines (the poses are known), triangulated
(:func:`triangulate_matches`).  They set the disparity ranges like sparse points."""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # isort: skip

from collections.abc import Sequence

import numpy as np

from rooftops.core.camera import project
from rooftops.recon.sources import EPS
from rooftops.recon.views import PIXEL_CENTRE, View, cv_matrix, gray

#: without a sparse model, points are triangulated from SIFT matches of the pairs
#: (:func:`triangulate_matches`): features per view, Lowe ratio, largest distance (px)
#: of a match from its epipolar line, reprojection error (px) and triangulation
#: angles (degrees)
MATCH_FEATURES = 1500
MATCH_RATIO = 0.75
MATCH_EPIPOLAR_PX = 2.0
MATCH_MAX_REPROJECTION_PX = 1.5
MATCH_MIN_ANGLE_DEG = 2.0
MATCH_MAX_ANGLE_DEG = 75.0


def _skew(v: np.ndarray) -> np.ndarray:
    """(3, 3) cross-product matrix of a (3,) vector."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _epipolar_matches(a: View, b: View, pa: np.ndarray, da: np.ndarray, pb: np.ndarray, db: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Indices (k,), (k,) of SIFT matches between views a and b (keypoints pa (n, 2),
    pb (m, 2) in OpenCV pixels; descriptors da (n, 128), db (m, 128)): nearest
    descriptors passing Lowe's ratio test (MATCH_RATIO, against all of b: it
    rejects repetitive texture) that lie within MATCH_EPIPOLAR_PX of their
    epipolar line (known poses)."""
    if len(pb) < 2:
        return np.empty(0, int), np.empty(0, int)
    da32, db32 = da.astype(np.float32), db.astype(np.float32)
    d2 = (da32 * da32).sum(1)[:, None] + (db32 * db32).sum(1)[None, :] - 2.0 * (da32 @ db32.T)
    d2 = np.maximum(d2, 0.0)
    two = np.partition(d2, 1, axis=1)[:, :2]
    ia = np.flatnonzero(np.sqrt(two[:, 0]) < MATCH_RATIO * np.sqrt(two[:, 1]))
    ib = np.argmin(d2[ia], axis=1)
    R = b.pose.R @ a.pose.R.T
    t = b.pose.t - R @ a.pose.t
    F = np.linalg.inv(cv_matrix(b.camera)).T @ _skew(t) @ R @ np.linalg.inv(cv_matrix(a.camera))
    lines = np.c_[pa[ia], np.ones(len(ia))] @ F.T  # (k, 3) epipolar lines in b
    epi = np.abs((lines * np.c_[pb[ib], np.ones(len(ib))]).sum(1)) / np.maximum(np.linalg.norm(lines[:, :2], axis=1), EPS)
    ok = epi <= MATCH_EPIPOLAR_PX
    return ia[ok], ib[ok]


def triangulate_matches(views: Sequence[View], sources: dict[int, list[int]]) -> np.ndarray:
    """(m, 3) world points from SIFT matches of the source pairs, for when no
    sparse model is given (they set the disparity ranges like sparse points).

    Per view at most MATCH_FEATURES SIFT features; per pair (each unordered pair
    once) ratio-test matches on their epipolar lines (:func:`_epipolar_matches`),
    linear triangulation, kept when in front of both cameras with reprojection
    errors of at most MATCH_MAX_REPROJECTION_PX and a triangulation angle of at
    least MATCH_MIN_ANGLE_DEG and at most MATCH_MAX_ANGLE_DEG.
    """
    sift = cv2.SIFT_create(nfeatures=MATCH_FEATURES)
    feats: dict[int, tuple[np.ndarray, np.ndarray | None]] = {}

    def features(k: int):
        if k not in feats:
            mask = None if views[k].mask is None else views[k].mask.astype(np.uint8)
            kps, desc = sift.detectAndCompute(gray(views[k].image), mask)
            feats[k] = (np.array([kp.pt for kp in kps], np.float64).reshape(-1, 2), desc)
        return feats[k]

    pairs = sorted({(min(r, s), max(r, s)) for r, ss in sources.items() for s in ss if s != r})
    out = []
    for a, b in pairs:
        (pa, da), (pb, db) = features(a), features(b)
        if da is None or db is None or len(da) == 0 or len(db) == 0:
            continue
        va, vb = views[a], views[b]
        ia, ib = _epipolar_matches(va, vb, pa, da, pb, db)
        if not len(ia):
            continue
        Pa = cv_matrix(va.camera) @ np.c_[va.pose.R, va.pose.t]
        Pb = cv_matrix(vb.camera) @ np.c_[vb.pose.R, vb.pose.t]
        X = cv2.triangulatePoints(Pa, Pb, pa[ia].T, pb[ib].T)
        w = X[3]
        ok = np.abs(w) > EPS
        X = (X[:3] / np.where(ok, w, 1.0)).T
        keep = ok.copy()
        for v, uv in ((va, pa[ia]), (vb, pb[ib])):
            z, proj, _ = project(v.camera, v.pose, X)
            err = np.linalg.norm(proj - PIXEL_CENTRE - uv, axis=1)  # keypoints: OpenCV pixel coordinates
            keep &= (z > 0) & (err <= MATCH_MAX_REPROJECTION_PX)
        ra = va.pose.centre - X
        rb = vb.pose.centre - X
        la, lb = np.linalg.norm(ra, axis=1), np.linalg.norm(rb, axis=1)
        cosang = np.einsum("nk,nk->n", ra, rb) / np.maximum(la * lb, EPS)
        # (degenerate solutions at a camera centre have zero length and fail too)
        keep &= (la > EPS) & (lb > EPS) & (cosang <= np.cos(np.radians(MATCH_MIN_ANGLE_DEG)))
        keep &= cosang >= np.cos(np.radians(MATCH_MAX_ANGLE_DEG))
        out.append(X[keep])
    return np.concatenate(out) if out else np.empty((0, 3))

