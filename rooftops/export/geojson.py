"""GeoJSON of the roof-plane outlines (RFC 7946)."""

from __future__ import annotations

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
