"""Stages 1-3 of ``rooftops reconstruct``: image intake, SfM and alignment.

- :func:`scan_images` on small folders written here (errors, skipped files);
- the geometry helpers (robust similarity, levelling) on exact numbers;
- :func:`run_sfm` on the synthetic ``tiny`` dataset against its ground truth
  (registration, reprojection error, camera centres and rotations), the
  alignment without GPS and with GPS on one flight line, and the error paths;
- the camera rig (:mod:`rooftops.recon.rig`): rig files checked against the
  images, the rig_config.json that comes with the images (the synthetic
  dataset's), the camera folders as a rig with
  unknown poses, and those poses estimated on the tiny model;
- :func:`run_sfm` on the real Brighton images, downscaled, and every stage of
  ``rooftops reconstruct`` on them.
"""

from __future__ import annotations

import dataclasses
import json
import shutil

import cv2  # isort: skip  # before pycolmap (project rule)
import numpy as np
import pycolmap
import pytest
from PIL import Image

from rooftops.config import (
    FeaturesConfig,
    ImagesConfig,
    MappingConfig,
    ReconstructConfig,
)
from rooftops.core.colmap_model import read_model
from rooftops.core.exif import write_jpeg
from rooftops.core.geodesy import enu_to_wgs84
from rooftops.recon import sfm
from rooftops.recon.images import ImageSet, ReconstructError, camera_group, scan_images
from rooftops.recon.rig import (
    resolve_rig,
    rig_from_file,
    rig_from_folders,
)
from rooftops.config import GeoreferenceConfig
from rooftops.core.georef import Georeference
from rooftops.recon.georeference import (
    align_reconstruction,
    down_direction,
    fit_to_gps,
    fit_with_rotation,
    level_transform,
    robust_similarity,
    rotation_consensus,
)
from rooftops.recon.georeference import fit_similarity as umeyama
from rooftops.recon.mapping import estimate_rig, rig_stats
from rooftops.recon.sfm import run_sfm

from .conftest import SHARED

BRIGHTON = SHARED / "data" / "brighton_uav" / "images"
#: SIFT features per image in the SfM tests (the default 8192 doubles the matching time)
TEST_FEATURES = 2048
#: Brighton images are downscaled to this longest side (px), with this many features
BRIGHTON_SIZE = 800
BRIGHTON_FEATURES = 1024
#: acceptance figures of the brief
TINY_MIN_REGISTERED = 0.95
TINY_MAX_REPROJ_PX = 1.0
TINY_MAX_CENTRE_FRACTION = 0.01  # of the flight altitude
TINY_MAX_ROTATION_DEG = 2.0
BRIGHTON_MIN_REGISTERED = 0.5
BRIGHTON_MAX_REPROJ_PX = 2.0
#: every stage on the Brighton images: the bars, and settings that keep the run short
BRIGHTON_ALL_MIN_REGISTERED = 0.9
BRIGHTON_ALL_MAX_REPROJ_PX = 1.0
BRIGHTON_ALL_MAX_GPS_MEDIAN_M = 2.0
BRIGHTON_ALL_MIN_FACES = 10_000
BRIGHTON_ALL_FACES = 60_000
BRIGHTON_ALL_SETTINGS = [f"features.max_num_features={BRIGHTON_FEATURES}", "mesh.poisson_depth=9",
                         f"mesh.target_faces={BRIGHTON_ALL_FACES}"]


def _config(features: int = TEST_FEATURES) -> ReconstructConfig:
    return ReconstructConfig(features=FeaturesConfig(max_num_features=features))


# --- stage 1: scan_images ------------------------------------------------------------


def _texture(seed: int, width: int = 320, height: int = 240) -> np.ndarray:
    """A random RGB image (h, w, 3) uint8, different for every seed."""
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (height // 8, width // 8, 3), dtype=np.uint8)
    return cv2.resize(small, (width, height), interpolation=cv2.INTER_NEAREST)


def _jpeg(path, seed: int, width: int = 320, height: int = 240, gps=None):
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_jpeg(path, _texture(seed, width, height), focal_mm=8.8, focal_35mm=24, gps=gps)


def test_scan_missing_and_empty_folders(tmp_path):
    with pytest.raises(ReconstructError, match="not found"):
        scan_images(tmp_path / "nope", ImagesConfig())
    (tmp_path / "empty").mkdir()
    with pytest.raises(ReconstructError, match="empty") as err:
        scan_images(tmp_path / "empty", ImagesConfig())
    assert "empty" in str(err.value) and str(tmp_path / "empty") in str(err.value)
    (tmp_path / "file.jpg").write_bytes(b"x")
    with pytest.raises(ReconstructError, match="not a folder"):
        scan_images(tmp_path / "file.jpg", ImagesConfig())


def test_scan_folder_of_non_images(tmp_path):
    d = tmp_path / "docs"
    d.mkdir()
    (d / "notes.txt").write_text("not an image")
    (d / "data.csv").write_text("a,b\n1,2\n")
    with pytest.raises(ReconstructError, match="no images found") as err:
        scan_images(d, ImagesConfig())
    assert "2 file(s)" in str(err.value)
    # a .jpg that is not a JPEG is examined, skipped, and then too few images remain
    (d / "fake.jpg").write_text("this is text, not a JPEG")
    with pytest.raises(ReconstructError, match="only 0 usable") as err:
        scan_images(d, ImagesConfig())
    assert "fake.jpg" in str(err.value) and "not a readable image" in str(err.value)


def test_scan_skips_corrupt_duplicate_small_and_odd_sized(tmp_path):
    d = tmp_path / "images"
    for i in range(4):
        _jpeg(d / f"IMG_{i:04d}.jpg", seed=i, gps=(52.0 + i * 1e-4, 4.35, 30.0))
    good = (d / "IMG_0000.jpg").read_bytes()
    (d / "IMG_0100.jpg").write_bytes(good[: len(good) // 2])  # truncated
    (d / "IMG_0101.jpg").write_bytes(bytes(good[:200]) + bytes(np.random.default_rng(0).integers(0, 256, 3000, dtype=np.uint8)))
    shutil.copy(d / "IMG_0001.jpg", d / "IMG_0200.jpg")  # duplicate
    _jpeg(d / "IMG_0300.jpg", seed=30, width=160, height=120)  # too small
    _jpeg(d / "IMG_0400.jpg", seed=40, width=400, height=300)  # other size than the group
    (d / "readme.txt").write_text("ignored")
    (d / "thumbs").mkdir()

    s = scan_images(d, ImagesConfig(min_size=200))
    assert s.names == [f"IMG_{i:04d}.jpg" for i in range(4)]
    reasons = dict(s.skipped)
    assert set(reasons) == {"IMG_0100.jpg", "IMG_0101.jpg", "IMG_0200.jpg", "IMG_0300.jpg", "IMG_0400.jpg"}
    assert "corrupt" in reasons["IMG_0100.jpg"]
    assert "corrupt" in reasons["IMG_0101.jpg"] or "not a readable" in reasons["IMG_0101.jpg"]
    assert reasons["IMG_0200.jpg"] == "duplicate of IMG_0001.jpg (identical file)"
    assert "too small" in reasons["IMG_0300.jpg"]
    assert "400x300" in reasons["IMG_0400.jpg"] and "320x240" in reasons["IMG_0400.jpg"]
    assert "readme.txt" not in reasons
    im = s.images[0]
    assert (im.width, im.height, im.camera, im.status) == (320, 240, "IMG", "ok")
    assert im.gps == pytest.approx((52.0, 4.35, 30.0), abs=1e-7)
    assert im.focal_mm == pytest.approx(8.8)
    assert s.gps_fraction == 1.0
    assert len(s.scanned) == 9


def test_scan_camera_groups_and_too_few(tmp_path):
    d = tmp_path / "rig"
    for cam in ("nadir", "left"):
        for i in range(2):
            _jpeg(d / cam / f"{i:04d}.jpg", seed=10 * len(cam) + i)
    # one group may have another size than the other
    _jpeg(d / "right" / "0000.jpg", seed=77, width=400, height=300)
    s = scan_images(d, ImagesConfig())
    assert s.rig_groups() == {
        "left": ["left/0000.jpg", "left/0001.jpg"],
        "nadir": ["nadir/0000.jpg", "nadir/0001.jpg"],
        "right": ["right/0000.jpg"],
    }
    assert s.gps_fraction == 0.0 and s.skipped == []
    assert [camera_group(n) for n in ("DJI_0018.JPG", "left0003.jpg", "0001.jpg", "photo.png", "a/b/c.jpg")] == [
        "DJI", "left", "default", "default", "a"
    ]
    few = tmp_path / "few"
    _jpeg(few / "a.jpg", seed=1)
    _jpeg(few / "b.jpg", seed=2)
    shutil.copy(few / "b.jpg", few / "c.jpg")
    with pytest.raises(ReconstructError, match="only 2 usable") as err:
        scan_images(few, ImagesConfig())
    assert str(few) in str(err.value) and "c.jpg: duplicate of b.jpg" in str(err.value)


# --- the camera rig --------------------------------------------------------------------

#: a forward oblique 45 deg from the nadir: cam_from_rig rotation [w, x, y, z] about x
OBLIQUE_WXYZ = [float(np.cos(np.pi / 8)), float(-np.sin(np.pi / 8)), 0.0, 0.0]


def _rig_folder(tmp_path, shared=True) -> ImageSet:
    d = tmp_path / "rig"
    for k, cam in enumerate(("nadir", "forward")):
        for i in range(3):
            _jpeg(d / cam / f"{i if shared else 10 * k + i:04d}.jpg", seed=10 * k + i)
    return scan_images(d, ImagesConfig())


def _write(path, data) -> str:
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return str(path)


def test_rig_file_is_checked(tmp_path):
    images = _rig_folder(tmp_path)
    good = [{"cameras": [{"image_prefix": "forward/", "cam_from_rig_rotation": OBLIQUE_WXYZ, "cam_from_rig_translation": [0, 0, 0]},
                         {"image_prefix": "nadir/", "ref_sensor": True}]}]
    rig = rig_from_file(_write(tmp_path / "good.json", good), images)
    assert rig.source == "file" and rig.poses_known and rig.num_sensors == 2
    assert rig.configs[0]["cameras"][0] == {"image_prefix": "nadir/", "ref_sensor": True}  # the reference first
    # COLMAP reads what the images stage writes
    _write(tmp_path / "again.json", rig.configs)
    (read,) = pycolmap.read_rig_config(tmp_path / "again.json")
    assert [c.image_prefix for c in read.cameras] == ["nadir/", "forward/"] and read.cameras[0].ref_sensor
    assert np.allclose(read.cameras[1].cam_from_rig.rotation.quat, OBLIQUE_WXYZ[1:] + OBLIQUE_WXYZ[:1])
    # poses may be left out: estimated after mapping
    assert not rig_from_file(_write(tmp_path / "nopose.json", [{"cameras": [{"image_prefix": "nadir/", "ref_sensor": True},
                                                                              {"image_prefix": "forward/"}]}]), images).poses_known

    forward = {"image_prefix": "forward/", "cam_from_rig_rotation": OBLIQUE_WXYZ, "cam_from_rig_translation": [0, 0, 0]}
    nadir = {"image_prefix": "nadir/", "ref_sensor": True}
    bad = {
        "missing.json": (None, "not found"),
        "syntax.json": ("[{cameras: ", "not valid JSON"),
        "object.json": ({"rigs": []}, "expected a list of rigs"),
        "no_ref.json": ([{"cameras": [forward, {"image_prefix": "nadir/"}]}], "exactly one camera must have"),
        "two_refs.json": ([{"cameras": [nadir, {"image_prefix": "forward/", "ref_sensor": True}]}], "found 2"),
        "ref_pose.json": ([{"cameras": [{**nadir, "cam_from_rig_rotation": [1, 0, 0, 0], "cam_from_rig_translation": [0, 0, 0]}, forward]}],
                          "reference sensor"),
        "not_unit.json": ([{"cameras": [nadir, {**forward, "cam_from_rig_rotation": [1, 1, 0, 0]}]}], "not a unit quaternion"),
        "short.json": ([{"cameras": [nadir, {**forward, "cam_from_rig_rotation": [1, 0, 0]}]}], "list of 4 numbers"),
        "half_pose.json": ([{"cameras": [nadir, {"image_prefix": "forward/", "cam_from_rig_rotation": OBLIQUE_WXYZ}]}], "give both"),
        "typo.json": ([{"cameras": [nadir, {**forward, "cam_from_rig_rotaton": [1, 0, 0, 0]}]}], "unknown key"),
        "no_images.json": ([{"cameras": [nadir, {**forward, "image_prefix": "oblique/"}]}], "no usable image name starts with 'oblique/'"),
        "nested.json": ([{"cameras": [nadir, {**forward, "image_prefix": "nadir/0"}]}], "is a prefix of"),
    }
    for name, (content, message) in bad.items():
        path = tmp_path / name
        if content is not None:
            _write(path, content)
        with pytest.raises(ReconstructError, match=message) as err:
            rig_from_file(path, images)
        assert str(path) in str(err.value), name
    # one rig camera is one camera group
    flat = tmp_path / "flat"
    for cam in ("left", "leftwing", "right"):
        for i in range(2):
            _jpeg(flat / f"{cam}_{i:04d}.jpg", seed=200 + 10 * len(cam) + i)
    path = _write(tmp_path / "groups.json", [{"cameras": [{"image_prefix": "left", "ref_sensor": True}, {"image_prefix": "right"}]}])
    with pytest.raises(ReconstructError, match="several camera groups") as err:
        rig_from_file(path, scan_images(flat, ImagesConfig()))
    assert path in str(err.value)
    # an exposure must be named alike under every camera
    unshared = _rig_folder(tmp_path / "unshared", shared=False)
    with pytest.raises(ReconstructError, match="share a name") as err:
        rig_from_file(tmp_path / "good.json", unshared)
    assert str(tmp_path / "good.json") in str(err.value)


def test_rig_from_folders(tmp_path):
    images = _rig_folder(tmp_path)
    rig, why = rig_from_folders(images)
    assert rig is not None and not rig.poses_known and rig.source == "folders"
    # the group with the most images is the reference (ties: the first by name)
    assert rig.configs == [{"cameras": [{"image_prefix": "forward/", "ref_sensor": True}, {"image_prefix": "nadir/"}]}]
    # flat names: the file-name prefixes, with their separator
    flat = tmp_path / "flat"
    for cam in ("left", "right"):
        for i in range(2):
            _jpeg(flat / f"{cam}_{i:04d}.jpg", seed=100 + 10 * len(cam) + i)
    rig, _ = rig_from_folders(scan_images(flat, ImagesConfig()))
    assert [c["image_prefix"] for c in rig.configs[0]["cameras"]] == ["left_", "right_"]
    # exposures not named alike (separate flights, say): no rig
    rig, why = rig_from_folders(_rig_folder(tmp_path / "unshared", shared=False))
    assert rig is None and "share a name" in why
    # off by default
    assert resolve_rig(images, images.root, ImagesConfig())[0] is None
    assert resolve_rig(images, images.root, ImagesConfig(folder_rig=True))[0].source == "folders"


def test_rig_of_the_synthetic_dataset(tiny):
    images = scan_images(tiny / "images", ImagesConfig())
    rig, note = resolve_rig(images, tiny / "images", ImagesConfig())
    assert rig.source == "file" and rig.poses_known and "rig_config.json of the image folder" in note
    truth = pycolmap.Reconstruction(tiny / "gt" / "sparse")
    (true_rig,) = [r for r in truth.rigs.values() if r.num_sensors() > 1]
    folder = {im.camera_id: im.name.split("/")[0] + "/" for im in truth.images.values()}
    cams = {c["image_prefix"]: c for c in rig.configs[0]["cameras"]}
    assert len(cams) == 5 and cams[folder[true_rig.ref_sensor_id.id]] == {"image_prefix": "nadir/", "ref_sensor": True}
    for sensor, pose in true_rig.non_ref_sensors.items():
        c = cams[folder[sensor.id]]
        x, y, z, w = pose.rotation.quat
        assert np.allclose(c["cam_from_rig_rotation"], [w, x, y, z], atol=1e-12)
        assert np.allclose(c["cam_from_rig_translation"], pose.translation, atol=1e-12)
    # the dataset folder itself as the image folder: its names start with images/
    whole = scan_images(tiny, ImagesConfig())
    rig, _ = resolve_rig(whole, tiny, ImagesConfig())
    assert sorted(c["image_prefix"] for c in rig.configs[0]["cameras"]) == [f"images/{c}/" for c in ("backward", "forward", "left", "nadir", "right")]
    # one camera folder only: no rig
    assert resolve_rig(scan_images(tiny / "images" / "nadir", ImagesConfig()), tiny / "images" / "nadir", ImagesConfig())[0] is None
    # a rig file wins over the dataset's
    path = _write(tiny.parent / "mine.json", [{"cameras": [{"image_prefix": "nadir/", "ref_sensor": True}, {"image_prefix": "left/"}]}])
    given = resolve_rig(images, tiny / "images", ImagesConfig(rig=path))[0]
    assert given.source == "file" and given.origin == str(tiny.parent.joinpath("mine.json").resolve())


# --- geometry helpers ------------------------------------------------------------------


def _random_rotation(rng) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def test_robust_similarity_rejects_outliers():
    rng = np.random.default_rng(3)
    src = rng.normal(size=(40, 3)) * [30.0, 20.0, 1.0]
    R = _random_rotation(rng)
    dst = 2.5 * src @ R.T + [100.0, -50.0, 30.0] + rng.normal(scale=0.05, size=src.shape)
    dst[:6] += rng.normal(scale=40.0, size=(6, 3))  # six wild GPS fixes
    s, R1, _, inliers = robust_similarity(src, dst, threshold=1.0, seed=0)
    assert s == pytest.approx(2.5, rel=1e-3)
    assert np.abs(R1 - R).max() < 1e-3
    assert not inliers[:6].any() and inliers[6:].all()
    # deterministic
    assert robust_similarity(src, dst, threshold=1.0, seed=0)[0] == s
    # batched Umeyama = one at a time
    sb, Rb, _ = umeyama(np.stack([src, src[::-1]]), np.stack([dst, dst[::-1]]))
    assert np.allclose(sb[0], sb[1]) and np.allclose(Rb[0], Rb[1])


def test_one_line_fit_with_cameras_sharing_a_gps_position():
    """Two exposures of a rig, three cameras registered: two share one GPS
    position.  The scale guess is not zero (a median distance from the median
    point was), and a known rotation with a pair-sampled fit keeps the
    majority and names the camera glued 20 m off."""
    rng = np.random.default_rng(5)
    R = _random_rotation(rng)
    dst = np.array([[0.0, -12.6, 32.0], [0.0, -12.6, 32.0], [0.0, 12.6, 32.0]])
    src = (dst - [1.0, 2.0, 3.0]) @ R / 4.0  # dst = 4 R src + (1, 2, 3)
    views = np.array([[0.0, 0.0, -1.0], [0.7071, 0.0, -0.7071], [0.0, 0.0, -1.0]]) @ R
    s, R1, t, inliers, how = fit_to_gps(src, dst, views, 5.0)
    assert "one line" in how and s == pytest.approx(4.0, rel=0.05) and inliers.all()
    s, t, inliers = fit_with_rotation(src, dst, R, 5.0)
    assert s == pytest.approx(4.0) and np.allclose(t, [1.0, 2.0, 3.0]) and inliers.all()
    glued = src.copy()
    glued[1] += np.array([20.0, 0.0, 0.0]) @ R / 4.0
    s, t, inliers = fit_with_rotation(np.vstack([glued, src[2:] + 0.01]), np.vstack([dst, dst[2:]]), R, 5.0)
    assert s == pytest.approx(4.0, rel=0.01) and inliers.tolist() == [True, False, True, True]
    assert np.isnan(fit_with_rotation(src[:2], dst[:2], R, 5.0)[0])  # one GPS position: no scale
    # the consensus rotation: the turned one is left out
    turned = np.array([R, R @ _random_rotation(rng), R, R])
    mean, agree = rotation_consensus(turned, 5.0)
    assert agree.tolist() == [True, False, True, True] and np.allclose(mean, R)


def test_levelling_turns_the_nadir_views_down():
    rng = np.random.default_rng(5)
    down = np.array([0.0, 0.0, -1.0])
    tilt = np.radians(45.0)
    obliques = np.array([[np.sin(tilt) * np.cos(a), np.sin(tilt) * np.sin(a), -np.cos(tilt)] for a in np.arange(4) * np.pi / 2])
    views = np.vstack([np.tile(down, (6, 1)), np.tile(obliques, (6, 1))])  # (30, 3): 6 nadir + 24 obliques
    centres = rng.normal(size=(30, 3)) * [20.0, 20.0, 0.1] + [0.0, 0.0, 30.0]
    points = rng.normal(size=(200, 3)) * [20.0, 20.0, 1.0]
    R = _random_rotation(rng)
    d, used = down_direction(views @ R.T)
    assert used == 6 and np.allclose(d, R @ down)
    s, R1, t, _ = level_transform(centres @ R.T, views @ R.T, points @ R.T)
    assert s == 1.0
    assert np.allclose(R1 @ (R @ down), down)
    levelled = points @ R.T @ R1.T + t
    assert np.median(levelled[:, 2]) == pytest.approx(0.0, abs=1e-9)
    assert (centres @ R.T @ R1.T + t)[:, 2].min() > 25.0  # cameras above the ground


# --- stages 2-3 on the synthetic tiny dataset -----------------------------------------


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    from rooftops.cli import main

    root = tmp_path_factory.mktemp("recon_tiny")
    assert main(["synth", "tiny", "-o", str(root / "data"), "--quiet"]) == 0
    return root / "data"


@pytest.fixture(scope="module")
def tiny_sparse(tiny, tmp_path_factory):
    work = tmp_path_factory.mktemp("recon_tiny_work")
    images = scan_images(tiny / "images", ImagesConfig())
    return images, work, run_sfm(images, tiny / "images", work, _config())


def _true_centres(tiny, georef: Georeference) -> dict[str, np.ndarray]:
    """{name: true camera centre (3,)} in the model frame of ``georef``."""
    record = json.loads((tiny / "dataset.json").read_text())
    o = record["origin"]
    centres = np.array([im["centre"] for im in record["images"]])
    model = georef.from_wgs84(enu_to_wgs84(centres, (o["latitude"], o["longitude"], o["altitude"])))
    return dict(zip((im["name"] for im in record["images"]), model))


def _centre_errors(rec: pycolmap.Reconstruction, true: dict) -> np.ndarray:
    return np.array([np.linalg.norm(im.projection_center() - true[im.name]) for im in rec.images.values() if im.has_pose])


@pytest.mark.slow
def test_tiny_sfm_matches_ground_truth(tiny, tiny_sparse):
    images, work, sp = tiny_sparse
    st = sp.stats
    record = json.loads((tiny / "dataset.json").read_text())
    altitude = record["flight"]["altitude"]
    print(f"\ntiny: {json.dumps({k: v for k, v in st.items() if k != 'cameras'})}")
    # the site's UTM zone (Delft: 31N), the offset the median camera position rounded to 100 m
    assert sp.georeference.method == "gps" and sp.georeference.crs == "EPSG:32631"
    assert st["georeference"] == sp.georeference.to_dict() and st["disagreeing"] == []
    assert sp.georeference.offset[2] == 0 and np.all(sp.georeference.offset % 100 == 0)
    assert st["images_given"] == len(images) == len(record["images"])
    assert st["registered_fraction"] >= TINY_MIN_REGISTERED
    assert st["registered"] == len(images) - len(sp.unregistered)
    assert st["mean_reprojection_error_px"] <= TINY_MAX_REPROJ_PX
    assert st["matching_mode"] == "spatial" and st["pose_priors"] == len(images)
    assert set(st["cameras"]) == {"nadir", "forward", "backward", "left", "right"}
    assert set(st["seconds"]) == {"features", "matching", "mapping", "alignment", "write"}
    gps = np.array([im.gps for im in images.images])
    model_gps = sp.georeference.from_wgs84(gps)
    assert np.abs(np.median(model_gps[:, :2], axis=0)).max() <= 50.0  # small model coordinates

    errors = _centre_errors(sp.reconstruction, _true_centres(tiny, sp.georeference))
    print(f"tiny: centre errors median {np.median(errors):.3f} m, max {errors.max():.3f} m (altitude {altitude:.1f} m)")
    assert errors.max() <= TINY_MAX_CENTRE_FRACTION * altitude
    assert st["gps_residual_max_m"] <= TINY_MAX_CENTRE_FRACTION * altitude

    truth = {name: pose for _, _, name, pose in read_model(tiny / "gt" / "sparse").images}
    angles = []
    for im in sp.reconstruction.images.values():
        if im.has_pose:
            R = np.asarray(im.cam_from_world().rotation.matrix())
            cos = (np.trace(R.T @ truth[im.name].R) - 1.0) / 2.0
            angles.append(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    print(f"tiny: rotation errors median {np.median(angles):.3f} deg, max {np.max(angles):.3f} deg")
    assert np.max(angles) <= TINY_MAX_ROTATION_DEG

    # the aligned model on disk, and the database
    again = pycolmap.Reconstruction(work / "model")
    assert again.num_reg_images() == st["registered"] and again.num_points3D() == st["points3d"]
    assert _centre_errors(again, _true_centres(tiny, sp.georeference)).max() <= TINY_MAX_CENTRE_FRACTION * altitude
    assert (work / "database.db").is_file()
    assert not list(work.glob(".mapper-*"))


def _without_gps(images: ImageSet, keep=lambda name: False) -> ImageSet:
    infos = [im if keep(im.name) else dataclasses.replace(im, gps=None) for im in images.images]
    return dataclasses.replace(images, images=infos)


def _scrambled(work, seed: int) -> pycolmap.Reconstruction:
    """The tiny model moved by a random similarity."""
    rec = pycolmap.Reconstruction(work / "model")
    rng = np.random.default_rng(seed)
    rec.transform(pycolmap.Sim3d(0.37, pycolmap.Rotation3d(_random_rotation(rng)), rng.normal(size=3) * 50.0))
    return rec


@pytest.mark.slow
def test_tiny_alignment_without_gps_and_on_one_line(tiny, tiny_sparse):
    images, work, _ = tiny_sparse
    record = json.loads((tiny / "dataset.json").read_text())
    altitude = record["flight"]["altitude"]

    # no GPS: z up (the nadir camera looks straight down), scale arbitrary
    rec = _scrambled(work, 1)
    georef, stats = align_reconstruction(rec, _without_gps(images), GeoreferenceConfig(), seed=0)
    assert georef.method == "none" and not georef.metric and "scale and north unknown" in stats["alignment"]
    nadir = [im for im in rec.images.values() if im.has_pose and im.name.startswith("nadir/")]
    for im in nadir:
        assert np.degrees(np.arccos(-im.viewing_direction()[2])) < 1.0
    points = np.array([p.xyz for p in rec.points3D.values()])
    assert np.median(points[:, 2]) == pytest.approx(0.0, abs=1e-6)
    assert all(im.projection_center()[2] > 0 for im in nadir)

    # GPS on one flight line only (collinear positions): the nadir views fix the roll
    line0 = {im["name"] for im in record["images"] if im["line"] == 0}
    rec = _scrambled(work, 2)
    georef, stats = align_reconstruction(rec, _without_gps(images, keep=lambda n: n in line0), GeoreferenceConfig(),
                                         seed=0)
    assert georef.method == "gps" and "one line" in stats["alignment"]
    errors = _centre_errors(rec, _true_centres(tiny, georef))
    assert errors.max() <= TINY_MAX_CENTRE_FRACTION * altitude

    # no GPS, a known scale: metric, levelled, no CRS
    rec = _scrambled(work, 3)
    ref = pycolmap.Reconstruction(work / "model")
    georef, stats = align_reconstruction(rec, _without_gps(images), GeoreferenceConfig(scale=2.0 / 0.37), seed=0)
    assert georef.method == "scale" and georef.metric and georef.crs is None
    ids = sorted(i for i, im in ref.images.items() if im.has_pose)[:2]
    d_ref = np.linalg.norm(ref.images[ids[0]].projection_center() - ref.images[ids[1]].projection_center())
    d_new = np.linalg.norm(rec.images[ids[0]].projection_center() - rec.images[ids[1]].projection_center())
    assert d_new == pytest.approx(2.0 * d_ref, rel=1e-6)


@pytest.mark.slow
def test_tiny_block_glued_in_the_wrong_place_is_refused(tiny, tiny_sparse):
    """A model in which a block of exposures sits one texture period (74.6 m)
    from where it belongs, as repeated texture glues it: the GPS fit keeps the
    majority, and every image of the block is named as disagreeing."""
    images, work, _ = tiny_sparse
    rec = pycolmap.Reconstruction(work / "model")
    frames = sorted(fid for fid, f in rec.frames.items() if f.has_pose())
    moved_frames = set(frames[: max(1, len(frames) // 4)])
    moved = set()
    for fid in moved_frames:
        frame = rec.frames[fid]
        shift = pycolmap.Rigid3d(pycolmap.Rotation3d(), [74.6, 0.0, 0.0])  # world shift of the rig
        frame.rig_from_world = frame.rig_from_world * shift.inverse()
        moved |= {rec.images[d.id].name for d in frame.data_ids if d.sensor_id.type == pycolmap.SensorType.CAMERA}
    georef, stats = align_reconstruction(rec, images, GeoreferenceConfig(), seed=0)
    assert georef.method == "gps"
    named = {d["name"] for d in stats["disagreeing"]}
    assert named == moved
    assert all(d["residual_m"] > 50 for d in stats["disagreeing"])


@pytest.mark.slow
def test_tiny_rig_poses_estimated(tiny, tiny_sparse, tmp_path):
    """A rig with unknown sensor poses, applied to the tiny model mapped without
    it: the poses are estimated close to the truth, frames hold five images."""
    images, work, sp = tiny_sparse
    rig, _ = rig_from_folders(images)
    assert rig is not None and not rig.poses_known
    shutil.copy(work / "database.db", tmp_path / "database.db")
    rec, st = estimate_rig(sp.reconstruction, tmp_path / "database.db", rig, tmp_path, _config())
    assert st["estimated"] and st["reprojection_after_px"] <= TINY_MAX_REPROJ_PX
    frames = [f for f in rec.frames.values() if f.has_pose()]
    assert len(frames) == 4 and all(len(list(f.data_ids)) == 5 for f in frames)
    stats = rig_stats(rec, [c["image_prefix"] for c in rig.configs[0]["cameras"]])
    assert stats["rigs"] == 1 and stats["sensors"] == 5 and stats["frames"] == 4 and stats["images_in_frames"] == 20
    # the estimated sensor rotations against the truth (relative to the reference camera)
    truth = pycolmap.Reconstruction(tiny / "gt" / "sparse")
    true_r = {im.name.split("/")[0] + "/": im.cam_from_world().rotation.matrix() for im in truth.images.values() if im.name.endswith("0000.jpg")}
    ref = rig.configs[0]["cameras"][0]["image_prefix"]
    for prefix, pose in stats["sensor_from_rig"].items():
        if pose == "reference":
            assert prefix == ref
            continue
        R = pycolmap.Rotation3d(np.roll(pose["rotation_wxyz"], -1)).matrix()
        expected = true_r[prefix] @ true_r[ref].T
        angle = np.degrees(np.arccos(np.clip((np.trace(R.T @ expected) - 1) / 2, -1, 1)))
        assert angle < 0.5, (prefix, angle)
    assert sp.reconstruction.num_reg_images() == len(images)  # the input model is left as it was
    assert all(len(list(f.data_ids)) == 1 for f in sp.reconstruction.frames.values())


def test_run_sfm_errors(tmp_path, monkeypatch):
    """The error paths of run_sfm, with the COLMAP steps replaced."""
    d = tmp_path / "images"
    for i in range(4):
        _jpeg(d / f"IMG_{i:04d}.jpg", seed=i)
    images = scan_images(d, ImagesConfig())
    monkeypatch.setattr(sfm, "extract_features", lambda *a, **k: {"imported": images.names, "keypoints": {}, "cameras": 1, "pose_priors": 0})
    monkeypatch.setattr(sfm, "match_images", lambda *a: {"pairs_matched": 6, "pairs_verified": 0, "inlier_matches": 0})
    monkeypatch.setattr(sfm, "map_images", lambda *a, **k: ({}, "incremental"))
    with pytest.raises(ReconstructError, match="no model could be built") as err:
        run_sfm(images, d, tmp_path / "work", _config())
    assert "IMG_0003.jpg" in str(err.value)

    # a model with one image of four: below min_registered_fraction
    rec = pycolmap.Reconstruction()
    rec.add_camera_with_trivial_rig(pycolmap.Camera(camera_id=1, model="SIMPLE_PINHOLE", width=320, height=240, params=[300.0, 160.0, 120.0]))
    rec.add_image_with_trivial_frame(pycolmap.Image(name="IMG_0002.jpg", camera_id=1, image_id=1), pycolmap.Rigid3d())
    monkeypatch.setattr(sfm, "map_images", lambda *a, **k: ({0: rec}, "incremental"))
    config = dataclasses.replace(_config(), mapping=MappingConfig(min_registered_fraction=0.5))
    with pytest.raises(ReconstructError, match="only 1 of 4 images registered") as err:
        run_sfm(images, d, tmp_path / "work", config)
    message = str(err.value)
    assert all(n in message for n in ("IMG_0000.jpg", "IMG_0001.jpg", "IMG_0003.jpg")) and "IMG_0002.jpg" not in message.split("not registered:")[1]

    # names not under image_dir
    with pytest.raises(ReconstructError, match="not found there"):
        run_sfm(images, tmp_path, tmp_path / "work", _config())


# --- stages 2-3 on real images (Brighton, DJI Phantom 3) -------------------------------


@pytest.fixture(scope="module")
def brighton(tmp_path_factory):
    if not BRIGHTON.is_dir():
        pytest.skip(f"{BRIGHTON} not available (the Brighton DJI images live in ../shared beside the repository)")
    out = tmp_path_factory.mktemp("brighton") / "images"
    out.mkdir()
    for path in sorted(BRIGHTON.glob("*.JPG")):
        with Image.open(path) as im:
            exif = im.info["exif"]
            im.thumbnail((BRIGHTON_SIZE, BRIGHTON_SIZE), Image.LANCZOS)
            im.save(out / path.name, quality=92, exif=exif)
    return out


@pytest.mark.slow
def test_brighton_sfm(brighton, tmp_path):
    images = scan_images(brighton, ImagesConfig())
    assert len(images) == 18 and images.gps_fraction == 1.0
    sp = run_sfm(images, brighton, tmp_path / "work", _config(BRIGHTON_FEATURES))
    st = sp.stats
    print(
        f"\nbrighton: {st['registered']}/{st['images_given']} registered ({st['registered_fraction']:.0%}), "
        f"reprojection {st['mean_reprojection_error_px']:.3f} px, GPS residuals median "
        f"{st.get('gps_residual_median_m')} m max {st.get('gps_residual_max_m')} m, seconds {st['seconds']}"
    )
    assert st["registered_fraction"] >= BRIGHTON_MIN_REGISTERED
    assert st["mean_reprojection_error_px"] <= BRIGHTON_MAX_REPROJ_PX
    assert sp.georeference.method == "gps" and sp.georeference.crs == "EPSG:32615"  # Brighton Beach, Duluth MN (-92.0°): UTM 15N
    assert sp.stats["disagreeing"] == []
    # the ground lies below the cameras: z is up
    points = np.array([p.xyz for p in sp.reconstruction.points3D.values()])
    centres = np.array([im.projection_center() for im in sp.reconstruction.images.values() if im.has_pose])
    assert np.median(points[:, 2]) < centres[:, 2].min()


@pytest.mark.slow
def test_brighton_every_stage(brighton, tmp_path):
    """``rooftops reconstruct`` on the downscaled Brighton images: images ->
    sparse -> dense -> mesh -> report."""
    from rooftops.cli import main
    from rooftops.recon.report import _fmt

    run = tmp_path / "run"
    sets = [x for s in BRIGHTON_ALL_SETTINGS for x in ("--set", s)]
    assert main(["reconstruct", str(brighton), "-o", str(run), "--quiet", *sets]) == 0
    report = json.loads((run / "reconstruction.json").read_text())
    s = report["sparse"]
    seconds = {k: v["seconds"] for k, v in report["stages"].items()}
    print(f"\nbrighton, every stage: {s['registered']}/{s['images_given']} registered, reprojection "
          f"{s['mean_reprojection_error_px']:.3f} px, GPS residuals median {s.get('gps_residual_median_m')} m, "
          f"{report['stages']['mesh']['stats']['faces']} faces, seconds {seconds}")
    assert s["images_given"] == s["images_usable"] == 18
    assert s["registered_fraction"] >= BRIGHTON_ALL_MIN_REGISTERED
    assert s["mean_reprojection_error_px"] <= BRIGHTON_ALL_MAX_REPROJ_PX
    g = report["georeference"]
    assert g["method"] == "gps" and g["crs"] == "EPSG:32615" and "disagreeing" in g and not g["disagreeing"]
    assert report["status"] == "ok"
    from rooftops.core.plyio import read_ply
    assert Georeference.from_ply_comments(read_ply(run / "mesh" / "mesh.ply").comments).to_dict() == {
        k: g[k] for k in ("method", "crs", "offset", "vertical")}
    assert s["gps_residual_median_m"] < BRIGHTON_ALL_MAX_GPS_MEDIAN_M
    assert s["rig"]["used"] is False  # one camera: no rig
    mesh = report["stages"]["mesh"]["stats"]
    assert BRIGHTON_ALL_MIN_FACES <= mesh["faces"] <= BRIGHTON_ALL_FACES and mesh["vertices"] > 0
    assert report["stages"]["dense"]["stats"]["views"] == s["registered"]
    assert (run / "mesh" / "mesh.ply").is_file() and (run / "mesh" / "mesh.obj").is_file()
    assert "truth" not in report  # real images: no ground truth
    md = (run / "reconstruction.md").read_text()
    assert f"| {s['registered']} ({_fmt(100 * s['registered_fraction'], ' %')}) |" in md
    assert f"| {_fmt(s['mean_reprojection_error_px'], ' px')} |" in md
    # a park without a house: no building tile; its raised candidates (green crowns, 34-78 m²) are vegetation
    assert read_ply(run / "mesh" / "mesh.ply").vertex_colours is not None
    # (as the workflow runs it: with the dense points, the slope-aware ground of the cloth simulation filter)
    assert main(["tiles", str(run / "mesh" / "mesh.ply"), "--points", str(run / "mesh" / "fused.ply"),
                 "-o", str(tmp_path / "tiles"), "--quiet"]) == 0
    tiles = json.loads((tmp_path / "tiles" / "tiles.json").read_text())
    print(f"brighton tiles: {len(tiles['tiles'])}, rejected {tiles['rejected']}, raised faces {tiles['stats']['raised_faces']}")
    assert tiles["tiles"] == [] and all(r["reason"].startswith("vegetation") for r in tiles["rejected"])
    # the ground filter alone keeps the raised terrain down: fewer raised faces than the flat-window opening leaves
    assert main(["tiles", str(run / "mesh" / "mesh.ply"), "-o", str(tmp_path / "opening"), "--quiet",
                 "--set", "ground=opening"]) == 0
    opening = json.loads((tmp_path / "opening" / "tiles.json").read_text())
    assert tiles["stats"]["raised_faces"] < opening["stats"]["raised_faces"]


def test_choose_matching():
    from rooftops.config import MatchingConfig
    from rooftops.recon.images import ImageInfo
    from rooftops.recon.matching import choose_matching

    def image_set(n, with_gps):
        infos = [ImageInfo(f"{i:04d}.jpg", path=None, gps=(52.0, 4.0, 30.0) if i < with_gps else None) for i in range(n)]
        return ImageSet(root=None, images=infos)

    assert choose_matching(image_set(10, 10), MatchingConfig())[0] == "spatial"
    assert choose_matching(image_set(10, 5), MatchingConfig())[0] == "exhaustive"  # half is not most
    assert choose_matching(image_set(61, 0), MatchingConfig())[0] == "sequential"
    mode, why = choose_matching(image_set(10, 0), MatchingConfig(mode="spatial"))
    assert mode == "exhaustive" and "no GPS" in why
    assert choose_matching(image_set(10, 10), MatchingConfig(mode="sequential"))[0] == "sequential"
    assert choose_matching(image_set(100, 100), MatchingConfig(mode="exhaustive"))[0] == "exhaustive"


@pytest.mark.slow
def test_tiny_block_glued_in_the_wrong_place_is_placed_by_its_gps(tiny, tiny_sparse, tmp_path):
    """A block of two exposures (nadir and left cameras) glued 74.6 m east: it
    is split off, mapped on its own from the same database and placed by its
    GPS; what the sub-model registers lands near its true position, what it
    cannot is named (the pipeline then refuses the model), the rest stays put."""
    from rooftops.recon.blocks import place_disagreeing

    images, work, sp = tiny_sparse
    altitude = json.loads((tiny / "dataset.json").read_text())["flight"]["altitude"]
    rec = pycolmap.Reconstruction(work / "model")
    block = {f"{c}/{e:04d}.jpg" for c in ("nadir", "left") for e in (0, 1)}
    for im in rec.images.values():
        if im.has_pose and im.name in block:
            frame = rec.frames[im.frame_id]
            frame.rig_from_world = frame.rig_from_world * pycolmap.Rigid3d(pycolmap.Rotation3d(), [-74.6, 0.0, 0.0])
    georef, stats = align_reconstruction(rec, images, GeoreferenceConfig(), seed=0)
    assert {d["name"] for d in stats["disagreeing"]} == block
    gps_names, gps = images.gps_array()
    gps_model = dict(zip(gps_names, georef.from_wgs84(gps)))
    rec, repair = place_disagreeing(rec, work / "database.db", tiny / "images", tmp_path, sorted(block), gps_model,
                                    _config(), 5.0)
    print(f"\nrepair: {repair}")
    assert set(repair["tried"]) == block and set(repair["placed"]) | set(repair["not_placed"]) == block
    # which images the sub-model registers, and which of them agree, is COLMAP's
    # (its four images can come out as two pairs apart); both exposures go back
    assert repair["blocks"] == 1 and {n.split("/")[1] for n in repair["placed"]} == {"0000.jpg", "0001.jpg"}
    true = _true_centres(tiny, georef)
    truth = pycolmap.Reconstruction(tiny / "gt" / "sparse")
    true_r = {im.name: im.cam_from_world().rotation.matrix() for im in truth.images.values()}
    posed = {im.name: im for im in rec.images.values() if im.has_pose}
    for im in rec.images.values():
        if im.name in repair["not_placed"]:
            assert not im.has_pose
        else:
            limit = 0.05 if im.name in block else TINY_MAX_CENTRE_FRACTION  # a block: as good as its own GPS fit
            assert np.linalg.norm(im.projection_center() - true[im.name]) <= limit * altitude, im.name
    for name in repair["placed"]:  # the attitude too, against an exposure left in place (frame-free)
        other = name.split("/")[0] + "/0002.jpg"
        got = posed[name].cam_from_world().rotation.matrix() @ posed[other].cam_from_world().rotation.matrix().T
        want = true_r[name] @ true_r[other].T
        angle = np.degrees(np.arccos(np.clip((np.trace(got.T @ want) - 1) / 2, -1, 1)))
        assert angle < 1.0, (name, angle)
