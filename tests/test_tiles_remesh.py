"""Tiles meshed again from the dense points (`rooftops tiles --points`): the density follows the points, every
roof plane of 10 m² or more gets plenty of triangles, tree crowns beside a house are left out, and the join puts
the scene back together from the tiles' own meshes and the rest of the scene mesh."""

import json

import numpy as np
import pytest

from rooftops.cli import main
from rooftops.config import TileConfig
from rooftops.core.mesh import face_areas
from rooftops.core.plyio import read_face_property, read_ply
from rooftops.core.topology import face_normals
from rooftops.recon.fusion import PointCloud, read_point_cloud, write_point_cloud
from rooftops.recon.meshing import point_spacing
from rooftops.synth.scene import SCENE_KINDS, build_scene, random_scene
from rooftops.tiles.remesh import EDGE_SPACINGS, poisson_depth, target_edge
from rooftops.tiles.split import REST_FILE, SOURCE_FACE, write_tiles

TREE, ROOF = SCENE_KINDS.index("tree"), SCENE_KINDS.index("roof")
#: colour of each scene kind (ground, wall, roof, object, tree, car): a green tree, a red roof, a grey ground
KIND_RGB = np.array([[120, 118, 110], [200, 195, 185], [150, 70, 55], [90, 90, 90], [60, 120, 40], [40, 40, 160]], np.uint8)


def sample_points(scene, spacing: float, noise: float, seed: int = 0) -> PointCloud:
    """Points on the scene's surface, about ``spacing`` apart (area / spacing² of them, uniformly at random),
    with face normals, colours by kind, and Gaussian ``noise`` (m) along the normal."""
    rng = np.random.default_rng(seed)
    normal, area = face_normals(scene.vertices, scene.faces)
    n = int(area.sum() / spacing**2)
    face = rng.choice(len(area), size=n, p=area / area.sum())
    u, v = rng.random(n), rng.random(n)
    flip = u + v > 1
    u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
    tri = scene.vertices[scene.faces[face]]
    pts = tri[:, 0] + u[:, None] * (tri[:, 1] - tri[:, 0]) + v[:, None] * (tri[:, 2] - tri[:, 0])
    pts += rng.normal(0.0, noise, n)[:, None] * normal[face]
    return PointCloud(pts, normal[face], KIND_RGB[scene.kind[face]], np.ones(n, np.int32))


@pytest.fixture(scope="module")
def scene_files(tmp_path_factory):
    """A gable and a hip house with trees on a coarse scene mesh (2 m triangles), and its points at 10 and 20 cm."""
    from dataclasses import replace

    from rooftops.core.plyio import write_ply

    tmp = tmp_path_factory.mktemp("remesh")
    spec = replace(random_scene(["gable", "hip"], seed=5, trees=6, cars=0), ground_extent=10.0)
    truth = build_scene(spec, 0.5)
    coarse = build_scene(spec, 2.0)
    colours = np.zeros((len(coarse.vertices), 3), np.uint8)
    colours[coarse.faces.reshape(-1)] = np.repeat(KIND_RGB[coarse.kind], 3, axis=0)
    write_ply(tmp / "scene.ply", coarse.vertices, coarse.faces, vertex_colours=colours, face_properties={"kind": coarse.kind})
    for s in (0.1, 0.2):
        write_point_cloud(tmp / f"points_{s}.ply", sample_points(truth, s, 0.01))
    return truth, tmp


@pytest.fixture(scope="module")
def tiled(scene_files):
    """tiles.json of the scene's tiles from the points at 10 and 20 cm."""
    truth, tmp = scene_files
    return {s: write_tiles(tmp / "scene.ply", tmp / f"tiles_{s}", points=tmp / f"points_{s}.ply") for s in (0.1, 0.2)}


def _tile_faces_by_plane(truth, path):
    """Faces and area of a tile's mesh per truth roof plane (by the nearest truth face centroid)."""
    from scipy.spatial import cKDTree

    mesh = read_ply(path)
    centre = mesh.vertices[mesh.faces].mean(axis=1)
    _, near = cKDTree(truth.vertices[truth.faces].mean(axis=1)).query(centre)
    plane = truth.plane[near]
    return plane, face_areas(mesh.vertices, mesh.faces), mesh


def test_density_follows_the_points(scene_files, tiled):
    truth, tmp = scene_files
    edges = {}
    for s, rec in tiled.items():
        assert len(rec["tiles"]) == 2 and rec["rest"]["file"] == REST_FILE
        for t in rec["tiles"]:
            assert t["source"] == "points"
            stats = t["mesh"]
            # the sampling distance of the points is measured (uniform random points: within 25 %)
            assert 0.75 * s <= stats["spacing_m"] <= 1.25 * s
            assert stats["edge_m"] == pytest.approx(EDGE_SPACINGS * stats["spacing_m"], rel=1e-3)
            assert 0.7 * stats["edge_m"] <= stats["median_edge_m"] <= 1.2 * stats["edge_m"]
            plane, area, mesh = _tile_faces_by_plane(truth, tmp / f"tiles_{s}" / t["file"])
            assert mesh.vertex_colours is not None
            # every roof plane of 10 m² or more on the tile: at least 100 triangles
            truth_area = np.bincount(truth.plane[truth.plane >= 0], face_areas(truth.vertices, truth.faces)[truth.plane >= 0])
            mine = np.unique(plane[plane >= 0])
            for p in mine[truth_area[mine] >= 10.0]:
                assert (plane == p).sum() >= 100, (s, t["name"], p)
            edges.setdefault(s, []).append(stats["median_edge_m"])
    # twice the spacing, about twice the edge
    assert 1.6 <= np.mean(edges[0.2]) / np.mean(edges[0.1]) <= 2.4


def test_tree_crowns_left_out_and_rest(scene_files, tiled):
    """Tree crowns that join a house's footprint are no part of its tile's mesh; rest.ply holds the scene's
    other faces, and with max_vegetation_share 1 the crowns stay."""
    truth, tmp = scene_files
    rec = tiled[0.2]
    green = 0.0
    for t in rec["tiles"]:
        plane, area, mesh = _tile_faces_by_plane(truth, tmp / "tiles_0.2" / t["file"])
        rgb = mesh.vertex_colours[mesh.faces].mean(axis=1)
        green += area[(rgb[:, 1] > rgb[:, 0] + 30)].sum()
    rest = read_face_property(tmp / "tiles_0.2" / REST_FILE, SOURCE_FACE)
    assert len(rest) == rec["rest"]["faces"] and np.all(np.diff(rest) > 0)
    keep = write_tiles(tmp / "scene.ply", tmp / "tiles_keep", TileConfig(max_vegetation_share=1.0), points=tmp / "points_0.2.ply")
    kept = 0.0
    for t in keep["tiles"]:
        mesh = read_ply(tmp / "tiles_keep" / t["file"])
        rgb = mesh.vertex_colours[mesh.faces].mean(axis=1)
        kept += face_areas(mesh.vertices, mesh.faces)[rgb[:, 1] > rgb[:, 0] + 30].sum()
    # the scene's trees beside the houses: 155 m² of crowns in the tiles without the rule, under 2 m² with it
    assert kept > 50.0 and green < 0.05 * kept


def test_cli_segment_join(scene_files, tmp_path):
    """tiles --points -> segment each tile -> join: the roof planes of both houses, the scene from rest + tiles."""
    truth, tmp = scene_files
    assert main(["tiles", str(tmp / "scene.ply"), "--points", str(tmp / "points_0.2.ply"), "-o", str(tmp_path / "tiles"),
                 "--threads", "2", "--quiet"]) == 0
    index = json.loads((tmp_path / "tiles" / "tiles.json").read_text())
    for t in index["tiles"]:
        assert main(["segment", str(tmp_path / "tiles" / t["file"]), "-o", str(tmp_path / "b" / t["name"]), "--quiet"]) == 0
    assert main(["join", str(tmp_path / "tiles"), str(tmp_path / "b"), "-o", str(tmp_path / "out"), "--quiet"]) == 0
    roofs = json.loads((tmp_path / "out" / "roofs.json").read_text())
    assert [b["roof_plane_count"] for b in roofs["buildings"]] == list(truth.planes_per_building)
    joined = read_ply(tmp_path / "out" / "segments.ply")
    assert len(joined.faces) == index["rest"]["faces"] + sum(t["faces"] for t in index["tiles"])
    building = joined.face_label("building")
    for t in index["tiles"]:
        assert (building == t["id"]).sum() == t["faces"]
    # the same tiles from one worker process
    assert main(["tiles", str(tmp / "scene.ply"), "--points", str(tmp / "points_0.2.ply"), "-o", str(tmp_path / "tiles1"),
                 "--threads", "1", "--quiet"]) == 0
    for t in index["tiles"]:
        a, b = read_ply(tmp_path / "tiles" / t["file"]), read_ply(tmp_path / "tiles1" / t["file"])
        assert np.array_equal(a.faces, b.faces) and np.array_equal(a.vertices, b.vertices)


def test_points_errors(scene_files, tmp_path):
    """A points file that is no fused cloud, or of another frame, is refused before anything is written."""
    truth, tmp = scene_files
    assert main(["tiles", str(tmp / "scene.ply"), "--points", str(tmp / "scene.ply"), "-o", str(tmp_path / "t")]) == 2
    assert not (tmp_path / "t").exists()
    cloud = read_point_cloud(tmp / "points_0.2.ply")
    from rooftops.core.georef import Georeference, georeference_comments

    geo = Georeference("gps", "EPSG:32632", np.array([500000.0, 5000000.0, 0.0]))
    write_point_cloud(tmp_path / "geo.ply", cloud, comments=georeference_comments(geo))
    code = main(["tiles", str(tmp / "scene.ply"), "--points", str(tmp_path / "geo.ply"), "-o", str(tmp_path / "t")])
    assert code == 2 and not (tmp_path / "t").exists()
    assert main(["tiles", str(tmp / "scene.ply"), "--points", str(tmp / "points_0.2.ply"), "-o", str(tmp_path / "t"),
                 "--threads", "-1"]) == 2


def test_edge_and_depth_rules():
    """The edge: mesh_edge, else EDGE_SPACINGS x spacing, grown to the face cap; the depth: a cell of the edge or finer."""
    assert target_edge(0.05, 10_000, TileConfig()) == pytest.approx(EDGE_SPACINGS * 0.05)
    assert target_edge(0.05, 10_000, TileConfig(mesh_edge=0.3)) == pytest.approx(0.3)
    big = target_edge(0.05, 100_000_000, TileConfig(max_tile_faces=1000))  # 250 000 m² in 1000 faces
    assert big * big * np.sqrt(3) / 4 * 1000 == pytest.approx(100_000_000 * 0.05**2)
    assert poisson_depth(30.0, 0.15) == 8  # 33 m / 256 = 13 cm
    assert poisson_depth(1e5, 0.01) == 11 and poisson_depth(1.0, 1.0) == 6
    rng = np.random.default_rng(0)
    grid = np.stack(np.meshgrid(np.arange(200) * 0.07, np.arange(200) * 0.07), -1).reshape(-1, 2)
    assert point_spacing(np.c_[grid, rng.normal(0, 0.001, len(grid))]) == pytest.approx(0.07, rel=0.15)
