"""Roof planes of real LoD2.2 buildings from 3D BAG (../shared/data/3dbag), scored per plane.

Every building is meshed densely (about --faces triangles) with per-face roof-plane
labels (RoofSurface polygons that are coplanar and adjacent form one plane), given
Gaussian vertex noise of --noise metres (default 3 cm), segmented with the default
configuration, and scored with the ISPRS-style per-plane measures of
``rooftops.evaluate.metrics.plane_scores`` against the labels (areas of the clean geometry).

Prints one line per building, then the totals over all buildings: completeness,
correctness and quality for all planes and for planes over 10 m², the exact-count
share and the roof shapes of the failures.  ``--json`` writes every figure.

Data: 3D BAG by tudelft3d and 3DGI, CC BY 4.0.  Not a test.

    .venv/bin/python benchmarks/eval_3dbag.py [--faces 60000] [--noise 0.03] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from rooftops.config import EvaluateConfig, load_config
from rooftops.core.topology import face_normals
from rooftops.evaluate.labels import plane_normals
from rooftops.evaluate.metrics import plane_scores
from rooftops.segment.pipeline import segment_mesh
from rooftops.synth.cityjson import cityjson_building_meshes

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "3dbag"


def ratio(a: int, b: int) -> float:
    return a / b if b else 1.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--faces", type=int, default=60_000)
    parser.add_argument("--noise", type=float, default=0.03, help="Gaussian vertex noise, metres")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--set", action="append", default=[], help="segmentation override key=value")
    parser.add_argument("--json", type=Path, help="write every building's scores here")
    args = parser.parse_args()
    config = load_config(overrides=args.set)
    ev = EvaluateConfig()
    rng = np.random.default_rng(args.seed)
    rows = []
    for path in sorted(DATA.glob("*.city.json*")):
        for b in cityjson_building_meshes(path, target_faces=args.faces):
            _, area = face_normals(b.vertices, b.faces)
            v = b.vertices + rng.normal(scale=args.noise, size=b.vertices.shape) if args.noise else b.vertices
            t = time.perf_counter()
            seg = segment_mesh(v, b.faces, config)
            dt = time.perf_counter() - t
            s = plane_scores(
                b.plane, seg.roof_plane, area, overlap=ev.overlap, relation=ev.relation, large_plane_area=ev.large_plane_area,
                truth_normals=plane_normals(b.vertices, b.faces, b.plane), pred_normals=plane_normals(v, b.faces, seg.roof_plane),
            )
            rows.append({"file": path.name, "building": b.name, "faces": len(b.faces), "seconds": dt,
                         "roof_type": seg.roofs.building["roof_type"], "scores": s})
            print(f"{b.name[:34]:34s} faces {len(b.faces):6d} true {s['n_truth']:3d} found {s['n_pred']:3d} TP {s['tp']:3d}"
                  f"  C {s['completeness']:6.1%} R {s['correctness']:6.1%}  >10m2 C {s['large']['completeness']:6.1%}"
                  f" R {s['large']['correctness']:6.1%}  {seg.roofs.building['roof_type']:8s} {dt:5.1f} s", flush=True)

    def total(key, sub=None):
        return sum((r["scores"][sub] if sub else r["scores"])[key] for r in rows)

    tp, nt, npred = total("tp"), total("n_truth"), total("n_pred")
    ltp_t, ltp_p, lnt, lnp = total("tp_truth", "large"), total("tp_pred", "large"), total("n_truth", "large"), total("n_pred", "large")
    exact = sum(r["scores"]["n_truth"] == r["scores"]["n_pred"] for r in rows)
    rel = {k: sum(r["scores"]["relations"][k] for r in rows) for k in rows[0]["scores"]["relations"]} if rows else {}
    errors = [e["angle_deg"] for r in rows for e in r["scores"]["normal_errors"]]
    summary = {
        "buildings": len(rows), "noise_m": args.noise, "faces_target": args.faces,
        "planes_true": nt, "planes_found": npred, "tp": tp,
        "completeness": ratio(tp, nt), "correctness": ratio(tp, npred), "quality": ratio(tp, nt + npred - tp),
        "large_completeness": ratio(ltp_t, lnt), "large_correctness": ratio(ltp_p, lnp),
        "large_quality": ratio(ltp_t, lnt + lnp - ltp_p) if ltp_t == ltp_p else None,
        "large_true": lnt, "large_found": lnp,
        "exact_count_share": ratio(exact, len(rows)),
        "relations": rel,
        "normal_error_median_deg": float(np.median(errors)) if errors else None,
        "normal_error_p90_deg": float(np.percentile(errors, 90)) if errors else None,
        "seconds_median": float(np.median([r["seconds"] for r in rows])) if rows else None,
    }
    print(f"\nbuildings {len(rows)}, noise {args.noise} m, ~{args.faces} faces each")
    print(f"all planes:    completeness {summary['completeness']:.1%} ({tp}/{nt}), correctness {summary['correctness']:.1%} ({tp}/{npred}), quality {summary['quality']:.1%}")
    print(f"planes >10 m2: completeness {summary['large_completeness']:.1%} ({ltp_t}/{lnt}), correctness {summary['large_correctness']:.1%} ({ltp_p}/{lnp})")
    print(f"exact count:   {exact}/{len(rows)} = {summary['exact_count_share']:.1%}; relations {rel}")
    print(f"normal error of matched planes: median {summary['normal_error_median_deg']:.2f} deg, p90 {summary['normal_error_p90_deg']:.2f} deg")
    bad = [r for r in rows if r["scores"]["fn"] or r["scores"]["fp"]]
    for r in bad:
        s = r["scores"]
        print(f"  miss/extra: {r['building']}: true {s['n_truth']}, found {s['n_pred']}, FN {s['fn']}, FP {s['fp']}, "
              f"relations { {k: v for k, v in s['relations'].items() if v and k != '1:1'} }, type {r['roof_type']}")
    if args.json:
        args.json.write_text(json.dumps({"summary": summary, "buildings": rows}, indent=1))


if __name__ == "__main__":
    main()
