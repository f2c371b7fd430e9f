"""rooftops against CGAL region growing on one dense, noisy real building, back to back in one process.

The building (``SOURCE NAME``: a source of ``benchmarks/real_roofs.py`` and the end of a
building id) is meshed by :func:`rooftops.synth.citymodel.labelled_mesh` at ``EDGE`` metres
with Gaussian vertex noise of ``NOISE`` metres; CGAL region growing runs with the
parameters ``benchmarks/peers.py`` chose on its tuning meshes (``--epsilon-f`` etc.), its
segments pass the peers' roof filter; each method runs ``--pairs`` times (2), alternately
(the first rooftops call also pays its imports).  Prints seconds and planes per call.

    .venv/bin/python benchmarks/one_mesh_vs_cgal.py 3dbag 0503100000033964 0.07 0.02

Not a test; needs the ``bench`` extra.  On 2 shared cores (2026-12-17): 499,988 faces,
CGAL 228 s and 171 s (0 of 3 planes), rooftops 57 s and 52 s (2 of 3).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

import peers  # noqa: E402
from real_roofs import SOURCES  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("source", choices=list(SOURCES))
    parser.add_argument("name", help="the end of the building's id")
    parser.add_argument("edge", type=float, help="target median edge, metres")
    parser.add_argument("noise", type=float, help="Gaussian vertex noise, metres")
    parser.add_argument("--epsilon-f", type=float, default=1.0)
    parser.add_argument("--cluster-epsilon-f", type=float, default=3.0)
    parser.add_argument("--normal-threshold", type=float, default=0.85)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--pairs", type=int, default=2, help="CGAL / rooftops pairs, alternately")
    args = parser.parse_args()
    from rooftops.synth.citymodel import labelled_mesh, read_city_buildings

    found = [b for p in SOURCES[args.source] for b in read_city_buildings(p) if b.name.endswith(args.name)]
    if not found:
        sys.exit(f"no building of {args.source} ends with {args.name!r}")
    b = labelled_mesh(found[0], edge=args.edge, max_faces=5_000_000)
    v = b.vertices + np.random.default_rng(args.seed).normal(scale=args.noise, size=b.vertices.shape)
    print(f"{found[0].name}: {len(b.faces)} faces, edge {args.edge} m, noise {args.noise} m", flush=True)
    params = {"epsilon_f": args.epsilon_f, "cluster_epsilon_f": args.cluster_epsilon_f,
              "normal_threshold": args.normal_threshold}
    for method in ("cgal_rg", "rooftops") * args.pairs:
        t = time.perf_counter()
        label = peers.call(method, v, b.faces, params)
        dt = time.perf_counter() - t
        if method != "rooftops":
            label = peers.roof_filter(label, v, b.faces)
        s = peers.score(b.plane, label, b.vertices, b.faces)
        print(f"{method:9s} {dt:8.1f} s  true {s['n_truth']}  found {s['n_pred']}  TP {s['tp']}", flush=True)


if __name__ == "__main__":
    main()
