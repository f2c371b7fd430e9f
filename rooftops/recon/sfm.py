"""Stages 2 and 3 of ``rooftops reconstruct``: features, matching, mapping,
and the georeferenced sparse model (pycolmap 4.2, CPU).

:func:`run_sfm` takes the usable images of :func:`~rooftops.recon.images.scan_images`
and returns a :class:`Sparse` model:

1. **features** — the images are imported into ``work_dir/database.db`` one
   camera group at a time (``CameraMode.SINGLE`` per group: every rig camera
   gets its own intrinsics, and the image ids follow the sorted names), then
   SIFT runs on the CPU (``FeaturesConfig``).  The EXIF GPS positions become
   WGS84 pose priors in the database, the EXIF focal lengths focal priors.
   A rig (:mod:`rooftops.recon.rig`) whose sensor poses are known is applied
   to the database here (``pycolmap.apply_rig_config``): one frame per
   exposure holds its images, and mapping estimates one pose per frame with
   the sensors at their given poses (``mapping.refine_rig`` lets bundle
   adjustment refine them; ``mapping.use_rig: false`` ignores the rig).
2. **matching** — spatial (GPS neighbours) when most images have GPS,
   exhaustive for small sets, sequential otherwise (``MatchingConfig``);
   COLMAP verifies every pair geometrically (two-view RANSAC).
3. **mapping** — incremental (or global) SfM; the model with the most
   registered images is kept.  A rig with unknown sensor poses is applied
   only now: its poses are the averages over the registered exposures
   (``apply_rig_config`` with the reconstruction), then one bundle
   adjustment with the rig rigid (refining its sensor poses) follows; the
   incremental mapper builds no model from unknown sensor poses.
4. **alignment** — with GPS: the similarity transform from the registered
   camera centres to their GPS positions in a local ENU frame about the mean
   GPS position (:func:`robust_similarity`: RANSAC over 3-point Umeyama fits,
   then least squares on the inliers), so the model is in metres, x east,
   y north, z up.  Without GPS: :func:`level_transform` turns the mean viewing
   direction of the most nadir-looking images down (z up); scale and heading
   stay arbitrary (``frame = "arbitrary-up"``).
5. the aligned model is written as a COLMAP binary model to ``work_dir/model``.

pycolmap 4.2 notes (checked by introspection):

- ``extract_features(database_path, image_path, image_names, camera_mode,
  reader_options, extraction_options, device)``; ``FeatureExtractionOptions``
  has ``use_gpu``, ``num_threads``, ``max_image_size`` and ``sift`` (with
  ``max_num_features``).  Extracting directly lets the worker threads decide
  the image ids; :func:`pycolmap.import_images` first makes them follow the
  names, and extraction then fills in the features of the existing images.
- ``import_images`` needs the database file to exist (``Database.open`` creates it).
- ``match_spatial / match_exhaustive / match_sequential(database_path,
  matching_options, pairing_options, verification_options, device)``;
  the spatial pairing reads the WGS84 pose priors from the database.
- ``incremental_mapping(database_path, image_path, output_path, options)``
  returns {index: Reconstruction} and writes each model under ``output_path``.
- ``Reconstruction.transform(Sim3d(scale, Rotation3d(R), t))`` maps every
  pose and point by x -> scale R x + t; ``Image.projection_center()`` and
  ``Image.viewing_direction()`` are world-frame (3,) vectors.
"""

from __future__ import annotations

import contextlib
import json
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # noqa: F401  # isort: skip
import numpy as np
import pycolmap

from rooftops.core.geodesy import wgs84_to_enu
from rooftops.recon.images import ImageSet, ReconstructError, format_names
from rooftops.recon.rig import RIG_CONFIG_NAME, Rig

#: frame of a model aligned to GPS: local ENU about ``Sparse.origin`` (m)
FRAME_ENU = "enu"
#: frame of a model without GPS: z up, scale and heading arbitrary
FRAME_ARBITRARY_UP = "arbitrary-up"
#: database and model paths inside ``work_dir``
DATABASE_NAME = "database.db"
MODEL_NAME = "model"
#: SQLite side files of a stale database
DATABASE_SIDE_SUFFIXES = ("-wal", "-shm", "-journal")
#: camera model of every camera group (focal, principal point, one radial term)
CAMERA_MODEL = "SIMPLE_RADIAL"
#: spatial matching is used when more than this share of the images has GPS
GPS_MAJORITY = 0.5
#: spatial matching: match at least this many nearest neighbours even beyond
#: ``spatial_max_distance`` (two exposures of a five-camera rig)
SPATIAL_MIN_NEIGHBORS = 10
#: spatial matching ignores the GPS altitude (consumer GNSS altitudes are poor)
SPATIAL_IGNORE_Z = True
#: GPS alignment: a camera centre is an inlier when within this of its GPS
#: position after alignment (m; consumer GNSS is good to a few metres)
GPS_INLIER_THRESHOLD_M = 5.0
#: GPS alignment: RANSAC trials of 3-point fits, and least-squares refinements on the inliers
ALIGN_RANSAC_TRIALS = 256
ALIGN_REFINE_ITERATIONS = 5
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
#: decimals of the figures in ``Sparse.stats``
STATS_DECIMALS = 4


@dataclass
class Sparse:
    """The sparse model of :func:`run_sfm`.

    reconstruction : the registered cameras and 3D points; in a local ENU frame
                     (metres, x east, y north, z up, about ``origin``) when the
                     images have GPS, else z up with arbitrary scale and heading
    origin         : (lat_deg, lon_deg, alt_m) of the ENU origin (mean GPS
                     position), or None without GPS
    frame          : :data:`FRAME_ENU` or :data:`FRAME_ARBITRARY_UP`
    stats          : figures of the run (see :func:`run_sfm`)
    unregistered   : names of the usable images that are not in the model
    """

    reconstruction: pycolmap.Reconstruction
    origin: tuple[float, float, float] | None
    frame: str
    stats: dict = field(default_factory=dict)
    unregistered: list[str] = field(default_factory=list)


class _NoProgress:
    def stage(self, name: str):
        pass

    def done(self, note: str = ""):
        pass

    def fail(self):
        pass


@contextlib.contextmanager
def _colmap_log_level(level: int):
    """COLMAP's (glog) minimum log level set to ``level`` inside the block."""
    before = pycolmap.logging.minloglevel
    pycolmap.logging.minloglevel = int(level)
    try:
        yield
    finally:
        pycolmap.logging.minloglevel = before


#: COLMAP messages below this level are hidden during :func:`run_sfm`
COLMAP_LOG_LEVEL = int(pycolmap.logging.WARNING)


def _threads(num_threads: int) -> int:
    """COLMAP thread count: 0 in the config (all cores) is -1 for COLMAP."""
    return int(num_threads) if num_threads > 0 else -1


# --- geometry --------------------------------------------------------------------------


def umeyama(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None):
    """Least-squares similarity dst ~ s R src + t (Umeyama 1991), batched.

    Parameters
    ----------
    src, dst
        Corresponding points (..., n, 3); leading dimensions are a batch.
    weights
        Optional non-negative weights (..., n).

    Returns
    -------
    s (...,), R (..., 3, 3) (proper rotations), t (..., 3).
    """
    src = np.asarray(src, dtype=np.float64)
    dst = np.asarray(dst, dtype=np.float64)
    w = np.ones(src.shape[:-1]) if weights is None else np.asarray(weights, dtype=np.float64)
    w = w / np.maximum(w.sum(axis=-1, keepdims=True), EPS)  # (..., n)
    mu_s = np.einsum("...n,...ni->...i", w, src)
    mu_d = np.einsum("...n,...ni->...i", w, dst)
    a = src - mu_s[..., None, :]
    b = dst - mu_d[..., None, :]
    cov = np.einsum("...n,...ni,...nj->...ij", w, b, a)  # (..., 3, 3) dst x src
    var_s = np.einsum("...n,...ni,...ni->...", w, a, a)
    u, d, vt = np.linalg.svd(cov)
    sign = np.sign(np.linalg.det(u) * np.linalg.det(vt))
    sign = np.where(sign == 0, 1.0, sign)
    fix = np.ones(d.shape)
    fix[..., 2] = sign
    R = u @ (fix[..., :, None] * vt)
    s = (d * fix).sum(axis=-1) / np.maximum(var_s, EPS)
    t = mu_d - s[..., None] * np.einsum("...ij,...j->...i", R, mu_s)
    return s, R, t


def _residuals(s, R, t, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """|s R src + t - dst| (..., n) for batched s (...,), R (..., 3, 3), t (..., 3)."""
    mapped = s[..., None, None] * np.einsum("...ij,nj->...ni", R, src) + t[..., None, :]
    return np.linalg.norm(mapped - dst, axis=-1)


def robust_similarity(src: np.ndarray, dst: np.ndarray, threshold: float, seed: int = 0):
    """Similarity dst ~ s R src + t robust to outliers.

    RANSAC over :data:`ALIGN_RANSAC_TRIALS` random 3-point Umeyama fits
    (vectorised; seeded, so deterministic), the best by inlier count (ties:
    the smaller truncated residual sum), then :data:`ALIGN_REFINE_ITERATIONS`
    least-squares fits on the inliers.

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
    rng = np.random.default_rng(seed)
    picks = np.argsort(rng.random((ALIGN_RANSAC_TRIALS, n)), axis=1)[:, :ALIGN_MIN_IMAGES]  # (T, 3)
    s, R, t = umeyama(src[picks], dst[picks])
    res = _residuals(s, R, t, src, dst)  # (T, n)
    ok = np.isfinite(res) & np.isfinite(s)[:, None]
    res = np.where(ok, res, np.inf)
    count = (res <= threshold).sum(axis=1)
    cost = np.minimum(res, threshold).sum(axis=1)
    best = np.lexsort((cost, -count))[0]
    inliers = res[best] <= threshold
    if inliers.sum() < ALIGN_MIN_IMAGES:
        inliers = np.ones(n, dtype=bool)
    for _ in range(ALIGN_REFINE_ITERATIONS):
        s1, R1, t1 = umeyama(src[inliers], dst[inliers])
        new = _residuals(s1, R1, t1, src, dst) <= threshold
        if new.sum() < ALIGN_MIN_IMAGES or np.array_equal(new, inliers):
            break
        inliers = new
    s1, R1, t1 = umeyama(src[inliers], dst[inliers])
    return float(s1), R1, t1, inliers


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


# --- COLMAP steps ---------------------------------------------------------------------


def _reset_database(path: Path) -> None:
    for p in [path] + [path.with_name(path.name + s) for s in DATABASE_SIDE_SUFFIXES]:
        p.unlink(missing_ok=True)
    pycolmap.Database.open(path).close()  # import_images needs the file


def _extract(database: Path, image_dir: Path, image_set: ImageSet, config) -> dict:
    """Import the images (one camera per group) and extract SIFT features; stats."""
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = CAMERA_MODEL
    groups = image_set.rig_groups()
    for names in groups.values():
        pycolmap.import_images(
            database, image_dir, camera_mode=pycolmap.CameraMode.SINGLE, image_names=names, options=reader
        )
    options = pycolmap.FeatureExtractionOptions()
    options.use_gpu = False
    options.num_threads = _threads(config.features.num_threads)
    options.max_image_size = int(config.features.max_image_size)
    options.sift.max_num_features = int(config.features.max_num_features)
    pycolmap.extract_features(
        database,
        image_dir,
        image_names=image_set.names,
        camera_mode=pycolmap.CameraMode.SINGLE,
        reader_options=reader,
        extraction_options=options,
        device=pycolmap.Device.cpu,
    )
    with pycolmap.Database.open(database) as db:
        images = {im.name: im for im in db.read_all_images()}
        keypoints = {name: db.num_keypoints_for_image(im.image_id) for name, im in images.items()}
        cameras = {c.camera_id: c for c in db.read_all_cameras()}
        priors = db.num_pose_priors()
    return {
        "imported": sorted(images),
        "keypoints": keypoints,
        "cameras": len(cameras),
        "pose_priors": int(priors),
    }


def choose_matching(image_set: ImageSet, matching) -> tuple[str, str]:
    """The matching mode for ``image_set`` under ``MatchingConfig`` and why.

    auto: spatial when more than :data:`GPS_MAJORITY` of the images have GPS,
    else exhaustive up to ``exhaustive_max_images`` images, else sequential.
    "spatial" without GPS on most images falls back to that rule.
    """
    has_gps = image_set.gps_fraction > GPS_MAJORITY
    n = len(image_set)
    if matching.mode in ("exhaustive", "sequential"):
        return matching.mode, "configured"
    if has_gps:
        return "spatial", "configured" if matching.mode == "spatial" else "most images have GPS"
    why = "spatial requested but most images have no GPS; " if matching.mode == "spatial" else "no GPS; "
    if n <= matching.exhaustive_max_images:
        return "exhaustive", why + f"{n} <= matching.exhaustive_max_images images"
    return "sequential", why + f"{n} > matching.exhaustive_max_images images"


def _match(database: Path, mode: str, config) -> dict:
    matching = pycolmap.FeatureMatchingOptions()
    matching.use_gpu = False
    matching.num_threads = _threads(config.features.num_threads)
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = int(config.seed)
    if mode == "spatial":
        pairing = pycolmap.SpatialPairingOptions()
        pairing.max_num_neighbors = int(config.matching.spatial_max_neighbors)
        pairing.max_distance = float(config.matching.spatial_max_distance)
        pairing.min_num_neighbors = SPATIAL_MIN_NEIGHBORS
        pairing.ignore_z = SPATIAL_IGNORE_Z
        pairing.num_threads = matching.num_threads
        run = pycolmap.match_spatial
    elif mode == "sequential":
        pairing = pycolmap.SequentialPairingOptions()
        pairing.overlap = int(config.matching.sequential_overlap)
        pairing.num_threads = matching.num_threads
        run = pycolmap.match_sequential
    else:
        pairing = pycolmap.ExhaustivePairingOptions()
        run = pycolmap.match_exhaustive
    run(
        database,
        matching_options=matching,
        pairing_options=pairing,
        verification_options=verification,
        device=pycolmap.Device.cpu,
    )
    with pycolmap.Database.open(database) as db:
        return {
            "pairs_matched": int(db.num_matched_image_pairs()),
            "pairs_verified": int(db.num_verified_image_pairs()),
            "inlier_matches": int(db.num_inlier_matches()),
        }


def _map(database: Path, image_dir: Path, work_dir: Path, names: list[str], config) -> tuple[dict, str]:
    """{index: Reconstruction} of the mapper, and the mapper used."""
    seed = int(config.seed)
    threads = _threads(config.features.num_threads)
    pycolmap.set_random_seed(seed)
    out = Path(tempfile.mkdtemp(prefix=".mapper-", dir=work_dir))
    try:
        if config.mapping.mapper == "global" and hasattr(pycolmap, "global_mapping"):
            options = pycolmap.GlobalPipelineOptions()
            options.num_threads = threads
            options.random_seed = seed
            options.image_names = list(names)
            options.mapper.global_positioning.use_gpu = False
            options.mapper.bundle_adjustment.ceres.use_gpu = False
            options.mapper.refine_sensor_from_rig = bool(config.mapping.refine_rig)
            models = pycolmap.global_mapping(database, image_dir, out, options=options)
            mapper = "global"
        else:
            options = pycolmap.IncrementalPipelineOptions()
            options.num_threads = threads
            options.random_seed = seed
            options.image_names = list(names)
            options.ba_use_gpu = False
            options.ba_refine_sensor_from_rig = bool(config.mapping.refine_rig)
            models = pycolmap.incremental_mapping(database, image_dir, out, options=options)
            mapper = "incremental"
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return dict(models), mapper


def _apply_rig(database: Path, rig: Rig, work_dir: Path, reconstruction: pycolmap.Reconstruction | None = None) -> None:
    """Apply ``rig`` to the database (and to ``reconstruction``, estimating
    the unknown sensor poses from it) through COLMAP's own reader of
    ``work_dir/rig_config.json``."""
    path = work_dir / RIG_CONFIG_NAME
    path.write_text(json.dumps(rig.configs, indent=2) + "\n")
    try:
        configs = pycolmap.read_rig_config(path)
        with pycolmap.Database.open(database) as db:
            pycolmap.apply_rig_config(configs, db, reconstruction)
    except (RuntimeError, ValueError, TypeError) as exc:
        raise ReconstructError(f"{rig.origin}: COLMAP cannot apply the rig configuration ({exc})") from None


def estimate_rig(rec: pycolmap.Reconstruction, database: Path, rig: Rig, work_dir: Path, config) -> tuple[pycolmap.Reconstruction, dict]:
    """``rec`` with ``rig`` applied, its unknown sensor poses estimated from
    the registered images (COLMAP averages them over the frames) and one
    bundle adjustment with the rig rigid, refining the sensor poses; and
    stats.  Where COLMAP cannot do it (a rig camera without a registered
    image), ``rec`` unchanged and the reason."""
    before = float(rec.compute_mean_reprojection_error())
    out = pycolmap.Reconstruction(rec)
    try:
        _apply_rig(database, rig, work_dir, out)
    except ReconstructError as exc:
        return rec, {"estimated": False, "note": f"rig not applied: {exc}"}
    options = pycolmap.BundleAdjustmentOptions()
    options.refine_sensor_from_rig = True
    options.print_summary = False
    options.ceres.use_gpu = False
    options.ceres.solver_options.num_threads = _threads(config.features.num_threads)
    pycolmap.bundle_adjustment(out, options)
    return out, {"estimated": True, "reprojection_before_px": before,
                 "reprojection_after_px": float(out.compute_mean_reprojection_error())}


def rig_stats(rec: pycolmap.Reconstruction, prefixes: list[str] = ()) -> dict:
    """The rigs of a model with more than one sensor: {rigs, sensors, frames
    (registered frames of those rigs), images_in_frames, max_images_per_frame,
    sensor_from_rig ({camera: "reference" or {rotation_wxyz, translation}})};
    a camera is named by the one of ``prefixes`` its images start with, else
    by its id."""
    multi = {rid: r for rid, r in rec.rigs.items() if r.num_sensors() > 1}
    frames = [f for f in rec.frames.values() if f.rig_id in multi and f.has_pose()]
    sizes = [sum(1 for d in f.data_ids if d.sensor_id.type == pycolmap.SensorType.CAMERA) for f in frames]
    folder = {}
    for im in rec.images.values():
        for p in prefixes:
            if im.name.startswith(p):
                folder.setdefault(int(im.camera_id), p)
    poses = {}
    for r in multi.values():
        poses[folder.get(int(r.ref_sensor_id.id), str(r.ref_sensor_id.id))] = "reference"
        for sensor, pose in sorted(r.non_ref_sensors.items(), key=lambda kv: kv[0].id):
            if pose is None:
                continue
            x, y, z, w = (float(v) for v in pose.rotation.quat)
            poses[folder.get(int(sensor.id), str(sensor.id))] = {
                "rotation_wxyz": [w, x, y, z], "translation": [float(v) for v in pose.translation]}
    return {"rigs": len(multi), "sensors": sum(r.num_sensors() for r in multi.values()), "frames": len(frames),
            "images_in_frames": int(sum(sizes)), "max_images_per_frame": int(max(sizes, default=0)),
            "sensor_from_rig": poses}


def _registered(rec: pycolmap.Reconstruction) -> list:
    """The registered images of ``rec`` sorted by name."""
    return sorted((im for im in rec.images.values() if im.has_pose), key=lambda im: im.name)


def _apply(rec: pycolmap.Reconstruction, s: float, R: np.ndarray, t: np.ndarray) -> None:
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
    registered = _registered(rec)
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
            s, R, t, inliers = robust_similarity(src, dst, GPS_INLIER_THRESHOLD_M, seed)
            how = "gps"
            if spread[1] < COLLINEAR_RATIO * spread[0]:
                # one flight line: fix the roll about it with the down direction of the nadir views
                d, _ = down_direction(views)
                span = float(np.linalg.norm(dst[inliers] - dst[inliers].mean(axis=0), axis=1).max())
                a = np.vstack([src[inliers], src[inliers].mean(axis=0) + d * span / s])
                b = np.vstack([dst[inliers], dst[inliers].mean(axis=0) + np.array([0.0, 0.0, -span])])
                w = np.ones(len(a))
                w[-1] = inliers.sum()
                s, R, t = umeyama(a, b, w)
                s = float(s)
                inliers = _residuals(np.array(s), R, t, src, dst) <= GPS_INLIER_THRESHOLD_M
                how = "gps + nadir views (GPS positions on one line)"
            if inliers.sum() >= ALIGN_MIN_INLIER_FRACTION * len(idx):
                _apply(rec, s, R, t)
                res = _residuals(np.array(s), R, t, src, dst)
                stats.update(
                    alignment=how,
                    alignment_scale=float(s),
                    gps_images=len(idx),
                    gps_inliers=int(inliers.sum()),
                    gps_residual_median_m=float(np.median(res)),
                    gps_residual_max_m=float(res.max()),
                    gps_residual_rms_m=float(np.sqrt(np.mean(res**2))),
                )
                registered = _registered(rec)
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
    _apply(rec, s, R, t)
    stats.update(alignment="levelled by the nadir views (no usable GPS): scale and heading arbitrary", nadir_views=used)
    return None, FRAME_ARBITRARY_UP, stats


def _round(value):
    if isinstance(value, float):
        return round(value, STATS_DECIMALS)
    if isinstance(value, dict):
        return {k: _round(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_round(v) for v in value]
    return value


def run_sfm(image_set: ImageSet, image_dir, work_dir, config, progress=None, rig: Rig | None = None) -> Sparse:
    """Features, matching, mapping and alignment of ``image_set``.

    Parameters
    ----------
    image_set
        The usable images (:func:`~rooftops.recon.images.scan_images`); their
        names are relative to ``image_dir``.
    image_dir
        The image folder.
    work_dir
        Folder for ``database.db`` (a stale one is removed) and the aligned
        COLMAP binary model ``model/``; created if needed.
    config
        :class:`~rooftops.config.ReconstructConfig` (``features``,
        ``matching``, ``mapping``, ``seed``).
    progress
        Optional :class:`~rooftops.segment.Progress` (``stage`` / ``done`` / ``fail``).
    rig
        Optional :class:`~rooftops.recon.rig.Rig` (:func:`~rooftops.recon.rig.resolve_rig`);
        used unless ``mapping.use_rig`` is false.

    Returns
    -------
    :class:`Sparse`.  ``stats`` holds: images_given, registered,
    registered_fraction, mean_reprojection_error_px, mean_track_length,
    points3d, mean_observations_per_image, keypoints_per_image_mean,
    matching_mode / matching_reason, pairs_matched, pairs_verified, mapper,
    models, cameras ({group: {model, params}}), frame, alignment,
    gps_residual_median_m / gps_residual_max_m (with GPS), nadir_tilt_deg,
    rig ({used, and with a rig: source, poses ("given" / "estimated"),
    refined, rigs, sensors, frames, images_in_frames, sensor_from_rig}),
    seconds ({features, matching, mapping, alignment, write}, and rig with
    a rig).

    Raises
    ------
    ReconstructError
        No model could be built, or it registers fewer than
        ``mapping.min_registered_fraction`` of the images (the message names
        the others).
    """
    progress = progress or _NoProgress()
    image_dir = Path(image_dir)
    work_dir = Path(work_dir)
    work_dir.mkdir(parents=True, exist_ok=True)
    names = image_set.names
    missing = [n for n in names if not (image_dir / n).is_file()]
    if missing:
        raise ReconstructError(f"{image_dir}: images of the image set not found there: {format_names(missing)}")
    database = work_dir / DATABASE_NAME
    seconds: dict[str, float] = {}
    stats: dict = {"images_given": len(names)}

    def step(name: str):
        progress.stage(name)
        return time.perf_counter()

    try:
        with _colmap_log_level(COLMAP_LOG_LEVEL):
            t0 = step("features")
            _reset_database(database)
            ext = _extract(database, image_dir, image_set, config)
            seconds["features"] = time.perf_counter() - t0
            kp = np.array([ext["keypoints"].get(n, 0) for n in names])
            stats.update(
                keypoints_per_image_mean=float(kp.mean()),
                images_without_features=[n for n, k in zip(names, kp) if k == 0],
                not_imported=sorted(set(names) - set(ext["imported"])),
                pose_priors=ext["pose_priors"],
            )
            progress.done(f"({len(ext['imported'])} images, {ext['cameras']} cameras, {kp.mean():.0f} features per image)")

            use_rig = rig is not None and bool(config.mapping.use_rig)
            rig_record: dict = {"used": False}
            if rig is not None:
                rig_record.update(rig.summary())
                if not use_rig:
                    rig_record["note"] = "mapping.use_rig is false"
            if use_rig and rig.poses_known:
                t0 = step("rig")
                _apply_rig(database, rig, work_dir)
                with pycolmap.Database.open(database) as db:
                    rig_record.update(used=True, database_frames=int(db.num_frames()))
                rig_record["refined"] = bool(config.mapping.refine_rig)
                seconds["rig"] = time.perf_counter() - t0
                progress.done(f"({rig.num_sensors} cameras, sensor poses given"
                              f"{', refined' if config.mapping.refine_rig else ', kept fixed'})")

            mode, why = choose_matching(image_set, config.matching)
            t0 = step(f"matching ({mode})")
            stats.update(matching_mode=mode, matching_reason=why)
            stats.update(_match(database, mode, config))
            seconds["matching"] = time.perf_counter() - t0
            progress.done(f"({stats['pairs_verified']} of {stats['pairs_matched']} pairs verified)")

            t0 = step("mapping")
            models, mapper = _map(database, image_dir, work_dir, names, config)
            seconds["mapping"] = time.perf_counter() - t0
            stats.update(mapper=mapper, models=len(models))
            if not models:
                raise ReconstructError(
                    f"{image_dir}: no model could be built from the {len(names)} images "
                    f"({stats['pairs_verified']} image pairs verified, "
                    f"{stats['keypoints_per_image_mean']:.0f} features per image): the images may not overlap "
                    f"or show too little texture; not registered: {format_names(names)}"
                )
            rec = max(models.values(), key=lambda r: (r.num_reg_images(), r.num_points3D()))
            registered = {im.name for im in _registered(rec)}
            unregistered = [n for n in names if n not in registered]
            fraction = len(registered) / len(names)
            progress.done(f"({len(registered)} of {len(names)} images registered, {rec.num_points3D()} points)")
            if use_rig and not rig.poses_known:
                t0 = step("rig (estimating the sensor poses)")
                rec, est = estimate_rig(rec, database, rig, work_dir, config)
                seconds["rig"] = time.perf_counter() - t0
                rig_record.update(est)
                if est["estimated"]:
                    rig_record.update(used=True, poses="estimated", refined=True)
                    registered = {im.name for im in _registered(rec)}
                    unregistered = [n for n in names if n not in registered]
                    fraction = len(registered) / len(names)
                    progress.done(f"(reprojection {est['reprojection_before_px']:.3f} -> {est['reprojection_after_px']:.3f} px)")
                else:
                    progress.done("(not applied)")
            if fraction < config.mapping.min_registered_fraction:
                raise ReconstructError(
                    f"{image_dir}: only {len(registered)} of {len(names)} images registered "
                    f"({fraction:.0%} < mapping.min_registered_fraction {config.mapping.min_registered_fraction:.0%}); "
                    f"not registered: {format_names(unregistered)}"
                )

            t0 = step("alignment")
            origin, frame, align_stats = align_reconstruction(rec, image_set, int(config.seed))
            seconds["alignment"] = time.perf_counter() - t0
            note = (
                f"(GPS residuals median {align_stats['gps_residual_median_m']:.2f} m)"
                if frame == FRAME_ENU
                else "(no GPS: z up, arbitrary scale)"
            )
            progress.done(note)

            t0 = step("writing the model")
            model_dir = work_dir / MODEL_NAME
            if model_dir.exists():
                shutil.rmtree(model_dir)
            model_dir.mkdir(parents=True)
            rec.write(model_dir)
            seconds["write"] = time.perf_counter() - t0
            progress.done()
    except BaseException:
        progress.fail()
        raise

    by_camera = {}
    groups = {im.name: im.camera for im in image_set.images}
    for im in _registered(rec):
        cam = rec.cameras[im.camera_id]
        by_camera.setdefault(groups[im.name], {"model": cam.model.name, "params": [float(p) for p in cam.params]})
    stats.update(
        registered=len(registered),
        registered_fraction=fraction,
        mean_reprojection_error_px=float(rec.compute_mean_reprojection_error()),
        mean_track_length=float(rec.compute_mean_track_length()),
        points3d=int(rec.num_points3D()),
        mean_observations_per_image=float(rec.compute_mean_observations_per_reg_image()),
        cameras=dict(sorted(by_camera.items())),
        rig={**rig_record, **(rig_stats(rec, [c["image_prefix"] for r in rig.configs for c in r["cameras"]])
                              if rig_record["used"] else {})},
        frame=frame,
        **align_stats,
        seconds=seconds,
    )
    return Sparse(reconstruction=rec, origin=origin, frame=frame, stats=_round(stats), unregistered=unregistered)
