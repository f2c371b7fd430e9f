"""City LoD2 models as labelled ground-truth meshes: the CityGML reader, the common
reader of CityGML / CityJSON, :func:`labelled_mesh` and ``rooftops truth``."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rooftops.cli import main
from rooftops.synth.citymodel import BuildingSkipped, CityModelError, labelled_mesh, read_city_buildings
from rooftops.synth.polymesh import newell_normal

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
CITYGML = DATA / "citygml"
BAG = DATA / "3dbag"

FILES = {"fuerth_lod2_111_buildings.gml": 111, "berlin_lod2_61_buildings.gml": 61, "tum_main_entrance_lod2_citygml3.gml": 1}


def _need(path: Path) -> Path:
    if not path.exists():
        pytest.skip(f"{path} not available")
    return path


@pytest.fixture(scope="module")
def parsed():
    """Buildings of each CityGML sample file (read once)."""
    cache = {}

    def get(name):
        if name not in cache:
            cache[name] = list(read_city_buildings(_need(CITYGML / name)))
        return cache[name]

    return get


@pytest.mark.parametrize("name", list(FILES))
def test_citygml_samples(parsed, name):
    buildings = parsed(name)
    assert len(buildings) == FILES[name]
    assert len({b.name for b in buildings}) == len(buildings)
    assert all(b.crs for b in buildings)
    roofs = [p for b in buildings for p in b.polygons if p.kind == "roof"]
    assert roofs and all(b.n_planes >= 1 for b in buildings)
    # rings face outwards: roofs up (one near-vertical Berlin "roof" sliver is within -0.1), grounds down
    nz = np.array([newell_normal(p.outer)[2] for p in roofs])
    assert (nz > -0.1).all() and (nz > 0).mean() > 0.99
    grounds = [p for b in buildings for p in b.polygons if p.kind == "ground"]
    assert all(newell_normal(p.outer)[2] < -0.9 for p in grounds)
    for b in buildings:  # local frame: world = local + origin
        lo = np.concatenate([p.outer for p in b.polygons]).min(axis=0)
        assert np.allclose(lo, 0, atol=1e-6) and b.origin.shape == (3,)
        assert {p.kind for p in b.polygons} <= {"roof", "wall", "ground"}
        assert sorted({p.plane for p in b.polygons if p.kind == "roof"}) == list(range(b.n_planes))


def test_berlin_roof_planes(parsed):
    buildings = parsed("berlin_lod2_61_buildings.gml")
    roofs = sum(p.kind == "roof" for b in buildings for p in b.polygons)
    planes = sum(b.n_planes for b in buildings)
    assert 240 <= roofs <= 249  # 249 RoofSurfaces, less degenerate slivers
    assert len(buildings) <= planes <= roofs
    assert buildings[0].crs == "EPSG:25833"


def test_tum_citygml3(parsed):
    (b,) = parsed("tum_main_entrance_lod2_citygml3.gml")
    assert b.name == "DEBY_LOD2_4959457"
    assert b.n_planes == 2
    assert sum(p.kind == "wall" for p in b.polygons) == 14 and sum(p.kind == "ground" for p in b.polygons) == 1
    assert any(p.holes for p in b.polygons)  # interior rings are read
    assert np.allclose(b.origin, [691009.16, 5335994.57, 515.042])


GABLE = """<?xml version="1.0" encoding="UTF-8"?>
<CityModel xmlns="http://www.opengis.net/citygml/2.0" xmlns:bldg="http://www.opengis.net/citygml/building/2.0"
    xmlns:gml="http://www.opengis.net/gml" xmlns:xlink="http://www.w3.org/1999/xlink">
 <gml:boundedBy><gml:Envelope srsName="EPSG:25832" srsDimension="3">
  <gml:lowerCorner>500000 5400000 300</gml:lowerCorner><gml:upperCorner>500010 5400006 306</gml:upperCorner>
 </gml:Envelope></gml:boundedBy>
 <cityObjectMember>
  <bldg:Building gml:id="gable">
   <bldg:lod2Solid><gml:Solid><gml:exterior><gml:CompositeSurface>
    <gml:surfaceMember xlink:href="#roof_n"/>
    <gml:surfaceMember><gml:Polygon gml:id="roof_n"><gml:exterior><gml:LinearRing>
     <gml:posList srsDimension="3">{roof_n}</gml:posList></gml:LinearRing></gml:exterior></gml:Polygon></gml:surfaceMember>
   </gml:CompositeSurface></gml:exterior></gml:Solid></bldg:lod2Solid>
   <bldg:boundedBy><bldg:RoofSurface gml:id="rs1"><bldg:lod2MultiSurface><gml:MultiSurface><gml:surfaceMember>
    <gml:Polygon><gml:exterior><gml:LinearRing>{roof_s_pos}</gml:LinearRing></gml:exterior></gml:Polygon>
   </gml:surfaceMember></gml:MultiSurface></bldg:lod2MultiSurface></bldg:RoofSurface></bldg:boundedBy>
   <bldg:boundedBy><bldg:RoofSurface gml:id="rs2"><bldg:lod2MultiSurface><gml:MultiSurface>
    <gml:surfaceMember xlink:href="#roof_n"/>
   </gml:MultiSurface></bldg:lod2MultiSurface></bldg:RoofSurface></bldg:boundedBy>
   {walls}
   <bldg:boundedBy><bldg:GroundSurface><bldg:lod2MultiSurface><gml:MultiSurface><gml:surfaceMember>
    <gml:Polygon><gml:exterior><gml:LinearRing><gml:posList>{ground}</gml:posList></gml:LinearRing></gml:exterior></gml:Polygon>
   </gml:surfaceMember></gml:MultiSurface></bldg:lod2MultiSurface></bldg:GroundSurface></bldg:boundedBy>
   <bldg:boundedBy><bldg:ClosureSurface><bldg:lod2MultiSurface><gml:MultiSurface><gml:surfaceMember>
    <gml:Polygon><gml:exterior><gml:LinearRing><gml:posList>{ground}</gml:posList></gml:LinearRing></gml:exterior></gml:Polygon>
   </gml:surfaceMember></gml:MultiSurface></bldg:lod2MultiSurface></bldg:ClosureSurface></bldg:boundedBy>
  </bldg:Building>
 </cityObjectMember>
 <cityObjectMember>
  <bldg:Building gml:id="with_part">
   <bldg:consistsOfBuildingPart><bldg:BuildingPart gml:id="part">
    <bldg:boundedBy><bldg:RoofSurface><bldg:lod2MultiSurface><gml:MultiSurface><gml:surfaceMember>
     <gml:Polygon><gml:exterior><gml:LinearRing><gml:posList>{flat}</gml:posList></gml:LinearRing></gml:exterior></gml:Polygon>
    </gml:surfaceMember></gml:MultiSurface></bldg:lod2MultiSurface></bldg:RoofSurface></bldg:boundedBy>
   </bldg:BuildingPart></bldg:consistsOfBuildingPart>
  </bldg:Building>
 </cityObjectMember>
</CityModel>
"""

_O = np.array([500000.0, 5400000.0, 300.0])


def _ring(points) -> str:
    pts = np.array(points, float) + _O
    return " ".join(f"{v:.3f}" for v in np.concatenate([pts, pts[:1]]).ravel())


def _wall(points) -> str:
    return ("<bldg:boundedBy><bldg:WallSurface><bldg:lod2MultiSurface><gml:MultiSurface><gml:surfaceMember><gml:Polygon>"
            f"<gml:exterior><gml:LinearRing><gml:posList>{_ring(points)}</gml:posList></gml:LinearRing></gml:exterior>"
            "</gml:Polygon></gml:surfaceMember></gml:MultiSurface></bldg:lod2MultiSurface></bldg:WallSurface></bldg:boundedBy>")


def gable_citygml() -> str:
    """A 10 x 6 m gable house (eaves 4 m, ridge 6 m), rings counter-clockwise from outside: the
    south roof inline as gml:pos, the north roof in the lod2Solid and referenced by xlink."""
    south = np.array([[0, 0, 4], [10, 0, 4], [10, 3, 6], [0, 3, 6]], float) + _O
    pos = "".join(f"<gml:pos>{p[0]:.3f} {p[1]:.3f} {p[2]:.3f}</gml:pos>" for p in np.concatenate([south, south[:1]]))
    walls = "".join(_wall(w) for w in (
        [[0, 0, 0], [10, 0, 0], [10, 0, 4], [0, 0, 4]],
        [[10, 6, 0], [0, 6, 0], [0, 6, 4], [10, 6, 4]],
        [[10, 0, 0], [10, 6, 0], [10, 6, 4], [10, 3, 6], [10, 0, 4]],
        [[0, 6, 0], [0, 0, 0], [0, 0, 4], [0, 3, 6], [0, 6, 4]]))
    return GABLE.format(roof_n=_ring([[10, 6, 4], [0, 6, 4], [0, 3, 6], [10, 3, 6]]), roof_s_pos=pos, walls=walls,
                        ground=_ring([[0, 0, 0], [0, 6, 0], [10, 6, 0], [10, 0, 0]]),
                        flat=_ring([[20, 0, 3], [26, 0, 3], [26, 5, 3], [20, 5, 3]]))


def test_handwritten_gable_with_xlink(tmp_path):
    path = tmp_path / "gable.gml"
    path.write_text(gable_citygml())
    gable, part = read_city_buildings(path)
    assert gable.name == "gable" and gable.crs == "EPSG:25832"
    kinds = [p.kind for p in gable.polygons]
    assert kinds.count("roof") == 2 and kinds.count("wall") == 4 and kinds.count("ground") == 1  # no ClosureSurface
    assert gable.n_planes == 2
    assert np.allclose(gable.origin, _O)
    assert sorted(round(a, 6) for a in gable.plane_areas()) == [round(10 * np.hypot(3, 2), 6)] * 2
    for p in gable.polygons:
        if p.kind == "roof":
            n = newell_normal(p.outer)
            assert n[2] > 0.8 and abs(n[1]) > 0.5
    m = labelled_mesh(gable, edge=0.5)
    assert set(np.unique(m.plane)) == {-1, 0, 1} and m.n_planes == 2
    roof_faces = m.kind == 2
    assert np.array_equal(roof_faces, m.plane >= 0)
    # the BuildingPart belongs to its building
    assert part.name == "with_part" and part.n_planes == 1 and len(part.polygons) == 1


def test_labelled_mesh_noise_and_cap(tmp_path):
    path = tmp_path / "gable.gml"
    path.write_text(gable_citygml())
    gable, part = read_city_buildings(path)
    a = labelled_mesh(gable, edge=0.5, seed=3)
    b = labelled_mesh(gable, edge=0.5, noise=0.03, seed=3)
    assert np.array_equal(a.faces, b.faces) and np.array_equal(a.plane, b.plane)
    d = b.vertices - a.vertices
    assert 0.02 < d.std() < 0.04
    with pytest.raises(BuildingSkipped, match="over the cap"):
        labelled_mesh(gable, edge=0.5, max_faces=100)
    part.polygons[0].kind, part.n_planes = "wall", 0
    with pytest.raises(BuildingSkipped, match="no roof"):
        labelled_mesh(part, edge=0.5)


def test_cityjson_through_the_common_reader():
    from rooftops.synth.cityjson import building_polygons, read_cityjson

    path = _need(BAG / "3dbag_2bldg.city.json")
    buildings = list(read_city_buildings(path))
    raw = read_cityjson(path)
    assert len(buildings) == len(raw) == 2
    for b, (ident, objects, vertices) in zip(buildings, raw):
        polys, n_planes, origin = building_polygons(objects, vertices, "2.2")
        assert b.name == ident and b.n_planes == n_planes >= 1 and len(b.polygons) == len(polys)
        assert np.array_equal(b.origin, origin)
        assert b.crs and "7415" in b.crs
    jl = _need(BAG / "3dbag_v20240420_delft_subset.city.jsonl")
    assert len(list(read_city_buildings(jl))) == 10


def test_cli_truth_tum(tmp_path, capsys):
    from rooftops.core.plyio import read_face_property, read_ply

    src = _need(CITYGML / "tum_main_entrance_lod2_citygml3.gml")
    out = tmp_path / "truth"
    assert main(["truth", str(src), "-o", str(out), "--edge", "1.0", "--noise", "0.03", "--seed", "2"]) == 0
    assert "DEBY_LOD2_4959457" in capsys.readouterr().err
    index = json.loads((out / "index.json").read_text())
    assert index["parameters"] == {"edge": 1.0, "noise": 0.03, "seed": 2, "lod": "2", "max_faces": 3_000_000}
    (entry,) = index["buildings"]
    assert entry["name"] == "DEBY_LOD2_4959457" and entry["n_planes"] == 2 and index["skipped"] == []
    assert entry["crs"].startswith("urn:adv:crs:ETRS89_UTM32")
    assert abs(entry["roof_area"] - sum(entry["plane_areas"])) < 1e-3 and min(entry["plane_areas"]) > 100
    ply = out / entry["file"]
    mesh = read_ply(ply)
    plane = read_face_property(ply, "gt_plane")
    kind = read_face_property(ply, "kind")
    assert len(mesh.faces) == len(plane) == entry["faces"]
    assert set(np.unique(plane)) == {-1, 0, 1}
    assert np.array_equal(plane >= 0, kind == 2)
    # rerun: the user's files stay, the earlier run's PLYs go
    (out / "notes.txt").write_text("mine")
    (out / "index.json").write_text(json.dumps({"buildings": [{"file": "old_building.ply"}]}))
    (out / "old_building.ply").write_text("stale")
    assert main(["truth", str(src), "-o", str(out), "--edge", "2.0", "--quiet"]) == 0
    assert sorted(p.name for p in out.iterdir()) == sorted(["index.json", "notes.txt", entry["file"]])


def test_cli_truth_bad_inputs(tmp_path, capsys):
    out = tmp_path / "out"
    not_xml = tmp_path / "bad.gml"
    not_xml.write_text("this is not XML\n")
    not_json = tmp_path / "bad.city.json"
    not_json.write_text("{ nope")
    empty_model = tmp_path / "empty.gml"
    empty_model.write_text('<CityModel xmlns="http://www.opengis.net/citygml/2.0"></CityModel>')
    other_xml = tmp_path / "other.xml"
    other_xml.write_text("<html><body/></html>")
    cases = [(tmp_path / "missing.gml", "no such file"), (not_xml, "not a well-formed XML"),
             (not_json, "not a CityJSON"), (empty_model, "no buildings with LoD2 roof"), (other_xml, "not CityGML")]
    for path, message in cases:
        assert main(["truth", str(path), "-o", str(out)]) == 2
        err = capsys.readouterr().err
        assert str(path) in err and message in err, err
        assert not out.exists()
        assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out")] == []
    for option in (["--edge", "0"], ["--edge", "-1"], ["--noise", "-0.1"]):
        assert main(["truth", str(not_xml), "-o", str(out), *option]) == 2
        assert "out of range" in capsys.readouterr().err and not out.exists()


def test_cli_truth_cut_off_file_writes_nothing(tmp_path, capsys):
    """A file cut off mid-way: the buildings before the cut are meshed, then the parse error
    leaves no outputs at all."""
    src = _need(CITYGML / "fuerth_lod2_111_buildings.gml")
    cut = tmp_path / "cut.gml"
    data = src.read_bytes()
    cut.write_bytes(data[: len(data) // 20])
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    assert main(["truth", str(cut), "-o", str(out), "--edge", "3"]) == 2
    err = capsys.readouterr().err
    assert "cut.gml" in err and "not a well-formed XML" in err and "faces" in err  # some were meshed first
    assert [p.name for p in out.iterdir()] == ["notes.txt"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".out")] == []


def test_city_model_errors_name_the_file(tmp_path):
    bad = tmp_path / "x.dat"
    bad.write_text("plain text")
    with pytest.raises(CityModelError, match="x.dat: not a city model"):
        list(read_city_buildings(bad))


def test_hole_touching_the_outer_ring():
    """A roof hole with a vertex on the outer ring (valid GML; a real Berlin roof has one) made
    Triangle crash on the repeated vertex: the vertex is moved 1 cm into the hole."""
    from rooftops.synth.citymodel import CityBuilding, _separate_touching_rings, local_polygons

    outer = np.array([[0, 0, 5], [10, 0, 5], [10, 10, 5], [0, 10, 5]], float)
    hole = np.array([[5, 0, 5], [4, 2, 5], [6, 2, 5]], float)
    polys, n_planes, origin = local_polygons([([outer, hole], "roof")])
    (fixed,) = _separate_touching_rings(polys)
    assert np.linalg.norm(fixed.holes[0][0] - polys[0].holes[0][0]) == pytest.approx(0.01)
    assert np.array_equal(fixed.holes[0][1:], polys[0].holes[0][1:])
    m = labelled_mesh(CityBuilding("touch", polys, n_planes, origin, None, "test"), edge=0.5)
    assert len(m.faces) > 100 and (m.plane == 0).all()


def _flat(xy, z=10.0, tilt=0.0):
    """A roof polygon over (k, 2) corners, its height rising by ``tilt`` per metre in y."""
    from rooftops.synth.polymesh import Polygon

    xy = np.asarray(xy, float)
    ring = np.column_stack([xy, z + tilt * xy[:, 1]])
    return Polygon(ring, "roof", newell_normal(ring), -1, [])


def test_coplanar_roof_polygons_joined_across_a_t_junction_and_a_few_centimetres():
    from rooftops.synth.cityjson import roof_planes, shared_edges

    # a: 0..4 x 0..2; b: 4..6 x 0..1 meets a along part of a's right edge (a T-junction);
    # c: 0..4 x 2..3 shares a's top edge, its vertices 3 cm higher (a modelling offset)
    a = _flat([[0, 0], [4, 0], [4, 2], [0, 2]])
    b = _flat([[4, 0], [6, 0], [6, 1], [4, 1]])
    c = _flat([[0, 2], [4, 2], [4, 3], [0, 3]], z=10.03)
    d = _flat([[6, 1], [8, 1], [8, 3], [6, 3]])  # touches b at one corner only
    polys = [a, b, c, d]
    pairs = shared_edges([[p.outer] for p in polys])
    assert sorted(map(tuple, pairs.tolist())) == [(0, 1), (0, 2)]
    assert roof_planes(polys) == 2 and a.plane == b.plane == c.plane != d.plane
    # a tilted neighbour (3 degrees) along the same edge is a plane of its own
    e = _flat([[0, 2], [4, 2], [4, 3], [0, 3]], z=10.0 - 2 * np.tan(np.radians(3)), tilt=np.tan(np.radians(3)))
    polys = [_flat([[0, 0], [4, 0], [4, 2], [0, 2]]), e]
    assert len(shared_edges([[p.outer] for p in polys])) == 1
    assert roof_planes(polys) == 2
    # 8 cm apart across the edge: not the same edge
    far = [_flat([[0, 0], [4, 0], [4, 2], [0, 2]]), _flat([[0, 2.08], [4, 2.08], [4, 3], [0, 3]])]
    assert len(shared_edges([[p.outer] for p in far])) == 0


def test_berlin_coplanar_polygons_a_few_centimetres_apart_are_one_plane(parsed):
    """Berlin DEB_LOD2_UUID_2e63cf9a: two pairs of RoofSurfaces 0.5° and 0.1° apart meet
    along an edge whose vertices differ by 2-5 cm in height; each pair is one plane (13
    planes read as 11)."""
    (b,) = [b for b in parsed("berlin_lod2_61_buildings.gml") if b.name.startswith("DEB_LOD2_UUID_2e63cf9a")]
    assert b.n_planes == 11
