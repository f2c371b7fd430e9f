"""Parametric building models with exact roof-plane ground truth.

Each archetype is a footprint (counter-clockwise in plan) and the planar
polygons of its roof; walls are raised from the footprint up to the roof's
edge profile, and a ground apron surrounds the building (photogrammetric
meshes have ground, not a floor).  :func:`building_mesh` turns a model into a
dense, unevenly triangulated mesh with per-face labels.

Dimensions are in metres, z up, x east, y north.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rooftops.synth.polymesh import Polygon, mesh_polygons, polygon_area

KINDS = ("ground", "wall", "roof", "object")
ARCHETYPES = ("flat", "gable", "hip", "mansard", "cross_gable", "dormer", "chimney", "complex")


@dataclass(frozen=True)
class BuildingMesh:
    """vertices : (n, 3); faces : (m, 3)
    plane    : (m,) roof-plane id per face, -1 off roof planes
    kind     : (m,) index into :data:`KINDS`
    n_planes : number of roof planes
    size     : longest horizontal dimension of the building (m)
    """

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    plane: np.ndarray
    kind: np.ndarray
    n_planes: int
    size: float


def _v(*xyz):
    return np.array(xyz, dtype=float)


def _roof(points, plane):
    return Polygon(np.array(points, float), "roof", _v(0, 0, 1), plane)


def _walls_and_ground(footprint: np.ndarray, tops: list[Polygon], margin: float) -> list[Polygon]:
    """Walls from each footprint edge up to the tops' profile, and a ground apron."""
    anchors = np.concatenate([np.concatenate([p.outer] + list(p.holes)) for p in tops])
    out = []
    k = len(footprint)
    for i in range(k):
        a, b = footprint[i], footprint[(i + 1) % k]
        d = b - a
        length2 = d @ d
        t = (anchors[:, :2] - a) @ d / length2
        off = np.abs((anchors[:, 0] - a[0]) * d[1] - (anchors[:, 1] - a[1]) * d[0]) / np.sqrt(length2)
        on = (off < 1e-7) & (t > -1e-9) & (t < 1 + 1e-9)
        pts, tt = anchors[on], t[on]
        order = np.argsort(-tt, kind="stable")  # from b back to a
        pts, tt = pts[order], tt[order]
        keep = np.ones(len(pts), bool)
        keep[1:] = np.linalg.norm(pts[1:] - pts[:-1], axis=1) > 1e-9
        ring = [np.r_[a, 0.0], np.r_[b, 0.0]] + list(pts[keep])
        out.append(Polygon(np.array(ring), "wall", np.r_[d[1], -d[0], 0.0]))
    lo, hi = footprint.min(axis=0) - margin, footprint.max(axis=0) + margin
    apron = np.array([[lo[0], lo[1], 0], [hi[0], lo[1], 0], [hi[0], hi[1], 0], [lo[0], hi[1], 0]], float)
    out.append(Polygon(apron, "ground", _v(0, 0, 1), holes=[np.c_[footprint, np.zeros(k)]]))
    return out


def flat(L=18.0, W=12.0, H=7.0, parapet=0.8, thickness=0.35):
    """Flat roof behind a parapet: 1 roof plane."""
    fp = np.array([[0, 0], [L, 0], [L, W], [0, W]], float)
    t, hp = thickness, H + parapet
    outer = np.c_[fp, np.full(4, hp)]
    inner = np.array([[t, t], [L - t, t], [L - t, W - t], [t, W - t]])
    top = Polygon(outer, "wall", _v(0, 0, 1), holes=[np.c_[inner, np.full(4, hp)]])
    roof = _roof(np.c_[inner, np.full(4, H)], 0)
    polys = [roof, top]
    for i in range(4):  # inner parapet faces look into the roof
        a, b = inner[i], inner[(i + 1) % 4]
        d = b - a
        polys.append(Polygon(np.array([[*a, H], [*b, H], [*b, hp], [*a, hp]]), "wall", np.r_[-d[1], d[0], 0.0]))
    return fp, polys, 1


def gable(L=16.0, W=10.0, H=6.0, pitch=35.0):
    """Two roof planes meeting at a ridge along x."""
    hr = H + W / 2 * np.tan(np.radians(pitch))
    fp = np.array([[0, 0], [L, 0], [L, W], [0, W]], float)
    return fp, [
        _roof([[0, 0, H], [L, 0, H], [L, W / 2, hr], [0, W / 2, hr]], 0),
        _roof([[L, W, H], [0, W, H], [0, W / 2, hr], [L, W / 2, hr]], 1),
    ], 2


def hip(L=18.0, W=11.0, H=6.0, pitch=30.0):
    """Four roof planes: two trapezoids and two triangular hips."""
    h = W / 2
    hr = H + h * np.tan(np.radians(pitch))
    fp = np.array([[0, 0], [L, 0], [L, W], [0, W]], float)
    r0, r1 = _v(h, W / 2, hr), _v(L - h, W / 2, hr)
    c = [_v(0, 0, H), _v(L, 0, H), _v(L, W, H), _v(0, W, H)]
    return fp, [
        _roof([c[0], c[1], r1, r0], 0),
        _roof([c[1], c[2], r1], 1),
        _roof([c[2], c[3], r0, r1], 2),
        _roof([c[3], c[0], r0], 3),
    ], 4


def mansard(L=20.0, W=14.0, H=7.0, steep=70.0, shallow=20.0, lower_height=3.0):
    """Steep lower and shallow upper slope on every side: 8 roof planes."""
    d = lower_height / np.tan(np.radians(steep))
    h2 = H + lower_height
    c = [_v(0, 0, H), _v(L, 0, H), _v(L, W, H), _v(0, W, H)]
    i = [_v(d, d, h2), _v(L - d, d, h2), _v(L - d, W - d, h2), _v(d, W - d, h2)]
    wi = W - 2 * d
    hr = h2 + wi / 2 * np.tan(np.radians(shallow))
    r0, r1 = _v(d + wi / 2, W / 2, hr), _v(L - d - wi / 2, W / 2, hr)
    fp = np.array([[0, 0], [L, 0], [L, W], [0, W]], float)
    polys = [_roof([c[k], c[(k + 1) % 4], i[(k + 1) % 4], i[k]], k) for k in range(4)]
    polys += [
        _roof([i[0], i[1], r1, r0], 4),
        _roof([i[1], i[2], r1], 5),
        _roof([i[2], i[3], r0, r1], 6),
        _roof([i[3], i[0], r0], 7),
    ]
    return fp, polys, 8


def cross_gable(L=20.0, W=10.0, H=6.0, pitch=35.0, wing_width=7.0, wing_south=6.0, wing_north=4.0, wing_x=7.0):
    """A main gable crossed by a lower gable wing on each side, with valleys: 6 roof planes."""
    tp = np.tan(np.radians(pitch))
    hr = H + W / 2 * tp
    x0, x1 = wing_x, wing_x + wing_width
    xc = (x0 + x1) / 2
    hw = H + wing_width / 2 * tp
    yv = wing_width / 2  # where the wing ridge meets the main roof, from the eave
    ys, yn = -wing_south, W + wing_north
    fp = np.array([[0, 0], [x0, 0], [x0, ys], [x1, ys], [x1, 0], [L, 0], [L, W], [x1, W], [x1, yn], [x0, yn], [x0, W], [0, W]], float)
    polys = [
        _roof([[0, 0, H], [x0, 0, H], [xc, yv, hw], [x1, 0, H], [L, 0, H], [L, W / 2, hr], [0, W / 2, hr]], 0),
        _roof([[L, W, H], [x1, W, H], [xc, W - yv, hw], [x0, W, H], [0, W, H], [0, W / 2, hr], [L, W / 2, hr]], 1),
        _roof([[x0, ys, H], [x0, 0, H], [xc, yv, hw], [xc, ys, hw]], 2),
        _roof([[x1, 0, H], [x1, ys, H], [xc, ys, hw], [xc, yv, hw]], 3),
        _roof([[x1, yn, H], [x1, W, H], [xc, W - yv, hw], [xc, yn, hw]], 4),
        _roof([[x0, W, H], [x0, yn, H], [xc, yn, hw], [xc, W - yv, hw]], 5),
    ]
    return fp, polys, 6


def dormer(L=18.0, W=11.0, H=6.0, pitch=40.0, dormers=((3.5, 6.5), (11.0, 14.0)), front=1.5, eave=2.0, dormer_pitch=35.0):
    """A gable roof with two gable dormers on its south slope: 6 roof planes.

    ``dormers`` are the (x_start, x_end) of each dormer; ``front`` the
    distance of the dormer fronts from the eave (plan); ``eave`` the height of
    the dormer eaves above the main eave.
    """
    tp = np.tan(np.radians(pitch))
    hr = H + W / 2 * tp
    fp = np.array([[0, 0], [L, 0], [L, W], [0, W]], float)
    zm = lambda y: H + y * tp  # noqa: E731  main south plane
    he = H + eave
    ye = eave / tp
    holes, polys = [], []
    plane = 2
    for a, b in dormers:
        xc, w = (a + b) / 2, b - a
        hd = he + w / 2 * np.tan(np.radians(dormer_pitch))
        yr = (hd - H) / tp
        yf = front
        if not (yf < ye and yr < W / 2):
            raise ValueError("dormer does not fit on the roof slope")
        holes.append(np.array([[a, yf, zm(yf)], [b, yf, zm(yf)], [b, ye, he], [xc, yr, hd], [a, ye, he]]))
        polys += [
            _roof([[a, yf, he], [xc, yf, hd], [xc, yr, hd], [a, ye, he]], plane),
            _roof([[xc, yf, hd], [b, yf, he], [b, ye, he], [xc, yr, hd]], plane + 1),
            Polygon(np.array([[a, yf, zm(yf)], [b, yf, zm(yf)], [b, yf, he], [xc, yf, hd], [a, yf, he]]), "wall", _v(0, -1, 0)),
            Polygon(np.array([[a, yf, zm(yf)], [a, yf, he], [a, ye, he]]), "wall", _v(-1, 0, 0)),
            Polygon(np.array([[b, yf, zm(yf)], [b, ye, he], [b, yf, he]]), "wall", _v(1, 0, 0)),
        ]
        plane += 2
    south = Polygon(np.array([[0, 0, H], [L, 0, H], [L, W / 2, hr], [0, W / 2, hr]]), "roof", _v(0, 0, 1), 0, holes)
    north = _roof([[L, W, H], [0, W, H], [0, W / 2, hr], [L, W / 2, hr]], 1)
    return fp, [south, north] + polys, plane


def chimney(L=16.0, W=10.0, H=6.0, pitch=35.0, centre=(11.0, 2.8), size=(0.9, 0.9), top=10.2):
    """A gable roof with a chimney through its south slope: 2 roof planes, 1 roof object.

    ``centre`` (x, y) and ``size`` (along x, along y) of the chimney in plan,
    ``top`` the height of its cap.
    """
    tp = np.tan(np.radians(pitch))
    fp, (south, north), n = gable(L, W, H, pitch)
    zr = lambda y: H + y * tp  # noqa: E731  south plane
    (cx, cy), (a, b) = centre, size
    x0, x1, y0, y1 = cx - a / 2, cx + a / 2, cy - b / 2, cy + b / 2
    if not (0 < x0 and x1 < L and 0 < y0 and y1 < W / 2 and top > zr(y1)):
        raise ValueError("chimney does not fit on the south slope")
    base = np.array([[x0, y0, zr(y0)], [x1, y0, zr(y0)], [x1, y1, zr(y1)], [x0, y1, zr(y1)]])
    south = Polygon(south.outer, "roof", south.outward, 0, [base])
    cap = base.copy()
    cap[:, 2] = top
    polys = [south, north, Polygon(cap, "object", _v(0, 0, 1))]
    for i, out in enumerate((_v(0, -1, 0), _v(1, 0, 0), _v(0, 1, 0), _v(-1, 0, 0))):
        j = (i + 1) % 4
        polys.append(Polygon(np.array([base[i], base[j], cap[j], cap[i]]), "object", out))
    return fp, polys, n


def complex_roof(L=22.0, W=10.0, H=6.0, pitch=35.0, wing_width=7.0, wing_length=7.0):
    """An L-shaped house: a main roof hipped at its west end and gabled at the
    east, and a narrower (so lower-ridged) gable wing flush with the east end
    reaching south, with a valley: 5 roof planes.
    """
    tp = np.tan(np.radians(pitch))
    hr = H + W / 2 * tp
    x0 = L - wing_width
    if not (wing_width < W and x0 > W / 2):
        raise ValueError("the wing must be narrower than the main roof and clear of the hip")
    xc = (x0 + L) / 2
    hw = H + wing_width / 2 * tp
    yv = L - xc  # the valley's upper end, from the south eave
    ys = -wing_length
    fp = np.array([[0, 0], [x0, 0], [x0, ys], [L, ys], [L, W], [0, W]], float)
    polys = [
        _roof([[0, 0, H], [x0, 0, H], [xc, yv, hw], [L, 0, H], [L, W / 2, hr], [W / 2, W / 2, hr]], 0),
        _roof([[L, W, H], [0, W, H], [W / 2, W / 2, hr], [L, W / 2, hr]], 1),
        _roof([[0, W, H], [0, 0, H], [W / 2, W / 2, hr]], 2),
        _roof([[x0, ys, H], [x0, 0, H], [xc, yv, hw], [xc, ys, hw]], 3),
        _roof([[L, 0, H], [L, ys, H], [xc, ys, hw], [xc, yv, hw]], 4),
    ]
    return fp, polys, 5


_BUILDERS = {
    "flat": flat, "gable": gable, "hip": hip, "mansard": mansard, "cross_gable": cross_gable, "dormer": dormer,
    "chimney": chimney, "complex": complex_roof,
}


def building_polygons(archetype: str, margin: float = 3.0, **params):
    """All polygons of an archetype and its number of roof planes."""
    if archetype not in _BUILDERS:
        raise ValueError(f"unknown archetype {archetype!r} (known: {', '.join(ARCHETYPES)})")
    fp, tops, n_planes = _BUILDERS[archetype](**params)
    polys = tops + _walls_and_ground(fp, [p for p in tops if p.kind in ("roof", "wall") and p.outward[2] > 0], margin)
    # walls of dormers etc. are already in ``tops``; top-facing parapet rings too
    return polys, n_planes, float(np.max(fp.max(axis=0) - fp.min(axis=0)))


def building_mesh(
    archetype: str,
    target_faces: int = 50_000,
    seed: int = 0,
    noise: float = 0.0,
    uneven: bool = True,
    margin: float = 3.0,
    **params,
) -> BuildingMesh:
    """Mesh an archetype with about ``target_faces`` faces.

    noise : Gaussian vertex noise as a fraction of the building size (its
        longest horizontal dimension), e.g. 0.005 for 0.5 %.
    """
    polys, n_planes, size = building_polygons(archetype, margin=margin, **params)
    vertices, faces, face_poly = mesh_polygons(polys, edge_length_for(polys, target_faces), seed=seed, uneven=uneven)
    if noise > 0:
        rng = np.random.default_rng(seed + 7919)
        vertices = vertices + rng.normal(scale=noise * size, size=vertices.shape)
    plane = np.array([p.plane for p in polys])[face_poly]
    kind = np.array([KINDS.index(p.kind) for p in polys])[face_poly]
    return BuildingMesh(archetype, vertices, faces, plane, kind, n_planes, size)


def edge_length_for(polys: list[Polygon], target_faces: int) -> float:
    """Boundary spacing that gives about ``target_faces`` faces over the polygons."""
    area = sum(polygon_area(p) for p in polys)
    # equilateral triangles of side h have area sqrt(3)/4 h^2; Triangle's quality
    # meshes come out ~4x smaller than the bound, uneven sizing adds more
    return float(np.sqrt(area / target_faces / (np.sqrt(3) / 4) * 4.7))
