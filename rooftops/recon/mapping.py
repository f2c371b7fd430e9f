"""Stage 3 of ``rooftops reconstruct``: incremental (or global) mapping, and
the camera rig (:mod:`rooftops.recon.rig`) applied through COLMAP's own rig
configuration reader: before mapping when its sensor poses are known
(:func:`apply_rig`), after it when they are estimated from the registered
images (:func:`estimate_rig`).
"""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # noqa: F401  # isort: skip
import json
import shutil
import tempfile
from pathlib import Path

import pycolmap

from rooftops.recon.colmap import colmap_threads
from rooftops.recon.images import ReconstructError
from rooftops.recon.rig import RIG_CONFIG_NAME, Rig


#: the incremental mapper reports every this many registered images (and the last)
PROGRESS_EVERY = 10


def map_images(database: Path, image_dir: Path, work_dir: Path, names: list[str], config,
               progress=None) -> tuple[dict, str]:
    """{index: Reconstruction} of the mapper, and the mapper used.

    ``progress``: called with a line (``i/n images registered, elapsed, ETA``)
    every :data:`PROGRESS_EVERY` images the incremental mapper registers.
    """
    import time

    from rooftops.core.progress import eta_line

    seed = int(config.seed)
    threads = colmap_threads(config.features.num_threads)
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
            started, count = time.perf_counter(), [0]

            def registered():  # pycolmap's next_image_callback: one more image registered
                count[0] += 1
                if progress is not None and count[0] % PROGRESS_EVERY == 0:
                    progress(eta_line(min(count[0], len(names)), len(names), started, "images registered"))

            models = pycolmap.incremental_mapping(database, image_dir, out, options=options,
                                                  next_image_callback=registered)
            mapper = "incremental"
    finally:
        shutil.rmtree(out, ignore_errors=True)
    return dict(models), mapper


def apply_rig(database: Path, rig: Rig, work_dir: Path, reconstruction: pycolmap.Reconstruction | None = None) -> None:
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
        apply_rig(database, rig, work_dir, out)
    except ReconstructError as exc:
        return rec, {"estimated": False, "note": f"rig not applied: {exc}"}
    options = pycolmap.BundleAdjustmentOptions()
    options.refine_sensor_from_rig = True
    options.print_summary = False
    options.ceres.use_gpu = False
    options.ceres.solver_options.num_threads = colmap_threads(config.features.num_threads)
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
