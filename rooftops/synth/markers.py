"""Ground control points of the synthetic datasets: markers on the ground and ``gcp_list.txt``.

:func:`place_markers` puts ``n`` markers (2 x 2 black-and-white checkerboards,
painted by the renderer: :func:`rooftops.synth.texture.paint_markers`) on open
ground, spread over the flown area: near its four corners, then its centre,
then the middles of its sides, then anywhere; each away from buildings,
trees and cars.  :func:`marker_observations` finds, per marker, the images
where it is seen whole (inside the image with a margin, in front of the
camera, not occluded: rays cast through the scene) and keeps the best
``max_views`` (nadir views first, then those nearest the image centre).
:func:`write_gcp_list` writes them in OpenDroneMap's ``gcp_list.txt`` format.

Pixel convention of ``gcp_list.txt`` (OpenDroneMap / OpenSfM): pixel (0, 0)
is the *centre* of the top-left pixel, x to the right, y down, i.e.
``pixel = COLMAP image coordinate - 0.5`` (COLMAP and
:mod:`rooftops.core.camera` put the top-left pixel's centre at (0.5, 0.5)).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rooftops.core.camera import project

#: the kinds of scene face a marker keeps clear of (everything but the ground)
GROUND_KIND = 0
#: clearance (m) between a marker's corners and any building, tree or car
CLEARANCE_M = 2.0
#: markers lie this many marker sides apart at least
MIN_SEPARATION_SIDES = 4.0
#: the corner targets lie this share of the flown area's extent inside its corners
CORNER_INSET = 0.2
#: candidate positions drawn per target and search radius (share of the flown area's
#: larger side, at least MIN_SEARCH_M); the radius doubles up to SEARCH_ROUNDS times
CANDIDATES = 512
SEARCH_SHARE, MIN_SEARCH_M, SEARCH_ROUNDS = 0.25, 6.0, 4
#: an observation needs the marker's corners this far (px) inside the image, and its
#: projected diagonal at least this long (px)
EDGE_MARGIN_PX = 4.0
MIN_DIAGONAL_PX = 8.0
#: visibility: the centre and a point in each quadrant are tested, tolerance (m)
VISIBILITY_TOLERANCE_M = 0.05
#: OpenDroneMap pixel = COLMAP image coordinate - this
ODM_PIXEL_SHIFT = 0.5
#: seed salts of the placement and of the pixel noise
_PLACE_SALT, _NOISE_SALT = 0x6C9A, 0x6C9B


@dataclass
class Observation:
    """One marker seen in one image.

    marker : index of the marker; image : image name (``nadir/0003.jpg``)
    uv     : (2,) exact COLMAP image coordinates of the marker centre (true camera)
    pixel  : (2,) OpenDroneMap pixel written to gcp_list.txt (uv - 0.5 + noise)
    """

    marker: int
    image: str
    uv: np.ndarray
    pixel: np.ndarray


def marker_names(n: int) -> list[str]:
    return [f"gcp{i + 1:02d}" for i in range(n)]


def _targets(lo: np.ndarray, hi: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 2) aim points: inset corners, centre, side middles, then uniform in the area."""
    a, b = lo + CORNER_INSET * (hi - lo), hi - CORNER_INSET * (hi - lo)
    mid = 0.5 * (lo + hi)
    fixed = np.array([[a[0], a[1]], [b[0], b[1]], [b[0], a[1]], [a[0], b[1]], mid,
                      [mid[0], a[1]], [mid[0], b[1]], [a[0], mid[1]], [b[0], mid[1]]])
    extra = rng.uniform(a, b, size=(max(0, n - len(fixed)), 2))
    return np.concatenate([fixed, extra])[:n]


def place_markers(scene, area_lo, area_hi, n: int, size: float, seed: int) -> np.ndarray:
    """(n, 3) ENU centres (z = 0) of ``n`` markers of side ``size`` (m) on open ground.

    scene            : :class:`rooftops.synth.scene.Scene` (its non-ground faces are kept clear of)
    area_lo, area_hi : (2,) the flown area (exposure centres' plan extent), m
    Deterministic in ``seed``.  Raises ValueError when no free place is found.
    """
    from scipy.spatial import cKDTree

    if n <= 0:
        return np.zeros((0, 3))
    lo, hi = np.asarray(area_lo, float)[:2], np.asarray(area_hi, float)[:2]
    rng = np.random.default_rng([int(seed), _PLACE_SALT])
    solid = scene.faces[scene.kind != GROUND_KIND].reshape(-1)
    tri = scene.vertices[scene.faces[scene.kind != GROUND_KIND]]
    # vertices and face centroids of everything standing on the ground, in plan
    xy = np.concatenate([scene.vertices[np.unique(solid), :2], tri.mean(axis=1)[:, :2]]) if len(solid) else np.zeros((0, 2))
    tree = cKDTree(xy) if len(xy) else None
    clearance = CLEARANCE_M + size / np.sqrt(2.0)
    radius0 = max(SEARCH_SHARE * float(np.max(hi - lo)), MIN_SEARCH_M)
    placed: list[np.ndarray] = []
    for k, target in enumerate(_targets(lo, hi, n, rng)):
        for round_ in range(SEARCH_ROUNDS):
            r = radius0 * 2.0**round_ * np.sqrt(rng.uniform(size=CANDIDATES))
            phi = rng.uniform(0.0, 2.0 * np.pi, size=CANDIDATES)
            cand = target + np.stack([r * np.cos(phi), r * np.sin(phi)], axis=1)
            free = np.ones(len(cand), bool) if tree is None else tree.query(cand, k=1)[0] > clearance
            if placed:
                free &= np.min(np.linalg.norm(cand[:, None] - np.array(placed)[None], axis=2), axis=1) > MIN_SEPARATION_SIDES * size
            if free.any():
                ok = np.flatnonzero(free)
                placed.append(cand[ok[np.argmin(np.linalg.norm(cand[ok] - target, axis=1))]])
                break
        else:
            raise ValueError(f"no open ground for ground control point {k + 1} of {n} near ({target[0]:.1f}, {target[1]:.1f}) m")
    return np.c_[np.array(placed), np.zeros(len(placed))]


def _probe_points(centre: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray]:
    """(4, 3) marker corners and (5, 3) visibility probes (centre, one per quadrant)."""
    h = 0.5 * size
    corners = centre + np.array([[-h, -h, 0], [h, -h, 0], [h, h, 0], [-h, h, 0]])
    probes = np.vstack([centre, centre + 0.5 * (corners - centre)])
    return corners, probes


def marker_observations(renderer, views, markers: np.ndarray, size: float, max_views: int, noise_px: float,
                        seed: int) -> list[Observation]:
    """The observations of gcp_list.txt, sorted by marker then image name.

    renderer  : :class:`rooftops.synth.imaging.SceneRenderer` of the scene (ray casts for occlusion)
    views     : [(image name, camera name, Camera, Pose)] the true cameras
    markers   : (g, 3) marker centres (ENU, m); size : marker side (m)
    max_views : observations kept per marker (nadir views first, then nearest the image centre)
    noise_px  : Gaussian pixel noise (per axis, px), seeded by ``seed``

    A view observes a marker when its four corners project inside the image
    (:data:`EDGE_MARGIN_PX` from the border), in front of the camera, its
    projected diagonal is at least :data:`MIN_DIAGONAL_PX`, and its centre
    and a point in each quadrant are not occluded.
    """
    found = []
    for g, centre in enumerate(np.asarray(markers, float).reshape(-1, 3)):
        corners, probes = _probe_points(centre, size)
        seen = []
        for name, cam_name, cam, pose in views:
            z, uv, _ = project(cam, pose, np.vstack([centre, corners]))
            if (z <= 0).any():
                continue
            m = EDGE_MARGIN_PX
            if ((uv[:, 0] < m) | (uv[:, 1] < m) | (uv[:, 0] > cam.width - m) | (uv[:, 1] > cam.height - m)).any():
                continue
            if min(np.linalg.norm(uv[3] - uv[1]), np.linalg.norm(uv[4] - uv[2])) < MIN_DIAGONAL_PX:
                continue
            if not renderer.visible(pose.centre, probes, VISIBILITY_TOLERANCE_M).all():
                continue
            off = np.hypot(uv[0, 0] - cam.cx, uv[0, 1] - cam.cy) / np.hypot(cam.cx, cam.cy)
            seen.append((cam_name != "nadir", float(off), name, uv[0]))
        for _, _, name, uv in sorted(seen, key=lambda s: (s[0], s[1], s[2]))[:max_views]:
            found.append((g, name, uv))
    found.sort(key=lambda f: (f[0], f[1]))
    noise = np.random.default_rng([int(seed), _NOISE_SALT]).normal(0.0, float(noise_px), size=(len(found), 2))
    return [Observation(g, name, np.asarray(uv, float), np.asarray(uv, float) - ODM_PIXEL_SHIFT + e)
            for (g, name, uv), e in zip(found, noise)]


def write_gcp_list(path, crs: str, geo: np.ndarray, names: list[str], observations: list[Observation]) -> None:
    """OpenDroneMap's ``gcp_list.txt``: the CRS line (``EPSG:<code>``), then one line
    per observation ``geo_x geo_y geo_z pixel_x pixel_y image_name gcp_name``.

    geo : (g, 3) marker centres in ``crs`` (easting, northing, ellipsoidal height, m)
    Pixels in OpenDroneMap's convention (see the module docstring).
    """
    lines = [crs]
    for o in observations:
        x, y, z = geo[o.marker]
        lines.append(f"{x:.4f} {y:.4f} {z:.4f} {o.pixel[0]:.3f} {o.pixel[1]:.3f} {o.image} {names[o.marker]}")
    with open(path, "w", newline="\n") as fh:
        fh.write("\n".join(lines) + "\n")


def read_gcp_list(path) -> tuple[str, list[dict]]:
    """(CRS line, rows) of a gcp_list.txt as :func:`write_gcp_list` writes it; rows hold
    ``geo`` (3,), ``pixel`` (2,), ``image`` and ``name``.  For tests and checks."""
    lines = [ln for ln in open(path).read().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    rows = []
    for i, ln in enumerate(lines[1:], start=2):
        parts = ln.split()
        if len(parts) < 6:
            raise ValueError(f"{path}: line {i}: expected geo_x geo_y geo_z pixel_x pixel_y image_name [gcp_name]")
        rows.append({"geo": np.array(parts[:3], float), "pixel": np.array(parts[3:5], float), "image": parts[5],
                     "name": parts[6] if len(parts) > 6 else None})
    return (lines[0].strip() if lines else ""), rows
