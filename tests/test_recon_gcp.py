"""Ground control points end to end on the `gcp` synthetic preset: a flight
without GPS, images tagged EXIF orientation 6, five checkerboard markers on
the ground and their gcp_list.txt beside the images (OpenDroneMap's layout).

GCP-only: the sparse model lands in the GCP CRS within 2 x GSD; GPS + GCP:
the GCPs win and the GPS residuals after the GCP fit are reported; the
camera-level error of a wrong GPS block is named."""

import dataclasses
import json

import cv2  # noqa: F401  (before pycolmap)
import numpy as np
import pycolmap
import pytest

from rooftops.config import FeaturesConfig, GeoreferenceConfig, ImagesConfig, ReconstructConfig
from rooftops.core.geodesy import enu_to_wgs84
from rooftops.recon.gcp import align_to_gcps, find_gcp_file, read_gcp_file
from rooftops.recon.images import scan_images
from rooftops.recon.rig import resolve_rig
from rooftops.recon.sfm import run_sfm

#: SIFT features per image (the default doubles the matching time)
FEATURES = 2048


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    from rooftops.cli import main

    root = tmp_path_factory.mktemp("gcp_flight")
    assert main(["synth", "gcp", "-o", str(root / "data"), "--quiet"]) == 0
    data = root / "data"
    images = scan_images(data / "images", ImagesConfig())
    config = ReconstructConfig(features=FeaturesConfig(max_num_features=FEATURES))
    rig, _ = resolve_rig(images, data / "images", config.images)
    gcps = read_gcp_file(find_gcp_file(data / "images"))
    sparse = run_sfm(images, data / "images", root / "work", config, rig=rig, gcps=gcps)
    return data, images, gcps, root / "work", sparse


def _truth(data):
    record = json.loads((data / "dataset.json").read_text())
    o = record["origin"]
    origin = (o["latitude"], o["longitude"], o["altitude"])
    centres = {im["name"]: np.asarray(im["centre"], float) for im in record["images"]}
    return record, origin, centres


@pytest.mark.slow
def test_the_flight_has_no_gps_but_tags_and_gcps(flight):
    data, images, gcps, _, _ = flight
    assert images.gps_fraction == 0.0
    assert {im.orientation for im in images.images} == {6}
    assert find_gcp_file(data / "images") == data / "gcp_list.txt"  # the image folder's parent
    assert gcps.crs_name == "EPSG:32631" and len(gcps.points) == 5


@pytest.mark.slow
def test_gcp_only_flight_is_metric_and_in_the_gcp_crs(flight):
    data, images, gcps, _, sp = flight
    record, origin, centres = _truth(data)
    gsd = record["config"]["flight"]["gsd"]  # nadir GSD on the ground (m)
    g, st = sp.georeference, sp.stats
    print(f"\ngcp flight: {st['alignment']}, RMS {st['gcp_rms_m']} m, leave-one-out RMS {st['gcp_loo_rms_m']} m")
    assert g.method == "gcp" and g.crs == "EPSG:32631" and g.metric
    assert st["registered"] == len(images)
    # every GCP used, its residual and leave-one-out check residual reported, both within 2 x GSD
    table = {row["name"]: row for row in st["gcps"]}
    assert set(table) == set(gcps.points) and all(row["inlier"] for row in table.values())
    for row in table.values():
        assert row["observations"] >= 2 and row["reprojection_px"] < 2.0
        assert row["residual_m"] <= 2 * gsd and row["loo_m"] is not None and row["loo_m"] <= 2 * gsd
    assert st["gcp_rms_m"] <= 2 * gsd
    # the cameras in the CRS: within 2 x GSD of their true positions
    true = {n: g.from_wgs84(enu_to_wgs84(c, origin)) for n, c in centres.items()}
    errors = np.array([np.linalg.norm(im.projection_center() - true[im.name])
                       for im in sp.reconstruction.images.values() if im.has_pose])
    print(f"gcp flight: camera position errors median {np.median(errors):.3f} m, max {errors.max():.3f} m "
          f"(GSD {gsd} m)")
    assert errors.max() <= 2 * gsd


@pytest.mark.slow
def test_gps_and_gcps_the_gcps_win(flight):
    """The same model with GPS on every image (the true positions, 3 m
    datum offset in height): georeferenced by the GCPs, the GPS compared after
    the fit; a GPS position 20 m off is named as disagreeing."""
    data, images, gcps, work, sp = flight
    record, origin, centres = _truth(data)
    lla = {n: enu_to_wgs84(c, origin) + np.array([0.0, 0.0, 3.0]) for n, c in centres.items()}
    wrong = "nadir/0001.jpg"
    lla[wrong] = enu_to_wgs84(centres[wrong] + np.array([20.0, 0.0, 0.0]), origin)
    with_gps = dataclasses.replace(images, images=[dataclasses.replace(im, gps=tuple(lla[im.name]))
                                                   for im in images.images])
    rec = pycolmap.Reconstruction(work / "model")
    rec.transform(pycolmap.Sim3d(0.31, pycolmap.Rotation3d(np.array([0.2, -0.1, 0.7])), np.array([5.0, -3.0, 1.0])))
    g, st = align_to_gcps(rec, with_gps, gcps, GeoreferenceConfig(), seed=0)
    assert g.method == "gcp" and g.crs == "EPSG:32631"
    after = st["gps_after_gcp"]
    assert after["images"] == len(images) and after["residual_median_m"] < 0.2  # the datum offset removed
    assert [d["name"] for d in st["disagreeing"]] == [wrong] and st["disagreeing"][0]["residual_m"] > 15
