"""Stage 4 of ``rooftops reconstruct``: dense depth and normal maps on CPU.

The method, per reference view (every view is one in turn):

1. **Views** (:func:`~rooftops.recon.views.load_views`): images undistorted
   to pinhole cameras and downscaled.
2. **Sources** (:func:`~rooftops.recon.sources.select_sources`): the pairs
   that score best on the points both views see.
3. **Pair stereo** (:func:`~rooftops.recon.rectify.rectify`,
   :func:`pair_depth`): the pair rectified with the reference on the left
   and the source rows prewarped by the expected scene's plane;
   ``cv2.StereoSGBM`` (``SGBM_3WAY``) searches the residual parallax.
   Disparities become depths along the reference rays, resampled onto the
   reference pixel grid (bilinear, only where all four neighbours are
   valid).  Without sparse points, points triangulated from SIFT matches of
   the selected pairs stand in for them
   (:func:`~rooftops.recon.triangulate.triangulate_matches`).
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
COLMAP PatchMatch stereo (:mod:`rooftops.recon.patchmatch`) instead and
returns its geometric depth and normal maps behind the same API.

Conventions: see :mod:`rooftops.recon.views`.  Depth maps hold camera z,
0 = invalid.

Everything is deterministic (no random sampling; OpenCV's SGBM_3WAY splits the
rows into a fixed number of stripes whatever the thread count).
"""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # isort: skip

import time
from collections.abc import Callable, Sequence

import numpy as np
import pycolmap

from rooftops.config import DenseConfig
from rooftops.core.camera import Camera, affine, camera_rays, project
from rooftops.core.progress import eta_line
from rooftops.recon.depthio import DepthMap
from rooftops.recon.patchmatch import patch_match_depth_maps
from rooftops.recon.rectify import rect_maps, rectify
from rooftops.recon.sources import MIN_VIEW_POINTS, PSEUDO_GRID, depth_ranges
from rooftops.recon.triangulate import triangulate_matches
from rooftops.recon.views import PIXEL_CENTRE, View, gray, grid_points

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


def pair_depth(ref: View, src: View, ref_points: np.ndarray, config: DenseConfig) -> np.ndarray | None:
    """(h, w) float32 depth (camera z) of the reference view from one source, 0 = none;
    None when the pair cannot be rectified (:func:`rectify`).

    ref_points : (k, 3) world points the reference is expected to see
    """
    rect = rectify(ref, src, ref_points, config.num_disparities, config.max_disparity_share)
    if rect is None:
        return None
    width, height = rect.size
    grid = np.broadcast_to(np.arange(width, dtype=np.float64)[None, :], (height, width))
    a, b, c = rect.plane
    warped = grid - (a * grid + b * np.arange(height)[:, None] + c)
    mx_r, my_r, in_r = rect_maps(ref, rect, grid)
    mx_s, my_s, in_s = rect_maps(src, rect, warped)
    left = cv2.remap(gray(ref.image), mx_r, my_r, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    right = cv2.remap(gray(src.image), mx_s, my_s, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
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
    h, w = ref.camera.height, ref.camera.width
    rays = camera_rays(ref.camera, np.float64).reshape(3, h, w)
    # reference rays (z = 1) in the rectified frame
    qx, qy, qz = affine(rect.rotation @ ref.pose.R.T, None, *rays)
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
    rays = camera_rays(view.camera).reshape((3,) + depth.shape)
    px, py, pz = rays[0] * depth, rays[1] * depth, depth
    for o in others:
        other = views[o]
        R = other.pose.R @ view.pose.R.T
        t = other.pose.t - R @ view.pose.t
        x, y, z = affine(R.astype(np.float32), t.astype(np.float32), px, py, pz)
        front = z > 0
        safe = np.where(front, z, np.float32(1.0))
        c = other.camera
        # OpenCV nearest-pixel lookup: pixel index = round(u - PIXEL_CENTRE) = floor(u)
        # (float32 OpenCV coordinates: Camera.pixel_coordinates in the rounding order of the filter)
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
    rays = camera_rays(camera).reshape(3, h, w).transpose(1, 2, 0)  # (h, w, 3) float32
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
    z, _, inside = project(view.camera, view.pose, points)
    return points[inside & (z >= depth_range[0]) & (z <= depth_range[1])]


def _range_points(view: View, depth_range: np.ndarray) -> np.ndarray:
    """(2 * PSEUDO_GRID^2, 3) world points: a pixel grid at both ends of the depth range."""
    return grid_points(view, depth_range, PSEUDO_GRID)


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
    started = time.perf_counter()
    for k, view in enumerate(views):
        expected = _visible_points(view, pts, ranges[k]) if pts is not None else np.empty((0, 3))
        if len(expected) < MIN_VIEW_POINTS:
            expected = _range_points(view, ranges[k])
        pairs = []
        for s in sources.get(k, []):
            d = pair_depth(view, views[s], expected, config)
            if d is not None:
                pairs.append(d)
        h, w = view.image.shape[:2]
        raw.append(_median(np.stack(pairs)) if pairs else np.zeros((h, w), np.float32))
        say(f"dense: view {eta_line(k + 1, n, started)}: {view.name}, {len(pairs)} pairs, "
            f"{float((raw[-1] > 0).mean()):.0%} valid")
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
    config   : ``block_size``, ``num_disparities`` and ``max_disparity_share`` (largest SGBM range per pair),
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
