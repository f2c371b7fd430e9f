"""Depth-map fusion and meshing (rooftops.recon.fusion) and surface scores
(rooftops.evaluate.surface) on the tiny synthetic scene, with perfect depth maps
rendered from its 20 true cameras (and with depth noise)."""

import tracemalloc

import cv2  # noqa: F401  (before anything that may import pycolmap)
import numpy as np
import pytest
import trimesh

from rooftops.config import MeshConfig
from rooftops.core.camera import camera_rays
from rooftops.core.plyio import read_ply
from rooftops.evaluate.surface import (
    point_to_surface,
    sample_surface,
    surface_scores,
    tau_key,
)
from rooftops.recon import fusion, meshing
from rooftops.synth.flight import CAMERAS, flight_plan, rig_cameras
from rooftops.synth.imaging import SceneRenderer
from rooftops.synth.presets import resolve
from rooftops.synth.scene import SCENE_KINDS, build_scene

#: meshing settings of the tests: 10 cm voxels and Poisson depth 8 over the
#: ~30 m area of interest (13 cm cells) keep them fast
CONFIG = MeshConfig(voxel_size=0.1, poisson_depth=8, target_faces=200_000)
#: noisy depths: one octree level less (26 cm cells) smooths the noise (and is faster)
NOISY_CONFIG = MeshConfig(voxel_size=0.1, poisson_depth=7, target_faces=200_000)
#: relative depth noise (Gaussian, per pixel) and its seed
NOISE = 0.01
NOISE_SEED = 1
#: area of interest: the building footprints grown by this (m) in x and y, and
#: from this below the ground to this above the highest roof
MARGIN = 5.0
#: surface samples per mesh in the scores
SAMPLES = 50_000
ROOF = SCENE_KINDS.index("roof")
#: the fusion of 20 640 x 480 views may hold at most this much memory (bytes) at once:
#: all their full-resolution points at once would need about 20 x 307,200 x 13 x 8 = 640 MB
PEAK_BYTES = 300e6


@pytest.fixture(scope="module")
def tiny():
    """The tiny scene, its 20 true cameras and perfect depth maps (one ray per pixel)."""
    _, spec, cfg = resolve("tiny")
    scene = build_scene(spec, cfg.scene.edge_length)
    fp = np.concatenate(scene.footprints)
    plan = flight_plan(fp.min(axis=0), fp.max(axis=0), cfg.rig, cfg.flight, cfg.seed)
    rig = rig_cameras(cfg.rig)
    cameras = [rig[c] for e in plan.exposures for c in CAMERAS]
    poses = [e.poses[c] for e in plan.exposures for c in CAMERAS]
    renderer = SceneRenderer(scene.vertices, scene.faces, scene.material, cfg.seed, shadows=False)
    images, depths = zip(*(renderer.render(c, p, samples=1) for c, p in zip(cameras, poses)))
    top = scene.vertices[:, 2][scene.faces[scene.kind == ROOF].ravel()].max()
    aoi = np.array([[*(fp.min(axis=0) - MARGIN), -MARGIN], [*(fp.max(axis=0) + MARGIN), top + MARGIN]])
    return {"scene": scene, "cameras": cameras, "poses": poses, "images": list(images), "depths": list(depths), "aoi": aoi}


def _noisy(depths, noise, seed):
    rng = np.random.default_rng(seed)
    return [np.where(d > 0, d * (1.0 + noise * rng.standard_normal(d.shape)), 0.0).astype(np.float32) for d in depths]


def _scores(tiny, vertices, faces, mask=None):
    s = tiny["scene"]
    return surface_scores(vertices, faces, s.vertices, s.faces, true_mask=mask, aoi=tiny["aoi"], n_samples=SAMPLES, seed=0)


@pytest.fixture(scope="module")
def clean(tiny):
    tracemalloc.start()
    messages = []
    cloud = fusion.fuse_depth_maps(tiny["depths"], tiny["images"], tiny["cameras"], tiny["poses"], CONFIG,
                                   aoi=tiny["aoi"], progress=messages.append)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    vertices, faces = meshing.poisson_mesh(cloud, CONFIG, tiny["aoi"])
    return {"cloud": cloud, "vertices": vertices, "faces": faces, "peak": peak, "messages": messages}


@pytest.fixture(scope="module")
def noisy(tiny):
    depths = _noisy(tiny["depths"], NOISE, NOISE_SEED)
    cloud = fusion.fuse_depth_maps(depths, tiny["images"], tiny["cameras"], tiny["poses"], NOISY_CONFIG, aoi=tiny["aoi"])
    vertices, faces = meshing.poisson_mesh(cloud, NOISY_CONFIG, tiny["aoi"])
    return {"cloud": cloud, "vertices": vertices, "faces": faces}


# --- fusion -------------------------------------------------------------------------------


def test_fused_points_lie_on_the_scene(tiny, clean):
    cloud = clean["cloud"]
    assert len(cloud) > 10_000
    assert cloud.points.shape == cloud.normals.shape == (len(cloud), 3) and cloud.colours.dtype == np.uint8
    assert np.all((cloud.points >= tiny["aoi"][0]) & (cloud.points <= tiny["aoi"][1]))
    s = tiny["scene"]
    dist, face = point_to_surface(cloud.points, s.vertices, s.faces)
    # voxel means of exact points lie on the surface except on creases and edges
    assert np.median(dist) < 0.005 and np.mean(dist < CONFIG.voxel_size / 2) > 0.98
    # normals: oriented (towards the cameras: up on roofs) and close to the true ones
    roof = s.kind[face] == ROOF
    tri = s.vertices[s.faces[face[roof]]]
    true_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    true_n /= np.linalg.norm(true_n, axis=1, keepdims=True)
    true_n *= np.sign(true_n[:, 2:3])
    cos = np.einsum("ij,ij->i", cloud.normals[roof], true_n)
    assert np.mean(cos > np.cos(np.radians(10))) > 0.95 and np.mean(cos > 0) > 0.995
    # colours come from the images (not the grey default everywhere)
    assert cloud.colours.std() > 10


def test_fusion_streams_views(tiny, clean):
    """Memory stays far below all views' points at once; progress reports each view."""
    assert clean["peak"] < PEAK_BYTES
    assert len(clean["messages"]) == len(tiny["depths"]) and clean["messages"][0].startswith("fusion: view 1/20")


def test_lazy_depth_sequence_gives_the_same_cloud(tiny):
    """A sequence that loads on indexing (as from .npy files) is read with a bounded cache."""
    k = slice(0, 5)
    loads = []

    class Lazy:
        def __len__(self):
            return len(tiny["depths"][k])

        def __getitem__(self, i):
            loads.append(i)
            return tiny["depths"][k][i]

    args = (tiny["images"][k], tiny["cameras"][k], tiny["poses"][k], CONFIG)
    a = fusion.fuse_depth_maps(Lazy(), *args, aoi=tiny["aoi"])
    b = fusion.fuse_depth_maps(tiny["depths"][k], *args, aoi=tiny["aoi"])
    assert np.array_equal(a.points, b.points) and np.array_equal(a.colours, b.colours)
    assert len(set(loads)) == 5


def test_consistency_check_removes_outliers(tiny):
    """Random wrong depths in every view survive min_views=1 but not min_views=2."""
    rng = np.random.default_rng(3)
    k = slice(0, 10)
    depths = []
    for d in tiny["depths"][k]:
        d = d.copy()
        bad = rng.random(d.shape) < 0.02
        d[bad] = d[bad] * rng.uniform(0.5, 0.9, bad.sum())
        depths.append(d)
    args = (tiny["images"][k], tiny["cameras"][k], tiny["poses"][k], CONFIG)
    s = tiny["scene"]

    def outliers(cloud):
        return np.mean(point_to_surface(cloud.points, s.vertices, s.faces)[0] > 0.5)

    one = fusion.fuse_depth_maps(depths, *args, min_views=1, aoi=tiny["aoi"])
    two = fusion.fuse_depth_maps(depths, *args, min_views=2, aoi=tiny["aoi"])
    assert outliers(one) > 0.02
    assert outliers(two) < 0.001


def test_normal_maps_are_used(tiny):
    """Given camera-frame normal maps (true ones, from ray casts), the cloud's normals are theirs."""
    import open3d as o3d

    s = tiny["scene"]
    offset = s.vertices.mean(axis=0)
    rc = o3d.t.geometry.RaycastingScene()
    rc.add_triangles(o3d.core.Tensor((s.vertices - offset).astype(np.float32)), o3d.core.Tensor(s.faces.astype(np.uint32)))
    k = slice(0, 5)
    maps = []
    for cam, pose in zip(tiny["cameras"][k], tiny["poses"][k]):
        d = camera_rays(cam).T.astype(np.float64) @ pose.R  # world directions
        rays = np.c_[np.broadcast_to(pose.centre - offset, d.shape), d].astype(np.float32)
        n = rc.cast_rays(o3d.core.Tensor(rays))["primitive_normals"].numpy().astype(np.float64)
        maps.append((n @ pose.R.T).reshape(cam.height, cam.width, 3))  # camera frame, either side
    args = (tiny["depths"][k], tiny["images"][k], tiny["cameras"][k], tiny["poses"][k], CONFIG)
    cloud = fusion.fuse_depth_maps(*args, normals=maps, aoi=tiny["aoi"])
    flat = (cloud.points[:, 2] < 0.5) & (np.abs(cloud.points[:, :2] - tiny["aoi"].mean(axis=0)[:2]).max(axis=1) < 8)
    assert flat.sum() > 1000
    assert np.mean(cloud.normals[flat, 2] > 0.999) > 0.97  # exact ground normals, turned up towards the cameras


# --- meshing and scores ---------------------------------------------------------------------


def test_poisson_mesh_of_true_depths(tiny, clean):
    v, f = clean["vertices"], clean["faces"]
    assert len(f) <= CONFIG.target_faces and v.shape[1] == 3 and f.dtype == np.int64
    assert np.all((v >= tiny["aoi"][0] - 1e-9) & (v <= tiny["aoi"][1] + 1e-9))
    roof = _scores(tiny, v, f, tiny["scene"].kind == ROOF)
    k = tau_key(0.10)
    assert roof["accuracy"][k] >= 0.90 and roof["completeness"][k] >= 0.90
    assert roof["accuracy_median"] < 0.01 and roof["completeness_median"] < 0.01
    overall = _scores(tiny, v, f)
    assert overall["accuracy"][k] >= 0.90  # (completeness: ground under trees and eaves is never seen)


def test_poisson_mesh_of_noisy_depths(tiny, noisy):
    roof = _scores(tiny, noisy["vertices"], noisy["faces"], tiny["scene"].kind == ROOF)
    k = tau_key(0.20)
    assert roof["accuracy"][k] >= 0.90 and roof["completeness"][k] >= 0.90


def test_tsdf_mesh(tiny):
    """The alternative path: TSDF of the depths inside the area of interest."""
    aoi = tiny["aoi"]
    depths = []
    for d, c, p in zip(tiny["depths"], tiny["cameras"], tiny["poses"]):
        pixels, pts = fusion.back_project(d, c, p)
        out = np.all((pts >= aoi[0][:, None]) & (pts <= aoi[1][:, None]), axis=0)
        d = d.copy().reshape(-1)
        d[pixels[~out]] = 0.0
        depths.append(d.reshape(c.height, c.width))
    v, f, col = meshing.tsdf_mesh(depths, tiny["images"], tiny["cameras"], tiny["poses"], 0.1, 0.3, 80.0)
    assert len(v) == len(col) and col.dtype == np.uint8 and len(f) > 10_000
    roof = _scores(tiny, v, f, tiny["scene"].kind == ROOF)
    assert roof["accuracy"][tau_key(0.10)] >= 0.90 and roof["completeness"][tau_key(0.10)] >= 0.90
    v2, f2, _ = meshing.tsdf_mesh(depths[:5], tiny["images"][:5], tiny["cameras"][:5], tiny["poses"][:5], 0.2, 0.6, 80.0)
    v3, f3, _ = meshing.tsdf_mesh(depths[:5], tiny["images"][:5], tiny["cameras"][:5], tiny["poses"][:5], 0.2, 0.6, 80.0)
    assert np.array_equal(v2, v3) and np.array_equal(f2, f3)


def test_fusion_and_poisson_are_deterministic(tiny):
    k = slice(5, 10)
    args = (tiny["depths"][k], tiny["images"][k], tiny["cameras"][k], tiny["poses"][k], CONFIG)
    a = fusion.fuse_depth_maps(*args, aoi=tiny["aoi"])
    b = fusion.fuse_depth_maps(*args, aoi=tiny["aoi"])
    for x, y in zip((a.points, a.normals, a.colours, a.support), (b.points, b.normals, b.colours, b.support)):
        assert np.array_equal(x, y)
    small = MeshConfig(voxel_size=0.1, poisson_depth=7, target_faces=5000)  # decimation included
    m1, m2 = meshing.poisson_mesh(a, small, tiny["aoi"]), meshing.poisson_mesh(b, small, tiny["aoi"])
    assert len(m1[1]) <= 5000 and np.array_equal(m1[0], m2[0]) and np.array_equal(m1[1], m2[1])


def _plane(size=10.0, n=21):
    """A flat square grid in z = 0: vertices (n*n, 3), faces (2 (n-1)^2, 3)."""
    x, y = np.meshgrid(np.linspace(0, size, n), np.linspace(0, size, n))
    v = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    i = np.arange(n - 1)
    a = (i[:, None] * n + i[None, :]).ravel()
    f = np.r_[np.c_[a, a + 1, a + n + 1], np.c_[a, a + n + 1, a + n]]
    return v, f


def test_surface_scores_sanity(tiny):
    s = tiny["scene"]
    same = surface_scores(s.vertices, s.faces, s.vertices, s.faces, n_samples=20_000)
    assert all(x == 1.0 for part in ("accuracy", "completeness", "fscore") for x in same[part].values())
    assert same["accuracy_median"] < 1e-4 and same["completeness_median"] < 1e-4
    v, f = _plane()
    shifted = surface_scores(v + [0.0, 0.0, 0.15], f, v, f, n_samples=20_000)
    assert list(shifted["accuracy"]) == ["0.05", "0.1", "0.2"]
    assert shifted["accuracy"]["0.1"] == 0.0 and shifted["accuracy"]["0.2"] == 1.0
    assert shifted["completeness"]["0.1"] == 0.0 and shifted["completeness"]["0.2"] == 1.0
    assert shifted["fscore"]["0.2"] == 1.0 and abs(shifted["accuracy_median"] - 0.15) < 1e-4
    # far from the origin (recentred before float32): the same
    far = surface_scores(v + [5e5, 5e5, 100.15], f, v + [5e5, 5e5, 100.0], f, n_samples=20_000)
    assert far["accuracy"]["0.1"] == 0.0 and far["accuracy"]["0.2"] == 1.0
    # half the truth missing: completeness halves, accuracy stays
    left = v[f].mean(axis=1)[:, 0] < 5.0
    half = surface_scores(v, f[left], v, f, n_samples=20_000)
    assert half["accuracy"]["0.05"] == 1.0 and abs(half["completeness"]["0.05"] - 0.5) < 0.05
    # the roof mask: a mesh of the roofs alone is complete on them, and accurate
    roof = s.kind == ROOF
    only = surface_scores(s.vertices, s.faces[roof], s.vertices, s.faces, true_mask=roof, n_samples=20_000)
    assert only["accuracy"]["0.05"] == 1.0 and only["completeness"]["0.05"] == 1.0


def test_sample_surface():
    v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [3, 0, 0], [3, 2, 0], [0, 2, 0]])
    f = np.array([[0, 1, 2], [3, 4, 5]])  # areas 0.5 and 3
    p, face = sample_surface(v, f, 70_000, seed=4, return_faces=True)
    assert p.shape == (70_000, 3) and abs(np.mean(face == 0) - 0.5 / 3.5) < 0.01
    assert np.array_equal(p, sample_surface(v, f, 70_000, seed=4))
    assert not np.array_equal(p, sample_surface(v, f, 70_000, seed=5))
    first = p[face == 0]
    assert np.all(first[:, :2] >= -1e-12) and np.all(first[:, :2].sum(axis=1) <= 1 + 1e-12)
    q = sample_surface(v, f, 1000, seed=0, face_mask=np.array([False, True]))
    assert np.all(q[:, 0] + 1.5 * q[:, 1] >= 3 - 1e-9)  # all on the second triangle
    assert sample_surface(v, f, 10, seed=0, face_mask=np.zeros(2, bool)).shape == (0, 3)


# --- files -----------------------------------------------------------------------------------


def test_write_mesh_round_trip(tmp_path, clean):
    v, f = clean["vertices"], clean["faces"]
    colours = meshing.mesh_colours(v, clean["cloud"])
    paths = fusion.write_mesh(tmp_path / "m.ply", tmp_path / "m.obj", v, f, colours)
    assert [p.name for p in paths] == ["m.ply", "m.obj"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["m.obj", "m.ply"]  # no temporary files left
    ply = trimesh.load(tmp_path / "m.ply", process=False)
    assert np.array_equal(ply.vertices, v) and np.array_equal(ply.faces, f)
    assert np.array_equal(ply.visual.vertex_colors[:, :3], colours)
    obj = trimesh.load(tmp_path / "m.obj", process=False)
    assert np.allclose(obj.vertices, v, atol=1e-6) and np.array_equal(obj.faces, f)
    # a failed write leaves the old file
    with pytest.raises(ValueError):
        fusion.write_mesh(tmp_path / "m.ply", None, v, f + len(v))
    assert np.array_equal(trimesh.load(tmp_path / "m.ply", process=False).faces, f)
    fusion.write_mesh(tmp_path / "plain.ply", None, v[:3], np.array([[0, 1, 2]]))
    assert len(trimesh.load(tmp_path / "plain.ply", process=False).faces) == 1


def test_write_point_cloud(tmp_path, clean):
    cloud = clean["cloud"]
    path = fusion.write_point_cloud(tmp_path / "fused.ply", cloud)
    pc = trimesh.load(path, process=False)
    assert np.array_equal(np.asarray(pc.vertices), cloud.points)
    ply = read_ply(path, require_faces=False)
    raw = {**ply.vertex_properties, "nz": ply.normals[:, 2], **dict(zip(("red", "green", "blue"), ply.vertex_colours.T))}
    assert np.array_equal(raw["support"], cloud.support) and np.allclose(raw["nz"], cloud.normals[:, 2], atol=1e-6)
    assert np.array_equal(np.c_[raw["red"], raw["green"], raw["blue"]], cloud.colours)


def test_enclosed_holes_are_kept_large_trims_are_not():
    """Small dropped patches inside the surface are holes (kept); the big dropped region is not."""
    g = np.linspace(0.0, 20.0, 81)  # 0.25 m grid
    x, y = np.meshgrid(g, g, indexing="ij")
    v = np.c_[x.ravel(), y.ravel(), np.zeros(x.size)]
    n = len(g)
    i = (np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]).ravel()
    f = np.concatenate([np.c_[i, i + n, i + 1], np.c_[i + 1, i + n, i + n + 1]])
    hole = (np.abs(v[:, 0] - 5) < 0.6) & (np.abs(v[:, 1] - 5) < 0.6)  # about 1.4 m²
    far = v[:, 0] > 14.0  # a 6 m strip: 120 m²
    keep = meshing.enclosed_holes(v, f, hole | far, max_area=4.0)
    assert keep[hole].all() and not keep[far].any()
    assert not meshing.enclosed_holes(v, f, hole, max_area=0.5).any()
