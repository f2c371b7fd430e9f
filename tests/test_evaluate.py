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


# --- `rooftops evaluate-reconstruction`: the synthetic truth in a georeferenced run's frame ----------------

#: the synthetic dataset's ENU origin (lat, lon, ellipsoidal height): 1.4 degrees east of UTM 31's central meridian
TRUTH_ORIGIN = (52.0116, 4.3571, 31.5)


def _fake_run(tmp_path, georeference):
    """A synthetic dataset (ENU truth: cameras, a labelled scene) and a perfect run in ``georeference``'s frame:
    its cameras and mesh are the truth mapped point by point (ENU -> WGS84 -> CRS - offset, pyproj)."""
    from rooftops.core.camera import Camera, Pose
    from rooftops.core.colmap_model import write_model
    from rooftops.core.geodesy import enu_to_wgs84
    from rooftops.core.georef import georeference_comments

    dataset, run = tmp_path / "dataset", tmp_path / "run"
    b = building_mesh("gable", target_faces=3000, seed=1)
    (dataset / "gt").mkdir(parents=True)
    (dataset / "dataset.json").write_text(json.dumps({
        "format": "rooftops.synthetic", "flight": {"altitude": 40.0},
        "origin": dict(zip(("latitude", "longitude", "altitude"), TRUTH_ORIGIN))}))
    labels = {"gt_plane": b.plane, "building": np.where(b.kind > 0, 0, -1), "kind": b.kind}
    write_labelled_ply(dataset / "gt" / "scene.ply", b.vertices, b.faces, labels)
    cam = {1: Camera(640, 480, 500.0, 500.0, 320.0, 240.0)}
    centres = [(-30.0, -20.0, 40.0), (30.0, -20.0, 40.0), (0.0, 25.0, 42.0), (5.0, 0.0, 45.0)]
    true = [Pose.look_at(np.array(c), -np.array(c) + [0, 0, 5.0]) for c in centres]
    write_model(dataset / "gt" / "sparse", cam, [(i + 1, 1, f"im{i}.jpg", p) for i, p in enumerate(true)])
    run.mkdir()
    (run / "reconstruction.json").write_text(json.dumps({"sparse": {}, "georeference": georeference.to_dict()}))
    if georeference.crs:
        def mapped(points):  # independent of rooftops.evaluate.reconstruction: pyproj directly
            import pyproj

            lla = enu_to_wgs84(np.asarray(points, float).reshape(-1, 3), TRUTH_ORIGIN)
            x, y = pyproj.Transformer.from_crs("EPSG:4326", georeference.crs, always_xy=True).transform(lla[:, 1], lla[:, 0])
            return np.c_[x, y, lla[:, 2]] - georeference.offset

        poses = []
        for p in true:  # each camera's own axes mapped (1 m steps), re-orthonormalised
            c = mapped(p.centre)[0]
            axes = mapped(p.centre + p.R) - c  # rows: the camera's x, y, z axes in the run's frame
            u, _, vt = np.linalg.svd(axes)
            r = u @ vt
            poses.append(Pose(r, -r @ c))
        (run / "mesh").mkdir()
        write_labelled_ply(run / "mesh" / "mesh.ply", mapped(b.vertices), b.faces, {}, comments=georeference_comments(georeference))
    else:
        poses = true
    write_model(run / "sparse" / "model", cam, [(i + 1, 1, f"im{i}.jpg", p) for i, p in enumerate(poses)])
    return run, dataset


def test_evaluate_reconstruction_in_a_crs(tmp_path):
    from rooftops.core.georef import Georeference, read_georeference, wgs84_to_crs

    utm = wgs84_to_crs(np.array(TRUTH_ORIGIN), "EPSG:32631")
    g = Georeference("gps", "EPSG:32631", np.round(utm) + [3.25, -7.5, 0.0], "GPS altitude")
    run, dataset = _fake_run(tmp_path, g)
    assert main(["evaluate-reconstruction", str(run), str(dataset), "--quiet"]) == 0
    truth = json.loads((run / "truth" / "truth.json").read_text())
    c = truth["cameras"]
    assert c["compared"] == 4
    assert c["position_error_m"]["max"] < 1e-6
    assert c["rotation_error_deg"]["max"] < 1e-3  # one rotation for the scene vs each camera's own: same to 1e-3 deg
    assert truth["surface"]["roofs"]["fscore"]["0.05"] == pytest.approx(1.0)
    assert truth["georeference"]["crs"] == "EPSG:32631" and "EPSG:32631" in truth["frame"]
    assert read_georeference(run / "truth" / "scene.ply").to_dict() == g.to_dict()


def test_evaluate_reconstruction_rotation_is_not_the_identity():
    """The run's grid north is not the ENU frame's north (meridian convergence, ~1.07 degrees here)."""
    from rooftops.core.georef import Georeference, wgs84_to_crs
    from rooftops.evaluate.reconstruction import local_rotation, truth_to_run

    g = Georeference("gps", "EPSG:32631", wgs84_to_crs(np.array(TRUTH_ORIGIN), "EPSG:32631"))
    assert np.abs(truth_to_run(np.zeros((1, 3)), TRUTH_ORIGIN, g)).max() < 1e-6  # the origin onto the offset
    r = local_rotation(np.zeros(3), TRUTH_ORIGIN, g)
    angle = np.degrees(np.arctan2(r[1, 0], r[0, 0]))
    expected = (TRUTH_ORIGIN[1] - 3.0) * np.sin(np.radians(TRUTH_ORIGIN[0]))  # convergence, first order
    assert angle == pytest.approx(expected, abs=0.01) and abs(angle) > 1.0


@pytest.mark.parametrize("method", ["none", "scale"])
def test_evaluate_reconstruction_without_a_crs(tmp_path, method, capsys):
    from rooftops.core.georef import Georeference

    run, dataset = _fake_run(tmp_path, Georeference(method))
    (run / "truth").mkdir()
    (run / "truth" / "scene.ply").write_text("stale")
    assert main(["evaluate-reconstruction", str(run), str(dataset)]) == 0
    truth = json.loads((run / "truth" / "truth.json").read_text())
    assert "cameras" not in truth and "surface" not in truth and not (run / "truth" / "scene.ply").exists()
    assert "cannot be placed on the earth" in truth["note"] and "cannot be placed" in capsys.readouterr().err


def test_evaluate_reconstruction_of_an_older_run(tmp_path, capsys):
    from rooftops.core.georef import Georeference

    run, dataset = _fake_run(tmp_path, Georeference("none"))
    (run / "reconstruction.json").write_text(json.dumps({"sparse": {"origin": None, "frame": "enu"}}))
    assert main(["evaluate-reconstruction", str(run), str(dataset)]) == 2
    assert "no 'georeference' section" in capsys.readouterr().err
