"""Roof planes of real LoD2 buildings, scored per plane, with the cause of every miss.

Sources (``../shared/data``, read at run time):

- ``3dbag``: 3D BAG LoD2.2 CityJSON (Delft and others; tudelft3d and 3DGI, CC BY 4.0);
- ``fuerth``: 111 Bavarian LoD2 buildings, CityGML 1.0 (Bayerische Vermessungsverwaltung, CC BY 4.0);
- ``berlin``: 61 Berlin LoD2 buildings, CityGML (Senatsverwaltung fuer Stadtentwicklung Berlin, dl-de/by-2-0);
- ``tum``: the TUM main building, CityGML 3.0 (Bayerische Vermessungsverwaltung, CC BY 4.0).

Every building becomes a labelled mesh (``rooftops truth``: coplanar adjacent
RoofSurfaces one plane, walls and ground kept, unevenly remeshed at each
``--edges`` target edge, Gaussian vertex noise of ``--noise`` m), is segmented with
the default configuration and scored at 50 % mutual overlap
(:func:`rooftops.evaluate.metrics.plane_scores`).  Printed per edge, per source
and overall: completeness / correctness over all planes and over planes
> 10 m², the share of buildings whose count of planes >= 2 m² is exact, the
relations, and the unmatched true planes by area and cause
(:mod:`rooftops.evaluate.misses`) with the roof rules that refused their segments.

    .venv/bin/python benchmarks/real_roofs.py [--edges 0.1 0.25] [--noise 0.03] [--sources 3dbag fuerth berlin tum]
        [--every N] [--jobs 2] [--json out.json]

Not a test.  On 2 cores ``--edges 0.25 --every 2`` takes about 5 minutes and
``--edges 0.1 --every 3 --max-faces 600000`` about 15 (8 of its 81 buildings,
mostly Berlin's, are over that cap at 10 cm); every building at 10 cm (Berlin's
largest near 3 million faces) takes hours.
"""

from __future__ import annotations

import argparse
import json
import time
from collections import Counter
from concurrent.futures import ProcessPoolExecutor
from contextlib import nullcontext
from multiprocessing import get_context
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
SOURCES = {
    "3dbag": sorted((DATA / "3dbag").glob("*.city.json*")),
    "fuerth": [DATA / "citygml" / "fuerth_lod2_111_buildings.gml"],
    "berlin": [DATA / "citygml" / "berlin_lod2_61_buildings.gml"],
    "tum": [DATA / "citygml" / "tum_main_entrance_lod2_citygml3.gml"],
}
SMALL_PLANE = 2.0  # m²: the exact count is over planes at least this large


def ratio(a, b) -> float:
    return a / b if b else 1.0


def score_building(task):
    """Mesh, segment and score one building: a JSON-able record."""
    source, building, edge, noise, seed, overrides, max_faces = task
    from rooftops.config import EvaluateConfig, load_config
    from rooftops.core.topology import face_normals
    from rooftops.evaluate.labels import plane_normals
    from rooftops.evaluate.metrics import plane_scores
    from rooftops.evaluate.misses import miss_causes
    from rooftops.segment.pipeline import segment_mesh
    from rooftops.synth.citymodel import BuildingSkipped, labelled_mesh

    try:
        b = labelled_mesh(building, edge=edge, noise=0.0, seed=seed, max_faces=max_faces)
    except BuildingSkipped as exc:
        return {"source": source, "building": building.name, "skipped": str(exc)}
    rng = np.random.default_rng(seed)
    v = b.vertices + rng.normal(scale=noise, size=b.vertices.shape) if noise else b.vertices
    _, area = face_normals(b.vertices, b.faces)
    t = time.perf_counter()
    seg = segment_mesh(v, b.faces, load_config(overrides=overrides))
    dt = time.perf_counter() - t
    ev = EvaluateConfig()
    truth_n = plane_normals(b.vertices, b.faces, b.plane)
    s = plane_scores(b.plane, seg.roof_plane, area, overlap=ev.overlap, relation=ev.relation,
                     large_plane_area=ev.large_plane_area)
    misses = miss_causes(b.plane, seg.segment, seg.roofs.segment_class, seg.roofs.segment_plane, area, s,
                         truth_normals=truth_n, rules=seg.roofs.rules)
    n_true = sum(p["area"] >= SMALL_PLANE for p in s["truth_planes"])
    n_found = sum(p["area"] >= SMALL_PLANE for p in s["pred_planes"])
    keep = ("n_truth", "n_pred", "tp", "relations", "large")
    return {
        "source": source, "building": b.name, "faces": int(len(b.faces)), "seconds": dt,
        "scores": {k: s[k] for k in keep},
        "spurious": [p["area"] for p in s["pred_planes"] if p["matched"] is None],
        "truth_areas": [p["area"] for p in s["truth_planes"]],
        "count_true": int(n_true), "count_found": int(n_found), "misses": misses,
    }


def summarise(rows: list[dict]) -> dict:
    rows = [r for r in rows if "scores" in r]

    def total(key, sub=None):
        return sum((r["scores"][sub] if sub else r["scores"])[key] for r in rows)

    tp, nt, npred = total("tp"), total("n_truth"), total("n_pred")
    lt, lp = total("tp_truth", "large"), total("tp_pred", "large")
    lnt, lnp = total("n_truth", "large"), total("n_pred", "large")
    misses = [m for r in rows for m in r["misses"]]
    from rooftops.evaluate.misses import cause_table

    return {
        "buildings": len(rows), "planes_true": nt, "planes_found": npred, "tp": tp,
        "completeness": ratio(tp, nt), "correctness": ratio(tp, npred),
        "large_completeness": ratio(lt, lnt), "large_correctness": ratio(lp, lnp), "large_true": lnt, "large_found": lnp,
        "exact_count_share": ratio(sum(r["count_true"] == r["count_found"] for r in rows), len(rows)),
        "relations": dict(sum((Counter(r["scores"]["relations"]) for r in rows), Counter())),
        "causes": cause_table(misses),
        "failed_rules": dict(Counter(f for m in misses if m["cause"] == "non-roof" for f in m["failed"])),
        "non_roof_classes": dict(Counter(m["class"] for m in misses if m["cause"] == "non-roof")),
        "spurious_small": sum(a < SMALL_PLANE for r in rows for a in r["spurious"]),
        "seconds_median": float(np.median([r["seconds"] for r in rows])) if rows else None,
        "faces_median": int(np.median([r["faces"] for r in rows])) if rows else None,
    }


def print_summary(name: str, s: dict) -> None:
    if not s["buildings"]:
        print(f"  {name:8s}    0 bldgs")
        return
    print(f"  {name:8s} {s['buildings']:4d} bldgs  planes {s['planes_true']:4d} found {s['planes_found']:4d}"
          f"  C {s['completeness']:.3f} R {s['correctness']:.3f}  >10 m² C {s['large_completeness']:.3f}"
          f" R {s['large_correctness']:.3f} ({s['large_true']}/{s['large_found']})  exact {s['exact_count_share']:.1%}"
          f"  faces~{s['faces_median']} {s['seconds_median']:.1f} s/bldg")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--edges", type=float, nargs="+", default=[0.1, 0.25], help="target mesh edges, metres")
    parser.add_argument("--noise", type=float, default=0.03, help="Gaussian vertex noise, metres")
    parser.add_argument("--sources", nargs="+", default=list(SOURCES), choices=list(SOURCES))
    parser.add_argument("--every", type=int, default=1, help="take every N-th building of each source (quick runs)")
    parser.add_argument("--max-faces", type=int, default=2_000_000, help="skip buildings meshed larger than this")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--set", action="append", default=[], help="segmentation override key=value")
    parser.add_argument("--verbose", action="store_true", help="one line per building and every miss")
    parser.add_argument("--json", type=Path, help="write every record here")
    args = parser.parse_args()
    from rooftops.synth.citymodel import read_city_buildings

    buildings = []
    for source in args.sources:
        found = [b for path in SOURCES[source] for b in read_city_buildings(path)]
        buildings += [(source, b) for b in found[:: args.every]]
    print(f"{len(buildings)} buildings from {', '.join(args.sources)}; noise {args.noise} m", flush=True)
    out = {}
    for edge in args.edges:
        tasks = [(src, b, edge, args.noise, args.seed, args.set, args.max_faces) for src, b in buildings]
        t0 = time.perf_counter()
        rows = []
        pool = ProcessPoolExecutor(args.jobs, mp_context=get_context("spawn")) if args.jobs > 1 else None
        with pool or nullcontext():
            for i, r in enumerate(pool.map(score_building, tasks, chunksize=1) if pool else map(score_building, tasks)):
                rows.append(r)
                if args.verbose and "scores" in r:
                    s = r["scores"]
                    print(f"    {r['source']:6s} {r['building'][:30]:30s} {r['faces']:8d} f  true {s['n_truth']:3d} found"
                          f" {s['n_pred']:3d} TP {s['tp']:3d}  {r['seconds']:5.1f} s", flush=True)
                    for m in r["misses"]:
                        print(f"        miss {m['area']:7.2f} m² {m['cause']:9s} {m['class']:6s} {','.join(m['failed'])}"
                              f" by {m['by']}")
                elif (i + 1) % 20 == 0:
                    print(f"    {i + 1}/{len(tasks)} buildings, {time.perf_counter() - t0:.0f} s", flush=True)
        skipped = [r for r in rows if "skipped" in r]
        print(f"\nedge {edge} m ({time.perf_counter() - t0:.0f} s; {len(skipped)} skipped: "
              f"{Counter(r['skipped'].split(':')[0] for r in skipped)})")
        per = {src: summarise([r for r in rows if r["source"] == src]) for src in args.sources}
        per["all"] = summarise(rows)
        for name, s in per.items():
            print_summary(name, s)
        s = per["all"]
        print(f"  relations {s['relations']}; spurious planes < {SMALL_PLANE:g} m²: {s['spurious_small']}")
        print("  unmatched true planes by area and cause:")
        for row in s["causes"]:
            print("    " + "  ".join(f"{k} {v}" for k, v in row.items()))
        print(f"  own segments classed non-roof: {s['non_roof_classes']}; rules they failed: {s['failed_rules']}")
        out[str(edge)] = {"summary": per, "buildings": rows}
    if args.json:
        args.json.write_text(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
