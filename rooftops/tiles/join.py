"""Join the per-building tiles' segmentations into one result for the scene."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rooftops import __version__
from rooftops.core.plyio import PlyError, read_ply
from rooftops.tiles.split import (
    MULTIPLE,
    SOURCE_FACE,
    TileError,
    _read_json,
    read_tiles,
)

#: ``buildings.json`` likewise
BUILDINGS_FORMAT = "rooftops.buildings"


BUILDINGS_FORMAT_VERSION = 1


def read_buildings(path) -> dict:
    """The content of a ``buildings.json`` of 'rooftops join', checked for this version's format."""
    from rooftops.core.jsonio import check_artefact

    return check_artefact(_read_json(Path(path), "missing"), path, BUILDINGS_FORMAT, BUILDINGS_FORMAT_VERSION,
                          error=TileError, hint="run 'rooftops join' again")


def _load_ply(path: Path, names: tuple) -> tuple[np.ndarray, np.ndarray, dict]:
    """Vertices (n, 3), faces (m, 3) and the integer face properties ``names`` of a PLY
    written by rooftops (a tile or a ``segments.ply``), read once."""
    try:
        ply = read_ply(path)
        return ply.vertices, ply.faces, {n: ply.face_label(n) for n in names}
    except PlyError as exc:
        raise TileError(str(exc)) from None


@dataclass(frozen=True)
class Placement:
    """Where a scene's model frame lies on the earth (what puts ``roofs.geojson`` in WGS84).

    georeference : the model frame's :class:`~rooftops.core.georef.Georeference`
                   (CRS coordinates minus an offset; None: unreferenced)
    origin       : or (lat_deg, lon_deg, alt_m) of a local ENU frame (x east, y north,
                   z up, metres) about a geographic origin: a synthetic ``dataset.json``'s
    """

    georeference: object = None
    origin: tuple | None = None

    @property
    def wgs84(self) -> bool:
        """True when the frame can be placed on the earth (a CRS, or an ENU origin)."""
        return self.origin is not None or (self.georeference is not None and self.georeference.crs is not None)

    def to_lla(self, points: np.ndarray) -> np.ndarray:
        """Latitude, longitude (degrees), height (m) (k, 3) of model points (k, 3)."""
        if self.origin is not None:
            from rooftops.core.geodesy import enu_to_wgs84

            return np.asarray(enu_to_wgs84(np.asarray(points, float).reshape(-1, 3), self.origin)).reshape(-1, 3)
        return self.georeference.to_wgs84(points)


def read_placement(path):
    """The frame a ``--reconstruction`` file gives: a :class:`~rooftops.core.georef.Georeference`
    (a ``reconstruction.json``'s ``georeference`` section) or (lat, lon, alt) of a synthetic
    ``dataset.json``'s ENU ``origin``.  Raises :class:`TileError` naming the file otherwise."""
    from rooftops.core.georef import Georeference

    path = Path(path)
    rec = _read_json(path, "reconstruction file not found")
    if not isinstance(rec, dict):
        raise TileError(f"{path}: not a reconstruction.json or dataset.json (not a JSON object)")
    if "georeference" in rec and rec.get("format") != "rooftops.synthetic":
        try:
            return Georeference.from_dict(rec["georeference"] if isinstance(rec["georeference"], dict) else {},
                                          where=f"{path}: georeference")
        except ValueError as exc:
            raise TileError(str(exc)) from None
    if isinstance(rec.get("origin"), dict):
        o = [rec["origin"].get(k) for k in ("latitude", "longitude", "altitude")]
        try:
            lat, lon, alt = (float(x) for x in o)
        except (TypeError, ValueError):
            raise TileError(f"{path}: origin {o!r} is not [latitude, longitude, altitude]") from None
        if not (abs(lat) <= 90 and abs(lon) <= 180 and np.isfinite(alt)):
            raise TileError(f"{path}: origin {o!r} is not a valid latitude, longitude, altitude")
        return (lat, lon, alt)
    if isinstance(rec.get("sparse"), dict):
        raise TileError(f"{path}: no 'georeference' section (a reconstruction.json of an older rooftops); "
                        "run 'rooftops reconstruct' again")
    raise TileError(f"{path}: no georeference (reconstruction.json) or origin (dataset.json)")


def scene_placement(mesh_path, mesh_georeference, reconstruction=None) -> Placement:
    """The :class:`Placement` of a scene: the mesh's own georeference (PLY comments) and/or the
    ``--reconstruction`` file's; :class:`TileError` when they disagree, and
    :class:`~rooftops.core.georef.ScaleUnknownError` for a frame of arbitrary scale."""
    given = read_placement(reconstruction) if reconstruction is not None else None
    g = mesh_georeference
    if isinstance(given, tuple):
        if g is not None and g.crs:
            raise TileError(f"{reconstruction}: an ENU origin, but the mesh {mesh_path} is in {g.crs}; "
                            "give the run's reconstruction.json (or none)")
        placement = Placement(g, given)
    elif given is not None:
        if g is not None and (g.method != given.method or g.crs != given.crs
                              or not np.allclose(g.offset, given.offset, rtol=0, atol=1e-6)):
            raise TileError(f"{reconstruction}: its georeference ({given.method}, {given.crs}) is not that of the mesh "
                            f"{mesh_path} ({g.method}, {g.crs}); give the reconstruction the mesh came from")
        placement = Placement(g if g is not None else given, None)
    else:
        placement = Placement(g, None)
    if placement.georeference is not None:
        placement.georeference.require_metric(str(mesh_path))
    return placement


@dataclass
class _Tile:
    """A tile's segmentation, read back: its record, faces in the mesh, labels, roofs.json, segments.json."""

    rec: dict
    source: np.ndarray | None
    segment: np.ndarray
    roof_plane: np.ndarray
    roofs: dict
    segments: dict
    folder: Path
    vertices: np.ndarray | None = None
    faces: np.ndarray | None = None


def _scene_faces(ply: Path, count: int, mesh_v: np.ndarray, mesh_f: np.ndarray):
    """The ``source_face`` (k,) of a PLY cut from the scene mesh, checked against it, and its vertices and faces."""
    tv, tf, props = _load_ply(ply, (SOURCE_FACE,))
    src = props[SOURCE_FACE]
    if len(src) != count or (len(src) and (src.min() < 0 or src.max() >= len(mesh_f))) or not np.array_equal(tv[tf], mesh_v[mesh_f[src]]):
        raise TileError(f"{ply}: its faces are not those of the mesh it was cut from (the mesh changed?)")
    return src, tv, tf


def _read_tile(tiles_dir: Path, buildings_dir: Path, rec: dict, mesh_v: np.ndarray, mesh_f: np.ndarray) -> _Tile:
    """A tile cut from the scene mesh (``source`` its faces there) or meshed from the points (its own mesh)."""
    from rooftops.export.segmentation import ResultsError, read_outdir_roofs

    ply = tiles_dir / rec["file"]
    if not ply.exists():
        raise TileError(f"{ply}: tile missing from the tiles folder")
    if rec.get("source") == "points":
        tv, tf, _ = _load_ply(ply, ())
        if len(tf) != rec["faces"]:
            raise TileError(f"{ply}: {len(tf)} faces, but tiles.json says {rec['faces']} (the tiles folder changed?)")
        src = None
    else:
        src, tv, tf = _scene_faces(ply, rec["faces"], mesh_v, mesh_f)
    folder = buildings_dir / rec["name"]
    if not folder.is_dir():
        raise TileError(f"{folder}: missing; run 'rooftops segment {ply} -o {folder}'")
    try:
        roofs = read_outdir_roofs(folder)
    except ResultsError as exc:
        raise TileError(str(exc)) from None
    segments = _read_json(folder / "segments.json", "missing")
    _, sf, labels = _load_ply(folder / "segments.ply", ("segment", "roof_plane"))
    if len(sf) != len(tf):
        raise TileError(f"{folder / 'segments.ply'}: {len(sf)} faces, but tile {ply} has {len(tf)}")
    own = (tv, tf) if src is None else (None, None)
    return _Tile(rec, src, labels["segment"], labels["roof_plane"], roofs, segments, folder, *own)


def _joined_mesh(tiles_dir: Path, index: dict, tiles: list, mesh_v: np.ndarray, mesh_f: np.ndarray):
    """The scene's output mesh and each tile's faces in it: the scene mesh itself, or, with
    tiles meshed from the points, the scene's other faces (``rest.ply``) followed by those tiles."""
    if not index.get("rest"):
        return mesh_v, mesh_f, [t.source for t in tiles]
    path = tiles_dir / index["rest"]["file"]
    if not path.exists():
        raise TileError(f"{path}: missing from the tiles folder")
    src, rv, rf = _scene_faces(path, index["rest"]["faces"], mesh_v, mesh_f)
    vs, fs, where = [rv], [rf], []
    nv, nf = len(rv), len(rf)
    for t in tiles:
        if t.source is None:
            vs.append(t.vertices)
            fs.append(t.faces + nv)
            where.append(np.arange(nf, nf + len(t.faces)))
            nv, nf = nv + len(t.vertices), nf + len(t.faces)
        else:  # a tile cut from the scene mesh: its faces are among the rest's (input order)
            where.append(np.searchsorted(src, t.source))
    return np.concatenate(vs), np.concatenate(fs), where


def _aggregate_building(records: list, z_default: float) -> dict:
    """``roofs.json``'s ``building``: the buildings' figures together."""
    from rooftops.roofs.planes import CLASSES
    from rooftops.roofs.rooftype import ROOF_TYPES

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


def merge_citymodels(parts: list, title: str, origin=None, georeference=None) -> dict:
    """One CityJSON 2.0 model of several (tile name, model, plane offset) parts.

    City objects are renamed after their tile (``b000``, ``b000-object-0``),
    the roof surfaces' ``rooftops_id`` gets the plane offset, vertices are
    re-quantised on a common transform and de-duplicated.  Each part's vertices
    are taken back to the model frame (a part in CRS coordinates says so in
    ``metadata.rooftops_georeference``); with a ``georeference`` with a CRS the
    merged model is in CRS coordinates with its ``referenceSystem``
    (:func:`rooftops.export.cityjson.georeference_metadata`).  ``origin`` (lat,
    lon, alt) of a local ENU frame goes into the metadata (see :func:`join_tiles`).
    """
    from rooftops.export.cityjson import CITYJSON_SCALE, georeference_metadata

    real, objects = [], {}
    for name, model, _ in parts:
        t = model["transform"]
        v = np.asarray(model["vertices"], dtype=np.float64).reshape(-1, 3)
        g = (model.get("metadata") or {}).get("rooftops_georeference") or {}
        shift = np.asarray(g.get("model_offset", (0, 0, 0)), float) if g.get("coordinates") == "crs" else np.zeros(3)
        real.append(v * np.asarray(t["scale"]) + (np.asarray(t["translate"], float) - shift))  # model frame
    allv = np.concatenate(real) if real else np.zeros((0, 3))
    translate = np.floor(allv.min(axis=0)) if len(allv) else np.zeros(3)
    offset = georeference.offset if georeference is not None and georeference.crs else np.zeros(3)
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
    meta = {"title": title, **georeference_metadata(georeference)}
    if len(verts):
        real_v = verts * CITYJSON_SCALE + translate + offset
        meta["geographicalExtent"] = [round(float(x), 3) for x in (*real_v.min(axis=0), *real_v.max(axis=0))]
    if origin is not None:
        meta["title"] += f"; local ENU frame (x east, y north, z up; metres) about latitude {origin[0]:.8f}, " \
                         f"longitude {origin[1]:.8f}, ellipsoidal height {origin[2]:.3f} m (WGS84)"
        meta["rooftops_origin"] = {"frame": "ENU", "latitude": origin[0], "longitude": origin[1], "altitude": origin[2],
                                   "datum": "WGS84", "altitude_reference": "ellipsoid"}
    return {
        "type": "CityJSON",
        "version": "2.0",
        "transform": {"scale": [CITYJSON_SCALE] * 3, "translate": [float(x) for x in translate + offset]},
        "metadata": meta,
        "CityObjects": objects,
        "vertices": verts.tolist(),
    }


def join_tiles(tiles_dir, buildings_dir, outdir, reconstruction=None, mesh=None) -> list[Path]:
    """Join the ``rooftops segment`` outputs of every tile into the scene's results in ``outdir``.

    tiles_dir     : TILES_DIR of :func:`write_tiles`
    buildings_dir : holds one OUTDIR per tile, named after it (BUILDINGS_DIR/b000/, ...)
    reconstruction: optional ``reconstruction.json`` of ``rooftops reconstruct`` (its
                    ``georeference``, which must be the mesh's own, if the mesh carries one)
                    or a synthetic ``dataset.json`` (the ENU frame about its ``origin``)
    mesh          : the mesh the tiles were cut from (default: the one tiles.json names)

    The frame (:func:`scene_placement`) is the mesh's georeference (its PLY comments) or
    the reconstruction's.  When it can be placed on the earth (a CRS, or an ENU origin)
    ``roofs.geojson`` is in WGS84 longitude/latitude (RFC 7946) and ``roofs_local.geojson``
    keeps the model coordinates; otherwise ``roofs.geojson`` has the model coordinates,
    marked by a ``rooftops_frame`` member.  With a CRS ``roofs.city.json`` is in CRS
    coordinates with its ``referenceSystem``; ``segments.ply`` carries the georeference.

    Segment and roof-plane ids are renumbered tile after tile; faces in no
    tile get segment, roof_plane and building -1.  Returns the written paths.
    """
    from rooftops.config import RenderConfig, from_dict
    from rooftops.core.georef import georeference_comments
    from rooftops.core.mesh import MeshError, read_georeferenced_mesh
    from rooftops.core.outputs import atomic_output
    from rooftops.core.plyio import write_labelled_ply
    from rooftops.core.render import segment_colours
    from rooftops.export.geojson import local_frame, roof_features, wgs84_features
    from rooftops.export.segmentation import ROOFS_FORMAT, ROOFS_FORMAT_VERSION

    tiles_dir, buildings_dir, outdir = Path(tiles_dir), Path(buildings_dir), Path(outdir)
    index = read_tiles(tiles_dir)
    if index["tiles"] and not buildings_dir.is_dir():
        raise TileError(f"{buildings_dir}: not a folder (expected one 'rooftops segment' OUTDIR per tile)")
    candidates = [Path(mesh)] if mesh is not None else [Path(index["mesh"]), Path(index.get("mesh_resolved", index["mesh"]))]
    mesh_path = next((p for p in candidates if p.is_file()), None)
    if mesh_path is None:
        raise TileError(f"{tiles_dir / 'tiles.json'}: the mesh the tiles were cut from, {candidates[0]}, is missing")
    try:
        mesh_v, mesh_f, mesh_georeference = read_georeferenced_mesh(mesh_path)
    except MeshError as exc:
        raise TileError(str(exc)) from None
    placement = scene_placement(mesh_path, mesh_georeference, reconstruction)
    georeference, origin = placement.georeference, placement.origin
    if len(mesh_f) != index["mesh_faces"]:
        raise TileError(f"{mesh_path}: {len(mesh_f)} faces, but the tiles of {tiles_dir / 'tiles.json'} were cut from {index['mesh_faces']}")

    tiles = [_read_tile(tiles_dir, buildings_dir, rec, mesh_v, mesh_f) for rec in index["tiles"]]
    mesh_v, mesh_f, where = _joined_mesh(tiles_dir, index, tiles, mesh_v, mesh_f)
    m = len(mesh_f)
    segment = np.full(m, -1, dtype=np.int64)
    roof_plane = np.full(m, -1, dtype=np.int64)
    building = np.full(m, -1, dtype=np.int64)
    planes, objects, seg_rows, seg_records, buildings, city_parts, features, plane_by_id = [], [], [], [], [], [], [], {}
    so = po = oo = 0
    for t, tile in enumerate(tiles):
        name, r = tile.rec["name"], tile.roofs
        segment[where[t]] = np.where(tile.segment >= 0, tile.segment + so, -1)
        roof_plane[where[t]] = np.where(tile.roof_plane >= 0, tile.roof_plane + po, -1)
        building[where[t]] = t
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
            "id": t, "name": name, "faces": len(where[t]), "first_roof_plane": po, **b,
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
            features += roof_features(tile_planes, b, name)["features"]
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
        "per_tile": [{"name": t.rec["name"], "faces": len(w), "source": t.rec.get("source", "mesh"), "segments": len(t.roofs["segments"]),
                      "roof_planes": len(t.roofs["planes"]), "resolved": (t.segments.get("parameters") or {}).get("resolved"),
                      "timings_s": t.segments.get("timings_s")} for t, w in zip(tiles, where)],
        "stats": {"tiles": len(tiles), "faces_in_tiles": int((building >= 0).sum()), "unassigned_faces": int((building < 0).sum())},
    }
    title = f"{Path(index['mesh']).stem}: roof planes of {sum(1 for p in city_parts)} building(s) by rooftops {__version__}"
    city = merge_citymodels(city_parts, title, origin, georeference)
    local = {"type": "FeatureCollection", "name": f"{Path(index['mesh']).stem} roof planes", "features": features}
    render = (tiles[0].segments.get("parameters") or {}).get("render", {}) if tiles else {}
    with atomic_output(outdir, "join") as tmp:
        write_labelled_ply(tmp / "segments.ply", mesh_v, mesh_f,
                           {"segment": segment, "roof_plane": roof_plane, "building": building}, segment_colours(segment),
                           comments=georeference_comments(georeference))
        (tmp / "segments.json").write_text(json.dumps(seg_json, indent=1))
        (tmp / "roofs.json").write_text(json.dumps(roofs, indent=1))
        (tmp / "buildings.json").write_text(json.dumps({
            "format": BUILDINGS_FORMAT, "format_version": BUILDINGS_FORMAT_VERSION, "rooftops_version": __version__,
            "mesh": str(mesh_path), "tiles": str(tiles_dir), "buildings": buildings,
        }, indent=1))
        (tmp / "roofs.city.json").write_text(json.dumps(city, separators=(",", ":")))
        if not placement.wgs84:
            local["rooftops_frame"] = local_frame(georeference)
            (tmp / "roofs.geojson").write_text(json.dumps(local))
        else:
            if origin is not None:
                ll = {"latitude": origin[0], "longitude": origin[1], "altitude": origin[2]}
                local["rooftops_frame"] = {"frame": "ENU", "units": "m", "origin": ll}
                geo = wgs84_features(local, plane_by_id, placement.to_lla, frame={"frame": "WGS84", "from": "ENU"})
                geo["rooftops_origin"] = ll
            else:
                local["rooftops_frame"] = local_frame(georeference)
                geo = wgs84_features(local, plane_by_id, placement.to_lla,
                                     frame={"frame": "WGS84", "from": georeference.crs, "method": georeference.method})
            (tmp / "roofs_local.geojson").write_text(json.dumps(local))
            (tmp / "roofs.geojson").write_text(json.dumps(geo))
        if render.get("enabled", True) and len(mesh_f):
            from rooftops.core.render import render_png

            cfg = from_dict(RenderConfig, render) if render else RenderConfig()
            # the tiles coloured; without any tile the whole mesh, grey (no roof planes)
            on = building >= 0 if (building >= 0).any() else np.ones(len(mesh_f), dtype=bool)
            for fname, lab in (("segments.png", segment[on]), ("roofs.png", roof_plane[on])):
                render_png(tmp / fname, mesh_v, mesh_f[on], segment_colours(lab), cfg, outline_labels=lab)
        written = sorted(p.name for p in tmp.iterdir())
    return [outdir / n for n in written]
