"""Headless oblique renders of a per-face coloured triangle mesh.

Uses Open3D's CPU ray caster (``open3d.t.geometry.RaycastingScene``): one ray
per pixel, the hit primitive gives the face colour and the hit normal gives
Lambert shading.  No GPU or display is needed.

Conventions: world z is up, +y is north; the camera sits at ``azimuth_deg``
(clockwise from north) and ``elevation_deg`` (above the horizon) as seen from
the mesh's bounding-box centre and looks at that centre.
"""

from __future__ import annotations

# cv2 before anything that could import pycolmap (project rule)
import cv2  # isort: skip

from pathlib import Path

import numpy as np

from rooftops.config import RenderConfig

#: share of the light that reaches every visible face regardless of its normal
AMBIENT = 0.35
#: light direction relative to the camera's: this far to its right (azimuth) and higher
LIGHT_AZIMUTH_OFFSET_DEG = -35.0
LIGHT_ELEVATION_OFFSET_DEG = 20.0
#: the bounding sphere fills this share of the narrower half field of view
FILL = 0.95
BACKGROUND = np.array([255, 255, 255], dtype=np.uint8)
OUTLINE = np.array([32, 32, 32], dtype=np.uint8)


def _direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """(3,) unit vector at azimuth (clockwise from +y) and elevation (above xy)."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])


def _light(config: RenderConfig) -> np.ndarray:
    """(3,) unit vector towards the light, over the camera's right shoulder."""
    return _direction(
        config.azimuth_deg + LIGHT_AZIMUTH_OFFSET_DEG,
        np.clip(config.elevation_deg + LIGHT_ELEVATION_OFFSET_DEG, -89.0, 89.0),
    )


def _camera(config: RenderConfig, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Pinhole camera looking at the origin, sized so a sphere of ``radius`` fits.

    Returns ``intrinsic`` (3, 3) and ``extrinsic`` (4, 4) world-to-camera
    (Open3D camera frame: x right, y down, z forward).
    """
    w, h = int(config.width), int(config.height)
    half_v = np.radians(config.fov_deg) / 2.0
    focal = (h / 2.0) / np.tan(half_v)
    half_h = np.arctan((w / 2.0) / focal)
    # the sphere's silhouette is a cone of half angle asin(r / d)
    distance = radius / np.sin(FILL * min(half_v, half_h))

    towards_camera = _direction(config.azimuth_deg, config.elevation_deg)
    eye = distance * towards_camera
    forward = -towards_camera
    right = np.cross(forward, [0.0, 0.0, 1.0])
    if np.linalg.norm(right) < 1e-9:  # looking straight down or up: keep north at the top
        right = np.cross(forward, [0.0, 1.0, 0.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)

    rotation = np.stack([right, down, forward])
    extrinsic = np.eye(4)
    extrinsic[:3, :3] = rotation
    extrinsic[:3, 3] = -rotation @ eye
    intrinsic = np.array([[focal, 0.0, w / 2.0], [0.0, focal, h / 2.0], [0.0, 0.0, 1.0]])
    return intrinsic, extrinsic


def _cast(vertices: np.ndarray, faces: np.ndarray, config: RenderConfig):
    """Cast one ray per pixel.

    Returns ``face`` (h, w) int64 index of the visible face (-1 for background)
    and ``normal`` (h, w, 3) float32 unit normal of the hit (0 for background).
    """
    import open3d as o3d

    used = vertices[faces].reshape(-1, 3)
    centre = (used.min(axis=0) + used.max(axis=0)) / 2.0
    # recentre in float64 before the float32 cast: absolute coordinates of
    # 1e5..1e6 m would otherwise lose centimetres
    local = (vertices - centre).astype(np.float32)
    radius = float(np.sqrt(((used - centre) ** 2).sum(axis=1).max()))
    radius = max(radius, 1e-6)

    intrinsic, extrinsic = _camera(config, radius)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(local)),
        o3d.core.Tensor.from_numpy(np.ascontiguousarray(faces, dtype=np.uint32)),
    )
    rays = scene.create_rays_pinhole(
        o3d.core.Tensor(intrinsic, dtype=o3d.core.float64),
        o3d.core.Tensor(extrinsic, dtype=o3d.core.float64),
        int(config.width),
        int(config.height),
    )
    hits = scene.cast_rays(rays)
    ids = hits["primitive_ids"].numpy()
    hit = ids != o3d.t.geometry.RaycastingScene.INVALID_ID
    face = np.where(hit, ids.astype(np.int64), -1)
    normal = np.where(hit[..., None], np.nan_to_num(hits["primitive_normals"].numpy()), 0.0)
    return face, normal.astype(np.float32)


def _label_edges(labels: np.ndarray) -> np.ndarray:
    """(h, w) bool: pixels whose label differs from one of their 4-neighbours."""
    edge = np.zeros(labels.shape, dtype=bool)
    dx = labels[:, 1:] != labels[:, :-1]
    dy = labels[1:, :] != labels[:-1, :]
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    edge[1:, :] |= dy
    edge[:-1, :] |= dy
    return edge


def render_faces(
    vertices,
    faces,
    face_colours,
    config: RenderConfig = RenderConfig(),
    outline_labels=None,
) -> np.ndarray:
    """Render a per-face coloured mesh seen obliquely; returns (height, width, 3) uint8 RGB.

    vertices       : (n, 3) float, z up, +y north (any absolute offset)
    faces          : (m, 3) int vertex indices
    face_colours   : (m, 3) uint8 RGB of each face
    config         : image size, view azimuth / elevation and vertical field of view;
                     the camera distance is chosen so the whole bounding sphere
                     (about the bounding-box centre) fits the view
    outline_labels : optional (m,) int label of each face; pixels whose visible
                     face's label differs from a 4-neighbour's (or that border the
                     background) are drawn dark, so segment boundaries show as lines

    Shading is Lambert, ``AMBIENT + (1 - AMBIENT) * |n . l|`` with the light
    over the camera's right shoulder; the absolute value makes back faces and
    inconsistently wound faces shade like front faces.  Background is white.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    face_colours = np.asarray(face_colours, dtype=np.uint8).reshape(-1, 3)
    if len(face_colours) != len(faces):
        raise ValueError(f"face_colours has {len(face_colours)} rows for {len(faces)} faces")
    if outline_labels is not None:
        outline_labels = np.asarray(outline_labels).reshape(-1)
        if len(outline_labels) != len(faces):
            raise ValueError(f"outline_labels has {len(outline_labels)} entries for {len(faces)} faces")

    image = np.empty((int(config.height), int(config.width), 3), dtype=np.uint8)
    image[:] = BACKGROUND
    if len(faces) == 0:
        return image

    face, normal = _cast(vertices, faces, config)
    hit = face >= 0
    light = _light(config).astype(np.float32)

    shade = AMBIENT + (1.0 - AMBIENT) * np.abs(normal[hit] @ light)
    colour = face_colours[face[hit]].astype(np.float32) * shade[:, None]
    image[hit] = np.clip(np.rint(colour), 0, 255).astype(np.uint8)

    if outline_labels is not None:
        labels = np.full(face.shape, -1, dtype=np.int64)
        labels[hit] = outline_labels[face[hit]].astype(np.int64)
        # a background pixel keeps the background -1 only where nothing was hit,
        # so a face labelled -1 still outlines against the background
        edge = _label_edges(labels) | _label_edges(hit)
        image[edge & hit] = OUTLINE
    return image


def write_png(path, image) -> None:
    """Write an (h, w, 3) uint8 RGB image to ``path`` as PNG.

    Raises OSError naming the path when OpenCV cannot write it (for example a
    missing directory).
    """
    image = np.asarray(image)
    if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"expected an (h, w, 3) uint8 image, got {image.shape} {image.dtype}")
    bgr = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2BGR)
    try:
        ok = cv2.imwrite(str(Path(path)), bgr)
    except cv2.error as error:
        raise OSError(f"could not write PNG {path}: {error}") from error
    if not ok:
        raise OSError(f"could not write PNG {path}")


def render_png(
    path,
    vertices,
    faces,
    face_colours,
    config: RenderConfig = RenderConfig(),
    outline_labels=None,
) -> None:
    """:func:`render_faces` then :func:`write_png` to ``path``."""
    write_png(path, render_faces(vertices, faces, face_colours, config, outline_labels))


def segment_colours(labels: np.ndarray) -> np.ndarray:
    """(m, 3) uint8 colour per label: golden-ratio hues, distinct for neighbours in id."""
    labels = np.asarray(labels)
    hue = (labels * 0.618033988749895) % 1.0
    sat = np.where(labels % 2 == 0, 0.65, 0.85)
    val = np.where(labels % 3 == 0, 0.95, 0.8)
    h6 = hue * 6.0
    i = np.floor(h6).astype(int) % 6
    f = h6 - np.floor(h6)
    p, q, t = val * (1 - sat), val * (1 - sat * f), val * (1 - sat * (1 - f))
    table = np.stack(
        [np.stack(x, axis=-1) for x in ((val, t, p), (q, val, p), (p, val, t), (p, q, val), (t, p, val), (val, p, q))]
    )
    rgb = table[i, np.arange(len(labels))]
    rgb = np.where((labels < 0)[:, None], 0.55, rgb)  # unlabelled: grey
    return np.round(rgb * 255).astype(np.uint8)
