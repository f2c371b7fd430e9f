"""`rooftops summary`: the cross-dataset report over real small results, failed and not-run datasets, bad manifests."""

import base64
import json
import os
import re
import shutil
from contextlib import contextmanager
from pathlib import Path

import pytest

from rooftops.cli import main
from rooftops.evaluate.aggregate import log_error, read_benchmark
from rooftops.evaluate.manifest import MANIFEST_FORMAT, MANIFEST_VERSION

HEADER = "s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\tcpu_time\n"
ERROR_LINE = "rooftops: error: resources/broken.ply: no such file"


def benchmark(path: Path, seconds: float, max_rss_mb: float) -> str:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(HEADER + f"{seconds:.2f}\t0:00:{int(seconds):02d}\t{max_rss_mb:.2f}\t320.77\t108.13\t126.01\t0.00\t0.00\t35.11\t{seconds * 0.9:.2f}\n")
    return str(path)


def reconstruction_json(run: Path) -> dict:
    """A reconstruction.json of the structure pipeline.write_report writes (taken from a run of the 'tiny' preset)."""
    report = {
        "rooftops_version": "0.1.0",
        "images": "synthetic/gable/images",
        "run": str(run),
        "sparse": {
            "images_given": 20, "images_usable": 20, "registered": 19, "registered_fraction": 0.95,
            "mean_reprojection_error_px": 0.2205, "mean_track_length": 3.5619, "points3d": 3855,
            "frame": "enu", "alignment": "gps", "gps_residual_median_m": 0.0316, "gps_residual_max_m": 0.1236,
            "seconds": {"features": 13.68, "matching": 14.1, "mapping": 1.41, "alignment": 0.0046, "write": 0.0114},
            "origin": [52.0116, 4.357235, 32.00005], "unregistered": ["left/0007.jpg"], "skipped": [],
        },
        "stages": {
            "sparse": {"seconds": 29.244, "peak_rss_gib": 0.328},
            "dense": {"seconds": 8.748, "peak_rss_gib": 0.46, "stats": {"views": 19, "valid_fraction_mean": 0.78}},
            "mesh": {"seconds": 16.032, "peak_rss_gib": 0.995, "stats": {"points": 382639, "vertices": 102596, "faces": 199999}},
        },
        "mesh": {"ply": "mesh/mesh.ply", "obj": "mesh/mesh.obj"},
        "config": {},
        "truth": {
            "dataset": "synthetic/gable", "frame": "enu",
            "cameras": {
                "compared": 19,
                "position_error_m": {"median": 0.0316, "p90": 0.0641, "max": 0.1236},
                "position_error_of_altitude": {"median": 0.00099, "max": 0.00386},
                "rotation_error_deg": {"median": 0.0431, "p90": 0.105, "max": 0.216},
                "flight_altitude_m": 32.0,
            },
            "surface": {part: {
                "tau": [0.05, 0.1, 0.2],
                "accuracy": {"0.05": 0.9787, "0.1": 0.9878, "0.2": 0.9962},
                "completeness": {"0.05": 0.9965, "0.1": 0.9993, "0.2": 0.9999},
                "fscore": {"0.05": 0.9875, "0.1": 0.9935, "0.2": 0.998},
            } for part in ("roofs", "buildings")},
        },
    }
    run.mkdir(parents=True, exist_ok=True)
    (run / "reconstruction.json").write_text(json.dumps(report, indent=1))
    return report


@contextmanager
def cwd(path):
    old = Path.cwd()
    os.chdir(path)
    try:
        yield
    finally:
        os.chdir(old)


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    """Real segmentations and evaluations of two synthetic buildings, a failed, a not-run and two damaged datasets,
    the manifest over them (paths relative to the folder) and the summary of it."""
    d = tmp_path_factory.mktemp("summary")
    with cwd(d):
        for archetype in ("gable", "hip"):
            assert main(["synth-building", archetype, "-o", f"resources/{archetype}.ply", "--faces", "12000", "--quiet"]) == 0
            assert main(["segment", f"resources/{archetype}.ply", "-o", f"results/{archetype}", "--quiet"]) == 0
            assert main(["evaluate", f"results/{archetype}", "--labels", f"resources/{archetype}.ply", "--quiet"]) == 0
        # damaged results: a roofs.json that is no JSON, an evaluation.json that is no evaluation
        for name, bad in (("corrupt", "roofs.json"), ("badeval", "evaluation.json")):
            Path(f"results/{name}").mkdir(parents=True)
            for f in ("roofs.json", "segments.json"):
                shutil.copy(f"results/hip/{f}", f"results/{name}/{f}")
            Path(f"results/{name}/{bad}").write_text('{"kind": "counts"' if bad == "roofs.json" else "[1, 2]")
        reconstruction_json(Path("results/gable/reconstruct"))
        Path("logs").mkdir()
        Path("logs/segment_gable.log").write_text("[rooftops] 7 segments, 2 roof planes -> results/gable/roofs.json\n")
        Path("logs/evaluate_hip.log").write_text("rooftops: error: resources/hip_v2.ply: label file not found\n")
        Path("logs/segment_broken.log").write_text(f"[rooftops] reading resources/broken.ply\n{ERROR_LINE}\n")
        bench = Path("results/benchmarks")
        manifest = {"format": MANIFEST_FORMAT, "format_version": MANIFEST_VERSION, "datasets": [
            {"name": "gable", "kind": "synthetic", "archetype": "gable", "results": "results/gable",
             "reconstruction": "results/gable/reconstruct", "manual_planes": 2, "stages": [
                 {"stage": "synth", "benchmark": benchmark(bench / "synth_dataset/gable.tsv", 3.2, 210.0)},
                 {"stage": "reconstruct", "benchmark": benchmark(bench / "reconstruct/gable.tsv", 60.0, 1100.0),
                  "parts": "results/gable/reconstruct/reconstruction.json"},
                 {"stage": "segment", "benchmark": benchmark(bench / "segment/gable_0.tsv", 1.5, 150.0), "log": "logs/segment_gable.log"},
                 {"stage": "segment", "benchmark": benchmark(bench / "segment/gable_1.tsv", 2.5, 300.0)},
                 {"stage": "join", "benchmark": str(bench / "join/gable.tsv")},  # not written: left out
                 {"stage": "evaluate", "benchmark": benchmark(bench / "evaluate/gable.tsv", 1.0, 120.0)},
             ]},
            {"name": "hip_mesh", "kind": "mesh", "archetype": "hip", "results": "results/hip", "reconstruction": None,
             "manual_planes": 5, "stages": [
                 {"stage": "segment", "benchmark": benchmark(bench / "segment/hip.tsv", 2.0, 180.0), "log": "logs/segment_hip.log"},
                 {"stage": "evaluate", "log": "logs/evaluate_hip.log"}]},
            {"name": "broken", "kind": "images", "archetype": None, "results": "results/broken", "reconstruction": "results/broken/reconstruct",
             "manual_planes": 3, "stages": [
                 {"stage": "reconstruct", "log": "logs/reconstruct_broken.log"},
                 {"stage": "segment", "benchmark": str(bench / "segment/broken.tsv"), "log": "logs/segment_broken.log"}]},
            {"name": "pending", "kind": "synthetic", "archetype": "mansard", "results": "results/pending", "reconstruction": None,
             "manual_planes": 4, "stages": [{"stage": "segment", "log": "logs/segment_pending.log"}]},
            {"name": "corrupt", "kind": "mesh", "archetype": None, "results": "results/corrupt", "reconstruction": None,
             "manual_planes": 4, "stages": []},
            {"name": "badeval", "kind": "mesh", "archetype": None, "results": "results/badeval", "reconstruction": None,
             "manual_planes": 4, "stages": []},
        ]}
        Path("manifest.json").write_text(json.dumps(manifest, indent=1))
        assert main(["summary", "manifest.json", "-o", "results/summary", "--quiet"]) == 0
    out = d / "results" / "summary"
    return {"dir": d, "out": out, "manifest": manifest, "summary": json.loads((out / "summary.json").read_text()),
            "md": (out / "accuracy.md").read_text(), "html": (out / "accuracy.html").read_text()}


def by_name(work):
    return {x["name"]: x for x in work["summary"]["datasets"]}


def truth(work, name):
    folder = work["dir"] / "results" / name
    roofs = json.loads((folder / "roofs.json").read_text())
    seg = json.loads((folder / "segments.json").read_text())
    ev = json.loads((folder / "evaluation.json").read_text())
    return roofs["building"]["roof_plane_count"], seg["faces"], ev["scores"]


def test_every_output_is_written(work):
    names = sorted(p.name for p in work["out"].iterdir())
    assert names == ["accuracy.html", "accuracy.md", "accuracy.png", "summary.json", "time_per_stage.png"]
    for png in ("accuracy.png", "time_per_stage.png"):
        data = (work["out"] / png).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 5000


def test_status_of_every_dataset(work):
    ds = by_name(work)
    assert [x["name"] for x in work["summary"]["datasets"]] == [e["name"] for e in work["manifest"]["datasets"]]
    assert {n: x["status"] for n, x in ds.items()} == {
        "gable": "ok", "hip_mesh": "ok", "broken": "failed", "pending": "not run", "corrupt": "failed", "badeval": "failed"}
    st = work["summary"]["status"]
    assert (st["datasets"], st["ok"], st["failed"], st["not_run"]) == (6, 2, 3, 1)
    assert ds["broken"]["errors"] == [{"log": "logs/segment_broken.log", "line": ERROR_LINE}]
    assert "results/broken/roofs.json" in ds["broken"]["reason"]
    assert "results/corrupt/roofs.json" in ds["corrupt"]["reason"] and "not valid JSON" in ds["corrupt"]["reason"]
    assert "results/badeval/evaluation.json" in ds["badeval"]["reason"]
    assert ds["gable"]["warnings"] == [] and ds["gable"]["errors"] == []
    # a job that failed after the segmentation: the dataset stays ok, the error is reported
    assert ds["hip_mesh"]["warnings"] == ["logs/evaluate_hip.log: rooftops: error: resources/hip_v2.ply: label file not found"]
    assert "resources/hip_v2.ply: label file not found" in work["md"].split("## Warnings")[1]
    assert "**6 datasets**: 2 ok, 3 failed, 1 not run." in work["md"]


def test_table_2_holds_the_inputs(work):
    s = work["summary"]
    rows = []
    for name, folder, manual in (("gable", "gable", 2), ("hip_mesh", "hip", 5)):
        detected, faces, _ = truth(work, folder)
        rec = by_name(work)[name]
        assert (rec["detected_planes"], rec["manual_planes"], rec["triangles"]) == (detected, manual, faces)
        assert rec["min_max"] == pytest.approx(min(detected, manual) / max(detected, manual))
        label = f"{name} ({folder})" if name != folder else name
        assert f"| {label} | {faces} | {detected} | {manual} | {min(detected, manual) / max(detected, manual):.3f} |" in work["md"]
        rows.append((detected, manual))
    c = s["counts"]
    assert c["models"] == ["gable", "hip_mesh"] and c["n_models"] == 2
    assert (c["detected"], c["manual"]) == (sum(r[0] for r in rows), sum(r[1] for r in rows))
    assert c["ratio"] == pytest.approx(c["detected"] / c["manual"])
    assert c["exact"] == sum(d == m for d, m in rows)
    assert f"{c['detected']} / {c['manual']} = **{100 * c['ratio']:.1f} %**" in work["md"]
    # failed and not-run datasets are rows, marked, and left out of the ratio
    for mark in ("| broken — **failed** |", "| pending (mansard) — *not run* |", "| corrupt — **failed** |"):
        assert mark in work["md"]
    assert set(s["not_counted"]) == {"broken", "pending", "corrupt", "badeval"}
    assert "(3 failed, 1 not run)" in work["md"]


def test_plane_scores_are_those_of_evaluation_json(work):
    for name, folder in (("gable", "gable"), ("hip_mesh", "hip")):
        _, _, scores = truth(work, folder)
        got = by_name(work)[name]["scores"]
        for k in ("completeness", "correctness", "quality", "rand_index", "n_truth", "n_pred", "tp"):
            assert got[k] == scores[k]
        assert got["relations"] == scores["relations"]
        for k in ("completeness", "correctness", "quality"):
            assert got["large"][k] == scores["large"][k]
        row = (f"| {name} (hip) | " if name == "hip_mesh" else f"| {name} | ") + f"{scores['n_truth']} | {scores['n_pred']} | " \
            + " | ".join(f"{100 * scores[k]:.1f} %" for k in ("completeness", "correctness", "quality"))
        assert row in work["md"]
    mean = work["summary"]["plane_scores"]
    _, _, a = truth(work, "gable")
    _, _, b = truth(work, "hip")
    assert mean["quality"] == pytest.approx((a["quality"] + b["quality"]) / 2)
    assert mean["relations"]["1:M"] == a["relations"]["1:M"] + b["relations"]["1:M"]


def test_reconstruction_and_timings(work):
    g = by_name(work)["gable"]
    r = g["reconstruction_figures"]
    assert (r["registered"], r["images_given"], r["roof_accuracy_10cm"]) == (19, 20, 0.9878)
    assert "| gable | 19 / 20 | 0.22 px | 0.032 m | 0.032 m | 98.8 % | 99.9 % | 199999 |" in work["md"]
    assert "| broken — **failed** | – |" in work["md"].split("## Reconstruction")[1]
    t = g["timings"]
    assert t["segment"]["seconds"] == pytest.approx(4.0) and t["segment"]["jobs"] == 2
    assert t["segment"]["peak_rss_gib"] == pytest.approx(300.0 / 1024)
    assert t["sparse"]["seconds"] == 29.244 and t["mesh"]["peak_rss_gib"] == 0.995
    assert t["reconstruct (rest)"]["seconds"] == pytest.approx(60.0 - (29.244 + 8.748 + 16.032))
    assert t["synth"]["seconds"] == 3.2 and t["evaluate"]["seconds"] == 1.0 and "join" not in t
    assert g["missing_benchmarks"] == ["results/benchmarks/join/gable.tsv"]
    assert g["total_seconds"] == pytest.approx(3.2 + 60.0 + 4.0 + 1.0)
    tim = work["summary"]["timings"]
    assert tim["stages"] == ["synth", "sparse", "dense", "mesh", "reconstruct (rest)", "segment", "evaluate"]
    assert tim["total"] == pytest.approx(3.2 + 60.0 + 4.0 + 1.0 + 2.0)
    assert "| **total** |" in work["md"] and f"**{tim['total']:.1f}**" in work["md"]


def test_pictures_are_linked_and_embedded(work):
    out = work["out"]
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", work["md"])
    assert "accuracy.png" in links and "time_per_stage.png" in links
    assert "../gable/roofs.png" in links and "../gable/evaluation.png" in links and "../hip/roofs.png" in links
    for link in links:
        assert (out / link).is_file(), link
    html = work["html"]
    assert html.startswith("<!DOCTYPE html>") and "<table>" in html and "src=\"http" not in html
    for png in (out / "accuracy.png", out / "time_per_stage.png", work["dir"] / "results/gable/roofs.png",
                work["dir"] / "results/hip/evaluation.png"):
        assert base64.b64encode(png.read_bytes()).decode() in html
    assert html.count("data:image/png;base64,") == 2 + 2 + 2  # plots, gable, hip


def test_failed_datasets_are_reported_with_their_log(work):
    md, html = work["md"], work["html"]
    failed = md.split("## Failed datasets")[1]
    assert f"log `logs/segment_broken.log`: `{ERROR_LINE}`" in failed
    assert "**corrupt**" in failed and "**badeval**" in failed
    assert '<tr class="failed"><td class="l">broken — <strong>failed</strong></td>' in html
    assert '<tr class="notrun"><td class="l">pending (mansard) — <em>not run</em></td>' in html
    assert f"<code>{ERROR_LINE}</code>" in html


def test_damaged_files_of_one_dataset_do_not_stop_the_summary(work, tmp_path):
    """An evaluation.json of the wrong shape fails its dataset; a damaged reconstruction.json or segments.json is a warning."""
    folder = tmp_path / "results" / "odd"
    folder.mkdir(parents=True)
    shutil.copy(work["dir"] / "results/gable/roofs.json", folder / "roofs.json")
    (folder / "segments.json").write_text("[]")
    (folder / "evaluation.json").write_text(json.dumps({"format": "rooftops.evaluation", "format_version": 1, "kind": "labels", "scores": {
        "completeness": 1.0, "correctness": 1.0, "quality": 1.0, "n_truth": 2, "n_pred": 2, "large": "x", "relations": {}}}))
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "reconstruction.json").write_text(json.dumps({"sparse": {}, "stages": [1]}))
    shutil.copytree(work["dir"] / "results/hip", tmp_path / "results" / "fine")
    (tmp_path / "results/fine/segments.json").write_text("[]")
    (tmp_path / "run2").mkdir()
    (tmp_path / "run2" / "reconstruction.json").write_text("{")
    manifest = {"format": MANIFEST_FORMAT, "format_version": MANIFEST_VERSION, "datasets": [
        {"name": "odd", "kind": "images", "results": "results/odd", "reconstruction": "run", "manual_planes": 2},
        {"name": "fine", "kind": "images", "results": "results/fine", "reconstruction": "run2", "manual_planes": 4},
    ]}
    (tmp_path / "m.json").write_text(json.dumps(manifest))
    with cwd(tmp_path):
        assert main(["summary", "m.json", "-o", "out", "--quiet"]) == 0
    s = json.loads((tmp_path / "out" / "summary.json").read_text())
    odd, fine = s["datasets"]
    assert odd["status"] == "failed" and odd["reason"].startswith("results/odd/evaluation.json: unexpected content")
    assert fine["status"] == "ok" and fine["triangles"] is None and fine["reconstruction_figures"] is None
    assert any(w.startswith("results/fine/segments.json") for w in fine["warnings"])
    assert any(w.startswith("run2/reconstruction.json: not valid JSON") for w in fine["warnings"])
    assert s["counts"]["models"] == ["fine"] and s["counts"]["triangles"] is None
    assert "| fine | – | " in (tmp_path / "out" / "accuracy.md").read_text()


def test_log_error_and_benchmark_readers(tmp_path):
    log = tmp_path / "x.log"
    log.write_text("[rooftops] 20/20 images registered, mean reprojection error 0.22 px\n")
    assert log_error(log) is None
    log.write_text("Traceback (most recent call last):\n  File \"x.py\", line 1\nMemoryError: out of memory\n")
    assert log_error(log) == "MemoryError: out of memory"
    assert log_error(tmp_path / "missing.log") is None
    tsv = tmp_path / "b.tsv"
    tsv.write_text(HEADER + "2.00\t0:00:02\tNA\tNA\tNA\tNA\t0\t0\t0\t1.5\n4.00\t0:00:04\t512.0\t1\t1\t1\t0\t0\t0\t3.5\n")
    assert read_benchmark(tsv) == {"seconds": 3.0, "max_rss_gib": 0.5, "cpu_seconds": 2.5}
    tsv.write_text("nothing here\n")
    with pytest.raises(ValueError, match="b.tsv"):
        read_benchmark(tsv)


@pytest.mark.parametrize("case", ["missing", "not json", "no format", "old version", "no datasets", "bad count", "bad kind",
                                  "twice", "bad status", "bad stage", "unknown stage key", "benchmark and seconds"])
def test_bad_manifest_exits_2_and_writes_nothing(tmp_path, capsys, case):
    path = tmp_path / "manifest.json"
    entry = {"name": "a", "kind": "mesh", "results": "results/a"}

    def manifest(*datasets, **head):
        return json.dumps({"format": MANIFEST_FORMAT, "format_version": MANIFEST_VERSION, **head, "datasets": list(datasets)})

    text = {
        "not json": "{datasets: ",
        "no format": json.dumps({"datasets": [entry]}),
        "old version": manifest(entry, format_version=0),
        "no datasets": manifest(),
        "bad count": manifest(dict(entry, manual_planes="2")),
        "bad kind": manifest(dict(entry, kind="lidar")),
        "twice": manifest(entry, entry),
        "bad status": manifest(dict(entry, status="done")),
        "bad stage": manifest(dict(entry, stages=[{"benchmark": "x.tsv"}])),
        "unknown stage key": manifest(dict(entry, stages=[{"stage": "segment", "benchmarks": ["x.tsv"]}])),
        "benchmark and seconds": manifest(dict(entry, stages=[{"stage": "segment", "benchmark": "x.tsv", "seconds": 2.0}])),
    }.get(case)
    if text is not None:
        path.write_text(text)
    assert main(["summary", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("rooftops: error: ") and str(path) in err
    assert not (tmp_path / "out").exists()
