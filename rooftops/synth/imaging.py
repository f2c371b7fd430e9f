"""Photo-like renders of textured triangle scenes for the synthetic datasets.

:class:`SceneRenderer` holds one scene (an Open3D ``RaycastingScene`` of
the triangles, recentred before the float32 cast) and renders views of it
through the cameras of :mod:`rooftops.core.camera`:

- one ray per (sub-)pixel through the distorted pinhole model: pixel
  positions are undistorted (``cv2.undistortPoints`` refined by Newton
  steps on :meth:`Camera.distort`), so a world point shows where
  ``camera.project(pose.to_camera(p))`` puts it; the per-pixel ray grid is
  cached per camera;
- procedural albedo (:func:`rooftops.synth.texture.albedo`) band-limited to
  each pixel's footprint on the surface;
- shading = albedo * (sky/ground ambient + sun Lambert term), the sun term
  on the camera-facing side only and zero in hard shadows (shadow rays cast
  towards the sun from the hit, offset along the normal); rays that miss see
  a light blue-grey sky gradient; a gentle gamma; uint8 RGB out;
- anti-aliasing by ``samples x samples`` stratified sub-pixel rays (an
  n-rooks pattern: fixed offsets, so renders are deterministic).  By
  default (``adaptive=True``) only pixels at a discontinuity of the centre
  samples (silhouette, depth jump, crease, material or shadow boundary,
  sky) get the sub-pixel rays; elsewhere the centre ray stands for the pixel,
  which is exact up to the texture (already band-limited to the pixel).

The depth map is COLMAP's: the z coordinate in the camera frame (distance
along the optical axis) of each pixel's centre ray, 0 where nothing is hit.
"""

from __future__ import annotations

# cv2 before anything that could import pycolmap (project rule)
import cv2  # isort: skip

import time

import numpy as np

from rooftops.core.camera import Camera, Pose, camera_rays, pixel_rays
from rooftops.core.topology import face_normals
from rooftops.synth.texture import MATERIALS, albedo_planar, paint_markers

#: default sun: azimuth clockwise from north and elevation above the horizon
SUN_AZIMUTH_DEG = 145.0
SUN_ELEVATION_DEG = 48.0
#: radiance of a surface facing the sun squarely, per unit albedo
SUN_INTENSITY = 0.85
#: ambient light on an upward-facing surface (sky) and on a downward one (ground bounce)
SKY_AMBIENT = 0.34
GROUND_AMBIENT = 0.14
#: display value = linear radiance ** (1 / GAMMA)
GAMMA = 1.6
#: sky radiance (linear) at the zenith and at / below the horizon
SKY_ZENITH = np.array([0.50, 0.62, 0.80], dtype=np.float32)
SKY_HORIZON = np.array([0.78, 0.80, 0.83], dtype=np.float32)
#: shadow rays start this far (m) off the surface, along its camera-side normal
SHADOW_OFFSET = 0.005
#: neighbouring centre samples whose normals differ by more than this angle (cosine),
#: or whose depths differ by more than this share, mark an edge to supersample
EDGE_NORMAL_COS = 0.995
EDGE_DEPTH_REL = 0.01
#: grazing views: the footprint grows as 1 / sqrt(cos incidence), cos floored here
MIN_FOOTPRINT_COS = 0.1
#: rays per cast (bounds the memory of a render)
RAY_BATCH = 1 << 19
#: Open3D's primitive id of a ray that hits nothing
MISS = np.uint32(0xFFFFFFFF)
#: entries of the gamma lookup table (linear radiance is quantised to this many levels)
GAMMA_LEVELS = 1 << 14

_GAMMA_LUT = np.rint(255.0 * np.linspace(0.0, 1.0, GAMMA_LEVELS) ** (1.0 / GAMMA)).astype(np.uint8)


def sun_direction(azimuth_deg: float, elevation_deg: float) -> np.ndarray:
    """(3,) unit vector towards the sun; azimuth clockwise from north (+y), elevation above the horizon."""
    az, el = np.radians(azimuth_deg), np.radians(elevation_deg)
    return np.array([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])


def subpixel_offsets(samples: int) -> np.ndarray:
    """(samples**2, 2) offsets (x, y) in pixels from the pixel centre.

    Stratified and n-rooks: one sample in each of the samples x samples cells
    and each of the samples**2 rows and columns of the fine grid (better than
    a square grid on nearly horizontal or vertical edges).  Fixed, so renders
    are deterministic.  ``samples=1`` is the pixel centre.
    """
    s = int(samples)
    if s < 1:
        raise ValueError(f"samples must be >= 1, got {samples}")
    a, b = np.meshgrid(np.arange(s), np.arange(s), indexing="ij")
    x = (a + (b + 0.5) / s) / s - 0.5
    y = (b + (a + 0.5) / s) / s - 0.5
    return np.stack([x.ravel(), y.ravel()], axis=1)


def _edge_mask(prim: np.ndarray, lit: np.ndarray, depth: np.ndarray, face_normal: np.ndarray, face_material: np.ndarray) -> np.ndarray:
    """(h, w) bool: pixels whose centre sample differs from a 4-neighbour's.

    prim  : (h, w) uint32 hit face (MISS where nothing is hit)
    lit   : (h, w) bool sunlit
    depth : (h, w) float depth (0 on a miss)
    face_normal (m, 3), face_material (m,) : per face

    Neighbours on one face differ only in shadow; between faces the pair is
    an edge when one misses, the material changes, the normals turn by more
    than ``acos(EDGE_NORMAL_COS)`` or the depth jumps by more than
    ``EDGE_DEPTH_REL``.
    """
    h, w = prim.shape
    edge = np.zeros((h, w), dtype=bool)
    flat_prim, flat_depth = prim.reshape(-1), depth.reshape(-1)
    for axis in (0, 1):
        first = (slice(1, None), slice(None)) if axis == 0 else (slice(None), slice(1, None))
        second = (slice(None, -1), slice(None)) if axis == 0 else (slice(None), slice(None, -1))
        pair = lit[first] != lit[second]
        i, j = np.nonzero(prim[first] != prim[second])
        b = i * w + j  # second pixel of each candidate pair (flat index)
        a = b + (w if axis == 0 else 1)
        pa, pb = np.take(flat_prim, a), np.take(flat_prim, b)
        miss = (pa == MISS) | (pb == MISS)
        fa, fb = np.where(miss, 0, pa), np.where(miss, 0, pb)
        turn = np.abs((np.take(face_normal, fa, axis=0) * np.take(face_normal, fb, axis=0)).sum(axis=1)) < EDGE_NORMAL_COS
        da, db = np.take(flat_depth, a), np.take(flat_depth, b)
        jump = np.abs(da - db) > EDGE_DEPTH_REL * np.minimum(da, db)
        differ = miss | turn | jump | (np.take(face_material, fa) != np.take(face_material, fb))
        pair[i[differ], j[differ]] = True
        edge[first] |= pair
        edge[second] |= pair
    return edge


def _car_anchors(vertices: np.ndarray, faces: np.ndarray, face_material: np.ndarray) -> np.ndarray | None:
    """(m, 3) float32 centroid of the connected car each face belongs to (0 off
    cars), so that each car gets one body colour; None without cars."""
    car = np.flatnonzero(face_material == MATERIALS.index("car"))
    if len(car) == 0:
        return None
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    f = faces[car]
    n = len(vertices)
    graph = coo_matrix((np.ones(2 * len(f)), (np.r_[f[:, 0], f[:, 1]], np.r_[f[:, 1], f[:, 2]])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    _, component = np.unique(label[f[:, 0]], return_inverse=True)
    centroid = vertices[f].mean(axis=1)
    count = np.bincount(component)
    sums = np.stack([np.bincount(component, weights=centroid[:, a]) for a in range(3)], axis=1)
    anchor = np.zeros((len(faces), 3), dtype=np.float32)
    anchor[car] = (sums / count[:, None])[component]
    return anchor


class SceneRenderer:
    """Renders views of one textured triangle scene.

    vertices      : (n, 3) float world coordinates (m, z up; any offset)
    faces         : (m, 3) int vertex indices
    face_material : (m,) int index into :data:`rooftops.synth.texture.MATERIALS`
    seed          : texture seed (same seed, same scene -> byte-identical renders)
    sun_azimuth_deg, sun_elevation_deg : sun position (azimuth clockwise from north)
    shadows       : cast shadow rays (hard shadows); off: sun term without occlusion
    markers       : (g, 2) float ground-control markers (x, y centres, m) painted on
                    the level ground as 2 x 2 checkerboards of side ``marker_size`` (m)
                    (:func:`rooftops.synth.texture.paint_markers`); None: none
    ground_period : > 0: the level ground's texture repeats with this period (m)
                    in x and y (:func:`rooftops.synth.texture.wrap_ground`); 0: none

    Cars (material "car") get one body colour per connected component (its
    centroid is the texture's anchor).  Texture coordinates are float32 world
    coordinates: keep the scene within a few km of the world origin.

    After each :meth:`render`, :attr:`timings` holds the seconds spent in
    ``rays`` (undistortion and primary ray casts), ``shadows`` (shadow ray
    casts), ``texture`` (albedo), ``shading`` (the rest: normals, light,
    sky, edge search, tone mapping) and ``total``, and :attr:`supersampled`
    the number of pixels that got sub-pixel rays.
    """

    def __init__(
        self,
        vertices,
        faces,
        face_material,
        seed: int,
        sun_azimuth_deg: float = SUN_AZIMUTH_DEG,
        sun_elevation_deg: float = SUN_ELEVATION_DEG,
        shadows: bool = True,
        markers=None,
        marker_size: float = 1.0,
        ground_period: float = 0.0,
    ):
        import open3d as o3d

        vertices = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        face_material = np.asarray(face_material).reshape(-1)
        if len(faces) == 0:
            raise ValueError("the scene has no faces")
        if len(face_material) != len(faces):
            raise ValueError(f"face_material has {len(face_material)} entries for {len(faces)} faces")
        if face_material.min() < 0 or face_material.max() >= len(MATERIALS):
            raise ValueError(f"face_material ids must lie in 0..{len(MATERIALS) - 1}")
        if faces.min() < 0 or faces.max() >= len(vertices):
            raise ValueError("faces index vertices that do not exist")
        used = vertices[faces].reshape(-1, 3)
        # recentre in float64 before the float32 cast (absolute coordinates lose precision)
        self.offset = (used.min(axis=0) + used.max(axis=0)) / 2.0
        # texture coordinates are float32 world coordinates (see texture.albedo)
        self._offset32 = self.offset.astype(np.float32)
        self.face_material = face_material.astype(np.int8)
        self.seed = int(seed)
        self.sun = sun_direction(sun_azimuth_deg, sun_elevation_deg).astype(np.float32)
        self.shadows = bool(shadows)
        self.markers = None if markers is None or not len(markers) else np.asarray(markers, np.float64).reshape(-1, 2)
        self.marker_size = float(marker_size)
        self.ground_period = float(ground_period)
        self._o3d = o3d
        self._face_normal = face_normals(np.asarray(vertices, np.float64), np.asarray(faces))[0].astype(np.float32)
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor.from_numpy(np.ascontiguousarray((vertices - self.offset).astype(np.float32))),
            o3d.core.Tensor.from_numpy(np.ascontiguousarray(faces.astype(np.uint32))),
        )
        self._face_anchor = _car_anchors(vertices, faces, self.face_material)
        self.timings: dict[str, float] = {}
        self.supersampled = 0

    # ------------------------------------------------------------------
    def render(self, camera: Camera, pose: Pose, samples: int = 2, adaptive: bool = True):
        """Render one view.

        camera   : intrinsics (image size, focal lengths, principal point, distortion)
        pose     : world-to-camera pose
        samples  : sub-pixel rays per pixel side (anti-aliasing); 1 = one ray per pixel
        adaptive : supersample only pixels at discontinuities (see the module
                   docstring); False supersamples every pixel (the reference;
                   about samples**2 times slower)

        Returns ``image`` (height, width, 3) uint8 RGB and ``depth``
        (height, width) float32: z in the camera frame of the centre ray's hit,
        0 where the ray misses.
        """
        offsets = subpixel_offsets(samples)
        start = time.perf_counter()
        self.timings = dict.fromkeys(("rays", "shadows", "texture", "shading"), 0.0)
        h, w = camera.height, camera.width
        t0 = time.perf_counter()
        dirs = camera_rays(camera)
        self._clock("rays", t0)
        R = np.asarray(pose.R, dtype=np.float32)
        origin = (np.asarray(pose.centre, dtype=np.float64) - self.offset).astype(np.float32)

        parts = [self._trace(dirs[:, s : s + RAY_BATCH], R, origin, camera.fx) for s in range(0, dirs.shape[1], RAY_BATCH)]
        radiance, t, prim, lit = (np.concatenate(p, axis=-1) if len(parts) > 1 else p[0] for p in zip(*parts))
        t0 = time.perf_counter()
        depth = np.where(prim != MISS, t, np.float32(0.0)).astype(np.float32).reshape(h, w)

        self.supersampled = 0
        if len(offsets) > 1:
            if adaptive:
                edge = _edge_mask(prim.reshape(h, w), lit.reshape(h, w), depth, self._face_normal, self.face_material)
                flagged = np.flatnonzero(edge)
            else:
                flagged = np.arange(h * w)
            self._clock("shading", t0)
            self.supersampled = len(flagged)
            per_batch = max(1, RAY_BATCH // len(offsets))
            for s in range(0, len(flagged), per_batch):
                pix = flagged[s : s + per_batch]
                t0 = time.perf_counter()
                centres = np.stack([pix % w + 0.5, pix // w + 0.5], axis=1)
                sub = pixel_rays(camera, (centres[:, None, :] + offsets[None]).reshape(-1, 2))
                self._clock("rays", t0)
                rad = self._trace(sub, R, origin, camera.fx)[0]
                t0 = time.perf_counter()
                radiance[:, pix] = rad.reshape(3, len(pix), len(offsets)).mean(axis=2)
                self._clock("shading", t0)
            t0 = time.perf_counter()

        level = np.clip(radiance, 0.0, 1.0, out=radiance)
        level *= np.float32(GAMMA_LEVELS - 1)
        level += np.float32(0.5)
        planes = np.take(_GAMMA_LUT, level.astype(np.int32))
        image = cv2.merge([planes[0].reshape(h, w), planes[1].reshape(h, w), planes[2].reshape(h, w)])
        self._clock("shading", t0)
        self.timings["total"] = time.perf_counter() - start
        return image, depth

    def visible(self, centre, points, tolerance: float = 0.05) -> np.ndarray:
        """(k,) bool: world points (k, 3) seen from ``centre`` (3,): the ray
        towards each point hits nothing nearer than ``tolerance`` (m) before it."""
        o3d = self._o3d
        points = np.asarray(points, np.float64).reshape(-1, 3)
        origin = np.asarray(centre, np.float64) - self.offset
        d = points - np.asarray(centre, np.float64)
        dist = np.linalg.norm(d, axis=1)
        rays = np.empty((len(points), 6), dtype=np.float32)
        rays[:, :3] = origin
        rays[:, 3:] = d / np.maximum(dist, 1e-12)[:, None]
        t = self._scene.cast_rays(o3d.core.Tensor.from_numpy(rays))["t_hit"].numpy()
        return t >= dist - tolerance

    def _clock(self, stage: str, since: float) -> None:
        self.timings[stage] += time.perf_counter() - since

    # ------------------------------------------------------------------
    def _trace(self, dirs_cam: np.ndarray, R: np.ndarray, origin: np.ndarray, focal: float):
        """Trace camera-frame rays (3, n) (z = 1) from ``origin`` (local frame).

        Returns radiance (3, n) float32 linear, t (n,) float32 (depth; inf on
        a miss), prim (n,) uint32 hit face (:data:`MISS` on a miss) and lit
        (n,) bool (sunlit hit).  Work arrays are channel-first (3, k).
        """
        o3d = self._o3d
        n = dirs_cam.shape[1]
        t0 = time.perf_counter()
        d = np.empty((3, n), dtype=np.float32)
        for a in range(3):  # world direction R^T d_cam
            np.multiply(dirs_cam[0], R[0, a], out=d[a])
            d[a] += dirs_cam[1] * R[1, a]
            d[a] += dirs_cam[2] * R[2, a]
        rays = np.empty((n, 6), dtype=np.float32)
        rays[:, :3] = origin
        rays[:, 3:] = d.T
        cast = self._scene.cast_rays(o3d.core.Tensor.from_numpy(rays))
        t = cast["t_hit"].numpy()
        prim = cast["primitive_ids"].numpy()
        hit = prim != MISS
        idx = np.flatnonzero(hit)
        every = len(idx) == n
        normals = cast["primitive_normals"].numpy()  # (n, 3) unit
        nrm = np.ascontiguousarray(normals.T) if every else np.ascontiguousarray(np.take(normals, idx, axis=0).T)
        self._clock("rays", t0)

        t0 = time.perf_counter()
        dh = d if every else np.take(d, idx, axis=1)
        th = t if every else np.take(t, idx)
        facing = nrm[0] * dh[0] + nrm[1] * dh[1] + nrm[2] * dh[2]
        nrm *= np.where(facing > 0, np.float32(-1.0), np.float32(1.0))  # camera side
        length = np.sqrt(dh[0] * dh[0] + dh[1] * dh[1] + dh[2] * dh[2])
        cos_i = np.abs(facing) / length
        footprint = th * length / np.float32(focal) / np.sqrt(np.maximum(cos_i, np.float32(MIN_FOOTPRINT_COS)))
        local = dh * th  # (3, k) hit points, local frame
        local += origin[:, None]
        mat = np.take(self.face_material, np.take(prim, idx))
        ndl = nrm[0] * self.sun[0] + nrm[1] * self.sun[1] + nrm[2] * self.sun[2]
        lit_h = ndl > 0
        self._clock("shading", t0)

        if self.shadows and len(idx):
            t0 = time.perf_counter()
            li = np.flatnonzero(lit_h)
            srays = np.empty((len(li), 6), dtype=np.float32)
            for a in range(3):
                srays[:, a] = np.take(local[a], li) + np.take(nrm[a], li) * np.float32(SHADOW_OFFSET)
            srays[:, 3:] = self.sun
            occluded = self._scene.test_occlusions(o3d.core.Tensor.from_numpy(srays)).numpy()
            lit_h[li[occluded]] = False
            self._clock("shadows", t0)

        t0 = time.perf_counter()
        world = local + self._offset32[:, None]
        anchor = None
        if self._face_anchor is not None and (mat == MATERIALS.index("car")).any():
            anchor = np.take(self._face_anchor, np.take(prim, idx), axis=0).T
        colour = albedo_planar(mat, world, nrm, self.seed, footprint, anchor, self.ground_period)
        if self.markers is not None:
            paint_markers(colour, world, nrm, footprint, self.markers, self.marker_size)
        self._clock("texture", t0)

        t0 = time.perf_counter()
        light = np.float32(0.5 * (SKY_AMBIENT + GROUND_AMBIENT)) + np.float32(0.5 * (SKY_AMBIENT - GROUND_AMBIENT)) * nrm[2]
        light += np.float32(SUN_INTENSITY) * np.where(lit_h, ndl, np.float32(0.0))
        colour *= light
        if every:
            radiance = colour
        else:
            miss = np.flatnonzero(~hit)
            dm = np.take(d, miss, axis=1)
            up = np.clip(dm[2] / np.sqrt(dm[0] * dm[0] + dm[1] * dm[1] + dm[2] * dm[2]), 0.0, 1.0)
            radiance = np.empty((3, n), dtype=np.float32)
            sky = np.sqrt(up)
            for a in range(3):
                radiance[a, idx] = colour[a]
                radiance[a, miss] = SKY_HORIZON[a] + (SKY_ZENITH[a] - SKY_HORIZON[a]) * sky
        lit = np.zeros(n, dtype=bool)
        lit[idx] = lit_h
        self._clock("shading", t0)
        return radiance, t, prim, lit
