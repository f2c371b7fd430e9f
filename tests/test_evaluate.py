"""`rooftops evaluate`: label files (same mesh, other mesh, .npy), manual counts, reports, bad input."""

import json

import numpy as np
import pytest

from rooftops.cli import main
from rooftops.core.plyio import write_labelled_ply
from rooftops.evaluate.labels import (
    MATCHED,
    MISSED,
    NOT_ROOF,
    WRONG,
    face_states,
    transfer_labels,
)
from rooftops.synth.buildings import building_mesh


@pytest.fixture(scope="module")
def hip(tmp_path_factory):
    """A segmented noisy hip roof, its clean labelled twin, and another clean meshing of it."""
    d = tmp_path_factory.mktemp("hip")
    clean = building_mesh("hip", target_faces=20_000, seed=4)
    noisy = building_mesh("hip", target_faces=20_000, seed=4, noise=0.003)
    other = building_mesh("hip", target_faces=12_000, seed=9)
    write_labelled_ply(d / "noisy.ply", noisy.vertices, noisy.faces, {})
    write_labelled_ply(d / "clean.ply", clean.vertices, clean.faces, {"gt_plane": clean.plane, "kind": clean.kind})
    write_labelled_ply(d / "other.ply", other.vertices, other.faces, {"gt_plane": other.plane})
    np.save(d / "labels.npy", clean.plane)
    assert main(["segment", str(d / "noisy.ply"), "-o", str(d / "out"), "--quiet"]) == 0
    return d


@pytest.mark.parametrize("labels", ["clean.ply", "labels.npy", "other.ply"])
def test_evaluate_labels(hip, labels, tmp_path):
    out = tmp_path / "ev"
    assert main(["evaluate", str(hip / "out"), "--labels", str(hip / labels), "-o", str(out), "--quiet"]) == 0
    ev = json.loads((out / "evaluation.json").read_text())
    s = ev["scores"]
    assert s["n_truth"] == s["n_pred"] == 4 and ev["exact_count"]
    assert s["completeness"] == s["correctness"] == s["quality"] == 1.0
    assert s["large"]["completeness"] == s["large"]["correctness"] == 1.0
    assert s["relations"]["1:1"] == 4
    assert s["accuracy"] > 0.95 and s["rand_index"] > 0.93
    assert s["normal_error_median"] < 1.0
    assert ev["truth"]["transfer"] == ("closest point" if labels == "other.ply" else "none")
    md = (out / "evaluation.md").read_text()
    assert "| all | 4 | 4 | 4 | 100.0 % | 100.0 % | 100.0 % |" in md
    assert "evaluation.png" in md and (out / "evaluation.png").stat().st_size > 1000


def test_evaluate_writes_into_outdir_by_default(hip):
    assert main(["evaluate", str(hip / "out"), "--labels", str(hip / "clean.ply"), "--quiet"]) == 0
    assert (hip / "out" / "evaluation.json").exists() and (hip / "out" / "evaluation.md").exists()


def test_label_property_option(hip, tmp_path):
    args = ["evaluate", str(hip / "out"), "--labels", str(hip / "clean.ply"), "-o", str(tmp_path / "k"), "--quiet"]
    # "kind" is a face property too, but not plane ids: the scores must fall
    assert main(args + ["--label-property", "kind"]) == 0
    s = json.loads((tmp_path / "k" / "evaluation.json").read_text())["scores"]
    assert s["completeness"] < 1.0


def test_transfer_labels_by_closest_point():
    a = building_mesh("gable", target_faces=8000, seed=1)
    b = building_mesh("gable", target_faces=5000, seed=2)
    label, dist = transfer_labels(a.vertices, a.faces, a.plane, b.vertices, b.faces, max_distance=0.05)
    assert dist.max() < 1e-4  # the same surface
    centre = b.vertices[b.faces].mean(axis=1)
    interior = (b.plane >= 0) & (np.abs(centre[:, 1] - 5.0) > 0.5)  # away from the ridge
    assert (label[interior] == b.plane[interior]).all()
    far, _ = transfer_labels(a.vertices, a.faces, a.plane, b.vertices + [100.0, 0, 0], b.faces, max_distance=0.05)
    assert (far == -1).all()


def test_face_states():
    truth = np.array([0, 0, 1, 1, -1, -1, 2])
    pred = np.array([5, 6, 7, -1, 5, -1, 8])
    matches = [{"truth": 0, "pred": 5}, {"truth": 1, "pred": 7}]
    assert face_states(truth, pred, matches).tolist() == [MATCHED, WRONG, MATCHED, MISSED, WRONG, NOT_ROOF, WRONG]


def test_counts(hip, tmp_path):
    import shutil

    results = tmp_path / "results"
    shutil.copytree(hip / "out", results / "hip")
    shutil.copytree(hip / "out", results / "hip2")
    csv = tmp_path / "counts.csv"
    csv.write_text("model,triangles,manual_planes\nhip,20000,4\nhip2,,5\n")
    assert main(["evaluate", str(results), "--counts", str(csv), "--quiet"]) == 0
    ev = json.loads((results / "evaluation.json").read_text())
    assert [m["detected_planes"] for m in ev["models"]] == [4, 4]
    assert ev["models"][1]["triangles"] > 0  # from segments.json when the CSV leaves it empty
    s = ev["scores"]
    assert s["ratio"] == pytest.approx(8 / 9) and s["exact"] == 1
    assert s["mean_min_max"] == pytest.approx((1 + 4 / 5) / 2)
    md = (results / "evaluation.md").read_text()
    assert "8 / 9 = 88.9 %" in md and "](hip/roofs.png)" in md


def _error(capsys, args):
    assert main(args) == 2
    return capsys.readouterr().err


def test_bad_inputs(hip, tmp_path, capsys):
    out = str(hip / "out")
    short = tmp_path / "short.npy"
    np.save(short, np.zeros(10, dtype=np.int64))
    err = _error(capsys, ["evaluate", out, "--labels", str(short)])
    assert "short.npy" in err and "10 labels" in err
    np.save(tmp_path / "float.npy", np.zeros(10))
    assert "integer" in _error(capsys, ["evaluate", out, "--labels", str(tmp_path / "float.npy")])
    err = _error(capsys, ["evaluate", out, "--labels", str(hip / "clean.ply"), "--label-property", "nope"])
    assert "nope" in err and "gt_plane" in err
    assert "not found" in _error(capsys, ["evaluate", out, "--labels", str(tmp_path / "missing.ply")])
    csv = tmp_path / "c.csv"
    csv.write_text("name,planes\nhip,4\n")
    err = _error(capsys, ["evaluate", str(hip), "--counts", str(csv)])
    assert "c.csv" in err and "model" in err and "manual_planes" in err
    csv.write_text("model,manual_planes\nnothere,4\n")
    assert "nothere" in _error(capsys, ["evaluate", str(hip), "--counts", str(csv)])
    csv.write_text("model,manual_planes\nout,four\n")
    assert "line 2" in _error(capsys, ["evaluate", str(hip), "--counts", str(csv)])
    assert "exactly one" in _error(capsys, ["evaluate", out])


def test_outdir_from_an_older_version(hip, tmp_path, capsys):
    import shutil

    old = tmp_path / "old"
    shutil.copytree(hip / "out", old, ignore=shutil.ignore_patterns("evaluation.*"))
    (old / "roofs.json").unlink()  # version 0.1 wrote segments.* only
    err = _error(capsys, ["evaluate", str(old), "--labels", str(hip / "clean.ply")])
    assert "older" in err and "roofs.json" in err
    doc = json.loads((hip / "out" / "roofs.json").read_text())
    doc["format_version"] = 0
    (old / "roofs.json").write_text(json.dumps(doc))
    err = _error(capsys, ["evaluate", str(old), "--labels", str(hip / "clean.ply")])
    assert "version 0" in err and "rooftops segment" in err
    assert not (old / "evaluation.json").exists()  # nothing half-written
