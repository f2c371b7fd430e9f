"""Stage 5 of ``rooftops reconstruct``, first half: depth-map fusion into a point cloud.

- :func:`fuse_depth_maps`: every valid depth pixel is back-projected; a point
  is kept when at least ``min_views`` views (its own included) agree on it,
  and is then replaced by the mean of the agreeing observations (the own
  point and, per agreeing view, that view's measured point at the pixel the
  point projects to — COLMAP's stereo fusion does the same), refined by
  MEAN_SHIFT_STEPS mean-shift steps (the agreement window re-centred on the
  mean, which removes most of its pull towards the own point).  Points are
  voxel-averaged as the views stream past, so only one view's full-resolution
  points exist at a time.  Normals come from the views' normal maps where
  given, else from Open3D's PCA estimate; either way they are oriented
  towards the cameras that saw the point.  The meshes are made by
  :mod:`rooftops.recon.meshing`.
- :func:`write_mesh`, :func:`write_point_cloud`: binary PLY (and OBJ) files
  written atomically (a temporary file beside the target, then a rename);
  :func:`read_point_cloud` reads a cloud back (``rooftops tiles --points``).

Conventions (see :mod:`rooftops.core.camera`): depth maps hold camera z
(0 = invalid); pixel (row i, column j) has its centre at (j + 0.5, i + 0.5);
``x_cam = R @ x_world + t``; world metric ENU, z up.  A depth map whose size
differs from its camera's is read with the camera scaled to its size.

Voxel grids are anchored at the world origin (voxel ``floor(x / voxel)``), so
the fused cloud does not depend on the order in which the views arrive other
than through floating-point summation order.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from rooftops.config import MeshConfig
from rooftops.core.camera import (
    Camera,
    Pose,
    affine,
    camera_rays,
    fit_camera,
    project,
    to_camera,
    to_world,
)
from rooftops.core.outputs import atomic_file
from rooftops.core.plyio import PlyError, read_ply, write_ply

#: relative depth agreement |d_j - z_j| / z_j for a view j to confirm a point: twice
#: the dense stage's filter (``DenseConfig.consistency``), since the agreeing
#: observations are also averaged and a tight window truncates the average
CONSISTENCY = 0.02
#: at most this many other views are checked per reference view: those that
#: see most of it (ranked on a coarse pixel grid)
MAX_CHECK_VIEWS = 10
#: mean-shift steps of the fused positions (re-centring the agreement window; 0 = plain mean)
MEAN_SHIFT_STEPS = 1
#: views seeing less than this share of a reference view's coarse points are never checked
MIN_OVERLAP = 0.02
#: pixel stride of the coarse grid used to rank view overlaps
OVERLAP_STRIDE = 16
#: depth maps kept in memory at once by the streaming pass (reference + neighbours)
DEPTH_CACHE_SIZE = MAX_CHECK_VIEWS + 1
#: Open3D normal estimation: neighbours within this many voxels, at most NORMAL_MAX_NN of them
NORMAL_RADIUS_VOXELS = 4.0
NORMAL_MAX_NN = 30
#: summed unit normals (or view directions) shorter than this count as undefined
NORMAL_EPS = 1e-6
#: colour of points whose view has no image
GREY = 128
#: bits per axis of the packed voxel keys (signed range +-2**(bits-1) voxels)
KEY_BITS = 21
#: largest 8-bit colour value (OBJ and Open3D colours are 0..1)
COLOUR_MAX = 255.0
#: OBJ coordinates are written with this many decimals (0.1 um)
OBJ_DECIMALS = 7

#: the configuration used when none is given
DEFAULT_CONFIG = MeshConfig()

#: columns of the voxel accumulator rows
_POS, _NRM, _COL, _VIEW, _CNT = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), 12
_COLUMNS = 13


@dataclass(frozen=True)
class PointCloud:
    """A fused, coloured, oriented point cloud.

    points  : (n, 3) float64 world coordinates (m)
    normals : (n, 3) float64 unit normals, oriented towards the cameras
    colours : (n, 3) uint8 RGB
    support : (n,) int32 observations averaged into each point (voxel count)
    """

    points: np.ndarray
    normals: np.ndarray
    colours: np.ndarray
    support: np.ndarray

    def __len__(self) -> int:
        return len(self.points)

    def cropped(self, box) -> PointCloud:
        """The points inside ``box`` ((2, 3) min / max corners)."""
        box = np.asarray(box, dtype=np.float64).reshape(2, 3)
        keep = np.all((self.points >= box[0]) & (self.points <= box[1]), axis=1)
        return PointCloud(self.points[keep], self.normals[keep], self.colours[keep], self.support[keep])


# ----------------------------------------------------------------------------------------
# geometry helpers (points are channel-first, (3, n), inside this module)


def back_project(depth: np.ndarray, camera: Camera, pose: Pose):
    """World points of the valid pixels of one depth map.

    depth  : (h, w) camera z (0 or non-finite = invalid); camera of size (h, w)
    Returns ``pixels`` (n,) int64 flat pixel indices (row-major) and
    ``points`` (3, n) float64 world coordinates (channel-first).
    """
    d = np.asarray(depth).reshape(-1)
    pixels = np.flatnonzero(np.isfinite(d) & (d > 0))
    return pixels, points_at(d, pixels, camera, pose)


def points_at(depth: np.ndarray, pixels: np.ndarray, camera: Camera, pose: Pose) -> np.ndarray:
    """(3, k) world points of flat pixels (k,) (row-major) of a depth map (h, w) or (h w,)."""
    rays = np.take(camera_rays(camera), pixels, axis=1).astype(np.float64)  # (3, k), z = 1
    rays *= np.take(np.asarray(depth).reshape(-1), pixels).astype(np.float64)
    return np.stack(to_world(pose, *rays))


def _lookup(points: np.ndarray, camera: Camera, pose: Pose):
    """Pixels of world points (3, n) in one view (:func:`rooftops.core.camera.project`).

    Returns ``z`` (n,) camera depth, ``pixel`` (n,) int64 flat (row-major)
    pixel index and ``inside`` (n,) bool (in front of the camera and inside
    the image; pixel is 0 elsewhere).
    """
    z, uv, inside = project(camera, pose, points.T)
    # truncation is the floor where inside (u, v >= 0)
    pixel = np.where(inside, uv[:, 1].astype(np.int64) * camera.width + uv[:, 0].astype(np.int64), 0)
    return z, pixel, inside


def voxel_keys(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """(n,) int64 packed keys of the voxels (anchored at the origin) holding points (3, n)."""
    half = 1 << (KEY_BITS - 1)
    idx = np.floor(points / voxel_size).astype(np.int64) + half
    if idx.size and (idx.min() < 0 or idx.max() >= 2 * half):
        raise ValueError(f"points lie more than {half * voxel_size:.0f} m from the origin at voxel {voxel_size} m")
    return (idx[0] << (2 * KEY_BITS)) | (idx[1] << KEY_BITS) | idx[2]


def _reduce(keys: np.ndarray, values: np.ndarray):
    """Sum the columns of ``values`` (c, n) sharing a key (n,): unique keys (k,), sums (c, k)."""
    if len(keys) == 0:
        return keys, values
    unique, inverse = np.unique(keys, return_inverse=True)
    sums = np.empty((values.shape[0], len(unique)))
    for c in range(values.shape[0]):
        sums[c] = np.bincount(inverse, weights=values[c], minlength=len(unique))
    return unique, sums


class _VoxelAccumulator:
    """Per-voxel sums of value columns, merged lazily: pending per-view sums are
    folded in once they outnumber the merged voxels (amortised O(n log n))."""

    def __init__(self, voxel_size: float, columns: int):
        self.voxel_size = float(voxel_size)
        self.keys = np.empty(0, np.int64)
        self.sums = np.empty((columns, 0))
        self._pending: list[tuple[np.ndarray, np.ndarray]] = []
        self._pending_rows = 0

    def add(self, points: np.ndarray, values: np.ndarray) -> None:
        """points (3, n) world, values (c, n) to sum per voxel."""
        k, s = _reduce(voxel_keys(points, self.voxel_size), values)
        self._pending.append((k, s))
        self._pending_rows += len(k)
        if self._pending_rows >= len(self.keys):
            self._merge()

    def _merge(self) -> None:
        if not self._pending:
            return
        keys = np.concatenate([self.keys] + [k for k, _ in self._pending])
        sums = np.concatenate([self.sums] + [s for _, s in self._pending], axis=1)
        self.keys, self.sums = _reduce(keys, sums)
        self._pending, self._pending_rows = [], 0

    def result(self):
        """Merged voxel keys (k,) and sums (c, k)."""
        self._merge()
        return self.keys, self.sums


class _DepthCache:
    """Depth maps of a (possibly lazy) sequence as float32, the last ``size`` kept."""

    def __init__(self, depths: Sequence, size: int):
        self.depths, self.size = depths, size
        self._store: dict[int, np.ndarray] = {}

    def __getitem__(self, i: int) -> np.ndarray:
        if i not in self._store:
            if len(self._store) >= self.size:
                self._store.pop(next(iter(self._store)))
            depth = np.asarray(self.depths[i], dtype=np.float32)
            if depth.ndim != 2:
                raise ValueError(f"depth map {i} has shape {depth.shape}, expected (h, w)")
            self._store[i] = depth
        return self._store[i]


def _coarse_points(depth: np.ndarray, camera: Camera, pose: Pose) -> np.ndarray:
    """(3, m) world points of the valid pixels on a coarse grid (stride OVERLAP_STRIDE)."""
    h, w = depth.shape
    rows = np.arange(OVERLAP_STRIDE // 2, h, OVERLAP_STRIDE)
    cols = np.arange(OVERLAP_STRIDE // 2, w, OVERLAP_STRIDE)
    flat = (rows[:, None] * w + cols[None, :]).ravel()
    d = depth.reshape(-1)[flat]
    return points_at(depth, flat[np.isfinite(d) & (d > 0)], camera, pose)


def select_neighbours(coarse: list[np.ndarray], cameras: list[Camera], poses: list[Pose]) -> list[np.ndarray]:
    """Per view the indices (k,) of the views to check it against, best overlap first.

    coarse : per view (3, m_i) world points on a coarse pixel grid
    Overlap of view j with view i = share of i's coarse points inside j's
    image and in front of it (occlusion is left to the depth test); at most
    :data:`MAX_CHECK_VIEWS` views with overlap >= :data:`MIN_OVERLAP`.
    """
    n = len(coarse)
    out = []
    for i in range(n):
        share = np.zeros(n)
        if coarse[i].shape[1]:
            for j in range(n):
                if j != i:
                    share[j] = project(cameras[j], poses[j], coarse[i].T)[2].mean()
        order = np.argsort(-share, kind="stable")
        out.append(order[share[order] >= MIN_OVERLAP][:MAX_CHECK_VIEWS])
    return out


# ----------------------------------------------------------------------------------------
# fusion


def fuse_depth_maps(
    depths: Sequence,
    images: Sequence | None,
    cameras: Sequence[Camera],
    poses: Sequence[Pose],
    config: MeshConfig = DEFAULT_CONFIG,
    *,
    min_views: int = 2,
    normals: Sequence | None = None,
    consistency: float = CONSISTENCY,
    aoi=None,
    progress: Callable[[str], None] | None = None,
) -> PointCloud:
    """Fuse depth maps into a voxel-averaged, coloured, oriented point cloud.

    depths  : per view (h, w) float32 camera z, 0 = invalid (a list, or any
              sequence that loads on indexing: at most DEPTH_CACHE_SIZE are held)
    images  : per view (h', w', 3) uint8 RGB (resized to the depth map), or None
              (a None sequence or entry gives grey points)
    cameras, poses : per view intrinsics (scaled to the depth map's size) and
              world-to-camera pose
    config  : ``voxel_size`` (m) is used
    min_views : a pixel's point is kept when this many views (its own included)
              agree on it: the other view's depth at the pixel the point
              projects to is within ``consistency`` (relative) of the point's
              depth in that view.  1 keeps every valid pixel.
    normals : optional per view (h, w, 3) camera-frame normal maps (None entries
              allowed; voxels without one get Open3D's estimate)
    consistency : relative depth agreement (see min_views)
    aoi     : optional (2, 3) min / max box: points outside are dropped as they
              are made (bounds the memory and the normal estimation)
    progress: called with a message after each view

    A kept pixel contributes the mean of its own point and the agreeing views'
    points (after MEAN_SHIFT_STEPS re-centred steps); the cloud holds the voxel
    means (voxels of ``voxel_size``).  Memory: one view's points, the
    neighbours' depth maps and the voxel sums (13 float64 per voxel).
    Returns a :class:`PointCloud` (points (n, 3), normals (n, 3), colours (n, 3)).
    """
    n = len(depths)
    if not (len(cameras) == len(poses) == n) or (images is not None and len(images) != n):
        raise ValueError("depths, images, cameras and poses must have one entry per view")
    if normals is not None and len(normals) != n:
        raise ValueError("normals must have one entry (or None) per view")
    if min_views < 1:
        raise ValueError(f"min_views must be >= 1, got {min_views}")
    voxel = float(config.voxel_size)
    box = None if aoi is None else np.asarray(aoi, dtype=np.float64).reshape(2, 3)
    cache = _DepthCache(depths, DEPTH_CACHE_SIZE)
    cams = [fit_camera(cameras[i], *cache[i].shape) for i in range(n)]
    neighbours: list[np.ndarray] = [np.empty(0, np.int64)] * n
    if min_views > 1:
        coarse = [_coarse_points(cache[i], cams[i], poses[i]) for i in range(n)]
        neighbours = select_neighbours(coarse, cams, list(poses))
    acc = _VoxelAccumulator(voxel, _COLUMNS)
    for i in range(n):
        depth = cache[i]
        pixels, pts = back_project(depth, cams[i], poses[i])
        if box is not None:  # before the checks, on the pixel's own point
            inside = np.flatnonzero(np.all((pts >= box[0][:, None]) & (pts <= box[1][:, None]), axis=0))
            pixels, pts = pixels[inside], pts[:, inside]
        agree, total = _agreement(pts, neighbours[i], cache, cams, poses, consistency)
        keep = np.flatnonzero(agree + 1.0 >= min_views)
        own, pixels = pts[:, keep], pixels[keep]
        pts = (own + total[:, keep]) / (agree[keep] + 1.0)
        for _ in range(MEAN_SHIFT_STEPS if len(neighbours[i]) else 0):
            pts = _mean_shift(pts, own, cams[i], poses[i], neighbours[i], cache, cams, poses, consistency)
        if box is not None:  # and on the averaged point
            keep = np.flatnonzero(np.all((pts >= box[0][:, None]) & (pts <= box[1][:, None]), axis=0))
            pixels, pts = pixels[keep], pts[:, keep]
        values = np.zeros((_COLUMNS, len(pixels)))
        values[_POS] = pts
        values[_CNT] = 1.0
        view = np.asarray(poses[i].centre, np.float64)[:, None] - pts
        view /= np.maximum(np.sqrt(np.einsum("ij,ij->j", view, view)), NORMAL_EPS)
        values[_VIEW] = view
        values[_COL] = _pixel_colours(None if images is None else images[i], depth.shape, pixels)
        nmap = None if normals is None else normals[i]
        if nmap is not None:
            nc = np.asarray(nmap, np.float64).reshape(-1, 3)[pixels].T
            nw = np.stack(affine(np.asarray(poses[i].R, np.float64).T, None, *nc))
            length = np.sqrt(np.einsum("ij,ij->j", nw, nw))
            nw *= np.where(length > NORMAL_EPS, 1.0 / np.maximum(length, NORMAL_EPS), 0.0)
            nw *= np.where(np.einsum("ij,ij->j", nw, view) < 0, -1.0, 1.0)
            values[_NRM] = nw
        acc.add(pts, values)
        if progress is not None:
            progress(f"fusion: view {i + 1}/{n}, {len(pixels)} of {int((depth > 0).sum())} pixels kept")
    return _finish(*acc.result(), voxel)


def _agreement(points: np.ndarray, views: np.ndarray, cache: _DepthCache, cams: list, poses: Sequence, consistency: float):
    """Which of ``views`` agree on world points (3, n), and their observations.

    View j agrees when its depth at the pixel a point projects to is within
    ``consistency`` (relative) of the point's depth in j; its observation is
    its own measured point at that pixel.  Returns the count (n,) float of
    agreeing views and the sum (3, n) of their observations.
    """
    agree = np.zeros(points.shape[1])
    total = np.zeros_like(points)
    for j in views:
        depth = cache[int(j)]
        z, pixel, inside = _lookup(points, cams[j], poses[j])
        dz = np.take(depth.reshape(-1), pixel).astype(np.float64)
        ok = np.flatnonzero(inside & (dz > 0) & (np.abs(dz - z) < consistency * z))
        if len(ok):
            total[:, ok] += points_at(depth, pixel[ok], cams[j], poses[j])
            agree[ok] += 1.0
    return agree, total


def _mean_shift(estimate: np.ndarray, own: np.ndarray, camera: Camera, pose: Pose, views, cache, cams, poses, consistency: float):
    """One mean-shift step: the mean (3, n) of the observations agreeing with
    the current estimates (3, n) (the reference view's own points ``own``
    (3, n) among them when they agree).  Estimates nothing agrees with stay.

    The first mean is taken in a window centred on the reference point, which
    pulls it towards that point's error; re-centring the window removes most
    of that pull.
    """
    agree, total = _agreement(estimate, views, cache, cams, poses, consistency)
    z = to_camera(pose, *estimate)[2]
    z_own = to_camera(pose, *own)[2]
    mine = np.abs(z_own - z) < consistency * z
    agree += mine
    total += own * mine
    some = agree > 0
    return np.where(some, total / np.maximum(agree, 1.0), estimate)


def _pixel_colours(image, shape, pixels: np.ndarray) -> np.ndarray:
    """(3, k) float colours of flat pixels (k,) of a depth map of ``shape`` (h, w), from ``image`` (or grey)."""
    if image is None:
        return np.full((3, len(pixels)), float(GREY))
    image = np.asarray(image, np.uint8)
    if image.shape[:2] != tuple(shape):
        image = cv2.resize(image, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)
    return image.reshape(-1, 3)[pixels].T.astype(np.float64)


def _finish(keys: np.ndarray, sums: np.ndarray, voxel: float) -> PointCloud:
    """The point cloud of the voxel sums (_COLUMNS, k): means, normalised normals
    (estimated where no normal map gave one), oriented along the mean view direction."""
    count = sums[_CNT]
    if len(count) == 0:
        return PointCloud(np.empty((0, 3)), np.empty((0, 3)), np.empty((0, 3), np.uint8), np.empty(0, np.int32))
    pts = (sums[_POS] / count).T
    colours = np.clip(np.round(sums[_COL] / count), 0, COLOUR_MAX).astype(np.uint8).T
    nrm = sums[_NRM].T.copy()
    length = np.linalg.norm(nrm, axis=1)
    missing = length <= NORMAL_EPS * count
    if missing.any():
        nrm[missing] = estimate_normals(pts, voxel)[missing]
        length = np.linalg.norm(nrm, axis=1)
    nrm /= np.maximum(length, NORMAL_EPS)[:, None]
    nrm *= np.where(np.einsum("ij,ji->i", nrm, sums[_VIEW]) < 0, -1.0, 1.0)[:, None]
    return PointCloud(np.ascontiguousarray(pts), nrm, np.ascontiguousarray(colours), count.astype(np.int32))


def estimate_normals(points: np.ndarray, voxel_size: float) -> np.ndarray:
    """(n, 3) unit normals (unoriented) of points (n, 3): Open3D PCA over the
    neighbours within NORMAL_RADIUS_VOXELS voxels (at most NORMAL_MAX_NN)."""
    import open3d as o3d

    if len(points) == 0:
        return np.empty((0, 3))
    centre = (points.min(axis=0) + points.max(axis=0)) / 2.0
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points - centre))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=NORMAL_RADIUS_VOXELS * voxel_size, max_nn=NORMAL_MAX_NN))
    return np.asarray(pcd.normals).copy()


# ----------------------------------------------------------------------------------------
# files


def _atomic_write(path, write: Callable) -> Path:
    """Call ``write(file_handle)`` on a temporary file beside ``path``, then rename it onto ``path``."""
    with atomic_file(path) as tmp, open(tmp, "wb") as fh:
        write(fh)
    return Path(path)


def write_mesh(path_ply, path_obj, vertices, faces, colours=None, comments: list[str] | None = None) -> list[Path]:
    """Write a triangle mesh as binary PLY and/or OBJ (either path may be None).

    ``comments``: header lines of both files (e.g. the model frame's
    :meth:`~rooftops.core.georef.Georeference.ply_comments`).

    vertices (n, 3) float (written as double in the PLY, OBJ_DECIMALS
    decimals in the OBJ), faces (m, 3) int, colours (n, 3) uint8 per vertex
    (PLY ``red green blue``; OBJ ``v x y z r g b`` with r, g, b in 0..1).
    Each file is written atomically.  Returns the paths written.
    """
    vertices = np.asarray(vertices, dtype="<f8").reshape(-1, 3)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise ValueError("faces index vertices that do not exist")
    if colours is not None:
        colours = np.asarray(colours, dtype=np.uint8).reshape(-1, 3)
        if len(colours) != len(vertices):
            raise ValueError(f"{len(colours)} colours for {len(vertices)} vertices")
    written = []
    if path_ply is not None:
        written.append(_atomic_write(path_ply, lambda fh: write_ply(fh, vertices, faces, vertex_colours=colours,
                                                                    comments=comments)))
    if path_obj is not None:

        def obj(fh):
            fh.write(b"# rooftops fused mesh\n")
            fh.write("".join(f"# {c}\n" for c in comments or ()).encode())
            if colours is None:
                np.savetxt(fh, vertices, fmt=f"v %.{OBJ_DECIMALS}f %.{OBJ_DECIMALS}f %.{OBJ_DECIMALS}f")
            else:
                rgb = colours / COLOUR_MAX
                np.savetxt(fh, np.c_[vertices, rgb], fmt=f"v %.{OBJ_DECIMALS}f %.{OBJ_DECIMALS}f %.{OBJ_DECIMALS}f %.4f %.4f %.4f")
            np.savetxt(fh, faces + 1, fmt="f %d %d %d")

        written.append(_atomic_write(path_obj, obj))
    return written


def write_point_cloud(path, cloud: PointCloud, comments: list[str] | None = None) -> Path:
    """Binary PLY of a :class:`PointCloud`: double x y z, float nx ny nz, uchar
    red green blue, int support, header ``comments``; written atomically."""
    n = len(cloud)
    return _atomic_write(path, lambda fh: write_ply(
        fh, np.asarray(cloud.points, np.float64).reshape(n, 3), normals=np.asarray(cloud.normals, np.float32).reshape(n, 3),
        vertex_colours=np.asarray(cloud.colours, np.uint8).reshape(n, 3), vertex_properties={"support": cloud.support},
        comments=comments))


def read_point_cloud(path) -> PointCloud:
    """The :class:`PointCloud` of a PLY written by :func:`write_point_cloud` (``fused.ply``).

    Raises :class:`~rooftops.core.plyio.PlyError` naming the file when it is no
    point cloud with normals and colours.
    """
    ply = read_ply(path, require_faces=False)
    if ply.normals is None or ply.vertex_colours is None:
        raise PlyError(f"{path}: not a fused point cloud of 'rooftops reconstruct' (it needs normals nx ny nz and "
                       "colours red green blue per point)")
    n = len(ply.vertices)
    support = ply.vertex_properties.get("support")
    return PointCloud(ply.vertices, np.asarray(ply.normals, np.float64), np.asarray(ply.vertex_colours[:, :3], np.uint8),
                      np.ones(n, np.int32) if support is None else np.asarray(support, np.int32))
