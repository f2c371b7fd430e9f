"""Real roof-plane ground truth from 3D BAG LoD2.2 CityJSON buildings.

Each LoD2.2 surface keeps its semantic (RoofSurface / WallSurface /
GroundSurface); RoofSurface polygons that are coplanar and share an edge form
one roof plane.  :func:`cityjson_building_meshes` meshes every building
densely with :func:`rooftops.synth.polymesh.mesh_polygons`, giving exact
per-face roof-plane labels on real roof shapes.

Data: 3D BAG by tudelft3d and 3DGI, CC BY 4.0 (https://3dbag.nl).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from rooftops.synth.buildings import KINDS, BuildingMesh
from rooftops.synth.polymesh import (
    Polygon,
    clean_ring,
    mesh_polygons,
    newell_normal,
    polygon_area,
)

#: polygons smaller than this (m²) are dropped: reconstruction slivers
MIN_POLYGON_AREA = 1e-3

_KIND = {"RoofSurface": "roof", "WallSurface": "wall", "GroundSurface": "ground"}


def read_cityjson(path) -> list[tuple[str, dict, np.ndarray]]:
    """(building id, CityObjects of the building, world vertices (n, 3)) per building.

    Reads CityJSON (.city.json) and CityJSON Lines (.city.jsonl).
    """
    path = Path(path)
    text = path.read_text()
    out = []
    if path.suffix == ".jsonl":
        lines = [json.loads(line) for line in text.splitlines() if line.strip()]
        transform = lines[0]["transform"]
        for feature in lines[1:]:
            verts = np.asarray(feature["vertices"], float) * transform["scale"] + transform["translate"]
            out.append((feature["id"], feature["CityObjects"], verts))
    else:
        doc = json.loads(text)
        t = doc["transform"]
        verts = np.asarray(doc["vertices"], float) * t["scale"] + t["translate"]
        for key, obj in doc["CityObjects"].items():
            if obj["type"] == "Building":
                objs = {key: obj} | {c: doc["CityObjects"][c] for c in obj.get("children", [])}
                out.append((key, objs, verts))
    return out


def building_polygons(objects: dict, vertices: np.ndarray, lod: str = "2.2"):
    """Polygons (local coordinates), their roof-plane ids and the local origin."""
    polys, kinds = [], []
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
                    polys.append([np.asarray(r) for r in rings])
                    kinds.append(kind)
    if not polys:
        return [], 0, np.zeros(3)
    used = np.unique(np.concatenate([np.concatenate(p) for p in polys]))
    origin = vertices[used].min(axis=0)
    local = vertices - origin
    out = []
    for rings, kind in zip(polys, kinds):
        outer = clean_ring(local[rings[0]], 1e-4)
        holes = [h for h in (clean_ring(local[r], 1e-4) for r in rings[1:]) if len(h) >= 3]
        if len(outer) < 3:
            continue
        with np.errstate(invalid="ignore", divide="ignore"):
            normal = newell_normal(outer)  # CityJSON rings face outwards
        if not np.isfinite(normal).all():
            continue  # degenerate (zero-area) polygon
        poly = Polygon(outer, kind, normal, -1, holes)
        if polygon_area(poly) < MIN_POLYGON_AREA:
            continue  # slivers of the reconstruction, narrower than any mesh
        out.append(poly)
    n_planes = _roof_planes(out)
    return out, n_planes, origin


def _roof_planes(polys: list[Polygon], angle_deg: float = 2.0, distance: float = 0.05) -> int:
    """Label roof polygons: coplanar ones sharing an edge get one plane id."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    roofs = [i for i, p in enumerate(polys) if p.kind == "roof"]
    if not roofs:
        return 0
    normals = np.array([newell_normal(polys[i].outer) for i in roofs])
    centres = np.array([polys[i].outer.mean(axis=0) for i in roofs])
    edge_owner: dict = {}
    pairs = []
    for k, i in enumerate(roofs):
        ring = np.round(polys[i].outer, 3)
        for a, b in zip(ring, np.roll(ring, -1, axis=0)):
            key = tuple(sorted((tuple(a), tuple(b))))
            if key in edge_owner:
                pairs.append((edge_owner[key], k))
            else:
                edge_owner[key] = k
    rows, cols = [], []
    for a, b in pairs:
        same_dir = normals[a] @ normals[b] >= np.cos(np.radians(angle_deg))
        same_off = abs(normals[a] @ (centres[b] - centres[a])) <= distance
        if same_dir and same_off:
            rows.append(a)
            cols.append(b)
    graph = sp.coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(len(roofs), len(roofs)))
    n, comp = connected_components(graph, directed=False)
    for k, i in enumerate(roofs):
        polys[i].plane = int(comp[k])
    return int(n)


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
