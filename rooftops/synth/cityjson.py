"""Real roof-plane ground truth from 3D BAG LoD2.2 CityJSON buildings.

Also the polygon building that the CityGML reader (:mod:`rooftops.synth.citygml`)
shares: :class:`CityBuilding`, :func:`local_polygons` (world rings -> local
polygons with roof-plane ids), :func:`roof_planes`; the common entry to both
readers is :func:`rooftops.synth.citymodel.read_city_buildings`.

Each LoD2.2 surface keeps its semantic (RoofSurface / WallSurface /
GroundSurface); RoofSurface polygons that are coplanar and share an edge form
one roof plane.  :func:`cityjson_building_meshes` meshes every building
densely with :func:`rooftops.synth.polymesh.mesh_polygons`, giving exact
per-face roof-plane labels on real roof shapes.

Data: 3D BAG by tudelft3d and 3DGI, CC BY 4.0 (https://3dbag.nl).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rooftops.synth.buildings import KINDS, BuildingMesh
from rooftops.synth.polymesh import Polygon, clean_ring, mesh_polygons, newell_normal, polygon_area

#: polygons smaller than this (m²) are dropped: reconstruction slivers
MIN_POLYGON_AREA = 1e-3


class CityModelError(ValueError):
    """A city model file that cannot be read; the message names the file and the problem."""


@dataclass
class CityBuilding:
    """One building of a city model.

    name     : its id (gml:id, CityJSON object id)
    polygons : :class:`Polygon` list in local coordinates (world = local + origin),
               kinds roof / wall / ground, roof-plane ids (-1 off roofs)
    n_planes : number of roof planes
    origin   : (3,) world coordinates of the local frame's zero
    crs      : the coordinate reference system's name (srsName, referenceSystem) or None
    source   : the file it was read from
    """

    name: str
    polygons: list
    n_planes: int
    origin: np.ndarray
    crs: str | None
    source: str

    def plane_areas(self) -> list[float]:
        """Area (m²) of each roof plane, by plane id."""
        areas = np.zeros(self.n_planes)
        for p in self.polygons:
            if p.plane >= 0:
                areas[p.plane] += polygon_area(p)
        return [float(a) for a in areas]

    def area(self, kind: str | None = None) -> float:
        """Total polygon area (m²), of one kind or all."""
        return float(sum(polygon_area(p) for p in self.polygons if kind is None or p.kind == kind))


def local_polygons(surfaces: list, origin=None) -> tuple[list, int, np.ndarray]:
    """Polygons of a building in a local frame, with roof-plane ids.

    surfaces : (rings, kind) per polygon; rings are (n, 3) world coordinate
               arrays, the outer ring first, counter-clockwise seen from outside
    origin   : the local frame's zero (default: the minimum over all ring vertices)

    Returns (polygons, n_planes, origin).  Degenerate polygons and slivers
    under :data:`MIN_POLYGON_AREA` are dropped.
    """
    if not surfaces:
        return [], 0, np.zeros(3)
    if origin is None:
        origin = np.concatenate([np.concatenate(rings) for rings, _ in surfaces]).min(axis=0)
    out = []
    for rings, kind in surfaces:
        outer = clean_ring(rings[0] - origin, 1e-4)
        holes = [h for h in (clean_ring(r - origin, 1e-4) for r in rings[1:]) if len(h) >= 3]
        if len(outer) < 3:
            continue
        with np.errstate(invalid="ignore", divide="ignore"):
            normal = newell_normal(outer)  # rings face outwards
        if not np.isfinite(normal).all():
            continue  # degenerate (zero-area) polygon
        poly = Polygon(outer, kind, normal, -1, holes)
        if polygon_area(poly) < MIN_POLYGON_AREA:
            continue  # slivers of the reconstruction, narrower than any mesh
        out.append(poly)
    return out, roof_planes(out), origin


def shared_edges(rings: list[list[np.ndarray]], distance: float = 0.05, min_length: float = 0.1) -> np.ndarray:
    """(k, 2) pairs i < j of polygons whose boundaries share a stretch.

    rings : per polygon, its rings ((n, 3) arrays: the outer and any holes)

    Two polygons share a stretch where an edge of one and an edge of the other
    run along each other for at least ``min_length`` (m) within ``distance``
    (m) of each other: the same edge, or part of a longer edge of the other
    (a T-junction).  City models join surfaces whose vertices differ by a few
    centimetres and split one polygon's edge where another's vertex meets it;
    an exact match of vertex pairs misses both.
    """
    from scipy.spatial import cKDTree

    flat = [(i, ring) for i, poly in enumerate(rings) for ring in poly]
    if not flat:
        return np.zeros((0, 2), dtype=np.int64)
    p0 = np.concatenate([ring for _, ring in flat])
    p1 = np.concatenate([np.roll(ring, -1, axis=0) for _, ring in flat])
    owner = np.concatenate([np.full(len(ring), i) for i, ring in flat])
    length = np.linalg.norm(p1 - p0, axis=1)
    ok = length >= min_length
    p0, p1, owner, length = p0[ok], p1[ok], owner[ok], length[ok]
    if len(p0) < 2:
        return np.zeros((0, 2), dtype=np.int64)
    # candidate edge pairs: midpoints within half of both lengths plus the tolerance
    mid = 0.5 * (p0 + p1)
    a, b = cKDTree(mid).query_pairs(length.max() + distance, output_type="ndarray").T
    keep = owner[a] != owner[b]
    keep &= np.linalg.norm(mid[a] - mid[b], axis=1) <= 0.5 * (length[a] + length[b]) + distance
    a, b = a[keep], b[keep]
    u = (p1[a] - p0[a]) / length[a][:, None]
    t0 = np.einsum("ij,ij->i", p0[b] - p0[a], u)
    t1 = np.einsum("ij,ij->i", p1[b] - p0[a], u)
    lo = np.maximum(0.0, np.minimum(t0, t1))
    hi = np.minimum(length[a], np.maximum(t0, t1))
    span = np.where(np.abs(t1 - t0) > 1e-12, t1 - t0, 1.0)
    near = hi - lo >= min_length
    for t in (lo, hi):  # the overlap's two ends on edge b, against the line of edge a
        q = p0[b] + ((t - t0) / span)[:, None] * (p1[b] - p0[b]) - p0[a]
        off = q - np.einsum("ij,ij->i", q, u)[:, None] * u
        near &= np.linalg.norm(off, axis=1) <= distance
    return np.unique(np.sort(np.stack([owner[a][near], owner[b][near]], axis=1), axis=1), axis=0)


def roof_planes(polys: list[Polygon], angle_deg: float = 2.0, distance: float = 0.05) -> int:
    """Label roof polygons: coplanar ones that share an edge get one plane id.

    Coplanar: normals within ``angle_deg`` and one's centre within
    ``distance`` (m) of the other's plane.  Sharing an edge: a stretch of the
    boundaries of at least twice ``distance`` within ``distance`` of each
    other (:func:`shared_edges`).  Returns the number of planes.
    """
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    roofs = [i for i, p in enumerate(polys) if p.kind == "roof"]
    if not roofs:
        return 0
    normals = np.array([newell_normal(polys[i].outer) for i in roofs])
    centres = np.array([polys[i].outer.mean(axis=0) for i in roofs])
    pairs = shared_edges([[polys[i].outer, *polys[i].holes] for i in roofs], distance, 2.0 * distance)
    a, b = pairs.T
    same_dir = np.einsum("ij,ij->i", normals[a], normals[b]) >= np.cos(np.radians(angle_deg))
    gap = centres[b] - centres[a]
    same_off = np.minimum(np.abs(np.einsum("ij,ij->i", normals[a], gap)),
                          np.abs(np.einsum("ij,ij->i", normals[b], gap))) <= distance
    a, b = a[same_dir & same_off], b[same_dir & same_off]
    graph = sp.coo_matrix((np.ones(len(a)), (a, b)), shape=(len(roofs), len(roofs)))
    n, comp = connected_components(graph, directed=False)
    for k, i in enumerate(roofs):
        polys[i].plane = int(comp[k])
    return int(n)


_roof_planes = roof_planes  # its earlier name

_KIND = {"RoofSurface": "roof", "WallSurface": "wall", "GroundSurface": "ground"}


def _read(path) -> tuple[str | None, list[tuple[str, dict, np.ndarray]]]:
    """(reference system or None, [(building id, CityObjects of the building, world vertices)])."""
    path = Path(path)
    try:
        text = path.read_text()
        if path.suffix == ".jsonl":
            lines = [json.loads(line) for line in text.splitlines() if line.strip()]
            head = lines[0] if lines else {}
        else:
            head = json.loads(text)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CityModelError(f"{path}: not a CityJSON file: {exc}") from exc
    if not isinstance(head, dict) or "transform" not in head:
        raise CityModelError(f"{path}: not a CityJSON file (no CityJSON object with a 'transform')")
    crs = (head.get("metadata") or {}).get("referenceSystem")
    out = []
    try:
        if path.suffix == ".jsonl":
            transform = head["transform"]
            for feature in lines[1:]:
                verts = np.asarray(feature["vertices"], float) * transform["scale"] + transform["translate"]
                out.append((feature["id"], feature["CityObjects"], verts))
        else:
            t = head["transform"]
            verts = np.asarray(head["vertices"], float) * t["scale"] + t["translate"]
            for key, obj in head["CityObjects"].items():
                if obj["type"] == "Building":
                    objs = {key: obj} | {c: head["CityObjects"][c] for c in obj.get("children", [])}
                    out.append((key, objs, verts))
    except (KeyError, TypeError, ValueError) as exc:
        raise CityModelError(f"{path}: not a valid CityJSON file ({type(exc).__name__}: {exc})") from exc
    return crs, out


def read_cityjson(path) -> list[tuple[str, dict, np.ndarray]]:
    """(building id, CityObjects of the building, world vertices (n, 3)) per building.

    Reads CityJSON (.city.json) and CityJSON Lines (.city.jsonl).
    """
    return _read(path)[1]


def _surfaces(objects: dict, vertices: np.ndarray, lod: str) -> list:
    """(world rings, kind) of every semantic surface of LoD ``lod``."""
    out = []
    for obj in objects.values():
        for geom in obj.get("geometry", []):
            if str(geom.get("lod")) != lod or "semantics" not in geom:
                continue
            shells = geom["boundaries"] if geom["type"] == "Solid" else [geom["boundaries"]]
            values = geom["semantics"]["values"] if geom["type"] == "Solid" else [geom["semantics"]["values"]]
            surfaces = geom["semantics"]["surfaces"]
            for shell, vals in zip(shells, values):
                for rings, v in zip(shell, vals):
                    kind = _KIND.get(surfaces[v]["type"], "wall") if v is not None else "wall"
                    out.append(([vertices[np.asarray(r)] for r in rings], kind))
    return out


def building_polygons(objects: dict, vertices: np.ndarray, lod: str = "2.2"):
    """Polygons (local coordinates), their roof-plane ids and the local origin."""
    return local_polygons(_surfaces(objects, vertices, lod))


def _pick_lod(objects: dict, lod: str) -> str | None:
    """``lod`` itself if it names a sub-level (``"2.2"``), else the highest ``lod.x`` (or ``lod``) present."""
    if "." in lod:
        return lod
    found = {str(g.get("lod")) for o in objects.values() for g in o.get("geometry", []) if "semantics" in g}
    found = [f for f in found if f == lod or f.startswith(lod + ".")]
    return max(found, key=lambda f: [int(x) if x.isdigit() else 0 for x in f.split(".")]) if found else None


def read_cityjson_buildings(path, lod: str = "2"):
    """:class:`CityBuilding` per building of a CityJSON or CityJSON Lines file (LoD: see
    :func:`rooftops.synth.citymodel.read_city_buildings`)."""
    crs, buildings = _read(path)
    for ident, objects, vertices in buildings:
        chosen = _pick_lod(objects, str(lod))
        polys, n_planes, origin = local_polygons(_surfaces(objects, vertices, chosen)) if chosen else ([], 0, np.zeros(3))
        yield CityBuilding(ident, polys, n_planes, np.asarray(origin, float), crs, str(path))


def cityjson_building_meshes(path, target_faces: int = 60_000, seed: int = 0, lod: str = "2.2"):
    """Yield one :class:`BuildingMesh` (local coordinates) per building with LoD ``lod``,
    meshed with about ``target_faces`` faces."""
    from rooftops.synth.buildings import edge_length_for

    for ident, objects, vertices in read_cityjson(path):
        polys, n_planes, _ = building_polygons(objects, vertices, lod)
        if not polys or n_planes == 0:
            continue
        edge = edge_length_for(polys, target_faces)
        v, f, face_poly = mesh_polygons(polys, edge, seed=seed, uneven=True, anchor_tolerance=2e-3)
        plane = np.array([p.plane for p in polys])[face_poly]
        kind = np.array([KINDS.index(p.kind) for p in polys])[face_poly]
        size = float(np.max(v.max(axis=0)[:2] - v.min(axis=0)[:2]))
        yield BuildingMesh(ident, v, f, plane, kind, n_planes, size)
