"""Per-building tiles of a scene mesh: ``rooftops tiles`` and ``rooftops join``.

A reconstructed scene holds several buildings on a ground surface (with
trees, cars, ...).  :func:`building_tiles` splits its faces into one tile per
building, so that each building is segmented as an independent job, and
:func:`join_tiles` puts the segmentations back together into one result
for the whole scene.

How the tiles are found (all on a raster of ``TileConfig.cell_size``):

1. ground model: the lowest height of the mesh in every cell (vertices and
   face centroids; empty cells take their nearest neighbour's), a 3 x 3 grey
   closing (isolated pits), then a grey opening with a window of
   ``ground_window`` metres, which removes everything narrower than the
   window (buildings, trees) and keeps the terrain;
2. faces whose centroid lies ``min_height`` or more above the ground are
   *raised*; their footprint (each face sampled at the cell size) is
   dilated by half of ``gap``, its holes filled (courtyards, roofs of
   buildings wider than the window), and cut into 8-connected components;
3. components covering ``min_footprint_area`` or more (and, when
   ``min_wall_height`` is set, with walls: steep faces on or beside the
   footprint of at least that times its outline's length — raised terrain,
   a slope or an embankment, has none) are buildings, ordered
   west to east (then south to north) and named ``b000``, ``b001``, ...;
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
and ``tiles.png``.  :func:`join_tiles` reads each tile's ``rooftops
segment`` OUTDIR (BUILDINGS_DIR/<name>/) and writes the scene's
``segments.ply`` (face properties ``segment``, ``roof_plane``, ``building``),
``segments.json``, ``roofs.json`` (``rooftops.roofs`` version 1 with a
``buildings`` list), ``buildings.json``, ``roofs.city.json`` (one
``Building`` per tile with roof planes), ``roofs.geojson`` and the renders.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from .config import TileConfig
from .export import ply_face_data

#: ``tiles.json`` identifies itself with these
TILES_FORMAT = "rooftops.tiles"
TILES_FORMAT_VERSION = 1
#: ``buildings.json`` likewise
BUILDINGS_FORMAT = "rooftops.buildings"
BUILDINGS_FORMAT_VERSION = 1
#: the raster never has more cells than this (the cell size grows instead)
MAX_CELLS = 25_000_000
#: faces are sampled at most this many steps along their longest edge
MAX_SUBDIVISIONS = 64
#: sample points handled at once when rasterising faces
SAMPLE_CHUNK = 4_000_000
#: face property of the tiles' PLYs holding the index of the face in the input mesh
SOURCE_FACE = "source_face"
#: roof type of ``roofs.json``'s aggregate building when several buildings have roof planes
MULTIPLE = "multiple"
#: decimals of the WGS84 longitudes and latitudes (1e-8 degrees: about 1 mm)
LONLAT_DECIMALS = 8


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
    """

    label: np.ndarray
    tiles: list
    ground: np.ndarray
    grid: Grid
    stats: dict = field(default_factory=dict)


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


def ground_model(grid: Grid, points: np.ndarray, window: float) -> np.ndarray:
    """(nx, ny) ground heights from points (k, 3) (the mesh's vertices and face centroids).

    Lowest height per cell, empty cells filled from their nearest non-empty
    cell, a 3 x 3 grey closing against isolated pits, then a grey opening
    of ``window`` metres that removes whatever is narrower (buildings, trees).
    """
    from scipy import ndimage

    flat = grid.index(points[:, :2])
    zmin = np.full(grid.shape[0] * grid.shape[1], np.inf)
    order = np.argsort(flat, kind="stable")
    cells, start = np.unique(flat[order], return_index=True)
    zmin[cells] = np.minimum.reduceat(points[order, 2], start)
    zmin = zmin.reshape(grid.shape)
    empty = ~np.isfinite(zmin)
    if empty.any():
        _, (ii, jj) = ndimage.distance_transform_edt(empty, return_indices=True)
        zmin = zmin[ii, jj]
    zmin = ndimage.grey_closing(zmin, size=(3, 3), mode="nearest")
    w = max(3, int(np.ceil(window / grid.cell)) | 1)
    return ndimage.grey_opening(zmin, size=(w, w), mode="nearest")


def building_tiles(vertices, faces, config: TileConfig = TileConfig(), name: str = "mesh") -> Tiling:
    """Split a z-up metric mesh into per-building tiles (see the module docstring).

    vertices (n, 3), faces (m, 3).  Returns a :class:`Tiling` whose
    ``label`` (m,) gives each face's tile (0..t-1) or -1.  Deterministic.
    With ``config.enabled`` false every face is in tile 0.
    """
    from scipy import ndimage

    from .mesh import MeshError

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
    ground = ground_model(grid, np.concatenate([vertices[used], centroid]), config.ground_window)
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
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    face_area = 0.5 * np.linalg.norm(normal, axis=1)
    steep = np.abs(normal[:, 2]) < np.cos(np.radians(WALL_MIN_TILT_DEG)) * 2.0 * np.maximum(face_area, 1e-300)
    near = ndimage.grey_dilation(comp, footprint=np.ones((3, 3), bool))  # walls stand on the footprint's edge
    wall_area = np.bincount(near.reshape(-1)[grid.index(centroid[steep, :2])], face_area[steep], minlength=n_comp + 1)
    walled = (wall_area >= config.min_wall_height * perimeter) if config.min_wall_height > 0 else np.ones(n_comp + 1, dtype=bool)
    big = np.flatnonzero((area >= config.min_footprint_area) & walled)
    big = big[big > 0]
    stats.update(components=int(n_comp), small_components=int(((area < config.min_footprint_area) & (np.arange(n_comp + 1) > 0)).sum()),
                 wall_less_components=int(((area >= config.min_footprint_area) & ~walled & (np.arange(n_comp + 1) > 0)).sum()))
    if len(big) == 0:
        return Tiling(np.full(m, -1, dtype=np.int64), [], ground, grid, dict(stats, unassigned_faces=m))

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

    # nearest building cell and its distance, for every cell
    owner = tile_of_comp[comp]
    dist, (ii, jj) = ndimage.distance_transform_edt(owner < 0, sampling=grid.cell, return_indices=True)
    nearest = owner[ii, jj].reshape(-1)
    dist = dist.reshape(-1)
    # each face: the nearest of its corners and centroid
    probes = grid.index(np.concatenate([tri, centroid[:, None]], axis=1)[..., :2])  # (m, 4)
    d = dist[probes]
    best = np.argmin(d, axis=1)
    pick = probes[np.arange(m), best]
    label = np.where(d[np.arange(m), best] <= config.margin, nearest[pick], -1).astype(np.int64)
    # raised faces of small components (trees, cars, sheds) stay out of every tile
    face_comp = comp.reshape(-1)[grid.index(centroid[:, :2])]
    label[raised & (tile_of_comp[face_comp] < 0)] = -1

    tiles = [_tile_record(t, np.flatnonzero(owner.reshape(-1) == t), label, grid, ground, tri) for t in range(len(big))]
    stats.update(unassigned_faces=int((label < 0).sum()))
    return Tiling(label, tiles, ground, grid, stats)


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
    """Yield a temporary folder that replaces ``outdir`` as a whole on success.

    ``outdir`` must be absent, empty or an earlier tiles folder (with
    ``tiles.json``): stale tiles of an earlier run never survive.
    """
    outdir = Path(outdir)
    if outdir.exists() and not outdir.is_dir():
        raise TileError(f"{outdir}: exists and is not a folder")
    if outdir.is_dir() and any(outdir.iterdir()) and not (outdir / "tiles.json").exists():
        raise TileError(f"{outdir}: not empty and not a tiles folder (no tiles.json); refusing to replace it")
    parent = outdir.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.", dir=parent))
    old = None
    try:
        yield tmp
        if outdir.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.old.", dir=parent))
            os.replace(outdir, old / "d")
        os.replace(tmp, outdir)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)


def _ply_face_properties(path: Path, m: int) -> dict:
    """The integer face properties (m,) of a PLY file (none for other formats)."""
    if Path(path).suffix.lower() != ".ply":
        return {}
    _, raw = ply_face_data(path)
    if raw is None or raw.dtype.names is None:
        return {}
    out = {}
    for k in raw.dtype.names:
        col = np.asarray(raw[k])
        if k in ("vertex_indices", SOURCE_FACE) or col.ndim != 1 or len(col) != m or not np.issubdtype(col.dtype, np.integer):
            continue
        if k in ("red", "green", "blue", "alpha"):
            continue
        out[k] = col.astype(np.int64)
    return out


def write_tiles(mesh_path, outdir, config: TileConfig = TileConfig()) -> dict:
    """Cut the mesh file into per-building tiles in ``outdir`` (replaced atomically); returns tiles.json's content."""
    from .config import to_dict
    from .export import segment_colours, write_labelled_ply
    from .mesh import read_mesh

    mesh_path, outdir = Path(mesh_path), Path(outdir)
    vertices, faces = read_mesh(mesh_path)
    tiling = building_tiles(vertices, faces, config, name=str(mesh_path))
    extra = _ply_face_properties(mesh_path, len(faces))
    record = {
        "format": TILES_FORMAT,
        "format_version": TILES_FORMAT_VERSION,
        "rooftops_version": __version__,
        "mesh": str(mesh_path),
        "mesh_resolved": str(mesh_path.resolve()),
        "mesh_vertices": len(vertices),
        "mesh_faces": len(faces),
        "parameters": to_dict(config),
        "face_properties": [SOURCE_FACE, *extra],
        "tiles": tiling.tiles,
        "unassigned_faces": int((tiling.label < 0).sum()),
        "stats": tiling.stats,
    }
    with _replace_dir(outdir) as tmp:
        order = np.argsort(tiling.label, kind="stable")
        bounds = np.searchsorted(tiling.label[order], np.arange(len(tiling.tiles) + 1))
        for t, rec in enumerate(tiling.tiles):
            src = order[bounds[t] : bounds[t + 1]]  # input order within the tile
            keep, local = np.unique(faces[src], return_inverse=True)
            rec["vertices"] = len(keep)
            props = {SOURCE_FACE: src, **{k: v[src] for k, v in extra.items()}}
            write_labelled_ply(tmp / rec["file"], vertices[keep], local.reshape(-1, 3), props)
        if config.render and tiling.tiles:
            from .config import RenderConfig
            from .render import render_png

            on = tiling.label >= 0
            render_png(tmp / "tiles.png", vertices, faces[on], segment_colours(tiling.label[on]), RenderConfig(),
                       outline_labels=tiling.label[on])
        (tmp / "tiles.json").write_text(json.dumps(record, indent=1))
    return record


def _read_json(path: Path, missing: str):
    """The JSON content of ``path``; a TileError naming it when it is absent (``missing``) or invalid."""
    if not path.is_file():
        raise TileError(f"{path}: {missing}")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise TileError(f"{path}: not valid JSON ({exc})") from None


def read_tiles(tiles_dir) -> dict:
    """``tiles.json`` of a tiles folder, checked for this version's format."""
    path = Path(tiles_dir) / "tiles.json"
    if not Path(tiles_dir).is_dir():
        raise TileError(f"{tiles_dir}: not a folder (expected the TILES_DIR of 'rooftops tiles')")
    rec = _read_json(path, "missing (expected the TILES_DIR of 'rooftops tiles')")
    if rec.get("format") != TILES_FORMAT or rec.get("format_version") != TILES_FORMAT_VERSION:
        raise TileError(f"{path}: format {rec.get('format')!r} version {rec.get('format_version')!r}, "
                        f"expected {TILES_FORMAT!r} version {TILES_FORMAT_VERSION}; run 'rooftops tiles' again")
    return rec


# --- rooftops join -----------------------------------------------------------------------------


def _load_ply(path: Path, names: tuple) -> tuple[np.ndarray, np.ndarray, dict]:
    """Vertices (n, 3), faces (m, 3) and the integer face properties ``names`` of a PLY
    written by rooftops (a tile or a ``segments.ply``), read once."""
    import trimesh

    if not Path(path).is_file():
        raise TileError(f"{path}: no such file")
    try:
        mesh, raw = ply_face_data(path)
    except Exception as exc:  # trimesh raises many types for broken files
        raise TileError(f"{path}: cannot be read as a mesh ({type(exc).__name__}: {exc})") from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise TileError(f"{path}: holds no triangle faces")
    vertices, faces = np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces, dtype=np.int64)
    have = () if raw is None or raw.dtype.names is None else raw.dtype.names
    missing = [n for n in names if n not in have]
    if missing:
        raise TileError(f"{path}: no face property {', '.join(missing)} (has: {', '.join(k for k in have if k != 'vertex_indices') or 'none'})")
    return vertices, faces, {n: np.asarray(raw[n]).reshape(-1).astype(np.int64) for n in names}


def read_origin(path) -> tuple | None:
    """(lat_deg, lon_deg, alt_m) of the local ENU frame from a ``reconstruction.json``
    (``sparse.origin``; None when the run had no GPS) or a synthetic ``dataset.json`` (``origin``)."""
    path = Path(path)
    rec = _read_json(path, "reconstruction file not found")
    if isinstance(rec.get("sparse"), dict):
        o = rec["sparse"].get("origin")
        if o is None:
            return None
        if rec["sparse"].get("frame", "enu") != "enu":
            raise TileError(f"{path}: sparse.frame is {rec['sparse'].get('frame')!r}, not 'enu'")
    elif isinstance(rec.get("origin"), dict):
        o = [rec["origin"].get(k) for k in ("latitude", "longitude", "altitude")]
    else:
        raise TileError(f"{path}: no sparse.origin (reconstruction.json) or origin (dataset.json)")
    try:
        lat, lon, alt = (float(x) for x in o)
    except (TypeError, ValueError):
        raise TileError(f"{path}: origin {o!r} is not [latitude, longitude, altitude]") from None
    if not (abs(lat) <= 90 and abs(lon) <= 180 and np.isfinite(alt)):
        raise TileError(f"{path}: origin {o!r} is not a valid latitude, longitude, altitude")
    return (lat, lon, alt)


@dataclass
class _Tile:
    """A tile's segmentation, read back: its record, faces in the mesh, labels, roofs.json, segments.json."""

    rec: dict
    source: np.ndarray
    segment: np.ndarray
    roof_plane: np.ndarray
    roofs: dict
    segments: dict
    folder: Path


def _read_tile(tiles_dir: Path, buildings_dir: Path, rec: dict, mesh_v: np.ndarray, mesh_f: np.ndarray) -> _Tile:
    from .evaluate import EvaluationError, read_outdir_roofs

    ply = tiles_dir / rec["file"]
    if not ply.exists():
        raise TileError(f"{ply}: tile missing from the tiles folder")
    tv, tf, props = _load_ply(ply, (SOURCE_FACE,))
    src = props[SOURCE_FACE]
    if len(src) != rec["faces"] or src.min() < 0 or src.max() >= len(mesh_f) or not np.array_equal(tv[tf], mesh_v[mesh_f[src]]):
        raise TileError(f"{ply}: its faces are not those of the mesh it was cut from (the mesh changed?)")
    folder = buildings_dir / rec["name"]
    if not folder.is_dir():
        raise TileError(f"{folder}: missing; run 'rooftops segment {ply} -o {folder}'")
    try:
        roofs = read_outdir_roofs(folder)
    except EvaluationError as exc:
        raise TileError(str(exc)) from None
    segments = _read_json(folder / "segments.json", "missing")
    _, sf, labels = _load_ply(folder / "segments.ply", ("segment", "roof_plane"))
    if len(sf) != len(src):
        raise TileError(f"{folder / 'segments.ply'}: {len(sf)} faces, but tile {ply} has {len(src)}")
    return _Tile(rec, src, labels["segment"], labels["roof_plane"], roofs, segments, folder)


def _aggregate_building(records: list, z_default: float) -> dict:
    """``roofs.json``'s ``building``: the buildings' figures together."""
    from .roofs import CLASSES, ROOF_TYPES

    with_roofs = [b for b in records if b["roof_plane_count"] > 0]
    if len(with_roofs) == 1:
        kind, code = with_roofs[0]["roof_type"], with_roofs[0]["roof_type_code"]
    elif with_roofs:
        kind, code = MULTIPLE, None
    else:
        kind, code = "none", ROOF_TYPES["none"]
    grounds = [b["ground_height"] for b in records] or [z_default]
    return {
        "roof_plane_count": int(sum(b["roof_plane_count"] for b in records)),
        "roof_area": float(sum(b["roof_area"] for b in records)),
        "roof_footprint_area": float(sum(b["roof_footprint_area"] for b in records)),
        "roof_type": kind,
        "roof_type_code": code,
        "roof_objects": int(sum(b["roof_objects"] for b in records)),
        "ground_height": float(min(grounds)),
        "eave_height": float(min([b["eave_height"] for b in with_roofs] or grounds)),
        "ridge_height": float(max([b["ridge_height"] for b in with_roofs] or grounds)),
        "segment_classes": {c: int(sum(b["segment_classes"][c] for b in records)) for c in CLASSES},
    }


def _walk(a, fn):
    """Nested lists with their integers mapped through ``fn`` (CityJSON boundaries)."""
    return [(_walk(x, fn) if isinstance(x, list) else fn(x)) for x in a]


def merge_citymodels(parts: list, title: str, origin=None) -> dict:
    """One CityJSON 2.0 model of several (tile name, model, plane offset) parts.

    City objects are renamed after their tile (``b000``, ``b000-object-0``),
    the roof surfaces' ``rooftops_id`` gets the plane offset, vertices are
    re-quantised on a common transform and de-duplicated.  ``origin`` (lat,
    lon, alt) of the local ENU frame goes into the metadata (see
    :func:`join_tiles`).
    """
    from .geo import CITYJSON_SCALE

    real, objects = [], {}
    for name, model, _ in parts:
        t = model["transform"]
        v = np.asarray(model["vertices"], dtype=np.float64).reshape(-1, 3)
        real.append(v * np.asarray(t["scale"]) + np.asarray(t["translate"]))
    allv = np.concatenate(real) if real else np.zeros((0, 3))
    translate = np.floor(allv.min(axis=0)) if len(allv) else np.zeros(3)
    q = np.round((allv - translate) / CITYJSON_SCALE).astype(np.int64)
    uq, vmap = np.unique(q, axis=0, return_inverse=True) if len(q) else (np.zeros((0, 3), np.int64), np.zeros(0, np.int64))
    vmap = vmap.reshape(-1)
    base = np.cumsum([0] + [len(r) for r in real])
    used = np.zeros(len(uq), dtype=bool)
    for k, (name, model, plane_offset) in enumerate(parts):
        cos = model["CityObjects"]
        root = next((i for i, co in cos.items() if co.get("type") == "Building"), None)

        def rename(old, root=root, name=name):
            if old == root:
                return name
            return f"{name}-{old[len(root) + 1:]}" if root and old.startswith(f"{root}-") else f"{name}-{old}"

        shift = lambda i, k=k: int(vmap[base[k] + i])
        for old, co in cos.items():
            co = json.loads(json.dumps(co))  # a copy
            for g in co.get("geometry", []):
                g["boundaries"] = _walk(g["boundaries"], shift)
                for s in (g.get("semantics") or {}).get("surfaces", []):
                    if s.get("type") == "RoofSurface" and "rooftops_id" in s:
                        s["rooftops_id"] = int(s["rooftops_id"]) + plane_offset
            for key in ("children", "parents"):
                if key in co:
                    co[key] = [rename(c) for c in co[key]]
            if co.get("type") == "Building":
                co.setdefault("attributes", {})["rooftops_tile"] = name
            objects[rename(old)] = co
    # drop vertices no boundary uses, renumber
    def mark(i):
        used[i] = True
        return i

    for co in objects.values():
        for g in co.get("geometry", []):
            _walk(g["boundaries"], mark)
    renumber = np.cumsum(used) - 1
    for co in objects.values():
        for g in co.get("geometry", []):
            g["boundaries"] = _walk(g["boundaries"], lambda i: int(renumber[i]))
    verts = uq[used]
    meta = {"title": title}
    if len(verts):
        real_v = verts * CITYJSON_SCALE + translate
        meta["geographicalExtent"] = [round(float(x), 3) for x in (*real_v.min(axis=0), *real_v.max(axis=0))]
    if origin is not None:
        meta["title"] += f"; local ENU frame (x east, y north, z up; metres) about latitude {origin[0]:.8f}, " \
                         f"longitude {origin[1]:.8f}, ellipsoidal height {origin[2]:.3f} m (WGS84)"
        meta["rooftops_origin"] = {"frame": "ENU", "latitude": origin[0], "longitude": origin[1], "altitude": origin[2],
                                   "datum": "WGS84", "altitude_reference": "ellipsoid"}
    return {
        "type": "CityJSON",
        "version": "2.0",
        "transform": {"scale": [CITYJSON_SCALE] * 3, "translate": [float(x) for x in translate]},
        "metadata": meta,
        "CityObjects": objects,
        "vertices": verts.tolist(),
    }


def wgs84_features(collection: dict, planes: dict, origin) -> dict:
    """A copy of a local GeoJSON FeatureCollection (x east, y north) in WGS84 longitude, latitude (RFC 7946).

    ``planes``: {feature id: plane record} whose plane (normal . x = offset)
    gives each outline point its height; the points go through
    :func:`rooftops.synth.geo.enu_to_wgs84` about ``origin`` (lat, lon, alt).
    East and north map to increasing longitude and latitude, so rings keep
    their orientation (right-hand rule).
    """
    from .synth.geo import enu_to_wgs84

    out = json.loads(json.dumps(collection))
    for f in out["features"]:
        p = planes[f["id"]]
        n, d = np.asarray(p["normal"], float), float(p["offset"])
        geom = f["geometry"]
        polys = [geom["coordinates"]] if geom["type"] == "Polygon" else geom["coordinates"]
        converted = []
        for poly in polys:
            rings = []
            for ring in poly:
                xy = np.asarray(ring, dtype=np.float64)
                z = (d - xy @ n[:2]) / n[2] if abs(n[2]) > 1e-6 else np.full(len(xy), p["min_height"])
                lla = enu_to_wgs84(np.c_[xy, z], origin).reshape(-1, 3)
                rings.append(np.round(lla[:, [1, 0]], LONLAT_DECIMALS).tolist())
            converted.append(rings)
        geom["coordinates"] = converted[0] if geom["type"] == "Polygon" else converted
    out["name"] = collection.get("name", "roof planes") + " (WGS84)"
    out["rooftops_origin"] = {"latitude": origin[0], "longitude": origin[1], "altitude": origin[2]}
    return out


def join_tiles(tiles_dir, buildings_dir, outdir, reconstruction=None, mesh=None) -> list[Path]:
    """Join the ``rooftops segment`` outputs of every tile into the scene's results in ``outdir``.

    tiles_dir     : TILES_DIR of :func:`write_tiles`
    buildings_dir : holds one OUTDIR per tile, named after it (BUILDINGS_DIR/b000/, ...)
    reconstruction: optional ``reconstruction.json`` of ``rooftops reconstruct`` (or a
                    synthetic ``dataset.json``) whose origin georeferences the local ENU
                    frame: ``roofs.geojson`` is then in WGS84 longitude/latitude and
                    ``roofs_local.geojson`` keeps the local coordinates
    mesh          : the mesh the tiles were cut from (default: the one tiles.json names)

    Segment and roof-plane ids are renumbered tile after tile; faces in no
    tile get segment, roof_plane and building -1.  Returns the written paths.
    """
    from types import SimpleNamespace

    from .config import RenderConfig, from_dict
    from .export import (
        ROOFS_FORMAT,
        ROOFS_FORMAT_VERSION,
        atomic_outdir,
        segment_colours,
        write_labelled_ply,
    )
    from .geo import roof_features
    from .mesh import MeshError, read_mesh

    tiles_dir, buildings_dir, outdir = Path(tiles_dir), Path(buildings_dir), Path(outdir)
    index = read_tiles(tiles_dir)
    if index["tiles"] and not buildings_dir.is_dir():
        raise TileError(f"{buildings_dir}: not a folder (expected one 'rooftops segment' OUTDIR per tile)")
    origin = read_origin(reconstruction) if reconstruction is not None else None
    candidates = [Path(mesh)] if mesh is not None else [Path(index["mesh"]), Path(index.get("mesh_resolved", index["mesh"]))]
    mesh_path = next((p for p in candidates if p.is_file()), None)
    if mesh_path is None:
        raise TileError(f"{tiles_dir / 'tiles.json'}: the mesh the tiles were cut from, {candidates[0]}, is missing")
    try:
        mesh_v, mesh_f = read_mesh(mesh_path)
    except MeshError as exc:
        raise TileError(str(exc)) from None
    if len(mesh_f) != index["mesh_faces"]:
        raise TileError(f"{mesh_path}: {len(mesh_f)} faces, but the tiles of {tiles_dir / 'tiles.json'} were cut from {index['mesh_faces']}")

    tiles = [_read_tile(tiles_dir, buildings_dir, rec, mesh_v, mesh_f) for rec in index["tiles"]]
    m = len(mesh_f)
    segment = np.full(m, -1, dtype=np.int64)
    roof_plane = np.full(m, -1, dtype=np.int64)
    building = np.full(m, -1, dtype=np.int64)
    planes, objects, seg_rows, seg_records, buildings, city_parts, features, plane_by_id = [], [], [], [], [], [], [], {}
    so = po = oo = 0
    for t, tile in enumerate(tiles):
        name, r = tile.rec["name"], tile.roofs
        segment[tile.source] = np.where(tile.segment >= 0, tile.segment + so, -1)
        roof_plane[tile.source] = np.where(tile.roof_plane >= 0, tile.roof_plane + po, -1)
        building[tile.source] = t
        tile_planes = [dict(p, id=p["id"] + po, adjacent=[a + po for a in p["adjacent"]],
                            segments=[s + so for s in p["segments"]], building=name) for p in r["planes"]]
        planes += tile_planes
        plane_by_id.update({p["id"]: p for p in tile_planes})
        objects += [dict(o, id=o["id"] + oo, segments=[s + so for s in o["segments"]], building=name) for o in r["objects"]]
        seg_rows += [dict(s, id=s["id"] + so, building=name,
                          roof_plane=s["roof_plane"] + po if s["roof_plane"] >= 0 else -1,
                          roof_object=s["roof_object"] + oo if s["roof_object"] >= 0 else -1) for s in r["segments"]]
        seg_records += [dict(s, id=s["id"] + so, building=name,
                             roof_plane=s["roof_plane"] + po if s["roof_plane"] >= 0 else -1,
                             roof_object=s["roof_object"] + oo if s["roof_object"] >= 0 else -1)
                        for s in tile.segments.get("segments", [])]
        b = r["building"]
        buildings.append({
            "id": t, "name": name, "faces": len(tile.source), "first_roof_plane": po, **b,
            "footprint_area": tile.rec["footprint_area"], "centroid": tile.rec["centroid"], "outdir": str(tile.folder),
        })
        if b["roof_plane_count"] > 0:
            city = tile.folder / "roofs.city.json"
            try:
                city_parts.append((name, json.loads(city.read_text()), po))
            except FileNotFoundError:
                raise TileError(f"{city}: missing") from None
            except json.JSONDecodeError as exc:
                raise TileError(f"{city}: not valid JSON ({exc})") from None
            features += roof_features(SimpleNamespace(planes=tile_planes, building=b), name)["features"]
        so += len(r["segments"])
        po += len(r["planes"])
        oo += len(r["objects"])

    used_z = mesh_v[mesh_f.reshape(-1), 2]
    frame = tiles[0].roofs["frame"] if tiles else {"up_axis_of_input": "z", "north_deg": 0.0, "units": "mesh units"}
    roofs = {
        "format": ROOFS_FORMAT, "format_version": ROOFS_FORMAT_VERSION, "rooftops_version": __version__,
        "mesh": str(mesh_path), "frame": frame,
        "building": _aggregate_building([t.roofs["building"] for t in tiles], float(used_z.min())),
        "buildings": buildings, "planes": planes, "objects": objects, "segments": seg_rows,
    }
    timings: dict = {}
    for tile in tiles:
        for k, v in tile.segments.get("timings_s", {}).items():
            timings[k] = round(timings.get(k, 0.0) + v, 4)
    seg_json = {
        "rooftops_version": __version__, "mesh": str(mesh_path), "faces": m, "segment_count": so,
        "roof_plane_count": po, "tiles": str(tiles_dir), "buildings": str(buildings_dir),
        "segments": seg_records,
        "parameters": {k: v for k, v in (tiles[0].segments.get("parameters") or {}).items() if k != "resolved"} if tiles else None,
        "timings_s": timings,
        "per_tile": [{"name": t.rec["name"], "faces": len(t.source), "segments": len(t.roofs["segments"]),
                      "roof_planes": len(t.roofs["planes"]), "resolved": (t.segments.get("parameters") or {}).get("resolved"),
                      "timings_s": t.segments.get("timings_s")} for t in tiles],
        "stats": {"tiles": len(tiles), "faces_in_tiles": int((building >= 0).sum()), "unassigned_faces": int((building < 0).sum())},
    }
    title = f"{Path(index['mesh']).stem}: roof planes of {sum(1 for p in city_parts)} building(s) by rooftops {__version__}"
    city = merge_citymodels(city_parts, title, origin)
    local = {"type": "FeatureCollection", "name": f"{Path(index['mesh']).stem} roof planes", "features": features}
    render = (tiles[0].segments.get("parameters") or {}).get("render", {}) if tiles else {}
    with atomic_outdir(outdir) as tmp:
        write_labelled_ply(tmp / "segments.ply", mesh_v, mesh_f,
                           {"segment": segment, "roof_plane": roof_plane, "building": building}, segment_colours(segment))
        (tmp / "segments.json").write_text(json.dumps(seg_json, indent=1))
        (tmp / "roofs.json").write_text(json.dumps(roofs, indent=1))
        (tmp / "buildings.json").write_text(json.dumps({
            "format": BUILDINGS_FORMAT, "format_version": BUILDINGS_FORMAT_VERSION, "rooftops_version": __version__,
            "mesh": str(mesh_path), "tiles": str(tiles_dir), "buildings": buildings,
        }, indent=1))
        (tmp / "roofs.city.json").write_text(json.dumps(city, separators=(",", ":")))
        if origin is None:
            (tmp / "roofs.geojson").write_text(json.dumps(local))
        else:
            local["rooftops_frame"] = {"frame": "ENU", "units": "m", "origin": {"latitude": origin[0], "longitude": origin[1], "altitude": origin[2]}}
            (tmp / "roofs_local.geojson").write_text(json.dumps(local))
            (tmp / "roofs.geojson").write_text(json.dumps(wgs84_features(local, plane_by_id, origin)))
        if render.get("enabled", True) and len(mesh_f):
            from .render import render_png

            cfg = from_dict(RenderConfig, render) if render else RenderConfig()
            # the tiles coloured; without any tile the whole mesh, grey (no roof planes)
            on = building >= 0 if (building >= 0).any() else np.ones(len(mesh_f), dtype=bool)
            for fname, lab in (("segments.png", segment[on]), ("roofs.png", roof_plane[on])):
                render_png(tmp / fname, mesh_v, mesh_f[on], segment_colours(lab), cfg, outline_labels=lab)
        written = sorted(p.name for p in tmp.iterdir())
    return [outdir / n for n in written]
