"""benchmarks/peers.py --quick end to end: every method on every mesh, times, ratios, files.

Runs the benchmark in a subprocess (about 90 s on 2 cores).  Needs the optional
``bench`` extra (the PyPI ``cgal`` package); the real buildings come from
``../shared/data`` (the real group is checked only where it is present).
"""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from .conftest import REPO, SHARED

pytest.importorskip("CGAL.CGAL_Shape_detection", reason="the bench extra (cgal) is not installed")

METHODS = {"rooftops", "rooftops_thesis", "cgal_rg", "cgal_ransac", "o3d_ransac", "o3d_patches"}


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("peers")
    proc = subprocess.run([sys.executable, str(REPO / "benchmarks" / "peers.py"), "--quick", "--out", str(out)],
                          cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out, json.loads((out / "peers.json").read_text()), proc.stderr


@pytest.mark.slow
def test_every_method_on_every_mesh(quick):
    _, data, _ = quick
    meshes = [m for m in data["meshes"] if m["group"] != "tuning" and "skipped" not in m]
    assert {m["group"] for m in meshes} >= {"synthetic", "density", "scaling"}
    for m in meshes:
        ran = {r["method"]: r for r in m["runs"]}
        want = {"rooftops", "cgal_rg"} if m["group"] == "scaling" else METHODS
        assert set(ran) == want, m["name"]
        for r in ran.values():
            assert "error" not in r, (m["name"], r)
            assert r["seconds"] > 0 and r["peak_mib"] >= 0
            assert r["ratio"] > 0
        assert ran["rooftops"]["ratio"] == pytest.approx(1.0)
    if (SHARED / "data").exists():
        assert sum(m["group"] == "real" for m in meshes) >= 2
    # the sweep chose a setting for every peer, and the summary has every method per group
    assert set(data["best_params"]) == METHODS - {"rooftops", "rooftops_thesis"}
    for group in ("synthetic", "density"):
        assert set(data["summary"][group]) == METHODS


@pytest.mark.slow
def test_rooftops_finds_the_clean_gable(quick):
    _, data, _ = quick
    gable = next(m for m in data["meshes"] if m["group"] == "synthetic" and m["archetype"] == "gable"
                 and m["noise_rel"] == 0)
    r = next(r for r in gable["runs"] if r["method"] == "rooftops")
    assert r["tp"] / r["n_truth"] >= 0.9


@pytest.mark.slow
def test_outputs_and_progress(quick):
    out, _, stderr = quick
    for name in ("peers.md", "peers.json", "peers_scaling.png", "peers_density.png"):
        assert (out / name).stat().st_size > 0, name
    md = (out / "peers.md").read_text()
    assert "roof filter" in md and "Command:" in md and "## synthetic" in md
    assert stderr.count(" rooftops ") >= 3  # one progress line per mesh and method
