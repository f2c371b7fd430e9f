"""Per-building tiles: `rooftops tiles` -> `rooftops segment` per tile -> `rooftops join` -> `rooftops evaluate`."""

import json

import jsonschema
import numpy as np
import pytest

from rooftops.cli import main
from rooftops.config import ConfigError, TileConfig, load_config
from rooftops.core.plyio import read_face_property, write_labelled_ply
from rooftops.export.segmentation import roofs_schema
from rooftops.synth.scene import SCENE_KINDS, build_scene, random_scene
from rooftops.tiles.join import join_tiles
from rooftops.tiles.split import SOURCE_FACE, TileError, building_tiles, write_tiles

from .cityjson_check import check as check_cityjson
from .cityjson_check import decoded_vertices

ROOF = SCENE_KINDS.index("roof")
#: geographic origin of the fake reconstruction (lat, lon, ellipsoidal height)
ORIGIN = (52.0116, 4.3571, 31.5)


def _write_scene(path, scene):
    write_labelled_ply(path, scene.vertices, scene.faces,
                       {"building": scene.building, "kind": scene.kind, "gt_plane": scene.plane})


def _run_all(tmp, scene, reconstruction=None):
    """tiles -> segment each tile -> join, through the CLI; returns (tiles.json, OUTDIR)."""
    _write_scene(tmp / "scene.ply", scene)
    assert main(["tiles", str(tmp / "scene.ply"), "-o", str(tmp / "tiles"), "--quiet"]) == 0
    index = json.loads((tmp / "tiles" / "tiles.json").read_text())
    for t in index["tiles"]:
        assert main(["segment", str(tmp / "tiles" / t["file"]), "-o", str(tmp / "buildings" / t["name"]), "--quiet"]) == 0
    args = ["join", str(tmp / "tiles"), str(tmp / "buildings"), "-o", str(tmp / "out"), "--quiet"]
    if reconstruction is not None:
        args += ["--reconstruction", str(reconstruction)]
    assert main(args) == 0
    return index, tmp / "out"


@pytest.fixture(scope="module")
def street(tmp_path_factory):
    """The `street` preset (six buildings, eight trees, four cars), georeferenced as a synthetic dataset is:
    a local ENU frame about dataset.json's origin."""
    from rooftops.synth.presets import resolve

    tmp = tmp_path_factory.mktemp("street")
    _, spec, cfg = resolve("street")
    scene = build_scene(spec, cfg.scene.edge_length)
    rec = tmp / "dataset.json"
    rec.write_text(json.dumps({"format": "rooftops.synthetic",
                               "origin": dict(zip(("latitude", "longitude", "altitude"), ORIGIN))}))
    index, out = _run_all(tmp, scene, rec)
    label = np.full(len(scene.faces), -1)
    for t in index["tiles"]:
        label[read_face_property(tmp / "tiles" / t["file"], SOURCE_FACE)] = t["id"]
    return scene, index, label, tmp, out


def test_street_each_building_in_one_tile(street):
    scene, index, label, tmp, _ = street
    n_buildings = len(scene.planes_per_building)
    assert n_buildings == 6
    roof = scene.kind == ROOF
    for b in range(n_buildings):
        tiles = np.unique(label[scene.building == b])  # roofs, walls, roof clutter
        assert len(tiles) == 1 and tiles[0] >= 0, f"building {b} in tiles {tiles}"
    for t in range(len(index["tiles"])):
        assert len(np.unique(scene.building[roof & (label == t)])) <= 1, f"tile {t} holds roofs of several buildings"
    with_roofs = {int(label[roof & (scene.building == b)][0]) for b in range(n_buildings)}
    assert len(with_roofs) == n_buildings
    # the other tiles are trees standing alone (with their ground)
    for t in set(range(len(index["tiles"]))) - with_roofs:
        assert set(np.unique(scene.kind[label == t])) <= {SCENE_KINDS.index(k) for k in ("tree", "ground", "car")}
    # every tile holds ground around its building; faces far from all buildings are in none
    for t in with_roofs:
        assert (scene.kind[label == t] == SCENE_KINDS.index("ground")).any()
    assert index["unassigned_faces"] == int((label < 0).sum()) > 0
    # tiles carry the input's face properties through, in input order
    t0 = index["tiles"][min(with_roofs)]
    src = read_face_property(tmp / "tiles" / t0["file"], SOURCE_FACE)
    assert (np.diff(src) > 0).all()
    assert np.array_equal(read_face_property(tmp / "tiles" / t0["file"], "gt_plane"), scene.plane[src])
    assert (tmp / "tiles" / "tiles.png").exists()


def test_street_join_and_evaluate(street):
    scene, index, label, tmp, out = street
    per_tile = [json.loads((tmp / "buildings" / t["name"] / "roofs.json").read_text()) for t in index["tiles"]]
    roofs = json.loads((out / "roofs.json").read_text())
    jsonschema.validate(roofs, roofs_schema())
    total = sum(r["building"]["roof_plane_count"] for r in per_tile)
    assert roofs["building"]["roof_plane_count"] == total == len(roofs["planes"])
    assert roofs["building"]["roof_type"] == "multiple"
    assert [p["id"] for p in roofs["planes"]] == list(range(total))
    assert [b["name"] for b in roofs["buildings"]] == [t["name"] for t in index["tiles"]]
    assert len(json.loads((out / "buildings.json").read_text())["buildings"]) == len(index["tiles"])
    # the joined mesh is the scene's, face for face
    assert np.array_equal(read_face_property(out / "segments.ply", "building"), label)
    roof_plane = read_face_property(out / "segments.ply", "roof_plane")
    assert roof_plane.max() + 1 == total
    assert (roof_plane[label < 0] == -1).all()

    assert main(["evaluate", str(out), "--labels", str(tmp / "scene.ply"), "--quiet"]) == 0
    ev = json.loads((out / "evaluation.json").read_text())
    s = ev["scores"]
    assert ev["truth"]["transfer"] == "none"
    assert s["n_truth"] == sum(scene.planes_per_building) == 26
    assert s["correctness"] == 1.0
    assert s["large"]["completeness"] == s["large"]["correctness"] == 1.0
    # what is missed: the dormer house's four dormer roofs of 1 m² (two triangles of the
    # 1 m scene mesh each), far below the smallest roof plane the segmentation keeps
    missed = [t for t in s["truth_planes"] if t["matched"] is None]
    assert len(missed) == s["n_truth"] - s["tp"] <= 4
    assert all(t["area"] < 2.0 for t in missed)

    counts = tmp / "counts.csv"
    counts.write_text(f"model,manual_planes\nout,{s['n_truth']}\n")
    assert main(["evaluate", str(tmp), "--counts", str(counts), "-o", str(tmp / "counts"), "--quiet"]) == 0
    ec = json.loads((tmp / "counts" / "evaluation.json").read_text())
    assert ec["models"][0]["detected_planes"] == total
    assert ec["models"][0]["triangles"] == len(scene.faces)


def test_street_geo_outputs(street):
    from cityjson_lib import CityModel

    from rooftops.core.geodesy import wgs84_to_enu

    *_, out = street
    roofs = json.loads((out / "roofs.json").read_text())
    names = {b["name"] for b in roofs["buildings"] if b["roof_plane_count"] > 0}
    geo = json.loads((out / "roofs.geojson").read_text())
    local = json.loads((out / "roofs_local.geojson").read_text())
    assert "crs" not in geo and len(geo["features"]) == len(local["features"]) == len(roofs["planes"])
    assert {f["properties"]["building"] for f in geo["features"]} == names
    for f, g in zip(geo["features"], local["features"]):
        assert f["id"] == g["id"] and f["geometry"]["type"] == "Polygon"
        lonlat = np.asarray(f["geometry"]["coordinates"][0])
        assert np.abs(lonlat[:, 0] - ORIGIN[1]).max() < 0.01 and np.abs(lonlat[:, 1] - ORIGIN[0]).max() < 0.01
        x, y = lonlat[:, 0], lonlat[:, 1]
        assert 0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) > 0  # right-hand rule (RFC 7946)
        enu = wgs84_to_enu(np.c_[lonlat[:, 1], lonlat[:, 0], np.zeros(len(lonlat))], ORIGIN)
        assert np.abs(enu[:, :2] - np.asarray(g["geometry"]["coordinates"][0])).max() < 0.01  # 1 cm
    path = out / "roofs.city.json"
    errors, warnings = check_cityjson(path)
    assert errors == [] and warnings == []
    CityModel.parse_document_bytes(path.read_bytes())
    city = json.loads(path.read_text())
    assert {k for k, co in city["CityObjects"].items() if co["type"] == "Building"} == names
    assert city["metadata"]["rooftops_origin"]["latitude"] == ORIGIN[0]
    roof_ids = sorted(s["rooftops_id"] for co in city["CityObjects"].values() for g in co.get("geometry", [])
                      for s in g.get("semantics", {}).get("surfaces", []) if s["type"] == "RoofSurface")
    assert set(roof_ids) == set(range(len(roofs["planes"])))


def test_clean_street_scores_one(tmp_path):
    """A street without the dormer house: every roof plane found, no other."""
    from rooftops.evaluate.labels import evaluate_labels

    scene = build_scene(random_scene(["gable", "hip", "flat", "cross_gable", "mansard", "complex"], seed=1, trees=6, cars=3))
    index, out = _run_all(tmp_path, scene)
    assert len(index["tiles"]) >= 6
    s = evaluate_labels(out, tmp_path / "scene.ply")["scores"]
    assert s["n_pred"] == s["n_truth"] == sum(scene.planes_per_building)
    assert s["completeness"] == s["correctness"] == 1.0
    b = json.loads((out / "roofs.json").read_text())["building"]
    assert b["roof_plane_count"] == s["n_truth"]


@pytest.mark.parametrize("archetype", ["gable", "flat", "complex"])
def test_single_building(archetype):
    from rooftops.synth.buildings import building_mesh

    b = building_mesh(archetype, target_faces=15_000, seed=1)
    tiling = building_tiles(b.vertices, b.faces)
    assert len(tiling.tiles) == 1
    assert (tiling.label[b.kind > 0] == 0).all()  # walls, roofs, objects
    assert np.array_equal(building_tiles(b.vertices, b.faces).label, tiling.label)  # deterministic
    # without any ground: one tile of every face
    bare = b.faces[b.kind > 0]
    alone = building_tiles(b.vertices, bare)
    assert len(alone.tiles) == 1 and (alone.label == 0).all()
    # tiling off: one tile of everything
    assert (building_tiles(b.vertices, b.faces, TileConfig(enabled=False)).label == 0).all()


def _ground(n=20, size=60.0):
    """A flat square of ground: vertices (n*n, 3), faces."""
    g = np.linspace(0, size, n)
    x, y = np.meshgrid(g, g, indexing="ij")
    v = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    i = np.arange(n - 1)[:, None] * n + np.arange(n - 1)[None, :]
    i = i.ravel()
    f = np.concatenate([np.c_[i, i + n, i + 1], np.c_[i + 1, i + n, i + n + 1]])
    return v, f


def test_small_raised_neighbours_stay_out_of_the_tile():
    """A small tree 3 m from a house is in no tile (a reconstructed crown's planar bits are no roofs)."""
    import trimesh

    from rooftops.synth.buildings import building_mesh

    b = building_mesh("gable", target_faces=15_000, seed=1)
    house = b.faces[b.kind > 0]
    gv, gf = _ground(n=61, size=60.0)
    gv = gv - [30.0, 30.0, 0.0]
    lo, hi = b.vertices[np.unique(house)].min(axis=0), b.vertices[np.unique(house)].max(axis=0)
    crown = trimesh.creation.icosphere(subdivisions=2, radius=1.5)
    tv = np.asarray(crown.vertices) + [hi[0] + 3.0 + 1.5, 0.5 * (lo[1] + hi[1]), 4.0]
    vertices = np.concatenate([b.vertices, gv, tv])
    faces = np.concatenate([house, gf + len(b.vertices), np.asarray(crown.faces) + len(b.vertices) + len(gv)])
    tiling = building_tiles(vertices, faces)
    assert len(tiling.tiles) == 1
    assert (tiling.label[: len(house)] == 0).all()
    assert (tiling.label[len(house) + len(gf):] == -1).all(), "the tree crown must be in no tile"
    assert (tiling.label[len(house): len(house) + len(gf)] == 0).any()  # the ring of ground


def test_no_buildings(tmp_path):
    v, f = _ground()
    write_labelled_ply(tmp_path / "ground.ply", v, f, {})
    rec = write_tiles(tmp_path / "ground.ply", tmp_path / "tiles")
    assert rec["tiles"] == [] and rec["unassigned_faces"] == len(f)
    join_tiles(tmp_path / "tiles", tmp_path / "buildings", tmp_path / "out")  # no BUILDINGS_DIR needed
    roofs = json.loads((tmp_path / "out" / "roofs.json").read_text())
    jsonschema.validate(roofs, roofs_schema())
    assert roofs["building"]["roof_plane_count"] == 0 and roofs["building"]["roof_type"] == "none"
    assert (read_face_property(tmp_path / "out" / "segments.ply", "building") == -1).all()
    assert (tmp_path / "out" / "roofs.png").exists()  # the workflow's join declares it
    assert check_cityjson(tmp_path / "out" / "roofs.city.json")[0] == []


def test_rerun_replaces_stale_tiles(tmp_path):
    from rooftops.synth.buildings import building_mesh

    b = building_mesh("gable", target_faces=6000, seed=2)
    write_labelled_ply(tmp_path / "house.ply", b.vertices, b.faces, {})
    write_tiles(tmp_path / "house.ply", tmp_path / "tiles")
    (tmp_path / "tiles" / "b007.ply").write_text("stale")
    rec = write_tiles(tmp_path / "house.ply", tmp_path / "tiles", TileConfig(render=False))
    assert sorted(p.name for p in (tmp_path / "tiles").iterdir()) == ["b000.ply", "tiles.json"]
    assert [t["name"] for t in rec["tiles"]] == ["b000"]
    other = tmp_path / "other"
    other.mkdir()
    (other / "notes.txt").write_text("mine")
    with pytest.raises(TileError, match="not a tiles folder"):
        write_tiles(tmp_path / "house.ply", other)
    assert (other / "notes.txt").read_text() == "mine"


def test_config_section(tmp_path):
    path = tmp_path / "config.yaml"
    path.write_text("segment: {seed: 1}\ntiles: {margin: 6, min_footprint_area: 50}\n")
    cfg = load_config(path, ["gap=2"], cls=TileConfig, section="tiles")
    assert (cfg.margin, cfg.min_footprint_area, cfg.gap, cfg.cell_size) == (6.0, 50.0, 2.0, 0.5)
    assert load_config(tmp_path / "config.yaml", cls=TileConfig, section="tiles").margin == 6.0
    with pytest.raises(ConfigError, match="unknown"):
        load_config(None, ["nope=1"], cls=TileConfig, section="tiles")
    with pytest.raises(ConfigError, match="cell_size"):
        TileConfig(cell_size=0.0)


def test_bad_input(tmp_path, capsys):
    from rooftops.synth.buildings import building_mesh

    def fails(args, text):
        assert main(args) == 2
        err = capsys.readouterr().err
        assert text in err, err

    fails(["tiles", str(tmp_path / "missing.ply"), "-o", str(tmp_path / "t")], "missing.ply: no such file")
    (tmp_path / "empty.ply").write_bytes(b"")
    fails(["tiles", str(tmp_path / "empty.ply"), "-o", str(tmp_path / "t")], "empty.ply: the file is empty")
    fails(["join", str(tmp_path), str(tmp_path), "-o", str(tmp_path / "o")], "tiles.json: missing")

    b = building_mesh("gable", target_faces=6000, seed=2)
    write_labelled_ply(tmp_path / "house.ply", b.vertices, b.faces, {})
    tiles = tmp_path / "tiles"
    assert main(["tiles", str(tmp_path / "house.ply"), "-o", str(tiles), "--set", "render=false", "--quiet"]) == 0
    (tmp_path / "buildings").mkdir()
    fails(["join", str(tiles), str(tmp_path / "buildings"), "-o", str(tmp_path / "o")], "b000: missing; run 'rooftops segment")
    assert main(["segment", str(tiles / "b000.ply"), "-o", str(tmp_path / "buildings" / "b000"), "--quiet",
                 "--set", "render.enabled=false"]) == 0
    bad = tmp_path / "reconstruction.json"
    bad.write_text("{not json")
    fails(["join", str(tiles), str(tmp_path / "buildings"), "-o", str(tmp_path / "o"), "--reconstruction", str(bad)],
          "reconstruction.json: not valid JSON")
    bad.write_text(json.dumps({"sparse": {"origin": None}}))  # an older rooftops' report
    fails(["join", str(tiles), str(tmp_path / "buildings"), "-o", str(tmp_path / "o"), "--reconstruction", str(bad)],
          "no 'georeference' section (a reconstruction.json of an older rooftops); run 'rooftops reconstruct' again")
    bad.write_text(json.dumps({"sparse": {}, "georeference": {"method": "scale", "crs": None, "offset": [0, 0, 0]}}))
    assert main(["join", str(tiles), str(tmp_path / "buildings"), "-o", str(tmp_path / "o"), "--reconstruction", str(bad), "--quiet"]) == 0
    assert not (tmp_path / "o" / "roofs_local.geojson").exists()  # a scale, no CRS: local coordinates only
    assert json.loads((tmp_path / "o" / "roofs.geojson").read_text())["rooftops_frame"]["wgs84"] is False
    # the mesh changed after tiling
    write_labelled_ply(tmp_path / "house.ply", b.vertices + 1.0, b.faces, {})
    fails(["join", str(tiles), str(tmp_path / "buildings"), "-o", str(tmp_path / "o")], "not those of the mesh")
    index = json.loads((tiles / "tiles.json").read_text())
    (tiles / "tiles.json").write_text(json.dumps(dict(index, format_version=99)))
    fails(["join", str(tiles), str(tmp_path / "buildings"), "-o", str(tmp_path / "o")], "run 'rooftops tiles' again")


def test_raised_terrain_without_walls_is_no_building():
    """A gentle 4 m hill (no steep faces) rises above the ground model; with the wall
    check on it is no building, while a house with walls still is."""
    v, f = _ground(n=161, size=80.0)
    r2 = (v[:, 0] - 40.0) ** 2 + (v[:, 1] - 40.0) ** 2
    v[:, 2] = 4.0 * np.exp(-r2 / (2 * 8.0**2))
    walls = TileConfig(min_wall_height=0.2, ground="opening")
    assert building_tiles(v, f, walls).tiles == []
    assert len(building_tiles(v, f, TileConfig(ground="opening")).tiles) == 1  # the check is off by default
    assert building_tiles(v, f).tiles == []  # the default ground model (the cloth) follows the hill
    from rooftops.synth.buildings import building_mesh

    b = building_mesh("gable", target_faces=15_000, seed=1)
    assert len(building_tiles(b.vertices, b.faces, walls).tiles) == 1


def test_green_crown_is_vegetation_not_a_building(tmp_path):
    """With vertex colours, a green tree crown of 50 m² beside a grey gable house is
    vegetation (listed in tiles.json's ``rejected`` with its reason); without colours it is a tile."""
    import trimesh

    from rooftops.core.plyio import write_ply
    from rooftops.synth.buildings import building_mesh
    from rooftops.core.colour import excess_green

    b = building_mesh("gable", target_faces=15_000, seed=1)
    house = b.faces[b.kind > 0]
    gv, gf = _ground(n=81, size=80.0)
    gv = gv - [40.0, 40.0, 0.0]
    hi = b.vertices[np.unique(house)].max(axis=0)
    crown = trimesh.creation.icosphere(subdivisions=3, radius=4.0)
    rough = np.random.default_rng(0).normal(0.0, 0.3, (len(crown.vertices), 3))  # a rough crown, not a dome
    tv = np.asarray(crown.vertices) + rough + [hi[0] + 8.0 + 4.0, 0.0, 7.0]
    vertices = np.concatenate([b.vertices, gv, tv])
    faces = np.concatenate([house, gf + len(b.vertices), np.asarray(crown.faces) + len(b.vertices) + len(gv)])
    colours = np.concatenate([np.full((len(b.vertices), 3), 140), np.tile([110, 100, 80], (len(gv), 1)),
                              np.tile([70, 120, 45], (len(tv), 1))]).astype(np.uint8)
    assert excess_green(np.array([[140, 140, 140], [70, 120, 45]])).round(3).tolist() == [0.0, 0.532]
    assert len(building_tiles(vertices, faces).tiles) == 2  # no colours: the crown is a "building"
    tiling = building_tiles(vertices, faces, colours=colours)
    assert len(tiling.tiles) == 1 and (tiling.label[: len(house)] == 0).all()
    assert (tiling.label[len(house) + len(gf):] == -1).all(), "the crown must be in no tile"
    [rej] = tiling.rejected
    assert rej["reason"].startswith("vegetation") and rej["vegetation_share"] == 1.0 and rej["footprint_area"] >= 30
    assert tiling.stats["vegetation_components"] == 1
    # everything green: kept with max_vegetation_share = 1 (a green roof)
    assert len(building_tiles(vertices, faces, TileConfig(max_vegetation_share=1.0), colours=colours * 0 + [70, 120, 45]).tiles) == 2
    # through the file: the PLY's vertex colours, the reason in tiles.json
    write_ply(tmp_path / "scene.ply", vertices, faces, vertex_colours=colours)
    assert main(["tiles", str(tmp_path / "scene.ply"), "-o", str(tmp_path / "tiles"), "--quiet", "--set", "render=false"]) == 0
    index = json.loads((tmp_path / "tiles" / "tiles.json").read_text())
    assert len(index["tiles"]) == 1 and index["rejected"][0]["reason"].startswith("vegetation")


#: a georeferenced run's frame: UTM 31N minus an offset near Delft
GPS = {"method": "gps", "crs": "EPSG:32631", "offset": [600000.0, 5760000.0, 0.0], "vertical": "GPS altitude"}


def test_georeferenced_mesh_in_its_crs(tmp_path, capsys):
    """A mesh of `rooftops reconstruct` (PLY comments: EPSG:32631 minus an offset): the tiles carry the
    georeference on, the joined CityJSON is in EPSG:32631 and the GeoJSON in WGS84 (pyproj's)."""
    import pyproj

    from rooftops.core.georef import Georeference, georeference_comments, read_georeference
    from rooftops.synth.buildings import building_mesh

    g = Georeference.from_dict(GPS)
    b = building_mesh("gable", target_faces=6000, seed=2)
    mesh = tmp_path / "mesh.ply"
    write_labelled_ply(mesh, b.vertices, b.faces, {}, comments=georeference_comments(g))
    rec = tmp_path / "reconstruction.json"
    rec.write_text(json.dumps({"sparse": {}, "georeference": {**GPS, "gcps": []}}))
    tiles, buildings, out = tmp_path / "tiles", tmp_path / "buildings", tmp_path / "out"
    assert main(["tiles", str(mesh), "-o", str(tiles), "--set", "render=false", "--quiet"]) == 0
    index = json.loads((tiles / "tiles.json").read_text())
    assert index["georeference"] == GPS and len(index["tiles"]) == 1
    assert read_georeference(tiles / "b000.ply").to_dict() == GPS
    assert main(["segment", str(tiles / "b000.ply"), "-o", str(buildings / "b000"), "--quiet", "--set", "render.enabled=false"]) == 0
    assert main(["join", str(tiles), str(buildings), "-o", str(out), "--reconstruction", str(rec), "--quiet"]) == 0
    assert read_georeference(out / "segments.ply").to_dict() == GPS
    roofs = json.loads((out / "roofs.json").read_text())
    n_planes = len(roofs["planes"])
    assert n_planes >= 2
    # CityJSON in EPSG:32631: decoded vertices - offset = the roof outlines of roofs.json (model frame)
    path = out / "roofs.city.json"
    assert check_cityjson(path)[0] == []
    city = json.loads(path.read_text())
    assert city["metadata"]["referenceSystem"] == "https://www.opengis.net/def/crs/EPSG/0/32631"
    decoded = decoded_vertices(path)
    outline = np.concatenate([np.asarray(o["outer"]) for p in roofs["planes"] for o in p["outline"]])
    lo, hi = outline.min(axis=0) + g.offset, outline.max(axis=0) + g.offset
    assert (decoded[:, :2] >= lo[:2] - 2.0).all() and (decoded[:, :2] <= hi[:2] + 2.0).all()
    ext = np.asarray(city["metadata"]["geographicalExtent"])
    assert np.abs(ext[:2] - g.offset[:2]).max() < 100
    single = json.loads((buildings / "b000" / "roofs.city.json").read_text())  # the tile's own, same place
    sv = np.asarray(single["vertices"]) * single["transform"]["scale"] + single["transform"]["translate"]
    jv = np.asarray(city["vertices"]) * city["transform"]["scale"] + city["transform"]["translate"]
    assert np.abs(np.sort(sv, axis=0) - np.sort(jv, axis=0)).max() < 1e-6
    # GeoJSON in WGS84: pyproj's longitude, latitude of the CRS coordinates
    geo, local = (json.loads((out / n).read_text()) for n in ("roofs.geojson", "roofs_local.geojson"))
    to_wgs84 = pyproj.Transformer.from_crs("EPSG:32631", "EPSG:4326", always_xy=True)
    assert len(geo["features"]) == len(local["features"]) == n_planes
    for f, h in zip(geo["features"], local["features"]):
        xy = np.asarray(h["geometry"]["coordinates"][0]) + g.offset[:2]
        lon, lat = to_wgs84.transform(xy[:, 0], xy[:, 1])
        assert np.abs(np.asarray(f["geometry"]["coordinates"][0]) - np.c_[lon, lat]).max() < 2e-8
    # a reconstruction of another frame, or a synthetic ENU origin, does not apply to this mesh
    rec.write_text(json.dumps({"sparse": {}, "georeference": dict(GPS, offset=[600100.0, 5760000.0, 0.0])}))
    assert main(["join", str(tiles), str(buildings), "-o", str(tmp_path / "o2"), "--reconstruction", str(rec)]) == 2
    assert "is not that of the mesh" in capsys.readouterr().err
    rec.write_text(json.dumps({"origin": dict(zip(("latitude", "longitude", "altitude"), ORIGIN))}))
    assert main(["join", str(tiles), str(buildings), "-o", str(tmp_path / "o2"), "--reconstruction", str(rec)]) == 2
    assert "an ENU origin, but the mesh" in capsys.readouterr().err
    assert not (tmp_path / "o2").exists()
