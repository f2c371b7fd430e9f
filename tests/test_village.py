"""The ``village`` preset (terrain, plots along roads, sheds, groups of trees) and the
slope-aware ground model of ``rooftops tiles`` (the cloth simulation filter) on it.

The tiles run on the village's scene mesh (exact ground truth, nothing rendered) at a
small size: 9 houses, 3 sheds and 50 trees over 160 m, on a 3° slope with two 3 m
embankments and a 4 m mound, with 3 cm of Gaussian vertex noise and the materials'
colours as vertex colours.  The rule: every building whose footprint covers at least
``tiles.min_footprint_area`` (30 m²) gets exactly one tile of its own; the sheds
(10-20 m², the village draws none between 20 and 30 m²) get none, nor do the trees,
the embankments, the mound and the slope.
"""

from __future__ import annotations

import dataclasses
import hashlib

import numpy as np
import pytest
import shapely

from rooftops.config import TileConfig
from rooftops.synth.presets import preset_scene, resolve
from rooftops.synth.scene import SCENE_KINDS, SHED_AREA, build_scene, random_scene, scene_colours
from rooftops.tiles.split import Grid, building_tiles, ground_model

#: the small village of the tests (scene.* overrides of the preset)
SMALL = ["scene.village_size=160", "scene.village_buildings=9", "scene.village_sheds=3", "scene.trees=50",
         "scene.tree_groups=3"]
#: fields beyond the small village (m; the preset's 150 m are for the obliques)
SMALL_EXTENT = 30.0
NOISE_M = 0.03
KIND = {k: i for i, k in enumerate(SCENE_KINDS)}


def _small_spec():
    name, spec, config = resolve("village", overrides=SMALL)
    return dataclasses.replace(spec, ground_extent=SMALL_EXTENT), config


@pytest.fixture(scope="module")
def village():
    spec, config = _small_spec()
    scene = build_scene(spec, config.scene.edge_length)
    noisy = scene.vertices + np.random.default_rng(0).normal(scale=NOISE_M, size=scene.vertices.shape)
    return scene, noisy, scene_colours(scene)


def _footprint_areas(scene) -> np.ndarray:
    return np.array([shapely.Polygon(f).area for f in scene.footprints])


def _tile_owners(scene, tiling) -> list:
    """Per tile: the building owning most of its roof faces, or None (a tile of no building)."""
    roof = scene.kind == KIND["roof"]
    owners = []
    for t in range(len(tiling.tiles)):
        b = scene.building[(tiling.label == t) & roof]
        owners.append(int(np.bincount(b).argmax()) if len(b) else None)
    return owners


def test_village_preset_layout():
    """The preset at full size (the spec only, nothing meshed): 15-30 buildings of mixed
    archetypes, sheds, many trees, two embankments, a mound and a slope over 300-400 m."""
    name, spec, config = resolve("village")
    sc = config.scene
    assert name == "village" and sc.layout == "village"
    areas = np.array([shapely.Polygon(f).area for f in _placed(spec)])
    sheds = areas < 30
    assert 15 <= len(spec.buildings) <= 30 and sheds.sum() == sc.village_sheds >= 3
    assert ((areas[sheds] >= SHED_AREA[0] - 1e-6) & (areas[sheds] <= SHED_AREA[1] + 1e-6)).all()
    assert len({b.archetype for b in spec.buildings}) >= 6
    xy = np.concatenate(_placed(spec))
    span = np.ptp(xy, axis=0)
    assert (span > 250).all() and (span <= 400).all()
    assert spec.trees == len(spec.tree_list) >= 100 and len(spec.roads) == 2
    t = spec.terrain
    assert t.slope_deg == 3.0 and len(t.banks) == 2 and len(t.mounds) == 1
    assert all(b[4] == 3.0 for b in t.banks)
    # deterministic from the seed, another seed another village
    assert resolve("village")[1] == spec
    assert resolve("village", seed=1)[1] != spec


def _placed(spec):
    from rooftops.synth.scene import _placed_footprint

    return [_placed_footprint(b.archetype, b.params, b.position, b.rotation_deg) for b in spec.buildings]


def test_village_ground_truth(village):
    scene, _, colours = village
    t = scene.spec.terrain
    ground = scene.kind == KIND["ground"]
    gv = np.unique(scene.faces[ground])
    assert np.allclose(scene.vertices[gv, 2], t.height(scene.vertices[gv, :2]), atol=1e-9)  # the ground is the terrain
    rise = np.ptp(scene.vertices[gv, 2])
    assert rise > 10  # slope, banks, mound
    # every building stands on the lowest terrain under its footprint, and has walls and roof planes
    for b, fp in enumerate(scene.footprints):
        mine = scene.building == b
        walls = scene.vertices[scene.faces[mine & (scene.kind == KIND["wall"])]].reshape(-1, 3)
        assert walls[:, 2].min() == pytest.approx(t.lowest(fp) - 0.05, abs=1e-6)
        assert (scene.plane[mine & (scene.kind == KIND["roof"])] >= 0).all()
        assert len(np.unique(scene.plane[mine & (scene.plane >= 0)])) == scene.planes_per_building[b]
    assert (scene.building[scene.kind == KIND["tree"]] == -1).all() and (scene.kind == KIND["tree"]).sum() > 0
    # vertex colours from the materials: trees and grass green, roofs not
    assert colours.shape == (len(scene.vertices), 3)
    green = scene_colours(scene)[np.unique(scene.faces[scene.kind == KIND["tree"]])].astype(float)
    assert (2 * green[:, 1] - green[:, 0] - green[:, 2] > 0).all()


def test_village_tiles_with_the_cloth_filter(village):
    """Every building of 30 m² or more: exactly one tile; sheds, trees and terrain: none."""
    scene, noisy, colours = village
    cfg = TileConfig()
    assert cfg.ground == "csf"
    tiling = building_tiles(noisy, scene.faces, cfg, colours=colours)
    owners = _tile_owners(scene, tiling)
    areas = _footprint_areas(scene)
    houses = np.flatnonzero(areas >= cfg.min_footprint_area)
    assert len(houses) == 9 and (areas < cfg.min_footprint_area).sum() == 3
    assert None not in owners, "a tile of no building (trees or terrain)"
    assert sorted(owners) == sorted(houses.tolist())  # one tile per house, none for the sheds
    # the ground model follows the terrain: no ground face is raised (2 m) above it
    ground = scene.kind == KIND["ground"]
    centroid = noisy[scene.faces].mean(axis=1)
    height = centroid[:, 2] - tiling.ground.reshape(-1)[tiling.grid.index(centroid[:, :2])]
    assert (height[ground] >= cfg.min_height).sum() <= 0.001 * ground.sum()
    assert np.median(np.abs(height[ground])) < 0.05
    # without colours only trees can pass for buildings: no candidate is made of terrain
    bare = building_tiles(noisy, scene.faces, cfg)
    for t, owner in enumerate(_tile_owners(scene, bare)):
        if owner is None:
            k = scene.kind[(bare.label == t) & (height >= cfg.min_height)]
            assert np.bincount(k, minlength=len(SCENE_KINDS)).argmax() == KIND["tree"]
    # deterministic
    assert np.array_equal(building_tiles(noisy, scene.faces, cfg, colours=colours).label, tiling.label)


def test_cloth_filter_beats_the_opening_on_terrain(village):
    """The grey opening (the old model) cuts the slope and the banks into raised terraces."""
    scene, noisy, colours = village
    ground = scene.kind == KIND["ground"]
    centroid = noisy[scene.faces].mean(axis=1)
    raised = {}
    for method in ("csf", "opening"):
        cfg = TileConfig(ground=method)
        grid = Grid.around(noisy[:, :2], cfg.cell_size, cfg.margin + 2 * cfg.cell_size)
        g = ground_model(grid, np.concatenate([noisy, centroid]), cfg.ground_window, cfg)
        h = centroid[:, 2] - g.reshape(-1)[grid.index(centroid[:, :2])]
        raised[method] = int((h[ground] >= cfg.min_height).sum())
    assert raised["opening"] > 20 * max(raised["csf"], 1)


def test_street_on_a_slope():
    """A street takes a slope (scene.slope_deg); the buildings stand on it, the ground is the plane."""
    name, scene, config = preset_scene("gable", overrides=["scene.slope_deg=4", "scene.slope_azimuth_deg=90"])
    ground = np.unique(scene.faces[scene.kind == KIND["ground"]])
    v = scene.vertices[ground]
    assert np.allclose(v[:, 2], np.tan(np.radians(4)) * v[:, 0], atol=1e-9)
    walls = scene.vertices[scene.faces[scene.kind == KIND["wall"]]].reshape(-1, 3)
    assert walls[:, 2].min() == pytest.approx(scene.spec.terrain.lowest(scene.footprints[0]) - 0.05, abs=1e-6)
    with pytest.raises(Exception, match="village"):
        resolve("gable", overrides=["scene.embankments=1"])


def test_level_streets_unchanged():
    """The defaults reproduce the scenes from before the terrain: the hash of a small street's mesh
    and truth (two buildings, trees, a car) as the code before the village gave it (all 12 presets'
    meshes were compared the same way when the terrain came).  Coordinates enter at 1 µm: the exact
    hash of their float64 bits, which can differ in the last bits from one CPU to another, failed on
    another machine with the same code (25b529d, 2026-12-17); the integer arrays enter exactly."""
    scene = build_scene(random_scene(["gable", "flat"], seed=2, trees=3, cars=1), edge_length=2.0)
    h = hashlib.sha256()
    for a in (scene.vertices, *scene.footprints):
        h.update(np.round(np.asarray(a, dtype=np.float64) * 1e6).astype(np.int64).tobytes())
    for a in (scene.faces, scene.building, scene.kind, scene.plane, scene.material):
        h.update(np.ascontiguousarray(a, dtype=np.int64).tobytes())
    assert h.hexdigest()[:16] == "d0545f262b087f94"


def test_write_scene_mesh(tmp_path, village):
    from rooftops.core.plyio import read_ply
    from rooftops.synth.dataset import write_scene_mesh

    scene, _, colours = village
    ply = read_ply(write_scene_mesh(tmp_path / "scene.ply", scene))
    assert np.array_equal(ply.faces, scene.faces) and np.array_equal(ply.face_properties["building"], scene.building)
    assert np.array_equal(ply.vertex_colours[:, :3], colours)
