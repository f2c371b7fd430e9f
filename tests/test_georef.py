"""core.georef: CRS parsing, WGS84 <-> CRS, the Georeference record and its PLY comments; a georeferenced
mesh through `rooftops segment` (CityJSON in the CRS, GeoJSON in WGS84) and the refusal of arbitrary scale."""

import json

import numpy as np
import pyproj
import pytest

from rooftops.cli import main
from rooftops.core.georef import (
    CRSError,
    Georeference,
    ScaleUnknownError,
    SCALE_REMEDY,
    crs_name,
    crs_to_wgs84,
    crs_uri,
    georeference_comments,
    parse_crs,
    read_georeference,
    wgs84_to_crs,
)
from rooftops.core.plyio import read_ply, read_ply_comments, write_ply

#: a gps georeference in UTM 31N (offset near Delft: 52.0 N, 4.46 E)
GPS = Georeference("gps", "EPSG:32631", (600000.0, 5760000.0, 0.0), "GPS altitude")


@pytest.mark.parametrize("text, code", [
    ("EPSG:32631", 32631), ("epsg:25832", 25832), ("WGS84 UTM 32N", 32632), ("WGS84 UTM 33S", 32733),
    ("  wgs84 utm 5n ", 32605), ("+proj=utm +zone=31 +datum=WGS84 +units=m +no_defs", 32631),
    ("+proj=tmerc +lat_0=0 +lon_0=4.5 +k=1 +x_0=100000 +y_0=0 +ellps=GRS80 +units=m +no_defs", None),
])
def test_parse_crs(text, code):
    crs = parse_crs(text)
    assert crs.is_projected
    if code is not None:
        assert crs.to_epsg() == code and crs_name(crs) == f"EPSG:{code}"
        assert crs_uri(crs) == f"https://www.opengis.net/def/crs/EPSG/0/{code}"
    else:
        assert crs.to_epsg() is None and crs_uri(crs) is None and crs_name(crs).startswith("+proj=tmerc")


@pytest.mark.parametrize("text, match", [
    ("not a crs", "not a coordinate reference system"), ("EPSG:4326", "not a projected CRS"),
    ("WGS84 UTM 61N", "not in 1..60"), ("EPSG:2263", "not metres"),  # NY Long Island, US survey feet
])
def test_parse_crs_refuses(text, match):
    with pytest.raises(CRSError, match=match):
        parse_crs(text)


def test_crs_round_trip_matches_pyproj():
    rng = np.random.default_rng(0)
    lla = np.c_[52.0 + rng.uniform(-0.05, 0.05, 200), 4.36 + rng.uniform(-0.05, 0.05, 200), rng.uniform(0, 80, 200)]
    crs = parse_crs("EPSG:32631")
    xyz = wgs84_to_crs(lla, crs)
    x, y = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32631", always_xy=True).transform(lla[:, 1], lla[:, 0])
    assert np.abs(xyz[:, 0] - x).max() < 1e-6 and np.abs(xyz[:, 1] - y).max() < 1e-6
    assert np.array_equal(xyz[:, 2], lla[:, 2])  # heights pass through
    back = crs_to_wgs84(xyz, crs)
    assert np.abs(back[:, :2] - lla[:, :2]).max() < 1e-10
    model = GPS.from_wgs84(lla)
    assert np.abs(model + GPS.offset - xyz).max() < 1e-6
    assert np.abs(GPS.to_wgs84(model) - lla).max() < 1e-9


def test_georeference_record():
    g = Georeference.from_dict(json.loads(json.dumps(GPS.to_dict())))
    assert (g.method, g.crs, g.vertical) == ("gps", "EPSG:32631", "GPS altitude") and np.array_equal(g.offset, GPS.offset)
    for bad, match in (({"method": "magic"}, "not one of"), ({"method": "gps"}, "needs CRS"),
                       ({"method": "none", "crs": "EPSG:32631"}, "takes no CRS"), ({"method": "scale", "offset": [1, 2]}, "3 finite")):
        with pytest.raises(ValueError, match=match):
            Georeference.from_dict(bad)
    with pytest.raises(ValueError, match="no CRS"):
        Georeference("scale").to_wgs84([0.0, 0.0, 0.0])


def test_require_metric():
    for g in (GPS, Georeference("gcp", "EPSG:32631"), Georeference("scale")):
        g.require_metric("mesh.ply")
    with pytest.raises(ScaleUnknownError) as exc:
        Georeference("none").require_metric("mesh.ply")
    text = str(exc.value)
    assert text.startswith("mesh.ply: ") and SCALE_REMEDY in text and "\n" not in text


@pytest.mark.parametrize("ascii", [False, True])
def test_ply_comment_round_trip(tmp_path, ascii):
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    path = tmp_path / "m.ply"
    write_ply(path, v, [[0, 1, 2]], comments=georeference_comments(GPS), ascii=ascii)
    assert read_ply(path).comments == read_ply_comments(path)
    g = read_georeference(path)
    assert (g.method, g.crs, g.vertical) == (GPS.method, GPS.crs, GPS.vertical) and np.array_equal(g.offset, GPS.offset)
    odd = Georeference("gps", "EPSG:32631", (600000.123456789, 5760000.000000001, -0.25))
    write_ply(path, v, [[0, 1, 2]], comments=odd.ply_comments(), ascii=ascii)
    assert np.array_equal(read_georeference(path).offset, odd.offset)  # repr: float64 exact
    write_ply(path, v, [[0, 1, 2]], ascii=ascii)  # a mesh of the user's own
    assert read_georeference(path) is None
    write_ply(path, v, [[0, 1, 2]], comments=["rooftops-georeference method gps", "rooftops-georeference offset 1 2"])
    with pytest.raises(ValueError, match="m.ply: bad rooftops-georeference"):
        read_georeference(path)


def test_read_georeference_of_a_run(tmp_path):
    rec = tmp_path / "reconstruction.json"
    rec.write_text(json.dumps({"sparse": {}, "georeference": {**GPS.to_dict(), "gcps": [], "rms_m": None}}))
    assert read_georeference(rec).crs == "EPSG:32631"
    rec.write_text(json.dumps({"sparse": {}}))
    assert read_georeference(rec) is None
    rec.write_text(json.dumps({"georeference": {"method": "gps"}}))
    with pytest.raises(ValueError, match="reconstruction.json: georeference: not a georeference"):
        read_georeference(rec)
    rec.write_text("{oops")
    with pytest.raises(ValueError, match="reconstruction.json: not valid JSON"):
        read_georeference(rec)


# --- a georeferenced mesh through `rooftops segment` ------------------------------------------------


@pytest.fixture(scope="module")
def house():
    from rooftops.synth.buildings import building_mesh

    return building_mesh("hip", target_faces=4000, seed=3)


def _segment(tmp_path, house, georeference, name="house"):
    path = tmp_path / f"{name}.ply"
    write_ply(path, house.vertices, house.faces, comments=georeference_comments(georeference))
    out = tmp_path / f"{name}_out"
    return path, out, main(["segment", str(path), "-o", str(out), "--quiet", "--set", "render.enabled=false"])


def _roof_points(roofs: dict) -> np.ndarray:
    return np.concatenate([np.asarray(r) for p in roofs["planes"] for o in p["outline"] for r in [o["outer"], *o["holes"]]])


def test_segment_in_a_crs(tmp_path, house):
    from scipy.spatial import cKDTree

    from .cityjson_check import check as check_cityjson
    from .cityjson_check import decoded_vertices

    _, out, rc = _segment(tmp_path, house, GPS)
    assert rc == 0
    assert read_georeference(out / "segments.ply").crs == "EPSG:32631"
    roofs = json.loads((out / "roofs.json").read_text())
    assert roofs["planes"]
    # CityJSON: in EPSG:32631, vertices = model coordinates + offset (to the 1 mm quantisation)
    path = out / "roofs.city.json"
    assert check_cityjson(path)[0] == []
    city = json.loads(path.read_text())
    assert city["metadata"]["referenceSystem"] == "https://www.opengis.net/def/crs/EPSG/0/32631"
    decoded = decoded_vertices(path)
    assert np.abs(decoded[:, :2] - GPS.offset[:2]).max() < 100  # placed at the offset, not at the origin
    roof_surface = np.asarray(city["vertices"], float) * city["transform"]["scale"] + city["transform"]["translate"]
    d, _ = cKDTree(_roof_points(roofs)).query(roof_surface[np.unique(np.concatenate(
        [np.ravel(b) for g in city["CityObjects"]["house"]["geometry"] for b, val in zip(g["boundaries"], g["semantics"]["values"])
         if g["semantics"]["surfaces"][val]["type"] == "RoofSurface"]))] - GPS.offset)
    assert d.max() <= 0.0005 * np.sqrt(3) + 1e-9
    # GeoJSON: WGS84 longitude, latitude of the CRS coordinates (RFC 7946); the model frame's beside it
    geo, local = (json.loads((out / n).read_text()) for n in ("roofs.geojson", "roofs_local.geojson"))
    assert local["rooftops_frame"]["wgs84"] is False and local["rooftops_frame"]["crs"] == "EPSG:32631"
    to_wgs84 = pyproj.Transformer.from_crs("EPSG:32631", "EPSG:4326", always_xy=True)
    assert len(geo["features"]) == len(local["features"]) == len(roofs["planes"])
    for f, g in zip(geo["features"], local["features"]):
        xy = np.asarray(g["geometry"]["coordinates"][0]) + GPS.offset[:2]
        lon, lat = to_wgs84.transform(xy[:, 0], xy[:, 1])
        lonlat = np.asarray(f["geometry"]["coordinates"][0])
        assert np.abs(lonlat - np.c_[lon, lat]).max() < 2e-8
        x, y = lonlat[:, 0], lonlat[:, 1]
        assert 0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) > 0  # right-hand rule


def test_segment_with_a_scale_only(tmp_path, house):
    _, out, rc = _segment(tmp_path, house, Georeference("scale"))
    assert rc == 0
    city = json.loads((out / "roofs.city.json").read_text())
    assert "referenceSystem" not in city["metadata"] and city["metadata"]["rooftops_georeference"]["method"] == "scale"
    geo = json.loads((out / "roofs.geojson").read_text())
    assert geo["rooftops_frame"]["wgs84"] is False and not (out / "roofs_local.geojson").exists()
    assert read_georeference(out / "segments.ply").method == "scale"


def test_unreferenced_mesh_as_before(tmp_path, house):
    _, out, rc = _segment(tmp_path, house, None)
    assert rc == 0
    city = json.loads((out / "roofs.city.json").read_text())
    assert "referenceSystem" not in city["metadata"] and "rooftops_georeference" not in city["metadata"]
    assert read_georeference(out / "segments.ply") is None
    assert json.loads((out / "roofs.geojson").read_text())["rooftops_frame"]["wgs84"] is False


@pytest.mark.parametrize("command", ["segment", "tiles"])
def test_arbitrary_scale_is_refused(tmp_path, house, capsys, command):
    path = tmp_path / "village.ply"
    write_ply(path, house.vertices, house.faces, comments=georeference_comments(Georeference("none")))
    out = tmp_path / "out"
    assert main([command, str(path), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"rooftops: error: {path}: ") and SCALE_REMEDY in err
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["village.ply"]
