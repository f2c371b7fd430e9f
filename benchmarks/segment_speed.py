"""Segmentation speed and memory: meshes of about 50k, 200k, 700k and 1.4M triangles.

Prints seconds per stage, triangles per second and peak memory: each mesh is
built, saved and segmented in a fresh process that loads it (so sizes share
no caches, and the peak RSS is what ``rooftops segment`` of that mesh needs:
the libraries, the mesh and the segmentation).  The seconds are the segmentation's;
the process's fixed start-up before it (numba's runtime, its thread pool and the
compiled kernels, :func:`rooftops.segment.pipeline.load_kernels`, as ``rooftops
segment`` loads them) is printed apart.  Not a test.

    .venv/bin/python benchmarks/segment_speed.py [--sizes 50000 200000 ...] [--archetype mansard] [--noise 0]
        [--repeat 3] [--json out.json] [--plot out.png] [--replot out.json]

``--plot`` draws seconds and peak memory against faces (``--replot`` from a saved ``--json``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time


def one(size: int, archetype: str, noise: float, repeat: int = 1) -> dict:
    """Build the mesh here, segment it ``repeat`` times, each in a fresh process that loads it
    from disk (as ``rooftops segment`` would): the peak memory is the segmentation's, not the
    mesher's.  The row is the run of the median time, with every run's seconds (``runs_s``):
    a shared 2-core machine's runs of one and the same code spread by 10-20 %."""
    import os
    import tempfile

    import numpy as np

    from rooftops.synth.buildings import building_mesh

    target, b = size, None
    for _ in range(6):  # the mesher's face count varies: keep the closest try
        trial = building_mesh(archetype, target_faces=target, seed=0, noise=noise)
        if b is None or abs(len(trial.faces) - size) < abs(len(b.faces) - size):
            b = trial
        if abs(len(b.faces) - size) <= 0.05 * size:
            break
        target = int(target * (size / len(trial.faces)) ** 0.8)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "mesh.npz")
        np.savez(path, vertices=b.vertices, faces=b.faces)
        runs = []
        for _ in range(repeat):
            out = subprocess.run([sys.executable, __file__, "--segment", path], check=True, capture_output=True,
                                 text=True)
            runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    runs.sort(key=lambda r: r["total_s"])
    row = runs[(len(runs) - 1) // 2]
    row["runs_s"] = [r["total_s"] for r in runs]
    row["s_per_million"] = round(row["total_s"] / (row["faces"] / 1e6), 3)
    row["true_roof_planes"] = b.n_planes
    return row


def _status_kib(key: str) -> int:
    """``VmRSS`` / ``VmHWM`` of this process in KiB (``ru_maxrss`` would carry over the parent's
    resident size at the fork: Linux keeps the high-water mark across exec)."""
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith(key + ":"):
                return int(line.split()[1])
    raise RuntimeError(f"/proc/self/status has no {key}")


def segment_file(path: str) -> dict:
    """Segment the mesh of an ``.npz`` (vertices, faces) with the defaults: seconds, peak RSS."""
    import numpy as np

    from rooftops.core.heap import keep_freed_memory
    from rooftops.core.progress import Progress
    from rooftops.segment.pipeline import load_kernels, segment_mesh

    keep_freed_memory()  # as ``rooftops segment`` does
    startup = load_kernels()  # as ``rooftops segment`` does: a fixed cost of the process, reported apart

    with np.load(path) as data:
        vertices, faces = data["vertices"], data["faces"]
    base = _status_kib("VmRSS")
    progress = Progress(quiet=True)
    t = time.perf_counter()
    seg = segment_mesh(vertices, faces, progress=progress)
    total = time.perf_counter() - t
    peak = _status_kib("VmHWM")
    return {
        "faces": int(len(faces)),
        "total_s": round(total, 3),
        "startup_s": round(startup, 3),
        "faces_per_s": round(len(faces) / total),
        "peak_rss_gib": round(peak / 2**20, 3),
        "rss_before_gib": round(base / 2**20, 3),
        "segments": len(seg.segments),
        "roof_planes": int(seg.roof_plane.max()) + 1,
        "stages_s": seg.timings,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=[50_000, 200_000, 700_000, 1_400_000])
    parser.add_argument("--archetype", default="mansard")
    parser.add_argument("--noise", type=float, default=0.0)
    parser.add_argument("--repeat", type=int, default=3, help="fresh-process runs per size; the median is reported")
    parser.add_argument("--json", help="write the rows here")
    parser.add_argument("--plot", help="a PNG of seconds and peak memory against faces")
    parser.add_argument("--replot", help="draw --plot from this saved --json instead of measuring")
    parser.add_argument("--segment", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.segment:
        print(json.dumps(segment_file(args.segment)))
        return
    if args.replot:
        plot(json.loads(open(args.replot).read()), args.plot or args.replot.replace(".json", ".png"))
        return
    rows = []
    for size in args.sizes:
        r = one(size, args.archetype, args.noise, max(1, args.repeat))
        rows.append(r)
        stages = "  ".join(f"{k} {v:.2f}" for k, v in r["stages_s"].items())
        spread = f" (runs {min(r['runs_s']):.2f}-{max(r['runs_s']):.2f})" if len(r["runs_s"]) > 1 else ""
        print(
            f"{r['faces']:>9,d} faces  {r['total_s']:6.2f} s{spread}  {r['s_per_million']:.2f} s/M"
            f"  {r['faces_per_s']:>9,d} faces/s  peak {r['peak_rss_gib']:.2f} GiB"
            f"  roof planes {r['roof_planes']}/{r['true_roof_planes']}  (start-up {r['startup_s']:.2f} s)\n           {stages}",
            flush=True,
        )
    print(json.dumps(rows))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    if args.plot:
        plot(rows, args.plot)


def plot(rows: list[dict], path: str) -> None:
    """Seconds (total and per stage, stacked) and peak RSS against faces, headless."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted(rows, key=lambda r: r["faces"])
    faces = [r["faces"] / 1e6 for r in rows]
    stages = list(rows[0]["stages_s"])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(11, 4.2))
    bottom = [0.0] * len(rows)
    for st in stages:
        vals = [r["stages_s"].get(st, 0.0) for r in rows]
        ax.fill_between(faces, bottom, [b + v for b, v in zip(bottom, vals)], step=None, alpha=0.8, label=st)
        bottom = [b + v for b, v in zip(bottom, vals)]
    ax.plot(faces, [r["total_s"] for r in rows], "k.-", label="total")
    per_m = rows[-1]["total_s"] / faces[-1]
    ax.plot([0, faces[-1]], [0, rows[-1]["total_s"]], "k:", lw=0.8, label=f"linear ({per_m:.1f} s per M)")
    ax.set_xlabel("faces (millions)")
    ax.set_ylabel("seconds")
    ax.set_title("segmentation time by stage")
    ax.legend(fontsize=7, loc="upper left")
    bx.plot(faces, [r["peak_rss_gib"] for r in rows], "o-", label="peak RSS")
    bx.plot(faces, [r["rss_before_gib"] for r in rows], "s--", ms=4, label="RSS before segmenting (libraries, mesh)")
    bx.axhline(4.0, color="r", ls="--", lw=0.8, label="4 GiB")
    bx.set_xlabel("faces (millions)")
    bx.set_ylabel("GiB")
    bx.set_title("peak memory (fresh process per size)")
    bx.legend(fontsize=8)
    for a in (ax, bx):
        a.set_xlim(0, None)
        a.set_ylim(0, None)
        a.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
