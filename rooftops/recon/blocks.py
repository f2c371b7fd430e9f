"""Stage 3 of ``rooftops reconstruct``, repair step: images that disagree with
their GPS put back where their GPS says (:func:`place_disagreeing`).

Repeated texture (rows of identical roofs, fields, car parks) and a gap in
overlap let the mapper glue a block of images one period away from where it
belongs: the matches inside the block are right, those that tie it to the
rest are wrong but geometrically consistent.  After the GPS fit such a block
is the set of images far from their GPS positions
(:func:`rooftops.recon.georeference.gps_disagreement`).  Here the block is

1. **split off**: its frames are de-registered from the model (their
   observations and the 3D points only they held go with them);
2. **mapped on its own** from the same database (the same matches, without
   the rest of the flight to mislead it);
3. **placed by its GPS**: the sub-model's own robust similarity to the GPS
   positions (:func:`~rooftops.recon.georeference.fit_to_gps`), then its
   frames and 3D points copied into the model (same database, so the same
   image, frame and keypoint ids).  A block on one flight line (two exposures
   of a rig: every camera of an exposure shares its GPS position) leaves the
   roll about the line open, and its few mixed views do not show which are
   nadir; its rotation is then the consensus of its images' attitudes in the
   model (:func:`~rooftops.recon.georeference.rotation_consensus`: a texture
   period shifts a block, it does not turn it), and its scale and shift a
   pair-sampled fit (:func:`~rooftops.recon.georeference.fit_with_rotation`).
   Before, such a block went back tilted by 22 degrees (the mean of its nadir and
   oblique views taken for down), or not at all (a zero scale guess when two
   of three cameras shared a position).

Images the sub-model cannot register, or that still disagree after their
block's fit, stay out and are returned; the pipeline refuses the model while
any remain.  A block too small to map (one exposure) cannot be repaired.  A
placed block is as good as its own GPS fit: it is not tied to the rest by a
bundle adjustment (tried: on a sparse four-exposure flight the adjustment let
the whole model drift, 0.7 -> 1.3 m at the block).
"""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # noqa: F401  # isort: skip
from pathlib import Path

import numpy as np
import pycolmap

from rooftops.recon.colmap import registered_images
from rooftops.recon.georeference import (
    ALIGN_MIN_IMAGES,
    ALIGN_MIN_INLIER_FRACTION,
    apply_similarity,
    collinear,
    fit_to_gps,
    fit_with_rotation,
    rotation_consensus,
)
from rooftops.recon.mapping import map_images

#: a block on one flight line takes its rotation from the model's (see
#: :func:`place_disagreeing`); its images must agree with it within this angle
BLOCK_ROTATION_TOLERANCE_DEG = 5.0


def _frames_of(rec: pycolmap.Reconstruction, names: set[str]) -> set[int]:
    """Frame ids (registered) of the images ``names`` of ``rec``."""
    return {int(im.frame_id) for im in registered_images(rec) if im.name in names}


def place_disagreeing(rec: pycolmap.Reconstruction, database: Path, image_dir: Path, work_dir: Path,
                      disagreeing: list[str], gps_model: dict, config, accuracy_m: float,
                      seed: int = 0) -> tuple[pycolmap.Reconstruction, dict]:
    """``rec`` with the frames of the ``disagreeing`` images mapped on their own
    and placed by their GPS; stats.

    Parameters
    ----------
    rec : the aligned model (changed in place and returned)
    database, image_dir, work_dir : as for :func:`~rooftops.recon.mapping.map_images`
    disagreeing : names of the images further than ``accuracy_m`` from their GPS position
    gps_model : {name: (3,) GPS position in the model frame} of the images with GPS
    config : :class:`~rooftops.config.ReconstructConfig`

    Returns
    -------
    rec, stats: {tried (images), blocks (sub-models mapped), placed (names),
    not_placed (names), block_residual_max_m}.
    """
    bad = set(disagreeing)
    frames = _frames_of(rec, bad)
    # the whole exposures move: every image of a frame of a disagreeing image
    block = sorted({im.name for im in registered_images(rec) if int(im.frame_id) in frames})
    stats: dict = {"tried": block, "blocks": 0, "placed": [], "not_placed": list(block)}
    # the block's orientations in the model: the glue is a shift by a texture
    # period, the matches inside the block and its attitude are right
    model_rotation = {im.name: im.cam_from_world().rotation.matrix() for im in registered_images(rec)
                      if im.name in block}
    for fid in frames:
        rec.deregister_frame(fid)
    models, _ = map_images(database, image_dir, work_dir, block, config)
    placed: set[str] = set()
    worst = 0.0
    for sub in sorted(models.values(), key=lambda r: -r.num_reg_images()):
        ims = [im for im in registered_images(sub) if im.name not in placed and im.name in gps_model]
        if len(ims) < ALIGN_MIN_IMAGES:
            continue
        src = np.array([im.projection_center() for im in ims])
        dst = np.array([gps_model[im.name] for im in ims])
        views = np.array([im.viewing_direction() for im in ims])
        if np.linalg.svd(dst - dst.mean(axis=0), compute_uv=False)[0] < accuracy_m:
            continue  # one exposure's GPS: no scale
        if collinear(dst) and all(im.name in model_rotation for im in ims):
            # one flight line (two exposures of a rig): the GPS leaves the roll
            # about it open, and the nadir views of a few mixed cameras cannot
            # be told from the obliques; the model's own attitude fixes it
            world_from_sub = np.array([model_rotation[im.name].T @ im.cam_from_world().rotation.matrix()
                                       for im in ims])
            R, agree = rotation_consensus(world_from_sub, BLOCK_ROTATION_TOLERANCE_DEG)
            s, t, inliers = fit_with_rotation(src, dst, R, accuracy_m)
            inliers &= agree
        else:
            s, R, t, inliers, _ = fit_to_gps(src, dst, views, accuracy_m, seed)
        if not np.isfinite(s) or inliers.sum() < ALIGN_MIN_INLIER_FRACTION * len(ims):
            continue
        apply_similarity(sub, s, R, t)
        stats["blocks"] += 1
        res = {im.name: float(np.linalg.norm(sub.images[im.image_id].projection_center() - gps_model[im.name]))
               for im in ims}
        good = {im.name for im, inlier in zip(ims, inliers) if inlier and res[im.name] <= accuracy_m}
        # a frame goes back whole, and only when all its images with GPS agree
        sub_frames = {}
        for im in registered_images(sub):
            sub_frames.setdefault(int(im.frame_id), []).append(im.name)
        moved_images = set()
        for fid, names in sub_frames.items():
            if fid in frames and all(n in good for n in names if n in res) and any(n in res for n in names):
                rec.frames[fid].rig_from_world = sub.frames[fid].rig_from_world
                rec.register_frame(fid)
                moved_images |= {sub.images[d.id].image_id for d in sub.frames[fid].data_ids
                                 if d.sensor_id.type == pycolmap.SensorType.CAMERA}
                placed |= set(names)
                worst = max([worst] + [res[n] for n in names if n in res])
        for p in sub.points3D.values():
            elements = [e for e in p.track.elements if e.image_id in moved_images]
            if len(elements) >= 2:
                rec.add_point3D(p.xyz, pycolmap.Track(elements), p.color)
    stats.update(placed=sorted(placed), not_placed=sorted(set(block) - placed), block_residual_max_m=worst)
    return rec, stats

