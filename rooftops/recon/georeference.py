"""Stage 3 of ``rooftops reconstruct``, last step: the sparse model
georeferenced (:func:`align_reconstruction`).

With GPS: the similarity transform from the registered camera centres to
their GPS positions in a local ENU frame about the mean GPS position
(:func:`robust_similarity`: COLMAP's LO-RANSAC over similarity fits,
``pycolmap.estimate_sim3d_robust``, with the inlier threshold in metres, then
least squares on the inliers, ``pycolmap.estimate_sim3d``), so the model is
in metres, x east, y north, z up.  Without GPS: :func:`level_transform` turns
the mean viewing direction of the most nadir-looking images down (z up);
scale and heading stay arbitrary (``frame = "arbitrary-up"``).

pycolmap 4.2: ``Reconstruction.transform(Sim3d(scale, Rotation3d(R), t))``
maps every pose and point by x -> scale R x + t; ``Image.projection_center()``
and ``Image.viewing_direction()`` are world-frame (3,) vectors.
"""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # noqa: F401  # isort: skip
import numpy as np
import pycolmap

from rooftops.core.geodesy import wgs84_to_enu
from rooftops.recon.colmap import registered_images
from rooftops.recon.images import ImageSet

#: frame of a model aligned to GPS: local ENU about ``Sparse.origin`` (m)
FRAME_ENU = "enu"
#: frame of a model without GPS: z up, scale and heading arbitrary
FRAME_ARBITRARY_UP = "arbitrary-up"
#: GPS alignment: a camera centre is an inlier when within this of its GPS
#: position after alignment (m; consumer GNSS is good to a few metres)
GPS_INLIER_THRESHOLD_M = 5.0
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
    fits = [_params(pycolmap.estimate_sim3d(a, b))
            for a, b in zip(src.reshape((-1,) + src.shape[-2:]), dst.reshape((-1,) + dst.shape[-2:]))]
    s, R, t = (np.array(part) for part in zip(*fits))
    return s.reshape(batch), R.reshape(batch + (3, 3)), t.reshape(batch + (3,))


def _residuals(s: float, R: np.ndarray, t: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """|s R src + t - dst| (n,) of points src, dst (n, 3)."""
    return np.linalg.norm(s * src @ R.T + t - dst, axis=1)


def _median_spread(points: np.ndarray) -> float:
    """Median distance (float) of points (n, 3) from their coordinate-wise median: a robust size."""
    return float(np.median(np.linalg.norm(points - np.median(points, axis=0), axis=1)))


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
    result = pycolmap.estimate_sim3d_robust(src, dst, options)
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
    rec.transform(pycolmap.Sim3d(float(s), pycolmap.Rotation3d(np.asarray(R, dtype=np.float64)), np.asarray(t)))


def align_reconstruction(rec: pycolmap.Reconstruction, image_set: ImageSet, seed: int = 0) -> tuple[tuple | None, str, dict]:
    """Align ``rec`` in place.

    With GPS (at least :data:`ALIGN_MIN_IMAGES` registered images with GPS,
    spread at least :data:`ALIGN_MIN_SPREAD_M`, and at least
    :data:`ALIGN_MIN_INLIER_FRACTION` of them within
    :data:`GPS_INLIER_THRESHOLD_M` after the fit): the similarity of
    :func:`robust_similarity` from the camera centres (n, 3) to their GPS
    positions in ENU about the mean GPS position of ``image_set``.  GPS
    positions on one line leave the roll about it open: the down direction of
    the nadir views then fixes it.  Otherwise :func:`level_transform`.

    Returns
    -------
    origin (lat_deg, lon_deg, alt_m) or None, frame (:data:`FRAME_ENU` or
    :data:`FRAME_ARBITRARY_UP`), stats (alignment, GPS residuals (m), ...).
    """
    registered = registered_images(rec)
    centres = np.array([im.projection_center() for im in registered]).reshape(-1, 3)  # (n, 3)
    views = np.array([im.viewing_direction() for im in registered]).reshape(-1, 3)
    gps_names, gps = image_set.gps_array()
    stats: dict = {}
    origin = None
    if len(gps_names):
        origin = tuple(float(v) for v in gps.mean(axis=0))
        enu = wgs84_to_enu(gps, origin).reshape(-1, 3)
        prior = dict(zip(gps_names, enu))
        idx = [i for i, im in enumerate(registered) if im.name in prior]
        src = centres[idx]
        dst = np.array([prior[registered[i].name] for i in idx]).reshape(-1, 3)
        spread = np.linalg.svd(dst - dst.mean(axis=0), compute_uv=False) / np.sqrt(max(len(dst), 1))
        if len(idx) < ALIGN_MIN_IMAGES:
            stats["alignment_note"] = f"only {len(idx)} registered images with GPS: not aligned to GPS"
        elif spread[0] < ALIGN_MIN_SPREAD_M:
            stats["alignment_note"] = f"GPS positions spread only {spread[0]:.2f} m: not aligned to GPS"
        else:
            how = "gps"
            if spread[1] < COLLINEAR_RATIO * spread[0]:
                # one flight line: the GPS leaves the roll about it open (and a
                # similarity fit of collinear points is degenerate); the down
                # direction of the nadir views fixes it as one more
                # correspondence, repeated so that it weighs as much as all the
                # cameras together.  Its model-frame length needs the scale:
                # first a robust guess from the spreads, then the fitted one.
                d, _ = down_direction(views)
                scale = _median_spread(dst) / max(_median_spread(src), EPS)
                inliers = np.ones(len(src), dtype=bool)
                for robust in (True, False):
                    span = float(np.linalg.norm(dst[inliers] - dst[inliers].mean(axis=0), axis=1).max())
                    k = int(inliers.sum())
                    a = np.vstack([src[inliers], np.repeat((src[inliers].mean(axis=0) + d * span / scale)[None], k, axis=0)])
                    b = np.vstack([dst[inliers], np.repeat((dst[inliers].mean(axis=0) + np.array([0.0, 0.0, -span]))[None], k, axis=0)])
                    if robust:
                        scale, R, t, _ = robust_similarity(a, b, GPS_INLIER_THRESHOLD_M, seed)
                    else:
                        scale, R, t = (np.asarray(x) for x in fit_similarity(a, b))
                        scale = float(scale)
                    inliers = _residuals(scale, R, t, src, dst) <= GPS_INLIER_THRESHOLD_M
                    if not inliers.any():
                        break
                s = scale
                how = "gps + nadir views (GPS positions on one line)"
            else:
                s, R, t, inliers = robust_similarity(src, dst, GPS_INLIER_THRESHOLD_M, seed)
            if inliers.sum() >= ALIGN_MIN_INLIER_FRACTION * len(idx):
                apply_similarity(rec, s, R, t)
                res = _residuals(s, R, t, src, dst)
                stats.update(
                    alignment=how,
                    alignment_scale=float(s),
                    gps_images=len(idx),
                    gps_inliers=int(inliers.sum()),
                    gps_residual_median_m=float(np.median(res)),
                    gps_residual_max_m=float(res.max()),
                    gps_residual_rms_m=float(np.sqrt(np.mean(res**2))),
                )
                registered = registered_images(rec)
                views = np.array([im.viewing_direction() for im in registered]).reshape(-1, 3)
                d, used = down_direction(views)
                stats["nadir_views"] = used
                stats["nadir_tilt_deg"] = float(np.degrees(np.arccos(np.clip(-d[2], -1.0, 1.0))))
                return origin, FRAME_ENU, stats
            else:
                stats["alignment_note"] = (
                    f"only {int(inliers.sum())} of {len(idx)} camera centres within "
                    f"{GPS_INLIER_THRESHOLD_M} m of their GPS positions: not aligned to GPS"
                )
    points = np.array([p.xyz for p in rec.points3D.values()]).reshape(-1, 3)
    s, R, t, used = level_transform(centres, views, points)
    apply_similarity(rec, s, R, t)
    stats.update(alignment="levelled by the nadir views (no usable GPS): scale and heading arbitrary", nadir_views=used)
    return None, FRAME_ARBITRARY_UP, stats
