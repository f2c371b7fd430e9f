"""A village flight from images to every building's roof planes, with the figures the README reports (issue 13).

Renders the ``village`` preset (by default reduced to fit a laptop run: ``--village-size`` m
square, ``--buildings`` houses, ``--images`` images; the full preset is 1,950 images), then runs,
each stage as its own ``rooftops`` process: ``reconstruct`` → ``evaluate-reconstruction`` →
``tiles --points`` (every tile meshed again from the dense points) → ``segment`` per tile →
``join`` → ``evaluate`` against the exact truth.  Prints and writes (``--out``, JSON) per stage
the seconds and peak memory (the process's max RSS), the registered images and reprojection
error, the tiles against the true buildings (houses of ``tiles.min_footprint_area`` or more),
the roof planes found against the truth (completeness, correctness at 50 % mutual overlap;
> 10 m² variants) and the fewest triangles on a true roof plane of 10 m² or more.

    .venv/bin/python benchmarks/village.py [--keep DIR] [--images 100] [--size 800x600] [--gsd 0.1]
        [--village-size 120] [--buildings 6] [--set KEY=VALUE ...]   # --set: synth overrides

The default: 7 buildings (6 houses, 1 shed) on a 120 m village with an embankment, a mound,
36 trees and the 3° slope; 100 images (20 exposures of the 5-camera rig at 53 m, 60 % / 40 %
overlap); rendering about 7 minutes, the rest 15-25 minutes on 2 cores.
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
ROOFTOPS = [sys.executable, "-m", "rooftops"]


def run(args: list, log: Path) -> dict:
    """One rooftops command as a child process: seconds and peak RSS (GiB); exits on failure."""
    started = time.perf_counter()
    with open(log, "ab") as fh:
        proc = subprocess.Popen(ROOFTOPS + [str(a) for a in args], stdout=fh, stderr=subprocess.STDOUT, cwd=ROOT)
        _, status, usage = os.wait4(proc.pid, 0)
    seconds = time.perf_counter() - started
    if os.waitstatus_to_exitcode(status) != 0:
        sys.exit(f"{' '.join(map(str, args[:2]))} failed (exit {os.waitstatus_to_exitcode(status)}); see {log}")
    return {"seconds": round(seconds, 1), "peak_rss_gib": round(usage.ru_maxrss / 2**20, 2)}


def roof_plane_triangles(truth_ply: Path, segments_ply: Path, min_area: float = 10.0) -> dict:
    """Triangles of the joined mesh on each true roof plane of ``min_area`` m² or more (nearest truth face)."""
    from scipy.spatial import cKDTree

    from rooftops.core.mesh import face_areas
    from rooftops.core.plyio import read_ply

    truth, mesh = read_ply(truth_ply), read_ply(segments_ply)
    plane = truth.face_label("gt_plane")
    area = np.bincount(plane[plane >= 0], face_areas(truth.vertices, truth.faces)[plane >= 0])
    dist, near = cKDTree(truth.vertices[truth.faces].mean(axis=1)).query(mesh.vertices[mesh.faces].mean(axis=1))
    on = plane[near]
    on = on[(on >= 0) & (dist < 0.5)]
    count = np.bincount(on, minlength=len(area))
    big = np.flatnonzero(area >= min_area)
    return {"planes_10m2": int(len(big)), "min_triangles": int(count[big].min()) if len(big) else None,
            "median_triangles": float(np.median(count[big])) if len(big) else None,
            "planes_under_100_triangles": int((count[big] < 100).sum())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--keep", type=Path, help="work folder (kept; a finished render is reused)")
    ap.add_argument("--images", type=int, default=100)
    ap.add_argument("--size", default="800x600")
    ap.add_argument("--gsd", type=float, default=0.1)
    ap.add_argument("--village-size", type=float, default=120.0)
    ap.add_argument("--buildings", type=int, default=6)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--set", action="append", default=[], help="synth override")
    ap.add_argument("--out", type=Path, help="write the figures as JSON here")
    a = ap.parse_args()
    work = a.keep or Path(tempfile.mkdtemp(prefix="village_"))
    work.mkdir(parents=True, exist_ok=True)
    log = work / "log.txt"
    data, run_dir = work / "data", work / "run"
    stages = {}
    overrides = [f"scene.village_size={a.village_size}", f"scene.village_buildings={a.buildings}",
                 f"scene.village_sheds={max(1, a.buildings // 4)}", f"scene.trees={6 * a.buildings}",
                 f"scene.tree_groups={max(1, a.buildings // 4)}", "scene.embankments=1", "scene.mounds=1",
                 "flight.front_overlap=0.6", "flight.side_overlap=0.4", *a.set]
    if not (data / "dataset.json").exists():
        sets = [x for o in overrides for x in ("--set", o)]
        stages["synth"] = run(["synth", "village", "-o", data, "--images", a.images, "--size", a.size, "--gsd", a.gsd,
                               "--seed", a.seed, *sets], log)
    stages["reconstruct"] = run(["reconstruct", data / "images", "-o", run_dir], log)
    stages["evaluate_reconstruction"] = run(["evaluate-reconstruction", run_dir, data], log)
    stages["tiles"] = run(["tiles", run_dir / "mesh" / "mesh.ply", "--points", run_dir / "mesh" / "fused.ply",
                           "-o", work / "tiles"], log)
    index = json.loads((work / "tiles" / "tiles.json").read_text())
    seg = {"seconds": 0.0, "peak_rss_gib": 0.0}
    for t in index["tiles"]:
        r = run(["segment", work / "tiles" / t["file"], "-o", work / "buildings" / t["name"], "--quiet"], log)
        seg = {"seconds": round(seg["seconds"] + r["seconds"], 1), "peak_rss_gib": max(seg["peak_rss_gib"], r["peak_rss_gib"])}
    stages["segment"] = seg
    stages["join"] = run(["join", work / "tiles", work / "buildings", "-o", work / "roofs",
                          "--reconstruction", run_dir / "reconstruction.json"], log)
    stages["evaluate"] = run(["evaluate", work / "roofs", "--labels", run_dir / "truth" / "scene.ply", "--quiet"], log)

    rec = json.loads((run_dir / "reconstruction.json").read_text())
    truth = json.loads((run_dir / "truth" / "truth.json").read_text())
    ev = json.loads((work / "roofs" / "evaluation.json").read_text())["scores"]
    dataset = json.loads((data / "dataset.json").read_text())
    sparse = rec["sparse"]
    figures = {
        "dataset": {"images": sparse.get("images_usable"), "size": a.size, "gsd_m": a.gsd, "village_size_m": a.village_size,
                    "buildings": a.buildings, "overrides": overrides},
        "registered": sparse.get("registered"), "reprojection_px": sparse.get("mean_reprojection_error_px"),
        "georeference": {k: rec["georeference"].get(k) for k in ("method", "crs", "gps_residual_median_m", "gps_residual_max_m")},
        "cameras": {"position_error_m_median": truth["cameras"]["position_error_m"]["median"],
                    "rotation_error_deg_median": truth["cameras"]["rotation_error_deg"]["median"]},
        "roof_surface_10cm": {k: truth["surface"]["roofs"][k]["0.1"] for k in ("accuracy", "completeness")},
        "tiles": len(index["tiles"]), "rejected": [r["reason"] for r in index["rejected"]],
        "tile_faces": [t["faces"] for t in index["tiles"]],
        "tile_edges_m": [t.get("mesh", {}).get("median_edge_m") for t in index["tiles"]],
        "roof_planes": {k: ev[k] for k in ("n_truth", "n_pred", "completeness", "correctness", "quality")},
        "roof_planes_10m2": {k: ev["large"][k] for k in ("n_truth", "completeness", "correctness")},
        "triangles": roof_plane_triangles(run_dir / "truth" / "scene.ply", work / "roofs" / "segments.ply"),
        "stages": stages,
        "total_seconds_images_to_tiles": round(sum(stages[s]["seconds"] for s in ("reconstruct", "tiles")), 1),
        "peak_rss_gib": max(s["peak_rss_gib"] for s in stages.values()),
        "true_buildings": len(dataset["scene"]["buildings"]),
    }
    text = json.dumps(figures, indent=1)
    print(text)
    if a.out:
        a.out.write_text(text)


if __name__ == "__main__":
    main()
