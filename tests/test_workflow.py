"""The Snakemake workflow on a tiny configuration, end to end, plus lint and a dry run."""

import json
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
SNAKEMAKE = [sys.executable, "-m", "snakemake", "-s", str(REPO / "Snakefile")]


def run(args, cwd):
    return subprocess.run(SNAKEMAKE + args, cwd=cwd, capture_output=True, text=True)


def test_tiny_workflow_runs_and_reruns_nothing(tmp_path):
    cfg = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    cfg["demo"] = {"archetypes": ["gable", "hip"], "faces": 5000, "seed": 0, "noise": 0.0}
    (tmp_path / "config").mkdir()
    (tmp_path / "config" / "config.yaml").write_text(yaml.safe_dump(cfg))
    proc = run(["--cores", "2", "--directory", str(tmp_path), "--configfile", str(tmp_path / "config" / "config.yaml")], REPO)
    assert proc.returncode == 0, proc.stderr[-3000:]
    for name, planes in (("demo_gable", 2), ("demo_hip", 4)):
        record = json.loads((tmp_path / "results" / name / "segments.json").read_text())
        assert record["roof_plane_count"] == planes
        assert (tmp_path / "results" / name / "segments.ply").exists()
        roofs = json.loads((tmp_path / "results" / name / "roofs.json").read_text())
        assert roofs["building"]["roof_type"] == name.removeprefix("demo_")
        ev = json.loads((tmp_path / "results" / name / "evaluation.json").read_text())
        assert ev["scores"]["completeness"] == ev["scores"]["correctness"] == 1.0
        assert (tmp_path / "logs" / "segment" / f"{name}.log").exists()
        assert (tmp_path / "results" / "benchmarks" / "segment" / f"{name}.tsv").exists()
    again = run(["--cores", "2", "--directory", str(tmp_path), "--configfile", str(tmp_path / "config" / "config.yaml"), "--dry-run"], REPO)
    assert again.returncode == 0 and "Nothing to be done" in again.stdout + again.stderr


def test_bad_config_stops_at_start_naming_the_key(tmp_path):
    cfg = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    cfg["segment"]["merge"]["threshold"] = "high"
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump(cfg))
    proc = run(["--cores", "1", "--dry-run", "--directory", str(tmp_path), "--configfile", str(bad)], REPO)
    out = proc.stdout + proc.stderr
    assert proc.returncode != 0
    assert "['segment']['merge']['threshold']" in out and "is not of type 'number'" in out
