"""`rooftops reconstruct` end to end on the tiny synthetic dataset, resuming, and bad input."""

import cv2  # noqa: F401  (before pycolmap)

import json
import shutil

import pytest

from rooftops.cli import main

#: settings that keep the end-to-end test short (the defaults are for real work)
FAST = ["mesh.poisson_depth=9", "mesh.target_faces=60000", "features.max_num_features=2048"]


def _args(images, out, *extra):
    sets = [x for s in FAST for x in ("--set", s)]
    return ["reconstruct", str(images), "-o", str(out), "--quiet", *sets, *extra]


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    d = tmp_path_factory.mktemp("recon")
    assert main(["synth", "tiny", "-o", str(d / "tiny"), "--quiet"]) == 0
    assert main(_args(d / "tiny" / "images", d / "run")) == 0
    return d


def test_report_meets_the_bars(run):
    report = json.loads((run / "run" / "reconstruction.json").read_text())
    s = report["sparse"]
    assert s["registered_fraction"] >= 0.95 and s["mean_reprojection_error_px"] <= 1.0
    assert s["frame"] == "enu" and s["origin"] is not None
    cams = report["truth"]["cameras"]
    assert cams["compared"] == s["registered"]
    assert cams["position_error_of_altitude"]["max"] <= 0.01
    roofs = report["truth"]["surface"]["roofs"]
    assert roofs["accuracy"]["0.1"] >= 0.9 and roofs["completeness"]["0.1"] >= 0.9
    for stage in ("sparse", "dense", "mesh"):
        st = report["stages"][stage]
        assert st["seconds"] > 0 and st["peak_rss_gib"] > 0
    md = (run / "run" / "reconstruction.md").read_text()
    assert "| roofs | 10 cm |" in md and "![mesh.png](mesh.png)" in md
    assert (run / "run" / "mesh" / "mesh.ply").exists() and (run / "run" / "mesh" / "mesh.obj").exists()


def test_segmentation_of_the_reconstructed_mesh(run):
    out = run / "seg"
    assert main(["segment", str(run / "run" / "mesh" / "mesh.ply"), "-o", str(out), "--quiet"]) == 0
    assert main(["evaluate", str(out), "--labels", str(run / "run" / "truth" / "scene.ply"), "--quiet"]) == 0
    s = json.loads((out / "evaluation.json").read_text())["scores"]
    assert s["n_pred"] == s["n_truth"] == 2 and s["completeness"] == s["correctness"] == 1.0


def test_finished_stages_are_reused(run, capsys):
    before = {s: (run / "run" / s / "stage.json").stat().st_mtime_ns for s in ("sparse", "dense", "mesh")}
    assert main(_args(run / "tiny" / "images", run / "run")) == 0
    after = {s: (run / "run" / s / "stage.json").stat().st_mtime_ns for s in ("sparse", "dense", "mesh")}
    assert before == after


def _error(capsys, args):
    assert main(args) == 2
    return capsys.readouterr().err


def test_bad_input(tmp_path, run, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    assert str(empty) in _error(capsys, _args(empty, tmp_path / "r1"))
    junk = tmp_path / "junk"
    junk.mkdir()
    (junk / "notes.txt").write_text("hello")
    (junk / "fake.jpg").write_bytes(b"not a jpeg at all")
    (junk / "fake2.jpg").write_bytes(b"neither")
    err = _error(capsys, _args(junk, tmp_path / "r2"))
    assert "junk" in err
    few = tmp_path / "few"
    few.mkdir()
    for name in ("nadir/0000.jpg", "nadir/0001.jpg"):
        (few / name).parent.mkdir(exist_ok=True)
        shutil.copy(run / "tiny" / "images" / name, few / name)
    assert "few" in _error(capsys, _args(few, tmp_path / "r3"))
    for r in ("r1", "r2", "r3"):
        assert not (tmp_path / r / "mesh").exists() and not (tmp_path / r / "reconstruction.json").exists()
