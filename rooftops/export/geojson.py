"""GeoJSON of the roof-plane outlines (RFC 7946).

- :func:`roof_features`: the outlines in the model frame's (x, y);
- :func:`wgs84_features`: the same in WGS84 longitude, latitude (RFC 7946), through a
  function from model points to latitude, longitude, height (a
  :class:`~rooftops.core.georef.Georeference`'s ``to_wgs84`` for a model in a CRS,
  :func:`rooftops.core.geodesy.enu_to_wgs84` about an origin for a synthetic
  dataset's ENU frame);
- :func:`roof_geojson`: what ``rooftops segment`` writes: ``roofs.geojson`` in WGS84
  when the model has a CRS (and ``roofs_local.geojson`` in the model frame), else
  ``roofs.geojson`` in the model frame, marked so by a ``rooftops_frame`` member
  (:func:`local_frame`).
"""

from __future__ import annotations

import json

import numpy as np
import shapely
from shapely.geometry import Polygon

from rooftops.export.cityjson import PLANE_ATTRIBUTES


def roof_features(planes: list, building: dict, name: str = "building") -> dict:
    """GeoJSON FeatureCollection of roof-plane outlines in (x, y), exterior rings counter-clockwise.

    planes   : the roof-plane records of ``roofs.json`` (``RoofPlanes.planes``)
    building : the building record (its ``roof_type`` goes into every feature)
    """
    features = []
    for p in planes:
        polys = []
        for o in p["outline"]:
            outer = np.asarray(o["outer"])[:, :2]
            g = shapely.geometry.polygon.orient(Polygon(outer, [np.asarray(h)[:, :2] for h in o["holes"]]), sign=1.0)
            polys.append([_ring(g.exterior)] + [_ring(h) for h in g.interiors])
        if not polys:
            continue
        geometry = {"type": "Polygon", "coordinates": polys[0]} if len(polys) == 1 else {"type": "MultiPolygon", "coordinates": polys}
        props = {k: p[k] for k in PLANE_ATTRIBUTES}
        props.update(building=name, roof_type=building["roof_type"], normal=p["normal"])
        features.append({"type": "Feature", "id": p["id"], "geometry": geometry, "properties": props})
    return {"type": "FeatureCollection", "name": f"{name} roof planes", "features": features}


def _ring(ring) -> list:
    return [[round(x, 4), round(y, 4)] for x, y in np.asarray(ring.coords)]


#: decimals of the WGS84 longitudes and latitudes (1e-8 degrees: about 1 mm)
LONLAT_DECIMALS = 8


def local_frame(georeference) -> dict:
    """The ``rooftops_frame`` member of a GeoJSON in model coordinates: what they are (not WGS84)."""
    if georeference is None:
        return {"frame": "local", "wgs84": False, "units": "mesh units (metres assumed)",
                "note": "model coordinates of an unreferenced mesh, not WGS84 longitude/latitude"}
    g = georeference
    out = {"frame": "model", "wgs84": False, "units": "m" if g.metric else "arbitrary", "method": g.method}
    if g.crs:
        out.update(crs=g.crs, offset=[float(v) for v in g.offset],
                   note=f"model coordinates: {g.crs} coordinates minus offset, not WGS84 longitude/latitude")
    else:
        out["note"] = "model coordinates of unknown position and heading, not WGS84 longitude/latitude"
    return out


def wgs84_features(collection: dict, planes: dict, to_lla, frame: dict | None = None) -> dict:
    """A copy of a model-frame GeoJSON FeatureCollection in WGS84 longitude, latitude (RFC 7946).

    collection : a FeatureCollection of :func:`roof_features` (model x, y)
    planes     : {feature id: plane record} whose plane (normal . x = offset) gives each
                 outline point its height (``min_height`` for a vertical plane)
    to_lla     : model points (k, 3) -> latitude, longitude (degrees), height (k, 3)
    frame      : optional ``rooftops_frame`` member (where the coordinates came from)

    The rings keep their orientation (right-hand rule) for a frame whose x and y
    map to increasing longitude and latitude (east, north: ENU and projected CRSs).
    All outline points go through ``to_lla`` at once.
    """
    out = json.loads(json.dumps(collection))
    out.pop("rooftops_frame", None)  # the model frame's, no longer true
    rings, where = [], []  # every ring's model points (k, 3), and its place in the copy
    for f in out["features"]:
        p = planes[f["id"]]
        n, d = np.asarray(p["normal"], float), float(p["offset"])
        geom = f["geometry"]
        polys = [geom["coordinates"]] if geom["type"] == "Polygon" else geom["coordinates"]
        for poly in polys:
            for k, ring in enumerate(poly):
                xy = np.asarray(ring, dtype=np.float64).reshape(-1, 2)
                z = (d - xy @ n[:2]) / n[2] if abs(n[2]) > 1e-6 else np.full(len(xy), float(p["min_height"]))
                rings.append(np.c_[xy, z])
                where.append((poly, k))
    if rings:
        lla = np.asarray(to_lla(np.concatenate(rings)), dtype=np.float64).reshape(-1, 3)
        lonlat = np.round(lla[:, [1, 0]], LONLAT_DECIMALS)
        bounds = np.cumsum([0] + [len(r) for r in rings])
        for (poly, k), a, b in zip(where, bounds[:-1], bounds[1:]):
            poly[k] = lonlat[a:b].tolist()
    out["name"] = collection.get("name", "roof planes") + " (WGS84)"
    if frame is not None:
        out["rooftops_frame"] = frame
    return out


def roof_geojson(planes: list, building: dict, name: str, georeference) -> tuple[dict, dict | None]:
    """``roofs.geojson`` and ``roofs_local.geojson`` (None when not written) of one building's roof planes.

    With a CRS (``georeference.crs``) the first is in WGS84 longitude, latitude
    (RFC 7946) and the second the model frame's; without, the first is in the
    model frame, with a ``rooftops_frame`` member saying so (:func:`local_frame`).
    """
    local = roof_features(planes, building, name)
    local["rooftops_frame"] = local_frame(georeference)
    if georeference is None or not georeference.crs:
        return local, None
    g = georeference
    geo = wgs84_features(local, {p["id"]: p for p in planes}, g.to_wgs84,
                         frame={"frame": "WGS84", "from": g.crs, "method": g.method})
    return geo, local
