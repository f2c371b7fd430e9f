"""Dense, unevenly triangulated meshes of planar polygon models.

A building model is a list of planar 3D polygons (outer ring plus holes) with
labels.  Every polygon edge is split at a common spacing (and at every polygon
vertex that lies on it, so T-junctions match), each polygon is triangulated
in its plane with Shewchuk's Triangle (quality mesh, no extra points on its
boundary), and the pieces are welded into one connected mesh whose faces
carry the index of the polygon they lie in: exact per-face plane labels.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Polygon:
    """A planar polygon.

    outer   : (n, 3) ring, not closed (first vertex not repeated)
    holes   : list of (k, 3) rings
    kind    : "roof", "wall", "ground" or "object"
    plane   : roof-plane id (>= 0) for roof faces, -1 otherwise
    outward : (3,) the side the faces must face (the ring is flipped to match)
    """

    outer: np.ndarray
    kind: str
    outward: np.ndarray
    plane: int = -1
    holes: list = field(default_factory=list)


def newell_normal(ring: np.ndarray) -> np.ndarray:
    """Unit normal (3,) of a planar ring by Newell's method."""
    nxt = np.roll(ring, -1, axis=0)
    n = np.array(
        [
            np.sum((ring[:, 1] - nxt[:, 1]) * (ring[:, 2] + nxt[:, 2])),
            np.sum((ring[:, 2] - nxt[:, 2]) * (ring[:, 0] + nxt[:, 0])),
            np.sum((ring[:, 0] - nxt[:, 0]) * (ring[:, 1] + nxt[:, 1])),
        ]
    )
    return n / np.linalg.norm(n)


def plane_axes(ring: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Orthonormal in-plane axes (u along the ring's longest edge, v = n x u)."""
    edges = np.roll(ring, -1, axis=0) - ring
    u = edges[np.argmax(np.linalg.norm(edges, axis=1))]
    u = u - (u @ normal) * normal
    u /= np.linalg.norm(u)
    return u, np.cross(normal, u)


def polygon_area(p: Polygon) -> float:
    """Area of a planar polygon with holes (m²)."""
    import shapely

    u, v = plane_axes(p.outer, newell_normal(p.outer))

    def to2(ring):
        return np.c_[(ring - p.outer[0]) @ u, (ring - p.outer[0]) @ v]

    return shapely.Polygon(to2(p.outer), [to2(h) for h in p.holes]).area


def clean_ring(ring: np.ndarray, tolerance: float = 1e-9) -> np.ndarray:
    """Drop repeated consecutive vertices (and a repeated closing vertex)."""
    ring = np.asarray(ring, float)
    keep = np.linalg.norm(ring - np.roll(ring, 1, axis=0), axis=1) > tolerance
    return ring[keep] if keep.any() else ring[:1]


def _split_ring(ring: np.ndarray, anchors: np.ndarray, spacing: float, tolerance: float) -> np.ndarray:
    """Points along a closed ring: its vertices, anchors on its edges, and even splits."""
    out = []
    for i in range(len(ring)):
        p, q = ring[i], ring[(i + 1) % len(ring)]
        d = q - p
        length = np.linalg.norm(d)
        t = (anchors - p) @ d / length**2
        foot = p + np.clip(t, 0, 1)[:, None] * d
        eps = tolerance / length
        on = (np.linalg.norm(anchors - foot, axis=1) < tolerance) & (t > eps) & (t < 1 - eps)
        o = np.argsort(t[on], kind="stable")
        breaks = [p] + list(anchors[on][o]) + [q]
        breaks = [b for k, b in enumerate(breaks) if k == 0 or np.linalg.norm(b - breaks[k - 1]) > tolerance]
        pts = []
        for pa, pb in zip(breaks[:-1], breaks[1:]):
            # canonical direction so both polygons sharing the piece split it identically
            flip = tuple(pb) < tuple(pa)
            s, e = (pb, pa) if flip else (pa, pb)
            n = max(1, int(np.ceil(np.linalg.norm(e - s) / spacing)))
            inner = s + np.outer(np.arange(1, n) / n, e - s)
            if flip:
                inner = inner[::-1]
            pts.append(pa)
            pts.extend(inner)
        out.extend(pts)
    return np.array(out)


def mesh_polygons(
    polygons: list[Polygon], edge_length: float, seed: int = 0, uneven: bool = True, anchor_tolerance: float = 1e-7
):
    """Triangulate planar polygons into one welded mesh.

    Returns vertices (n, 3), faces (m, 3) and face_polygon (m,) — the index of
    the polygon each face lies in.  ``uneven`` varies the triangle size from
    polygon to polygon (x0.4 to x2.5 in area) and adds a denser cluster of
    points in each large polygon, as real meshes are unevenly tessellated.
    ``anchor_tolerance`` is how close a polygon vertex must lie to another
    polygon's edge to split it there (real data needs millimetres).
    """
    import shapely
    import triangle

    rng = np.random.default_rng(seed)
    anchors = np.concatenate([np.concatenate([p.outer] + list(p.holes)) for p in polygons])
    all_v, all_f, all_p = [], [], []
    offset = 0
    for index, poly in enumerate(polygons):
        outer = np.asarray(poly.outer, float)
        normal = newell_normal(outer)
        if normal @ np.asarray(poly.outward, float) < 0:
            outer, normal = outer[::-1], -normal
        u, v = plane_axes(outer, normal)
        origin = outer[0]
        rings3 = [_split_ring(outer, anchors, edge_length, anchor_tolerance)]
        rings3 += [_split_ring(np.asarray(h, float), anchors, edge_length, anchor_tolerance) for h in poly.holes]
        pts3 = np.concatenate(rings3)
        pts2 = np.stack([(pts3 - origin) @ u, (pts3 - origin) @ v], axis=1)
        segments, start = [], 0
        for r in rings3:
            k = np.arange(len(r))
            segments.append(np.stack([start + k, start + (k + 1) % len(r)], axis=1))
            start += len(r)
        shape = shapely.Polygon(pts2[: len(rings3[0])], [pts2[s[0, 0] : s[-1, 0] + 1] for s in segments[1:]])
        hole_points = [np.array(shapely.Polygon(pts2[s[0, 0] : s[-1, 0] + 1]).representative_point().coords[0]) for s in segments[1:]]
        factor = float(np.exp(rng.uniform(np.log(0.4), np.log(2.5)))) if uneven else 1.0
        max_area = factor * np.sqrt(3) / 4 * edge_length**2
        extra = np.empty((0, 2))
        if uneven and shape.area > 40 * max_area:
            # a cluster of points at 4x density in a random disc
            minx, miny, maxx, maxy = shape.bounds
            centre = np.array(shape.representative_point().coords[0])
            radius = 0.35 * np.sqrt(shape.area)
            n = int(4 * np.pi * radius**2 / max_area / 2)
            cand = centre + radius * np.sqrt(rng.uniform(size=(n, 1))) * _unit_circle(rng.uniform(0, 2 * np.pi, n))
            inside = shapely.contains_xy(shape.buffer(-0.6 * edge_length), cand[:, 0], cand[:, 1])
            extra = cand[inside]
        data = {"vertices": np.concatenate([pts2, extra]), "segments": np.concatenate(segments)}
        if hole_points:
            data["holes"] = np.array(hole_points)
        t = triangle.triangulate(data, f"pYq28a{max_area:.10f}Q")
        v2, tris = t["vertices"], t["triangles"]
        v3 = origin + v2[:, :1] * u + v2[:, 1:] * v
        v3[: len(pts3)] = pts3  # exact boundary coordinates, so neighbours weld
        d1, d2 = v2[tris[:, 1]] - v2[tris[:, 0]], v2[tris[:, 2]] - v2[tris[:, 0]]
        ccw = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] > 0
        tris = np.where(ccw[:, None], tris, tris[:, ::-1])
        all_v.append(v3)
        all_f.append(tris + offset)
        all_p.append(np.full(len(tris), index))
        offset += len(v3)
    vertices = np.concatenate(all_v)
    faces = np.concatenate(all_f)
    from rooftops.core.mesh import unique_rows

    first, inv = unique_rows(np.round(vertices / max(anchor_tolerance, 1e-7)).astype(np.int64))
    return vertices[first], inv[faces], np.concatenate(all_p)


def _unit_circle(angles: np.ndarray) -> np.ndarray:
    return np.stack([np.cos(angles), np.sin(angles)], axis=1)
