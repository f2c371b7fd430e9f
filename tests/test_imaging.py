"""Procedural textures and photo-like renders (rooftops.synth.texture / imaging)."""

from __future__ import annotations

import cv2  # isort: skip

import numpy as np
import pytest

from rooftops.core.camera import Camera, Pose, camera_rays, undistort
from rooftops.synth import texture
from rooftops.synth.imaging import GAMMA, SKY_HORIZON, SceneRenderer, subpixel_offsets
from rooftops.synth.texture import MATERIALS, MIN_LOCAL_STD, albedo, luminance

W, H = 160, 120
NADIR = Camera(W, H, 150.0, 150.0, 80.0, 60.0)
#: strong barrel distortion: ~ -9 % at the image corners
DISTORTED = Camera(W, H, 150.0, 152.0, 81.3, 58.7, k1=-0.2, k2=0.05, p1=0.001, p2=-0.002)
GROUND = MATERIALS.index("grass")


def square(half: float, z: float = 0.0, x0: float | None = None):
    """Horizontal square (vertices (4, 3), faces (2, 3)); x0 cuts it at x >= x0."""
    lo = -half if x0 is None else x0
    v = np.array([[lo, -half, z], [half, -half, z], [half, half, z], [lo, half, z]], float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def scene(*parts):
    """Concatenate (vertices, faces, material) parts."""
    vs, fs, ms, base = [], [], [], 0
    for v, f, m in parts:
        vs.append(v)
        fs.append(f + base)
        ms.append(np.full(len(f), m))
        base += len(v)
    return np.concatenate(vs), np.concatenate(fs), np.concatenate(ms)


def box(lo, hi):
    """Axis-aligned box: vertices (8, 3), faces (12, 3)."""
    x = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])], float)
    quads = [(1, 3, 7, 5), (0, 4, 6, 2), (2, 6, 7, 3), (0, 1, 5, 4), (4, 5, 7, 6), (0, 2, 3, 1)]
    return x, np.array([[q[0], q[1], q[2]] for q in quads] + [[q[0], q[2], q[3]] for q in quads])


def pixel_centres(camera):
    j, i = np.meshgrid(np.arange(camera.width) + 0.5, np.arange(camera.height) + 0.5)
    return np.stack([j.ravel(), i.ravel()], axis=1)


def back_project(camera, pose, depth):
    """World points (h * w, 3) of every pixel's depth (via the inverse distortion)."""
    xy = undistort(camera, pixel_centres(camera))
    cam = np.c_[xy, np.ones(len(xy))] * depth.reshape(-1, 1)
    return (cam - pose.t) @ pose.R


def bilinear(image, uv):
    """Bilinear samples (n,) of a (h, w) image at pixel positions uv (n, 2) (centres at +0.5)."""
    x, y = uv[:, 0] - 0.5, uv[:, 1] - 0.5
    j, i = np.floor(x).astype(int), np.floor(y).astype(int)
    fx, fy = x - j, y - i
    im = image.astype(np.float64)
    top = im[i, j] * (1 - fx) + im[i, j + 1] * fx
    bottom = im[i + 1, j] * (1 - fx) + im[i + 1, j + 1] * fx
    return top * (1 - fy) + bottom * fy


# --- texture ---------------------------------------------------------------


def material_patch(m: int, size: float = 1.0, step: float = 0.01, origin=(3.0, -2.0, 0.0)):
    """Points (n*n, 3) and normals of a size x size patch of material m at 1 cm:
    roofs pitched 35 degrees, plaster on a wall, the rest level."""
    g = np.arange(0.0, size, step)
    a, b = np.meshgrid(g, g)
    a, b = a.ravel(), b.ravel()
    name = MATERIALS[m]
    if name in ("roof_tiles", "metal"):
        pitch = np.radians(35.0)
        normal = np.array([0.0, -np.sin(pitch), np.cos(pitch)])
        down = np.array([0.0, -np.cos(pitch), -np.sin(pitch)])
        pts = np.c_[a, np.zeros_like(a), np.zeros_like(a)] + b[:, None] * down
    elif name in ("plaster",):
        normal = np.array([0.0, -1.0, 0.0])
        pts = np.c_[a, np.zeros_like(a), -b]
    else:
        normal = np.array([0.0, 0.0, 1.0])
        pts = np.c_[a, b, np.zeros_like(a)]
    return pts + origin, np.tile(normal, (len(pts), 1)), len(g)


def test_albedo_shape_range_and_determinism():
    rng = np.random.default_rng(0)
    k = 5000
    points = rng.uniform(-50, 50, (k, 3))
    normals = rng.normal(size=(k, 3))
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    material = rng.integers(0, len(MATERIALS), k)
    a = albedo(material, points, normals, seed=7)
    assert a.shape == (k, 3) and a.dtype == np.float32
    assert a.min() >= 0.0 and a.max() <= 1.0
    assert np.array_equal(a, albedo(material, points, normals, seed=7))
    # point by point: a subset and a reordering give the same colours
    order = rng.permutation(k)[:777]
    assert np.array_equal(a[order], albedo(material[order], points[order], normals[order], seed=7))
    other = albedo(material, points, normals, seed=8)
    assert np.abs(other - a).mean() > 0.02


def test_albedo_rejects_bad_material():
    with pytest.raises(ValueError):
        albedo([len(MATERIALS)], np.zeros((1, 3)), [[0, 0, 1.0]], seed=0)


@pytest.mark.parametrize("m", range(len(MATERIALS)), ids=MATERIALS)
def test_every_material_has_local_contrast(m):
    """Luminance std in 16 cm windows at 1 cm sampling >= MIN_LOCAL_STD in 95 % of the windows."""
    points, normals, n = material_patch(m)
    for seed in (0, 1):
        lum = luminance(albedo(np.full(len(points), m), points, normals, seed=seed)).reshape(n, n)
        mean = cv2.blur(lum, (16, 16))
        std = np.sqrt(np.maximum(cv2.blur(lum * lum, (16, 16)) - mean * mean, 0.0))[8:-8, 8:-8]
        assert np.percentile(std, 5) >= MIN_LOCAL_STD, (MATERIALS[m], seed)


def test_materials_differ_in_colour():
    means = []
    for m in range(len(MATERIALS)):
        points, normals, _ = material_patch(m)
        means.append(albedo(np.full(len(points), m), points, normals, seed=0).mean(axis=0))
    means = np.array(means)
    gaps = np.linalg.norm(means[:, None] - means[None], axis=2) + np.eye(len(means))
    assert gaps.min() > 0.05


def test_footprint_band_limits_the_texture():
    points, normals, n = material_patch(MATERIALS.index("asphalt"))
    m = np.full(len(points), MATERIALS.index("asphalt"))
    sharp = luminance(albedo(m, points, normals, seed=0)).reshape(n, n)
    blurred = luminance(albedo(m, points, normals, seed=0, footprint=np.full(len(points), 0.2))).reshape(n, n)
    def fine(x):
        return np.abs(np.diff(x, axis=1)).mean()

    assert fine(blurred) < 0.3 * fine(sharp)


def test_one_colour_per_car_with_anchor():
    car = MATERIALS.index("car")
    # a car straddling a colour cell border: without anchor two colours, with it one
    x = np.linspace(texture.CAR_CELL - 2.0, texture.CAR_CELL + 2.0, 400)
    points = np.c_[x, np.full_like(x, 0.3), np.full_like(x, 1.2)]
    normals = np.tile([0.0, 0.0, 1.0], (len(x), 1))
    anchor = np.tile([texture.CAR_CELL + 0.1, 0.3, 0.7], (len(x), 1))
    fixed = albedo(np.full(len(x), car), points, normals, seed=3, anchor=anchor)
    coarse = fixed.reshape(8, 50, 3).mean(axis=1)
    assert np.abs(coarse - coarse.mean(axis=0)).max() < 0.08


# --- rays and distortion ---------------------------------------------------


def test_subpixel_offsets_are_stratified_and_n_rooks():
    assert np.array_equal(subpixel_offsets(1), [[0.0, 0.0]])
    for s in (2, 3, 4):
        o = subpixel_offsets(s)
        assert o.shape == (s * s, 2) and np.allclose(o.mean(axis=0), 0.0)
        assert (np.abs(o) < 0.5).all()
        for axis in (0, 1):  # one sample per fine row / column
            assert len(np.unique(np.floor((o[:, axis] + 0.5) * s * s))) == s * s
        cells = np.floor((o + 0.5) * s).astype(int)
        assert len({tuple(c) for c in cells}) == s * s  # one per coarse cell


def test_undistort_inverts_the_camera_model():
    uv = np.concatenate([pixel_centres(DISTORTED), [[0.0, 0.0], [W, H], [W, 0.0], [0.0, H]]])
    xy = undistort(DISTORTED, uv)
    back = DISTORTED.project(np.c_[xy, np.ones(len(xy))])
    assert np.abs(back - uv).max() < 1e-6
    rays = camera_rays(DISTORTED)
    assert rays.shape == (3, W * H) and rays.dtype == np.float32 and not rays.flags.writeable
    assert np.allclose(rays[2], 1.0)


# --- renders ---------------------------------------------------------------


def test_determinism_and_seed():
    v, f, m = scene((*square(30.0), GROUND), (*box((-2, -2, 0), (2, 3, 3)), MATERIALS.index("plaster")))
    pose = Pose.look_at((1.0, -9.0, 9.0), (0.0, 1.0, -1.0))
    a_img, a_depth = SceneRenderer(v, f, m, seed=5).render(DISTORTED, pose)
    b_img, b_depth = SceneRenderer(v, f, m, seed=5).render(DISTORTED, pose)
    assert a_img.shape == (H, W, 3) and a_img.dtype == np.uint8
    assert a_depth.shape == (H, W) and a_depth.dtype == np.float32
    assert np.array_equal(a_img, b_img) and np.array_equal(a_depth, b_depth)
    c_img, c_depth = SceneRenderer(v, f, m, seed=6).render(DISTORTED, pose)
    assert np.array_equal(a_depth, c_depth)
    assert np.abs(a_img.astype(int) - c_img.astype(int)).mean() > 3.0


@pytest.mark.parametrize("height", [7.5, 31.0])
def test_nadir_depth_is_the_distance_to_the_plane(height):
    v, f, m = scene((*square(200.0, z=2.0), GROUND))
    pose = Pose.look_at((3.0, -1.0, 2.0 + height), (0.0, 0.0, -1.0))
    for camera in (NADIR, DISTORTED):
        _, depth = SceneRenderer(v, f, m, seed=0).render(camera, pose)
        assert np.abs(depth / height - 1.0).max() < 1e-3


def test_back_projected_depth_lies_on_the_plane_and_matches_projection():
    """Tilted camera, strong distortion: every pixel's depth back-projects onto
    the plane, and world points projected with Camera.project land on pixels
    whose (interpolated) depth is their camera-frame z."""
    plane_z = 0.5
    v, f, m = scene((*square(100.0, z=plane_z), GROUND))
    pose = Pose.look_at((2.0, -6.0, 10.0), (0.2, 0.8, -1.0))
    _, depth = SceneRenderer(v, f, m, seed=0).render(DISTORTED, pose, samples=1)
    assert (depth > 0).all()
    world = back_project(DISTORTED, pose, depth)
    assert np.abs(world[:, 2] - plane_z).max() < 1e-4 * depth.max()

    rng = np.random.default_rng(1)
    centre = world.mean(axis=0)
    p = np.c_[rng.uniform(-4, 4, (400, 2)) + centre[:2], np.full(400, plane_z)]
    cam = pose.to_camera(p)
    uv = DISTORTED.project(cam)
    inside = (uv[:, 0] > 1) & (uv[:, 0] < W - 1) & (uv[:, 1] > 1) & (uv[:, 1] < H - 1)
    assert inside.sum() > 100
    uv, z = uv[inside], cam[inside, 2]
    assert np.abs(bilinear(depth, uv) / z - 1.0).max() < 1e-3


def test_small_object_shows_where_the_camera_projects_it():
    v, f, m = scene((*square(50.0), GROUND), (*box((0.6, 0.4, 0.0), (0.9, 0.7, 0.8)), MATERIALS.index("car")))
    height = 6.0
    pose = Pose.look_at((0.0, 0.0, height), (0.0, 0.0, -1.0))
    _, depth = SceneRenderer(v, f, m, seed=0).render(DISTORTED, pose)
    top = np.array([[0.75, 0.55, 0.8]])
    u, v_ = DISTORTED.project(pose.to_camera(top))[0]
    j, i = int(u), int(v_)
    assert depth[i, j] == pytest.approx(height - 0.8, rel=1e-4)
    on_top = np.abs(depth - (height - 0.8)) < 1e-3
    assert 40 <= on_top.sum() <= 100  # the 0.3 m top is about 8.5 px wide
    ii, jj = np.nonzero(on_top)
    assert abs(ii.mean() + 0.5 - v_) < 0.7 and abs(jj.mean() + 0.5 - u) < 0.7
    for di, dj in ((0, 10), (0, -10), (10, 0), (-10, 0)):
        assert depth[i + di, j + dj] == pytest.approx(height, rel=1e-3)


def edge_scene(camera, x0=0.352):
    """Ground only at x >= x0 seen from 8 m straight above (0, 0): the edge is
    a straight world line; its image bends with the distortion."""
    v, f, m = scene((*square(60.0, x0=x0), GROUND))
    pose = Pose.look_at((0.0, 0.0, 8.0), (0.0, 0.0, -1.0))
    return SceneRenderer(v, f, m, seed=2), pose


def test_distortion_bends_edges_as_the_model_predicts():
    x0 = -3.8  # the edge runs near the image's left border, where distortion is strong
    renderer, pose = edge_scene(DISTORTED, x0=x0)
    _, depth = renderer.render(DISTORTED, pose, samples=1)
    hit = depth > 0
    rows = np.arange(H)
    first = hit.argmax(axis=1)  # first hit column per row (ground is right of the edge)
    # where the model puts the world line x = x0 on each row: project points along it
    ys = np.linspace(-10, 10, 4001)
    cam = pose.to_camera(np.c_[np.full_like(ys, x0), ys, np.zeros_like(ys)])
    uv = DISTORTED.project(cam)
    order = np.argsort(uv[:, 1])
    expected = np.interp(rows + 0.5, uv[order, 1], uv[order, 0])
    straight = np.interp(rows + 0.5, (cam[:, 1] / cam[:, 2] * DISTORTED.fy + DISTORTED.cy)[order],
                         (cam[:, 0] / cam[:, 2] * DISTORTED.fx + DISTORTED.cx)[order])
    assert np.ptp(expected) > 1.5  # the straight line is curved in the image
    assert np.abs(expected - straight).min() > 2.0  # and moved from where a pinhole puts it
    # the first hit pixel centre lies right of the curve, within a pixel
    gap = first + 0.5 - expected
    assert ((gap >= 0) & (gap < 1.0)).all()


def test_antialiasing_mixes_edge_pixels():
    renderer, pose = edge_scene(NADIR)
    sky = np.rint(255 * SKY_HORIZON ** (1 / GAMMA)).astype(int)
    one, depth1 = renderer.render(NADIR, pose, samples=1)
    aa, depth2 = renderer.render(NADIR, pose, samples=2)
    assert np.array_equal(depth1, depth2)  # depth is the centre ray's either way
    miss = depth1 == 0
    # one ray per pixel: every missing pixel is plain sky
    assert (np.abs(one[miss].astype(int) - sky) <= 1).all()
    # 2 x 2 rays: the column left of the edge mixes sky and ground
    mixed = np.abs(aa[miss].astype(int) - sky).max(axis=1) > 8
    assert mixed.sum() >= H - 2
    edge_col = miss.sum(axis=1)  # first ground column per row
    rows = np.arange(H)
    left, right = aa[rows, edge_col - 1].astype(int), aa[rows, edge_col + 3].astype(int)
    inner = np.abs(left - sky).sum(axis=1) < np.abs(right - sky).sum(axis=1)
    assert inner.mean() > 0.9
    assert renderer.supersampled < 0.2 * W * H
    full, _ = renderer.render(NADIR, pose, samples=2, adaptive=False)
    assert np.abs(full.astype(int) - aa.astype(int)).mean() < 2.0


def test_shadows_darken_the_ground_behind_an_object():
    plate = box((-1.0, -1.0, 2.0), (1.0, 1.0, 2.1))
    v, f, m = scene((*square(40.0), GROUND), (*plate, MATERIALS.index("metal")))
    pose = Pose.look_at((-2.0, 0.0, 12.0), (0.0, 0.0, -1.0))
    kw = {"sun_azimuth_deg": 90.0, "sun_elevation_deg": 45.0}  # sun in the east: shadow 2 m west
    lit_img, depth = SceneRenderer(v, f, m, seed=0, shadows=False, **kw).render(NADIR, pose)
    shadow_img, _ = SceneRenderer(v, f, m, seed=0, **kw).render(NADIR, pose)
    world = back_project(NADIR, pose, depth).reshape(H, W, 3)
    ground = np.abs(world[..., 2]) < 1e-3
    in_shadow = ground & (np.abs(world[..., 0] + 2.0) < 0.7) & (np.abs(world[..., 1]) < 0.7)
    sunny = ground & ((np.abs(world[..., 0] + 2.0) > 1.4) | (np.abs(world[..., 1]) > 1.4))
    assert in_shadow.sum() > 50 and sunny.sum() > 1000
    ratio = shadow_img[in_shadow].astype(float).mean() / lit_img[in_shadow].astype(float).mean()
    assert ratio < 0.75
    interior = sunny & ~cv2.dilate((~sunny).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)
    assert np.array_equal(shadow_img[interior], lit_img[interior])


def test_renderer_rejects_bad_input():
    v, f = square(1.0)
    with pytest.raises(ValueError):
        SceneRenderer(v, f, [0], seed=0)
    with pytest.raises(ValueError):
        SceneRenderer(v, f, [0, len(MATERIALS)], seed=0)
    with pytest.raises(ValueError):
        SceneRenderer(v, np.zeros((0, 3), int), [], seed=0)
    with pytest.raises(ValueError):
        subpixel_offsets(0)


def test_far_offset_scene_keeps_precision():
    """Vertices far from the origin (recentred before the float32 cast)."""
    shift = np.array([1000.0, -800.0, 40.0])
    v, f, m = scene((*square(50.0), GROUND))
    pose = Pose.look_at(shift + (0.0, 0.0, 9.0), (0.0, 0.0, -1.0))
    _, depth = SceneRenderer(v + shift, f, m, seed=0).render(NADIR, pose)
    assert np.abs(depth - 9.0).max() < 1e-4
