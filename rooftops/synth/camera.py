"""Cameras of the synthetic datasets, in COLMAP's conventions.

- Intrinsics: COLMAP's ``OPENCV`` model (fx, fy, cx, cy, k1, k2, p1, p2);
  ``PINHOLE`` when there is no distortion.  Pixel coordinates put the
  upper-left corner of the image at (0, 0), so the centre of pixel
  (row i, column j) is (j + 0.5, i + 0.5).
- Poses: world-to-camera, ``x_cam = R @ x_world + t``; the camera looks
  along its +z axis, x to the right of the image, y down.  The camera
  centre in the world is ``-R.T @ t``.

The world frame is local, metric, z up, x east, y north (ENU about the
dataset's geographic origin).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Camera:
    """Intrinsics: image size (px), focal lengths and principal point (px),
    OpenCV radial-tangential distortion, and the sensor width (mm) that
    turns the focal length into millimetres for EXIF."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    k1: float = 0.0
    k2: float = 0.0
    p1: float = 0.0
    p2: float = 0.0
    sensor_width_mm: float = 13.2

    @property
    def model(self) -> str:
        return "PINHOLE" if not any((self.k1, self.k2, self.p1, self.p2)) else "OPENCV"

    @property
    def params(self) -> list[float]:
        """COLMAP parameter list of :attr:`model`."""
        base = [self.fx, self.fy, self.cx, self.cy]
        return base if self.model == "PINHOLE" else base + [self.k1, self.k2, self.p1, self.p2]

    @property
    def focal_mm(self) -> float:
        return self.fx * self.sensor_width_mm / self.width

    def distort(self, xy: np.ndarray) -> np.ndarray:
        """Normalised image coordinates (n, 2) -> distorted normalised coordinates (n, 2)."""
        x, y = xy[:, 0], xy[:, 1]
        r2 = x * x + y * y
        radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2
        xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return np.stack([xd, yd], axis=1)

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Pixel coordinates (n, 2) of camera-frame points (n, 3) (z > 0)."""
        xy = points_cam[:, :2] / points_cam[:, 2:3]
        d = self.distort(xy)
        return np.stack([self.fx * d[:, 0] + self.cx, self.fy * d[:, 1] + self.cy], axis=1)


@dataclass(frozen=True)
class Pose:
    """World-to-camera rotation R (3, 3) and translation t (3,)."""

    R: np.ndarray
    t: np.ndarray

    @property
    def centre(self) -> np.ndarray:
        return -self.R.T @ self.t

    @staticmethod
    def look_at(centre: np.ndarray, forward: np.ndarray, up_hint=(0.0, 0.0, 1.0)) -> "Pose":
        """Pose of a camera at ``centre`` looking along ``forward`` (image up towards ``up_hint``)."""
        z = np.asarray(forward, float)
        z = z / np.linalg.norm(z)
        x = np.cross(z, up_hint)
        if np.linalg.norm(x) < 1e-9:  # looking straight along the hint: image up is north
            x = np.cross(z, (0.0, 1.0, 0.0))
        x /= np.linalg.norm(x)
        y = np.cross(z, x)
        R = np.stack([x, y, z])
        return Pose(R, -R @ np.asarray(centre, float))

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (n, 3) in the camera frame (n, 3)."""
        return points @ self.R.T + self.t
