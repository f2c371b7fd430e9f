"""City models (CityGML, CityJSON, CityJSON Lines) as buildings of labelled planar polygons.

:func:`read_city_buildings` reads one building at a time from a CityGML file
(:mod:`rooftops.synth.citygml`, versions 1.0, 2.0 and 3.0, streamed) or a
CityJSON / CityJSON Lines file (:mod:`rooftops.synth.cityjson`, 3D BAG).
Every building becomes a :class:`CityBuilding`: its boundary polygons in a
local frame (``origin`` is the world position of the local zero), kinds
roof / wall / ground, and roof-plane ids: RoofSurface polygons that are
coplanar and share an edge form one roof plane (:func:`roof_planes`).

:func:`labelled_mesh` meshes a building densely and unevenly at a given edge
length, with per-face roof-plane and kind labels: ground truth for roof-plane
segmentation on real roof shapes.
"""

from __future__ import annotations

from typing import Iterator

import numpy as np

from rooftops.core.mesh import median_edge_length
from rooftops.synth.buildings import KINDS, BuildingMesh

# the polygon building shared by the CityGML and CityJSON readers lives in rooftops.synth.cityjson
# (where it began; rooftops.synth.citygml imports it from there, so that the modules form no cycle)
from rooftops.synth.cityjson import (  # noqa: F401  (re-exported)
    MIN_POLYGON_AREA,
    CityBuilding,
    CityModelError,
    local_polygons,
    roof_planes,
)
from rooftops.synth.polymesh import Polygon, mesh_polygons, polygon_area

__all__ = ["MIN_POLYGON_AREA", "MAX_FACES", "CityBuilding", "CityModelError", "BuildingSkipped", "local_polygons",
           "roof_planes", "city_model_format", "read_city_buildings", "estimate_faces", "labelled_mesh"]

#: default refusal limit of :func:`labelled_mesh` (estimated faces of one building)
MAX_FACES = 3_000_000


class BuildingSkipped(ValueError):
    """A building that :func:`labelled_mesh` does not mesh; the message is the reason."""


def city_model_format(path) -> str:
    """``"citygml"``, ``"cityjson"`` or ``"cityjsonl"`` by the file name, else by its first bytes."""
    from rooftops.core.errors import check_input_file

    path = check_input_file(path, CityModelError, "a CityGML, CityJSON or CityJSON Lines file")
    name = path.name.lower()
    if name.endswith((".gml", ".xml", ".citygml")):
        return "citygml"
    if name.endswith(".jsonl"):
        return "cityjsonl"
    if name.endswith(".json"):
        return "cityjson"
    with open(path, "rb") as fh:
        head = fh.read(4096).lstrip(b"\xef\xbb\xbf \t\r\n")
    if head.startswith(b"<"):
        return "citygml"
    if head.startswith(b"{"):
        first = head.split(b"\n", 1)[0]
        return "cityjsonl" if b'"CityJSONFeature"' in head and b'"CityObjects"' not in first else "cityjson"
    raise CityModelError(f"{path}: not a city model (expected CityGML XML, CityJSON or CityJSON Lines)")


def read_city_buildings(path, lod: str = "2") -> Iterator[CityBuilding]:
    """The buildings of a city model, one at a time.

    ``lod`` is the level of detail: ``"2"`` takes CityGML LoD2 geometry and,
    in CityJSON, a building's highest ``2.x`` (3D BAG: ``2.2``); ``"2.2"``
    asks for that exact CityJSON LoD.  Raises :class:`CityModelError` on a
    file that cannot be read (missing, not XML / JSON, not a city model).
    """
    fmt = city_model_format(path)
    if fmt == "citygml":
        from rooftops.synth.citygml import read_citygml

        yield from read_citygml(path, lod=lod)
    else:
        from rooftops.synth.cityjson import read_cityjson_buildings

        yield from read_cityjson_buildings(path, lod=lod)


#: median mesh edge / the point spacing :func:`mesh_polygons` is given (measured on
#: Fürth and Delft buildings at spacings 0.3 and 0.7 m: median 0.35, 10-90 % 0.29-0.42)
EDGE_PER_SPACING = 0.35
#: a mesh whose median edge misses the target by more than this factor is meshed again,
#: at a spacing scaled by sqrt(target / measured) (at most :data:`EDGE_RETRIES` times; the
#: closest mesh is kept): small
#: buildings' polygons come out coarser than :data:`EDGE_PER_SPACING` says (a 6 x 4 m
#: garage at a 0.25 m target had a 0.55 m median edge)
EDGE_TOLERANCE = 1.2
EDGE_RETRIES = 3


def estimate_faces(polygons: list, edge: float) -> int:
    """About how many faces :func:`labelled_mesh` makes of ``polygons`` at target edge ``edge`` (m).

    The expected count from the area (as :func:`rooftops.synth.buildings.edge_length_for`
    assumes): on the sample files at edges 0.5 and 1 m the meshes had 0.92x of it
    in the median, 1.2x at the 90th percentile and up to 1.56x (the uneven sizing).
    """
    area = sum(polygon_area(p) for p in polygons)
    # the inverse of rooftops.synth.buildings.edge_length_for
    return int(np.ceil(area * 4.7 / (np.sqrt(3) / 4 * edge**2)))


def labelled_mesh(building: CityBuilding, edge: float = 0.1, noise: float = 0.0, seed: int = 0,
                  max_faces: int = MAX_FACES) -> BuildingMesh:
    """A dense, unevenly triangulated mesh of a building with per-face labels.

    edge  : target median edge length (m) of the mesh; :func:`mesh_polygons` gets a
        point spacing of ``edge / EDGE_PER_SPACING`` (uneven: sizes vary per polygon),
        meshed again where the measured median edge misses it by over :data:`EDGE_TOLERANCE` x
    noise : standard deviation (m) of Gaussian vertex noise (``np.random.default_rng(seed)``)
    Labels: ``plane`` (roof-plane id, -1 off roofs), ``kind`` (index into :data:`KINDS`).
    Raises :class:`BuildingSkipped` on a building with no roof, or one whose mesh
    would have more than ``max_faces`` faces: refused before meshing when its
    area says so (:func:`estimate_faces`, the expected count), and after
    meshing when the mesh came out larger (so the peak memory stays within
    about 2.5x the cap's mesh, and no mesh over the cap is returned).
    """
    if not edge > 0:
        raise ValueError(f"edge {edge}: must be > 0")
    if not noise >= 0:
        raise ValueError(f"noise {noise}: must be >= 0")
    polys = building.polygons
    if building.n_planes == 0 or not any(p.kind == "roof" for p in polys):
        raise BuildingSkipped("no roof surface")
    spacing = edge / EDGE_PER_SPACING
    estimate = estimate_faces(polys, spacing)
    if estimate > max_faces:
        raise BuildingSkipped(f"about {estimate} faces (estimated) at edge {edge} m, over the cap of {max_faces}")
    polys = _separate_touching_rings(polys)
    if (bad := next((p for p in polys if _self_touching(p)), None)) is not None:
        # Triangle crashes (SIGSEGV) on the repeated vertex of a ring that touches itself
        raise BuildingSkipped(f"a {bad.kind} polygon's rings touch themselves (a repeated vertex)")
    best = None
    for _ in range(1 + EDGE_RETRIES):
        try:
            v, f, face_poly = mesh_polygons(polys, spacing, seed=seed, uneven=True, anchor_tolerance=2e-3)
        except Exception as exc:  # Triangle or shapely on a broken polygon of the source
            raise BuildingSkipped(f"meshing failed: {type(exc).__name__}: {exc}") from exc
        median = median_edge_length(v, f)
        miss = abs(np.log(median / edge))
        if best is None or miss < best[0]:
            best = (miss, v, f, face_poly)
        if miss <= np.log(EDGE_TOLERANCE) or len(f) > max_faces:
            break
        # small polygons (a garage's walls) come out coarser than the calibration says, and
        # the mesher answers a finer spacing more than in proportion: a damped step
        spacing *= np.sqrt(edge / median)
    _, v, f, face_poly = best
    if len(f) > max_faces:  # the uneven sizing makes up to ~1.6x the estimate (2.5x at the very worst)
        raise BuildingSkipped(f"{len(f)} faces at edge {edge} m, over the cap of {max_faces}")
    if noise > 0:
        v = v + np.random.default_rng(seed).normal(scale=noise, size=v.shape)
    plane = np.array([p.plane for p in polys])[face_poly]
    kind = np.array([KINDS.index(p.kind) for p in polys])[face_poly]
    size = float(np.max(v.max(axis=0)[:2] - v.min(axis=0)[:2]))
    return BuildingMesh(building.name, v, f, plane, kind, building.n_planes, size)


#: how far (m) a hole vertex on its polygon's outer ring (or another hole) is moved into the hole
HOLE_SHIFT = 0.01


def _ring_distance(points: np.ndarray, ring: np.ndarray) -> np.ndarray:
    """Distance of each point (n, 3) to a closed ring's edges."""
    a, b = ring, np.roll(ring, -1, axis=0)
    d = b - a
    t = np.clip(np.einsum("nmk,mk->nm", points[:, None] - a[None], d) / np.maximum((d * d).sum(axis=1), 1e-18), 0, 1)
    foot = a[None] + t[..., None] * d[None]
    return np.linalg.norm(points[:, None] - foot, axis=2).min(axis=1)


def _separate_touching_rings(polys: list) -> list:
    """Copies of the polygons whose hole vertices that touch the outer ring or another hole
    (valid in GML, as in a roof around a dormer at its eaves) are moved :data:`HOLE_SHIFT`
    into the hole: Triangle crashes on the repeated vertex.  Others are returned as they are."""
    out = []
    for p in polys:
        if not p.holes:
            out.append(p)
            continue
        rings = [np.asarray(p.outer, float)] + [np.asarray(h, float) for h in p.holes]
        holes, changed = [], False
        for k in range(1, len(rings)):
            h = rings[k].copy()
            d = np.min([_ring_distance(h, rings[j]) for j in range(len(rings)) if j != k], axis=0)
            near = d < HOLE_SHIFT
            if near.any():
                towards = h.mean(axis=0) - h[near]
                h[near] += HOLE_SHIFT * towards / np.maximum(np.linalg.norm(towards, axis=1, keepdims=True), 1e-12)
                changed = True
            holes.append(h)
        out.append(Polygon(p.outer, p.kind, p.outward, p.plane, holes) if changed else p)
    return out


def _self_touching(p, tolerance: float = 1e-6) -> bool:
    """Whether two vertices of a polygon's rings coincide (within ``tolerance`` m)."""
    pts = np.concatenate([np.asarray(p.outer, float)] + [np.asarray(h, float) for h in p.holes])
    key = np.round(pts / tolerance).astype(np.int64)
    return len(np.unique(key, axis=0)) < len(key)
