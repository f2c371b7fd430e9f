"""The same roof planes at every mesh density and noise level: the archetypes on a grid.

Every synthetic archetype (``rooftops.synth.buildings.ARCHETYPES``) is meshed
unevenly (``rooftops.synth.polymesh.mesh_polygons``) at each boundary spacing of
``--spacings`` (the clean mesh's median edge is printed: spacings 0.14, 0.28, 0.6,
1.15 give edges of about 5-7, 9-13, 20-27 and 40-55 cm), given Gaussian vertex
noise of each ``--noise`` (metres, seed 1), segmented with the default
configuration and scored per plane (50 % mutual overlap) against the clean
labels.  A run is exact when every true roof plane is matched one to one and
nothing else is found.  Prints one line per run and a table of exact runs per
(edge, noise); ``--json`` writes every run.

``tests/test_density.py`` runs the spacings 0.28 (2 cm noise), 0.6 and 1.15 (1 and 3 cm)
in the suite; the densest meshes here (300k-700k faces, 15-45 s each on 2 cores) are
too slow for it.  The whole default grid takes about 20 minutes on 2 cores.  Not a test.

    .venv/bin/python benchmarks/density_grid.py [--spacings 0.14 0.28 0.6 1.15] [--noise 0.01 0.02 0.03]
        [--archetypes gable dormer ...] [--even] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def run(archetype: str, spacing: float, noises, uneven: bool = True) -> list[dict]:
    """Mesh ``archetype`` at ``spacing`` once; segment and score it at every noise level.
    Each row also gives the median edge on the smallest roof plane (``small_edge``): the
    uneven meshing gives a small polygon up to 1.6x the spacing's edges, so a dormer slope
    of the 1.15 row is meshed at about 1 m though the median edge is 52 cm."""
    from rooftops.config import EvaluateConfig
    from rooftops.core.mesh import median_edge_length
    from rooftops.core.topology import face_normals
    from rooftops.evaluate.metrics import plane_scores
    from rooftops.segment.pipeline import segment_mesh
    from rooftops.synth.buildings import building_polygons
    from rooftops.synth.polymesh import mesh_polygons

    polys, n_planes, _ = building_polygons(archetype, margin=3.0)
    v, f, face_poly = mesh_polygons(polys, spacing, seed=0, uneven=uneven)
    plane = np.array([p.plane for p in polys])[face_poly]
    _, area = face_normals(v, f)
    edge = median_edge_length(v, f)
    roof = plane >= 0
    smallest = np.bincount(plane[roof], weights=area[roof]).argmin()
    small_edge = median_edge_length(v, f[plane == smallest])
    ev = EvaluateConfig()
    rows = []
    for noise in noises:
        noisy = v + np.random.default_rng(1).normal(scale=noise, size=v.shape)
        t = time.perf_counter()
        seg = segment_mesh(noisy, f)
        seconds = time.perf_counter() - t
        s = plane_scores(plane, seg.roof_plane, area, overlap=ev.overlap, relation=ev.relation,
                         large_plane_area=ev.large_plane_area)
        rows.append({"archetype": archetype, "spacing": spacing, "uneven": uneven, "edge": round(float(edge), 4),
                     "small_edge": round(float(small_edge), 4), "noise": noise,
                     "faces": int(len(f)), "seconds": round(seconds, 2), "true": int(n_planes), "tp": int(s["tp"]),
                     "found": int(s["n_pred"]), "exact": bool(s["tp"] == s["n_pred"] == n_planes),
                     "relations": {k: v for k, v in s["relations"].items() if v}})
    return rows


def table(rows: list[dict]) -> str:
    """Markdown table: exact runs / runs per spacing (median edge range) and noise."""
    noises = sorted({r["noise"] for r in rows})
    lines = ["| spacing | median edge (clean) | " + " | ".join(f"noise {n * 100:g} cm" for n in noises) + " |",
             "|---:|---:|" + "---:|" * len(noises)]
    for sp in sorted({r["spacing"] for r in rows}):
        at = [r for r in rows if r["spacing"] == sp]
        edges = [r["edge"] for r in at]
        cells = []
        for n in noises:
            here = [r for r in at if r["noise"] == n]
            miss = ", ".join(f"{r['archetype']} {r['tp']}/{r['true']}+{r['found'] - r['tp']}" for r in here if not r["exact"])
            cells.append(f"{sum(r['exact'] for r in here)} / {len(here)}" + (f" ({miss})" if miss else ""))
        lines.append(f"| {sp:g} | {min(edges) * 100:.0f}-{max(edges) * 100:.0f} cm | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    from rooftops.synth.buildings import ARCHETYPES

    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--spacings", type=float, nargs="+", default=[0.14, 0.28, 0.6, 1.15])
    parser.add_argument("--noise", type=float, nargs="+", default=[0.01, 0.02, 0.03])
    parser.add_argument("--archetypes", nargs="+", default=list(ARCHETYPES), choices=list(ARCHETYPES))
    parser.add_argument("--even", action="store_true",
                        help="mesh every polygon at the spacing (median edges of about 0.8 x the spacing: "
                             "0.0625 0.125 0.25 0.5 give 5, 10, 20 and 40 cm) instead of unevenly")
    parser.add_argument("--json", help="write every run here")
    args = parser.parse_args()
    rows = []
    for sp in args.spacings:
        for a in args.archetypes:
            for r in run(a, sp, args.noise, uneven=not args.even):
                rows.append(r)
                print(f"{r['archetype']:12s} spacing {sp:<5g} edge {r['edge']:.3f} (smallest plane "
                      f"{r['small_edge']:.2f})  noise {r['noise']:<5g} "
                      f"{r['faces']:>8,d} faces {r['seconds']:6.1f} s  {r['tp']}/{r['true']} found {r['found']}"
                      f"  {'exact' if r['exact'] else r['relations']}", flush=True)
    print()
    print(table(rows))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()
