"""Stage 2 of ``rooftops reconstruct``, second step: matching — spatial (GPS
neighbours) when most images have GPS, exhaustive for small sets, sequential
otherwise (``MatchingConfig``); COLMAP verifies every pair geometrically
(two-view RANSAC).  The spatial pairing reads the WGS84 pose priors from the
database.
"""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # noqa: F401  # isort: skip
from pathlib import Path

import pycolmap

from rooftops.recon.colmap import colmap_threads
from rooftops.recon.images import ImageSet

#: spatial matching is used when more than this share of the images has GPS
GPS_MAJORITY = 0.5
#: spatial matching: match at least this many nearest neighbours even beyond
#: ``spatial_max_distance`` (two exposures of a five-camera rig)
SPATIAL_MIN_NEIGHBORS = 10
#: spatial matching ignores the GPS altitude (consumer GNSS altitudes are poor)
SPATIAL_IGNORE_Z = True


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


def match_images(database: Path, mode: str, config) -> dict:
    matching = pycolmap.FeatureMatchingOptions()
    matching.use_gpu = False
    matching.num_threads = colmap_threads(config.features.num_threads)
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
