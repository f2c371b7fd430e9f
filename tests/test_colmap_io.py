"""What COLMAP sees of the synthetic datasets: WGS84 <-> ENU, EXIF of the
JPEGs (GPS pose priors and focal priors, read by pycolmap's own feature
extraction), and the ground-truth text model with its 5-camera rig."""

from __future__ import annotations

import cv2  # isort: skip  # before pycolmap (project rule)

import hashlib
import math

import numpy as np
import pycolmap
import pytest

from rooftops.core.camera import Camera, Pose
from rooftops.core.colmap_model import RigModel, read_model, reconstruction, write_model
from rooftops.core.exif import read_gps, write_jpeg
from rooftops.core.geodesy import (
    ecef_to_wgs84,
    enu_to_wgs84,
    wgs84_to_ecef,
    wgs84_to_enu,
)

ORIGIN = (52.0116, 4.3571, 43.2)  # Delft, ellipsoidal altitude
SMALL = (240, 320)  # image (h, w) of the EXIF tests
DEG_TOL = 1e-7  # deg (~1 cm)
ALT_TOL = 0.01  # m

NADIR = Camera(320, 240, 280.0, 280.0, 160.0, 120.0, sensor_width_mm=13.2)
OBLIQUE = Camera(320, 240, 330.0, 331.0, 161.2, 118.7, k1=-0.12, k2=0.03, p1=4e-4, p2=-2e-4, sensor_width_mm=13.2)


def texture(seed: int, shape=SMALL) -> np.ndarray:
    """Random blobby RGB texture (h, w, 3) uint8 with SIFT features."""
    rng = np.random.default_rng(seed)
    small = rng.integers(0, 256, (shape[0] // 8, shape[1] // 8, 3), dtype=np.uint8)
    return cv2.resize(small, (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)


# --------------------------------------------------------------------- geo


def enu_points(n=500, seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform([-3000, -3000, -100], [3000, 3000, 800], (n, 3))


@pytest.mark.parametrize("origin", [ORIGIN, (-33.86, 151.21, 20.0), (0.0, -179.999, -5.0), (89.99, 45.0, 3000.0)])
def test_enu_wgs84_round_trip_and_pycolmap(origin):
    p = enu_points()
    lla = enu_to_wgs84(p, origin)
    assert lla.shape == p.shape
    np.testing.assert_allclose(wgs84_to_enu(lla, origin), p, atol=1e-7)
    gps = pycolmap.GPSTransform(pycolmap.GPSTransformEllipsoid.WGS84)  # default is GRS80
    # pycolmap's conversions agree to well under a millimetre
    assert np.abs(gps.ellipsoid_to_enu(lla, *origin) - p).max() < 1e-3
    theirs = gps.enu_to_ellipsoid(p, *origin)
    assert np.abs(theirs[:, :2] - lla[:, :2]).max() < 1e-10  # deg (~0.01 mm)
    assert np.abs(theirs[:, 2] - lla[:, 2]).max() < 1e-3
    np.testing.assert_allclose(wgs84_to_ecef(lla), gps.ellipsoid_to_ecef(lla), atol=1e-6)


def test_geo_known_values():
    np.testing.assert_allclose(enu_to_wgs84(np.zeros(3), ORIGIN), ORIGIN, atol=1e-12)
    # equator / prime meridian and pole in ECEF
    np.testing.assert_allclose(wgs84_to_ecef([0.0, 0.0, 0.0]), [6378137.0, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(wgs84_to_ecef([90.0, 0.0, 10.0]), [0.0, 0.0, 6356752.314245 + 10.0], atol=1e-6)
    np.testing.assert_allclose(ecef_to_wgs84([0.0, 0.0, -6356752.314245]), [-90.0, 0.0, 0.0], atol=1e-6)
    # 100 m up is 100 m of ellipsoidal altitude; east / north move only lon / lat
    up, east, north = enu_to_wgs84(np.array([[0, 0, 100.0], [100.0, 0, 0], [0, 100.0, 0]]), ORIGIN)
    assert up[2] == pytest.approx(ORIGIN[2] + 100.0, abs=1e-6)
    assert east[1] > ORIGIN[1] and abs(east[0] - ORIGIN[0]) < 1e-6
    assert north[0] > ORIGIN[0] and north[1] == pytest.approx(ORIGIN[1], abs=1e-12)


def test_geo_errors():
    with pytest.raises(ValueError, match="shape"):
        enu_to_wgs84(np.zeros((4, 2)), ORIGIN)
    with pytest.raises(ValueError, match="origin"):
        enu_to_wgs84(np.zeros((4, 3)), (52.0, 4.0))
    with pytest.raises(ValueError, match="latitude"):
        wgs84_to_enu([[91.0, 0.0, 0.0]], ORIGIN)


# -------------------------------------------------------------------- exif

GPS_CASES = [
    (52.01161234567, 4.35712345678, 143.2345),
    (-33.999999999, -70.00000000012, -12.3456),  # south, west, below the ellipsoid
    (0.5, 179.99999999, 0.0),
]


def test_write_jpeg_deterministic_atomic_and_gps(tmp_path):
    img = texture(1)
    kw = {"focal_mm": 8.8, "focal_35mm": 24, "model": "synthetic-rig-nadir", "datetime": "2024:05:01 10:00:00"}
    a = write_jpeg(tmp_path / "a.jpg", img, gps=GPS_CASES[0], **kw)
    first = hashlib.sha256(a.read_bytes()).hexdigest()
    write_jpeg(a, img, gps=GPS_CASES[0], **kw)
    assert hashlib.sha256(a.read_bytes()).hexdigest() == first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.jpg"]  # no temporary files left
    for gps in GPS_CASES:
        write_jpeg(a, img, gps=gps, **kw)
        back = read_gps(a)
        assert abs(back[0] - gps[0]) < 1e-9 and abs(back[1] - gps[1]) < 1e-9  # 1e-6 s of arc
        assert abs(back[2] - gps[2]) < 1e-4
        bm = pycolmap.Bitmap.read(str(a), True)
        assert (bm.width, bm.height) == (SMALL[1], SMALL[0])
        assert abs(bm.exif_latitude() - gps[0]) < DEG_TOL
        assert abs(bm.exif_longitude() - gps[1]) < DEG_TOL
        assert abs(bm.exif_altitude() - gps[2]) < ALT_TOL
    write_jpeg(a, img, gps=None, **kw)
    assert read_gps(a) is None
    assert pycolmap.Bitmap.read(str(a), True).exif_latitude() is None


def test_write_jpeg_errors(tmp_path):
    img = texture(2)
    with pytest.raises(ValueError, match="uint8"):
        write_jpeg(tmp_path / "x.jpg", img.astype(float), focal_mm=8.8, focal_35mm=24)
    with pytest.raises(ValueError, match="focal_mm"):
        write_jpeg(tmp_path / "x.jpg", img, focal_mm=0.0, focal_35mm=24)
    with pytest.raises(ValueError, match="datetime"):
        write_jpeg(tmp_path / "x.jpg", img, focal_mm=8.8, focal_35mm=24, datetime="2024-05-01T10:00:00")
    with pytest.raises(ValueError, match="gps"):
        write_jpeg(tmp_path / "x.jpg", img, focal_mm=8.8, focal_35mm=24, gps=(95.0, 0.0, 0.0))
    assert not list(tmp_path.iterdir())


def test_pycolmap_reads_gps_and_focal_priors(tmp_path):
    """pycolmap's own image import + SIFT extraction (CPU) turns our EXIF into
    WGS84 pose priors and prior focal lengths."""
    images = tmp_path / "images"
    images.mkdir()
    h, w = SMALL
    sensor_mm = 13.2
    spec = {  # name: (model, focal_35mm, extra, gps)
        "n0.jpg": ("synthetic-rig-nadir", 24, None, GPS_CASES[0]),
        "n1.jpg": ("synthetic-rig-nadir", 24, None, (52.0117, 4.3572, 143.5)),
        "o0.jpg": ("synthetic-rig-north", 35, None, GPS_CASES[1]),
        "o1.jpg": ("synthetic-rig-north", 35, None, GPS_CASES[2]),
        # no 35 mm tag: FocalLength with the focal-plane resolution (pixels per mm)
        "p0.jpg": (
            "synthetic-rig-plane",
            None,
            {
                "FocalPlaneXResolution": w / sensor_mm,
                "FocalPlaneYResolution": w / sensor_mm,
                "FocalPlaneResolutionUnit": 4,
            },
            (52.0, 4.3, 100.0),
        ),
    }
    for i, (name, (model, f35, extra, gps)) in enumerate(spec.items()):
        write_jpeg(images / name, texture(10 + i), focal_mm=8.8, focal_35mm=f35, gps=gps, model=model, extra=extra)

    options = pycolmap.FeatureExtractionOptions()
    options.use_gpu = False
    options.num_threads = 1
    options.sift.max_num_features = 300
    database = tmp_path / "database.db"
    pycolmap.extract_features(database, images, extraction_options=options, device=pycolmap.Device.cpu)

    with pycolmap.Database.open(database) as db:
        by_name = {im.name: im for im in db.read_all_images()}
        assert sorted(by_name) == sorted(spec)
        priors = {p.corr_data_id.id: p for p in db.read_all_pose_priors()}
        cameras = {c.camera_id: c for c in db.read_all_cameras()}
        for name, (model, f35, extra, gps) in spec.items():
            image = by_name[name]
            assert db.read_keypoints(image.image_id).shape[0] > 0
            prior = priors[image.image_id]
            assert prior.coordinate_system == pycolmap.PosePriorCoordinateSystem.WGS84
            assert prior.corr_data_id.sensor_id.type == pycolmap.SensorType.CAMERA
            lat, lon, alt = prior.position
            assert abs(lat - gps[0]) < DEG_TOL and abs(lon - gps[1]) < DEG_TOL and abs(alt - gps[2]) < ALT_TOL
            assert not prior.has_position_cov()
            assert np.isnan(prior.gravity).all()  # no Orientation tag -> no gravity prior
            camera = cameras[image.camera_id]
            assert camera.has_prior_focal_length
            assert (camera.width, camera.height) == (w, h)
            if f35 is not None:  # CIPA: the 35 mm film diagonal is 43.27 mm
                expected = f35 / 43.27 * math.hypot(w, h)
            else:
                expected = 8.8 * w / sensor_mm
            assert camera.focal_length == pytest.approx(expected, rel=1e-6)
        # Make + Model + focal + size group the images into one camera per rig sensor
        models = {name: spec[name][0] for name in spec}
        for a in spec:
            for b in spec:
                same = by_name[a].camera_id == by_name[b].camera_id
                assert same == (models[a] == models[b])


# ------------------------------------------------------------- colmap model

IDENTITY = Pose(np.eye(3), np.zeros(3))
#: the 4 oblique views: (camera id, view direction in the rig (nadir camera) frame)
OBLIQUE_TILT_DEG = 45.0


def yaw(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def five_camera_rig(n_frames=3):
    """cameras {id: Camera}, images [(image_id, camera_id, name, Pose)], RigModel.

    Camera 1 is the nadir (reference) camera; 2..5 look 45 deg off nadir
    towards the rig's forward, right, back and left, with lever arms of a few cm.
    """
    cameras = {1: NADIR, 2: OBLIQUE, 3: OBLIQUE, 4: OBLIQUE, 5: OBLIQUE}
    nadir_world = Pose.look_at(np.zeros(3), (0.0, 0.0, -1.0))  # heading north
    sensors = {1: IDENTITY}
    t = math.tan(math.radians(OBLIQUE_TILT_DEG))
    for cid, d in zip((2, 3, 4, 5), [(0, 1), (1, 0), (0, -1), (-1, 0)]):
        view = Pose.look_at(np.zeros(3), (d[0] * t, d[1] * t, -1.0))
        R = view.R @ nadir_world.R.T
        sensors[cid] = Pose(R, np.array([0.03 * d[0], -0.03 * d[1], 0.05]))
    images, frames = [], []
    for f in range(n_frames):
        centre = np.array([40.0 * f - 40.0, 15.0 * f, 120.0 + f])
        rig_R = nadir_world.R @ yaw(20.0 * f).T  # the rig turns by 20 deg per frame
        rig_from_world = Pose(rig_R, -rig_R @ centre)
        members = {}
        for cid, s in sensors.items():
            image_id = 100 + 10 * f + cid
            pose = Pose(s.R @ rig_R, s.R @ rig_from_world.t + s.t)
            images.append((image_id, cid, f"frame{f:03d}/cam{cid}.jpg", pose))
            members[cid] = image_id
        frames.append((f + 1, members, rig_from_world))
    return cameras, images, RigModel(sensors, frames)


def ground_points(n=200, seed=3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return rng.uniform([-200, -200, 0], [200, 200, 30], (n, 3))


def assert_projections_match(rec: pycolmap.Reconstruction, cameras, images):
    points = ground_points()
    checked = 0
    for image_id, camera_id, _, pose in images:
        image = rec.image(image_id)
        cam = cameras[camera_id]
        pc = pose.to_camera(points)
        ours = cam.project(pc[pc[:, 2] > 1.0])
        front = points[pc[:, 2] > 1.0]
        # in the image and not too far off its edges (distortion stays monotonic)
        inside = (ours[:, 0] > -0.2 * cam.width) & (ours[:, 0] < 1.2 * cam.width)
        inside &= (ours[:, 1] > -0.2 * cam.height) & (ours[:, 1] < 1.2 * cam.height)
        for p, uv in zip(front[inside], ours[inside]):
            theirs = image.project_point(p)
            assert theirs is not None
            assert np.abs(np.asarray(theirs) - uv).max() < 1e-6
            checked += 1
        batch = rec.camera(camera_id).img_from_cam(pc[pc[:, 2] > 1.0][inside])
        assert np.abs(batch - ours[inside]).max() < 1e-6
    assert checked > 50


def test_model_round_trip_without_rig(tmp_path):
    cameras, images, _ = five_camera_rig(n_frames=2)
    folder = write_model(tmp_path / "sparse", cameras, images)
    assert {p.name for p in folder.iterdir()} >= {"cameras.txt", "images.txt", "points3D.txt"}
    lines = (folder / "images.txt").read_text().splitlines()
    data = [ln for ln in lines if not ln.startswith("#")]
    assert len(data) == 2 * len(images) and all(ln == "" for ln in data[1::2])  # empty POINTS2D lines
    rec = pycolmap.Reconstruction(folder)
    assert rec.num_images() == len(images) and rec.num_points3D() == 0
    assert {c.model.name for c in rec.cameras.values()} == {"PINHOLE", "OPENCV"}
    for cid, cam in cameras.items():
        np.testing.assert_array_equal(rec.camera(cid).params, cam.params)
    for image_id, camera_id, name, pose in images:
        image = rec.image(image_id)
        assert (image.camera_id, image.name) == (camera_id, name)
        m = image.cam_from_world().matrix()
        assert np.abs(m[:, :3] - pose.R).max() < 1e-9 and np.abs(m[:, 3] - pose.t).max() < 1e-9
        assert np.abs(image.projection_center() - pose.centre).max() < 1e-9
    assert_projections_match(rec, cameras, images)

    model = read_model(folder)
    assert model.cameras == cameras and model.rig is None
    for (i, c, n, p), (i2, c2, n2, p2) in zip(model.images, sorted(images, key=lambda e: e[0])):
        assert (i, c, n) == (i2, c2, n2)
        assert np.abs(p.R - p2.R).max() < 1e-9 and np.abs(p.t - p2.t).max() < 1e-9


def test_model_with_five_camera_rig(tmp_path):
    cameras, images, rig = five_camera_rig()
    folder = write_model(tmp_path / "sparse", cameras, images, rig)
    assert (folder / "rigs.txt").is_file() and (folder / "frames.txt").is_file()
    rec = pycolmap.Reconstruction(folder)
    assert rec.num_rigs() == 1 and rec.num_frames() == len(rig.frames) and rec.num_reg_frames() == len(rig.frames)
    crig = rec.rig(rig.id)
    assert crig.ref_sensor_id == pycolmap.sensor_t(pycolmap.SensorType.CAMERA, 1)
    assert sorted(s.id for s in crig.non_ref_sensors) == [2, 3, 4, 5]
    for sensor, s2r in crig.non_ref_sensors.items():
        np.testing.assert_allclose(
            s2r.matrix(), np.c_[rig.sensor_from_rig[sensor.id].R, rig.sensor_from_rig[sensor.id].t], atol=1e-12
        )
    for frame_id, members, rig_from_world in rig.frames:
        frame = rec.frame(frame_id)
        assert frame.rig_id == rig.id
        assert sorted(d.id for d in frame.image_ids) == sorted(members.values())  # data_t, not ints
        np.testing.assert_allclose(frame.rig_from_world.matrix(), np.c_[rig_from_world.R, rig_from_world.t], atol=1e-12)
    for image_id, camera_id, _, pose in images:
        m = rec.image(image_id).cam_from_world().matrix()
        assert np.abs(m[:, :3] - pose.R).max() < 1e-9 and np.abs(m[:, 3] - pose.t).max() < 1e-9
    assert_projections_match(rec, cameras, images)

    model = read_model(folder)
    assert model.cameras == cameras
    assert list(model.rig.sensor_from_rig) == [1, 2, 3, 4, 5]
    for cid, s in rig.sensor_from_rig.items():
        assert np.abs(model.rig.sensor_from_rig[cid].R - s.R).max() < 1e-12
        assert np.abs(model.rig.sensor_from_rig[cid].t - s.t).max() < 1e-12
    assert [(f, m) for f, m, _ in model.rig.frames] == [(f, m) for f, m, _ in rig.frames]
    # a plain pair works as the rig too
    assert reconstruction(cameras, images, (rig.sensor_from_rig, rig.frames)).num_frames() == len(rig.frames)


def test_model_errors(tmp_path):
    cameras, images, rig = five_camera_rig(n_frames=1)
    bad = list(images)
    image_id, camera_id, name, pose = bad[2]
    bad[2] = (image_id, camera_id, name, Pose(pose.R, pose.t + 0.01))
    with pytest.raises(ValueError, match="sensor_from_rig"):
        reconstruction(cameras, bad, rig)
    sensors = dict(rig.sensor_from_rig)
    sensors = {2: sensors.pop(2), **sensors}  # an oblique first: not the identity
    with pytest.raises(ValueError, match="reference sensor"):
        reconstruction(cameras, images, RigModel(sensors, rig.frames))
    with pytest.raises(ValueError, match="in no frame"):
        reconstruction(cameras, images, RigModel(rig.sensor_from_rig, []))
    with pytest.raises(ValueError, match="unknown camera"):
        reconstruction({1: NADIR}, images)
    with pytest.raises(ValueError, match="appears twice"):
        reconstruction(cameras, images + images[:1])
    with pytest.raises(FileNotFoundError):
        read_model(tmp_path / "missing")
