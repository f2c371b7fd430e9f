"""Stage 3 of ``rooftops reconstruct``, last step: the sparse model
georeferenced (:func:`align_reconstruction`) into a model frame of a real CRS
(:class:`rooftops.core.georef.Georeference`: CRS coordinates minus an offset).

- **GCPs** (a ``gcp_list.txt``, :mod:`rooftops.recon.gcp`): each GCP is
  triangulated from its observations, and the robust similarity from the
  model to the GCP CRS places the model (``method = "gcp"``).  GCPs override
  GPS; with both, the GPS positions are compared with the cameras after the
  GCP fit (``gps_after_gcp``).
- **GPS** only: the similarity from the registered camera centres to their GPS
  positions in the site's UTM zone (or the configured CRS)
  (:func:`robust_similarity`: COLMAP's LO-RANSAC over similarity fits,
  ``pycolmap.estimate_sim3d_robust``, with the inlier threshold in metres, then
  least squares on the inliers, ``pycolmap.estimate_sim3d``); ``method = "gps"``.
- **Neither**: :func:`level_transform` turns the mean viewing direction of the
  most nadir-looking images down (z up); with ``georeference.scale`` the model
  is scaled to metres (``"scale"``), else its scale is unknown (``"none"``).

A model that disagrees with its GPS (registered cameras further than
``georeference.gps_accuracy_m`` from their GPS positions after the fit: a block
of images glued in the wrong place, as repeated texture does) is recorded in
``disagreeing`` (:func:`gps_disagreement`); the pipeline refuses it.

pycolmap 4.2: ``Reconstruction.transform(Sim3d(scale, Rotation3d(R), t))``
maps every pose and point by x -> scale R x + t; ``Image.projection_center()``
and ``Image.viewing_direction()`` are world-frame (3,) vectors.
"""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # noqa: F401  # isort: skip
import numpy as np
import pycolmap

from rooftops.core.georef import Georeference, crs_name, local_offset, parse_crs, utm_crs, wgs84_to_crs
from rooftops.recon.colmap import registered_images
from rooftops.recon.errors import ReconstructError
from rooftops.recon.images import ImageSet

#: the heights of a GPS-referenced model
VERTICAL_GPS = "GPS altitude (as the images' EXIF gives it)"
#: the heights of a GCP-referenced model
VERTICAL_GCP = "GCP heights (as the GCP file gives them)"
#: GPS alignment needs at least this many registered images with GPS
ALIGN_MIN_IMAGES = 3
#: ... whose positions spread at least this far (RMS about their mean, m)
ALIGN_MIN_SPREAD_M = 1.0
#: ... and at least this share of them must be inliers
ALIGN_MIN_INLIER_FRACTION = 0.5
#: GPS positions are collinear (a single flight line: the roll about the line is
#: unknown) when their second principal spread is below this share of the first
COLLINEAR_RATIO = 0.05
#: levelling: images within this angle of the mean down direction count as nadir views
NADIR_CONE_DEG = 20.0
#: levelling: re-estimations of the down direction from the nadir views
NADIR_ITERATIONS = 3
#: singular values below this are zero (unit-free, on unit vectors or after centring)
EPS = 1e-12


def _params(sim: pycolmap.Sim3d | None) -> tuple[float, np.ndarray, np.ndarray]:
    """(s, R (3, 3), t (3,)) of a pycolmap Sim3d (NaN where the fit failed)."""
    if sim is None:
        return float("nan"), np.full((3, 3), np.nan), np.full(3, np.nan)
    return float(sim.scale), np.asarray(sim.rotation.matrix(), np.float64), np.asarray(sim.translation, np.float64)


def _anchors(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-axis shifts a, b (..., 3) of src, dst (..., n, 3) that leave no
    coordinate zero at every point: COLMAP's similarity estimators return no
    fit when one is (e.g. ground control points on a level datum, z = 0).
    Each axis is moved to start one RMS size above its mean."""
    def anchor(p):
        size = np.sqrt(np.mean(np.sum((p - p.mean(axis=-2, keepdims=True)) ** 2, axis=-1), axis=-1))
        return p.mean(axis=-2) - np.maximum(size, 1.0)[..., None]
    return anchor(src), anchor(dst)


def _unshift(s, R, t, a, b):
    """t of dst = s R src + t from the fit of (dst - b) = s R (src - a) + t'."""
    return t + b - s[..., None] * np.einsum("...ij,...j->...i", R, a)


def fit_similarity(src: np.ndarray, dst: np.ndarray):
    """Least-squares similarity dst ~ s R src + t (``pycolmap.estimate_sim3d``,
    Umeyama's method), over a batch.

    src, dst : corresponding points (..., n, 3); leading dimensions are a batch

    Returns s (...,), R (..., 3, 3) (proper rotations), t (..., 3); NaN where
    pycolmap finds no fit (degenerate points).
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    batch = src.shape[:-2]
    a, b = _anchors(src, dst)
    fits = [_params(pycolmap.estimate_sim3d(p, q))
            for p, q in zip((src - a[..., None, :]).reshape((-1,) + src.shape[-2:]),
                            (dst - b[..., None, :]).reshape((-1,) + dst.shape[-2:]))]
    s, R, t = (np.array(part) for part in zip(*fits))
    s, R, t = s.reshape(batch), R.reshape(batch + (3, 3)), t.reshape(batch + (3,))
    return s, R, _unshift(s, R, t, a, b)


def _residuals(s: float, R: np.ndarray, t: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """|s R src + t - dst| (n,) of points src, dst (n, 3)."""
    return np.linalg.norm(s * src @ R.T + t - dst, axis=1)


def _pairs_apart(a: np.ndarray, b: np.ndarray):
    """The pairs i < j (h,), (h,) of points a, b (n, 3) that are apart in both sets, and
    their differences a[j] - a[i], b[j] - b[i] (h, 3)."""
    i, j = np.triu_indices(len(a), k=1)
    da, db = a[j] - a[i], b[j] - b[i]
    na, nb = np.linalg.norm(da, axis=1), np.linalg.norm(db, axis=1)
    apart = (na > EPS * max(float(na.max(initial=0.0)), 1.0)) & (nb > EPS * max(float(nb.max(initial=0.0)), 1.0))
    return i[apart], j[apart], da[apart], db[apart]


def _scale_guess(src: np.ndarray, dst: np.ndarray) -> float:
    """A robust guess (float) of the scale from src (n, 3) to dst (n, 3): the
    median ratio of their pairwise distances, over the pairs that are apart in
    both.  Pairs, not distances from a centre: several cameras of one exposure
    share a GPS position, and a median distance from the median point is then
    zero (two exposures of two cameras each, one camera not registered).
    NaN where no pair is apart."""
    _, _, da, db = _pairs_apart(np.asarray(src, dtype=np.float64), np.asarray(dst, dtype=np.float64))
    return float(np.median(np.linalg.norm(db, axis=1) / np.linalg.norm(da, axis=1))) if len(da) else float("nan")


def robust_similarity(src: np.ndarray, dst: np.ndarray, threshold: float, seed: int = 0):
    """Similarity dst ~ s R src + t robust to outliers.

    COLMAP's LO-RANSAC over similarity fits (``pycolmap.estimate_sim3d_robust``,
    seeded, so deterministic; inliers within ``threshold``), then a
    least-squares fit on its inliers (:func:`fit_similarity`).  Where RANSAC
    finds fewer than :data:`ALIGN_MIN_IMAGES` inliers, every point is one.

    Parameters
    ----------
    src, dst : (n, 3) corresponding points, n >= 3
    threshold : inlier distance in the ``dst`` frame

    Returns
    -------
    s (float), R (3, 3), t (3,), inliers (n,) bool.
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    n = len(src)
    if n < ALIGN_MIN_IMAGES:
        raise ValueError(f"robust_similarity needs at least {ALIGN_MIN_IMAGES} points, got {n}")
    options = pycolmap.RANSACOptions()
    options.max_error = float(threshold)
    options.random_seed = int(seed)
    a, b = _anchors(src, dst)
    result = pycolmap.estimate_sim3d_robust(src - a, dst - b, options)
    inliers = np.ones(n, dtype=bool)
    if result is not None and int(result["num_inliers"]) >= ALIGN_MIN_IMAGES:
        inliers = np.asarray(result["inlier_mask"], dtype=bool)
    s, R, t = fit_similarity(src[inliers], dst[inliers])
    return float(s), R, t, inliers


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) taking unit vector a (3,) to unit vector b (3,)."""
    a = np.asarray(a, dtype=np.float64) / np.linalg.norm(a)
    b = np.asarray(b, dtype=np.float64) / np.linalg.norm(b)
    v = np.cross(a, b)
    c = float(a @ b)
    if np.linalg.norm(v) < EPS:
        if c > 0:
            return np.eye(3)
        # half turn about any axis perpendicular to a
        axis = np.cross(a, np.eye(3)[np.argmin(np.abs(a))])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def down_direction(viewing_directions: np.ndarray) -> tuple[np.ndarray, int]:
    """Estimated down direction (3,) in a model's frame and the number of
    nadir views it rests on.

    The mean of all viewing directions (n, 3) (unit) is the first guess (the
    obliques of a rig look around the nadir symmetrically); then, for
    :data:`NADIR_ITERATIONS`, the mean of the views within
    :data:`NADIR_CONE_DEG` of it.  Without such views the first guess stays.
    """
    v = np.asarray(viewing_directions, dtype=np.float64)
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    d = v.mean(axis=0)
    d /= max(np.linalg.norm(d), EPS)
    used = 0
    cos_cone = np.cos(np.radians(NADIR_CONE_DEG))
    for _ in range(NADIR_ITERATIONS):
        near = v @ d >= cos_cone
        if not near.any():
            break
        used = int(near.sum())
        d = v[near].mean(axis=0)
        d /= np.linalg.norm(d)
    return d, used


def level_transform(centres: np.ndarray, viewing_directions: np.ndarray, points: np.ndarray):
    """Similarity (s, R, t) that turns a model z up without GPS: the down
    direction (:func:`down_direction`) becomes -z, the camera centres' mean
    moves to x = y = 0 and the median 3D point to z = 0; the scale stays 1.

    Parameters
    ----------
    centres : (n, 3) camera centres; viewing_directions : (n, 3); points : (m, 3) 3D points

    Returns
    -------
    s (1.0), R (3, 3), t (3,), nadir views used (int).
    """
    d, used = down_direction(viewing_directions)
    R = rotation_between(d, np.array([0.0, 0.0, -1.0]))
    c = np.asarray(centres, dtype=np.float64) @ R.T
    p = np.asarray(points, dtype=np.float64).reshape(-1, 3) @ R.T
    z0 = float(np.median(p[:, 2])) if len(p) else float(c[:, 2].min())
    t = -np.array([c[:, 0].mean(), c[:, 1].mean(), z0])
    return 1.0, R, t, used


def apply_similarity(rec: pycolmap.Reconstruction, s: float, R: np.ndarray, t: np.ndarray) -> None:
    """Transform ``rec`` in place by x -> s R x + t; a failed (non-finite) fit is an error."""
    if not (np.isfinite(s) and s > 0 and np.isfinite(R).all() and np.isfinite(t).all()):
        raise ReconstructError(f"the georeferencing similarity could not be estimated (scale {s}); the "
                               "reference points may be degenerate (coincident or collinear)")
    rec.transform(pycolmap.Sim3d(float(s), pycolmap.Rotation3d(np.asarray(R, dtype=np.float64)), np.asarray(t)))


def collinear(points: np.ndarray) -> bool:
    """True when points (n, 3) are fewer than 3 or lie near one line (second
    principal spread below :data:`COLLINEAR_RATIO` of the first)."""
    if len(points) < 3:
        return True
    sv = np.linalg.svd(points - points.mean(axis=0), compute_uv=False)
    return bool(sv[0] <= 0 or sv[1] < COLLINEAR_RATIO * sv[0])


def fit_to_gps(src: np.ndarray, dst: np.ndarray, views: np.ndarray, threshold: float, seed: int = 0):
    """Similarity dst ~ s R src + t from camera centres src (n, 3) to their GPS
    positions dst (n, 3) in the model frame, robust (:func:`robust_similarity`,
    inliers within ``threshold``).

    GPS positions on one line (second principal spread below
    :data:`COLLINEAR_RATIO` of the first) leave the roll about it open: the
    down direction of the viewing directions ``views`` (k, 3) fixes it.

    Returns s, R (3, 3), t (3,), inliers (n,) bool, how (str).
    """
    if not collinear(dst):
        s, R, t, inliers = robust_similarity(src, dst, threshold, seed)
        return s, R, t, inliers, "gps"
    # one flight line: the GPS leaves the roll about it open (and a similarity
    # fit of collinear points is degenerate); the down direction of the nadir
    # views fixes it as one more correspondence, repeated so that it weighs as
    # much as all the cameras together.  Its model-frame length needs the
    # scale: first a robust guess from the spreads, then the fitted one.
    d, _ = down_direction(views)
    scale = _scale_guess(src, dst)
    if not np.isfinite(scale):
        return scale, np.full((3, 3), np.nan), np.full(3, np.nan), np.zeros(len(src), dtype=bool), "gps (no baseline)"
    inliers = np.ones(len(src), dtype=bool)
    for robust in (True, False):
        span = float(np.linalg.norm(dst[inliers] - dst[inliers].mean(axis=0), axis=1).max())
        k = int(inliers.sum())
        a = np.vstack([src[inliers], np.repeat((src[inliers].mean(axis=0) + d * span / scale)[None], k, axis=0)])
        b = np.vstack([dst[inliers], np.repeat((dst[inliers].mean(axis=0) + np.array([0.0, 0.0, -span]))[None], k, axis=0)])
        if robust:
            scale, R, t, _ = robust_similarity(a, b, threshold, seed)
        else:
            scale, R, t = (np.asarray(x) for x in fit_similarity(a, b))
            scale = float(scale)
        inliers = _residuals(scale, R, t, src, dst) <= threshold
        if not inliers.any():
            break
    return scale, R, t, inliers, "gps + nadir views (GPS positions on one line)"


def rotation_consensus(rotations: np.ndarray, tolerance_deg: float) -> tuple[np.ndarray, np.ndarray]:
    """The rotation most of ``rotations`` (n, 3, 3) agree with, and which agree
    ((n,) bool): the one with the most others within ``tolerance_deg``, then
    the chordal mean (the SVD projection of the sum) of those."""
    r = np.asarray(rotations, dtype=np.float64)
    cos = (np.einsum("aij,bij->ab", r, r) - 1.0) / 2.0  # cos of the angle between each pair
    near = cos >= np.cos(np.radians(tolerance_deg))
    agree = near[int(np.argmax(near.sum(axis=1)))]
    u, _, vt = np.linalg.svd(r[agree].sum(axis=0))
    mean = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    return mean, agree


def fit_with_rotation(src: np.ndarray, dst: np.ndarray, R: np.ndarray, threshold: float):
    """Scale and shift dst ~ s R src + t for a known rotation R (3, 3), robust
    to outliers: every pair of points apart in both sets is a minimal sample
    (its s and t), the one with the most points within ``threshold`` wins (ties:
    the smaller sum of their residuals), then least squares on its inliers.

    Returns s (float, NaN without a pair apart), t (3,), inliers (n,) bool.
    """
    a = np.asarray(src, dtype=np.float64) @ np.asarray(R, dtype=np.float64).T
    b = np.asarray(dst, dtype=np.float64)
    i, j, da, db = _pairs_apart(a, b)
    if not len(i):
        return float("nan"), np.full(3, np.nan), np.zeros(len(a), dtype=bool)
    s = np.einsum("ij,ij->i", da, db) / np.einsum("ij,ij->i", da, da)  # (h,) one hypothesis per pair
    t = (b[i] + b[j]) / 2 - s[:, None] * (a[i] + a[j]) / 2
    res = np.linalg.norm(s[:, None, None] * a[None] + t[:, None] - b[None], axis=2)  # (h, n)
    within = (res <= threshold) & (s[:, None] > 0)
    best = np.lexsort((np.where(within, res, 0.0).sum(axis=1), -within.sum(axis=1)))[0]
    inliers = within[best]
    p, q = a[inliers] - a[inliers].mean(axis=0), b[inliers] - b[inliers].mean(axis=0)
    scale = float(np.sum(p * q) / max(np.sum(p * p), EPS))
    shift = b[inliers].mean(axis=0) - scale * a[inliers].mean(axis=0)
    return scale, shift, np.linalg.norm(scale * a + shift - b, axis=1) <= threshold


def target_crs(config, default):
    """The output CRS: ``config.crs`` unless "auto", else ``default`` (pyproj CRS)."""
    if config.crs == "auto":
        return default
    try:
        return parse_crs(config.crs)
    except ValueError as exc:
        raise ReconstructError(f"reconstruct.georeference.crs: {exc}") from None


def residual_stats(res: np.ndarray, prefix: str) -> dict:
    return {f"{prefix}_median_m": float(np.median(res)), f"{prefix}_max_m": float(res.max()),
            f"{prefix}_rms_m": float(np.sqrt(np.mean(res**2)))}


def gps_disagreement(names: list[str], centres: np.ndarray, gps_model: np.ndarray, accuracy_m: float,
                     remove_vertical_bias: bool = False) -> tuple[np.ndarray, list[dict]]:
    """Distances (n,) of camera centres (n, 3) from their GPS positions (n, 3),
    both in the model frame, and the images further than ``accuracy_m``
    ([{name, residual_m}], worst first).  ``remove_vertical_bias``: the median
    height difference is removed first (GPS altitudes often carry a constant
    datum offset; the GCPs fix the heights)."""
    d = np.asarray(gps_model, np.float64) - np.asarray(centres, np.float64)
    if remove_vertical_bias and len(d):
        d[:, 2] -= np.median(d[:, 2])
    res = np.linalg.norm(d, axis=1)
    bad = np.flatnonzero(res > accuracy_m)
    bad = bad[np.argsort(-res[bad])]
    return res, [{"name": names[i], "residual_m": round(float(res[i]), 3)} for i in bad]


def centres_of(rec: pycolmap.Reconstruction, names: list[str]) -> np.ndarray:
    """Camera centres (n, 3) of the registered images ``names`` of ``rec``."""
    ims = {im.name: im for im in registered_images(rec)}
    return np.array([ims[n].projection_center() for n in names]).reshape(-1, 3)


def registered_gps(rec: pycolmap.Reconstruction, image_set: ImageSet) -> tuple[list[str], list[int], np.ndarray]:
    """The registered images of ``rec`` with GPS: names, their indices in
    ``image_set.gps_array()``, and their GPS (n, 3) (lat, lon, alt)."""
    registered = {im.name for im in registered_images(rec)}
    gps_names, gps = image_set.gps_array()
    keep = [i for i, n in enumerate(gps_names) if n in registered]
    return [gps_names[i] for i in keep], keep, np.asarray(gps, np.float64).reshape(-1, 3)[keep]


def align_reconstruction(rec: pycolmap.Reconstruction, image_set: ImageSet, config, seed: int = 0) -> tuple[Georeference, dict]:
    """Georeference ``rec`` in place (see the module docstring).

    Parameters
    ----------
    rec : the sparse model; image_set : the images (their GPS);
    config : :class:`~rooftops.config.GeoreferenceConfig`.  With ground
    control points :func:`rooftops.recon.gcp.align_to_gcps` is used instead.

    With GPS (at least :data:`ALIGN_MIN_IMAGES` registered images with GPS,
    spread at least :data:`ALIGN_MIN_SPREAD_M`, and at least
    :data:`ALIGN_MIN_INLIER_FRACTION` of them within ``gps_accuracy_m`` after
    the fit): the similarity of :func:`robust_similarity` from the camera
    centres (n, 3) to their GPS positions in the output CRS minus the offset.
    GPS positions on one line leave the roll about it open: the down direction
    of the nadir views then fixes it.  Without GPS: :func:`level_transform`.

    Returns
    -------
    :class:`~rooftops.core.georef.Georeference`, stats (alignment, GPS or GCP
    residuals (m), ``disagreeing`` images, ...).
    """
    registered = registered_images(rec)
    names, keep, _ = registered_gps(rec, image_set)
    gps = np.asarray(image_set.gps_array()[1], np.float64).reshape(-1, 3)  # every image with GPS (k, 3)

    centres = centres_of(rec, [im.name for im in registered])  # (n, 3)
    views = np.array([im.viewing_direction() for im in registered]).reshape(-1, 3)
    stats: dict = {}
    threshold = float(config.gps_accuracy_m)
    if names:
        mean = gps.mean(axis=0)
        crs = target_crs(config, utm_crs(mean[0], mean[1]))
        crs_points = wgs84_to_crs(np.asarray(gps, np.float64).reshape(-1, 3), crs)
        offset = local_offset(crs_points)
        src = centres_of(rec, names)
        dst = crs_points[keep] - offset
        spread = np.linalg.svd(dst - dst.mean(axis=0), compute_uv=False) / np.sqrt(max(len(dst), 1))
        if len(names) < ALIGN_MIN_IMAGES:
            stats["alignment_note"] = f"only {len(names)} registered images with GPS: not aligned to GPS"
        elif spread[0] < ALIGN_MIN_SPREAD_M:
            stats["alignment_note"] = f"GPS positions spread only {spread[0]:.2f} m: not aligned to GPS"
        else:
            s, R, t, inliers, how = fit_to_gps(src, dst, views, threshold, seed)
            if inliers.sum() >= ALIGN_MIN_INLIER_FRACTION * len(names):
                apply_similarity(rec, s, R, t)
                res, bad = gps_disagreement(names, centres_of(rec, names), dst, threshold)
                stats.update(alignment=how, alignment_scale=float(s), gps_images=len(names),
                             gps_inliers=int(inliers.sum()), **residual_stats(res, "gps_residual"),
                             disagreeing=bad)
                views = np.array([im.viewing_direction() for im in registered_images(rec)]).reshape(-1, 3)
                d, used = down_direction(views)
                stats["nadir_views"] = used
                stats["nadir_tilt_deg"] = float(np.degrees(np.arccos(np.clip(-d[2], -1.0, 1.0))))
                return Georeference("gps", crs_name(crs), offset, VERTICAL_GPS), stats
            stats["alignment_note"] = (
                f"only {int(inliers.sum())} of {len(names)} camera centres within "
                f"{threshold} m of their GPS positions: not aligned to GPS"
            )
            stats["disagreeing"] = [{"name": n, "residual_m": None} for n in names]
    points = np.array([p.xyz for p in rec.points3D.values()]).reshape(-1, 3)
    s, R, t, used = level_transform(centres, views, points)
    if config.scale is not None:
        s = float(config.scale)
        t = s * t
    apply_similarity(rec, s, R, t)
    if config.scale is not None:
        stats.update(alignment=f"levelled by the nadir views, scaled by reconstruct.georeference.scale = {s:g} m per "
                               f"unit: metric, position and heading arbitrary", nadir_views=used)
        return Georeference("scale", None, np.zeros(3)), stats
    stats.update(alignment="levelled by the nadir views (no GPS, no GCPs): scale and north unknown", nadir_views=used)
    return Georeference("none", None, np.zeros(3)), stats
