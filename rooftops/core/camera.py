"""The camera model of rooftops (real and synthetic cameras alike), in COLMAP's conventions.

- Intrinsics: COLMAP's ``OPENCV`` model (fx, fy, cx, cy, k1, k2, p1, p2);
  ``PINHOLE`` when there is no distortion.  Pixel coordinates put the
  upper-left corner of the image at (0, 0), so the centre of pixel
  (row i, column j) is (j + 0.5, i + 0.5).
- Poses: world-to-camera, ``x_cam = R @ x_world + t``; the camera looks
  along its +z axis, x to the right of the image, y down.  The camera
  centre in the world is ``-R.T @ t``.

The world frame is local, metric, z up, x east, y north (ENU about the
dataset's geographic origin).

The one camera projection of the package is :func:`project` (world points
(n, 3) -> depths (n,), pixels (n, 2), in-image flags (n,)), built on
:meth:`Camera.pixel_coordinates` (normalised -> pixel coordinates, with
distortion); the one pixel ray grid is :func:`camera_rays` (its inverse,
per pixel centre, through :func:`undistort`).
"""

from __future__ import annotations

import dataclasses
import functools
from dataclasses import dataclass

import cv2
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
        return np.stack(self._distorted(xy[:, 0], xy[:, 1]), axis=1)

    def _distorted(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distorted normalised coordinates of normalised ones, component arrays of any (same) shape."""
        r2 = x * x + y * y
        radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2
        xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x)
        yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y
        return xd, yd

    def pixel_coordinates(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (u, v) of normalised image coordinates (x, y) = (X/Z, Y/Z):
        component arrays of any (same) shape, distortion applied (none for PINHOLE)."""
        if self.model != "PINHOLE":
            x, y = self._distorted(x, y)
        return self.fx * x + self.cx, self.fy * y + self.cy

    def project(self, points_cam: np.ndarray) -> np.ndarray:
        """Pixel coordinates (n, 2) of camera-frame points (n, 3) (z > 0)."""
        xy = points_cam[:, :2] / points_cam[:, 2:3]
        return np.stack(self.pixel_coordinates(xy[:, 0], xy[:, 1]), axis=1)


def fit_camera(camera: Camera, height: int, width: int) -> Camera:
    """``camera`` scaled to an image of ``height`` x ``width`` px (itself when the size matches).

    With the pixel-corner origin the principal point scales with the focal
    lengths; the distortion coefficients act on normalised coordinates and stay.
    """
    if (camera.height, camera.width) == (height, width):
        return camera
    sx, sy = width / camera.width, height / camera.height
    return dataclasses.replace(
        camera, width=width, height=height, fx=camera.fx * sx, fy=camera.fy * sy, cx=camera.cx * sx, cy=camera.cy * sy
    )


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


def affine(M: np.ndarray, v: np.ndarray | None, x, y, z) -> list[np.ndarray]:
    """``M @ (x, y, z) + v`` for coordinate arrays x, y, z of one (broadcastable)
    shape, component by component (much faster than a BLAS matmul of a tall
    (n, 3) array): M (3, 3), v (3,) or None; returns the three output
    components, each of that shape (dtype by NumPy's promotion of the inputs)."""
    out = []
    for row in range(3):
        c = M[row, 0] * x + M[row, 1] * y + M[row, 2] * z
        out.append(c + v[row] if v is not None else c)
    return out


def to_camera(pose: Pose, x, y, z) -> list[np.ndarray]:
    """Camera-frame components (x, y, z) of world coordinate arrays x, y, z (any same shape): R X + t."""
    return affine(np.asarray(pose.R, np.float64), np.asarray(pose.t, np.float64), x, y, z)


def to_world(pose: Pose, x, y, z) -> list[np.ndarray]:
    """World components (x, y, z) of camera-frame coordinate arrays x, y, z (any same shape): R^T (X - t)."""
    R = np.asarray(pose.R, np.float64)
    return affine(R.T, -R.T @ np.asarray(pose.t, np.float64), x, y, z)


def project(camera: Camera, pose: Pose, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The projection of world points into one view: the one in the package.

    points : (n, 3) world coordinates (any strides; ``points3.T`` of a (3, n) array works)

    Returns ``z`` (n,) float64 camera depth (along the optical axis), ``uv``
    (n, 2) float64 pixel coordinates (pixel-corner origin, distortion applied;
    finite but meaningless where z <= 0) and ``inside`` (n,) bool: in front of
    the camera (z > 0) and inside the image (0 <= u < width, 0 <= v < height).
    """
    x, y, z = to_camera(pose, points[:, 0], points[:, 1], points[:, 2])
    safe = np.where(z > 0, z, 1.0)
    with np.errstate(over="ignore", invalid="ignore"):
        u, v = camera.pixel_coordinates(x / safe, y / safe)
    inside = (z > 0) & (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
    return z, np.stack([u, v], axis=1), inside


#: at most this many Newton steps refine cv2.undistortPoints (each squares the
#: error); they stop at this reprojection error (px)
NEWTON_STEPS = 3


UNDISTORT_TOLERANCE_PX = 1e-7


#: pixels per undistortion work unit (keeps the float64 temporaries in cache)
UNDISTORT_CHUNK = 1 << 15


#: per-camera (and dtype) ray grids kept in memory (h * w * 12 bytes each in float32, 24 in float64)
RAY_CACHE_SIZE = 8


def undistort(camera: Camera, pixels: np.ndarray) -> np.ndarray:
    """Normalised image coordinates (n, 2) float64 of pixel positions (n, 2).

    The inverse of the projection: ``camera.distort(undistort(camera, uv))``
    scaled by the focal lengths and shifted by the principal point gives back
    ``uv`` to :data:`UNDISTORT_TOLERANCE_PX` (where the model is invertible).
    ``cv2.undistortPoints`` gives the start, Newton steps on the OpenCV model
    (the one of :meth:`Camera.distort`) refine it.
    """
    uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    out = np.empty_like(uv)
    for start in range(0, len(uv), UNDISTORT_CHUNK):
        sl = slice(start, start + UNDISTORT_CHUNK)
        out[sl] = _undistort_chunk(camera, uv[sl])
    return out


def _undistort_chunk(camera: Camera, uv: np.ndarray) -> np.ndarray:
    tx = (uv[:, 0] - camera.cx) / camera.fx
    ty = (uv[:, 1] - camera.cy) / camera.fy
    if camera.model == "PINHOLE":
        return np.stack([tx, ty], axis=1)
    K = np.array([[camera.fx, 0.0, camera.cx], [0.0, camera.fy, camera.cy], [0.0, 0.0, 1.0]])
    dist = np.array([camera.k1, camera.k2, camera.p1, camera.p2])
    start = cv2.undistortPoints(np.ascontiguousarray(uv).reshape(-1, 1, 2), K, dist).reshape(-1, 2)
    x, y = start[:, 0].copy(), start[:, 1].copy()
    k1, k2, p1, p2 = camera.k1, camera.k2, camera.p1, camera.p2
    tolerance = UNDISTORT_TOLERANCE_PX / max(camera.fx, camera.fy)
    for _ in range(NEWTON_STEPS + 1):
        xx, yy, xy = x * x, y * y, x * y
        r2 = xx + yy
        radial = 1.0 + r2 * (k1 + k2 * r2)
        ex = x * radial + 2.0 * p1 * xy + p2 * (r2 + 2.0 * xx) - tx
        ey = y * radial + p1 * (r2 + 2.0 * yy) + 2.0 * p2 * xy - ty
        if max(np.abs(ex).max(), np.abs(ey).max()) < tolerance:
            break
        dradial = 2.0 * (k1 + 2.0 * k2 * r2)  # d radial / dx = dradial * x
        a = radial + dradial * xx + 2.0 * p1 * y + 6.0 * p2 * x
        b = dradial * xy + 2.0 * p1 * x + 2.0 * p2 * y  # d ex / dy = d ey / dx
        d = radial + dradial * yy + 6.0 * p1 * y + 2.0 * p2 * x
        det = a * d - b * b
        x -= (d * ex - b * ey) / det
        y -= (a * ey - b * ex) / det
    return np.stack([x, y], axis=1)


def camera_rays(camera: Camera, dtype=np.float32) -> np.ndarray:
    """The pixel ray grid: (3, height * width) camera-frame ray directions
    (x, y, 1) of the pixel centres, row by row (channel-first; ``.reshape(3,
    height, width)`` gives the image layout), of ``dtype`` (float32 or
    float64: the float32 grid is the float64 one rounded); read-only, cached
    per camera and dtype.

    With z = 1 a ray's parameter at a hit is the depth along the optical axis.
    """
    return _camera_rays(camera, np.dtype(dtype))


@functools.lru_cache(maxsize=RAY_CACHE_SIZE)
def _camera_rays(camera: Camera, dtype: np.dtype) -> np.ndarray:
    j, i = np.meshgrid(np.arange(camera.width) + 0.5, np.arange(camera.height) + 0.5)
    return pixel_rays(camera, np.stack([j.ravel(), i.ravel()], axis=1), dtype)


def pixel_rays(camera: Camera, pixels: np.ndarray, dtype=np.float32) -> np.ndarray:
    """(3, n) read-only camera-frame directions (x, y, 1) of ``dtype`` through
    pixel positions (n, 2) (distortion removed by :func:`undistort`)."""
    xy = undistort(camera, pixels)
    rays = np.ones((3, len(xy)), dtype=dtype)
    rays[:2] = xy.T
    rays.setflags(write=False)
    return rays
