"""The dense stage across flight geometries (altitude, oblique tilt, overlap, image size),
not one preset's flight plan.

- Pair rectification (:func:`rooftops.recon.rectify.rectify`) on a 3 x 3 grid of
  five-camera exposures over a ground plane and a tall building, built in code
  (no rendering): every pair the source selection picks is rectified, its SGBM
  window covers the residual parallax of the points it is expected to see, and
  its rectified resolution is never lowered to fit a fixed pixel count.  A fixed
  128 px range (the default before 2026-12-16) fails the independent flight of
  the issue (40 m, 42 deg, 60 % overlap, a 7 m eave): pairs downscaled to half
  resolution or dropped.
- (slow) Depth maps of a rendered flight at such a geometry, with the true
  cameras: the share of the true roof that gets a correct depth.
"""

from __future__ import annotations


import cv2  # noqa: F401  (before pycolmap)
import numpy as np
import pytest

from rooftops.config import DenseConfig
from rooftops.core.camera import Camera, Pose
from rooftops.recon.rectify import DISPARITY_MULTIPLE, disparity_cap, rectify
from rooftops.recon.sources import MIN_VIEW_POINTS, depth_ranges, select_sources
from rooftops.recon.stereo import _range_points, _visible_points
from rooftops.recon.views import View

#: the dense stage's image size (DenseConfig.max_image_size)
DENSE_SIZE = DenseConfig().max_image_size
#: focal lengths / sensor width of the synthetic rig (mm)
NADIR_MM, OBLIQUE_MM, SENSOR_MM = 8.8, 10.5, 13.2
#: the building: length, width, eave height, ridge rise (m)
BUILDING = (20.0, 10.0, 7.0, 2.5)
#: ground points spread over +- this (m)
GROUND = 60.0
#: the flights: altitude (m), oblique tilt (deg), front / side overlap, image size (px),
#: and the share of the selected pairs that must keep their full rectified resolution
FLIGHTS = [
    (40.0, 42.0, 0.6, 0.6, (1000, 750), 1.0),  # the independent flight of the issue
    (37.3, 45.0, 0.8, 0.6, (800, 600), 1.0),  # the workflow's presets
    (30.0, 35.0, 0.5, 0.5, (640, 480), 1.0),  # low, steep obliques, sparse overlap
    (60.0, 50.0, 0.7, 0.4, (1600, 1200), 1.0),  # high, flat obliques, large images
    # low: the roof at 9.5 m is at less than half the camera distance of the ground, and
    # triangulation angles reach 60 deg; a few pairs need more than the image's width
    (25.0, 45.0, 0.6, 0.5, (1200, 900), 0.9),
]
#: no pair is rectified below this share of its resolution
MIN_SCALE = 0.6


def _rig_views(altitude, tilt, front, side, size, grid=3):
    """Views (blank images) of a grid x grid serpentine of five-camera exposures,
    spaced by the overlaps of the nadir footprint, downscaled as the dense stage does."""
    width, height = size
    scale = min(1.0, DENSE_SIZE / max(width, height))
    w, h = round(width * scale), round(height * scale)
    gsd = altitude / (NADIR_MM / SENSOR_MM * width)
    along, across = (1 - front) * height * gsd, (1 - side) * width * gsd
    c, s = np.cos(np.radians(tilt)), np.sin(np.radians(tilt))
    down, up = np.array([0.0, 0.0, -1.0]), np.array([0.0, 0.0, 1.0])
    fwd, right = np.array([0.0, 1.0, 0.0]), np.array([1.0, 0.0, 0.0])
    dirs = {"nadir": (down, fwd), "forward": (c * down + s * fwd, up), "backward": (c * down - s * fwd, up),
            "left": (c * down - s * right, up), "right": (c * down + s * right, up)}
    views = []
    for i in range(grid):
        for j in range(grid):
            centre = np.array([(i - (grid - 1) / 2) * across, (j - (grid - 1) / 2) * along, altitude])
            for name, (view, hint) in dirs.items():
                f = (NADIR_MM if name == "nadir" else OBLIQUE_MM) / SENSOR_MM * w
                views.append(View(f"{name}/{i}{j}", Camera(w, h, f, f, w / 2, h / 2),
                                  Pose.look_at(centre, view, hint), np.zeros((h, w, 3), np.uint8)))
    return views


def _scene(seed=0):
    """(k, 3) sparse-model stand-in: ground points and the gable roof of BUILDING."""
    rng = np.random.default_rng(seed)
    length, width, eave, rise = BUILDING
    g = rng.uniform(-GROUND, GROUND, (6000, 2))
    b = rng.uniform([-length / 2, -width / 2], [length / 2, width / 2], (3000, 2))
    roof = np.c_[b, eave + rise * (1 - np.abs(b[:, 1]) / (width / 2))]
    return np.r_[np.c_[g, np.zeros(len(g))], roof]


def _pairs(views, points, config):
    """Per selected pair (reference, source, expected points, rectification)."""
    ranges = depth_ranges(views, points)
    sources = select_sources(views, points, config.num_sources)
    out = []
    for k, v in enumerate(views):
        expected = _visible_points(v, points, ranges[k])
        if len(expected) < MIN_VIEW_POINTS:
            expected = _range_points(v, ranges[k])
        for s in sources[k]:
            out.append((v, views[s], expected, rectify(v, views[s], expected, config.num_disparities,
                                                          config.max_disparity_share)))
    return out


def _window_coverage(rect, ref, points):
    """Share of points (k, 3) seen by the reference whose true disparity falls inside the
    SGBM window of the rectification (the residual after the prewarp in [0, N))."""
    q = (points - ref.pose.centre) @ rect.rotation.T  # rectified frame, reference at the origin
    q = q[q[:, 2] > 0]
    x = rect.focal * q[:, 0] / q[:, 2] + rect.cx
    y = rect.focal * q[:, 1] / q[:, 2] + rect.cy
    width, height = rect.size
    inside = (x >= 0) & (x < width) & (y >= 0) & (y < height)
    d = rect.focal * rect.baseline / q[inside, 2]
    a, b, c = rect.plane
    sgbm = (d - (a * x[inside] + b * y[inside] + c)) / (1.0 - a)
    return float(((sgbm >= 0) & (sgbm < rect.num_disparities)).mean())


def test_disparity_cap_scales_with_the_image():
    assert disparity_cap(800, 1024, 0.5) == 400
    assert disparity_cap(1600, 1024, 0.5) == 800
    assert disparity_cap(320, 1024, 0.5) == 160
    assert disparity_cap(800, DenseConfig().num_disparities, DenseConfig().max_disparity_share) == 592
    assert disparity_cap(800, 128, 0.5) == 128  # num_disparities stays a ceiling
    assert disparity_cap(800, 128, None) == 128
    assert disparity_cap(10, 1024, 0.5) == DISPARITY_MULTIPLE
    assert disparity_cap(800, 1024, 0.5) % DISPARITY_MULTIPLE == 0


@pytest.mark.parametrize("altitude, tilt, front, side, size, full", FLIGHTS)
def test_pairs_keep_their_resolution_across_flights(altitude, tilt, front, side, size, full):
    """Every selected pair is rectified, (the share ``full`` of them) at the resolution
    the image area allows (the disparity range does not lower it, never below
    MIN_SCALE), and its window covers >= 98 % of the points."""
    views = _rig_views(altitude, tilt, front, side, size)
    points = _scene()
    config = DenseConfig()
    pairs = _pairs(views, points, config)
    assert len(pairs) >= 3 * len(views)
    dropped = [(r.name, s.name) for r, s, _, rect in pairs if rect is None]
    assert not dropped, f"unrectified pairs: {dropped[:5]}"
    kept = 0
    for ref, src, expected, rect in pairs:
        unlimited = rectify(ref, src, expected, 4096)
        scale = rect.focal / unlimited.focal
        assert scale >= MIN_SCALE, f"{ref.name}-{src.name}: rectified at {scale:.2f} of its resolution"
        kept += scale >= 1.0 - 1e-9
        assert rect.num_disparities <= disparity_cap(ref.camera.width, config.num_disparities, config.max_disparity_share)
        assert _window_coverage(rect, ref, expected) >= 0.98, f"{ref.name}-{src.name}"
    assert kept >= full * len(pairs), f"{len(pairs) - kept} of {len(pairs)} pairs lowered"


def test_a_fixed_pixel_range_fails_the_independent_flight():
    """The old default (128 px whatever the geometry) downscales or drops the pairs of
    the issue's flight: what the test above guards against."""
    views = _rig_views(*FLIGHTS[0][:5])
    points = _scene()
    old = DenseConfig(num_disparities=128, max_disparity_share=1.0)
    pairs = _pairs(views, points, old)
    lowered = 0
    for ref, src, expected, rect in pairs:
        unlimited = rectify(ref, src, expected, 4096)
        lowered += rect is None or rect.focal < 0.95 * unlimited.focal
    assert lowered >= 0.1 * len(pairs)


def test_same_flight_at_another_image_size_pairs_the_same():
    """The window is a share of the image: the flight at 640 x 480 and at 1600 x 1200
    rectifies the same pairs at the same relative resolution."""
    points = _scene()
    config = DenseConfig()
    small = _pairs(_rig_views(40.0, 42.0, 0.6, 0.6, (640, 480)), points, config)
    large = _pairs(_rig_views(40.0, 42.0, 0.6, 0.6, (1600, 1200)), points, config)
    assert [(r.name, s.name) for r, s, _, _ in small] == [(r.name, s.name) for r, s, _, _ in large]
    for (rs, _, _, a), (rl, _, _, b) in zip(small, large):
        assert (a is None) == (b is None)
        if a is not None:
            assert a.focal / rs.camera.fx == pytest.approx(b.focal / rl.camera.fx, abs=0.02)
