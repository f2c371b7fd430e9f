"""Full-density meshes of the building tiles from the dense points (``rooftops tiles --points``).

The scene mesh of a flight is one screened Poisson surface whose octree cell is
the scene's extent / 2^depth (a 350 m village at depth 9: 75 cm) and which is
decimated to a fixed face count; it finds the ground and the footprints, but
holds only a few dozen triangles per house roof.  Each building's tile is
therefore meshed again from its own points, at a density that follows the
flight:

1. the fused points within the tile's footprint box grown by its margin (and a
   pad of CROP_PAD_EDGES edges, so that the surface at the crop is no artefact);
2. their sampling distance :func:`~rooftops.recon.meshing.point_spacing` (the
   fusion voxel or the depth maps' ground sample distance) gives the target
   edge ``TileConfig.mesh_edge`` (0: EDGE_SPACINGS = 3 times the spacing), grown where the tile
   would exceed ``max_tile_faces``;
3. screened Poisson at the octree depth whose cell is that edge or finer,
   trimmed like the scene mesh (:func:`~rooftops.recon.meshing.poisson_mesh`:
   density, distance to the points, back faces, small pieces);
4. the tile's own faces (:meth:`~rooftops.tiles.split.Tiling.assign`: the rule
   that cut the scene mesh) less the tree crowns beside the building that
   joined its footprint: connected raised green faces (excess green of the
   points' colour ``vegetation_exg`` or more) of MIN_CROWN_AREA or more (kept
   with ``max_vegetation_share`` 1, :func:`crowns`), decimated to the tile's area over the area of an
   equilateral triangle of the target edge; vertex colours from the points.

Tiles are meshed in parallel worker processes (``threads``), each tile on its
own, so the result does not depend on the number of workers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from rooftops.config import MeshConfig, TileConfig
from rooftops.core.colour import excess_green

#: the octree depth of a tile's Poisson surface is clipped to this range
MIN_DEPTH, MAX_DEPTH = 6, 11
#: area of an equilateral triangle per squared edge length
TRIANGLE_AREA = np.sqrt(3.0) / 4.0
#: the points are cropped this many target edges beyond the tile's margin
CROP_PAD_EDGES = 10.0
#: the target edge is this many times the points' sampling distance (``mesh_edge`` 0)
EDGE_SPACINGS = 3.0
#: the points sent to a worker process reach this far beyond a tile's margin (m)
WORKER_PAD_M = 20.0
#: connected raised green faces covering this much are a tree crown (m²; the smallest trees of the
#: scenes have crowns of about 3 m radius, a house roof's green specks cover well under this)
MIN_CROWN_AREA = 2.0
#: a tile with fewer points than this gets no mesh (its faces stay those of the scene mesh)
MIN_TILE_POINTS = 100


@dataclass
class TileMesh:
    """A tile's mesh from the points.

    vertices (n, 3) float64, faces (m, 3) int64, colours (n, 3) uint8 RGB;
    stats: points, spacing_m, edge_m, poisson_depth, faces, median_edge_m, seconds
    """

    vertices: np.ndarray
    faces: np.ndarray
    colours: np.ndarray
    stats: dict = field(default_factory=dict)


def tile_box(record: dict, margin: float) -> np.ndarray:
    """(2, 3) plan box of a ``tiles.json`` tile record's footprint grown by ``margin`` (heights unbounded)."""
    x0, y0, x1, y1 = record["footprint_bbox"]
    return np.array([[x0 - margin, y0 - margin, -np.inf], [x1 + margin, y1 + margin, np.inf]])


def target_edge(spacing: float, points: int, config: TileConfig) -> float:
    """The edge length (m) of a tile's mesh: ``mesh_edge`` (0: EDGE_SPACINGS x the points'
    ``spacing``), grown so that the surface the ``points`` sample (points x spacing^2)
    needs at most ``max_tile_faces`` triangles."""
    edge = float(config.mesh_edge) if config.mesh_edge > 0 else EDGE_SPACINGS * float(spacing)
    cap = np.sqrt(points * spacing**2 / (config.max_tile_faces * TRIANGLE_AREA))
    return float(max(edge, cap))


def poisson_depth(extent: float, edge: float) -> int:
    """The octree depth whose cell (``extent`` x POISSON_SCALE / 2^depth) is ``edge`` or finer."""
    from rooftops.recon.meshing import POISSON_SCALE

    return int(np.clip(np.ceil(np.log2(max(extent * POISSON_SCALE / edge, 1.0))), MIN_DEPTH, MAX_DEPTH))


def mesh_tile(cloud, tiling, t: int, config: TileConfig) -> TileMesh | None:
    """The mesh of tile ``t`` of a :class:`~rooftops.tiles.split.Tiling` from the
    :class:`~rooftops.recon.fusion.PointCloud` ``cloud`` (see the module docstring);
    None when the tile holds fewer than MIN_TILE_POINTS points or no faces."""
    from rooftops.core.mesh import face_areas
    from rooftops.recon.meshing import decimate, keep_vertices, mesh_colours, point_spacing, poisson_mesh

    started = time.perf_counter()
    box = tile_box(tiling.tiles[t], config.margin)
    near = cloud.cropped(box)
    if len(near) < MIN_TILE_POINTS:
        return None
    spacing = point_spacing(near.points)
    edge = target_edge(spacing, len(near), config)
    pad = CROP_PAD_EDGES * edge
    padded = box + np.array([[-pad, -pad, 0.0], [pad, pad, 0.0]])
    crop = cloud.cropped(padded)
    extent = float(np.max(crop.points.max(axis=0) - crop.points.min(axis=0)))
    depth = poisson_depth(extent, edge)
    vertices, faces = poisson_mesh(crop, MeshConfig(voxel_size=spacing, poisson_depth=depth, target_faces=0), aoi=padded)
    if len(faces):
        keep = tiling.assign(vertices[faces], config.margin, config.min_height) == t
        if config.max_vegetation_share < 1:  # the crowns of trees beside the building, merged into its footprint
            green = excess_green(mesh_colours(vertices, crop, radius=2 * spacing)[faces].mean(axis=1)) >= config.vegetation_exg
            keep &= ~crowns(vertices, faces, green & tiling.raised(vertices[faces], config.min_height))
        faces = faces[keep]
        vertices, faces = keep_vertices(vertices, faces, np.bincount(faces.ravel(), minlength=len(vertices)) > 0)
    if len(faces) == 0:
        return None
    area = float(face_areas(vertices, faces).sum())
    target = int(min(config.max_tile_faces, np.ceil(area / (edge**2 * TRIANGLE_AREA))))
    if len(faces) > target:
        vertices, faces = decimate(vertices, faces, target)
    colours = mesh_colours(vertices, crop, radius=2 * spacing)
    lengths = np.linalg.norm(vertices[faces] - vertices[np.roll(faces, 1, axis=1)], axis=2)
    stats = {"points": int(len(near)), "spacing_m": round(spacing, 4), "edge_m": round(edge, 4), "poisson_depth": depth,
             "faces": int(len(faces)), "median_edge_m": round(float(np.median(lengths)), 4),
             "seconds": round(time.perf_counter() - started, 2)}
    return TileMesh(vertices, faces, colours, stats)


def crowns(vertices: np.ndarray, faces: np.ndarray, green: np.ndarray) -> np.ndarray:
    """(m,) bool: the faces of ``green`` (m,) bool (raised and green) that form connected
    pieces (through shared vertices) of MIN_CROWN_AREA or more: tree crowns; green
    specks on a roof (moss, a shadowed patch, a few mixed colours) stay."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from rooftops.core.mesh import face_areas

    if not green.any():
        return green
    g = faces[green]
    n = len(vertices)
    graph = coo_matrix((np.ones(2 * len(g), np.int8), (np.r_[g[:, 0], g[:, 1]], np.r_[g[:, 1], g[:, 2]])), shape=(n, n))
    _, piece = connected_components(graph, directed=False)
    area = np.bincount(piece[g[:, 0]], face_areas(vertices, g), minlength=piece.max() + 1)
    out = np.zeros(len(faces), dtype=bool)
    out[np.flatnonzero(green)] = area[piece[g[:, 0]]] >= MIN_CROWN_AREA
    return out


def mesh_tiles(cloud, tiling, config: TileConfig, threads: int = 1, progress=None) -> list:
    """:func:`mesh_tile` of every tile (a list, None where a tile got no mesh), ``threads``
    worker processes; ``progress(line)`` is told of each finished tile."""
    n = len(tiling.tiles)
    if n == 0:
        return []
    started = time.perf_counter()

    def told(t, mesh, done):
        if progress is not None:
            from rooftops.core.progress import eta_line

            what = (f"{tiling.tiles[t]['name']}: {mesh.stats['faces']} faces, edge {mesh.stats['median_edge_m']:.3f} m "
                    f"from {mesh.stats['points']} points") if mesh is not None else f"{tiling.tiles[t]['name']}: no mesh"
            progress(f"{eta_line(done, n, started, 'tile meshes')}: {what}")

    out: list = [None] * n
    if threads <= 1 or n == 1:
        for t in range(n):
            out[t] = mesh_tile(cloud, tiling, t, config)
            told(t, out[t], t + 1)
        return out
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # each worker gets its tile's points only, with room for the crop pad of any edge up to WORKER_PAD_M / CROP_PAD_EDGES
    pad = config.margin + max(WORKER_PAD_M, CROP_PAD_EDGES * config.mesh_edge)
    with ProcessPoolExecutor(max_workers=min(threads, n), mp_context=multiprocessing.get_context("spawn")) as pool:
        jobs = {pool.submit(mesh_tile, cloud.cropped(tile_box(tiling.tiles[t], pad)), tiling, t, config): t
                for t in range(n)}
        for done, job in enumerate(as_completed(jobs), start=1):
            t = jobs[job]
            out[t] = job.result()
            told(t, out[t], done)
    return out
