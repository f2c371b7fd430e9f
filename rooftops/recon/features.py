"""Stage 2 of ``rooftops reconstruct``, first step: the images imported into
the COLMAP database one camera group at a time (``CameraMode.SINGLE`` per
group: every rig camera gets its own intrinsics, and the image ids follow the
sorted names), then SIFT on the CPU (``FeaturesConfig``).  The EXIF GPS
positions become WGS84 pose priors in the database, the EXIF focal lengths
focal priors.

pycolmap 4.2: ``extract_features(database_path, image_path, image_names,
camera_mode, reader_options, extraction_options, device)``; extracting
directly lets the worker threads decide the image ids, so
:func:`pycolmap.import_images` first makes them follow the names (it needs the
database file to exist: ``Database.open`` creates it).
"""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # noqa: F401  # isort: skip
import os
from pathlib import Path

import pycolmap

from rooftops.recon.colmap import colmap_threads
from rooftops.recon.images import ImageSet

#: SQLite side files of a stale database
DATABASE_SIDE_SUFFIXES = ("-wal", "-shm", "-journal")
#: camera model of every camera group (focal, principal point, one radial term)
CAMERA_MODEL = "SIMPLE_RADIAL"
#: SIFT runs on batches of about this share of the images, each followed by a
#: progress line (i/n images, ETA); extraction is per image, so the batches
#: give the same features as one call
PROGRESS_BATCHES = 10
#: ... of at least this many images per thread (the pool is set up per batch)
MIN_BATCH_PER_THREAD = 2


def reset_database(path: Path) -> None:
    for p in [path] + [path.with_name(path.name + s) for s in DATABASE_SIDE_SUFFIXES]:
        p.unlink(missing_ok=True)
    pycolmap.Database.open(path).close()  # import_images needs the file


def extract_features(database: Path, image_dir: Path, image_set: ImageSet, config, progress=None) -> dict:
    """Import the images (one camera per group) and extract SIFT features; stats.

    ``progress``: called with a line (``i/n images, elapsed, ETA``) after each
    batch of about 1/:data:`PROGRESS_BATCHES` of the images.
    """
    import time

    from rooftops.core.progress import eta_line

    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = CAMERA_MODEL
    groups = image_set.rig_groups()
    for names in groups.values():
        pycolmap.import_images(
            database, image_dir, camera_mode=pycolmap.CameraMode.SINGLE, image_names=names, options=reader
        )
    options = pycolmap.FeatureExtractionOptions()
    options.use_gpu = False
    options.num_threads = colmap_threads(config.features.num_threads)
    options.max_image_size = int(config.features.max_image_size)
    options.sift.max_num_features = int(config.features.max_num_features)
    names = image_set.names
    threads = max(1, options.num_threads if options.num_threads > 0 else (os.cpu_count() or 1))
    size = max(-(-len(names) // PROGRESS_BATCHES), MIN_BATCH_PER_THREAD * threads)
    started = time.perf_counter()
    for i in range(0, len(names), size):
        pycolmap.extract_features(
            database,
            image_dir,
            image_names=names[i:i + size],
            camera_mode=pycolmap.CameraMode.SINGLE,
            reader_options=reader,
            extraction_options=options,
            device=pycolmap.Device.cpu,
        )
        if progress is not None and i + size < len(names):
            progress(eta_line(i + size, len(names), started, "images"))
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
