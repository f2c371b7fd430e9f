"""Pair rectification of the dense stage (:func:`rectify`).

Both views are rectified to a common orientation whose x axis is the baseline
from the reference to the source (so the reference is always the *left*
camera, whatever the direction of the baseline: vertical and reversed
baselines just rotate the rectified images) and whose optical axis is the
reference axis made orthogonal to the baseline (the reference image is rotated
as little as possible).  The rectified grid covers the reference image.  The
expected scene (the sparse points the reference sees) gives, in rectified
coordinates, an affine disparity ``d_p = a x + b y + c`` (a plane: the
ground); the source rows are resampled by it (plane + parallax), so that the
matcher only searches the residual parallax of what stands off that plane,
``[0, N)`` with N a multiple of 16 that covers the points' residuals.  N
follows the pair's geometry (baseline, depths, the height of what stands on
the ground): it is capped at ``max_disparity_share`` of the reference image's
width (a share, so the same flight at another image size behaves the same)
and at ``num_disparities`` (a ceiling on time and memory).  When N would
exceed the cap the pair's rectified resolution is lowered until it fits
(pairs that would drop below ``MIN_RECT_SCALE`` are skipped).
"""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # isort: skip

from dataclasses import dataclass

import numpy as np

from rooftops.core.camera import affine, pixel_rays
from rooftops.recon.sources import (
    MIN_BASELINE_AXIS_ANGLE_DEG,
    MIN_SHARED_POINTS,
    MIN_TRIANGULATION_DEG,
)
from rooftops.recon.views import PIXEL_CENTRE, View, optical_axis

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
#: the prewarp plane's disparity slope along the rows is dropped beyond this (|a| of
#: :class:`Rectification`), so source rows are squeezed or stretched by at most this share
MAX_WARP_SLOPE = 0.5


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


def disparity_cap(width: int, num_disparities: int, max_disparity_share: float | None) -> int:
    """Largest SGBM range (px, a multiple of DISPARITY_MULTIPLE) of a pair whose
    reference is ``width`` px wide: ``max_disparity_share`` of the width (None:
    no share limit), at most ``num_disparities``, at least DISPARITY_MULTIPLE."""
    cap = float(num_disparities)
    if max_disparity_share is not None:
        cap = min(cap, max_disparity_share * width)
    return max(DISPARITY_MULTIPLE, int(cap // DISPARITY_MULTIPLE) * DISPARITY_MULTIPLE)


def rectify(ref: View, src: View, ref_points: np.ndarray, num_disparities: int,
            max_disparity_share: float | None = None) -> Rectification | None:
    """Rectification of a pair, or None when it cannot be rectified well.

    ref_points : (k, 3) world points the reference sees (the expected scene):
                 their disparities set the prewarp plane and the search range
    num_disparities, max_disparity_share : the SGBM range is at most
                 :func:`disparity_cap` of them; wider residual ranges lower the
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
    a = optical_axis(ref.pose)
    z = a - (a @ e1) * e1
    if np.linalg.norm(z) < np.sin(np.radians(MIN_BASELINE_AXIS_ANGLE_DEG)):
        return None
    z /= np.linalg.norm(z)
    W = np.stack([e1, np.cross(z, e1), z])
    Rr = W @ ref.pose.R.T  # reference camera -> rectified
    c = ref.camera
    corners = np.array([[0, 0], [c.width, 0], [c.width, c.height], [0, c.height]], float)
    q = pixel_rays(c, corners, np.float64).T @ Rr.T  # corner rays (4, 3) in the rectified frame
    if (q[:, 2] / np.linalg.norm(q, axis=1) < np.cos(np.radians(MAX_RECT_RAY_ANGLE_DEG))).any():
        return None
    u, v = q[:, 0] / q[:, 2], q[:, 1] / q[:, 2]  # corners per unit focal length
    pr = np.stack(affine(W, None, *(ref_points - c_ref).T), axis=1)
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
    cap = disparity_cap(c.width, num_disparities, max_disparity_share)
    usable = cap - 2.0 * DISPARITY_MARGIN_PX
    if f * (r_hi - r_lo) > usable:
        f = usable / (r_hi - r_lo)
    if f < MIN_RECT_SCALE * f_ref:
        return None
    n_disp = int(np.ceil((f * (r_hi - r_lo) + 2.0 * DISPARITY_MARGIN_PX) / DISPARITY_MULTIPLE)) * DISPARITY_MULTIPLE
    n_disp = min(max(n_disp, DISPARITY_MULTIPLE), cap)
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


def rect_maps(view: View, rect: Rectification, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """cv2.remap maps (H, W) float32 into the view from the rectified grid whose
    pixels sit at rectified columns xs (H, W) (rows: the grid rows), and (H, W)
    bool where they land inside the view's content."""
    height = rect.size[1]
    uu = ((xs - rect.cx) / rect.focal).astype(np.float32)
    vv = np.broadcast_to(((np.arange(height, dtype=np.float32) - rect.cy) / rect.focal)[:, None], xs.shape)
    Rc = (view.pose.R @ rect.rotation.T).astype(np.float32)  # rectified -> camera
    x, y, zc = affine(Rc, None, uu, vv, np.float32(1.0))
    ok = zc > 0
    c = view.camera
    inv = np.float32(1.0) / np.where(ok, zc, np.float32(1.0))
    # float32 OpenCV remap coordinates (Camera.pixel_coordinates in this rounding order:
    # its order changes about 0.1 % of the SGBM depths)
    mx = c.fx * x * inv + np.float32(c.cx - PIXEL_CENTRE)
    my = c.fy * y * inv + np.float32(c.cy - PIXEL_CENTRE)
    inside = ok & (mx >= 0) & (mx <= c.width - 1) & (my >= 0) & (my <= c.height - 1)
    if view.mask is not None:
        hit = cv2.remap(view.mask.astype(np.uint8), mx, my, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        inside &= hit > 0
    mx[~inside] = -1.0
    my[~inside] = -1.0
    return mx, my, inside

