"""Meshes of the fused cloud (stage 5 of ``rooftops reconstruct``).

- :func:`poisson_mesh`: Open3D screened Poisson, trimmed by density and by
  distance to the cloud (keeping small enclosed holes, :func:`enclosed_holes`)
  and back faces, cropped to the area of interest, cleaned of small pieces
  (:func:`remove_small_pieces`) and decimated.
- :func:`tsdf_mesh`: the alternative path, Open3D TSDF integration and
  marching cubes, in a canonical order (:func:`canonical_order`).
- :func:`mesh_colours`: vertex colours from the nearest cloud points;
  :func:`point_spacing`: the sampling distance of a cloud.

Conventions as :mod:`rooftops.recon.fusion`.
"""

from __future__ import annotations

import cv2
import numpy as np

from rooftops.config import MeshConfig
from rooftops.core.camera import fit_camera
from rooftops.core.mesh import face_areas
from rooftops.recon.fusion import COLOUR_MAX, DEFAULT_CONFIG, GREY, PointCloud

#: screened Poisson: cube diameter / samples' bounding-cube diameter (Open3D default)
POISSON_SCALE = 1.1
#: Poisson threads: one, since Open3D's multi-threaded solve is not deterministic
POISSON_THREADS = 1
#: the cloud is cropped to the area of interest grown by this many voxels
#: before Poisson, so that the surface at the crop edge is not a boundary artefact
AOI_PAD_VOXELS = 20.0
#: Poisson vertices farther than this many voxels from every cloud point are trimmed
#: (the extrapolated surface of an open scene; 0 disables)
MAX_GAP_VOXELS = 2.0
#: Poisson vertices whose normal makes a cosine below this with the normal of the
#: nearest cloud point are trimmed (the unseen back of surfaces seen from one side)
BACKFACE_COS = 0.0
#: TSDF: voxels per block side, initial block capacity (the CPU hash map grows),
#: and the summed view weight a surface needs to be extracted
TSDF_BLOCK_RESOLUTION = 8
TSDF_BLOCK_COUNT = 50_000
TSDF_MIN_WEIGHT = 2.0
#: connected pieces smaller than this many voxel areas (voxel_size ** 2) are removed
MIN_PIECE_VOXEL_AREAS = 400.0
#: pixel centres sit at integer + PIXEL_CENTRE here, at integers in Open3D
PIXEL_CENTRE = 0.5



def _o3d_mesh(vertices: np.ndarray, faces: np.ndarray):
    import open3d as o3d

    return o3d.geometry.TriangleMesh(o3d.utility.Vector3dVector(vertices), o3d.utility.Vector3iVector(faces.astype(np.int32)))


def poisson_mesh(cloud: PointCloud, config: MeshConfig = DEFAULT_CONFIG, aoi=None):
    """Screened Poisson mesh of an oriented cloud.

    cloud  : :class:`PointCloud` with normals
    config : ``poisson_depth`` (octree depth), ``density_quantile`` (vertices
             of lower Poisson density are trimmed), ``voxel_size`` (the scale
             of the trimming and cleaning thresholds), ``target_faces``
             (quadric decimation to at most this many faces; 0 = none)
    aoi    : optional (2, 3) min / max box: the cloud is cropped to it grown by
             AOI_PAD_VOXELS voxels before Poisson, the mesh to the box itself

    Steps: Poisson (Open3D, on coordinates recentred at the cloud's centre);
    trim vertices below the density quantile and (MAX_GAP_VOXELS) far from
    every cloud point, except small holes inside the surface
    (``max_hole_area``, :func:`enclosed_holes`), and back faces; crop; drop connected pieces smaller than
    MIN_PIECE_VOXEL_AREAS voxel areas; decimate.

    Returns vertices (n, 3) float64 world and faces (m, 3) int64.
    """
    import open3d as o3d

    voxel = float(config.voxel_size)
    box = None if aoi is None else np.asarray(aoi, dtype=np.float64).reshape(2, 3)
    if box is not None:
        pad = AOI_PAD_VOXELS * voxel
        cloud = cloud.cropped(np.stack([box[0] - pad, box[1] + pad]))
    if len(cloud) == 0:
        return np.empty((0, 3)), np.empty((0, 3), np.int64)
    centre = (cloud.points.min(axis=0) + cloud.points.max(axis=0)) / 2.0
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(cloud.points - centre))
    pcd.normals = o3d.utility.Vector3dVector(cloud.normals)
    mesh, density = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
        pcd, depth=int(config.poisson_depth), scale=POISSON_SCALE, linear_fit=False, n_threads=POISSON_THREADS
    )
    vertices = np.asarray(mesh.vertices) + centre
    faces = np.asarray(mesh.triangles).astype(np.int64)
    density = np.asarray(density)
    drop = density < np.quantile(density, config.density_quantile) if len(density) else np.zeros(0, bool)
    if len(vertices):
        from scipy.spatial import cKDTree

        mesh.compute_vertex_normals()
        dist, near = cKDTree(cloud.points - centre).query(vertices - centre)
        if MAX_GAP_VOXELS > 0:
            drop |= dist > MAX_GAP_VOXELS * voxel
        if config.max_hole_area > 0:
            drop &= ~enclosed_holes(vertices, faces, drop, config.max_hole_area)
        # the far side of thin sheets seen from one side (eaves, the scene's underside)
        # faces away from its nearest samples' normals
        facing = np.einsum("ij,ij->i", np.asarray(mesh.vertex_normals), cloud.normals[near])
        drop |= facing < BACKFACE_COS
    if box is not None:
        drop |= ~np.all((vertices >= box[0]) & (vertices <= box[1]), axis=1)
    vertices, faces = keep_vertices(vertices, faces, ~drop)
    vertices, faces = remove_small_pieces(vertices, faces, MIN_PIECE_VOXEL_AREAS * voxel * voxel)
    if config.target_faces and len(faces) > config.target_faces:
        vertices, faces = decimate(vertices, faces, config.target_faces)
    return vertices, faces


def decimate(vertices: np.ndarray, faces: np.ndarray, target: int):
    """Quadric decimation (Open3D) of vertices (n, 3), faces (m, 3) to at most ``target`` faces,
    on coordinates recentred at the mesh's centre (Open3D works in float64, but the error
    quadrics of georeferenced coordinates lose their precision)."""
    centre = (vertices.min(axis=0) + vertices.max(axis=0)) / 2.0
    dec = _o3d_mesh(vertices - centre, faces).simplify_quadric_decimation(int(target))
    dec.remove_degenerate_triangles()
    dec.remove_unreferenced_vertices()
    return np.asarray(dec.vertices) + centre, np.asarray(dec.triangles).astype(np.int64)


def enclosed_holes(vertices: np.ndarray, faces: np.ndarray, drop: np.ndarray, max_area: float) -> np.ndarray:
    """(n,) bool: the vertices of ``drop`` that form small holes in the kept surface.

    vertices (n, 3), faces (m, 3), drop (n,) bool (vertices to trim).  The
    dropped vertices fall into connected pieces (edges between two dropped
    vertices); a piece whose area (a third of each adjacent face's) is at most
    ``max_area`` is a hole — a patch without depth inside the surface — and is
    kept (True); the large pieces (the closed Poisson surface's far side, the
    unseen surroundings) are not.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    n = len(vertices)
    if not drop.any() or len(faces) == 0:
        return np.zeros(n, dtype=bool)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    both = drop[edges[:, 0]] & drop[edges[:, 1]]
    graph = coo_matrix((np.ones(int(both.sum())), (edges[both, 0], edges[both, 1])), shape=(n, n))
    count, piece = connected_components(graph, directed=False)
    face_area = face_areas(vertices, faces)
    vertex_area = np.bincount(faces.reshape(-1), np.repeat(face_area / 3.0, 3), minlength=n)
    piece_area = np.bincount(piece[drop], vertex_area[drop], minlength=count)
    return drop & (piece_area[piece] <= max_area)


def keep_vertices(vertices: np.ndarray, faces: np.ndarray, keep: np.ndarray):
    """The faces (m, 3) whose three vertices are kept (keep (n,) bool), vertices renumbered."""
    faces = faces[keep[faces].all(axis=1)]
    used = np.zeros(len(vertices), bool)
    used[faces.ravel()] = True
    index = np.cumsum(used) - 1
    return vertices[used], index[faces]


def remove_small_pieces(vertices: np.ndarray, faces: np.ndarray, min_area: float):
    """Drop connected pieces (vertex-connected) of area < ``min_area`` (m^2).

    vertices (n, 3), faces (m, 3) -> vertices (n', 3), faces (m', 3) renumbered.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(faces) == 0:
        return vertices, faces
    n = len(vertices)
    a, b = np.r_[faces[:, 0], faces[:, 1]], np.r_[faces[:, 1], faces[:, 2]]
    graph = coo_matrix((np.ones(len(a), np.int8), (a, b)), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    piece = label[faces[:, 0]]
    area = np.bincount(piece, weights=face_areas(vertices, faces), minlength=label.max() + 1)
    keep = np.zeros(n, bool)
    keep[faces.ravel()] = True
    return keep_vertices(vertices, faces, keep & (area[label] >= min_area))


def tsdf_mesh(depths, images, cameras, poses, voxel_size: float, truncation: float, depth_max: float):
    """TSDF fusion (Open3D ``VoxelBlockGrid``, CPU) and marching cubes.

    depths  : per view (h, w) float32 camera z, 0 = invalid (streamed, one at a time)
    images  : per view (h', w', 3) uint8 RGB (resized to the depth map) or None
    cameras : per view pinhole :class:`Camera` (no distortion: undistort first)
    poses   : per view world-to-camera :class:`Pose`
    voxel_size, truncation : TSDF voxel and truncation distance (m)
    depth_max : depths beyond this (m) are not integrated

    Surfaces are extracted where the summed weight (one per view) reaches
    TSDF_MIN_WEIGHT.  Coordinates are recentred at the mean camera centre
    inside Open3D (float32).

    Returns vertices (n, 3) float64 world, faces (m, 3) int64, colours (n, 3) uint8.
    """
    import open3d as o3d
    import open3d.core as o3c

    n = len(depths)
    if not (len(cameras) == len(poses) == n) or (images is not None and len(images) != n):
        raise ValueError("depths, images, cameras and poses must have one entry per view")
    device = o3c.Device("CPU:0")
    grid = o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight", "color"),
        attr_dtypes=(o3c.float32, o3c.float32, o3c.float32),
        attr_channels=(1, 1, 3),
        voxel_size=float(voxel_size),
        block_resolution=TSDF_BLOCK_RESOLUTION,
        block_count=TSDF_BLOCK_COUNT,
        device=device,
    )
    multiplier = float(truncation) / float(voxel_size)
    offset = np.mean([np.asarray(p.centre, np.float64) for p in poses], axis=0) if n else np.zeros(3)
    for i in range(n):
        depth = np.nan_to_num(np.asarray(depths[i], dtype=np.float32), nan=0.0, posinf=0.0, neginf=0.0)
        depth = np.ascontiguousarray(np.where((depth > 0) & (depth <= depth_max), depth, np.float32(0.0)))
        h, w = depth.shape
        if not depth.any():  # Open3D refuses a view that touches no block
            continue
        cam = fit_camera(cameras[i], h, w)
        if cam.model != "PINHOLE":
            raise ValueError("tsdf_mesh needs undistorted (PINHOLE) cameras")
        image = None if images is None else images[i]
        colour = np.full((h, w, 3), GREY, np.uint8) if image is None else np.asarray(image, np.uint8)
        if colour.shape[:2] != (h, w):
            colour = cv2.resize(colour, (w, h), interpolation=cv2.INTER_AREA)
        # Open3D puts pixel centres at integer coordinates: the principal point moves by half a pixel
        cx, cy = cam.cx - PIXEL_CENTRE, cam.cy - PIXEL_CENTRE
        K = o3c.Tensor(np.array([[cam.fx, 0.0, cx], [0.0, cam.fy, cy], [0.0, 0.0, 1.0]]), o3c.float64)
        R = np.asarray(poses[i].R, np.float64)
        extrinsic = np.eye(4)
        extrinsic[:3, :3] = R
        extrinsic[:3, 3] = R @ offset + np.asarray(poses[i].t, np.float64)
        E = o3c.Tensor(extrinsic, o3c.float64)
        d_img = o3d.t.geometry.Image(o3c.Tensor(depth))
        c_img = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(colour.astype(np.float32) / np.float32(COLOUR_MAX))))
        blocks = grid.compute_unique_block_coordinates(d_img, K, E, depth_scale=1.0, depth_max=float(depth_max), trunc_voxel_multiplier=multiplier)
        grid.integrate(blocks, d_img, c_img, K, K, E, depth_scale=1.0, depth_max=float(depth_max), trunc_voxel_multiplier=multiplier)
    mesh = grid.extract_triangle_mesh(weight_threshold=TSDF_MIN_WEIGHT)
    if "positions" not in mesh.vertex or len(mesh.vertex.positions) == 0:
        return np.empty((0, 3)), np.empty((0, 3), np.int64), np.empty((0, 3), np.uint8)
    vertices = mesh.vertex.positions.numpy().astype(np.float64) + offset
    faces = mesh.triangle.indices.numpy().astype(np.int64)
    if "colors" in mesh.vertex:
        colours = np.clip(np.round(mesh.vertex.colors.numpy() * COLOUR_MAX), 0, COLOUR_MAX).astype(np.uint8)
    else:
        colours = np.full((len(vertices), 3), GREY, np.uint8)
    return canonical_order(vertices, faces, colours)


def canonical_order(vertices: np.ndarray, faces: np.ndarray, colours: np.ndarray | None = None):
    """The same mesh in a canonical order (parallel extraction orders vary run to run).

    Vertices (n, 3) sorted by (x, y, z); each face (m, 3) rotated to start at
    its smallest index (orientation kept); faces sorted.  Colours (n, 3)
    follow the vertices.  Returns (vertices, faces) or (vertices, faces, colours).
    """
    order = np.lexsort((vertices[:, 2], vertices[:, 1], vertices[:, 0]))
    rank = np.empty(len(order), np.int64)
    rank[order] = np.arange(len(order))
    f = rank[faces]
    first = np.argmin(f, axis=1)
    f = np.take_along_axis(f, (first[:, None] + np.arange(3)[None, :]) % 3, axis=1)
    f = f[np.lexsort((f[:, 2], f[:, 1], f[:, 0]))]
    out = (vertices[order], f)
    return out if colours is None else out + (colours[order],)


def mesh_colours(vertices: np.ndarray, cloud: PointCloud, radius: float = 0.0, k: int = 8) -> np.ndarray:
    """(n, 3) uint8 colour of each mesh vertex (n, 3): the mean of its ``k`` nearest
    cloud points within ``radius`` (m; the nearest one where none is that close;
    ``radius`` 0: the nearest point's colour).  The tiles tell trees from roofs by it."""
    from scipy.spatial import cKDTree

    if len(cloud) == 0:
        return np.full((len(vertices), 3), GREY, np.uint8)
    if len(vertices) == 0:
        return np.zeros((0, 3), np.uint8)
    k = min(k, len(cloud)) if radius > 0 else 1
    centre = cloud.points.mean(axis=0)
    dist, idx = cKDTree(cloud.points - centre).query(vertices - centre, k=k)
    dist, idx = dist.reshape(len(vertices), k), idx.reshape(len(vertices), k)
    near = (dist <= radius) | (np.arange(k) == 0)
    rgb = (cloud.colours[idx].astype(np.float64) * near[..., None]).sum(axis=1) / near.sum(axis=1, keepdims=True)
    return np.clip(np.rint(rgb), 0, COLOUR_MAX).astype(np.uint8)


#: point spacing: neighbours counted and points sampled (every n-th) to measure it
SPACING_NEIGHBOURS = 8
SPACING_SAMPLES = 20_000


def point_spacing(points: np.ndarray) -> float:
    """The sampling distance (m) of a surface cloud (k, 3): sqrt(surface area per point),
    from the median distance r to the SPACING_NEIGHBOURS-th neighbour of every n-th point
    (those neighbours cover a disc of pi r^2).  A voxel-filtered cloud gives about
    its voxel size, a cloud of depth maps the ground sample distance of the maps."""
    from scipy.spatial import cKDTree

    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) <= SPACING_NEIGHBOURS:
        raise ValueError(f"{len(points)} points: too few to measure their spacing")
    sample = points[:: max(1, len(points) // SPACING_SAMPLES)]
    d, _ = cKDTree(points).query(sample, k=SPACING_NEIGHBOURS + 1)
    return float(np.median(d[:, -1]) * np.sqrt(np.pi / SPACING_NEIGHBOURS))
