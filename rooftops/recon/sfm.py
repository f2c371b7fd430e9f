"""Stages 2 and 3 of ``rooftops reconstruct``: features, matching, mapping,
and the georeferenced sparse model (pycolmap 4.2, CPU).

:func:`run_sfm` takes the usable images of :func:`~rooftops.recon.images.scan_images`
and returns a :class:`Sparse` model:

1. **features** (:mod:`rooftops.recon.features`) into ``work_dir/database.db``.
   A rig (:mod:`rooftops.recon.rig`) whose sensor poses are known is applied
   to the database here (:func:`~rooftops.recon.mapping.apply_rig`): one frame
   per exposure holds its images, and mapping estimates one pose per frame with
   the sensors at their given poses (``mapping.refine_rig`` lets bundle
   adjustment refine them; ``mapping.use_rig: false`` ignores the rig).
2. **matching** (:mod:`rooftops.recon.matching`).
3. **mapping** (:mod:`rooftops.recon.mapping`) — incremental (or global) SfM;
   the model with the most registered images is kept.  A rig with unknown
   sensor poses is applied only now (:func:`~rooftops.recon.mapping.estimate_rig`).
4. **alignment** (:mod:`rooftops.recon.georeference`) — into a real CRS with
   GCPs or GPS (CRS minus an offset), levelled without.
5. the aligned model is written as a COLMAP binary model to ``work_dir/model``.
"""

from __future__ import annotations

import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # noqa: F401  # isort: skip
import numpy as np
import pycolmap

from rooftops.recon.colmap import colmap_log_level, registered_images
from rooftops.recon.features import extract_features, reset_database
from rooftops.core.georef import Georeference
from rooftops.recon.gcp import align_to_gcps
from rooftops.recon.georeference import align_reconstruction
from rooftops.recon.images import ImageSet, ReconstructError, format_names
from rooftops.recon.mapping import apply_rig, estimate_rig, map_images, rig_stats
from rooftops.recon.matching import choose_matching, match_images
from rooftops.recon.rig import Rig

#: database and model paths inside ``work_dir``
DATABASE_NAME = "database.db"
MODEL_NAME = "model"
#: decimals of the figures in ``Sparse.stats``
STATS_DECIMALS = 4


@dataclass
class Sparse:
    """The sparse model of :func:`run_sfm`.

    reconstruction : the registered cameras and 3D points in the model frame
                     of ``georeference`` (CRS coordinates minus an offset with
                     GCPs or GPS; z up, scale and heading arbitrary without)
    georeference   : :class:`~rooftops.core.georef.Georeference`
    stats          : figures of the run (see :func:`run_sfm`)
    unregistered   : names of the usable images that are not in the model
    """

    reconstruction: pycolmap.Reconstruction
    georeference: Georeference
    stats: dict = field(default_factory=dict)
    unregistered: list[str] = field(default_factory=list)


class _NoProgress:
    def stage(self, name: str):
        pass

    def done(self, note: str = ""):
        pass

    def fail(self):
        pass

    def note(self, message: str):
        pass


#: COLMAP messages below this level are hidden during :func:`run_sfm`
COLMAP_LOG_LEVEL = int(pycolmap.logging.WARNING)
#: and below this one with ``--quiet`` (COLMAP's W.../E... lines are its own; what stops a run is
#: reported by rooftops in one line)
COLMAP_QUIET_LOG_LEVEL = int(pycolmap.logging.FATAL)


def _round(value):
    if isinstance(value, float):
        return round(value, STATS_DECIMALS)
    if isinstance(value, dict):
        return {k: _round(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_round(v) for v in value]
    return value


def _place_disagreeing(rec, database, image_dir, work_dir, image_set, georef, config, align_stats):
    """:func:`~rooftops.recon.blocks.place_disagreeing`, then the GPS residuals
    of the repaired model; the images still disagreeing are those the repair
    could not place plus any now further than ``gps_accuracy_m``."""
    from rooftops.recon.blocks import place_disagreeing
    from rooftops.recon.georeference import gps_disagreement, residual_stats

    accuracy = float(config.georeference.gps_accuracy_m)
    gps_names, gps = image_set.gps_array()
    gps_model = dict(zip(gps_names, georef.from_wgs84(np.asarray(gps, np.float64).reshape(-1, 3))))
    before = {d["name"]: d for d in align_stats["disagreeing"]}
    rec, repair = place_disagreeing(rec, database, image_dir, work_dir, list(before), gps_model, config, accuracy,
                                    int(config.seed))
    ims = [im for im in registered_images(rec) if im.name in gps_model]
    names = [im.name for im in ims]
    res, bad = gps_disagreement(names, np.array([im.projection_center() for im in ims]).reshape(-1, 3),
                                np.array([gps_model[n] for n in names]).reshape(-1, 3), accuracy)
    still = bad + [before.get(n, {"name": n, "residual_m": None}) for n in repair["not_placed"]]
    out = {**align_stats, "repair": repair, "disagreeing": still, **residual_stats(res, "gps_residual"),
           "alignment": align_stats["alignment"] + f"; {len(repair['placed'])} disagreeing images re-mapped on "
                                                  f"their own and placed by their GPS"}
    return rec, out


def run_sfm(image_set: ImageSet, image_dir, work_dir, config, progress=None, rig: Rig | None = None,
            gcps=None) -> Sparse:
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
    gcps
        Optional :class:`~rooftops.recon.gcp.GcpFile`: ground control points
        (they override the GPS).

    Returns
    -------
    :class:`Sparse`.  ``stats`` holds: images_given, registered,
    registered_fraction, mean_reprojection_error_px, mean_track_length,
    points3d, mean_observations_per_image, keypoints_per_image_mean,
    matching_mode / matching_reason, pairs_matched, pairs_verified, mapper,
    models, cameras ({group: {model, params}}), georeference, alignment,
    gps_residual_median_m / gps_residual_max_m (with GPS), gcps / gcp_rms_m /
    gcp_loo_rms_m / gps_after_gcp (with GCPs), disagreeing, nadir_tilt_deg,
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
        with colmap_log_level(COLMAP_QUIET_LOG_LEVEL if getattr(progress, "quiet", False) else COLMAP_LOG_LEVEL):
            t0 = step("features")
            reset_database(database)
            ext = extract_features(database, image_dir, image_set, config, progress=progress.note)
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
                apply_rig(database, rig, work_dir)
                with pycolmap.Database.open(database) as db:
                    rig_record.update(used=True, database_frames=int(db.num_frames()))
                rig_record["refined"] = bool(config.mapping.refine_rig)
                seconds["rig"] = time.perf_counter() - t0
                progress.done(f"({rig.num_sensors} cameras, sensor poses given"
                              f"{', refined' if config.mapping.refine_rig else ', kept fixed'})")

            mode, why = choose_matching(image_set, config.matching)
            t0 = step(f"matching ({mode})")
            stats.update(matching_mode=mode, matching_reason=why)
            stats.update(match_images(database, mode, config))
            seconds["matching"] = time.perf_counter() - t0
            progress.done(f"({stats['pairs_verified']} of {stats['pairs_matched']} pairs verified)")

            t0 = step("mapping")
            models, mapper = map_images(database, image_dir, work_dir, names, config, progress=progress.note)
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
            registered = {im.name for im in registered_images(rec)}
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
                    registered = {im.name for im in registered_images(rec)}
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
            if gcps is not None:
                georef, align_stats = align_to_gcps(rec, image_set, gcps, config.georeference, int(config.seed))
            else:
                georef, align_stats = align_reconstruction(rec, image_set, config.georeference, int(config.seed))
            seconds["alignment"] = time.perf_counter() - t0
            note = {"gps": lambda: f"(GPS, {georef.crs}: residuals median {align_stats['gps_residual_median_m']:.2f} m)",
                    "gcp": lambda: f"(GCPs, {georef.crs}: RMS {align_stats['gcp_rms_m']:.3f} m)",
                    "scale": lambda: "(no GPS or GCPs: scaled as configured, position and heading arbitrary)",
                    "none": lambda: "(no GPS or GCPs: z up, scale and north unknown)"}[georef.method]()
            if align_stats.get("disagreeing"):
                note += f"; {len(align_stats['disagreeing'])} images disagree with their GPS"
            progress.done(note)
            if align_stats.get("disagreeing") and georef.method == "gps":
                t0 = step(f"re-mapping the {len(align_stats['disagreeing'])} images that disagree with their GPS")
                rec, align_stats = _place_disagreeing(rec, database, image_dir, work_dir, image_set, georef,
                                                      config, align_stats)
                seconds["re-mapping"] = time.perf_counter() - t0
                registered = {im.name for im in registered_images(rec)}
                unregistered = [n for n in names if n not in registered]
                fraction = len(registered) / len(names)
                r = align_stats["repair"]
                progress.done(f"({len(r['placed'])} of {len(r['tried'])} placed by their GPS; "
                              f"{len(align_stats['disagreeing'])} still disagree)")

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
    for im in registered_images(rec):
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
        georeference=georef.to_dict(),
        **align_stats,
        seconds=seconds,
    )
    return Sparse(reconstruction=rec, georeference=georef, stats=_round(stats), unregistered=unregistered)
