"""Views of the dense stage: the posed images undistorted to pinhole cameras
and downscaled (:func:`load_views`), and the pixel conventions shared with
OpenCV.

Conventions (see :mod:`rooftops.core.camera`): pixel (row i, column j) has
its centre at (j + 0.5, i + 0.5) in :class:`Camera` coordinates; OpenCV image
functions put it at (j, i), so their camera matrices have the principal point
shifted by half a pixel (:func:`cv_matrix`).  ``x_cam = R x_world + t``, the
camera looks along +z.
"""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # isort: skip

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from rooftops.core.camera import Camera, Pose, fit_camera, pixel_rays, to_world
from rooftops.recon.images import read_image

#: Camera coordinate of the centre of pixel 0 (OpenCV image functions put it at 0)
PIXEL_CENTRE = 0.5


@dataclass
class View:
    """One undistorted, downscaled image.

    name   : image name (relative path in the image folder)
    camera : pinhole :class:`Camera` of ``image`` (after undistortion and scaling)
    pose   : world-to-camera :class:`Pose`
    image  : (h, w, 3) uint8 RGB
    mask   : (h, w) bool, pixels with image content (False where undistortion
             pulled from outside the original image); None = all valid
    """

    name: str
    camera: Camera
    pose: Pose
    image: np.ndarray
    mask: np.ndarray | None = None


def cv_matrix(camera: Camera) -> np.ndarray:
    """(3, 3) OpenCV camera matrix (pixel centres at integer coordinates)."""
    return np.array([[camera.fx, 0.0, camera.cx - PIXEL_CENTRE], [0.0, camera.fy, camera.cy - PIXEL_CENTRE], [0.0, 0.0, 1.0]])


def load_views(cameras: dict[int, Camera], images: Sequence, image_dir, max_image_size: int) -> list[View]:
    """Read, undistort and downscale the posed images.

    cameras        : {camera_id: Camera} (PINHOLE or OPENCV)
    images         : [(image_id, camera_id, name, Pose)] (as ``read_model`` gives)
    image_dir      : folder the names are relative to
    max_image_size : longest side (px) of the returned images (never upscaled)

    Pixels are read by :func:`rooftops.recon.images.read_image`: as stored,
    the EXIF orientation ignored, as COLMAP read them for the cameras.

    Returns one :class:`View` per image, in order.  The undistorted camera keeps
    the focal lengths and principal point; downscaling by (sx, sy) = (w'/w, h'/h)
    scales them (pixel-corner origin, so ``cx' = cx * sx``).
    """
    image_dir = Path(image_dir)
    maps: dict[int, tuple] = {}
    views = []
    for _, camera_id, name, pose in images:
        cam = cameras[camera_id]
        path = image_dir / name
        rgb = read_image(path)  # as stored, EXIF orientation ignored (as COLMAP reads it)
        if rgb.shape[:2] != (cam.height, cam.width):
            raise ValueError(f"{path}: image is {rgb.shape[1]}x{rgb.shape[0]}, camera {camera_id} is {cam.width}x{cam.height}")
        mask = None
        if cam.model != "PINHOLE":
            if camera_id not in maps:
                K = cv_matrix(cam)
                dist = np.array([cam.k1, cam.k2, cam.p1, cam.p2])
                mx, my = cv2.initUndistortRectifyMap(K, dist, None, K, (cam.width, cam.height), cv2.CV_32FC1)
                inside = (mx >= 0) & (mx <= cam.width - 1) & (my >= 0) & (my <= cam.height - 1)
                maps[camera_id] = (mx, my, inside)
            mx, my, inside = maps[camera_id]
            rgb = cv2.remap(rgb, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
            mask = inside
        scale = min(1.0, float(max_image_size) / max(cam.width, cam.height))
        w, h = cam.width, cam.height
        if scale < 1.0:
            w, h = max(1, round(cam.width * scale)), max(1, round(cam.height * scale))
            rgb = cv2.resize(rgb, (w, h), interpolation=cv2.INTER_AREA)
            if mask is not None:
                mask = cv2.resize(mask.astype(np.uint8), (w, h), interpolation=cv2.INTER_NEAREST).astype(bool)
        pinhole = replace(fit_camera(cam, h, w), k1=0.0, k2=0.0, p1=0.0, p2=0.0)
        views.append(View(str(name), pinhole, Pose(np.asarray(pose.R, float), np.asarray(pose.t, float)), rgb, mask))
    return views



def optical_axis(pose: Pose) -> np.ndarray:
    """(3,) world direction of the optical axis."""
    return np.asarray(pose.R, float)[2]


def gray(image: np.ndarray) -> np.ndarray:
    """(h, w) uint8 grey of an (h, w, 3) uint8 RGB image."""
    return cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)


def grid_points(view: View, depths: Sequence[float], grid: int) -> np.ndarray:
    """(len(depths) * grid^2, 3) world points: a grid x grid pixel grid spread
    evenly over the view, at each camera depth of ``depths`` in turn."""
    c = view.camera
    j, i = np.meshgrid((np.arange(grid) + PIXEL_CENTRE) / grid * c.width,
                       (np.arange(grid) + PIXEL_CENTRE) / grid * c.height)
    rays = pixel_rays(c, np.stack([j.ravel(), i.ravel()], axis=1), np.float64)  # (3, k), z = 1
    cam = np.concatenate([rays * d for d in depths], axis=1)
    return np.stack(to_world(view.pose, *cam), axis=1)
