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

import functools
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


#: edge length of the ground's triangles where the terrain is not level (m), unless the spec says otherwise
TERRAIN_EDGE = 2.5
#: a building's walls reach this far below the lowest terrain under its footprint (m): no gap where the
#: ground's triangles cut a corner below the exact surface
BASE_SINK = 0.05
#: sheds: footprint area (m²) range and the archetypes drawn for them
SHED_AREA = (10.0, 20.0)
SHED_ARCHETYPES = ("gable", "flat")
#: village plots: setback of a house from its road's edge and the least gap between buildings (m)
SETBACK = (4.0, 9.0)
PLOT_GAP = 4.0
#: village: tree crowns keep this far from roads, and this far from buildings (m): closer, a crown and a
#: roof make one raised component in ``rooftops tiles`` (its 1 m gap on a 0.5 m raster)
TREE_CLEARANCE = 1.0
TREE_HOUSE_CLEARANCE = 3.0


@dataclass(frozen=True)
class Terrain:
    """The height of the ground, z = h(x, y) (m): a plane of ``slope_deg``
    rising towards ``slope_azimuth_deg`` (clockwise from north), plus banks
    and mounds.

    banks  : (x, y, nx, ny, height, width) per embankment: a straight bank
             through (x, y) that rises by ``height`` over the horizontal run
             ``width`` in the direction (nx, ny) (unit): a terrace edge between
             two levels
    mounds : (x, y, height, radius) per mound: a cosine bump
    Level ground (the default) is h = 0 everywhere, the ground of every street.
    """

    slope_deg: float = 0.0
    slope_azimuth_deg: float = 0.0
    banks: tuple = ()
    mounds: tuple = ()

    @property
    def flat(self) -> bool:
        return self.slope_deg == 0 and not self.banks and not self.mounds

    def height(self, xy) -> np.ndarray:
        """Heights (k,) of plan points (k, 2)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        az = np.radians(self.slope_azimuth_deg)
        z = np.tan(np.radians(self.slope_deg)) * (xy[:, 0] * np.sin(az) + xy[:, 1] * np.cos(az))
        for x, y, nx, ny, height, width in self.banks:
            d = (xy[:, 0] - x) * nx + (xy[:, 1] - y) * ny
            z = z + height * np.clip(d / width + 0.5, 0.0, 1.0)
        for x, y, height, radius in self.mounds:
            r = np.hypot(xy[:, 0] - x, xy[:, 1] - y)
            z = z + height * 0.5 * (1.0 + np.cos(np.pi * np.minimum(r / radius, 1.0)))
        return z

    def lowest(self, ring: np.ndarray, step: float = 0.5) -> float:
        """The lowest height over a plan polygon (k, 2): its outline sampled every ``step`` m and its inside on a grid."""
        ring = np.asarray(ring, dtype=np.float64)
        pts = [ring]
        for a, b in zip(ring, np.roll(ring, -1, axis=0)):
            n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
            pts.append(a + np.outer(np.arange(n) / n, b - a))
        lo, hi = ring.min(axis=0), ring.max(axis=0)
        gx, gy = np.meshgrid(np.arange(lo[0], hi[0], step), np.arange(lo[1], hi[1], step))
        inside = shapely.contains_xy(shapely.Polygon(ring), gx.ravel(), gy.ravel())
        pts.append(np.c_[gx.ravel(), gy.ravel()][inside])
        return float(self.height(np.concatenate(pts)).min())

    def bank_zone(self, pad: float = 0.0):
        """Shapely geometry of the banks' slopes (each ``pad`` m wider on both sides) over a large area."""
        zones = []
        for x, y, nx, ny, height, width in self.banks:
            t = np.array([-ny, nx]) * 1e4
            c = np.array([x, y])
            zones.append(shapely.LineString([c - t, c + t]).buffer(0.5 * width + pad, cap_style="flat"))
        zones += [shapely.Point(x, y).buffer(radius + pad) for x, y, _, radius in self.mounds]
        return shapely.union_all(zones) if zones else shapely.Polygon()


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
    (the obliques see far).

    The rest is empty in a street (:func:`random_scene`: level ground, one road
    along the south, ``trees`` and ``cars`` placed at random) and set by a
    village (:func:`village_scene`): ``terrain`` (:class:`Terrain`, the ground's
    height), ``roads`` ((x0, y0, x1, y1, width) centre lines across the ground),
    ``tree_list`` ((x, y, height, crown radius) per tree), ``car_list``
    ((x, y, heading_deg) per car) and ``ground_edge`` (edge length (m) of the
    ground's triangles where the terrain is not level; 0: :data:`TERRAIN_EDGE`).
    """

    buildings: tuple
    trees: int = 0
    cars: int = 0
    margin: float = 12.0
    seed: int = 0
    ground_extent: float = 150.0
    terrain: Terrain = field(default_factory=lambda: Terrain())
    roads: tuple = ()
    tree_list: tuple = ()
    car_list: tuple = ()
    ground_edge: float = 0.0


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


#: a plain RGB colour per material (the first of each palette of rooftops.synth.texture; trees and grass
#: their mean), for vertex colours of a scene mesh without rendering: :func:`scene_colours`
MATERIAL_RGB = {
    "roof_tiles": (158, 71, 46), "roof_flat": (117, 115, 110), "plaster": (219, 209, 189), "asphalt": (51, 51, 54),
    "grass": (66, 102, 36), "tree": (43, 66, 26), "car": (184, 20, 15), "metal": (153, 158, 163),
}


def scene_colours(scene: Scene) -> np.ndarray:
    """(n, 3) uint8 vertex colours of a scene mesh from its faces' materials (:data:`MATERIAL_RGB`),
    as a reconstruction's vertex colours would roughly be; a vertex shared by faces of several
    materials takes the material of the last of them (ground faces come last)."""
    table = np.array([MATERIAL_RGB[m] for m in MATERIALS], dtype=np.uint8)
    colours = np.zeros((len(scene.vertices), 3), dtype=np.uint8)
    colours[scene.faces.reshape(-1)] = table[np.repeat(scene.material, 3)]
    return colours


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


def _shed_params(archetype: str, rng: np.random.Generator) -> dict:
    """Parameters of a shed: a small gable or flat-roofed building of :data:`SHED_AREA` m² footprint."""
    for _ in range(MAX_DRAWS):
        L, W = float(rng.uniform(3.5, 6.0)), float(rng.uniform(2.6, 4.0))
        if SHED_AREA[0] <= L * W <= SHED_AREA[1]:
            break
    L, W = round(L, 2), round(W, 2)
    if archetype == "flat":
        return {"L": L, "W": W, "H": round(float(rng.uniform(2.3, 2.9)), 2), "parapet": round(float(rng.uniform(0.15, 0.3)), 2),
                "thickness": 0.2}
    return {"L": L, "W": W, "H": round(float(rng.uniform(2.1, 2.6)), 2), "pitch": round(float(rng.uniform(20, 35)), 2)}


def _placed_footprint(archetype: str, params: dict, position, rotation_deg: float) -> np.ndarray:
    """(k, 2) plan footprint of a building as :func:`build_scene` places it."""
    polys, _, _ = building_polygons(archetype, margin=0.0, **params)
    fp = next(p for p in polys if p.kind == "ground").holes[0][:, :2]
    centre = np.r_[fp.mean(axis=0), 0.0]
    return _rotate(np.c_[fp, np.zeros(len(fp))], rotation_deg, centre, np.r_[position, 0.0])[:, :2]


def village_scene(archetypes, seed: int = 0, size: float = 350.0, buildings: int = 22, sheds: int = 5, roads: int = 2,
                  trees: int = 120, tree_groups: int = 8, cars: int = 6, slope_deg: float = 0.0,
                  slope_azimuth_deg: float = 0.0, embankments: int = 0, embankment_height: float = 3.0,
                  embankment_width: float = 4.0, mounds: int = 0, mound_height: float = 4.0, mound_radius: float = 15.0,
                  overhang=(0.0, 0.6), clutter: bool = True, ground_edge: float = TERRAIN_EDGE,
                  ground_extent: float = 150.0) -> SceneSpec:
    """A village of ``size`` x ``size`` metres centred on the origin, drawn from the seed.

    Terrain (:class:`Terrain`): a plane of ``slope_deg`` rising towards
    ``slope_azimuth_deg``; ``embankments`` parallel banks across the village
    (``embankment_height`` over the run ``embankment_width``: terraces), and
    ``mounds`` cosine bumps.  ``roads`` (6 m wide) cross it, alternately
    east-west and north-south (a few degrees off), the second pair of each
    direction offset by 0.28 ``size`` (then 0.14).  ``buildings`` houses of
    ``archetypes`` (taken in turn; parameters, rotation, overhang and clutter as
    :func:`random_scene` draws them) stand on plots along the roads, their
    fronts :data:`SETBACK` m from the road's edge, at least :data:`PLOT_GAP`
    apart and off the banks and mounds; ``sheds`` small buildings
    (:data:`SHED_AREA` m²) stand behind houses.  ``trees`` trees: a share
    ``tree_groups`` / (``tree_groups`` + 4) of them in ``tree_groups`` groups
    (copses of 8-16 m radius), the rest scattered; ``cars`` on the roads.
    Fewer houses, sheds or trees than asked are placed when the plots run out.
    """
    rng = np.random.default_rng([int(seed), 0x5EED1A6E])
    names = list(archetypes)
    for a in names:
        if a not in ARCHETYPES:
            raise ValueError(f"unknown archetype {a!r} (known: {', '.join(ARCHETYPES)})")
    half = 0.5 * size
    reach = half + ground_extent + 50.0
    # terrain: parallel banks (terraces), mounds
    bank_angle = float(rng.uniform(0, 2 * np.pi))
    n = np.array([np.cos(bank_angle), np.sin(bank_angle)])
    banks = []
    for k in range(embankments):
        off = ((k + 0.5) / embankments - 0.5) * 0.6 * size + float(rng.uniform(-0.05, 0.05)) * size
        banks.append((*(off * n).round(3).tolist(), *n.round(6).tolist(), float(embankment_height), float(embankment_width)))
    terrain = Terrain(float(slope_deg), float(slope_azimuth_deg), tuple(banks))
    mound_list = []
    for _ in range(mounds):
        for _ in range(MAX_DRAWS):
            c = rng.uniform(-half + mound_radius, half - mound_radius, size=2)
            zone = Terrain(banks=terrain.banks, mounds=tuple(mound_list)).bank_zone(pad=5.0)
            if not zone.intersects(shapely.Point(c).buffer(mound_radius)):
                mound_list.append((*c.round(3).tolist(), float(mound_height), float(mound_radius)))
                break
    terrain = Terrain(terrain.slope_deg, terrain.slope_azimuth_deg, terrain.banks, tuple(mound_list))
    # roads
    road_list = []
    for k in range(roads):
        angle = np.radians((0.0 if k % 2 == 0 else 90.0) + float(rng.uniform(-12, 12)))
        d = np.array([np.cos(angle), np.sin(angle)])
        across = np.array([-d[1], d[0]])
        off = [0.0, 0.0, 0.28, -0.28, 0.14, -0.14][k // 2 % 6 if k < 12 else 0] * size
        off += float(rng.uniform(-0.06, 0.06)) * size
        c = off * across
        road_list.append((*(c - reach * d).round(3).tolist(), *(c + reach * d).round(3).tolist(), 6.0))
    road_geom = shapely.union_all([shapely.LineString([r[:2], r[2:4]]).buffer(0.5 * r[4], cap_style="flat") for r in road_list])
    area = shapely.box(-half, -half, half, half)
    blocked = terrain.bank_zone(pad=2.0)
    taken = []  # buffered footprints

    def free(fp: np.ndarray, gap: float) -> bool:
        shape = shapely.Polygon(fp)
        if not area.buffer(-3.0).contains(shape) or shape.intersects(road_geom.buffer(1.5)) or shape.intersects(blocked):
            return False
        grown = shape.buffer(gap)
        return not any(grown.intersects(t) for t in taken)

    specs, houses = [], []
    for i in range(buildings):
        a = names[i % len(names)]
        for _ in range(4 * MAX_DRAWS):
            params = draw_params(a, rng)
            r = road_list[int(rng.integers(len(road_list)))]
            p0, p1, width = np.array(r[:2]), np.array(r[2:4]), r[4]
            d = (p1 - p0) / np.linalg.norm(p1 - p0)
            across = np.array([-d[1], d[0]])
            side = float(rng.choice([-1.0, 1.0]))
            t = float(rng.uniform(-half, half))
            base_angle = np.degrees(np.arctan2(d[1], d[0]))
            rotation = float(base_angle + rng.choice([0.0, 180.0]) + rng.uniform(-3, 3))
            fp0 = _placed_footprint(a, params, (0.0, 0.0), rotation)
            depth = float(np.ptp(fp0 @ across))
            setback = float(rng.uniform(*SETBACK))
            centre_on_road = 0.5 * (p0 + p1) + t * d
            position = centre_on_road + side * across * (0.5 * width + setback + 0.5 * depth)
            fp = fp0 + position
            if not free(fp, PLOT_GAP):
                continue
            oh = 0.0 if a == "flat" else round(float(rng.uniform(*overhang)), 2)
            items = []
            if clutter and rng.uniform() < 0.5:
                if a == "flat":
                    items.append(Clutter("tank", 0, (float(rng.uniform(0.2, 0.8)), float(rng.uniform(0.2, 0.8))), (2.2, 2.2), 1.8))
                elif a not in ("chimney", "dormer"):
                    items.append(Clutter("chimney", 0, (float(rng.uniform(0.25, 0.75)), float(rng.uniform(0.3, 0.7))), (0.7, 0.7), 1.2))
            specs.append(BuildingSpec(a, params, tuple(position.round(3).tolist()), round(rotation, 3), oh, tuple(items)))
            houses.append((position, side * across, depth, rotation))
            taken.append(shapely.Polygon(fp).buffer(oh))
            break
    for _ in range(sheds if houses else 0):
        for _ in range(MAX_DRAWS):
            position, back, depth, rotation = houses[int(rng.integers(len(houses)))]
            a = SHED_ARCHETYPES[int(rng.integers(len(SHED_ARCHETYPES)))]
            params = _shed_params(a, rng)
            rot = float(rotation + rng.choice([0.0, 90.0]))
            fp0 = _placed_footprint(a, params, (0.0, 0.0), rot)
            sdepth = float(np.ptp(fp0 @ back))
            along = np.array([back[1], -back[0]])
            pos = position + back * (0.5 * depth + float(rng.uniform(3.5, 8.0)) + 0.5 * sdepth) + along * float(rng.uniform(-6, 6))
            fp = fp0 + pos
            if not free(fp, 3.0):
                continue
            oh = 0.0 if a == "flat" else 0.2
            specs.append(BuildingSpec(a, params, tuple(pos.round(3).tolist()), round(rot, 3), oh, ()))
            taken.append(shapely.Polygon(fp).buffer(oh))
            break
    # trees: groups (copses), then scattered; crowns of a group may touch
    solid = shapely.union_all(taken + [road_geom]) if taken else road_geom
    tree_list = []

    houses_geom = shapely.union_all(taken) if taken else shapely.Polygon()

    def try_tree(c, r, overlap):
        disk = shapely.Point(c).buffer(r * (1.0 + CROWN_JITTER))  # the crown's widest
        if (not area.buffer(-2.0).contains(shapely.Point(c)) or disk.buffer(TREE_CLEARANCE).intersects(road_geom)
                or disk.buffer(TREE_HOUSE_CLEARANCE).intersects(houses_geom)):
            return False
        for (x, y, _, rr) in tree_list:
            if np.hypot(c[0] - x, c[1] - y) < overlap * (r + rr):
                return False
        tree_list.append((round(float(c[0]), 3), round(float(c[1]), 3), round(float(rng.uniform(5.0, 13.0)), 2), round(r, 2)))
        return True

    grouped = int(round(trees * tree_groups / (tree_groups + 4))) if tree_groups else 0
    centres = []
    for g in range(tree_groups):
        for _ in range(MAX_DRAWS):
            c = rng.uniform(-half + 15, half - 15, size=2)
            if not shapely.Point(c).buffer(6.0).intersects(solid):
                centres.append((c, float(rng.uniform(8.0, 16.0))))
                break
    for k in range(grouped if centres else 0):
        c, radius = centres[k % len(centres)]
        for _ in range(MAX_DRAWS):
            p = c + radius * np.sqrt(rng.uniform()) * np.array([np.cos(phi := rng.uniform(0, 2 * np.pi)), np.sin(phi)])
            if try_tree(p, float(rng.uniform(1.8, 3.5)), 0.6):
                break
    while len(tree_list) < trees:
        placed = False
        for _ in range(MAX_DRAWS):
            if try_tree(rng.uniform(-half, half, size=2), float(rng.uniform(1.5, 3.2)), 1.0):
                placed = True
                break
        if not placed:
            break
    car_list = []
    for _ in range(cars):
        r = road_list[int(rng.integers(len(road_list)))]
        p0, p1 = np.array(r[:2]), np.array(r[2:4])
        d = (p1 - p0) / np.linalg.norm(p1 - p0)
        side = float(rng.choice([-1.0, 1.0]))
        c = 0.5 * (p0 + p1) + float(rng.uniform(-half + 10, half - 10)) * d + side * 1.5 * np.array([-d[1], d[0]])
        car_list.append((round(float(c[0]), 3), round(float(c[1]), 3), round(float(np.degrees(np.arctan2(d[1], d[0]))), 3)))
    return SceneSpec(tuple(specs), len(tree_list), len(car_list), margin=12.0, seed=seed, ground_extent=ground_extent,
                     terrain=terrain, roads=tuple(road_list), tree_list=tuple(tree_list), car_list=tuple(car_list),
                     ground_edge=ground_edge)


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


@functools.lru_cache(maxsize=1)
def _icosphere():
    import trimesh

    return trimesh.creation.icosphere(subdivisions=CROWN_SUBDIVISIONS)


def _tree(centre: np.ndarray, height: float, radius: float, rng: np.random.Generator, base=None) -> list[Polygon]:
    """A trunk and a lumpy crown: an icosphere (subdivided twice) with random radial
    jitter, so that no part of it is planar (low-poly crowns would be "roof planes").
    ``base``: the ground's height at the trunk (None: level ground at 0; on
    terrain the trunk starts half a metre below it)."""
    zb = 0.0 if base is None else float(base)
    ang = np.linspace(0, 2 * np.pi, 5)[:-1]
    trunk = centre + TRUNK_RADIUS * np.c_[np.cos(ang), np.sin(ang)]
    out = _prism(trunk, 0.0 if base is None else zb - 0.5, zb + 0.45 * height, "tree")[1:]
    sphere = _icosphere()
    v = sphere.vertices * (1.0 + rng.uniform(-CROWN_JITTER, CROWN_JITTER, size=(len(sphere.vertices), 1)))
    half = 0.5 * (height - 0.3 * height)
    v = v * [radius, radius, half] + np.r_[centre, zb + 0.3 * height + half]
    for f in sphere.faces:
        tri = v[f]
        out.append(Polygon(tri, "tree", tri.mean(axis=0) - np.r_[centre, zb + 0.3 * height + half]))
    return out


def _ring3(ring) -> np.ndarray:
    """A shapely ring as (k, 3) points at z = 0, not closed."""
    xy = np.asarray(ring.coords)[:-1]
    return np.c_[xy, np.zeros(len(xy))]


def _scene_with_ground(mesh, ground_mesh, polys, ground, materials, owner, plane_ids, counts, footprints, spec) -> Scene:
    """The :class:`Scene` of the meshed objects ``mesh`` = (vertices, faces, face polygon) of
    ``polys`` (owner, plane id per polygon) and the ground's mesh ``ground_mesh`` of the polygons
    ``ground``, appended; ``materials`` names one material per polygon, the ground's last."""
    (vertices, faces, face_poly), (gv, gf, gp) = mesh, ground_mesh
    polys = polys + ground
    owner = owner + [-1] * len(ground)
    plane_ids = plane_ids + [-1] * len(ground)
    faces = np.concatenate([faces, gf + len(vertices)])
    vertices = np.concatenate([vertices, gv])
    face_poly = np.concatenate([face_poly, gp + len(polys) - len(ground)])
    kind = np.array([SCENE_KINDS.index(p.kind) for p in polys])[face_poly]
    return Scene(
        vertices, faces, np.array(owner)[face_poly], kind, np.array(plane_ids)[face_poly],
        np.array([MATERIALS.index(m) for m in materials])[face_poly], counts, footprints, spec,
    )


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
        if not spec.terrain.flat:  # the walls stand on the lowest terrain under the footprint
            plan = _rotate(np.c_[footprint, np.zeros(len(footprint))], bs.rotation_deg, centre, offset)[:, :2]
            offset = np.r_[bs.position, spec.terrain.lowest(plan) - BASE_SINK]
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

    if spec.roads or spec.tree_list or spec.car_list or not spec.terrain.flat:
        return _build_village(spec, edge_length, rng, polys, materials, owner, plane_ids, footprints, counts)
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
    return _scene_with_ground((vertices, faces, face_poly), (gv, gf, gp), polys, ground, materials + ground_mat, owner,
                              plane_ids, counts, footprints, spec)


def _mesh_groups(polys: list, groups: list, edge_length: float, seed: int):
    """:func:`mesh_polygons` of each run of consecutive polygons with the same group, put together."""
    groups = np.asarray(groups)
    cuts = np.r_[0, np.flatnonzero(groups[1:] != groups[:-1]) + 1, len(polys)]
    vs, fs, ps, offset = [], [], [], 0
    for a, b in zip(cuts[:-1], cuts[1:]):
        if a == b:
            continue
        # the crowns' triangles as they are (they are no planes to be sampled); the rest meshed
        small = np.array([len(polys[i].outer) == 3 and not polys[i].holes and polys[i].kind == "tree" for i in range(a, b)])
        parts_v, parts_f, parts_p, n = [], [], [], 0
        rest = [a + i for i in np.flatnonzero(~small)]
        if rest:
            v, f, p = mesh_polygons([polys[i] for i in rest], edge_length, seed=seed, uneven=False)
            parts_v.append(v)
            parts_f.append(f)
            parts_p.append(np.asarray(rest)[p])
            n = len(v)
        tri_idx = a + np.flatnonzero(small)
        if len(tri_idx):
            tri = np.stack([polys[i].outer for i in tri_idx]).astype(np.float64)  # (k, 3, 3)
            out = np.stack([np.asarray(polys[i].outward, float) for i in tri_idx])
            normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            flip = np.einsum("kd,kd->k", normal, out) < 0
            tri[flip] = tri[flip][:, ::-1]
            parts_v.append(tri.reshape(-1, 3))
            parts_f.append(n + np.arange(3 * len(tri_idx)).reshape(-1, 3))
            parts_p.append(tri_idx)
        from rooftops.core.mesh import unique_rows

        v = np.concatenate(parts_v)
        first, inv = unique_rows(np.round(v / 1e-7).astype(np.int64))
        vs.append(v[first])
        fs.append(inv[np.concatenate(parts_f)] + offset)
        ps.append(np.concatenate(parts_p))
        offset += len(first)
    if not vs:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0, np.int64)
    return np.concatenate(vs), np.concatenate(fs), np.concatenate(ps)


def _build_village(spec: SceneSpec, edge_length: float, rng, polys, materials, owner, plane_ids, footprints, counts) -> Scene:
    """The rest of :func:`build_scene` for a village (or a street on terrain): the
    ground under ``spec.roads`` (asphalt) and grass elsewhere, draped on
    ``spec.terrain`` (holes under the buildings), the trees of ``spec.tree_list``
    and the cars of ``spec.car_list`` standing on it."""
    terrain = spec.terrain
    allxy = np.concatenate(footprints + [np.array(t[:2])[None] for t in spec.tree_list]) if footprints else np.zeros((1, 2))
    lo, hi = allxy.min(axis=0) - spec.margin, allxy.max(axis=0) + spec.margin
    far = shapely.box(*(lo - spec.ground_extent), *(hi + spec.ground_extent))
    if spec.roads:
        road = shapely.union_all([shapely.LineString([r[:2], r[2:4]]).buffer(0.5 * r[4], cap_style="flat") for r in spec.roads])
    else:  # a street on terrain: its road along the south
        road = shapely.box(far.bounds[0], lo[1], far.bounds[2], lo[1] + ROAD_WIDTH)
    road = road.intersection(far)
    grass = far.difference(road)
    up = np.array([0.0, 0.0, 1.0])
    ground, ground_mat = [], []
    for geom, mat, cut in ((road, "asphalt", False), (grass, "grass", True)):
        geom = shapely.normalize(geom)
        for g in getattr(geom, "geoms", [geom]):
            if g.is_empty or g.area < 1e-6:
                continue
            inner = [_ring3(h) for h in g.interiors]
            if cut:  # the buildings standing on this piece
                inner += [np.c_[f, np.zeros(len(f))] for f in footprints if g.contains(shapely.Polygon(f))]
            ground.append(Polygon(_ring3(g.exterior), "ground", up, holes=inner))
            ground_mat.append(mat)

    groups = list(owner)  # polygons meshed together: a building's
    for k, (x, y, height, radius) in enumerate(spec.tree_list):
        c = np.array([x, y], dtype=np.float64)
        tree = _tree(c, float(height), float(radius), rng, base=float(terrain.height(c)[0]))
        groups += [-2 - k] * len(tree)
        polys += tree
        materials += ["tree"] * len(tree)
        owner += [-1] * len(tree)
        plane_ids += [-1] * len(tree)
    for x, y, heading in spec.car_list:
        a = np.radians(heading)
        along, across = np.array([np.cos(a), np.sin(a)]), np.array([-np.sin(a), np.cos(a)])
        rect = np.array([x, y]) + np.array([[-2.2, -0.9], [2.2, -0.9], [2.2, 0.9], [-2.2, 0.9]]) @ np.stack([along, across])
        z0 = terrain.lowest(rect) - BASE_SINK
        car = _prism(rect, z0, z0 + 1.5, "car")
        groups += [-2 - len(spec.tree_list) - len(groups)] * len(car)
        polys += car
        materials += ["car"] * len(car)
        owner += [-1] * len(car)
        plane_ids += [-1] * len(car)

    # each building, tree and car on its own (they touch nothing else; one call for thousands of
    # crown triangles would compare every edge with every vertex)
    vertices, faces, face_poly = _mesh_groups(polys, groups, edge_length, spec.seed)
    level = not terrain.banks and not terrain.mounds  # a plane: coarse triangles are exact
    edge = max(edge_length, GROUND_EDGE) if level else (spec.ground_edge or TERRAIN_EDGE)
    gv, gf, gp = mesh_polygons(ground, edge, seed=spec.seed, uneven=False)
    gv[:, 2] = terrain.height(gv[:, :2])
    return _scene_with_ground((vertices, faces, face_poly), (gv, gf, gp), polys, ground, materials + ground_mat, owner,
                              plane_ids, counts, footprints, spec)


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
    village = getattr(config, "layout", "street") == "village"
    if village and "archetypes" not in data:
        raise ValueError(f"{where}: layout village needs 'archetypes' (the list of names the houses take in turn)")
    if not village and (getattr(config, "embankments", 0) or getattr(config, "mounds", 0)):
        raise ValueError(f"{where}: embankments and mounds need scene.layout: village (a street takes a slope only)")
    if village:
        names = data["archetypes"]
        if not isinstance(names, list) or not names:
            raise ValueError(f"{where}: 'archetypes' must be a non-empty list")
        return village_scene(names, seed, config.village_size, config.village_buildings, config.village_sheds,
                             config.village_roads, config.trees, config.tree_groups, config.cars, config.slope_deg,
                             config.slope_azimuth_deg, config.embankments, config.embankment_height,
                             config.embankment_width, config.mounds, config.mound_height, config.mound_radius,
                             overhang, config.clutter, config.terrain_edge)
    if "archetypes" in data:
        names = data["archetypes"]
        if not isinstance(names, list) or not names:
            raise ValueError(f"{where}: 'archetypes' must be a non-empty list")
        return _sloped(random_scene(names, seed, config.trees, config.cars, config.spacing, overhang, config.clutter), config)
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
    return _sloped(SceneSpec(tuple(specs), config.trees, config.cars, seed=seed), config)


def _sloped(spec: SceneSpec, config) -> SceneSpec:
    """A street spec on the configured slope (unchanged on level ground)."""
    slope = getattr(config, "slope_deg", 0.0)
    if not slope:
        return spec
    from dataclasses import replace

    return replace(spec, terrain=Terrain(float(slope), float(config.slope_azimuth_deg)))
