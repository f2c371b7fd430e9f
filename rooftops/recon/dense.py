"""Stage 4 of ``rooftops reconstruct``: dense depth and normal maps on CPU.

The method, per reference view (every view is one in turn):

1. **Views** (:func:`load_views`): images undistorted to pinhole cameras with
   the same intrinsics (``cv2.initUndistortRectifyMap`` + ``cv2.remap``) and
   downscaled (``cv2.INTER_AREA``) so that the longest side is at most
   ``max_image_size``.
2. **Sources** (:func:`select_sources`): pairs scored on the points both
   views see (the sparse points; without them a grid of pseudo points on the
   views' expected depths, from where the optical axes converge,
   :func:`axis_points`): per point, a weight of the triangulation angle (1 in
   ``TRIANGULATION_BAND_DEG``, Gaussian falloff outside), summed, times the
   cosine between the optical axes, the resolution ratio of the two views on
   the points, and a rectifiability factor (baselines close to the reference
   optical axis cannot be rectified without stretching the image).
3. **Pair stereo** (:func:`rectify`, :func:`pair_depth`): both views are
   rectified to a common orientation whose x axis is the baseline from the
   reference to the source (so the reference is always the *left* camera,
   whatever the direction of the baseline: vertical and reversed baselines
   just rotate the rectified images) and whose optical axis is the reference
   axis made orthogonal to the baseline (the reference image is rotated as
   little as possible).  The rectified grid covers the reference image.  The
   expected scene (the sparse points the reference sees) gives, in rectified
   coordinates, an affine disparity ``d_p = a x + b y + c`` (a plane: the
   ground); the source rows are resampled by it (plane + parallax), so that
   ``cv2.StereoSGBM`` (``SGBM_3WAY``) only searches the residual parallax of
   what stands off that plane, ``[0, N)`` with N a multiple of 16 that covers
   the points' residuals.  When N would exceed ``num_disparities`` the pair's
   rectified resolution is lowered until it fits (pairs that would drop below
   ``MIN_RECT_SCALE`` are skipped).  Disparities become depths along the
   reference rays, resampled onto the reference pixel grid (bilinear, only
   where all four neighbours are valid).  Without sparse points, points
   triangulated from SIFT matches of the selected pairs stand in for them
   (:func:`triangulate_matches`).
4. **Fusion per view**: the median of the pair depths that produced a value.
5. **Geometric consistency**: a reference depth survives when, projected into
   at least ``min_consistent_views`` of the (unfiltered) depth maps of its
   sources and of the views it is a source of, it agrees within
   ``consistency`` relative depth.  The confidence is the share of those views
   that agree.
6. **Normals** (:func:`depth_normals`): cross product of central differences
   of the back-projected points, averaged over a small window, oriented
   towards the camera.

Where ``pycolmap.has_cuda`` and ``use_patch_match``, :func:`depth_maps` runs
COLMAP PatchMatch stereo (with geometric consistency) in a temporary workspace
instead and returns its geometric depth and normal maps behind the same API.

Conventions (see :mod:`rooftops.core.camera`): pixel (row i, column j) has
its centre at (j + 0.5, i + 0.5) in :class:`Camera` coordinates; OpenCV image
functions put it at (j, i), so their camera matrices have the principal point
shifted by half a pixel (:func:`_cv_matrix`).  ``x_cam = R x_world + t``, the
camera looks along +z.  Depth maps hold camera z, 0 = invalid.

Everything is deterministic (no random sampling; OpenCV's SGBM_3WAY splits the
rows into a fixed number of stripes whatever the thread count).
"""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # isort: skip

import json
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pycolmap

from rooftops.config import DenseConfig
from rooftops.core.camera import Camera, Pose

#: Camera coordinate of the centre of pixel 0 (OpenCV image functions put it at 0)
PIXEL_CENTRE = 0.5

# --- source selection -------------------------------------------------------------------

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

# --- rectification and SGBM -------------------------------------------------------------

#: the rectified reference grid has at most this times the reference image's area
MAX_RECT_AREA_FACTOR = 2.5
#: pairs whose rectified resolution would fall below this share of the reference's are skipped
MIN_RECT_SCALE = 0.5
#: reference rays must make at most this angle (degrees) with the rectified optical axis
MAX_RECT_RAY_ANGLE_DEG = 80.0
#: disparity search: these percentiles of the reference's points' disparities ...
DISPARITY_PERCENTILES = (0.5, 99.5)
#: ... widened by this share of the range plus this many pixels at both ends
DISPARITY_MARGIN = 0.1
DISPARITY_MARGIN_PX = 4.0
#: OpenCV's SGBM needs numDisparities to be a multiple of this
DISPARITY_MULTIPLE = 16
#: SGBM disparities are fixed point with this many steps per pixel
SGBM_SCALE = 16.0
#: SGBM smoothness penalties P1, P2 = factor x block_size^2 (grey images; OpenCV advises
#: 8 and 32: a smaller P1 lets slanted roofs through on the synthetic sets)
SGBM_P1_FACTOR = 4
SGBM_P2_FACTOR = 32
SGBM_UNIQUENESS = 10
SGBM_DISP12_MAX_DIFF = 1
SGBM_PREFILTER_CAP = 63
SGBM_SPECKLE_WINDOW = 100
SGBM_SPECKLE_RANGE = 2
SGBM_MODE = cv2.STEREO_SGBM_MODE_SGBM_3WAY
#: the prewarp plane's disparity slope along the rows is dropped beyond this (|a| of
#: :class:`Rectification`), so source rows are squeezed or stretched by at most this share
MAX_WARP_SLOPE = 0.5
#: bilinear resampling onto the reference grid needs this much weight on valid neighbours
MIN_VALID_WEIGHT = 0.999

# --- normals ----------------------------------------------------------------------------

#: central differences over +-NORMAL_STEP pixels
NORMAL_STEP = 1
#: neighbours whose depth differs from the centre by more than this share (per step) break the normal
NORMAL_MAX_JUMP = 0.02
#: unit normals are averaged over a NORMAL_WINDOW x NORMAL_WINDOW window
NORMAL_WINDOW = 9
#: averaged normals shorter than this are undefined
NORMAL_EPS = 1e-6

# --- PatchMatch (CUDA) ------------------------------------------------------------------

#: COLMAP workspace file names
PATCH_MATCH_CONFIG = "patch-match.cfg"
COLMAP_DEPTH_SUFFIX = ".geometric.bin"
#: a COLMAP dense array starts with "width&height&channels&"
COLMAP_HEADER_FIELDS = 3
#: output file names of :func:`write_depth_maps`
INDEX_NAME = "depth_maps.json"
INDEX_FORMAT = "rooftops.depth_maps"
INDEX_VERSION = 1


@dataclass
class View:
    """One undistorted, downscaled image.

    name   : image name (relative path in the image folder)
    camera : pinhole :class:`Camera` of ``image`` (after undistortion and scaling)
    pose   : world-to-camera :class:`Pose`
    image  : (h, w, 3) uint8 RGB
    mask   : (h, w) bool, pixels with image content (False where undistortion
             pulled from outside the original image); None = all valid
    """

    name: str
    camera: Camera
    pose: Pose
    image: np.ndarray
    mask: np.ndarray | None = None


@dataclass
class DepthMap:
    """Dense result of one view.

    depth      : (h, w) float32 camera z (m), 0 = invalid
    normal     : (h, w, 3) float32 camera-frame unit normals towards the camera, 0 = invalid
    confidence : (h, w) float32 in [0, 1], the share of the checked views that agree
                 (:func:`check_views`), 0 = invalid
    """

    name: str
    depth: np.ndarray
    normal: np.ndarray
    confidence: np.ndarray


# --- views ------------------------------------------------------------------------------


def _cv_matrix(camera: Camera) -> np.ndarray:
    """(3, 3) OpenCV camera matrix (pixel centres at integer coordinates)."""
    return np.array([[camera.fx, 0.0, camera.cx - PIXEL_CENTRE], [0.0, camera.fy, camera.cy - PIXEL_CENTRE], [0.0, 0.0, 1.0]])


def load_views(cameras: dict[int, Camera], images: Sequence, image_dir, max_image_size: int) -> list[View]:
    """Read, undistort and downscale the posed images.

    cameras        : {camera_id: Camera} (PINHOLE or OPENCV)
    images         : [(image_id, camera_id, name, Pose)] (as ``read_model`` gives)
    image_dir      : folder the names are relative to
    max_image_size : longest side (px) of the returned images (never upscaled)

    Returns one :class:`View` per image, in order.  The undistorted camera keeps
    the focal lengths and principal point; downscaling by (sx, sy) = (w'/w, h'/h)
    scales them (pixel-corner origin, so ``cx' = cx * sx``).
    """
    image_dir = Path(image_dir)
    maps: dict[int, tuple] = {}
    views = []
    for _, camera_id, name, pose in images:
        cam = cameras[camera_id]
        path = image_dir / name
        bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
        if bgr is None:
            raise FileNotFoundError(f"{path}: cannot be read as an image")
        if bgr.shape[:2] != (cam.height, cam.width):
            raise ValueError(f"{path}: image is {bgr.shape[1]}x{bgr.shape[0]}, camera {camera_id} is {cam.width}x{cam.height}")
        rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        mask = None
        if cam.model != "PINHOLE":
            if camera_id not in maps:
                K = _cv_matrix(cam)
                dist = np.array([cam.k1, cam.k2, cam.p1, cam.p2])
                mx, my = cv2.initUndistortRectifyMap(K, dist, None, K, (cam.width, cam.height), cv2.CV_32FC1)
                inside = (mx >= 0) & (mx <= cam.width - 1) & (my >= 0) & (my <= cam.height - 1)
                maps[camera_id] = (mx, my, inside)
            mx, my, inside = maps[camera_id]
            rgb = cv2.remap(rgb, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
            mask = inside
        scale = min(1.0, float(max_image_size) / max(cam.width, cam.height))
        w, h = cam.width, cam.height
        if scale < 1.0:
            w, h = max(1, round(cam.width * scale)), max(1, round(cam.height * scale))
            rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
            if mask is not None:
                mask = cv2.resize(mask.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
        sx, sy = w / cam.width, h / cam.height
        pinhole = Camera(w, h, cam.fx * sx, cam.fy * sy, cam.cx * sx, cam.cy * sy, sensor_width_mm=cam.sensor_width_mm)
        views.append(View(str(name), pinhole, Pose(np.asarray(pose.R, float), np.asarray(pose.t, float)), rgb, mask))
    return views


# --- geometry helpers -------------------------------------------------------------------


def _axis(pose: Pose) -> np.ndarray:
    """(3,) world direction of the optical axis."""
    return np.asarray(pose.R, float)[2]


def _transform(R: np.ndarray, t: np.ndarray | None, x: np.ndarray, y: np.ndarray, z: np.ndarray) -> list[np.ndarray]:
    """R @ (x, y, z) + t for coordinate arrays of any (same) shape, component by
    component (much faster than a BLAS matmul of a tall (n, 3) array here)."""
    out = []
    for row in range(3):
        v = R[row, 0] * x + R[row, 1] * y + R[row, 2] * z
        out.append(v + t[row] if t is not None else v)
    return out


def _project(view: View, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Camera z (n,), pixel coordinates (n, 2) and in-image flags (n,) of world points (n, 3)."""
    x, y, z = _transform(view.pose.R, view.pose.t, points[:, 0], points[:, 1], points[:, 2])
    safe = np.where(z > 0, z, 1.0)
    c = view.camera
    uv = np.stack([c.fx * x / safe + c.cx, c.fy * y / safe + c.cy], axis=1)
    inside = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < c.width) & (uv[:, 1] >= 0) & (uv[:, 1] < c.height)
    return z, uv, inside


def _to_world(view: View, cam: np.ndarray) -> np.ndarray:
    """(n, 3) world points of camera-frame points (n, 3) of a view."""
    R, t = view.pose.R, view.pose.t
    return np.stack(_transform(R.T, None, cam[:, 0] - t[0], cam[:, 1] - t[1], cam[:, 2] - t[2]), axis=1)


def _rays(camera: Camera) -> np.ndarray:
    """(h, w, 3) float64 camera-frame rays (x, y, 1) through the pixel centres."""
    j = (np.arange(camera.width) + PIXEL_CENTRE - camera.cx) / camera.fx
    i = (np.arange(camera.height) + PIXEL_CENTRE - camera.cy) / camera.fy
    rays = np.ones((camera.height, camera.width, 3))
    rays[..., 0] = j[None, :]
    rays[..., 1] = i[:, None]
    return rays


def axis_points(views: Sequence[View]) -> np.ndarray:
    """(k, 3) pseudo scene points without a sparse model: for every pair of views
    whose optical axes make at least MIN_CONVERGENCE_ANGLE_DEG, the midpoint of
    the closest approach of the two axis rays when it lies in front of both
    cameras, at least the baseline away from both, and the rays pass within
    CONVERGENCE_TOLERANCE x that distance of each other (the views look at the
    same place).  Empty when no axes
    converge (e.g. a nadir-only flight)."""
    centres = np.array([v.pose.centre for v in views])
    axes = np.array([_axis(v.pose) for v in views])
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
        z, _, inside = _project(v, pts)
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
    out = []
    for v, (lo, hi) in zip(views, ranges):
        c = v.camera
        j, i = np.meshgrid((np.arange(PSEUDO_GRID) + PIXEL_CENTRE) / PSEUDO_GRID * c.width,
                           (np.arange(PSEUDO_GRID) + PIXEL_CENTRE) / PSEUDO_GRID * c.height)
        rays = np.stack([(j.ravel() - c.cx) / c.fx, (i.ravel() - c.cy) / c.fy, np.ones(j.size)], axis=1)
        cam = rays * np.sqrt(lo * hi)
        out.append(_to_world(v, cam))
    return np.concatenate(out)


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
    F = np.linalg.inv(_cv_matrix(b.camera)).T @ _skew(t) @ R @ np.linalg.inv(_cv_matrix(a.camera))
    lines = np.c_[pa[ia], np.ones(len(ia))] @ F.T  # (k, 3) epipolar lines in b
    epi = np.abs((lines * np.c_[pb[ib], np.ones(len(ib))]).sum(1)) / np.maximum(np.linalg.norm(lines[:, :2], axis=1), NORMAL_EPS)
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
            kps, desc = sift.detectAndCompute(_gray(views[k].image), mask)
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
        Pa = _cv_matrix(va.camera) @ np.c_[va.pose.R, va.pose.t]
        Pb = _cv_matrix(vb.camera) @ np.c_[vb.pose.R, vb.pose.t]
        X = cv2.triangulatePoints(Pa, Pb, pa[ia].T, pb[ib].T)
        w = X[3]
        ok = np.abs(w) > NORMAL_EPS
        X = (X[:3] / np.where(ok, w, 1.0)).T
        keep = ok.copy()
        for v, uv in ((va, pa[ia]), (vb, pb[ib])):
            z, proj, _ = _project(v, X)
            err = np.linalg.norm(proj - PIXEL_CENTRE - uv, axis=1)  # keypoints: OpenCV pixel coordinates
            keep &= (z > 0) & (err <= MATCH_MAX_REPROJECTION_PX)
        ra = va.pose.centre - X
        rb = vb.pose.centre - X
        la, lb = np.linalg.norm(ra, axis=1), np.linalg.norm(rb, axis=1)
        cosang = np.einsum("nk,nk->n", ra, rb) / np.maximum(la * lb, NORMAL_EPS)
        # (degenerate solutions at a camera centre have zero length and fail too)
        keep &= (la > NORMAL_EPS) & (lb > NORMAL_EPS) & (cosang <= np.cos(np.radians(MATCH_MIN_ANGLE_DEG)))
        keep &= cosang >= np.cos(np.radians(MATCH_MAX_ANGLE_DEG))
        out.append(X[keep])
    return np.concatenate(out) if out else np.empty((0, 3))


# --- source selection -------------------------------------------------------------------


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
    axes = np.array([_axis(v.pose) for v in views])
    focal = np.array([0.5 * (v.camera.fx + v.camera.fy) for v in views])
    visible = np.stack([_project(v, pts)[2] for v in views])  # (n, m)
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
        unit = to_c / np.maximum(dist[..., None], NORMAL_EPS)
        own = centres[r] - p
        own_dist = np.linalg.norm(own, axis=1)  # (k,)
        own /= np.maximum(own_dist, NORMAL_EPS)[:, None]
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
        baxis = np.degrees(np.arccos(np.clip(np.abs(base @ axes[r]) / np.maximum(blen, NORMAL_EPS), 0.0, 1.0)))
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


# --- pair stereo ------------------------------------------------------------------------


@dataclass
class Rectification:
    """A rectified pair: the reference is the left camera, the source the right.

    Both rectified cameras have the orientation ``rotation`` (world to
    rectified, x along the baseline from the reference to the source), the
    focal length ``focal`` and the principal point (cx, cy) (OpenCV pixel
    coordinates), so that a point at depth Z has the true disparity
    ``x_ref - x_src = focal * baseline / Z``.  The source image is resampled
    along its rows by the affine disparity ``plane`` = (a, b, c) of the
    expected scene (``d_p(x, y) = a x + b y + c``): its column x' shows the
    source column ``x' - d_p(x', y)``.  An SGBM disparity d' at reference
    pixel (x, y) is then the true disparity ``d' (1 - a) + d_p(x, y)``.

    size            : (width, height) of both rectified images
    num_disparities : SGBM search range [0, num_disparities)
    """

    rotation: np.ndarray
    focal: float
    cx: float
    cy: float
    size: tuple[int, int]
    baseline: float
    plane: tuple[float, float, float]
    num_disparities: int

    def true_disparity(self, sgbm: np.ndarray) -> np.ndarray:
        """(H, W) true disparities (px) of SGBM disparities (H, W) on the rectified grid."""
        a, b, c = self.plane
        width, height = self.size
        return sgbm * (1.0 - a) + a * np.arange(width)[None, :] + b * np.arange(height)[:, None] + c


def _affine_disparity(u: np.ndarray, v: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(3,) least-squares (a, b, c) of d ~ a u + b v + c over points (k,); a is
    dropped (0) when |a| > MAX_WARP_SLOPE, so that rows are never squeezed much."""
    A = np.stack([u, v, np.ones_like(u)], axis=1)
    coef = np.linalg.lstsq(A, d, rcond=None)[0]
    if abs(coef[0]) > MAX_WARP_SLOPE:
        coef = np.r_[0.0, np.linalg.lstsq(A[:, 1:], d, rcond=None)[0]]
    return coef


def rectify(ref: View, src: View, ref_points: np.ndarray, num_disparities: int) -> Rectification | None:
    """Rectification of a pair, or None when it cannot be rectified well.

    ref_points : (k, 3) world points the reference sees (the expected scene):
                 their disparities set the prewarp plane and the search range
    num_disparities : largest SGBM range (px); wider residual ranges lower the
                 rectified resolution until they fit

    None when the baseline is within MIN_BASELINE_AXIS_ANGLE_DEG of the
    reference axis, too short (median triangulation angle below
    MIN_TRIANGULATION_DEG), a reference corner ray is more than MAX_RECT_RAY_ANGLE_DEG
    off the rectified axis, or the resolution would drop below MIN_RECT_SCALE.
    """
    c_ref, c_src = ref.pose.centre, src.pose.centre
    base = c_src - c_ref
    baseline = float(np.linalg.norm(base))
    if baseline <= 0 or len(ref_points) == 0:
        return None
    e1 = base / baseline
    a = _axis(ref.pose)
    z = a - (a @ e1) * e1
    if np.linalg.norm(z) < np.sin(np.radians(MIN_BASELINE_AXIS_ANGLE_DEG)):
        return None
    z /= np.linalg.norm(z)
    W = np.stack([e1, np.cross(z, e1), z])
    Rr = W @ ref.pose.R.T  # reference camera -> rectified
    c = ref.camera
    corners = np.array([[0, 0], [c.width, 0], [c.width, c.height], [0, c.height]], float)
    rays = np.c_[(corners[:, 0] - c.cx) / c.fx, (corners[:, 1] - c.cy) / c.fy, np.ones(4)]
    q = rays @ Rr.T
    if (q[:, 2] / np.linalg.norm(q, axis=1) < np.cos(np.radians(MAX_RECT_RAY_ANGLE_DEG))).any():
        return None
    u, v = q[:, 0] / q[:, 2], q[:, 1] / q[:, 2]  # corners per unit focal length
    pr = np.stack(_transform(W, None, *(ref_points - c_ref).T), axis=1)
    pr = pr[pr[:, 2] > 0]
    if len(pr) < MIN_SHARED_POINTS:
        return None
    # expected scene per unit focal length: position and true disparity
    pu, pv, pd = pr[:, 0] / pr[:, 2], pr[:, 1] / pr[:, 2], baseline / pr[:, 2]
    if np.degrees(np.arctan(np.median(pd))) < MIN_TRIANGULATION_DEG:
        return None
    plane = _affine_disparity(pu, pv, pd)  # d/f = a (u) + b (v) + c/f, scale-free in u, v
    slope = plane[0]
    resid = (pd - (plane[0] * pu + plane[1] * pv + plane[2])) / (1.0 - slope)
    r_lo, r_hi = np.percentile(resid, DISPARITY_PERCENTILES)
    pad = DISPARITY_MARGIN * (r_hi - r_lo)
    r_lo, r_hi = r_lo - pad, r_hi + pad
    f_ref = 0.5 * (c.fx + c.fy)
    area = (u.max() - u.min()) * (v.max() - v.min())
    f = min(f_ref, np.sqrt(MAX_RECT_AREA_FACTOR * c.width * c.height / area))
    usable = num_disparities - 2.0 * DISPARITY_MARGIN_PX
    if f * (r_hi - r_lo) > usable:
        f = usable / (r_hi - r_lo)
    if f < MIN_RECT_SCALE * f_ref:
        return None
    n_disp = int(np.ceil((f * (r_hi - r_lo) + 2.0 * DISPARITY_MARGIN_PX) / DISPARITY_MULTIPLE)) * DISPARITY_MULTIPLE
    n_disp = min(max(n_disp, DISPARITY_MULTIPLE), int(num_disparities))
    width = int(np.ceil(f * (u.max() - u.min()))) + n_disp
    height = int(np.ceil(f * (v.max() - v.min())))
    cx = -f * u.min() + n_disp - PIXEL_CENTRE
    cy = -f * v.min() - PIXEL_CENTRE
    # in pixels: u_px = f u + cx, so d_p(x, y) = a x + b y + c with
    ap, bp = slope, plane[1]
    cp = f * plane[2] - ap * cx - bp * cy
    # shift so that the SGBM disparity of the residual r_lo is DISPARITY_MARGIN_PX
    cp += (f * r_lo - DISPARITY_MARGIN_PX) * (1.0 - ap)
    return Rectification(W, float(f), float(cx), float(cy), (width, height), baseline,
                         (float(ap), float(bp), float(cp)), n_disp)


def _rect_maps(view: View, rect: Rectification, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """cv2.remap maps (H, W) float32 into the view from the rectified grid whose
    pixels sit at rectified columns xs (H, W) (rows: the grid rows), and (H, W)
    bool where they land inside the view's content."""
    height = rect.size[1]
    uu = ((xs - rect.cx) / rect.focal).astype(np.float32)
    vv = np.broadcast_to(((np.arange(height, dtype=np.float32) - rect.cy) / rect.focal)[:, None], xs.shape)
    Rc = (view.pose.R @ rect.rotation.T).astype(np.float32)  # rectified -> camera
    x, y, zc = _transform(Rc, None, uu, vv, np.float32(1.0))
    ok = zc > 0
    c = view.camera
    inv = np.float32(1.0) / np.where(ok, zc, np.float32(1.0))
    mx = c.fx * x * inv + np.float32(c.cx - PIXEL_CENTRE)
    my = c.fy * y * inv + np.float32(c.cy - PIXEL_CENTRE)
    inside = ok & (mx >= 0) & (mx <= c.width - 1) & (my >= 0) & (my <= c.height - 1)
    if view.mask is not None:
        hit = cv2.remap(view.mask.astype(np.uint8), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        inside &= hit > 0
    mx[~inside] = -1.0
    my[~inside] = -1.0
    return mx, my, inside


def _gray(image: np.ndarray) -> np.ndarray:
    """(h, w) uint8 grey of an (h, w, 3) uint8 RGB image."""
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def _sgbm(num_disparities: int, block_size: int) -> cv2.StereoSGBM:
    """The SGBM matcher (search [0, num_disparities), block_size x block_size blocks)."""
    return cv2.StereoSGBM_create(
        minDisparity=0,
        numDisparities=int(num_disparities),
        blockSize=int(block_size),
        P1=SGBM_P1_FACTOR * block_size * block_size,
        P2=SGBM_P2_FACTOR * block_size * block_size,
        disp12MaxDiff=SGBM_DISP12_MAX_DIFF,
        preFilterCap=SGBM_PREFILTER_CAP,
        uniquenessRatio=SGBM_UNIQUENESS,
        speckleWindowSize=SGBM_SPECKLE_WINDOW,
        speckleRange=SGBM_SPECKLE_RANGE,
        mode=SGBM_MODE,
    )


def pair_depth(ref: View, src: View, ref_points: np.ndarray, config: DenseConfig,
               ref_rays: np.ndarray | None = None) -> np.ndarray | None:
    """(h, w) float32 depth (camera z) of the reference view from one source, 0 = none;
    None when the pair cannot be rectified (:func:`rectify`).

    ref_points : (k, 3) world points the reference is expected to see
    ref_rays   : (h, w, 3) rays of the reference camera (:func:`_rays`), to reuse
    """
    rect = rectify(ref, src, ref_points, config.num_disparities)
    if rect is None:
        return None
    width, height = rect.size
    grid = np.broadcast_to(np.arange(width, dtype=np.float64)[None, :], (height, width))
    a, b, c = rect.plane
    warped = grid - (a * grid + b * np.arange(height)[:, None] + c)
    mx_r, my_r, in_r = _rect_maps(ref, rect, grid)
    mx_s, my_s, in_s = _rect_maps(src, rect, warped)
    left = cv2.remap(_gray(ref.image), mx_r, my_r, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    right = cv2.remap(_gray(src.image), mx_s, my_s, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    raw = _sgbm(rect.num_disparities, config.block_size).compute(left, right)
    disp = raw.astype(np.float64) / SGBM_SCALE
    valid = (raw >= 0) & in_r
    # the matched source pixel must lie in the source's content
    cols = grid - np.where(valid, disp, 0.0)
    ci = np.clip(np.round(cols).astype(np.int64), 0, width - 1)
    rows = np.broadcast_to(np.arange(height)[:, None], ci.shape)
    valid &= in_s[rows, ci] & (cols >= 0)
    true = rect.true_disparity(disp)
    valid &= true > 0
    # resample onto the reference grid
    rays = _rays(ref.camera) if ref_rays is None else ref_rays
    # reference rays (z = 1) in the rectified frame
    qx, qy, qz = _transform(rect.rotation @ ref.pose.R.T, None, rays[..., 0], rays[..., 1], rays[..., 2])
    good = qz > 0
    safe = np.where(good, qz, 1.0)
    mu = (rect.focal * qx / safe + rect.cx).astype(np.float32)
    mv = (rect.focal * qy / safe + rect.cy).astype(np.float32)
    vals = np.where(valid, true, 0.0).astype(np.float32)
    weight = cv2.remap(valid.astype(np.float32), mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    summed = cv2.remap(vals, mu, mv, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    ok = good & (weight >= MIN_VALID_WEIGHT)
    d = np.where(ok, summed / np.maximum(weight, MIN_VALID_WEIGHT), 0.0)
    ok &= d > 0
    depth = np.zeros(d.shape, np.float32)
    depth[ok] = (rect.focal * rect.baseline / d[ok] / qz[ok]).astype(np.float32)
    return depth


def _median(stack: np.ndarray) -> np.ndarray:
    """(h, w) median over axis 0 of the positive entries of stack (p, h, w); 0 where none."""
    vals = np.where(stack > 0, stack, np.inf)
    vals.sort(axis=0)
    count = (stack > 0).sum(axis=0)
    lo = np.clip((count - 1) // 2, 0, None)
    hi = np.clip(count // 2, 0, None)
    a = np.take_along_axis(vals, lo[None], axis=0)[0]
    b = np.take_along_axis(vals, hi[None], axis=0)[0]
    return np.where(count > 0, 0.5 * (a + b), 0.0).astype(np.float32)


# --- consistency and normals ------------------------------------------------------------


def consistency_counts(k: int, depths: Sequence[np.ndarray], views: Sequence[View], others: Sequence[int],
                       consistency: float) -> np.ndarray:
    """(h, w) int32: for each valid pixel of view k (depth map depths[k]), how many
    of the views ``others`` agree: the pixel's point projects into their image with
    camera z within ``consistency`` (relative) of their depth map (depths[o], its
    nearest pixel) there."""
    depth = np.asarray(depths[k], np.float32)
    view = views[k]
    count = np.zeros(depth.shape, np.int32)
    valid = depth > 0
    if not valid.any():
        return count
    rays = _rays(view.camera).astype(np.float32)
    px, py, pz = rays[..., 0] * depth, rays[..., 1] * depth, depth
    for o in others:
        other = views[o]
        R = other.pose.R @ view.pose.R.T
        t = other.pose.t - R @ view.pose.t
        x, y, z = _transform(R.astype(np.float32), t.astype(np.float32), px, py, pz)
        front = z > 0
        safe = np.where(front, z, np.float32(1.0))
        c = other.camera
        # OpenCV nearest-pixel lookup: pixel index = round(u - PIXEL_CENTRE) = floor(u)
        mu = (c.fx * x / safe + (c.cx - PIXEL_CENTRE)).astype(np.float32)
        mv = (c.fy * y / safe + (c.cy - PIXEL_CENTRE)).astype(np.float32)
        measured = cv2.remap(np.asarray(depths[o], np.float32), mu, mv, cv2.INTER_NEAREST,
                             borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        count += valid & front & (measured > 0) & (np.abs(measured - z) <= consistency * z)
    return count


def depth_normals(depth: np.ndarray, camera: Camera) -> np.ndarray:
    """(h, w, 3) float32 camera-frame unit normals of a depth map (h, w), 0 = invalid.

    The cross product of the central differences (+-NORMAL_STEP px) of the
    back-projected points, where the four neighbours are valid and within
    NORMAL_MAX_JUMP (per step) relative depth of the centre; the unit normals
    are summed over a NORMAL_WINDOW box, renormalised and oriented towards the
    camera.
    """
    h, w = depth.shape
    out = np.zeros((h, w, 3), np.float32)
    k = NORMAL_STEP
    if h <= 2 * k or w <= 2 * k:
        return out
    d = np.asarray(depth, np.float32)
    rays = _rays(camera).astype(np.float32)
    pts = rays * d[..., None]
    c = d[k:-k, k:-k]
    ok = c > 0
    for nb in (d[k:-k, :-2 * k], d[k:-k, 2 * k:], d[:-2 * k, k:-k], d[2 * k:, k:-k]):
        ok &= (nb > 0) & (np.abs(nb - c) <= NORMAL_MAX_JUMP * k * c)
    dx = pts[k:-k, 2 * k:] - pts[k:-k, :-2 * k]
    dy = pts[2 * k:, k:-k] - pts[:-2 * k, k:-k]
    n = np.empty_like(dx)
    n[..., 0] = dx[..., 1] * dy[..., 2] - dx[..., 2] * dy[..., 1]
    n[..., 1] = dx[..., 2] * dy[..., 0] - dx[..., 0] * dy[..., 2]
    n[..., 2] = dx[..., 0] * dy[..., 1] - dx[..., 1] * dy[..., 0]
    length = np.sqrt((n * n).sum(axis=2))
    ok &= length > 0
    # towards the camera: n . p < 0
    sign = np.where((n * pts[k:-k, k:-k]).sum(axis=2) > 0, -1.0, 1.0).astype(np.float32)
    n *= (np.where(ok, sign / np.maximum(length, NORMAL_EPS), 0.0))[..., None]
    full = np.zeros((h, w, 3), np.float32)
    full[k:-k, k:-k] = n
    summed = cv2.boxFilter(full, -1, (NORMAL_WINDOW, NORMAL_WINDOW), normalize=False, borderType=cv2.BORDER_CONSTANT)
    length = np.sqrt((summed * summed).sum(axis=2))
    keep = np.zeros((h, w), bool)
    keep[k:-k, k:-k] = ok
    keep &= length > NORMAL_EPS
    out[keep] = summed[keep] / length[keep, None]
    return out


# --- driver -----------------------------------------------------------------------------


def _visible_points(view: View, points: np.ndarray, depth_range: np.ndarray) -> np.ndarray:
    """(k, 3) points inside the view and its expected depth range."""
    z, _, inside = _project(view, points)
    return points[inside & (z >= depth_range[0]) & (z <= depth_range[1])]


def _range_points(view: View, depth_range: np.ndarray) -> np.ndarray:
    """(2 * PSEUDO_GRID^2, 3) world points: a pixel grid at both ends of the depth range."""
    c = view.camera
    j, i = np.meshgrid((np.arange(PSEUDO_GRID) + PIXEL_CENTRE) / PSEUDO_GRID * c.width,
                       (np.arange(PSEUDO_GRID) + PIXEL_CENTRE) / PSEUDO_GRID * c.height)
    rays = np.stack([(j.ravel() - c.cx) / c.fx, (i.ravel() - c.cy) / c.fy, np.ones(j.size)], axis=1)
    cam = np.concatenate([rays * depth_range[0], rays * depth_range[1]])
    return _to_world(view, cam)


def raw_depth_maps(views: Sequence[View], sources: dict[int, list[int]], config: DenseConfig = DenseConfig(),
                   progress: Callable[[str], None] | None = None, points3d: np.ndarray | None = None) -> list[np.ndarray]:
    """Per view (h, w) float32 depth before the consistency filter: the median of
    its pair depths (:func:`pair_depth`) with its sources, 0 = none.  Arguments
    as :func:`depth_maps`."""
    say = progress or (lambda msg: None)
    n = len(views)
    if points3d is None or not len(points3d):
        points3d = triangulate_matches(views, sources)
        say(f"dense: no sparse points given, {len(points3d)} triangulated from SIFT matches of the pairs")
    ranges = depth_ranges(views, points3d)
    pts = None if not len(points3d) else np.asarray(points3d, float).reshape(-1, 3)
    raw = []
    for k, view in enumerate(views):
        expected = _visible_points(view, pts, ranges[k]) if pts is not None else np.empty((0, 3))
        if len(expected) < MIN_VIEW_POINTS:
            expected = _range_points(view, ranges[k])
        rays = _rays(view.camera) if sources.get(k) else None
        pairs = []
        for s in sources.get(k, []):
            d = pair_depth(view, views[s], expected, config, rays)
            if d is not None:
                pairs.append(d)
        h, w = view.image.shape[:2]
        raw.append(_median(np.stack(pairs)) if pairs else np.zeros((h, w), np.float32))
        say(f"dense: view {k + 1}/{n} {view.name}: {len(pairs)} pairs, {float((raw[-1] > 0).mean()):.0%} valid")
    return raw


def check_views(k: int, sources: dict[int, list[int]]) -> list[int]:
    """The views whose depth maps confirm view k's: its sources, then the views
    that have k as a source (sorted, without duplicates or k)."""
    own = [s for s in sources.get(k, []) if s != k]
    back = sorted(r for r, ss in sources.items() if k in ss and r != k and r not in own)
    return own + back


def filter_depth_maps(raw: Sequence[np.ndarray], views: Sequence[View], sources: dict[int, list[int]],
                      config: DenseConfig = DenseConfig()) -> list[DepthMap]:
    """The geometric consistency filter, confidences and normals of raw depth maps
    (per view (h, w) float32, :func:`raw_depth_maps`): a depth survives when at
    least ``min_consistent_views`` of the views of :func:`check_views` (its
    sources and the views it is a source of) agree within ``consistency``
    (:func:`consistency_counts`; 0 keeps every depth).  The confidence is the
    share of those views that agree."""
    out = []
    for k, view in enumerate(views):
        others = check_views(k, sources)
        depth = np.array(raw[k], np.float32, copy=True)
        if others:
            count = consistency_counts(k, raw, views, others, config.consistency)
            conf = np.where(depth > 0, count / len(others), 0.0).astype(np.float32)
            if config.min_consistent_views > 0:
                depth[count < config.min_consistent_views] = 0.0
        else:
            if config.min_consistent_views > 0:
                depth[:] = 0.0
            conf = (depth > 0).astype(np.float32)
        conf[depth <= 0] = 0.0
        normal = depth_normals(depth, view.camera) if depth.any() else np.zeros(depth.shape + (3,), np.float32)
        out.append(DepthMap(view.name, depth, normal, conf))
    return out


def depth_maps(views: Sequence[View], sources: dict[int, list[int]], config: DenseConfig = DenseConfig(),
               progress: Callable[[str], None] | None = None, points3d: np.ndarray | None = None) -> list[DepthMap]:
    """Depth, normal and confidence maps of every view (same order as ``views``).

    views    : :func:`load_views`
    sources  : {reference index: [source indices]} (:func:`select_sources`)
    config   : ``block_size``, ``num_disparities`` (largest SGBM range per pair),
               ``min_consistent_views``, ``consistency``, ``use_patch_match``
    progress : called with a message after each view
    points3d : (m, 3) sparse points: they set the disparity ranges (without
               them, points triangulated from SIFT matches of the pairs,
               :func:`triangulate_matches`)

    :func:`raw_depth_maps` then :func:`filter_depth_maps`; with CUDA in pycolmap
    and ``use_patch_match``, COLMAP PatchMatch (:func:`patch_match_depth_maps`).
    """
    if config.use_patch_match and getattr(pycolmap, "has_cuda", False):
        return patch_match_depth_maps(views, sources, config, progress, points3d)
    raw = raw_depth_maps(views, sources, config, progress, points3d)
    out = filter_depth_maps(raw, views, sources, config)
    if progress is not None and out:
        progress(f"dense: {len(out)} views, {np.mean([float((m.depth > 0).mean()) for m in out]):.0%} valid after the consistency filter")
    return out


# --- PatchMatch (COLMAP, CUDA) ----------------------------------------------------------


def write_patch_match_workspace(folder, views: Sequence[View], sources: dict[int, list[int]]) -> Path:
    """A COLMAP dense workspace for ``patch_match_stereo``: images/ (the views,
    already undistorted), sparse/ (pinhole cameras, poses), stereo/ with
    patch-match.cfg (each image and its sources) and the output folders."""
    from rooftops.core.colmap_model import write_model

    folder = Path(folder)
    for sub in ("images", "sparse", "stereo/depth_maps", "stereo/normal_maps", "stereo/consistency_graphs"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    cameras, images = {}, []
    for k, v in enumerate(views):
        path = folder / "images" / v.name
        path.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(path), cv2.cvtColor(v.image, cv2.COLOR_RGB2BGR)):
            raise OSError(f"{path}: cannot be written")
        cameras[k + 1] = v.camera
        images.append((k + 1, k + 1, v.name, v.pose))
    write_model(folder / "sparse", cameras, images)
    lines = []
    for k, v in enumerate(views):
        src = [views[s].name for s in sources.get(k, []) if s != k]
        if src:
            lines += [v.name, ", ".join(src)]
    (folder / "stereo" / PATCH_MATCH_CONFIG).write_text("\n".join(lines) + "\n")
    return folder


def read_colmap_array(path) -> np.ndarray:
    """A COLMAP dense array file (``w&h&c&`` then float32, channel-major):
    (h, w) for one channel, else (h, w, c)."""
    data = Path(path).read_bytes()
    pos = 0
    dims = []
    for _ in range(COLMAP_HEADER_FIELDS):
        end = data.index(b"&", pos)
        dims.append(int(data[pos:end]))
        pos = end + 1
    w, h, c = dims
    arr = np.frombuffer(data, dtype="<f4", count=w * h * c, offset=pos).reshape(c, h, w)
    return arr[0].copy() if c == 1 else np.ascontiguousarray(arr.transpose(1, 2, 0))


def patch_match_depth_maps(views: Sequence[View], sources: dict[int, list[int]], config: DenseConfig,
                           progress: Callable[[str], None] | None = None,
                           points3d: np.ndarray | None = None) -> list[DepthMap]:
    """:func:`depth_maps` by COLMAP PatchMatch stereo (needs pycolmap with CUDA).

    Depth limits come from :func:`depth_ranges` (all views together); COLMAP's
    defaults otherwise, with geometric consistency on and ``min_consistent_views``
    as its filter_min_num_consistent.  The confidence is 1 where a depth survives.
    Untested here (the CPU wheel of pycolmap has no CUDA; pycolmap-cuda12 has).
    """
    if not getattr(pycolmap, "has_cuda", False):
        raise RuntimeError("COLMAP PatchMatch needs pycolmap built with CUDA")
    say = progress or (lambda msg: None)
    ranges = depth_ranges(views, points3d)
    with tempfile.TemporaryDirectory(prefix="rooftops-pm-") as tmp:
        ws = write_patch_match_workspace(tmp, views, sources)
        options = pycolmap.PatchMatchOptions()
        options.max_image_size = -1
        options.depth_min = float(ranges[:, 0].min())
        options.depth_max = float(ranges[:, 1].max())
        options.geom_consistency = True
        options.allow_missing_files = True  # views without sources have no maps
        options.filter_min_num_consistent = int(config.min_consistent_views)
        say(f"dense: COLMAP PatchMatch on {len(views)} views (CUDA)")
        pycolmap.patch_match_stereo(ws, workspace_format="COLMAP", options=options)
        out = []
        for v in views:
            h, w = v.image.shape[:2]
            dpath = ws / "stereo" / "depth_maps" / f"{v.name}{COLMAP_DEPTH_SUFFIX}"
            npath = ws / "stereo" / "normal_maps" / f"{v.name}{COLMAP_DEPTH_SUFFIX}"
            depth = read_colmap_array(dpath).astype(np.float32) if dpath.exists() else np.zeros((h, w), np.float32)
            normal = read_colmap_array(npath).astype(np.float32) if npath.exists() else np.zeros((h, w, 3), np.float32)
            depth[~np.isfinite(depth) | (depth < 0)] = 0.0
            normal[depth <= 0] = 0.0
            out.append(DepthMap(v.name, depth, normal, (depth > 0).astype(np.float32)))
    return out


# --- files ------------------------------------------------------------------------------


def _stem(name: str) -> str:
    """File stem of an image name: "/" -> "__" (as the pipeline reads them)."""
    return name.replace("/", "__")


def write_depth_maps(maps: Sequence[DepthMap], folder, views: Sequence[View] | None = None) -> Path:
    """Write ``<stem>.depth.npy`` (h, w) float32, ``<stem>.normal.npy`` (h, w, 3)
    float32 and ``<stem>.confidence.npy`` (h, w) float32 per map (stem = the
    image name with "/" -> "__") and the index ``depth_maps.json`` (names, files,
    sizes, valid shares; with ``views`` also each pinhole camera and pose)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for k, m in enumerate(maps):
        stem = _stem(m.name)
        files = {"depth": f"{stem}.depth.npy", "normal": f"{stem}.normal.npy", "confidence": f"{stem}.confidence.npy"}
        np.save(folder / files["depth"], np.asarray(m.depth, np.float32))
        np.save(folder / files["normal"], np.asarray(m.normal, np.float32))
        np.save(folder / files["confidence"], np.asarray(m.confidence, np.float32))
        entry = {"name": m.name, **files, "width": int(m.depth.shape[1]), "height": int(m.depth.shape[0]),
                 "valid_fraction": round(float((m.depth > 0).mean()), 6)}
        if views is not None:
            v = views[k]
            c = v.camera
            entry["camera"] = {"model": "PINHOLE", "width": c.width, "height": c.height, "params": [c.fx, c.fy, c.cx, c.cy]}
            entry["pose"] = {"R": np.asarray(v.pose.R).tolist(), "t": np.asarray(v.pose.t).tolist()}
        entries.append(entry)
    index = {"format": INDEX_FORMAT, "format_version": INDEX_VERSION, "maps": entries}
    (folder / INDEX_NAME).write_text(json.dumps(index, indent=1))
    return folder


def read_depth_maps(folder) -> list[DepthMap]:
    """The maps written by :func:`write_depth_maps`, in index order."""
    folder = Path(folder)
    index = json.loads((folder / INDEX_NAME).read_text())
    return [DepthMap(e["name"], np.load(folder / e["depth"]), np.load(folder / e["normal"]), np.load(folder / e["confidence"]))
            for e in index["maps"]]
