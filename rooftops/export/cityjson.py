"""CityJSON 2.0 of the roof planes (the GeoJSON is :mod:`rooftops.export.geojson`).

- :func:`citymodel`: a CityJSON 2.0 city model with one ``Building`` whose
  LoD 2.2 ``MultiSurface`` carries ``RoofSurface`` (the roof planes'
  outlines, with their attributes), ``WallSurface`` (the wall segments'
  outlines) and ``GroundSurface`` (the union of the roof planes'
  footprints at ground level) semantics; each roof object is a
  ``BuildingInstallation`` child.

Coordinates are those of the z-up model frame of :mod:`rooftops.roofs`,
brought into the model's CRS when it has one (:func:`georeference_metadata`):
the vertices are integers ``q`` with ``q * scale + translate`` = CRS
coordinates, ``translate`` being the model frame's offset plus the
quantisation's own shift, and ``metadata.referenceSystem`` the CRS's OGC URI
(``https://www.opengis.net/def/crs/EPSG/0/<code>``), so QGIS, cjio and ninja
place the model.  Without a CRS (a known scale only, or a mesh of the user's
own) the coordinates are the model frame's and there is no
``referenceSystem``.
"""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from rooftops import __version__
from rooftops.roofs.outline import polygons

#: CityJSON vertices are integers times this scale (1 mm in metres)
CITYJSON_SCALE = 0.001

#: the attributes of a roof plane that travel with its CityJSON surface and GeoJSON feature
PLANE_ATTRIBUTES = ("id", "faces", "area", "footprint_area", "slope_deg", "aspect_deg", "rms", "min_height", "max_height")


class _Vertices:
    """Quantised, de-duplicated CityJSON vertices."""

    def __init__(self, scale: float, translate: np.ndarray):
        self.scale, self.translate = scale, translate
        self.index: dict[tuple, int] = {}

    def ring(self, xyz: np.ndarray) -> list[int] | None:
        """Vertex indices of a ring (k, 3); None when fewer than 3 distinct points remain."""
        q = np.round((np.asarray(xyz) - self.translate) / self.scale).astype(np.int64)
        keep = np.ones(len(q), dtype=bool)
        keep[1:] = (q[1:] != q[:-1]).any(axis=1)
        q = q[keep]
        if len(q) > 1 and (q[0] == q[-1]).all():
            q = q[:-1]
        if len(np.unique(q, axis=0)) < 3:
            return None
        return [self.index.setdefault(tuple(int(c) for c in p), len(self.index)) for p in q]

    def polygon(self, outer, holes) -> list[list[int]] | None:
        o = self.ring(outer)
        if o is None:
            return None
        return [o] + [r for r in (self.ring(h) for h in holes) if r is not None]

    def array(self) -> list[list[int]]:
        return [list(p) for p in self.index]


def footprint(planes: list) -> MultiPolygon:
    """Union of the roof planes' outlines projected to (x, y)."""
    parts = [Polygon(np.asarray(o["outer"])[:, :2], [np.asarray(h)[:, :2] for h in o["holes"]]) for p in planes for o in p["outline"]]
    if not parts:
        return MultiPolygon()
    merged = shapely.make_valid(shapely.union_all([shapely.make_valid(p) for p in parts]))
    return MultiPolygon([g for g in polygons(merged) if g.area > 0])


def georeference_metadata(georeference) -> dict:
    """CityJSON ``metadata`` entries of a model frame's georeference (None: none):
    ``referenceSystem`` (the OGC URI of a CRS with an EPSG code) and
    ``rooftops_georeference`` (method, CRS, heights, ``coordinates``: "crs" when the
    vertices are CRS coordinates, "model" when they are the model frame's, and the
    model frame's offset)."""
    if georeference is None:
        return {}
    from rooftops.core.georef import crs_uri

    g = georeference
    out = {}
    if g.crs:
        uri = crs_uri(g.pyproj_crs)
        if uri:
            out["referenceSystem"] = uri
    out["rooftops_georeference"] = {
        "method": g.method, "crs": g.crs, "vertical": g.vertical,
        "coordinates": "crs" if g.crs else "model",
        "model_offset": [float(v) for v in g.offset],  # model frame = CRS coordinates - model_offset
    }
    return out


def citymodel(roofs, name: str = "building", reference_system: str | None = None, gap: float = 0.0,
              georeference=None) -> dict:
    """CityJSON 2.0 model (a dict) of a :class:`rooftops.roofs.RoofPlanes`.

    ``gap``: outlines of neighbouring planes are closed up to this distance
    when the ground footprint is formed (their simplification leaves slivers).
    ``georeference``: the model frame's :class:`~rooftops.core.georef.Georeference`
    (None: unreferenced); with a CRS the vertices are CRS coordinates (model
    coordinates + offset, through ``transform.translate``) and
    ``referenceSystem`` its URI (see the module docstring).  ``reference_system``
    given explicitly overrides that URI.
    """
    from rooftops.roofs.planes import WALL

    pts = [np.asarray(o["outer"]) for p in roofs.planes for o in p["outline"]]
    pts += [o for rings in roofs.segment_outlines.values() for o, _ in rings]
    lo = np.min(np.concatenate(pts), axis=0) if pts else np.zeros(3)
    verts = _Vertices(CITYJSON_SCALE, np.floor(lo))
    boundaries, values, surfaces = [], [], []

    def add(poly_rings, surface) -> None:
        poly = verts.polygon(*poly_rings)
        if poly is not None:
            surfaces.append(surface)
            values.append(len(surfaces) - 1)
            boundaries.append(poly)

    for p in roofs.planes:
        attrs = {k: p[k] for k in PLANE_ATTRIBUTES if p[k] is not None}
        for o in p["outline"]:
            add((o["outer"], o["holes"]), {"type": "RoofSurface", **{f"rooftops_{k}": v for k, v in attrs.items()}})
    for s, rings in sorted(roofs.segment_outlines.items()):
        if roofs.segment_class[s] != WALL:
            continue
        for outer, holes in rings:
            add((outer, holes), {"type": "WallSurface", "rooftops_segment": int(s)})
    z0 = roofs.building["ground_height"]
    foot = footprint(roofs.planes)
    if gap > 0 and not foot.is_empty:
        foot = shapely.make_valid(foot.buffer(gap).buffer(-gap))
    def lift(ring):
        xy = np.asarray(ring.coords)[:-1]
        return np.c_[xy, np.full(len(xy), z0)]

    for g in polygons(foot):
        g = shapely.geometry.polygon.orient(g, sign=-1.0)  # faces down: clockwise seen from above
        add((lift(g.exterior), [lift(h) for h in g.interiors]), {"type": "GroundSurface"})

    b = roofs.building
    building_id = f"{name}"
    objects = {
        building_id: {
            "type": "Building",
            "attributes": {
                "roofType": b["roof_type_code"],
                "measuredHeight": round(b["ridge_height"] - b["ground_height"], 3),
                "rooftops_roof_type": b["roof_type"],
                "rooftops_roof_planes": b["roof_plane_count"],
                "rooftops_roof_area": round(b["roof_area"], 3),
            },
            "geometry": [{
                "type": "MultiSurface", "lod": "2.2", "boundaries": boundaries,
                "semantics": {"surfaces": surfaces, "values": values},
            }],
        }
    }
    if b["roof_type_code"] is None:
        del objects[building_id]["attributes"]["roofType"]
    children = []
    for o in roofs.objects:
        polys = []
        for s in o["segments"]:
            for outer, holes in roofs.segment_outlines.get(s, []):
                poly = verts.polygon(outer, holes)
                if poly is not None:
                    polys.append(poly)
        if not polys:
            continue
        oid = f"{building_id}-object-{o['id']}"
        children.append(oid)
        objects[oid] = {
            "type": "BuildingInstallation", "parents": [building_id],
            "attributes": {"rooftops_area": round(o["area"], 3), "rooftops_max_height": round(o["max_height"], 3)},
            "geometry": [{"type": "MultiSurface", "lod": "2.2", "boundaries": polys}],
        }
    if children:
        objects[building_id]["children"] = children
    # CRS coordinates = q * scale + (quantisation shift + the frame's offset)
    offset = georeference.offset if georeference is not None and georeference.crs else np.zeros(3)
    model = {
        "type": "CityJSON",
        "version": "2.0",
        "transform": {"scale": [CITYJSON_SCALE] * 3, "translate": [float(x) for x in verts.translate + offset]},
        "metadata": {"title": f"{name}: roof planes by rooftops {__version__}", **georeference_metadata(georeference)},
        "CityObjects": objects,
        "vertices": verts.array(),
    }
    if reference_system:
        model["metadata"]["referenceSystem"] = reference_system
    return model


