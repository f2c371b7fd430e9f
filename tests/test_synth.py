"""Synthetic oblique datasets: scenes, rig and flight, and the tiny preset end to end."""

import hashlib
import json

import cv2  # noqa: F401  (before pycolmap)
import numpy as np
import pytest

from rooftops.cli import main
from rooftops.config import ConfigError, FlightConfig, RigConfig
from rooftops.core.plyio import read_face_property
from rooftops.synth.flight import CAMERAS, flight_plan, rig_cameras, sensor_from_rig
from rooftops.synth.presets import preset_names, resolve
from rooftops.synth.scene import (
    SCENE_KINDS,
    BuildingSpec,
    Clutter,
    SceneSpec,
    build_scene,
)


def test_flight_plan_geometry():
    rig, flight = RigConfig(), FlightConfig()
    plan = flight_plan((0, 0), (20, 12), rig, flight)
    cams = rig_cameras(rig)
    assert plan.altitude == pytest.approx(flight.gsd * cams["nadir"].fx)
    assert plan.front_overlap == pytest.approx(0.8) and plan.side_overlap == pytest.approx(0.6)
    assert plan.along_spacing == pytest.approx(0.2 * rig.height * flight.gsd)
    centres = np.array([e.centre for e in plan.exposures])
    assert np.allclose(centres[:, 2], plan.altitude)
    # the area (plus margin) is covered: lines span it across, exposures along
    assert centres[:, 0].min() <= -flight.margin + plan.line_spacing and centres[:, 0].max() >= 20 + flight.margin - plan.line_spacing
    for e in plan.exposures[:3]:
        n = e.poses["nadir"]
        assert n.R[2] @ [0, 0, -1] == pytest.approx(1.0)  # nadir looks straight down
        for name in CAMERAS[1:]:
            assert np.degrees(np.arccos(e.poses[name].R[2] @ n.R[2])) == pytest.approx(rig.oblique_tilt_deg)
        assert np.allclose(e.poses["forward"].centre, e.centre)
    # the rig is rigid: sensor-from-rig poses are the same at every exposure
    rel = sensor_from_rig(plan)
    for e in plan.exposures:
        for name, r in rel.items():
            R = r.R @ e.poses["nadir"].R
            assert np.allclose(R, e.poses[name].R, atol=1e-12)


def test_flight_plan_image_count():
    rig = RigConfig()
    few = flight_plan((0, 0), (20, 12), rig, FlightConfig(images=20))
    assert few.n_images == 20 and few.front_overlap == pytest.approx(0.8)
    many = flight_plan((0, 0), (20, 12), rig, FlightConfig(images=400))
    assert abs(many.n_images - 400) <= 60 and many.front_overlap > 0.8


def test_scene_ground_truth_overhang_and_clutter():
    spec = SceneSpec((
        BuildingSpec("gable", {"L": 12.0, "W": 8.0, "H": 5.0, "pitch": 35.0}, (0.0, 0.0), 0.0, 0.5,
                     (Clutter("chimney", 0, (0.5, 0.5), (0.8, 0.8), 1.0),)),
        BuildingSpec("hip", {"L": 14.0, "W": 9.0, "H": 5.0, "pitch": 30.0}, (25.0, 0.0), 90.0, 0.0),
    ), trees=2, cars=1)
    s = build_scene(spec)
    assert s.planes_per_building == [2, 4]
    assert sorted(np.unique(s.plane[s.building == 0]).tolist()) == [-1, 0, 1]
    assert sorted(np.unique(s.plane[s.building == 1]).tolist()) == [-1, 2, 3, 4, 5]
    assert set(np.unique(s.kind).tolist()) == set(range(len(SCENE_KINDS)))
    # the gable's roof reaches 0.5 m beyond its walls (footprint 12 x 8 about its centre)
    roof = s.vertices[s.faces[s.plane == 0]].reshape(-1, 3)
    fp = s.footprints[0]
    assert roof[:, 0].min() == pytest.approx(fp[:, 0].min() - 0.5, abs=1e-6)
    # the chimney's top stands above the ridge
    chimney = s.vertices[s.faces[(s.kind == SCENE_KINDS.index("object")) & (s.building == 0)]].reshape(-1, 3)
    ridge = roof[:, 2].max()
    assert chimney[:, 2].max() > ridge - 1.0 and len(chimney)


def test_presets_and_errors():
    assert {"tiny", "street", "gable", "mansard", "flat", "dormer", "complex"} <= set(preset_names())
    name, spec, cfg = resolve("tiny", seed=3, size="800x600", gsd=0.05, images=25)
    assert name == "tiny" and cfg.seed == 3 and (cfg.rig.width, cfg.rig.height) == (800, 600)
    assert cfg.flight.gsd == 0.05 and cfg.flight.images == 25
    assert resolve("hip")[1].buildings[0].archetype == "hip"
    with pytest.raises(ConfigError, match="not an archetype"):
        resolve("castle")
    with pytest.raises(ConfigError, match="WxH"):
        resolve("tiny", size="big")


# --- the tiny preset, rendered ----------------------------------------------------------


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    d = tmp_path_factory.mktemp("synth")
    assert main(["synth", "tiny", "-o", str(d / "a"), "--quiet"]) == 0
    return d


def _hashes(folder):
    return {p.relative_to(folder).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.rglob("*")) if p.is_file()}


def test_tiny_dataset_contents(tiny):
    d = tiny / "a"
    record = json.loads((d / "dataset.json").read_text())
    assert record["seed"] == 0 and record["generator"].startswith("rooftops")
    assert 15 <= len(record["images"]) <= 25
    for img in record["images"]:
        im = cv2.imread(str(d / "images" / img["name"]))
        assert im.shape == (480, 640, 3)
        assert im.std() > 20  # textured, not blank
    assert (d / "gt" / "sparse" / "cameras.txt").exists() and (d / "gt" / "sparse" / "images.txt").exists()
    # the rig beside the images, in COLMAP's rig-config format (what `rooftops reconstruct` looks for)
    import pycolmap

    configs = json.loads((d / "images" / "rig_config.json").read_text())
    assert [c["image_prefix"] for c in configs[0]["cameras"]] == [f"{c}/" for c in CAMERAS] and configs[0]["cameras"][0]["ref_sensor"]
    assert len(pycolmap.read_rig_config(d / "images" / "rig_config.json")[0].cameras) == len(CAMERAS)
    assert len(list((d / "gt" / "depth").glob("*.npy"))) == 5
    assert (d / "contact.jpg").exists()
    rows = (d / "manual_counts.csv").read_text().splitlines()
    assert rows[0].startswith("model,manual_planes") and rows[1].split(",")[:2] == ["tiny", "2"]
    plane = read_face_property(d / "gt" / "scene.ply", "gt_plane")
    assert sorted(np.unique(plane).tolist()) == [-1, 0, 1]


def test_same_seed_same_bytes(tiny):
    assert main(["synth", "tiny", "-o", str(tiny / "b"), "--quiet"]) == 0
    assert _hashes(tiny / "a") == _hashes(tiny / "b")
    assert main(["synth", "tiny", "-o", str(tiny / "c"), "--seed", "1", "--quiet"]) == 0
    assert _hashes(tiny / "a")["images/nadir/0000.jpg"] != _hashes(tiny / "c")["images/nadir/0000.jpg"]


def _roof_corners(mesh_path):
    """3D corners (k, 3) of the roof planes' outlines in a labelled scene mesh."""
    import trimesh

    from rooftops.core.topology import topology
    from rooftops.roofs.outline import boundary_loops

    mesh = trimesh.load(mesh_path, process=False)
    v, f = np.asarray(mesh.vertices), np.asarray(mesh.faces)
    plane = read_face_property(mesh_path, "gt_plane")
    corners = []
    for loops in boundary_loops(f, plane, topology(f)).values():
        for loop in loops:
            ring = v[loop]
            a, b = ring - np.roll(ring, 1, axis=0), np.roll(ring, -1, axis=0) - ring
            cos = np.einsum("ij,ij->i", a, b) / np.maximum(np.linalg.norm(a, axis=1) * np.linalg.norm(b, axis=1), 1e-12)
            corners.append(ring[cos < np.cos(np.radians(20))])
    return np.concatenate(corners)


def _corner_hits(depth, uv, z, window=1, beyond=2, tol=0.3, jump=0.5):
    """Per corner: a pixel within ``window`` px shows the roof at the corner's depth,
    and one within ``beyond`` px shows something clearly behind it (the roof ends there)."""
    h, w = depth.shape
    ok = []
    for (u, v), zc in zip(uv, z):
        j, i = np.meshgrid(np.arange(w), np.arange(h))
        dist = np.hypot(j + 0.5 - u, i + 0.5 - v)
        near = depth[dist <= window + 0.5]
        around = depth[dist <= beyond + 0.5]
        ok.append(bool((np.abs(near - zc) < tol).any() and ((around - zc > jump) | (around == 0)).any()))
    return np.array(ok)


def test_roof_corners_project_onto_rendered_corners(tiny):
    """Roof corners projected with the written COLMAP cameras land within 1 px of the
    rendered roof's corners: the depth map shows the roof there and its edge just beyond."""
    from rooftops.core.camera import Camera
    from rooftops.core.colmap_model import read_model

    d = tiny / "a"
    record = json.loads((d / "dataset.json").read_text())
    model = read_model(d / "gt" / "sparse")
    corners = _roof_corners(d / "gt" / "scene.ply")
    poses = {name: (cam_id, pose) for _, cam_id, name, pose in model.images}
    checked = 0
    for img in record["images"]:
        if img["depth"] is None or img["camera"] != "nadir":
            continue
        depth = np.load(d / img["depth"])
        cam_id, pose = poses[img["name"]]
        cam = model.cameras[cam_id]
        pc = pose.to_camera(corners)
        uv = cam.project(pc)
        inside = (pc[:, 2] > 0) & (uv[:, 0] > 3) & (uv[:, 1] > 3) & (uv[:, 0] < cam.width - 3) & (uv[:, 1] < cam.height - 3)
        # corners hidden behind something nearer (a tree crown) show nothing to compare
        ij = np.clip(np.floor(uv).astype(int), 0, [cam.width - 1, cam.height - 1])
        seen = depth[ij[:, 1], ij[:, 0]] > pc[:, 2] - 0.5
        inside &= seen
        if inside.sum() < 3:
            continue
        assert _corner_hits(depth, uv[inside], pc[inside, 2]).all()
        # a camera 3 px off does not pass: the check is sharp enough
        shifted = Camera(cam.width, cam.height, cam.fx, cam.fy, cam.cx + 3.0, cam.cy + 3.0)
        assert not _corner_hits(depth, shifted.project(pc[inside]), pc[inside, 2]).all()
        checked += 1
    assert checked >= 2


def test_gps_exif_read_by_pycolmap_as_pose_priors(tiny, tmp_path):
    import pycolmap

    d = tiny / "a"
    record = json.loads((d / "dataset.json").read_text())
    options = pycolmap.FeatureExtractionOptions()
    options.use_gpu = False
    options.num_threads = 2
    options.sift.max_num_features = 64
    database = tmp_path / "database.db"
    pycolmap.extract_features(database, d / "images", extraction_options=options, device=pycolmap.Device.cpu)
    with pycolmap.Database.open(database) as db:
        by_name = {im.name: im for im in db.read_all_images()}
        priors = {p.corr_data_id.id: p for p in db.read_all_pose_priors()}
        cameras = {c.camera_id: c for c in db.read_all_cameras()}
    assert len(by_name) == len(record["images"])
    for img in record["images"]:
        image = by_name[img["name"]]
        prior = priors[image.image_id]
        assert prior.coordinate_system == pycolmap.PosePriorCoordinateSystem.WGS84
        lat, lon, alt = prior.position
        assert abs(lat - img["gps"][0]) < 1e-8 and abs(lon - img["gps"][1]) < 1e-8 and abs(alt - img["gps"][2]) < 1e-3
        camera = cameras[image.camera_id]
        assert camera.has_prior_focal_length
        assert camera.focal_length == pytest.approx(record["cameras"][img["camera"]]["params"][0], rel=1e-6)
    # one COLMAP camera per rig sensor (make, model, focal and size group the images)
    assert len({im.camera_id for im in by_name.values()}) == len(CAMERAS)


# --- real-flight cases: EXIF orientation, no GPS, ground control points (issue 12) -------------


def test_tiny_has_gps_and_no_orientation_tag(tiny):
    from rooftops.core.exif import read_gps, read_orientation

    p = tiny / "a" / "images" / "nadir" / "0000.jpg"
    assert read_orientation(p) == 1 and read_gps(p) is not None
    assert "gcps" not in json.loads((tiny / "a" / "dataset.json").read_text())
    assert not (tiny / "a" / "gcp_list.txt").exists()


@pytest.fixture(scope="module")
def gcp_set(tmp_path_factory):
    d = tmp_path_factory.mktemp("synth_gcp")
    assert main(["synth", "gcp", "--size", "320x240", "-o", str(d / "a"), "--quiet"]) == 0
    return d


def test_gcp_preset_orientation_and_no_gps(gcp_set):
    from rooftops.core.exif import read_gps, read_orientation
    from rooftops.recon.images import read_image

    d = gcp_set / "a"
    record = json.loads((d / "dataset.json").read_text())
    assert record["flight"]["gps_exif"] is False and record["flight"]["exif_orientation"] == 6
    for img in record["images"][:5]:
        p = d / "images" / img["name"]
        assert read_orientation(p) == 6 and read_gps(p) is None
        assert read_image(p).shape == (240, 320, 3)  # the sensor's pixels, unturned
        assert cv2.imread(str(p)).shape == (320, 240, 3)  # what a tag-applying reader makes of them
        assert len(img["gps"]) == 3 and len(img["centre"]) == 3  # the truth is still recorded


def test_gcp_list_reprojects_and_marker_is_visible(gcp_set):
    from rooftops.core.camera import project
    from rooftops.core.colmap_model import read_model
    from rooftops.core.geodesy import wgs84_to_enu
    from rooftops.core.georef import crs_to_wgs84, parse_crs, utm_crs
    from rooftops.recon.images import read_image
    from rooftops.synth.markers import read_gcp_list

    d = gcp_set / "a"
    record = json.loads((d / "dataset.json").read_text())
    cfg = record["config"]["scene"]
    gcps = {g["name"]: g for g in record["gcps"]}
    assert len(gcps) == 5 == cfg["gcps"]
    lines = (d / "gcp_list.txt").read_text().splitlines()
    assert lines[0] == record["gcp_list"]["crs"] and lines[0].startswith("EPSG:")
    assert parse_crs(lines[0]).to_epsg() == utm_crs(record["origin"]["latitude"], record["origin"]["longitude"]).to_epsg()
    assert all(len(ln.split()) == 7 for ln in lines[1:])
    crs, rows = read_gcp_list(d / "gcp_list.txt")
    assert len(rows) == record["gcp_list"]["observations"] >= 10
    assert {r["name"] for r in rows} == set(gcps)  # every marker is observed
    # spread: not collinear (the plan positions span an area)
    enu = np.array([g["enu"] for g in gcps.values()])
    assert np.linalg.svd(enu[:, :2] - enu[:, :2].mean(axis=0), compute_uv=False)[1] > 3.0
    origin = (record["origin"]["latitude"], record["origin"]["longitude"], record["origin"]["altitude"])
    model = read_model(d / "gt" / "sparse")
    poses = {name: (cam_id, pose) for _, cam_id, name, pose in model.images}
    h = 0.5 * cfg["gcp_size_m"]
    errors = []
    for r in rows:
        g = gcps[r["name"]]
        # the CRS coordinates go back to the marker's true ENU position
        back = wgs84_to_enu(crs_to_wgs84(r["geo"], parse_crs(crs)), origin)
        assert np.allclose(back, g["enu"], atol=2e-3)
        cam_id, pose = poses[r["image"]]
        cam = model.cameras[cam_id]
        quads = np.array(g["enu"]) + 0.5 * h * np.array([[0, 0, 0], [1, 1, 0], [-1, -1, 0], [-1, 1, 0], [1, -1, 0]])
        z, uv, inside = project(cam, pose, quads)
        assert inside.all()
        errors.append(r["pixel"] + 0.5 - uv[0])  # ODM pixel + 0.5 = COLMAP coordinate
        # the rendered image shows the checkerboard there: the quadrants around the listed
        # pixel are white (north-east, south-west) and black (north-west, south-east)
        grey = cv2.cvtColor(read_image(d / "images" / r["image"]), cv2.COLOR_RGB2GRAY).astype(float)
        at = r["pixel"] + (uv[1:] - uv[0])  # quadrant centres in ODM pixels = array indices
        ij = np.rint(at).astype(int)
        value = grey[ij[:, 1], ij[:, 0]]
        assert value[:2].min() > 2.0 * value[2:].max() + 20.0, (r["image"], r["name"], value)
    errors = np.array(errors)
    noise = cfg["gcp_pixel_noise_px"]
    assert np.abs(errors).max() < 5.0 * noise
    assert 0.3 * noise < np.sqrt((errors**2).mean()) < 2.0 * noise


def test_gcp_dataset_deterministic(gcp_set):
    assert main(["synth", "gcp", "--size", "320x240", "-o", str(gcp_set / "b"), "--quiet"]) == 0
    a, b = _hashes(gcp_set / "a"), _hashes(gcp_set / "b")
    assert a == b and "gcp_list.txt" in a


def test_paint_markers_checkerboard_and_placement_clearance():
    from rooftops.synth.markers import CLEARANCE_M, place_markers
    from rooftops.synth.texture import MARKER_BLACK, MARKER_WHITE, paint_markers

    # a 1 m marker at (2, 3): north-east and south-west white, the others black, grass outside
    pts = np.array([[2.25, 3.25, 0], [1.75, 2.75, 0], [1.75, 3.25, 0], [2.25, 2.75, 0], [3.0, 3.0, 0], [2.25, 3.25, 1.0]], np.float32).T
    nrm = np.tile(np.array([[0], [0], [1]], np.float32), (1, pts.shape[1]))
    colour = np.full((3, pts.shape[1]), 0.3, np.float32)
    paint_markers(colour, pts, nrm, np.full(pts.shape[1], 0.01, np.float32), [[2.0, 3.0]], 1.0)
    assert np.allclose(colour[:, :2], MARKER_WHITE) and np.allclose(colour[:, 2:4], MARKER_BLACK)
    assert np.allclose(colour[:, 4:], 0.3)  # outside the square, and off the ground (z = 1 m)
    # placement: deterministic, clear of everything standing on the ground
    _, spec, cfg = resolve("tiny")
    scene = build_scene(spec, cfg.scene.edge_length)
    a = place_markers(scene, (-10, -10), (20, 15), 6, 1.0, seed=4)
    assert np.array_equal(a, place_markers(scene, (-10, -10), (20, 15), 6, 1.0, seed=4)) and a.shape == (6, 3)
    solid = scene.vertices[scene.faces[scene.kind != 0].reshape(-1), :2]
    assert np.linalg.norm(solid[:, None] - a[None, :, :2], axis=2).min() > CLEARANCE_M


def test_ground_period_repeats_ground_texture_only():
    from rooftops.synth.texture import GRASS, ROOF_FLAT, albedo

    period = 74.6
    rng = np.random.default_rng(5)
    p = np.c_[rng.uniform(-50, 50, (200, 2)), np.zeros(200)]  # level ground, z = 0
    shifted = [p, p + (period, 0, 0), p + (0, period, 0), p + (-2 * period, period, 0)]
    up, mat = np.tile([0.0, 0.0, 1.0], (200, 1)), np.full(200, GRASS)
    fp = np.full(200, 0.03)
    a = [albedo(mat, q, up, 7, footprint=fp, ground_period=period) for q in shifted]
    for b in a[1:]:
        assert np.allclose(a[0], b, atol=2e-3)  # float32 wrapping of the coordinates
    b = [albedo(mat, q, up, 7, footprint=fp) for q in shifted[:3]]  # 0: no repetition
    assert all(np.abs(b[0] - x).mean() > 0.02 for x in b[1:])
    assert np.array_equal(b[0], albedo(mat, p, up, 7, footprint=fp, ground_period=0.0))
    # only the ground (z = 0) repeats: a flat roof 6 m up does not
    roof = p + (0, 0, 6.0)
    r = [albedo(np.full(200, ROOF_FLAT), q, up, 7, footprint=fp, ground_period=period) for q in (roof, roof + (period, 0, 0))]
    assert np.abs(r[0] - r[1]).mean() > 0.02
