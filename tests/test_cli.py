"""`rooftops segment` end to end: formats, outputs, and bad input."""

import json
import subprocess
import sys

import numpy as np
import pytest
import trimesh

from rooftops.cli import main
from rooftops.core.plyio import read_face_property

from .conftest import building


@pytest.fixture(scope="module")
def small_building():
    from rooftops.synth.buildings import building_mesh

    return building_mesh("gable", target_faces=6000, seed=2)


@pytest.mark.parametrize("ext", ["ply", "ascii.ply", "obj", "off", "stl", "glb"])
def test_formats_and_outputs(tmp_path, small_building, ext):
    b = small_building
    mesh = trimesh.Trimesh(b.vertices, b.faces, process=False)
    path = tmp_path / f"in.{ext}"
    if ext == "ascii.ply":
        path.write_bytes(trimesh.exchange.ply.export_ply(mesh, encoding="ascii"))
    else:
        mesh.export(path)
    out = tmp_path / "out"
    assert main(["segment", str(path), "-o", str(out), "--quiet"]) == 0
    seg = read_face_property(out / "segments.ply", "segment")
    roof = read_face_property(out / "segments.ply", "roof_plane")
    written = trimesh.load(out / "segments.ply", process=False)
    n_in = len(b.faces)
    assert len(seg) == len(roof) == len(written.faces) == n_in
    if ext != "stl":  # STL stores corners, not shared vertices
        assert np.array_equal(np.asarray(written.faces), b.faces)
        assert np.allclose(np.asarray(written.vertices), b.vertices)
    assert seg.min() == 0 and roof.min() == -1 and roof.max() == 1
    record = json.loads((out / "segments.json").read_text())
    assert record["segment_count"] == seg.max() + 1 == len(record["segments"])
    assert record["roof_plane_count"] == 2
    assert {"id", "faces", "area", "curvature", "plane", "roof_plane"} <= set(record["segments"][0])
    assert record["parameters"]["resolved"]["median_edge_length"] > 0
    assert "curvature" in record["timings_s"]


def test_config_file_set_and_seed(tmp_path, small_building):
    b = small_building
    path = tmp_path / "in.ply"
    trimesh.Trimesh(b.vertices, b.faces, process=False).export(path)
    cfg = tmp_path / "c.yaml"
    cfg.write_text("segment:\n  classify:\n    clusters: 4\n")
    out = tmp_path / "out"
    args = ["segment", str(path), "-o", str(out), "--config", str(cfg), "--set", "merge.threshold=0.3", "--seed", "9", "--quiet"]
    assert main(args) == 0
    params = json.loads((out / "segments.json").read_text())["parameters"]
    assert params["classify"]["clusters"] == 4 and params["merge"]["threshold"] == 0.3 and params["seed"] == 9


def _bad_inputs(tmp):
    empty = tmp / "empty.ply"
    empty.write_bytes(b"")
    good = tmp / "good.ply"
    b = building("gable")
    trimesh.Trimesh(b.vertices[:2000], b.faces[(b.faces < 2000).all(axis=1)], process=False).export(good)
    truncated = tmp / "truncated.ply"
    truncated.write_bytes(good.read_bytes()[: len(good.read_bytes()) // 2])
    nan = tmp / "nan.obj"
    nan.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n")
    one = tmp / "one.obj"
    one.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    cloud = tmp / "cloud.ply"
    trimesh.PointCloud(np.random.default_rng(0).random((100, 3))).export(cloud)
    garbage = tmp / "garbage.stl"
    garbage.write_bytes(b"\x00\x01 this is not a mesh" * 10)
    from rooftops.core.georef import Georeference
    from rooftops.core.plyio import write_ply

    unscaled = tmp / "unscaled.ply"  # reconstructed without GPS or GCPs
    write_ply(unscaled, b.vertices, b.faces, comments=Georeference("none").ply_comments())
    badgeo = tmp / "badgeo.ply"
    write_ply(badgeo, b.vertices, b.faces, comments=["rooftops-georeference method gps", "rooftops-georeference offset 1 2 3"])
    return {
        "arbitrary scale": (unscaled, "unscaled.ply: the model's scale and north are unknown"),
        "bad georeference": (badgeo, "badgeo.ply: bad rooftops-georeference comments"),
        "empty": (empty, "empty"),
        "truncated": (truncated, "truncated.ply"),
        "nan": (nan, "NaN"),
        "one triangle": (one, "1 triangle"),
        "point cloud": (cloud, "point cloud"),
        "missing": (tmp / "nope.ply", "no such file"),
        "garbage": (garbage, "garbage.stl"),
    }


@pytest.mark.parametrize("case", ["empty", "truncated", "nan", "one triangle", "point cloud", "missing", "garbage",
                                  "arbitrary scale", "bad georeference"])
def test_bad_input_exits_2_and_writes_nothing(tmp_path, case):
    path, message = _bad_inputs(tmp_path)[case]
    out = tmp_path / "out"
    proc = subprocess.run(
        [sys.executable, "-m", "rooftops", "segment", str(path), "-o", str(out)], capture_output=True, text=True
    )
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.strip().splitlines() if line.startswith("rooftops: error")]
    assert len(lines) == 1 and message in lines[0] and "Traceback" not in proc.stderr
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out.")]  # no temp folder left


def test_bad_config_exits_2(tmp_path, small_building):
    path = tmp_path / "in.ply"
    trimesh.Trimesh(small_building.vertices, small_building.faces, process=False).export(path)
    proc = subprocess.run(
        [sys.executable, "-m", "rooftops", "segment", str(path), "-o", str(tmp_path / "o"), "--set", "merge.nope=1"],
        capture_output=True, text=True,
    )
    assert proc.returncode == 2 and "unknown configuration key 'merge.nope'" in proc.stderr


def test_reconstruct_gcp_option(tmp_path, monkeypatch):
    """`rooftops reconstruct --gcp FILE` sets reconstruct.georeference.gcp (over the config file's)."""
    import rooftops.recon.pipeline as pipeline

    seen = {}

    def fake(images, output, config, quiet=False):
        seen["config"] = config
        return {"sparse": {"registered": 0, "images_usable": 0, "mean_reprojection_error_px": 0.0}}

    monkeypatch.setattr(pipeline, "reconstruct", fake)
    (tmp_path / "images").mkdir()
    gcp = tmp_path / "gcp_list.txt"
    args = ["reconstruct", str(tmp_path / "images"), "-o", str(tmp_path / "run"), "--quiet"]
    assert main(args + ["--gcp", str(gcp), "--set", "georeference.gcp=other.txt"]) == 0
    assert seen["config"].georeference.gcp == str(gcp)
    assert main(args) == 0 and seen["config"].georeference.gcp is None
