"""`rooftops reconstruct` end to end on the tiny synthetic dataset (with the
rig_config.json of its images), `rooftops evaluate-reconstruction` against its
truth, resuming, and bad input (a bad rig file among it)."""

import json
import shutil

import cv2  # noqa: F401  (before pycolmap)
import numpy as np
import pycolmap
import pytest

from rooftops.cli import main
from rooftops.core.colmap_model import read_model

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
    assert main(["evaluate-reconstruction", str(d / "run"), str(d / "tiny"), "--quiet"]) == 0
    return d


def test_report_meets_the_bars(run):
    report = json.loads((run / "run" / "reconstruction.json").read_text())
    s = report["sparse"]
    assert s["registered_fraction"] >= 0.95 and s["mean_reprojection_error_px"] <= 1.0
    g = report["georeference"]
    assert g["method"] == "gps" and g["crs"] == "EPSG:32631" and g["disagreeing"] == [] and report["status"] == "ok"
    assert "truth" not in report  # the reconstruction's own report: no ground truth
    truth = json.loads((run / "run" / "truth" / "truth.json").read_text())
    cams = truth["cameras"]
    assert cams["compared"] == s["registered"]
    assert cams["position_error_of_altitude"]["max"] <= 0.01
    roofs = truth["surface"]["roofs"]
    assert roofs["accuracy"]["0.1"] >= 0.9 and roofs["completeness"]["0.1"] >= 0.9
    for stage in ("sparse", "dense", "mesh"):
        st = report["stages"][stage]
        assert st["seconds"] > 0 and st["peak_rss_gib"] > 0
    md = (run / "run" / "reconstruction.md").read_text()
    assert "| roofs | 10 cm |" in (run / "run" / "truth" / "truth.md").read_text() and "![mesh.png](mesh.png)" in md
    assert "truth" not in md.lower()
    assert (run / "run" / "mesh" / "mesh.ply").exists() and (run / "run" / "mesh" / "mesh.obj").exists()


def test_the_rig_of_the_dataset_is_used(run):
    """The rig_config.json of the dataset's images is used: the run's
    rig_config.json holds the five cameras at their true poses; the mapped
    model poses each exposure as one frame of five images."""
    configs = json.loads((run / "run" / "rig_config.json").read_text())
    assert len(configs) == 1
    cams = {c["image_prefix"]: c for c in configs[0]["cameras"]}
    assert sorted(cams) == ["backward/", "forward/", "left/", "nadir/", "right/"]
    assert cams["nadir/"] == {"image_prefix": "nadir/", "ref_sensor": True}
    truth = read_model(run / "tiny" / "gt" / "sparse")
    folder = {camera_id: name.split("/")[0] + "/" for _, camera_id, name, _ in truth.images}
    assert folder[truth.rig.ref_camera_id] == "nadir/"
    for camera_id, pose in truth.rig.sensor_from_rig.items():
        c = cams[folder[camera_id]]
        if camera_id == truth.rig.ref_camera_id:
            continue
        R = pycolmap.Rotation3d(np.roll(c["cam_from_rig_rotation"], -1)).matrix()  # [w,x,y,z] -> pycolmap's [x,y,z,w]
        assert np.allclose(R, pose.R, atol=1e-12) and np.allclose(c["cam_from_rig_translation"], pose.t, atol=1e-12)
    # COLMAP reads the file as written
    assert len(pycolmap.read_rig_config(run / "run" / "rig_config.json")[0].cameras) == 5

    report = json.loads((run / "run" / "reconstruction.json").read_text())
    rig = report["sparse"]["rig"]
    assert rig["used"] and rig["source"] == "file" and rig["poses"] == "given" and not rig["refined"]
    assert rig["origin"] == str((run / "tiny" / "images" / "rig_config.json").resolve())
    assert (rig["rigs"], rig["sensors"], rig["frames"], rig["max_images_per_frame"]) == (1, 5, 4, 5)
    model = read_model(run / "run" / "sparse" / "model")
    assert model.rig is not None and len(model.rig.frames) == 4
    assert all(len(members) == 5 for _, members, _ in model.rig.frames)
    assert len(model.images) == report["sparse"]["registered"] == 20
    assert "Rig (file" in (run / "run" / "reconstruction.md").read_text()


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


def test_bad_rig_file(tmp_path, run, capsys):
    images = run / "tiny" / "images"
    bad = tmp_path / "rig.json"
    bad.write_text(json.dumps([{"cameras": [{"image_prefix": "nadir/"}, {"image_prefix": "left/"}]}]))
    err = _error(capsys, _args(images, tmp_path / "r4", "--rig", str(bad)))
    assert str(bad) in err and "ref_sensor" in err
    bad.write_text("[{")
    err = _error(capsys, _args(images, tmp_path / "r5", "--rig", str(bad)))
    assert str(bad) in err and "not valid JSON" in err
    err = _error(capsys, _args(images, tmp_path / "r6", "--rig", str(tmp_path / "none.json")))
    assert str(tmp_path / "none.json") in err and "not found" in err
    for r in ("r4", "r5", "r6"):
        assert not (tmp_path / r / "sparse").exists() and not (tmp_path / r / "rig_config.json").exists()


def test_a_model_that_disagrees_with_its_gps_is_refused(tmp_path, run, capsys):
    """The sparse stage found images far from their GPS positions (a block
    glued one texture period away): the run stops with exit 2 naming them,
    the report marks them, and no dense model or mesh is made."""
    work = tmp_path / "run"
    work.mkdir()
    shutil.copytree(run / "run" / "sparse", work / "sparse")
    record = json.loads((work / "sparse" / "stage.json").read_text())
    bad = [{"name": "left/0002.jpg", "residual_m": 74.61}, {"name": "nadir/0002.jpg", "residual_m": 74.58}]
    record["stats"]["disagreeing"] = bad
    (work / "sparse" / "stage.json").write_text(json.dumps(record))
    err = _error(capsys, _args(run / "tiny" / "images", work))
    assert "disagrees with the GPS" in err and "left/0002.jpg (74.61 m)" in err and "nadir/0002.jpg" in err
    assert len(err.strip().splitlines()) == 1
    assert not (work / "mesh").exists() and not (work / "dense").exists()
    report = json.loads((work / "reconstruction.json").read_text())
    assert report["status"].startswith("refused") and report["georeference"]["disagreeing"] == bad
    md = (work / "reconstruction.md").read_text()
    assert "Refused" in md and "| ✗ `left/0002.jpg` | 74.6 m |" in md
