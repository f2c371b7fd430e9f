"""Roof planes: classification, joins, attributes, outlines, roof types, and their files."""

import json
from dataclasses import asdict

import jsonschema
import numpy as np
import pytest

from rooftops.config import RoofConfig
from rooftops.core.mesh import Mesh
from rooftops.core.topology import face_normals
from rooftops.evaluate.metrics import plane_scores
from rooftops.roofs.planes import CLASSES, find_roof_planes
from rooftops.roofs.rooftype import roof_type
from rooftops.segment.pipeline import segment_mesh
from rooftops.synth.buildings import ARCHETYPES

from .cityjson_check import check as check_cityjson
from .conftest import NOISE, building, segmented

ROOF_TYPES = {
    "flat": "flat", "gable": "gable", "hip": "hip", "mansard": "mansard",
    "cross_gable": "complex", "dormer": "complex", "chimney": "gable", "complex": "complex",
}
#: (archetype, noise) pairs below the bar (see README, known limits)
SHORT = {("dormer", NOISE)}


def _scores(archetype, noise):
    b = building(archetype, noise)
    seg = segmented(archetype, noise)
    _, area = face_normals(building(archetype).vertices, b.faces)  # clean areas
    cfg = dict(overlap=0.5, relation=0.1, large_plane_area=10.0)
    return b, seg, plane_scores(b.plane, seg.roof_plane, area, **cfg)


@pytest.mark.parametrize(
    "archetype,noise",
    [
        pytest.param(a, n, marks=pytest.mark.xfail(reason="noisy dormer: one dormer plane merges with its front wall", strict=True))
        if (a, n) in SHORT else (a, n)
        for a in ARCHETYPES for n in (0.0, NOISE)
    ],
)
def test_roof_planes_of_test_buildings(archetype, noise):
    b, seg, s = _scores(archetype, noise)
    assert s["n_pred"] == s["n_truth"] == b.n_planes
    assert s["completeness"] == 1.0 and s["correctness"] == 1.0
    assert s["relations"]["1:1"] == b.n_planes
    assert seg.roofs.building["roof_type"] == ROOF_TYPES[archetype]


def test_gable_attributes():
    seg = segmented("gable")
    planes = seg.roofs.planes
    L, W, H, pitch = 16.0, 10.0, 6.0, 35.0
    ridge = H + W / 2 * np.tan(np.radians(pitch))
    true_area = L * (W / 2) / np.cos(np.radians(pitch))
    assert sorted(round(p["aspect_deg"]) % 360 for p in planes) == [0, 180]
    for p in planes:
        assert p["slope_deg"] == pytest.approx(pitch, abs=0.05)
        assert p["area"] == pytest.approx(true_area, rel=1e-3)
        assert p["mesh_area"] == pytest.approx(true_area, rel=1e-3)
        assert p["footprint_area"] == pytest.approx(L * W / 2, rel=1e-3)
        assert p["min_height"] == pytest.approx(H, abs=1e-6) and p["max_height"] == pytest.approx(ridge, abs=1e-6)
        assert p["rms"] < 1e-6
        (poly,) = p["outline"]
        outer = np.array(poly["outer"])
        assert len(outer) == 4 and poly["holes"] == []
        n = np.array(p["normal"])
        assert np.abs(outer @ n - p["offset"]).max() < 1e-9  # exactly on the plane
        # counter-clockwise seen from above the plane
        e = np.roll(outer, -1, axis=0) - outer
        assert np.cross(outer - outer.mean(axis=0), e).sum(axis=0) @ n > 0
        assert p["adjacent"] == [1 - p["id"]]
    b = seg.roofs.building
    assert b["roof_plane_count"] == 2 and b["roof_area"] == pytest.approx(2 * true_area, rel=1e-3)
    assert b["roof_type_code"] == "1030"
    assert b["eave_height"] == pytest.approx(H) and b["ridge_height"] == pytest.approx(ridge)
    assert b["ground_height"] == pytest.approx(0.0, abs=1e-9)
    assert b["segment_classes"]["ground"] == 1 and b["segment_classes"]["wall"] == 4


def test_noisy_areas_are_not_inflated():
    """The outline area stays near the true one where the noisy faces' area does not."""
    seg = segmented("gable", NOISE)
    true_area = 16.0 * 5.0 / np.cos(np.radians(35.0))
    for p in seg.roofs.planes:
        assert p["area"] == pytest.approx(true_area, rel=0.04)
        assert p["mesh_area"] > 1.08 * true_area


@pytest.mark.parametrize("noise", [0.0, NOISE])
def test_chimney_is_a_roof_object_and_a_hole(noise):
    seg = segmented("chimney", noise)
    r = seg.roofs
    assert len(r.planes) == 2 and len(r.objects) == 1
    (obj,) = r.objects
    assert obj["max_height"] == pytest.approx(10.2, abs=0.3)
    assert 3.0 < obj["area"] < 15.0  # 4 sides of ~0.9 x 2.3 m and a 0.81 m2 cap
    south = next(p for p in r.planes if round(p["aspect_deg"]) % 360 == 180)
    assert sum(len(o["holes"]) for o in south["outline"]) == 1
    assert all(CLASSES[r.segment_class[s]] == "object" for s in obj["segments"])


def test_a_tank_on_a_flat_roof_is_a_roof_object():
    """A 2.2 x 2.2 x 1.8 m water tank on a flat roof (the `street` preset's clutter): its lid
    and walls are one roof object, not a 4.8 m² roof plane.  The flat roof itself touched only
    walls (the building's and the tank's), so it joined the part groups as a "lid" and the
    whole building was one group, too large for an object: no lid is larger than an object."""
    from rooftops.synth.scene import BuildingSpec, Clutter, SceneSpec, build_scene

    tank = Clutter("tank", 0, (0.5, 0.5), (2.2, 2.2), 1.8)
    scene = build_scene(SceneSpec((BuildingSpec("flat", clutter=(tank,)),), trees=0, cars=0, seed=0), 0.5)
    seg = segment_mesh(scene.vertices, scene.faces)
    assert len(seg.roofs.planes) == 1 and len(seg.roofs.objects) == 1
    assert seg.roofs.objects[0]["area"] == pytest.approx(2.2 * 2.2 + 4 * 2.2 * 1.8, rel=0.1)


def test_parapet_cap_is_not_a_plane():
    seg = segmented("flat")
    assert len(seg.roofs.planes) == 1
    assert seg.roofs.planes[0]["area"] == pytest.approx((18 - 0.7) * (12 - 0.7), rel=1e-3)


def _roofs_for(label, b, config=RoofConfig()):
    return find_roof_planes(Mesh(b.vertices, b.faces, scale=0.15), label, **asdict(config))


def test_coplanar_segments_join_and_a_spanning_segment_stays():
    b = building("gable")
    seg = segmented("gable")
    label = seg.segment.copy()
    roof0 = seg.roofs.segment_plane == 0
    (s0,) = np.flatnonzero(roof0)
    centre_x = b.vertices[b.faces].mean(axis=1)[:, 0]
    split = (label == s0) & (centre_x < 8.0)
    label[split] = label.max() + 1
    r = _roofs_for(label, b)
    assert len(r.planes) == 2  # the two halves are one plane again
    assert sorted(len(p["segments"]) for p in r.planes) == [1, 2]
    # one segment over both roof planes: a defect that must stay visible
    label = seg.segment.copy()
    label[np.isin(label, np.flatnonzero(seg.roofs.segment_plane >= 0))] = label.max() + 1
    _, label = np.unique(label, return_inverse=True)
    _, area = face_normals(b.vertices, b.faces)
    # its normals disagree (spread 35 degrees): no roof plane, both true planes missed
    r = _roofs_for(label, b)
    s = plane_scores(b.plane, r.segment_plane[label], area, overlap=0.5, relation=0.1, large_plane_area=10.0)
    assert s["tp"] == 0 and s["fn"] == 2 and s["relations"]["1:0"] == 2
    # taken as a plane nevertheless, it is an under-segmentation
    r = _roofs_for(label, b, RoofConfig(max_normal_spread_deg=90.0, max_rms=1e9, max_rms_factor=1e9))
    s = plane_scores(b.plane, r.segment_plane[label], area, overlap=0.5, relation=0.1, large_plane_area=10.0)
    assert s["relations"]["N:1"] == 1 and s["tp"] <= 1 and s["fn"] >= 1


@pytest.mark.parametrize(
    "slope,aspect,adjacent,expected",
    [
        ([], [], [], "none"),
        ([0.5], [0], [[0]], "flat"),
        ([1.0, 2.0], [0, 90], [[0, 0], [0, 0]], "flat"),
        ([20.0], [135], [[0]], "shed"),
        ([35, 35], [10, 190], [[0, 1], [1, 0]], "gable"),
        ([35, 35], [10, 190], [[0, 0], [0, 0]], "complex"),  # not adjacent
        ([35, 60], [10, 190], [[0, 1], [1, 0]], "complex"),  # different pitch
        ([30] * 4, [0, 90, 180, 270], [[0, 1, 0, 1], [1, 0, 1, 0], [0, 1, 0, 1], [1, 0, 1, 0]], "hip"),
        ([20, 20, 70, 70], [0, 180, 0, 180], [[0, 1, 1, 0], [1, 0, 0, 1], [1, 0, 0, 0], [0, 1, 0, 0]], "mansard"),
        ([20] * 4 + [70] * 4, [0, 90, 180, 270] * 2, np.ones((8, 8)) - np.eye(8), "mansard"),
        ([30, 30, 30], [0, 90, 180], np.ones((3, 3)) - np.eye(3), "complex"),
        ([30, 0.0], [0, 0], [[0, 1], [1, 0]], "complex"),
        ([30] * 4, [0, 45, 180, 270], np.ones((4, 4)) - np.eye(4), "complex"),
    ],
)
def test_roof_type_rules(slope, aspect, adjacent, expected):
    adj = np.asarray(adjacent, dtype=bool).reshape(len(slope), len(slope))
    assert roof_type(np.asarray(slope, float), np.asarray(aspect, float), adj, RoofConfig()) == expected


# --- the files ------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def chimney_outdir(tmp_path_factory):
    from rooftops.cli import main
    from rooftops.core.plyio import write_labelled_ply
    from rooftops.synth.buildings import building_mesh

    d = tmp_path_factory.mktemp("chimney")
    b = building_mesh("chimney", target_faces=30_000, seed=3)
    write_labelled_ply(d / "chimney.ply", b.vertices, b.faces, {"gt_plane": b.plane})
    assert main(["segment", str(d / "chimney.ply"), "-o", str(d / "out"), "--quiet"]) == 0
    return d / "out"


def test_roofs_json_matches_its_schema(chimney_outdir):
    from rooftops.export.segmentation import roofs_schema

    doc = json.loads((chimney_outdir / "roofs.json").read_text())
    jsonschema.validate(doc, roofs_schema())
    assert doc["building"]["roof_plane_count"] == 2 and len(doc["objects"]) == 1
    bad = dict(doc, planes=[dict(doc["planes"][0], slope_deg=120.0)])
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, roofs_schema())


def test_cityjson_is_valid(chimney_outdir):
    from cityjson_lib import CityModel

    path = chimney_outdir / "roofs.city.json"
    errors, warnings = check_cityjson(path)
    assert errors == [] and warnings == []
    summary = CityModel.parse_document_bytes(path.read_bytes()).summary()
    assert summary.cityobject_count == 2  # the building and its chimney
    doc = json.loads(path.read_text())
    assert doc["version"] == "2.0"
    building = doc["CityObjects"]["chimney"]
    (geom,) = building["geometry"]
    types = [geom["semantics"]["surfaces"][v]["type"] for v in geom["semantics"]["values"]]
    assert types.count("RoofSurface") == 2
    assert types.count("GroundSurface") == 1 and types.count("WallSurface") >= 4
    assert building["attributes"]["roofType"] == "1030"
    (child,) = building["children"]
    assert doc["CityObjects"][child]["type"] == "BuildingInstallation"
    # vertices back in metres: the ground surface lies at z = 0
    t = doc["transform"]
    v = np.asarray(doc["vertices"]) * t["scale"] + t["translate"]
    ground = geom["boundaries"][types.index("GroundSurface")][0]
    assert np.abs(v[ground, 2]).max() < 1e-3


def test_cityjson_checker_catches_errors(chimney_outdir, tmp_path):
    doc = json.loads((chimney_outdir / "roofs.city.json").read_text())
    doc["CityObjects"]["chimney"]["geometry"][0]["semantics"]["values"][0] = 99
    bad = tmp_path / "bad.city.json"
    bad.write_text(json.dumps(doc))
    errors, _ = check_cityjson(bad)
    assert any("out of range" in e for e in errors)


def test_geojson(chimney_outdir):
    doc = json.loads((chimney_outdir / "roofs.geojson").read_text())
    assert doc["type"] == "FeatureCollection" and len(doc["features"]) == 2
    for f in doc["features"]:
        assert f["geometry"]["type"] == "Polygon"
        ring = np.asarray(f["geometry"]["coordinates"][0])
        assert (ring[0] == ring[-1]).all() and ring.shape[1] == 2
        x, y = ring[:, 0], ring[:, 1]
        assert 0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) > 0  # right-hand rule (RFC 7946)
        assert {"slope_deg", "aspect_deg", "area", "footprint_area"} <= set(f["properties"])
    south = [f for f in doc["features"] if round(f["properties"]["aspect_deg"]) == 180]
    assert len(south[0]["geometry"]["coordinates"]) == 2  # the chimney's hole


def test_renders(chimney_outdir):
    import cv2

    for name in ("segments.png", "roofs.png"):
        img = cv2.imread(str(chimney_outdir / name))
        assert img is not None and img.shape == (900, 1200, 3)
        assert len(np.unique(img.reshape(-1, 3), axis=0)) >= 5  # segments in several colours and shades
        assert (img != 255).any(axis=2).mean() > 0.1  # the building fills a good part of the view


def test_small_candidates_must_border_walls_or_roofs():
    """A 3 m² up-facing patch bordered by a tree crown's other bits is no roof; the same
    patch on a main roof (a dormer plane) is one."""
    from rooftops.roofs.planes import (
        OTHER,
        ROOF,
        Adjacency,
        SegmentPlanes,
        classify_segments,
    )

    up, down, side = [0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]
    # 0 ground, 1 main roof, 2 wall, 3 patch in a crown, 4 crown bit (faces down),
    # 5 dormer plane, 6 dormer wall (under the dormer plane, on the main roof)
    area = np.array([500.0, 100.0, 40.0, 3.0, 3.0, 3.0, 1.5])
    normal = np.array([up, [0.0, 0.6, 0.8], side, [0.0, 0.3, 0.95], down, [0.5, 0.0, 0.87], side])
    centre = np.array([[0, 0, 0.1], [0, 0, 6], [0, 0, 3], [12, 0, 5], [12, 0, 4.5], [0, 2, 6.5], [0, 2, 6.0]])
    planes = SegmentPlanes(area, normal, centre, np.einsum("ij,ij->i", normal, centre), np.zeros(7), np.zeros(7), None,
                           np.full(7, 100))
    i, j = np.array([0, 1, 3, 1, 1, 5]), np.array([2, 2, 4, 5, 6, 6])
    adj = Adjacency(i, j, np.array([40.0, 20.0, 5.0, 3.0, 2.0, 2.0]), np.array([0.0, 5.0, 5.0, 6.0, 5.8, 6.6]),
                    np.zeros(7, dtype=bool) | (np.arange(7) == 0), np.array([80.0, 40.0, 20.0, 5.0, 6.0, 5.0, 5.0]))
    cls, rules = classify_segments(planes, adj, (0.0, 8.0), 0.2, RoofConfig())
    assert cls[1] == ROOF and cls[5] == ROOF
    assert not rules["carried"][3] and rules["carried"][5] and all(ok[3] for name, ok in rules.items() if name != "carried")
    assert cls[3] == OTHER
    # with the rule off the crown patch passes
    assert classify_segments(planes, adj, (0.0, 8.0), 0.2, RoofConfig(isolated_max_area=0.0))[0][3] == ROOF


def test_a_spike_below_the_ground_does_not_lift_it():
    """A reconstruction outlier (one vertex of the ground apron 1.3 m down, its six faces a
    fraction of a m²) sets the mesh's lowest point; the ground rule measures from the lowest
    point of the segments of at least ``roof.min_area``, so the apron stays ground and the
    building's ground height stays at the apron (the demo's dormer tile: a car roof 1.4 m up
    passed the height rule when it was measured from the spike)."""
    from rooftops.roofs.planes import GROUND, surface_z_range
    from rooftops.segment.pipeline import segment_mesh

    b = building("gable")
    v = b.vertices.copy()
    ground = np.flatnonzero(np.abs(v[:, 2]) < 1e-9)
    spike = ground[np.argmin(np.abs(v[ground, 0] - v[ground, 0].mean() - 7.0))]  # inside the apron, not on its rim
    v[spike, 2] = -1.3
    seg = segment_mesh(v, b.faces)
    assert seg.roofs.building["ground_height"] == pytest.approx(0.0, abs=0.05)
    apron = np.bincount(seg.segment[b.kind == 0], minlength=len(seg.segments)).argmax()
    assert seg.roofs.segment_class[apron] == GROUND
    assert len(seg.roofs.planes) == 2
    # the function itself: the large segments' lowest point, else the mesh's
    lowest, highest, area = np.array([0.0, -1.3, 3.0]), np.array([0.5, -1.0, 8.0]), np.array([100.0, 0.2, 20.0])
    assert surface_z_range(lowest, highest, area, 1.0) == (0.0, 8.0)
    assert surface_z_range(lowest, highest, area, 500.0) == (-1.3, 8.0)


def test_a_coarse_small_plane_passes_the_area_rule_when_well_determined():
    """At 52 cm edges, 20 edges² is 5.4 m²: a 2.8 m² dormer slope of 12 triangles passes the
    area rule as a well-determined plane (normal standard error under 3°), the same slope
    in 4 triangles (under 6) or bent by 15 cm does not, and with the rule off neither does."""
    from rooftops.roofs.planes import Adjacency, classify_segments, segment_planes

    def patch(nx, ny, x0, bend=0.0):
        # a 1.4 x 2 m (2.8 m²) patch tilted 30° about x, nx x ny cells of two triangles
        gx, gy = np.meshgrid(np.linspace(0, 1.4, nx + 1), np.linspace(0, 2.0 * np.cos(np.radians(30.0)), ny + 1), indexing="ij")
        z = gy * np.tan(np.radians(30.0)) + 5.0 + bend * ((gx - 0.7) ** 2 - 0.16) / 0.33
        v = np.stack([gx.ravel() + x0, gy.ravel(), z.ravel()], axis=1)
        idx = np.arange(v.shape[0]).reshape(nx + 1, ny + 1)
        a, b, c, d = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
        return v, np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])

    parts = [patch(3, 2, 0.0), patch(1, 2, 3.0), patch(3, 2, 6.0, bend=0.15)]
    v = np.concatenate([p[0] for p in parts])
    offsets = np.cumsum([0] + [len(p[0]) for p in parts[:-1]])
    f = np.concatenate([p[1] + o for p, o in zip(parts, offsets)])
    label = np.repeat(np.arange(3), [len(p[1]) for p in parts])
    assert np.bincount(label).tolist() == [12, 4, 12]
    planes = segment_planes(Mesh(v, f), label)
    assert np.allclose(planes.area[:2], 2.8) and planes.area[2] == pytest.approx(2.9, abs=0.1)
    adj = Adjacency(np.zeros(0, int), np.zeros(0, int), np.zeros(0), np.zeros(0), np.zeros(3, bool), np.full(3, 6.8))
    _, rules = classify_segments(planes, adj, (0.0, 7.0), 0.52, RoofConfig())
    assert rules["area"].tolist() == [True, False, False]
    _, rules = classify_segments(planes, adj, (0.0, 7.0), 0.52, RoofConfig(small_plane_normal_error_deg=0.0))
    assert not rules["area"].any()


def test_the_step_between_two_levels_side_by_side_is_their_height_difference():
    from rooftops.roofs.planes import _level_step

    # two flat 20 x 20 m roofs side by side, 0.4 m apart in height; normals known to 0.1°
    up = np.array([0.0, 0.0, 1.0])
    a, b = 400.0, 400.0
    first_a, first_b = a * np.array([10.0, 10.0, 5.0]), b * np.array([30.0, 10.0, 5.4])
    assert _level_step(a, b, first_a, first_b, up, up, 0.1) == pytest.approx(0.4 - 20 * np.tan(np.radians(0.1)))
    # one plane in two pieces whose normals differ within their uncertainty: no step
    tilt = np.array([np.sin(np.radians(0.5)), 0.0, np.cos(np.radians(0.5))])
    first_b = b * np.array([30.0, 10.0, 5.0 + 20 * np.tan(np.radians(0.5))])
    assert _level_step(a, b, first_a, first_b, tilt, tilt, 1.0) <= 0.0


def test_outlines_keep_the_polygons_of_self_touching_loops_and_small_planes():
    from rooftops.roofs.outline import loops_to_polygon

    # two squares touching at a corner, with a spike out and back: make_valid gives a
    # collection of a MultiPolygon and a LineString
    loop = np.array([(0, 0), (1, 0), (1, 1), (2, 1), (2, 2), (1, 2), (1, 1), (0, 1), (-0.5, 1), (0, 1)], float)
    assert np.isclose(loops_to_polygon([loop], 0.01, 0.5, 1e-4).area, 2.0)
    # a plane smaller than the part limit keeps its largest part
    assert np.isclose(loops_to_polygon([np.array([(0, 0), (1, 0), (1, 0.5), (0, 0.5)], float)], 0.01, 3.0, 1e-4).area, 0.5)
