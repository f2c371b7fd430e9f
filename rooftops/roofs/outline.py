"""Outlines of labelled face sets: boundary loops and planar polygons with holes.

The outline of a roof plane is the boundary of its faces — the edges whose
face across is in another plane, missing, or non-manifold — chained into
closed loops, projected into the plane, combined into polygons with holes
(even-odd nesting), simplified, and lifted back to 3D exactly onto the plane.
"""

from __future__ import annotations

import numba
import numpy as np
import shapely
from shapely.geometry import MultiPolygon, Polygon

from rooftops.core.topology import Topology


def boundary_half_edges(faces: np.ndarray, face_label: np.ndarray, topo: Topology):
    """Directed boundary edges of every label's face set.

    faces (m, 3), face_label (m,) ints (faces with label < 0 are skipped).
    Returns label (b,), start vertex (b,), end vertex (b,): the edges of a
    face whose neighbour across is missing or carries another label, in the
    face's winding order.
    """
    return _boundary_half_edges(np.ascontiguousarray(faces, dtype=np.int64),
                                np.ascontiguousarray(face_label, dtype=np.int64), topo.neighbour)


@numba.njit(cache=True, nogil=True)
def _boundary_half_edges(faces, face_label, neighbour):
    """The half-edges of :func:`boundary_half_edges`, face by face, slot by slot."""
    m = len(faces)
    label = np.empty(3 * m, dtype=np.int64)
    start = np.empty(3 * m, dtype=np.int64)
    end = np.empty(3 * m, dtype=np.int64)
    i = 0
    for f in range(m):
        if face_label[f] >= 0:
            for k in range(3):
                g = neighbour[f, k]
                if g < 0 or face_label[g] != face_label[f]:
                    label[i] = face_label[f]
                    start[i] = faces[f, (k + 1) % 3]
                    end[i] = faces[f, (k + 2) % 3]
                    i += 1
    return label[:i].copy(), start[:i].copy(), end[:i].copy()


def boundary_loops(faces: np.ndarray, face_label: np.ndarray, topo: Topology) -> dict[int, list[np.ndarray]]:
    """Closed boundary loops per label: {label: [vertex indices (L,), ...]}.

    Loops follow the faces' winding.  At pinch vertices (two loops touching)
    an unused outgoing edge is taken; chains that do not close (inconsistent
    winding, non-manifold edges) are dropped.  The walk visits each boundary
    edge once, so its cost is that of the boundaries, not of the mesh.
    """
    label, start, end = boundary_half_edges(faces, face_label, topo)
    order = np.lexsort((start, label))
    label, start, end = label[order], start[order], end[order]
    n = len(label)
    key_l, key_s = label.tolist(), start.tolist()
    nxt = {}
    for i in range(n):
        nxt.setdefault((key_l[i], key_s[i]), []).append(i)
    used = np.zeros(n, dtype=bool)
    end_l = end.tolist()
    out: dict[int, list[np.ndarray]] = {}
    for i in range(n):
        if used[i]:
            continue
        lab = key_l[i]
        loop = [i]
        used[i] = True
        closed = False
        cur = i
        while True:
            v = end_l[cur]
            if v == key_s[i]:
                closed = True
                break
            cands = [j for j in nxt.get((lab, v), ()) if not used[j]]
            if not cands:
                break
            cur = cands[0]
            used[cur] = True
            loop.append(cur)
        if closed and len(loop) >= 3:
            out.setdefault(int(lab), []).append(start[loop])
    return out


def plane_basis(normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (3,), (3,) spanning the plane, with e1 x e2 = normal."""
    normal = normal / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(normal[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(helper, normal)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(normal, e1)


def polygons(geom) -> list[Polygon]:
    """The polygons of any shapely geometry, nested collections flattened (``make_valid`` of a
    self-touching loop returns a GeometryCollection of a MultiPolygon and the lines where it
    touches itself)."""
    if isinstance(geom, Polygon):
        return [] if geom.is_empty else [geom]
    return [p for g in getattr(geom, "geoms", ()) for p in polygons(g)]


def loops_to_polygon(loops_xy: list[np.ndarray], tolerance: float, min_area: float, min_hole_area: float,
                     keep_largest: bool = True) -> MultiPolygon:
    """Polygons with holes from closed 2D loops (L, 2), by even-odd nesting.

    Self-touching or self-intersecting loops are repaired (``make_valid``);
    the result is simplified with ``tolerance`` (topology preserved), parts
    smaller than ``min_area`` (but the largest, with ``keep_largest``: a plane
    speckled into small pieces keeps an outline) and holes smaller than
    ``min_hole_area`` are dropped, and rings are oriented outer
    counter-clockwise, holes clockwise.
    """
    rings = [MultiPolygon(polygons(ring)) for ring in shapely.make_valid([Polygon(xy) for xy in loops_xy])]
    # even-odd: the symmetric difference of all loops, pairwise in a balanced tree (one
    # region growing loop by loop costs the square of the loop count: the speckle holes of
    # a noisy roof are hundreds)
    while len(rings) > 1:
        rings = list(shapely.symmetric_difference(rings[0:-1:2], rings[1::2])) + rings[len(rings) - len(rings) % 2:]
    region = rings[0] if rings else None
    if region is None or region.is_empty:
        return MultiPolygon()
    region = shapely.make_valid(region).simplify(tolerance, preserve_topology=True)
    found = polygons(region)
    kept = [g for g in found if g.area >= min_area] or (sorted(found, key=lambda g: -g.area)[:1] if keep_largest else [])
    return MultiPolygon([shapely.geometry.polygon.orient(
        Polygon(g.exterior, [h for h in g.interiors if Polygon(h).area >= min_hole_area]), sign=1.0) for g in kept])


def plane_outline(loops_xyz: list[np.ndarray], normal: np.ndarray, point: np.ndarray, tolerance: float, min_area: float,
                  keep_largest: bool = True):
    """3D outline of a plane from its boundary loops (L, 3).

    normal (3,) the plane's unit normal, point (3,) a point on it.  Returns a
    list of polygons, each ``(outer (k, 3), [hole (h, 3), ...])``, rings
    closed implicitly (first vertex not repeated), lying exactly on the
    plane, outer rings counter-clockwise seen from the normal's side; and
    the polygons' area in the plane.
    """
    e1, e2 = plane_basis(normal)
    loops_xy = [np.stack([(xyz - point) @ e1, (xyz - point) @ e2], axis=1) for xyz in loops_xyz]
    shape = loops_to_polygon(loops_xy, tolerance, min_area, tolerance**2, keep_largest)

    def lift(ring) -> np.ndarray:
        xy = np.asarray(ring.coords)[:-1]
        return point + xy[:, :1] * e1 + xy[:, 1:2] * e2

    return [(lift(p.exterior), [lift(h) for h in p.interiors]) for p in shape.geoms], float(shape.area)
