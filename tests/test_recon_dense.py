"""Dense depth maps (rooftops.recon.stereo and its helpers) on the tiny synthetic dataset with its true cameras."""

import json
from dataclasses import replace

import cv2  # noqa: F401  (before pycolmap)
import numpy as np
import pycolmap
import pytest

from rooftops.cli import main
from rooftops.config import DenseConfig
from rooftops.core.camera import Camera, Pose, camera_rays, project
from rooftops.core.colmap_model import read_model
from rooftops.core.mesh import read_mesh
from rooftops.core.plyio import read_face_property
from rooftops.recon.depthio import INDEX_NAME, read_depth_maps, write_depth_maps
from rooftops.recon.patchmatch import PATCH_MATCH_CONFIG, read_colmap_array, write_patch_match_workspace
from rooftops.recon.rectify import rectify
from rooftops.recon.sources import select_sources
from rooftops.recon.stereo import check_views, consistency_counts, depth_maps, depth_normals, filter_depth_maps, raw_depth_maps
from rooftops.recon.triangulate import triangulate_matches
from rooftops.recon.views import load_views

#: stand-in for the sparse model: points sampled on the true scene within this
#: distance (m) of the buildings, this many, with this seed
POINTS_RADIUS = 60.0
POINTS = 20000
SEED = 0
#: scene kinds scored (dataset.json "kinds")
SCORED = ("ground", "roof")
#: the configuration tested: the defaults with 3 px SGBM blocks (5 px blocks lose about
#: half the roof of the tiny set's oblique views: the recommended default)
CONFIG = DenseConfig(block_size=3)
#: SIFT points the right/0002 - right/0003 pair triangulates at least (48 here: the
#: synthetic grass repeats, the ratio test rejects most of it)
MIN_MATCHES = 30


def _sample_points(vertices, faces, n, radius, seed):
    """(n, 3) points uniformly on the triangles (area-weighted) near the scene centre."""
    tri = vertices[faces]
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    centre = np.median(vertices[:, :2], axis=0)
    area = np.where(np.linalg.norm(tri.mean(axis=1)[:, :2] - centre, axis=1) < radius, area, 0.0)
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(faces), n, p=area / area.sum())
    a, b = rng.random(n), rng.random(n)
    flip = a + b > 1
    a[flip], b[flip] = 1 - a[flip], 1 - b[flip]
    t = tri[pick]
    return t[:, 0] + a[:, None] * (t[:, 1] - t[:, 0]) + b[:, None] * (t[:, 2] - t[:, 0])


def _kind_image(scene_ply, view, kinds):
    """(h, w) int kind index of the surface each pixel centre sees (-1 = nothing)."""
    import open3d as o3d

    vertices, faces = read_mesh(scene_ply)
    kind = read_face_property(scene_ply, "kind")
    offset = vertices.mean(axis=0)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray((vertices - offset).astype(np.float32))),
                        o3d.core.Tensor(np.ascontiguousarray(faces.astype(np.uint32))))
    rays = camera_rays(view.camera, np.float64).T @ view.pose.R  # world directions
    origin = np.broadcast_to(view.pose.centre - offset, rays.shape)
    hit = scene.cast_rays(o3d.core.Tensor(np.c_[origin, rays].astype(np.float32)))
    prim = hit["primitive_ids"].numpy().astype(np.int64)
    out = np.where(prim == scene.INVALID_ID, -1, kind[np.minimum(prim, len(kind) - 1)])
    return out.reshape(view.camera.height, view.camera.width)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny dataset, its views, sources, raw and filtered depth maps (default config)."""
    d = tmp_path_factory.mktemp("dense") / "tiny"
    assert main(["synth", "tiny", "-o", str(d), "--quiet"]) == 0
    meta = json.loads((d / "dataset.json").read_text())
    cameras, images, _ = read_model(d / "gt" / "sparse")
    views = load_views(cameras, images, d / "images", CONFIG.max_image_size)
    vertices, faces = read_mesh(d / "gt" / "scene.ply")
    points = _sample_points(vertices, faces, POINTS, POINTS_RADIUS, SEED)
    config = CONFIG
    sources = select_sources(views, points, config.num_sources)
    raw = raw_depth_maps(views, sources, config, points3d=points)
    maps = filter_depth_maps(raw, views, sources, config)
    names = [v.name for v in views]
    truth = {}
    for im in meta["images"]:
        if im["depth"]:
            k = names.index(im["name"])
            kinds = _kind_image(d / "gt" / "scene.ply", views[k], meta["scene"]["kinds"])
            truth[k] = (np.load(d / im["depth"]), kinds)
    return {"dir": d, "meta": meta, "views": views, "points": points, "sources": sources, "raw": raw,
            "maps": maps, "truth": truth, "config": config, "cameras": cameras, "images": images}


#: views where a class covers less than this share of the pixels are not scored for it
MIN_CLASS_SHARE = 0.05


def _errors(depth, true, mask):
    """Valid share of the mask's pixels with a true depth, and their relative errors (k,)."""
    has = mask & (true > 0)
    ok = has & (depth > 0)
    return ok.sum() / has.sum(), np.abs(depth[ok] - true[ok]) / true[ok]


def test_views_are_pinhole_and_scaled(tiny):
    views = tiny["views"]
    assert len(views) == len(tiny["images"]) == 20
    for v in views:
        assert v.camera.model == "PINHOLE"
        assert v.image.shape == (v.camera.height, v.camera.width, 3) and v.image.dtype == np.uint8
        assert max(v.image.shape[:2]) <= DenseConfig().max_image_size
    # downscaling keeps the projection: a scene point lands at the scaled pixel
    cam_id, _, pose = tiny["images"][0][1:]
    small = load_views(tiny["cameras"], tiny["images"][:1], tiny["dir"] / "images", 320)[0]
    assert small.image.shape[:2] == (240, 320)
    p = tiny["points"][:500]
    full_uv = tiny["cameras"][cam_id].project(pose.to_camera(p))
    small_uv = small.camera.project(small.pose.to_camera(p))
    assert np.allclose(small_uv, full_uv * 0.5, atol=1e-9)


def test_undistortion(tmp_path):
    """A distorted image of a texture comes back as the pinhole image."""
    from rooftops.core.camera import undistort

    w, h = 320, 240
    pin = Camera(w, h, 300.0, 300.0, 160.0, 120.0)
    cam = Camera(w, h, 300.0, 300.0, 160.0, 120.0, k1=-0.15, k2=0.02)
    rng = np.random.default_rng(SEED)
    texture = cv2.GaussianBlur(rng.integers(0, 256, (h, w, 3)).astype(np.uint8), (0, 0), 2.0)
    j, i = np.meshgrid(np.arange(w) + 0.5, np.arange(h) + 0.5)
    xy = undistort(cam, np.c_[j.ravel(), i.ravel()])  # distorted pixel -> normalised pinhole
    mx = (pin.fx * xy[:, 0] + pin.cx - 0.5).reshape(h, w).astype(np.float32)
    my = (pin.fy * xy[:, 1] + pin.cy - 0.5).reshape(h, w).astype(np.float32)
    distorted = cv2.remap(texture, mx, my, cv2.INTER_LINEAR)
    (tmp_path / "a").mkdir()
    cv2.imwrite(str(tmp_path / "a" / "x.png"), cv2.cvtColor(distorted, cv2.COLOR_RGB2BGR))
    pose = Pose(np.eye(3), np.zeros(3))
    v = load_views({1: cam}, [(1, 1, "a/x.png", pose)], tmp_path, 1000)[0]
    assert v.camera.model == "PINHOLE" and v.mask is not None
    inner = np.zeros((h, w), bool)
    inner[20:-20, 20:-20] = True
    inner &= v.mask
    undone = np.abs(v.image.astype(float) - texture)[inner].mean()
    before = np.abs(distorted.astype(float) - texture)[inner].mean()
    assert undone < 0.25 * before and undone < 4.0


def test_sources(tiny):
    views, sources = tiny["views"], tiny["sources"]
    names = [v.name for v in views]
    assert set(sources) == set(range(len(views)))
    for r, ss in sources.items():
        assert 0 < len(ss) <= DenseConfig().num_sources and r not in ss and len(set(ss)) == len(ss)
        for s in ss:  # never the same exposure (no baseline)
            assert np.linalg.norm(views[r].pose.centre - views[s].pose.centre) > 1.0
    # the oblique pairs up with the same camera of the neighbouring exposure (sideways baseline)
    assert sources[names.index("right/0002.jpg")][0] == names.index("right/0003.jpg")
    # deterministic, and without points (frusta / axes) still usable
    assert select_sources(views, tiny["points"], 4) == sources
    blind = select_sources(views, None, 4)
    assert all(0 < len(s) <= 4 and r not in s for r, s in blind.items())


def test_accuracy_and_completeness(tiny):
    """Roofs and ground over the views with true depth: >= 50 % of their pixels get a
    depth, median error <= 1 %, 90th percentile <= 3 % (each view scores for a class
    covering at least MIN_CLASS_SHARE of it: a corner of roof at the border says little)."""
    kinds = tiny["meta"]["scene"]["kinds"]
    for label in [kinds.index(k) for k in SCORED]:
        hits, total, errors = 0, 0, []
        for k, (true, kind) in tiny["truth"].items():
            depth = tiny["maps"][k].depth
            assert depth.shape == true.shape and depth.dtype == np.float32
            mask = (kind == label) & (true > 0)
            if mask.mean() < MIN_CLASS_SHARE:
                continue
            valid, err = _errors(depth, true, kind == label)
            hits += valid * mask.sum()
            total += mask.sum()
            errors.append(err)
        err = np.concatenate(errors)
        assert hits / total >= 0.5, f"{kinds[label]}: valid {hits / total:.2f}"
        assert np.median(err) <= 0.01, f"{kinds[label]}: median error {np.median(err):.4f}"
        assert np.percentile(err, 90) <= 0.03, f"{kinds[label]}: p90 error {np.percentile(err, 90):.4f}"


def test_consistency_filter_removes_outliers(tiny):
    kept, before = 0.0, 0.0
    for k, (true, _) in tiny["truth"].items():
        raw_valid, raw_err = _errors(tiny["raw"][k], true, np.ones(true.shape, bool))
        valid, err = _errors(tiny["maps"][k].depth, true, np.ones(true.shape, bool))
        assert valid <= raw_valid
        kept, before = kept + valid, before + raw_valid
        assert np.percentile(err, 99) < np.percentile(raw_err, 99)
        assert (err > 0.05).mean() < (raw_err > 0.05).mean()
        assert (err > 0.05).mean() < 0.005
    assert kept >= 0.8 * before  # over all views, the filter keeps most depths


def test_ground_normals_point_up(tiny):
    kinds = tiny["meta"]["scene"]["kinds"]
    for k, (true, kind) in tiny["truth"].items():
        m, view = tiny["maps"][k], tiny["views"][k]
        ground = (kind == kinds.index("ground")) & (m.depth > 0)
        defined = np.abs(m.normal).sum(axis=2) > 0
        assert (ground & defined).sum() >= 0.9 * ground.sum()  # undefined at holes and edges only
        n_cam = m.normal[ground & defined].astype(float)
        assert np.allclose(np.linalg.norm(n_cam, axis=1), 1.0, atol=1e-4)
        up = (n_cam @ view.pose.R)[:, 2]  # world z of the normals
        angle = np.degrees(np.arccos(np.clip(up, -1, 1)))
        assert np.percentile(angle, 90) <= 10.0, f"{view.name}: p90 angle {np.percentile(angle, 90):.1f}"
        assert np.all(m.normal[m.depth <= 0] == 0)
        assert np.all((m.confidence > 0) == (m.depth > 0)) and m.confidence.max() <= 1.0


def test_deterministic(tiny):
    views, sources, config, points = tiny["views"], tiny["sources"], tiny["config"], tiny["points"]
    k = next(iter(tiny["truth"]))
    again = raw_depth_maps(views, {k: sources[k]}, config, points3d=points)
    assert np.array_equal(again[k], tiny["raw"][k])
    others = check_views(k, sources)
    count = consistency_counts(k, tiny["raw"], views, others, config.consistency)
    depth = np.where(count >= config.min_consistent_views, tiny["raw"][k], 0.0)
    assert np.array_equal(depth, tiny["maps"][k].depth)
    assert np.array_equal(depth_normals(depth, views[k].camera), tiny["maps"][k].normal)


def test_rectify_rejects_forward_motion(tiny):
    view = tiny["views"][0]
    ahead = Pose(view.pose.R, view.pose.t - np.array([0.0, 0.0, 5.0]))  # moved 5 m along its axis
    moved = replace(view, pose=ahead)
    assert rectify(view, moved, tiny["points"], DenseConfig().num_disparities) is None


def test_depth_normals_of_a_plane():
    cam = Camera(120, 90, 100.0, 100.0, 60.0, 45.0)
    n = np.array([0.2, -0.3, -1.0])
    n /= np.linalg.norm(n)
    rays = camera_rays(cam, np.float64).T.reshape(cam.height, cam.width, 3)
    depth = (-10.0 / (rays @ n)).astype(np.float32)  # plane n . x = 10 (facing the camera)
    normals = depth_normals(depth, cam)
    inner = normals[5:-5, 5:-5].reshape(-1, 3)
    assert np.allclose(inner, n, atol=1e-3)
    holes = depth.copy()
    holes[40:50, 40:50] = 0
    assert np.all(depth_normals(holes, cam)[45, 45] == 0)


def test_write_and_read(tiny, tmp_path):
    maps, views = tiny["maps"][:3], tiny["views"][:3]
    write_depth_maps(maps, tmp_path / "dense", views)
    index = json.loads((tmp_path / "dense" / INDEX_NAME).read_text())
    assert [e["name"] for e in index["maps"]] == [m.name for m in maps]
    assert (tmp_path / "dense" / "nadir__0000.jpg.depth.npy").exists()
    assert index["maps"][0]["camera"]["params"][0] == views[0].camera.fx
    back = read_depth_maps(tmp_path / "dense")
    for a, b in zip(maps, back):
        assert a.name == b.name and np.array_equal(a.depth, b.depth) and np.array_equal(a.normal, b.normal)
        assert np.array_equal(a.confidence, b.confidence)


def test_patch_match_workspace_and_arrays(tiny, tmp_path):
    views, sources = tiny["views"][:5], {0: [1, 2], 1: [0]}
    ws = write_patch_match_workspace(tmp_path / "ws", views, sources)
    lines = (ws / "stereo" / PATCH_MATCH_CONFIG).read_text().split("\n")
    assert lines[:4] == [views[0].name, f"{views[1].name}, {views[2].name}", views[1].name, views[0].name]
    assert (ws / "images" / views[0].name).exists() and (ws / "sparse" / "cameras.txt").exists()
    assert len(read_model(ws / "sparse").images) == 5
    arr = np.arange(24, dtype=np.float32).reshape(2, 4, 3)  # (h, w, c)
    path = tmp_path / "x.bin"
    path.write_bytes(b"4&2&3&" + np.ascontiguousarray(arr.transpose(2, 0, 1)).tobytes())
    assert np.array_equal(read_colmap_array(path), arr)
    path.write_bytes(b"4&2&1&" + arr[..., 0].tobytes())
    assert np.array_equal(read_colmap_array(path), arr[..., 0])


@pytest.mark.skipif(not getattr(pycolmap, "has_cuda", False), reason="COLMAP PatchMatch needs CUDA")
def test_patch_match(tiny):
    k = next(iter(tiny["truth"]))
    maps = depth_maps(tiny["views"], tiny["sources"], CONFIG, points3d=tiny["points"])
    valid, err = _errors(maps[k].depth, tiny["truth"][k][0], np.ones(maps[k].depth.shape, bool))
    assert valid >= 0.5 and np.median(err) <= 0.01


def test_depth_maps_driver_and_matches_fallback(tiny):
    """The public driver on a few views, and the SIFT points it triangulates without a sparse model."""
    views = tiny["views"]
    names = [v.name for v in views]
    k = names.index("right/0002.jpg")  # and right/0003, each the other's source
    sub = [views[k], views[names.index("right/0003.jpg")]]
    subsources = {0: [1], 1: [0]}
    messages = []
    maps = depth_maps(sub, subsources, CONFIG, progress=messages.append, points3d=tiny["points"])
    assert [m.name for m in maps] == [v.name for v in sub] and len(messages) == len(sub) + 1
    assert (maps[0].depth > 0).mean() > 0.3
    # triangulated matches lie on the true surface (true depth map of view k)
    pts = triangulate_matches(sub, subsources)
    assert len(pts) >= MIN_MATCHES
    true = tiny["truth"][k][0]
    z, uv, inside = project(views[k].camera, views[k].pose, pts)
    col, row = np.floor(uv[inside]).astype(int).T
    err = np.abs(z[inside] - true[row, col]) / true[row, col]
    assert inside.mean() > 0.5 and np.median(err) < 0.005
