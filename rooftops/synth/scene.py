"""Scenes of the synthetic datasets: buildings, roof clutter, trees, cars, ground.

A :class:`SceneSpec` says what stands where (archetypes, their parameters,
positions, rotations, clutter); :func:`random_scene` draws one from a seed;
:func:`build_scene` turns it into a :class:`Scene`, a triangle mesh whose
faces carry the building id, surface kind, roof-plane id and material —
the ground truth of every dataset.

Buildings come from :mod:`rooftops.synth.buildings` (dimensions in metres,
pitches 15–55°), optionally with eave and verge overhangs; chimneys, water
tanks and antennas stand on their roof planes (each cuts a hole in the
plane); trees and cars stand on the ground.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import shapely

from rooftops.synth.buildings import ARCHETYPES, building_polygons
from rooftops.synth.polymesh import Polygon, mesh_polygons, newell_normal
from rooftops.synth.texture import MATERIALS

#: per-face surface kinds of a scene (indices stored in the PLY); the first four are those of buildings.py
SCENE_KINDS = ("ground", "wall", "roof", "object", "tree", "car")

#: parameter ranges (uniform) of each archetype when drawn at random: (low, high)
PARAMETER_RANGES = {
    "flat": {"L": (10, 40), "W": (8, 25), "H": (4, 15), "parapet": (0.5, 1.2)},
    "gable": {"L": (9, 24), "W": (7, 13), "H": (3, 9), "pitch": (15, 55)},
    "hip": {"L": (12, 26), "W": (8, 13), "H": (3, 9), "pitch": (18, 45)},
    "mansard": {"L": (14, 30), "W": (10, 16), "H": (4, 10), "steep": (60, 75), "shallow": (15, 30), "lower_height": (2, 3.5)},
    "cross_gable": {"L": (16, 26), "W": (8, 11), "H": (3, 8), "pitch": (25, 45), "wing_width": (5, 7.5),
                    "wing_south": (3, 7), "wing_north": (2, 6)},
    "dormer": {"L": (14, 22), "W": (9, 12), "H": (3, 7), "pitch": (38, 50)},
    "chimney": {"L": (9, 20), "W": (7, 12), "H": (3, 8), "pitch": (25, 50)},
    "complex": {"L": (18, 28), "W": (8, 12), "H": (3, 8), "pitch": (25, 45), "wing_width": (5, 7.5), "wing_length": (4, 9)},
}
#: draws of an archetype's parameters before giving up on a valid combination
MAX_DRAWS = 50
#: width of the road along the south of the buildings (m)
ROAD_WIDTH = 5.0
#: edge length of the ground's triangles (m)
GROUND_EDGE = 12.0
#: trees: trunk radius (m), crown icosphere subdivisions and radial jitter (fraction)
TRUNK_RADIUS = 0.2
CROWN_SUBDIVISIONS = 2
CROWN_JITTER = 0.18


@dataclass(frozen=True)
class Clutter:
    """A box standing on a roof plane (chimney, water tank, antenna).

    kind     : "chimney", "tank" or "antenna"
    plane    : index of the roof plane it stands on
    at       : (u, v) position in the plane's footprint, 0..1 of its bounding box
    size     : (sx, sy) plan size (m); height : above the highest point of its base (m)
    """

    kind: str
    plane: int
    at: tuple
    size: tuple
    height: float


@dataclass(frozen=True)
class BuildingSpec:
    archetype: str
    params: dict = field(default_factory=dict)
    position: tuple = (0.0, 0.0)
    rotation_deg: float = 0.0
    overhang: float = 0.0
    clutter: tuple = ()


@dataclass(frozen=True)
class SceneSpec:
    """What stands where; ``margin`` (m) around the buildings holds the road,
    trees and cars, and the ground reaches ``ground_extent`` (m) beyond them
    (the obliques see far)."""

    buildings: tuple
    trees: int = 0
    cars: int = 0
    margin: float = 12.0
    seed: int = 0
    ground_extent: float = 150.0


@dataclass
class Scene:
    """Triangle mesh of a scene with per-face ground truth.

    vertices (n, 3), faces (m, 3); building (m,) id (-1 off buildings);
    kind (m,) index into :data:`SCENE_KINDS`; plane (m,) roof-plane id,
    unique in the scene (-1 off roof planes); material (m,) index into
    :data:`rooftops.synth.texture.MATERIALS`; planes_per_building (b,);
    footprints: per building its plan polygon (k, 2).
    """

    vertices: np.ndarray
    faces: np.ndarray
    building: np.ndarray
    kind: np.ndarray
    plane: np.ndarray
    material: np.ndarray
    planes_per_building: list
    footprints: list
    spec: SceneSpec

    @property
    def bounds(self) -> np.ndarray:
        return np.stack([self.vertices.min(axis=0), self.vertices.max(axis=0)])


def draw_params(archetype: str, rng: np.random.Generator) -> dict:
    """Random valid parameters of an archetype (ranges of :data:`PARAMETER_RANGES`)."""
    ranges = PARAMETER_RANGES[archetype]
    for _ in range(MAX_DRAWS):
        params = {k: round(float(rng.uniform(lo, hi)), 2) for k, (lo, hi) in ranges.items()}
        if archetype == "hip" and params["L"] <= params["W"]:
            continue
        if archetype == "cross_gable":
            params["wing_x"] = round(float(rng.uniform(0.25, 0.55)) * (params["L"] - params["wing_width"]), 2)
        if archetype == "dormer":
            L = params["L"]
            params["dormers"] = ((round(0.2 * L, 2), round(0.36 * L, 2)), (round(0.6 * L, 2), round(0.76 * L, 2)))
        if archetype == "chimney":
            L, W = params["L"], params["W"]
            params["centre"] = (round(float(rng.uniform(0.2, 0.8)) * L, 2), round(float(rng.uniform(0.2, 0.35)) * W, 2))
            params["top"] = round(params["H"] + W / 2 * np.tan(np.radians(params["pitch"])) + float(rng.uniform(0.4, 1.0)), 2)
        try:
            building_polygons(archetype, **params)
        except ValueError:
            continue
        return params
    raise ValueError(f"no valid parameters for {archetype!r} in {MAX_DRAWS} draws")


def random_scene(archetypes, seed: int = 0, trees: int = 4, cars: int = 2, spacing: float = 8.0, overhang=(0.0, 0.6),
                 clutter: bool = True) -> SceneSpec:
    """A street of buildings (one per archetype, west to east) with random parameters.

    ``overhang`` (low, high) range of the eave/verge overhang (m); ``clutter``
    adds a chimney to sloped roofs and a tank and an antenna to flat ones,
    each with probability one half.
    """
    rng = np.random.default_rng(seed)
    specs, x = [], 0.0
    for a in archetypes:
        if a not in ARCHETYPES:
            raise ValueError(f"unknown archetype {a!r} (known: {', '.join(ARCHETYPES)})")
        params = draw_params(a, rng)
        rotation = float(rng.choice([0.0, 90.0, 180.0, 270.0]) + rng.uniform(-8, 8))
        oh = 0.0 if a == "flat" else round(float(rng.uniform(*overhang)), 2)
        items = []
        if clutter and rng.uniform() < 0.5:
            if a == "flat":
                items.append(Clutter("tank", 0, (float(rng.uniform(0.2, 0.8)), float(rng.uniform(0.2, 0.8))), (2.2, 2.2), 1.8))
                items.append(Clutter("antenna", 0, (float(rng.uniform(0.2, 0.8)), float(rng.uniform(0.2, 0.8))), (0.12, 0.12), 2.5))
            elif a not in ("chimney", "dormer"):
                items.append(Clutter("chimney", 0, (float(rng.uniform(0.25, 0.75)), float(rng.uniform(0.3, 0.7))), (0.7, 0.7), 1.2))
        polys, _, size = building_polygons(a, margin=0.0, **params)
        half = 0.5 * size
        specs.append(BuildingSpec(a, params, (x + half, 0.0), rotation, oh, tuple(items)))
        x += size + spacing
    return SceneSpec(tuple(specs), trees, cars, seed=seed)


# --- geometry ---------------------------------------------------------------------------------


def _rotate(points: np.ndarray, angle_deg: float, centre: np.ndarray, offset: np.ndarray) -> np.ndarray:
    a = np.radians(angle_deg)
    R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return (points - centre) @ R.T + offset


def _plane_z(poly: Polygon, xy: np.ndarray) -> np.ndarray:
    """Heights (k,) of points (k, 2) on a roof polygon's plane."""
    n = newell_normal(poly.outer)
    p0 = poly.outer[0]
    return p0[2] - ((xy[:, 0] - p0[0]) * n[0] + (xy[:, 1] - p0[1]) * n[1]) / n[2]


def apply_overhang(polys: list[Polygon], footprint: np.ndarray, overhang: float) -> None:
    """Move roof-polygon vertices on the footprint's outline ``overhang`` metres outwards, within their planes."""
    if overhang <= 0:
        return
    fp = footprint
    edges = np.roll(fp, -1, axis=0) - fp
    length = np.linalg.norm(edges, axis=1)
    outward = np.stack([edges[:, 1], -edges[:, 0]], axis=1) / length[:, None]  # footprint is counter-clockwise
    for poly in polys:
        if poly.kind != "roof":
            continue
        n = newell_normal(poly.outer)
        xy = poly.outer[:, :2]
        t = np.einsum("pkd,kd->pk", xy[:, None, :] - fp[None], edges) / length**2
        foot = fp[None] + t[..., None] * edges[None]
        on = (np.linalg.norm(xy[:, None, :] - foot, axis=2) < 1e-7) & (t > -1e-9) & (t < 1 + 1e-9)
        shift = overhang * (on[..., None] * outward[None]).sum(axis=1)
        moved = poly.outer.copy()
        moved[:, :2] += shift
        moved[:, 2] -= (shift[:, 0] * n[0] + shift[:, 1] * n[1]) / n[2]
        poly.outer = moved


def roof_box(poly: Polygon, at, size, height: float, material_lid: str) -> tuple[list, list]:
    """A box standing on a roof polygon: cuts a hole into it; returns (polygons, materials)."""
    xy = poly.outer[:, :2]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    shape = shapely.Polygon(xy)
    centre = lo + np.asarray(at) * (hi - lo)
    half = 0.5 * np.asarray(size)
    corners = centre + np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * half
    if not shape.buffer(-0.3).contains(shapely.Polygon(corners)):
        return [], []
    z = _plane_z(poly, corners)
    base = np.c_[corners, z]
    cap = np.c_[corners, np.full(4, z.max() + height)]
    poly.holes.append(base)
    polys = [Polygon(cap, "object", np.array([0.0, 0.0, 1.0]))]
    for i, d in enumerate(((0, -1), (1, 0), (0, 1), (-1, 0))):
        j = (i + 1) % 4
        polys.append(Polygon(np.array([base[i], base[j], cap[j], cap[i]]), "object", np.array([d[0], d[1], 0.0])))
    return polys, [material_lid] * 5


def _prism(base: np.ndarray, z0: float, z1: float, kind: str) -> list[Polygon]:
    """Walls and top of a vertical prism over a counter-clockwise ring (k, 2)."""
    k = len(base)
    out = [Polygon(np.c_[base, np.full(k, z1)], kind, np.array([0.0, 0.0, 1.0]))]
    for i in range(k):
        a, b = base[i], base[(i + 1) % k]
        d = b - a
        out.append(Polygon(np.array([[*a, z0], [*b, z0], [*b, z1], [*a, z1]]), kind, np.array([d[1], -d[0], 0.0])))
    return out


def _tree(centre: np.ndarray, height: float, radius: float, rng: np.random.Generator) -> list[Polygon]:
    """A trunk and a lumpy crown: an icosphere (subdivided twice) with random radial
    jitter, so that no part of it is planar (low-poly crowns would be "roof planes")."""
    import trimesh

    ang = np.linspace(0, 2 * np.pi, 5)[:-1]
    trunk = centre + TRUNK_RADIUS * np.c_[np.cos(ang), np.sin(ang)]
    out = _prism(trunk, 0.0, 0.45 * height, "tree")[1:]
    sphere = trimesh.creation.icosphere(subdivisions=CROWN_SUBDIVISIONS)
    v = sphere.vertices * (1.0 + rng.uniform(-CROWN_JITTER, CROWN_JITTER, size=(len(sphere.vertices), 1)))
    half = 0.5 * (height - 0.3 * height)
    v = v * [radius, radius, half] + np.r_[centre, 0.3 * height + half]
    for f in sphere.faces:
        tri = v[f]
        out.append(Polygon(tri, "tree", tri.mean(axis=0) - np.r_[centre, 0.3 * height + half]))
    return out


def _ring3(ring) -> np.ndarray:
    """A shapely ring as (k, 3) points at z = 0, not closed."""
    xy = np.asarray(ring.coords)[:-1]
    return np.c_[xy, np.zeros(len(xy))]


def build_scene(spec: SceneSpec, edge_length: float = 1.0) -> Scene:
    """Mesh a scene (triangles about ``edge_length`` metres) with per-face ground truth."""
    rng = np.random.default_rng(spec.seed + 104729)
    polys: list[Polygon] = []
    materials: list[str] = []
    owner: list[int] = []
    plane_ids: list[int] = []
    footprints, counts = [], []
    plane_base = 0
    for b, bs in enumerate(spec.buildings):
        bpolys, n_planes, _ = building_polygons(bs.archetype, margin=0.0, **bs.params)
        ground = next(p for p in bpolys if p.kind == "ground")
        footprint = ground.holes[0][:, :2]
        bpolys = [p for p in bpolys if p.kind != "ground"]
        apply_overhang(bpolys, footprint, bs.overhang)
        roofs = sorted((p for p in bpolys if p.kind == "roof"), key=lambda p: p.plane)
        extra, extra_mat = [], []
        for c in bs.clutter:
            if c.plane >= len(roofs):
                continue
            lid = "metal" if c.kind in ("tank", "antenna") else "plaster"
            ps, ms = roof_box(roofs[c.plane], c.at, c.size, c.height, lid)
            extra += ps
            extra_mat += ms
        centre = np.r_[footprint.mean(axis=0), 0.0]
        offset = np.r_[bs.position, 0.0]
        for p in bpolys + extra:
            p.outer = _rotate(p.outer, bs.rotation_deg, centre, offset)
            p.holes = [_rotate(h, bs.rotation_deg, centre, offset) for h in p.holes]
            p.outward = _rotate(np.asarray(p.outward, float)[None], bs.rotation_deg, np.zeros(3), np.zeros(3))[0]
        for p in bpolys:
            flat_roof = p.kind == "roof" and abs(newell_normal(p.outer)[2]) > np.cos(np.radians(5))
            materials.append({"roof": "roof_flat" if flat_roof else "roof_tiles", "wall": "plaster"}.get(p.kind, "metal"))
        polys += bpolys + extra
        materials += extra_mat
        owner += [b] * (len(bpolys) + len(extra))
        plane_ids += [p.plane + plane_base if p.plane >= 0 else -1 for p in bpolys] + [-1] * len(extra)
        plane_base += n_planes
        counts.append(n_planes)
        footprints.append(_rotate(np.c_[footprint, np.zeros(len(footprint))], bs.rotation_deg, centre, offset)[:, :2])

    # ground: a road along the south of the buildings, lawn around them (holes under
    # the buildings), fields beyond reaching ground_extent
    allxy = np.concatenate(footprints) if footprints else np.zeros((1, 2))
    lo, hi = allxy.min(axis=0) - spec.margin, allxy.max(axis=0) + spec.margin
    far_lo, far_hi = lo - spec.ground_extent, hi + spec.ground_extent
    road = np.array([[far_lo[0], lo[1]], [far_hi[0], lo[1]], [far_hi[0], lo[1] + ROAD_WIDTH], [far_lo[0], lo[1] + ROAD_WIDTH]])
    lawn = np.array([[lo[0], lo[1] + ROAD_WIDTH], [hi[0], lo[1] + ROAD_WIDTH], [hi[0], hi[1]], [lo[0], hi[1]]])
    field_ring = np.array([[far_lo[0], far_lo[1]], [far_hi[0], far_lo[1]], [far_hi[0], far_hi[1]], [far_lo[0], far_hi[1]]])
    holes = [np.c_[f, np.zeros(len(f))] for f in footprints if shapely.Polygon(lawn).contains(shapely.Polygon(f))]
    outside = shapely.Polygon(field_ring).difference(shapely.union_all([shapely.Polygon(road), shapely.Polygon(lawn)]))
    up = np.array([0.0, 0.0, 1.0])
    ground = [Polygon(np.c_[road, np.zeros(4)], "ground", up), Polygon(np.c_[lawn, np.zeros(4)], "ground", up, holes=holes)]
    ground_mat = ["asphalt", "grass"]
    for g in getattr(outside, "geoms", [outside]):
        ground.append(Polygon(_ring3(g.exterior), "ground", up, holes=[_ring3(h) for h in g.interiors]))
        ground_mat.append("grass")

    taken = shapely.unary_union([shapely.Polygon(f).buffer(1.5) for f in footprints]) if footprints else shapely.Polygon()
    lawn_inner = shapely.Polygon(lawn).buffer(-3.0)
    for _ in range(spec.trees):
        for _ in range(MAX_DRAWS):
            c = rng.uniform(lo + 3.0, hi - 3.0)
            r = float(rng.uniform(1.5, 3.0))
            if lawn_inner.contains(shapely.Point(c)) and not taken.intersects(shapely.Point(c).buffer(r)):
                tree = _tree(c, float(rng.uniform(5.0, 11.0)), r, rng)
                polys += tree
                materials += ["tree"] * len(tree)
                owner += [-1] * len(tree)
                plane_ids += [-1] * len(tree)
                taken = taken.union(shapely.Point(c).buffer(r))
                break
    for i in range(spec.cars):
        x = float(rng.uniform(lo[0] + 4.0, hi[0] - 4.0))
        a = np.array([[x - 2.2, lo[1] + 1.5], [x + 2.2, lo[1] + 1.5], [x + 2.2, lo[1] + 3.3], [x - 2.2, lo[1] + 3.3]])
        car = _prism(a, 0.0, 1.5, "car")
        polys += car
        materials += ["car"] * len(car)
        owner += [-1] * len(car)
        plane_ids += [-1] * len(car)

    vertices, faces, face_poly = mesh_polygons(polys, edge_length, seed=spec.seed, uneven=False)
    # the ground coarsely (it is flat; its texture comes from the renderer), joined at its edges
    gv, gf, gp = mesh_polygons(ground, max(edge_length, GROUND_EDGE), seed=spec.seed, uneven=False)
    polys += ground
    materials += ground_mat
    owner += [-1] * len(ground)
    plane_ids += [-1] * len(ground)
    faces = np.concatenate([faces, gf + len(vertices)])
    vertices = np.concatenate([vertices, gv])
    face_poly = np.concatenate([face_poly, gp + len(polys) - len(ground)])
    kind = np.array([SCENE_KINDS.index(p.kind) for p in polys])[face_poly]
    return Scene(
        vertices, faces, np.array(owner)[face_poly], kind, np.array(plane_ids)[face_poly],
        np.array([MATERIALS.index(m) for m in materials])[face_poly], counts, footprints, spec,
    )


def scene_from_dict(data: dict, seed: int, config, where: str = "scene") -> SceneSpec:
    """A :class:`SceneSpec` from a scene file's mapping.

    Either ``archetypes: [gable, hip, ...]`` (a street, parameters drawn from
    the seed) or ``buildings: [{archetype, params, position, rotation_deg,
    overhang, clutter: [{kind, plane, at, size, height}]}, ...]`` (missing
    ``params`` are drawn).  ``config`` is the :class:`rooftops.config.SceneConfig`.
    """
    if not isinstance(data, dict) or ("archetypes" in data) == ("buildings" in data):
        raise ValueError(f"{where}: give exactly one of 'archetypes' (a list of names) and 'buildings' (a list of mappings)")
    overhang = (0.0, config.max_overhang)
    if "archetypes" in data:
        names = data["archetypes"]
        if not isinstance(names, list) or not names:
            raise ValueError(f"{where}: 'archetypes' must be a non-empty list")
        return random_scene(names, seed, config.trees, config.cars, config.spacing, overhang, config.clutter)
    rng = np.random.default_rng(seed)
    specs = []
    for i, b in enumerate(data["buildings"] or []):
        at = f"{where}: buildings[{i}]"
        if not isinstance(b, dict) or b.get("archetype") not in ARCHETYPES:
            raise ValueError(f"{at}: needs an 'archetype', one of {', '.join(ARCHETYPES)}")
        unknown = set(b) - {"archetype", "params", "position", "rotation_deg", "overhang", "clutter"}
        if unknown:
            raise ValueError(f"{at}: unknown key(s) {', '.join(sorted(unknown))}")
        params = b.get("params") or draw_params(b["archetype"], rng)
        try:
            building_polygons(b["archetype"], **params)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{at}: bad params ({exc})") from None
        clutter = []
        for j, c in enumerate(b.get("clutter") or []):
            try:
                clutter.append(Clutter(str(c["kind"]), int(c.get("plane", 0)), tuple(c["at"]), tuple(c["size"]), float(c["height"])))
            except (KeyError, TypeError, ValueError):
                raise ValueError(f"{at}.clutter[{j}]: needs kind, at [u, v], size [sx, sy], height (and plane)") from None
        specs.append(BuildingSpec(b["archetype"], params, tuple(float(x) for x in b.get("position", (0.0, 0.0))),
                                  float(b.get("rotation_deg", 0.0)), float(b.get("overhang", 0.0)), tuple(clutter)))
    if not specs:
        raise ValueError(f"{where}: 'buildings' is empty")
    return SceneSpec(tuple(specs), config.trees, config.cars, seed=seed)
