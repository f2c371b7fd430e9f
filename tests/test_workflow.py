"""The Snakemake workflow end to end on the tiny preset: images -> mesh -> tiles -> roof
planes -> evaluation -> summary; interrupted and resumed, a failing dataset beside good
ones, re-runs, the report; plus bad configurations and the cluster profile's dry run."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = [sys.executable, "-m", "snakemake", "-s", str(REPO / "Snakefile")]


def snakemake(args, workdir, **kw):
    return subprocess.run(SNAKEMAKE + ["--directory", str(workdir)] + args, cwd=REPO, capture_output=True, text=True, **kw)


def write_config(workdir, with_samples=True, **changes):
    cfg = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    cfg["synthetic"].update(presets=["tiny"], images=None, size=None, gsd=None)
    cfg["buildings"].update(archetypes=["hip"], faces=5000)
    cfg["samples"] = str(workdir / "samples.tsv") if with_samples else None
    cfg["reconstruct"]["features"]["max_num_features"] = 2048
    for key, value in changes.items():
        cfg[key] = value
    path = workdir / ("config.yaml" if with_samples else "config_ok.yaml")
    path.write_text(yaml.safe_dump(cfg))
    return path


def unregistrable_images(folder, n=6):
    """Smooth random blobs, different in every image: nothing to match."""
    folder.mkdir(parents=True)
    rng = np.random.default_rng(1)
    for i in range(n):
        small = rng.uniform(0, 255, size=(6, 8, 3)).astype(np.uint8)
        cv2.imwrite(str(folder / f"img_{i:02d}.jpg"), cv2.resize(small, (640, 480), interpolation=cv2.INTER_CUBIC))


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """An interrupted first run, resumed with --keep-going while one dataset cannot be registered."""
    work = tmp_path_factory.mktemp("workflow")
    unregistrable_images(work / "broken")
    (work / "samples.tsv").write_text("name\timages\tmanual_planes\nbroken\tbroken\t3\n")
    config = write_config(work)
    args = ["--cores", "2", "--configfile", str(config), "--keep-going", "--rerun-incomplete"]
    # interrupt once the tiny dataset's sparse stage is finished
    first = subprocess.Popen(SNAKEMAKE + ["--directory", str(work)] + args, cwd=REPO, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL, start_new_session=True)
    stage = work / "results" / "tiny" / "reconstruct" / "sparse" / "stage.json"
    deadline = time.time() + 600
    while not stage.exists() and first.poll() is None and time.time() < deadline:
        time.sleep(0.5)
    assert stage.exists(), "the tiny dataset's sparse stage never finished"
    os.killpg(first.pid, signal.SIGINT)
    first.wait(timeout=120)
    sparse_mtime = stage.stat().st_mtime_ns
    resumed = snakemake(args, work)
    return {"work": work, "config": config, "resumed": resumed, "sparse_mtime": sparse_mtime}


def test_resumed_run_finishes_the_good_datasets_and_marks_the_failed_one(run):
    work, resumed = run["work"], run["resumed"]
    out = resumed.stdout + resumed.stderr
    assert resumed.returncode != 0, "the broken dataset must fail the run"
    # the interrupted reconstruction resumed: its finished sparse stage was kept
    assert (work / "results" / "tiny" / "reconstruct" / "sparse" / "stage.json").stat().st_mtime_ns == run["sparse_mtime"]
    # the good datasets are complete
    ev = json.loads((work / "results" / "tiny" / "evaluation.json").read_text())
    assert ev["scores"]["n_truth"] == 2 and ev["scores"]["completeness"] == ev["scores"]["correctness"] == 1.0, out[-3000:]
    hip = json.loads((work / "results" / "building_hip" / "roofs.json").read_text())
    assert hip["building"]["roof_plane_count"] == 4
    for f in ("roofs.city.json", "roofs.geojson", "roofs.png", "segments.ply", "buildings.json"):
        assert (work / "results" / "tiny" / f).exists(), f
    assert list((work / "results" / "tiny" / "buildings").iterdir()), "no building tiles"
    assert (work / "results" / "benchmarks" / "reconstruct" / "tiny.tsv").exists()
    # the failed one: its own log names the problem, the summary marks it
    log = (work / "logs" / "reconstruct" / "broken.log").read_text()
    assert "error" in log.lower() and "regist" in log.lower(), log[-2000:]
    assert not (work / "results" / "broken" / "roofs.json").exists()
    summary = json.loads((work / "results" / "summary" / "summary.json").read_text())
    status = {d["name"]: d["status"] for d in summary["datasets"]}
    assert status == {"tiny": "ok", "building_hip": "ok", "broken": "failed"}, status
    md = (work / "results" / "summary" / "accuracy.md").read_text()
    assert "broken" in md and "failed" in md.lower()


def test_rerun_does_nothing_and_a_deleted_mesh_reruns_only_its_dataset(run):
    work = run["work"]
    ok = write_config(work, with_samples=False)
    done = snakemake(["--cores", "2", "--configfile", str(ok)], work)
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    summary = json.loads((work / "results" / "summary" / "summary.json").read_text())
    assert {d["name"]: d["status"] for d in summary["datasets"]} == {"tiny": "ok", "building_hip": "ok"}
    html = (work / "results" / "summary" / "accuracy.html").read_text()
    assert "data:image/png;base64" in html
    assert (work / "results" / "summary" / "accuracy.png").exists() and (work / "results" / "summary" / "time_per_stage.png").exists()

    again = snakemake(["--cores", "2", "--configfile", str(ok), "--dry-run"], work)
    assert again.returncode == 0 and "Nothing to be done" in again.stdout + again.stderr

    # a changed parameter section re-runs the rules that read it
    cfg = yaml.safe_load(ok.read_text())
    cfg["evaluate"]["overlap"] = 0.6
    changed = work / "config_changed.yaml"
    changed.write_text(yaml.safe_dump(cfg))
    plan = snakemake(["--cores", "2", "--configfile", str(changed), "--dry-run"], work)
    stats = (plan.stdout + plan.stderr).split("Job stats:")[1]
    planned = {line.split()[0] for line in stats.splitlines()[3:] if line.strip() and line.split()[-1].isdigit()}
    assert {"evaluate", "summary"} <= planned and not planned & {"reconstruct", "tiles", "segment", "join"}, stats

    (work / "results" / "tiny" / "reconstruct" / "mesh" / "mesh.ply").unlink()
    plan = snakemake(["--cores", "2", "--configfile", str(ok), "--dry-run"], work)
    text = plan.stdout + plan.stderr
    assert plan.returncode == 0, text[-3000:]
    assert "dataset=tiny" in text and "dataset=building_hip" not in text, "only the tiny dataset's jobs re-run"
    stats = text.split("Job stats:")[1]
    planned = {line.split()[0] for line in stats.splitlines()[3:] if line.strip() and line.split()[-1].isdigit()}
    assert {"reconstruct", "tiles", "join", "evaluate", "summary"} <= planned and "synth_dataset" not in planned, stats

    report = work / "report.html"
    rep = snakemake(["--configfile", str(ok), "--report", str(report)], work)
    assert rep.returncode == 0 and report.stat().st_size > 10000, (rep.stdout + rep.stderr)[-3000:]


@pytest.mark.parametrize("change, message", [
    ({"segment": "high"}, "['segment']"),
    ({"synthetic": {"presets": ["castle"], "images": None, "size": None, "gsd": None, "seed": 0}}, "'castle' is not one of"),
    ({"synthetic": {"presets": ["tiny"], "images": "many", "size": None, "gsd": None, "seed": 0}}, "['synthetic']['images']"),
    ({"samples": "missing.tsv"}, "config key 'samples': sample sheet missing.tsv not found"),
    ({"image_folders": ["nowhere"]}, "config key 'image_folders[0]': folder nowhere not found"),
])
def test_bad_config_stops_at_start_naming_the_key(tmp_path, change, message):
    bad = write_config(tmp_path, with_samples=False, **change)
    proc = snakemake(["--cores", "1", "--dry-run", "--configfile", str(bad)], tmp_path)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0 and message in out, out[-2000:]


@pytest.mark.parametrize("sheet, message", [
    ("name\timages\nroof\tnowhere\n", "line 2 (dataset 'roof'), column 'images': folder nowhere not found"),
    ("name\timages\tmanual_planes\nroof\t.\tsix\n", "column 'manual_planes': 'six' is not a whole number"),
    ("name\timages\tmesh\nroof\t.\tx.ply\n", "give exactly one of the columns images and mesh"),
    ("name\timages\nbad name\t.\n", "column 'name'"),
    ("name\timages\tgcp\nroof\t.\tnope.txt\n", "line 2 (dataset 'roof'), column 'gcp': file nope.txt not found"),
    ("name\tmesh\tgcp\nroof\tsamples.tsv\tsamples.tsv\n", "column 'gcp': ground control points need a dataset with images"),
])
def test_bad_sample_sheet_names_row_and_column(tmp_path, sheet, message):
    (tmp_path / "samples.tsv").write_text(sheet)
    proc = snakemake(["--cores", "1", "--dry-run", "--configfile", str(write_config(tmp_path))], tmp_path)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0 and message in out, out[-2000:]


def test_slurm_profile_plans_the_default_workflow(tmp_path):
    proc = snakemake(["--profile", str(REPO / "workflow" / "profiles" / "slurm"), "--dry-run",
                      "--configfile", str(REPO / "config" / "config.yaml")], tmp_path)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert "reconstruct" in out and "synth_dataset" in out and "summary" in out
    assert "cpus_per_task=16" in out or "cpus_per_task: 16" in out or "mem_mb=32000" in out, out[-3000:]


def test_dry_run_plans_image_folders_a_sample_sheet_and_meshes(tmp_path):
    """A realistic mix: two flights given as folders, a sheet with a flight (with rig, GCPs and counts) and a mesh."""
    for name in ("north", "south", "block7"):
        (tmp_path / "flights" / name).mkdir(parents=True)
        (tmp_path / "flights" / name / "0001.jpg").write_bytes(b"")  # an image file (an empty folder is refused)
    (tmp_path / "rig.json").write_text("[]")
    (tmp_path / "house.ply").write_text("ply")
    (tmp_path / "gcp_list.txt").write_text("EPSG:32631\n")
    (tmp_path / "samples.tsv").write_text("name\timages\tmesh\trig\tgcp\tmanual_planes\n"
                                          "block7\tflights/block7\t\trig.json\tgcp_list.txt\t12\nhouse\t\thouse.ply\t\t\t6\n")
    cfg = write_config(tmp_path, image_folders=["flights/north", "flights/south"])
    proc = snakemake(["--cores", "2", "--dry-run", "--configfile", str(cfg)], tmp_path)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    for name in ("north", "south", "block7"):
        assert f"logs/reconstruct/{name}.log" in out
    assert "--rig rig.json" in out or "rig.json" in out
    assert "gcp_list.txt" in out  # an input of block7's reconstruction (passed as --gcp gcp_list.txt)
    assert "input: house.ply" in out  # the mesh goes straight to the tiles
    assert "logs/reconstruct/house.log" not in out
