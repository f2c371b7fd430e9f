"""The five-camera oblique rig and the flight plan over a scene.

The rig is one nadir camera and four obliques tilted ``oblique_tilt_deg``
forward, back, left and right of the flight direction, all at the rig's
centre (no lever arms).  The nadir camera's image top points along the
flight direction.

The flight plan: altitude = GSD x nadir focal length (px) above the ground
(z = 0); nadir image footprint W x H = (width x GSD, height x GSD), the long
side across the lines; exposure spacing (1 - front overlap) x H along the
lines and line spacing (1 - side overlap) x W, over the buildings' extent
plus a margin, flown as a serpentine.  With ``images`` set: when the area
needs more, a smaller grid about its centre keeps the overlaps; when it
needs fewer, both spacings shrink by one factor (more overlap).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rooftops.config import ConfigError, FlightConfig, RigConfig
from rooftops.core.camera import Camera, Pose

#: the rig's cameras, in order; the first is the rig's reference sensor
CAMERAS = ("nadir", "forward", "backward", "left", "right")
#: the most images a flight plan may hold (the largest ``flight.images``)
MAX_IMAGES = 10_000
#: spacing scale factors tried when a number of images is asked for
SCALE_GRID = np.exp(np.linspace(np.log(0.2), np.log(5.0), 400))


def rig_cameras(config: RigConfig) -> dict[str, Camera]:
    """Intrinsics of the five cameras (principal point at the image centre)."""
    out = {}
    for name in CAMERAS:
        focal = config.nadir_focal_mm if name == "nadir" else config.oblique_focal_mm
        f = focal / config.sensor_width_mm * config.width
        out[name] = Camera(config.width, config.height, f, f, config.width / 2, config.height / 2,
                           config.k1, config.k2, 0.0, 0.0, config.sensor_width_mm)
    return out


def _directions(heading_deg: float, tilt_deg: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Viewing direction and image-up hint (world) of each camera for a flight direction."""
    h = np.radians(heading_deg)
    fwd = np.array([np.sin(h), np.cos(h), 0.0])
    right = np.array([np.cos(h), -np.sin(h), 0.0])
    down = np.array([0.0, 0.0, -1.0])
    up = np.array([0.0, 0.0, 1.0])
    c, s = np.cos(np.radians(tilt_deg)), np.sin(np.radians(tilt_deg))
    return {
        "nadir": (down, fwd),
        "forward": (c * down + s * fwd, up),
        "backward": (c * down - s * fwd, up),
        "left": (c * down - s * right, up),
        "right": (c * down + s * right, up),
    }


@dataclass
class Exposure:
    """One trigger of the rig: its index, line, centre (3,), and the pose of each camera."""

    index: int
    line: int
    centre: np.ndarray
    poses: dict


@dataclass
class FlightPlan:
    altitude: float
    along_spacing: float
    line_spacing: float
    front_overlap: float
    side_overlap: float
    exposures: list

    @property
    def n_images(self) -> int:
        return len(self.exposures) * len(CAMERAS)


def _grid(extent_along: float, extent_across: float, along: float, across: float) -> tuple[int, int]:
    return int(np.ceil(extent_across / across)) + 1, int(np.ceil(extent_along / along)) + 1


def flight_plan(xy_min, xy_max, rig: RigConfig, config: FlightConfig, seed: int = 0) -> FlightPlan:
    """Exposures covering the rectangle ``xy_min``..``xy_max`` (m) plus the margin."""
    cams = rig_cameras(rig)
    altitude = config.gsd * cams["nadir"].fx
    foot_across, foot_along = rig.width * config.gsd, rig.height * config.gsd
    along0 = (1.0 - config.front_overlap) * foot_along
    across0 = (1.0 - config.side_overlap) * foot_across
    h = np.radians(config.heading_deg)
    fwd, right = np.array([np.sin(h), np.cos(h)]), np.array([np.cos(h), -np.sin(h)])
    lo, hi = np.asarray(xy_min, float) - config.margin, np.asarray(xy_max, float) + config.margin
    corners = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]])
    centre = corners.mean(axis=0)
    a, c = (corners - centre) @ fwd, (corners - centre) @ right
    ext_along, ext_across = np.ptp(a), np.ptp(c)
    along, across = along0, across0
    n_lines, n_shots = _grid(ext_along, ext_across, along, across)
    target = int(round(config.images / len(CAMERAS)))
    if config.images > 0 and n_lines * n_shots > target:
        # fewer images than the area needs: keep the overlaps, fly a smaller grid about the centre
        # (grids of more lines than the target hold more images than it: never the choice)
        pairs = [(lines, min(n_shots, max(target // lines, 1))) for lines in range(1, min(n_lines, max(target, 1)) + 1)]
        n_lines, n_shots = max(pairs, key=lambda p: (p[0] * p[1] <= max(target, 1), p[0] * p[1], -abs(p[0] * across - p[1] * along)))
    elif config.images > 0:
        # more images than the area needs: denser exposures (more overlap)
        counts = np.array([np.prod(_grid(ext_along, ext_across, along0 * k, across0 * k)) for k in SCALE_GRID])
        scale = float(SCALE_GRID[np.argmin(np.abs(counts - target) + 1e-9 * (SCALE_GRID > 1))])
        along, across = along0 * scale, across0 * scale
        n_lines, n_shots = _grid(ext_along, ext_across, along, across)
    if n_lines * n_shots * len(CAMERAS) > MAX_IMAGES:
        raise ConfigError(
            f"the flight plan needs {n_lines * n_shots * len(CAMERAS):,} images ({n_lines} lines of {n_shots} exposures "
            f"x {len(CAMERAS)} cameras at flight.gsd {config.gsd:g} m/px), more than {MAX_IMAGES:,}: raise flight.gsd, "
            "lower the overlaps or set flight.images")
    rng = np.random.default_rng(seed + 7)
    exposures = []
    dirs_fwd = _directions(config.heading_deg, rig.oblique_tilt_deg)
    dirs_back = _directions(config.heading_deg + 180.0, rig.oblique_tilt_deg)
    for line in range(n_lines):
        offset = (line - (n_lines - 1) / 2) * across
        shots = range(n_shots) if line % 2 == 0 else range(n_shots - 1, -1, -1)
        dirs = dirs_fwd if line % 2 == 0 else dirs_back  # the rig turns with the aircraft
        for k in shots:
            pos = centre + right * offset + fwd * ((k - (n_shots - 1) / 2) * along)
            xyz = np.r_[pos, altitude] + rng.normal(scale=config.position_noise_m, size=3)
            tilt = _small_rotation(rng, config.attitude_noise_deg)
            poses = {name: Pose.look_at(xyz, tilt @ view, tilt @ up) for name, (view, up) in dirs.items()}
            exposures.append(Exposure(len(exposures), line, xyz, poses))
    return FlightPlan(altitude, along, across, 1.0 - along / foot_along, 1.0 - across / foot_across, exposures)


def _small_rotation(rng: np.random.Generator, sigma_deg: float) -> np.ndarray:
    """A random rotation (3, 3) of about ``sigma_deg`` (identity for 0)."""
    if sigma_deg <= 0:
        return np.eye(3)
    w = np.radians(rng.normal(scale=sigma_deg, size=3))
    theta = np.linalg.norm(w)
    k = w / theta
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(theta) * K + (1 - np.cos(theta)) * K @ K


def sensor_from_rig(plan: FlightPlan) -> dict[str, Pose]:
    """Each camera's pose relative to the nadir camera (constant over the flight)."""
    e = plan.exposures[0]
    ref = e.poses["nadir"]
    out = {}
    for name, p in e.poses.items():
        R = p.R @ ref.R.T
        out[name] = Pose(R, p.t - R @ ref.t)
    return out
