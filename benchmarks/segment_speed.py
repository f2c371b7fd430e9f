"""Segmentation speed and memory: meshes of about 50k, 200k, 700k and 1.4M triangles.

Prints seconds per stage, triangles per second and peak memory (RSS of a
fresh process per size, so sizes do not share caches).  Not a test.

    .venv/bin/python benchmarks/segment_speed.py [--sizes 50000 200000 ...] [--archetype mansard] [--noise 0]
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import time


def one(size: int, archetype: str, noise: float) -> dict:
    from rooftops.core.progress import Progress
    from rooftops.segment.pipeline import segment_mesh
    from rooftops.synth.buildings import building_mesh

    target, b = size, None
    for _ in range(6):  # the mesher's face count varies: keep the closest try
        trial = building_mesh(archetype, target_faces=target, seed=0, noise=noise)
        if b is None or abs(len(trial.faces) - size) < abs(len(b.faces) - size):
            b = trial
        if abs(len(b.faces) - size) <= 0.05 * size:
            break
        target = int(target * (size / len(trial.faces)) ** 0.8)
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    progress = Progress(quiet=True)
    t = time.perf_counter()
    seg = segment_mesh(b.vertices, b.faces, progress=progress)
    total = time.perf_counter() - t
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return {
        "faces": int(len(b.faces)),
        "total_s": round(total, 3),
        "faces_per_s": round(len(b.faces) / total),
        "peak_rss_gib": round(peak / 2**20, 3),
        "rss_before_gib": round(base / 2**20, 3),
        "segments": len(seg.segments),
        "roof_planes": int(seg.roof_plane.max()) + 1,
        "true_roof_planes": b.n_planes,
        "stages_s": seg.timings,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--sizes", type=int, nargs="+", default=[50_000, 200_000, 700_000, 1_400_000])
    parser.add_argument("--archetype", default="mansard")
    parser.add_argument("--noise", type=float, default=0.0)
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one:
        print(json.dumps(one(args.one, args.archetype, args.noise)))
        return
    rows = []
    for size in args.sizes:
        out = subprocess.run(
            [sys.executable, __file__, "--one", str(size), "--archetype", args.archetype, "--noise", str(args.noise)],
            check=True, capture_output=True, text=True,
        )
        r = json.loads(out.stdout.strip().splitlines()[-1])
        rows.append(r)
        stages = "  ".join(f"{k} {v:.2f}" for k, v in r["stages_s"].items())
        print(
            f"{r['faces']:>9,d} faces  {r['total_s']:6.2f} s  {r['faces_per_s']:>9,d} faces/s  peak {r['peak_rss_gib']:.2f} GiB"
            f"  roof planes {r['roof_planes']}/{r['true_roof_planes']}\n           {stages}",
            flush=True,
        )
    print(json.dumps(rows))


if __name__ == "__main__":
    main()
