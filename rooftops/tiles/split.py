"""Per-building tiles of a scene mesh: ``rooftops tiles`` (the join is :mod:`rooftops.tiles.join`).

A reconstructed scene holds several buildings on a ground surface (with
trees, cars, ...).  :func:`building_tiles` splits its faces into one tile per
building, so that each building is segmented as an independent job, and
:func:`join_tiles` puts the segmentations back together into one result
for the whole scene.

How the tiles are found (all on a raster of ``TileConfig.cell_size``):

1. ground model (``ground``): the lowest height of the mesh in every cell
   (vertices and face centroids); with "csf" (the default) those lowest points
   go to the cloth simulation filter (``csf_*``: a cloth dropped onto the
   upside-down cloud, which follows slopes, embankments and mounds and
   bridges buildings and trees), the lowest ground point per cell is the
   ground and the cells without one (under buildings) are interpolated from
   the ground around them; with "opening" (level ground) empty cells take their
   nearest neighbour's and a grey opening with a window of ``ground_window``
   metres removes everything narrower than the window (buildings, trees —
   and cuts a slope into terraces); either way a 3 x 3 grey closing against
   isolated pits;
2. faces whose centroid lies ``min_height`` or more above the ground are
   *raised*; their footprint (each face sampled at the cell size) is
   dilated by half of ``gap``, its holes filled (courtyards, roofs of
   buildings wider than the window), and cut into 8-connected components;
3. components covering ``min_footprint_area`` or more (and, when
   ``min_wall_height`` is set, with walls: steep faces on or beside the
   footprint of at least that times its outline's length — raised terrain,
   a slope or an embankment, has none) are candidates; where the mesh has
   vertex colours (``rooftops reconstruct`` writes them), a candidate whose
   raised faces are mostly green — the share of their area with an
   excess-green index ExG = 2g - r - b (on chromaticity r, g, b =
   R, G, B / (R + G + B)) of ``vegetation_exg`` or more exceeds
   ``max_vegetation_share`` — is vegetation (tree crowns, a grassed
   embankment or mound) and no building.  The others are buildings, ordered
   west to east (then south to north) and named ``b000``, ``b001``, ...;
   each rejected candidate is listed with its reason (``Tiling.rejected``,
   ``tiles.json``'s ``rejected``);
4. every face whose vertices or centroid come within ``margin`` of a
   building's footprint goes to the tile of the nearest building: the
   building, whatever stands on it, and a ring of ground (the segmentation
   tells roofs from ground by the ground's height).  A roof lies on its own
   building's footprint (distance 0), so neighbours' roofs never share a
   tile.  Farther faces belong to no tile (-1), and so do the raised faces of
   the small components (trees, cars, sheds below ``min_footprint_area``):
   they are not the building, and the planar bits of a reconstructed tree
   crown would pass for small roof planes.

Files: :func:`write_tiles` writes TILES_DIR/``tiles.json`` (format
``rooftops.tiles`` version 1), one PLY per tile (the faces in input order,
unused vertices dropped, the int face property ``source_face`` = the face's
index in the input mesh, plus the input PLY's own integer face properties)
and ``tiles.png``.  Given the dense points (``--points``: the reconstruction's
``fused.ply``), every building's tile is instead meshed again from its own
points at full density (:mod:`rooftops.tiles.remesh`: the coarse scene mesh
finds the ground and the footprints, the points give the roofs' detail); such
a tile's PLY has vertex colours and no ``source_face``, and ``rest.ply`` holds
the scene's faces in none of those tiles.  Every tile's PLY carries the input PLY's georeference
(:mod:`rooftops.core.georef`) in its header comments, and a mesh of arbitrary
scale (georeference method "none") is refused before anything is written:
the metric thresholds above mean nothing in it.  :func:`join_tiles` reads each tile's ``rooftops
segment`` OUTDIR (BUILDINGS_DIR/<name>/) and writes the scene's
``segments.ply`` (face properties ``segment``, ``roof_plane``, ``building``),
``segments.json``, ``roofs.json`` (``rooftops.roofs`` version 1 with a
``buildings`` list), ``buildings.json``, ``roofs.city.json`` (one
``Building`` per tile with roof planes), ``roofs.geojson`` and the renders.
"""

from __future__ import annotations

import json
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rooftops import __version__
from rooftops.config import TileConfig
from rooftops.core.colour import excess_green

#: ``tiles.json`` identifies itself with these
TILES_FORMAT = "rooftops.tiles"
TILES_FORMAT_VERSION = 1
#: the raster never has more cells than this (the cell size grows instead)
MAX_CELLS = 25_000_000
#: faces are sampled at most this many steps along their longest edge
MAX_SUBDIVISIONS = 64
#: sample points handled at once when rasterising faces
SAMPLE_CHUNK = 4_000_000
#: face property of the tiles' PLYs holding the index of the face in the input mesh
SOURCE_FACE = "source_face"
#: with tiles meshed from the points: the scene's faces in none of them (``source_face``), for the join
REST_FILE = "rest.ply"
#: roof type of ``roofs.json``'s aggregate building when several buildings have roof planes
MULTIPLE = "multiple"


#: ground model: empty cells this close (cells) to a known one take its height; farther ones are interpolated
FILL_NEAREST_CELLS = 2.0
#: weight that ties each interpolated cell to its nearest known height (keeps regions without a rim solvable)
FILL_REGULARISATION = 1e-6
#: faces steeper than this (degrees from horizontal) count as walls
WALL_MIN_TILT_DEG = 60.0


class TileError(ValueError):
    """Tiles or their segmentations are missing or inconsistent; the message names the file."""


@dataclass(frozen=True)
class Grid:
    """A raster over the plan (x, y): cell (i, j) covers
    ``origin + (i, j) * cell`` to ``origin + (i + 1, j + 1) * cell``; shape (nx, ny)."""

    origin: np.ndarray
    cell: float
    shape: tuple

    @classmethod
    def around(cls, xy: np.ndarray, cell: float, pad: float) -> Grid:
        """The grid over points (k, 2) plus ``pad`` metres; the cell grows to stay under :data:`MAX_CELLS`."""
        lo, hi = xy.min(axis=0) - pad, xy.max(axis=0) + pad
        span = hi - lo
        cell = max(float(cell), float(np.sqrt(span[0] * span[1] / MAX_CELLS)))
        shape = tuple(int(n) for n in np.ceil(span / cell).astype(np.int64) + 1)
        return cls(lo, cell, shape)

    def index(self, xy: np.ndarray) -> np.ndarray:
        """Flat cell index (...,) of points (..., 2), clipped to the grid."""
        ij = np.floor((xy - self.origin) / self.cell).astype(np.int64)
        i = np.clip(ij[..., 0], 0, self.shape[0] - 1)
        j = np.clip(ij[..., 1], 0, self.shape[1] - 1)
        return i * self.shape[1] + j

    def centres(self, flat: np.ndarray) -> np.ndarray:
        """(k, 2) plan position of the centres of cells ``flat`` (k,)."""
        i, j = np.divmod(np.asarray(flat, dtype=np.int64), self.shape[1])
        return self.origin + (np.stack([i, j], axis=1) + 0.5) * self.cell


@dataclass
class Tiling:
    """Result of :func:`building_tiles`.

    label  : (m,) int64 tile of each face, -1 for faces in no tile
    tiles  : per tile: id, name, faces, footprint_area (m²), footprint_bbox
             [xmin, ymin, xmax, ymax], centroid [x, y], ground_height, height
             (top of its faces above its ground)
    ground : (nx, ny) ground heights of ``grid``
    grid   : the raster of the ground model and the footprints
    stats  : counts of the steps (raised faces, components, small components, ...)
    rejected : per candidate of ``min_footprint_area`` or more that is no building:
             footprint_area (m²), centroid [x, y], wall_height (steep-face
             area per metre of outline), vegetation_share (None without
             vertex colours) and reason (text)
    nearest, distance : (nx * ny,) the nearest building's tile of every cell and
             its distance (m); None when tiling is off (every face in tile 0)
    building_cell : (nx * ny,) the tile whose footprint component holds the
             cell, -1 elsewhere (raised faces there are in no tile)
    """

    label: np.ndarray
    tiles: list
    ground: np.ndarray
    grid: Grid
    stats: dict = field(default_factory=dict)
    rejected: list = field(default_factory=list)
    nearest: np.ndarray | None = None
    distance: np.ndarray | None = None
    building_cell: np.ndarray | None = None

    def raised(self, tri: np.ndarray, min_height: float) -> np.ndarray:
        """(k,) bool: triangles (k, 3, 3) whose centroid is ``min_height`` or more above the ground."""
        return self._raised_at(np.asarray(tri, dtype=np.float64).reshape(-1, 3, 3).mean(axis=1), min_height)

    def _raised_at(self, centroid: np.ndarray, min_height: float) -> np.ndarray:
        return centroid[:, 2] - self.ground.reshape(-1)[self.grid.index(centroid[:, :2])] >= min_height

    def assign(self, tri: np.ndarray, margin: float, min_height: float) -> np.ndarray:
        """(k,) tile of each triangle (k, 3, 3) of the scene (-1: none), by the rule of
        step 4 of the module docstring: the nearest building whose footprint one of
        its corners or its centroid comes within ``margin`` of; faces raised
        ``min_height`` above the ground outside every building's component are in none."""
        tri = np.asarray(tri, dtype=np.float64).reshape(-1, 3, 3)
        k = len(tri)
        if self.nearest is None:
            return np.zeros(k, dtype=np.int64)
        if not self.tiles:
            return np.full(k, -1, dtype=np.int64)
        centroid = tri.mean(axis=1)
        probes = self.grid.index(np.concatenate([tri, centroid[:, None]], axis=1)[..., :2])  # (k, 4)
        d = self.distance[probes]
        best = np.argmin(d, axis=1)
        pick = probes[np.arange(k), best]
        label = np.where(d[np.arange(k), best] <= margin, self.nearest[pick], -1).astype(np.int64)
        # raised faces of small components (trees, cars, sheds) and of rejected ones stay out of every tile
        label[self._raised_at(centroid, min_height) & (self.building_cell[self.grid.index(centroid[:, :2])] < 0)] = -1
        return label


def _disk(radius: int) -> np.ndarray:
    """(2r+1, 2r+1) bool disk of ``radius`` cells."""
    r = np.arange(-radius, radius + 1)
    return (r[:, None] ** 2 + r[None, :] ** 2) <= radius**2 + 1e-9


def _lattice(order: int) -> np.ndarray:
    """(q, 3) barycentric coordinates of a triangle's points at 1/``order`` steps, q = (s+1)(s+2)/2."""
    i, j = np.meshgrid(np.arange(order + 1), np.arange(order + 1), indexing="ij")
    keep = i + j <= order
    a, b = i[keep] / order, j[keep] / order
    return np.stack([a, b, 1.0 - a - b], axis=1)


def face_cells(grid: Grid, tri_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The cells a set of triangles covers: sample points at most a cell apart.

    tri_xy (k, 3, 2) plan corners.  Returns (flat cell, triangle) pairs,
    both (p,) int64, unsorted and with repeats.
    """
    edge = np.linalg.norm(tri_xy[:, [1, 2, 0]] - tri_xy, axis=2).max(axis=1)
    steps = np.clip(np.ceil(edge / grid.cell).astype(np.int64), 1, MAX_SUBDIVISIONS)
    cells, owner = [], []
    for s in np.unique(steps):
        bary = np.concatenate([_lattice(int(s)), [[1 / 3, 1 / 3, 1 / 3]]])  # with the centroid
        sel = np.flatnonzero(steps == s)
        for chunk in np.array_split(sel, max(1, len(sel) * len(bary) // SAMPLE_CHUNK + 1)):
            pts = np.einsum("qv,kvd->kqd", bary, tri_xy[chunk])  # (k, q, 2)
            cells.append(grid.index(pts).reshape(-1))
            owner.append(np.repeat(chunk, len(bary)))
    if not cells:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(cells), np.concatenate(owner)


def _lowest_per_cell(grid: Grid, points: np.ndarray) -> np.ndarray:
    """(nx, ny) lowest height of the points (k, 3) in each cell, +inf where a cell has none."""
    flat = grid.index(points[:, :2])
    zmin = np.full(grid.shape[0] * grid.shape[1], np.inf)
    order = np.argsort(flat, kind="stable")
    cells, start = np.unique(flat[order], return_index=True)
    zmin[cells] = np.minimum.reduceat(points[order, 2], start)
    return zmin.reshape(grid.shape)


def _fill_empty(grid: Grid, z: np.ndarray) -> np.ndarray:
    """(nx, ny) heights with the empty (non-finite) cells filled: those within
    :data:`FILL_NEAREST_CELLS` cells of a known one (gaps between the points) from
    their nearest known cell; the wider empty regions (under buildings, dense
    trees) by Laplace interpolation from the cells around them (the membrane
    through them: 4-neighbour mean at every filled cell, one sparse linear
    system; a plane, a slope's ground, comes out exactly).  Deterministic."""
    from scipy import ndimage
    from scipy.sparse import coo_matrix
    from scipy.sparse.linalg import spsolve

    empty = ~np.isfinite(z)
    if not empty.any() or empty.all():
        return np.where(empty, 0.0, z)
    dist, (ii, jj) = ndimage.distance_transform_edt(empty, return_indices=True)
    out = z[ii, jj]
    wide = dist > FILL_NEAREST_CELLS
    n = int(wide.sum())
    if n == 0:
        return out
    nx, ny = z.shape
    index = np.full(z.shape, -1, dtype=np.int64)
    index[wide] = np.arange(n)
    wi, wj = np.nonzero(wide)
    rows, cols, vals = [np.arange(n)], [np.arange(n)], [np.full(n, FILL_REGULARISATION)]
    rhs = FILL_REGULARISATION * out[wi, wj]
    for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
        ni, nj = wi + di, wj + dj
        inside = (ni >= 0) & (ni < nx) & (nj >= 0) & (nj < ny)
        k = np.flatnonzero(inside)
        other = index[ni[k], nj[k]]
        rows.append(k)
        cols.append(k)
        vals.append(np.ones(len(k)))  # degree
        unknown = other >= 0
        rows.append(k[unknown])
        cols.append(other[unknown])
        vals.append(-np.ones(int(unknown.sum())))
        known = k[~unknown]
        np.add.at(rhs, known, out[ni[known], nj[known]])
    a = coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(n, n)).tocsc()
    out[wi, wj] = spsolve(a, rhs)
    return out


@contextmanager
def _quiet_stdout():
    """Silence the C++ library's progress lines on file descriptor 1 (restored after)."""
    import os
    import sys

    try:
        sys.stdout.flush()
        fd = os.dup(1)
    except (OSError, ValueError):  # no real stdout (a captured test stream): nothing to silence
        yield
        return
    try:
        with open(os.devnull, "w") as null:
            os.dup2(null.fileno(), 1)
            yield
    finally:
        os.dup2(fd, 1)
        os.close(fd)


def csf_ground_points(points: np.ndarray, config: TileConfig) -> np.ndarray:
    """(k,) bool: which points (k, 3) the cloth simulation filter calls ground.

    The cloth simulation filter (Zhang et al. 2016, ``cloth-simulation-filter``,
    import ``CSF``) turns the cloud upside down and lets a cloth of particles
    ``csf_cloth_resolution`` metres apart and stiffness ``csf_rigidness`` fall
    onto it for ``csf_iterations`` steps; points within ``csf_class_threshold``
    of the settled cloth are ground.  The cloud is shifted to its centre first
    (single-precision arithmetic inside).  Deterministic (one OpenMP thread).
    """
    import CSF
    from threadpoolctl import threadpool_limits

    keep = np.zeros(len(points), dtype=bool)
    if len(points) == 0:
        return keep
    centre = np.r_[np.median(points[:, :2], axis=0), np.median(points[:, 2])]
    csf = CSF.CSF()
    csf.params.bSloopSmooth = bool(config.csf_slope_smooth)
    csf.params.cloth_resolution = float(config.csf_cloth_resolution)
    csf.params.rigidness = int(config.csf_rigidness)
    csf.params.class_threshold = float(config.csf_class_threshold)
    csf.params.interations = int(config.csf_iterations)
    csf.params.time_step = 0.65
    # one OpenMP thread: the library's parallel cloth update races (a few points change class from
    # run to run with 2 threads); on one it is deterministic, and no slower on two cores
    with _quiet_stdout(), threadpool_limits(1, user_api="openmp"):
        csf.setPointCloud(np.ascontiguousarray(points - centre, dtype=np.float64))
        ground, other = CSF.VecInt(), CSF.VecInt()
        csf.do_filtering(ground, other, False)
    keep[np.asarray(list(ground), dtype=np.int64)] = True
    return keep


def ground_model(grid: Grid, points: np.ndarray, window: float, config: TileConfig | None = None) -> np.ndarray:
    """(nx, ny) ground heights from points (k, 3) (the mesh's vertices and face centroids).

    ``config.ground`` "csf" (``config`` None: "opening", as before the cloth):
    the lowest point of each cell goes to the cloth simulation filter
    (:func:`csf_ground_points`); the lowest ground point per cell is the ground
    there, and the cells without one (under buildings, dense trees) are
    interpolated linearly from the ground around them (:func:`_fill_empty`),
    then a 3 x 3 grey closing against isolated pits.  "opening": the lowest
    height per cell, empty cells filled from their nearest non-empty cell, a
    3 x 3 grey closing, then a grey opening of ``window`` metres that removes
    whatever is narrower (buildings, trees) — and cuts slopes into terraces.
    """
    from scipy import ndimage

    zmin = _lowest_per_cell(grid, points)
    if config is not None and config.ground == "csf":
        cells = np.flatnonzero(np.isfinite(zmin.reshape(-1)))
        lowest = np.c_[grid.centres(cells), zmin.reshape(-1)[cells]]
        is_ground = csf_ground_points(lowest, config)
        z = np.full(zmin.size, np.inf)
        z[cells[is_ground]] = lowest[is_ground, 2]
        z = _fill_empty(grid, z.reshape(grid.shape))
        return ndimage.grey_closing(z, size=(3, 3), mode="nearest")
    empty = ~np.isfinite(zmin)
    if empty.any():
        _, (ii, jj) = ndimage.distance_transform_edt(empty, return_indices=True)
        zmin = zmin[ii, jj]
    zmin = ndimage.grey_closing(zmin, size=(3, 3), mode="nearest")
    w = max(3, int(np.ceil(window / grid.cell)) | 1)
    return ndimage.grey_opening(zmin, size=(w, w), mode="nearest")


def building_tiles(vertices, faces, config: TileConfig = TileConfig(), name: str = "mesh", colours=None) -> Tiling:
    """Split a z-up metric mesh into per-building tiles (see the module docstring).

    vertices (n, 3), faces (m, 3), colours (n, 3 | 4) uint8 RGB per vertex or
    None (no vegetation test).  Returns a :class:`Tiling` whose
    ``label`` (m,) gives each face's tile (0..t-1) or -1.  Deterministic.
    With ``config.enabled`` false every face is in tile 0.
    """
    from scipy import ndimage

    from rooftops.core.mesh import MeshError
    from rooftops.core.topology import face_normals

    vertices = np.asarray(vertices, dtype=np.float64)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
        raise MeshError(f"{name}: expected vertices (n, 3) and at least one triangle face (m, 3)")
    if faces.min() < 0 or faces.max() >= len(vertices):
        raise MeshError(f"{name}: face indices refer to vertices that do not exist")
    used = np.unique(faces)
    if not np.isfinite(vertices[used]).all():
        raise MeshError(f"{name}: vertices with NaN or infinite coordinates")
    m = len(faces)
    tri = vertices[faces]  # (m, 3, 3)
    centroid = tri.mean(axis=1)
    grid = Grid.around(vertices[used, :2], config.cell_size, config.margin + 2 * config.cell_size)
    ground = ground_model(grid, np.concatenate([vertices[used], centroid]), config.ground_window, config)
    gflat = ground.reshape(-1)
    height = centroid[:, 2] - gflat[grid.index(centroid[:, :2])]
    raised = height >= config.min_height
    stats = {"cell_size": grid.cell, "raster": list(grid.shape), "raised_faces": int(raised.sum())}

    if not config.enabled:
        label = np.zeros(m, dtype=np.int64)
        foot = np.unique(grid.index(centroid[:, :2]))
        return Tiling(label, [_tile_record(0, foot, label, grid, ground, tri)], ground, grid, dict(stats, components=None))

    # footprint of the raised faces, its components
    mask = np.zeros(grid.shape[0] * grid.shape[1], dtype=bool)
    cells, _ = face_cells(grid, tri[raised][:, :, :2])
    mask[cells] = True
    mask = mask.reshape(grid.shape)
    radius = round(0.5 * config.gap / grid.cell)
    disk = _disk(radius) if radius > 0 else np.ones((1, 1), bool)
    grown = ndimage.binary_fill_holes(ndimage.binary_dilation(mask, disk) if radius > 0 else mask)
    comp, n_comp = ndimage.label(grown, structure=np.ones((3, 3), bool))
    # footprints: the raised cells and the holes filled (undo the dilation only)
    footprint = (ndimage.binary_erosion(grown, disk, border_value=1) if radius > 0 else grown) | mask
    comp = np.where(footprint, comp, 0)
    area = np.bincount(comp.reshape(-1), minlength=n_comp + 1) * grid.cell**2
    # walls: steep faces on or next to each footprint, per metre of its outline
    outline = footprint & ~ndimage.binary_erosion(footprint, np.ones((3, 3), bool), border_value=0)
    perimeter = np.bincount(comp[outline], minlength=n_comp + 1) * grid.cell
    unit_normal, face_area = face_normals(vertices, faces)
    steep = np.abs(unit_normal[:, 2]) < np.cos(np.radians(WALL_MIN_TILT_DEG))
    near = ndimage.grey_dilation(comp, footprint=np.ones((3, 3), bool))  # walls stand on the footprint's edge
    wall_area = np.bincount(near.reshape(-1)[grid.index(centroid[steep, :2])], face_area[steep], minlength=n_comp + 1)
    walled = (wall_area >= config.min_wall_height * perimeter) if config.min_wall_height > 0 else np.ones(n_comp + 1, dtype=bool)
    wall_height = wall_area / np.maximum(perimeter, grid.cell)
    face_comp = comp.reshape(-1)[grid.index(centroid[:, :2])]
    # vegetation: the share of the raised faces' area that is green
    green = np.full(n_comp + 1, np.nan)
    if colours is not None:
        colours = np.asarray(colours)
        if colours.ndim != 2 or colours.shape[0] != len(vertices) or colours.shape[1] < 3:
            raise MeshError(f"{name}: expected one RGB colour per vertex, got an array of shape {colours.shape}")
        face_rgb = colours[faces, :3].astype(np.float64).mean(axis=1)  # (m, 3)
        is_green = excess_green(face_rgb) >= config.vegetation_exg
        rc, ra = face_comp[raised], face_area[raised]
        total = np.bincount(rc, ra, minlength=n_comp + 1)
        green = np.bincount(rc, ra * is_green[raised], minlength=n_comp + 1) / np.where(total > 0, total, 1.0)
    vegetation = np.nan_to_num(green, nan=0.0) > config.max_vegetation_share
    ids = np.arange(n_comp + 1)
    candidate = (area >= config.min_footprint_area) & (ids > 0)
    big = np.flatnonzero(candidate & walled & ~vegetation)
    rejected = []
    for c in np.flatnonzero(candidate & ~(walled & ~vegetation)):
        reasons = []
        if not walled[c]:
            reasons.append(f"no walls (wall height {wall_height[c]:.2f} < min_wall_height {config.min_wall_height:g})")
        if vegetation[c]:
            reasons.append(f"vegetation (ExG >= {config.vegetation_exg:g} on {green[c]:.0%} of its raised faces' area, "
                           f"> max_vegetation_share {config.max_vegetation_share:g})")
        xy = grid.centres(np.flatnonzero(comp.reshape(-1) == c))
        rejected.append({"footprint_area": round(float(area[c]), 3), "centroid": [round(float(v), 3) for v in xy.mean(axis=0)],
                         "wall_height": round(float(wall_height[c]), 3),
                         "vegetation_share": None if np.isnan(green[c]) else round(float(green[c]), 3),
                         "reason": "; ".join(reasons)})
    stats.update(components=int(n_comp), small_components=int(((area < config.min_footprint_area) & (ids > 0)).sum()),
                 wall_less_components=int((candidate & ~walled).sum()),
                 vegetation_components=int((candidate & vegetation).sum()), vertex_colours=colours is not None)
    if len(big) == 0:
        return Tiling(np.full(m, -1, dtype=np.int64), [], ground, grid, dict(stats, unassigned_faces=m), rejected)

    # order west to east, then south to north; tile index per component
    cflat = comp.reshape(-1)
    in_big = np.flatnonzero(np.isin(cflat, big))
    xy = grid.centres(in_big)
    _, inv = np.unique(cflat[in_big], return_inverse=True)
    cx = np.bincount(inv, weights=xy[:, 0]) / np.bincount(inv)
    cy = np.bincount(inv, weights=xy[:, 1]) / np.bincount(inv)
    rank = np.empty(len(big), dtype=np.int64)
    rank[np.lexsort((cy, cx))] = np.arange(len(big))
    tile_of_comp = np.full(n_comp + 1, -1, dtype=np.int64)
    tile_of_comp[big] = rank

    # nearest building cell and its distance, for every cell; each face to a tile (Tiling.assign)
    owner = tile_of_comp[comp]
    dist, (ii, jj) = ndimage.distance_transform_edt(owner < 0, sampling=grid.cell, return_indices=True)
    tiling = Tiling(np.zeros(0, np.int64), [None] * len(big), ground, grid, stats, rejected,
                    nearest=owner[ii, jj].reshape(-1), distance=dist.reshape(-1), building_cell=tile_of_comp[cflat])
    tiling.label = label = tiling.assign(tri, config.margin, config.min_height)
    tiling.tiles = [_tile_record(t, np.flatnonzero(owner.reshape(-1) == t), label, grid, ground, tri) for t in range(len(big))]
    stats.update(unassigned_faces=int((label < 0).sum()))
    return tiling


def _tile_record(t: int, cells: np.ndarray, label: np.ndarray, grid: Grid, ground: np.ndarray, tri: np.ndarray) -> dict:
    """The ``tiles.json`` record of tile ``t`` with footprint ``cells`` (flat indices)."""
    xy = grid.centres(cells)
    half = 0.5 * grid.cell
    ground_z = float(np.median(ground.reshape(-1)[cells]))
    top = float(tri[label == t][..., 2].max())
    return {
        "id": int(t),
        "name": tile_name(t),
        "file": f"{tile_name(t)}.ply",
        "faces": int((label == t).sum()),
        "footprint_area": round(float(len(cells) * grid.cell**2), 3),
        "footprint_bbox": [round(float(v), 3) for v in (*(xy.min(axis=0) - half), *(xy.max(axis=0) + half))],
        "centroid": [round(float(v), 3) for v in xy.mean(axis=0)],
        "ground_height": round(ground_z, 3),
        "height": round(top - ground_z, 3),
    }


def tile_name(t: int) -> str:
    return f"b{t:03d}"


# --- rooftops tiles ----------------------------------------------------------------------------


@contextmanager
def _replace_dir(outdir: Path):
    """Yield a temporary folder whose tiles replace those of ``outdir`` on success.

    ``outdir`` must be absent, empty or an earlier tiles folder (with
    ``tiles.json``): stale tiles of an earlier run never survive, other files
    (the user's) are kept (:func:`rooftops.core.outputs.atomic_output`).
    """
    from rooftops.core.outputs import atomic_output

    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise TileError(f"{outdir}: exists and is not a folder")
    if outdir.is_dir() and any(outdir.iterdir()) and not (outdir / "tiles.json").exists():
        raise TileError(f"{outdir}: not empty and not a tiles folder (no tiles.json); refusing to replace it")
    with atomic_output(outdir, "tiles") as tmp:
        yield tmp


def _integer_face_properties(ply) -> dict:
    """The integer face properties (m,) int64 of a :class:`~rooftops.core.plyio.PlyMesh` (colours and ``source_face`` left out)."""
    return {k: v.astype(np.int64) for k, v in ply.face_properties.items()
            if k != SOURCE_FACE and np.issubdtype(v.dtype, np.integer)}


def write_tiles(mesh_path, outdir, config: TileConfig = TileConfig(), points=None, threads: int = 1, progress=None) -> dict:
    """Cut the mesh file into per-building tiles in ``outdir`` (replaced atomically); returns tiles.json's content.

    points   : optional fused point cloud (``fused.ply`` of ``rooftops reconstruct``) of the
               same frame: with ``config.remesh`` every tile is meshed again from its points at
               full density (:mod:`rooftops.tiles.remesh`, ``threads`` worker processes,
               ``progress(line)`` told of each tile); such a tile's PLY has vertex colours and
               no ``source_face``, and ``rest.ply`` holds the scene faces in none of them
               (``source_face``), for the join.

    The tiles' PLYs carry the mesh's georeference (PLY header comments); a mesh of
    arbitrary scale is refused (:class:`~rooftops.core.georef.ScaleUnknownError`
    naming the file and the remedy) before anything is written.
    """
    from rooftops.config import to_dict
    from rooftops.core.georef import Georeference, georeference_comments
    from rooftops.core.mesh import MeshError, read_mesh
    from rooftops.core.plyio import PlyError, read_ply, read_ply_comments, write_labelled_ply, write_ply
    from rooftops.core.render import segment_colours

    mesh_path, outdir = Path(mesh_path), Path(outdir)
    georeference = None
    if mesh_path.suffix.lower() == ".ply":
        ply = read_ply(mesh_path)
        vertices, faces, extra = ply.vertices, ply.faces, _integer_face_properties(ply)
        colours = ply.vertex_colours
        try:
            georeference = Georeference.from_ply_comments(ply.comments, where=str(mesh_path))
        except ValueError as exc:
            raise MeshError(str(exc)) from None
    else:
        (vertices, faces), extra, colours = read_mesh(mesh_path), {}, None
    if georeference is not None:
        georeference.require_metric(str(mesh_path))
    cloud = None
    if points is not None and config.remesh:
        from rooftops.recon.fusion import read_point_cloud

        try:
            cloud = read_point_cloud(points)
            theirs = Georeference.from_ply_comments(read_ply_comments(points), where=str(points))
        except (PlyError, ValueError) as exc:
            raise TileError(str(exc)) from None
        if (theirs is None) != (georeference is None) or (theirs is not None and theirs.to_dict() != georeference.to_dict()):
            raise TileError(f"{points}: its georeference is not that of the mesh {mesh_path}; give the fused points "
                            "of the reconstruction the mesh came from")
    comments = georeference_comments(georeference)
    tiling = building_tiles(vertices, faces, config, name=str(mesh_path), colours=colours)
    meshes = [None] * len(tiling.tiles)
    if cloud is not None and config.enabled:
        from rooftops.tiles.remesh import mesh_tiles

        meshes = mesh_tiles(cloud, tiling, config, threads=threads, progress=progress)
    remeshed = np.array([mesh is not None for mesh in meshes], dtype=bool)
    rest = np.flatnonzero(~np.isin(tiling.label, np.flatnonzero(remeshed)))  # scene faces in no tile from the points
    record = {
        "format": TILES_FORMAT,
        "format_version": TILES_FORMAT_VERSION,
        "rooftops_version": __version__,
        "mesh": str(mesh_path),
        "mesh_resolved": str(mesh_path.resolve()),
        "mesh_vertices": len(vertices),
        "mesh_faces": len(faces),
        "points": None if cloud is None else str(points),
        "parameters": to_dict(config),
        "face_properties": [SOURCE_FACE, *extra],
        "georeference": None if georeference is None else georeference.to_dict(),
        "tiles": tiling.tiles,
        "unassigned_faces": int((tiling.label < 0).sum()),
        "rest": {"file": REST_FILE, "faces": len(rest)} if remeshed.any() else None,
        "rejected": tiling.rejected,
        "stats": tiling.stats,
    }
    with _replace_dir(outdir) as tmp:
        order = np.argsort(tiling.label, kind="stable")
        bounds = np.searchsorted(tiling.label[order], np.arange(len(tiling.tiles) + 1))
        for t, rec in enumerate(tiling.tiles):
            src = order[bounds[t] : bounds[t + 1]]  # input order within the tile
            if meshes[t] is not None:
                tm = meshes[t]
                rec.update(faces=len(tm.faces), vertices=len(tm.vertices), source="points", scene_faces=len(src),
                           mesh=tm.stats)
                write_ply(tmp / rec["file"], tm.vertices, tm.faces, vertex_colours=tm.colours, comments=comments)
                continue
            keep, local = np.unique(faces[src], return_inverse=True)
            rec.update(vertices=len(keep), source="mesh")
            props = {SOURCE_FACE: src, **{k: v[src] for k, v in extra.items()}}
            write_labelled_ply(tmp / rec["file"], vertices[keep], local.reshape(-1, 3), props, comments=comments)
        if remeshed.any():
            keep, local = np.unique(faces[rest], return_inverse=True)
            write_labelled_ply(tmp / REST_FILE, vertices[keep], local.reshape(-1, 3), {SOURCE_FACE: rest}, comments=comments)
        if config.render and tiling.tiles:
            from rooftops.config import RenderConfig
            from rooftops.core.render import render_png

            on = tiling.label >= 0
            render_png(tmp / "tiles.png", vertices, faces[on], segment_colours(tiling.label[on]), RenderConfig(),
                       outline_labels=tiling.label[on])
        (tmp / "tiles.json").write_text(json.dumps(record, indent=1))
    return record


def _read_json(path: Path, missing: str):
    """The JSON content of ``path``; a TileError naming it when it is absent (``missing``) or invalid."""
    from rooftops.core.jsonio import read_json

    return read_json(path, TileError, missing)


def read_tiles(tiles_dir) -> dict:
    """``tiles.json`` of a tiles folder, checked for this version's format."""
    path = Path(tiles_dir) / "tiles.json"
    if not Path(tiles_dir).is_dir():
        raise TileError(f"{tiles_dir}: not a folder (expected the TILES_DIR of 'rooftops tiles')")
    from rooftops.core.jsonio import check_artefact

    rec = _read_json(path, "missing (expected the TILES_DIR of 'rooftops tiles')")
    return check_artefact(rec, path, TILES_FORMAT, TILES_FORMAT_VERSION, error=TileError, hint="run 'rooftops tiles' again")


# --- rooftops join -----------------------------------------------------------------------------


