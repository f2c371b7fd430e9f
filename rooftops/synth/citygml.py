"""Streaming CityGML reader (1.0, 2.0, 3.0): LoD2 buildings as labelled polygons.

:func:`read_citygml` parses the file with :func:`xml.etree.ElementTree.iterparse`
and yields one :class:`rooftops.synth.citymodel.CityBuilding` per
``bldg:Building`` as soon as its end tag is read; every element is dropped
from the tree once it is read (city-sized files stay in constant memory).

Per building (its ``bldg:BuildingPart``\\ s, and ``bldg:BuildingInstallation``\\ s
with boundary surfaces, are merged into it):

- the polygons of its LoD2 boundary surfaces (``bldg:boundedBy`` in 1.0/2.0,
  ``core:boundary`` in 3.0) under ``lod2MultiSurface`` (or any ``lod2*``
  geometry property of the surface), with the kind of the surface:
  :data:`SURFACE_KINDS`.  ClosureSurfaces are virtual (they close a solid
  across an opening such as a passage or an open hall) and interior surfaces
  (CeilingSurface, FloorSurface, InteriorWallSurface: LoD4) are not seen from
  outside, so both are dropped; OuterCeilingSurface and OuterFloorSurface
  are real, visible non-roof surfaces and become walls;
- rings from ``gml:posList``, a run of ``gml:pos`` or ``gml:coordinates``
  (3D only), exterior and interior rings (GML 2 outer/innerBoundaryIs too);
- ``xlink:href`` references (``#id`` or ``id``) to geometry defined elsewhere
  in the same building are resolved; ``gml:OrientableSurface`` with
  ``orientation="-"`` reverses its base surface;
- the CRS name (``srsName`` of the building's geometry, else the model's
  ``gml:Envelope``).

Rings in CityGML face outwards (counter-clockwise seen from outside), as in
CityJSON.  The reader checks it per building on the signed volume of all its
polygons (a closed shell facing outwards has a positive volume) and reverses
every ring of a building whose volume is negative; a RoofSurface polygon that
still faces clearly down afterwards (unit normal z < -0.1) is reversed on its
own.  The three German sample files (Fürth 1.0, Berlin 1.0, TUM 3.0) need
neither: every building encloses a positive volume, every GroundSurface faces
down and every roof up, except one near-vertical Berlin "roof" triangle
(normal z -0.002), kept as the source has it.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Iterator

import numpy as np

from rooftops.synth.cityjson import CityBuilding, CityModelError, local_polygons

#: CityGML boundary surface (local name) -> polygon kind; the others (ClosureSurface,
#: CeilingSurface, FloorSurface, InteriorWallSurface, ...) are dropped
SURFACE_KINDS = {
    "RoofSurface": "roof",
    "WallSurface": "wall",
    "GroundSurface": "ground",
    "OuterCeilingSurface": "wall",
    "OuterFloorSurface": "wall",
}
DROPPED_SURFACES = ("ClosureSurface", "CeilingSurface", "FloorSurface", "InteriorWallSurface")

_XLINK_HREF = "{http://www.w3.org/1999/xlink}href"
_GML_IDS = ("{http://www.opengis.net/gml}id", "{http://www.opengis.net/gml/3.2}id")
_SURFACE_ELEMENTS = ("Polygon", "Triangle", "Rectangle")


def _local(tag) -> str:
    return tag.rpartition("}")[2] if isinstance(tag, str) else ""


def _gml_id(el) -> str | None:
    for key in _GML_IDS:
        if key in el.attrib:
            return el.attrib[key]
    return None


def read_citygml(path, lod: str = "2") -> Iterator[CityBuilding]:
    """:class:`CityBuilding` per ``Building`` of a CityGML file, streamed.

    ``lod``: the level of detail of the boundary surfaces' geometry (``"2"``:
    ``lod2MultiSurface``; a sub-level such as ``"2.2"`` counts as its integer part).
    Raises :class:`CityModelError` on a file that is not XML or not CityGML.
    """
    path = Path(path)
    level = str(lod).split(".")[0]
    stack: list = []
    open_buildings = 0
    default_crs = None
    root = None
    count = 0
    try:
        for event, el in ET.iterparse(path, events=("start", "end")):
            if event == "start":
                if root is None:
                    root = el
                stack.append(el)
                if _local(el.tag) == "Building":
                    open_buildings += 1
                continue
            stack.pop()
            name = _local(el.tag)
            if name == "Building":
                open_buildings -= 1
                if open_buildings == 0:
                    count += 1
                    yield _building(el, level, default_crs, path)
            elif open_buildings == 0 and name == "Envelope" and default_crs is None:
                default_crs = el.get("srsName")
            if open_buildings == 0 and stack:
                stack[-1].remove(el)  # read: drop it (and its subtree) from the tree
    except ET.ParseError as exc:
        raise CityModelError(f"{path}: not a well-formed XML file: {exc}") from exc
    if count == 0 and (root is None or _local(root.tag) != "CityModel" or "citygml" not in root.tag.lower()):
        # a wrapper (a WFS FeatureCollection, say) is fine as long as it holds buildings
        raise CityModelError(f"{path}: not CityGML (the root element is {root.tag if root is not None else None!r}, "
                             "expected a CityGML CityModel, and no Building in it)")


def _building(el, level: str, default_crs, path) -> CityBuilding:
    ids = {}
    for e in el.iter():
        i = _gml_id(e)
        if i is not None:
            ids.setdefault(i, e)
    crs = next((e.get("srsName") for e in el.iter() if e.get("srsName")), None) or default_crs
    seen: set = set()
    surfaces = []  # (world rings, kind)
    prefix = f"lod{level}"
    for surface in el.iter():
        name = _local(surface.tag)
        if name not in SURFACE_KINDS:
            continue
        kind = SURFACE_KINDS[name]
        for geom in surface:
            if not _local(geom.tag).startswith(prefix):
                continue
            for poly, flip, dim in _polygons(geom, ids, False, 3, 0):
                if id(poly) in seen:
                    continue
                seen.add(id(poly))
                try:
                    rings = _rings(poly, dim)
                except ValueError:  # unreadable numbers: the polygon is dropped
                    rings = []
                if rings:
                    surfaces.append(([r[::-1] for r in rings] if flip else rings, kind))
    _orient(surfaces)
    polys, n_planes, origin = local_polygons(surfaces)
    return CityBuilding(_gml_id(el) or f"building_{id(el)}", polys, n_planes, np.asarray(origin, float), crs, str(path))


def _polygons(el, ids: dict, flip: bool, dim: int, depth: int):
    """(surface element, reversed?, srsDimension) of every polygon under ``el``, references resolved."""
    if depth > 64:
        return
    if (el.get("srsDimension") or "").strip().isdigit():
        dim = int(el.get("srsDimension"))
    href = el.get(_XLINK_HREF)
    if href is not None:
        target = ids.get(href.strip().lstrip("#"))
        if target is not None:
            yield from _polygons(target, ids, flip, dim, depth + 1)
        return
    name = _local(el.tag)
    if name in _SURFACE_ELEMENTS:
        yield el, flip, dim
        return
    if name == "OrientableSurface" and el.get("orientation", "+").strip() == "-":
        flip = not flip
    for child in el:
        yield from _polygons(child, ids, flip, dim, depth + 1)


def _rings(poly, dim: int) -> list:
    """World rings (n, 3) of a surface element, the exterior first; [] if it has none usable."""
    if poly.get("srsDimension"):
        dim = int(poly.get("srsDimension"))
    rings = []
    for boundary in poly:
        name = _local(boundary.tag)
        if name not in ("exterior", "interior", "outerBoundaryIs", "innerBoundaryIs"):
            continue
        ring = next((r for r in boundary if _local(r.tag) == "LinearRing"), None)
        if ring is None:
            continue
        coords = _coordinates(ring, dim)
        if coords is None or len(coords) < 3:
            if name in ("exterior", "outerBoundaryIs"):
                return []
            continue
        if name in ("exterior", "outerBoundaryIs"):
            rings.insert(0, coords)
        else:
            rings.append(coords)
    return rings


def _coordinates(ring, dim: int):
    """(n, 3) of a LinearRing (posList, pos run or GML 2 coordinates); None when not 3D."""
    values = []
    for child in ring:
        name = _local(child.tag)
        text = (child.text or "").strip()
        d = int(child.get("srsDimension") or dim)
        if name == "posList":
            values.append((np.array(text.split(), float), d))
        elif name == "pos":
            values.append((np.array(text.split(), float), len(text.split())))
        elif name == "coordinates":
            pts = [p.split(",") for p in text.split()]
            values.append((np.array(pts, float).ravel(), len(pts[0]) if pts else 3))
    if not values or any(d != 3 for _, d in values):
        return None
    flat = np.concatenate([v for v, _ in values])
    if len(flat) % 3:
        return None
    return flat.reshape(-1, 3)


def signed_volume(surfaces: list) -> float:
    """Volume (m³) enclosed by the outer rings, positive when they face outwards."""
    if not surfaces:
        return 0.0
    centre = np.concatenate([rings[0] for rings, _ in surfaces]).mean(axis=0)
    volume = 0.0  # divergence theorem: V = 1/3 sum of (a point of the face) . (its vector area)
    for rings, _ in surfaces:
        r = rings[0] - centre
        volume += r[0] @ (0.5 * np.cross(r, np.roll(r, -1, axis=0)).sum(axis=0)) / 3
    return float(volume)


def _orient(surfaces: list) -> None:
    """Reverse every ring of a building whose polygons enclose a negative volume (inward-facing),
    then any roof polygon that still faces clearly down."""
    if not surfaces:
        return
    volume = signed_volume(surfaces)
    if volume < 0:
        for k, (rings, kind) in enumerate(surfaces):
            surfaces[k] = ([r[::-1] for r in rings], kind)
    for k, (rings, kind) in enumerate(surfaces):
        if kind == "roof" and _normal_z(rings[0]) < -0.1 * _area(rings[0]):
            surfaces[k] = ([r[::-1] for r in rings], kind)


def _area(ring: np.ndarray) -> float:
    """Area of a planar ring (the length of its vector area)."""
    r = ring - ring.mean(axis=0)
    return float(np.linalg.norm(0.5 * np.cross(r, np.roll(r, -1, axis=0)).sum(axis=0)))


def _normal_z(ring: np.ndarray) -> float:
    """z of the (unnormalised) Newell normal of a ring."""
    x, y = ring[:, 0] - ring[:, 0].mean(), ring[:, 1] - ring[:, 1].mean()
    return float(np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y) / 2)
