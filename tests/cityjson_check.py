"""A CityJSON 2.0 checker for the tests: the schema's essentials plus cjval's extra checks.

No validator of CityJSON 2.0 installs offline from PyPI here (cjio's ``validate``
needs cjvalpy, which has no Linux wheels for this Python), so the tests combine
``cityjson-lib`` (a strict 2.0 parser from PyPI) with this checker of the rules
the official schema and cjval enforce: root type/version/transform, integer
vertices, CityObject types, parent/child links, geometry nesting and vertex
indices, lod strings, semantics shape and index ranges, the semantic surface
types allowed on buildings; warnings for duplicate and unused vertices.

``errors, warnings = check(path)``; a file is valid when ``errors == []``.
"""
import json
import re
from collections import Counter

CO_TYPES_1ST = {"Bridge","Building","CityFurniture","CityObjectGroup","GenericCityObject","LandUse",
  "OtherConstruction","PlantCover","SolitaryVegetationObject","TINRelief","TransportSquare","Railway",
  "Road","Tunnel","WaterBody","Waterway"}
CO_TYPES_2ND = {"BridgePart","BridgeInstallation","BridgeConstructiveElement","BridgeRoom","BridgeFurniture",
  "BuildingPart","BuildingInstallation","BuildingConstructiveElement","BuildingFurniture","BuildingStorey",
  "BuildingRoom","BuildingUnit","TunnelPart","TunnelInstallation","TunnelConstructiveElement",
  "TunnelHollowSpace","TunnelFurniture"}
BUILDING_SEM = {"RoofSurface","GroundSurface","WallSurface","ClosureSurface","OuterCeilingSurface",
  "OuterFloorSurface","Window","Door","InteriorWallSurface","CeilingSurface","FloorSurface"}
DEPTH = {"MultiPoint":1,"MultiLineString":2,"MultiSurface":3,"CompositeSurface":3,"Solid":4,
         "CompositeSolid":5,"MultiSolid":5}
LOD = re.compile(r"^(\d\.)(\d)$|^(\d)$")

def _dupkeys(pairs):
    keys = [k for k, _ in pairs]
    d = [k for k, n in Counter(keys).items() if n > 1]
    if d: raise ValueError(f"duplicate keys: {d}")
    return dict(pairs)

def check(path):
    errors, warnings = [], []
    try:
        cj = json.load(open(path, encoding="utf-8"), object_pairs_hook=_dupkeys)
    except ValueError as e:
        return [f"json: {e}"], []
    E = errors.append
    if cj.get("type") != "CityJSON": E("type must be 'CityJSON'")
    if cj.get("version") != "2.0": E("version must be '2.0'")
    t = cj.get("transform")
    if not (isinstance(t, dict) and all(isinstance(t.get(k), list) and len(t[k]) == 3 for k in ("scale","translate"))):
        E("transform with 3-element scale and translate is required")
    V = cj.get("vertices")
    if not isinstance(V, list) or not all(isinstance(v, list) and len(v) == 3 and all(type(c) is int for c in v) for v in V):
        E("vertices must be a list of [int,int,int]"); V = V if isinstance(V, list) else []
    rs = (cj.get("metadata") or {}).get("referenceSystem")
    if rs is not None and not re.match(r"^(http|https)://www.opengis.net/def/crs/", rs):
        E(f"metadata.referenceSystem must be an OGC CRS URL, got {rs!r}")
    cos = cj.get("CityObjects")
    if not isinstance(cos, dict): return errors + ["CityObjects must be an object"], warnings
    used = set()
    for cid, co in cos.items():
        ct = co.get("type")
        if ct not in CO_TYPES_1ST | CO_TYPES_2ND and not str(ct).startswith("+"): E(f"{cid}: bad type {ct!r}")
        if ct in CO_TYPES_2ND and not co.get("parents"): E(f"{cid}: {ct} requires 'parents'")
        for ch in co.get("children", []):
            if ch not in cos: E(f"{cid}: child {ch!r} missing")
            elif cid not in cos[ch].get("parents", []): E(f"{cid}: child {ch!r} lacks parent back-link")
        for p in co.get("parents", []):
            if p not in cos: E(f"{cid}: parent {p!r} missing")
            elif cid not in cos[p].get("children", []): E(f"{cid}: parent {p!r} lacks child link")
        for gi, g in enumerate(co.get("geometry", [])):
            where = f"{cid}.geometry[{gi}]"
            gt = g.get("type")
            if gt == "GeometryInstance": continue
            if gt not in DEPTH: E(f"{where}: bad geometry type {gt!r}"); continue
            if not isinstance(g.get("lod"), str) or not LOD.match(g["lod"]): E(f"{where}: lod must be a string like '2.2'")
            extra = set(g) - {"type","lod","boundaries","semantics","material","texture"}
            if extra: E(f"{where}: unexpected keys {sorted(extra)}")
            def walk(a, d, path):
                if d == 0:
                    if type(a) is not int or not 0 <= a < len(V): E(f"{where}{path}: bad vertex index {a!r}")
                    else: used.add(a)
                    return
                if not isinstance(a, list): E(f"{where}{path}: wrong nesting"); return
                if d == 1 and DEPTH[gt] >= 3 and len(set(x for x in a if type(x) is int)) < 3:
                    E(f"{where}{path}: ring has <3 distinct vertices")
                for i, x in enumerate(a): walk(x, d - 1, f"{path}[{i}]")
            B = g.get("boundaries"); walk(B, DEPTH[gt], "")
            sem = g.get("semantics")
            if sem is not None:
                S, vals = sem.get("surfaces"), sem.get("values")
                if not isinstance(S, list) or "values" not in sem: E(f"{where}: semantics needs surfaces+values"); continue
                for s in S:
                    if ct in ("Building","BuildingPart","BuildingInstallation") and s.get("type") not in BUILDING_SEM \
                       and not str(s.get("type")).startswith("+"):
                        E(f"{where}: semantic {s.get('type')!r} not allowed for {ct}")
                # values mirror boundaries minus the ring+vertex levels (MultiSurface: one value per surface)
                def sw(b, v, d, path):
                    if v is None: return
                    if d == 0:
                        if type(v) is not int or not 0 <= v < len(S): E(f"{where}.semantics.values{path}: index {v!r} out of range")
                        return
                    if not isinstance(v, list) or not isinstance(b, list) or len(v) != len(b):
                        E(f"{where}.semantics.values{path}: shape differs from boundaries"); return
                    for i, (bb, vv) in enumerate(zip(b, v)): sw(bb, vv, d - 1, f"{path}[{i}]")
                if DEPTH[gt] >= 3: sw(B, vals, DEPTH[gt] - 2, "")
    if not errors:
        vt = [tuple(v) for v in V]
        if len(set(vt)) != len(vt): warnings.append("duplicate_vertices")
        if len(used) != len(V): warnings.append(f"unused_vertices: {len(V) - len(used)}")
    return errors, warnings


def decoded_vertices(path):
    """(n, 3) float64 coordinates of every geometry boundary of a CityJSON file,
    decoded (transform applied) by cityjson-lib, the reference reader."""
    import numpy as np
    from cityjson_lib import CityModel

    model = CityModel.parse_document_bytes(open(path, "rb").read())
    return np.array([[v.x, v.y, v.z] for i in range(model.summary().geometry_count)
                     for v in model.geometry_boundary_coordinates(i)])
