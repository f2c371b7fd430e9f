"""The smallest roof plane the segmentation finds reliably, by mesh density and vertex noise.

Test building: a compact gable (28 m x 9 m, pitch 45 deg) carrying eight gable
dormers of widths 0.6 to 5.5 m on its south slope, so that its 16 dormer planes
span about 0.6 to 8.6 m² (each true plane's area is measured on the labelled
clean mesh, not assumed), plus the 2 main slopes (about 110 and 175 m²).
``--building wide`` adds a second one with lower-pitched, shallower dormers
(dormer_pitch 25 deg, front 0.6 m: other shapes, areas 0.85 to 6.8 m²).

For every mesh edge in ``--edges`` (the boundary spacing of
``rooftops.synth.polymesh.mesh_polygons``, uneven meshing; the segmentation's
measured median edge is printed beside it), every Gaussian vertex noise in
``--noise`` (metres) and every seed in ``--seeds`` (the seed of both the uneven
meshing and the noise), the building is meshed, noised, segmented with the
default configuration and scored with ``plane_scores`` (overlap 0.5) against
the clean labels (areas of the clean vertices).

Prints one line per run (faces, seconds, true planes missed and what became
of each: mostly not roof, merged into which true plane, or split), then per (edge, noise) the
detection rate of the true planes in area bins and the smallest reliable
plane: the smallest true-plane area A such that at least ``--reliable`` (90 %)
of the true planes of area >= A are matched (None if there is none).  Writes
a plot (detection rate vs true-plane area, log x, one line per edge, one panel
per noise) to ``--plot`` and, with ``--json``, every figure.

Defaults are cut to fit about 10 minutes on 2 cores: one building, one seed
(``--seeds 0 1`` for two) and edges 0.15, 0.25, 0.4 m.  Edge 0.1 m (~510k
faces) costs 3-6 minutes per segmentation (2 shared cores, more with noise,
when the normal filter runs): ``--edges 0.1 0.15 0.25`` takes about half an hour.
Not a test.

    .venv/bin/python benchmarks/small_planes.py [--edges 0.15 0.25 0.4] [--noise 0.01 0.03 0.05]
        [--seeds 0] [--building compact wide] [--plot docs/img/small_planes.png] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from rooftops.config import EvaluateConfig, load_config
from rooftops.core.topology import face_normals
from rooftops.evaluate.metrics import plane_scores
from rooftops.segment.pipeline import segment_mesh
from rooftops.synth.buildings import building_polygons
from rooftops.synth.polymesh import mesh_polygons

ROOT = Path(__file__).resolve().parents[1]


def _dormer_row(widths, gap):
    """(x0, x1) of dormers of the given widths, ``gap`` apart and from the gable ends; and the length."""
    out, x = [], gap
    for w in widths:
        out.append((round(x, 6), round(x + w, 6)))
        x += w + gap
    return tuple(out), round(x, 6)


def _buildings():
    compact, length = _dormer_row((0.6, 1.0, 1.5, 2.0, 2.75, 3.5, 4.5, 5.5), 0.7)
    wide, length_w = _dormer_row((0.9, 1.4, 2.0, 2.7, 3.5, 4.5, 5.5), 0.7)
    return {
        # dormer eaves 2 m above the main eave, fronts 0.4 m from it: deep dormers
        "compact": dict(L=length, W=9.0, H=2.5, pitch=45.0, dormers=compact, front=0.4, eave=2.0, dormer_pitch=35.0),
        # shallower, lower-pitched dormers
        "wide": dict(L=length_w, W=9.0, H=2.5, pitch=45.0, dormers=wide, front=0.6, eave=2.2, dormer_pitch=25.0),
    }


BUILDINGS = _buildings()


def plane_name(k: int) -> str:
    return {0: "south", 1: "north"}.get(k, f"d{(k - 2) // 2}{'we'[k % 2]}")


def smallest_reliable(areas, matched, share=0.9):
    """The smallest area A with at least ``share`` of the planes of area >= A matched (None: none)."""
    order = np.argsort(areas)
    a, m = np.asarray(areas, float)[order], np.asarray(matched, float)[order]
    rate = np.cumsum(m[::-1])[::-1] / np.arange(len(a), 0, -1)  # matched share of planes >= a[i]
    r = np.round(a, 2)  # mirror-image planes differ by round-off
    first = np.r_[True, r[1:] > r[:-1]]  # ties: "area >= A" counts all planes of area A
    ok = np.flatnonzero((rate >= share) & first)
    return float(a[ok[0]]) if ok.size else None


def fate(g, truth, pred, area):
    """What became of an unmatched true plane g: mostly not roof, merged into another true plane's
    predicted plane, or split (its largest predicted piece is its own but under the overlap)."""
    k = truth == g
    labels, inv = np.unique(pred[k], return_inverse=True)
    shares = np.bincount(inv, weights=area[k]) / area[k].sum()
    p = labels[np.argmax(shares)]
    top = f"{shares.max():.0%}"
    if p < 0:
        return f"not roof ({top} of it)"
    kp = pred == p
    owners, oinv = np.unique(truth[kp], return_inverse=True)
    owner = owners[np.argmax(np.bincount(oinv, weights=area[kp]))]
    if owner != g:
        return f"merged into {plane_name(owner) if owner >= 0 else 'non-roof'} ({top} of it there)"
    return f"split ({top} of it in its best plane)"


def bin_label(lo, hi):
    if lo <= 0:
        return f"<{hi:g}"
    if not np.isfinite(hi):
        return f">{lo:g}"
    return f"{lo:g}-{hi:g}"


def plot(summary, bins, path: Path, reliable: float):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    noises = sorted({s["noise"] for s in summary})
    edges = sorted({s["edge"] for s in summary})
    fig, axes = plt.subplots(1, len(noises), figsize=(4.2 * len(noises) + 0.8, 3.8), sharey=True, squeeze=False,
                             constrained_layout=True)
    cmap = plt.get_cmap("viridis")
    for ax, noise in zip(axes[0], noises):
        for k, edge in enumerate(edges):
            s = next(x for x in summary if x["noise"] == noise and x["edge"] == edge)
            pts = [(b["mean_area"], b["rate"]) for b in s["bins"] if b["n"]]
            colour = cmap(k / max(1, len(edges) - 1) * 0.85)
            ax.plot(*zip(*pts), "o-", color=colour, label=f"edge {edge:g} m")
            if s["smallest_reliable"] is not None:
                ax.axvline(s["smallest_reliable"], color=colour, linestyle=":", linewidth=1)
        ax.axhline(reliable, color="#999999", linewidth=0.8, linestyle="--")
        ax.set_xscale("log")
        ax.set_ylim(-0.03, 1.05)
        ax.set_xlabel("true plane area (m², bin mean)")
        ax.set_title(f"noise {noise * 100:g} cm")
        ax.grid(True, which="both", alpha=0.3)
    axes[0][0].set_ylabel("detection rate (overlap 0.5)")
    axes[0][-1].legend(fontsize="small", loc="lower right")
    fig.suptitle("Detected roof planes by area (dotted: smallest reliable plane)", fontsize="medium")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--edges", type=float, nargs="+", default=[0.15, 0.25, 0.4], help="mesh edge lengths, metres")
    parser.add_argument("--noise", type=float, nargs="+", default=[0.01, 0.03, 0.05], help="Gaussian vertex noise, metres")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--building", nargs="+", default=["compact"], choices=sorted(BUILDINGS))
    parser.add_argument("--bins", type=float, nargs="+", default=[1, 2, 3, 5, 8, 20], help="area bin edges, m²")
    parser.add_argument("--reliable", type=float, default=0.9, help="detection rate that counts as reliable")
    parser.add_argument("--margin", type=float, default=0.3, help="ground apron around the building, metres")
    parser.add_argument("--set", action="append", default=[], help="segmentation override key=value")
    parser.add_argument("--plot", type=Path, default=ROOT / "docs" / "img" / "small_planes.png")
    parser.add_argument("--json", type=Path, help="write every figure here")
    args = parser.parse_args()
    start = time.perf_counter()
    config = load_config(overrides=args.set)
    ev = EvaluateConfig()
    bins = [0.0] + sorted(args.bins) + [np.inf]
    polys = {}
    for name in args.building:
        polys[name] = building_polygons("dormer", margin=args.margin, **BUILDINGS[name])  # raises if a dormer does not fit

    runs = []
    for edge in args.edges:
        for noise in args.noise:
            for seed in args.seeds:
                for name in args.building:
                    ps, n_planes, _ = polys[name]
                    v, f, fp = mesh_polygons(ps, edge, seed=seed, uneven=True)
                    truth = np.array([p.plane for p in ps])[fp]
                    _, area = face_normals(v, f)
                    rng = np.random.default_rng(seed)
                    vn = v + rng.normal(scale=noise, size=v.shape) if noise else v
                    t = time.perf_counter()
                    seg = segment_mesh(vn, f, config)
                    dt = time.perf_counter() - t
                    s = plane_scores(truth, seg.roof_plane, area, overlap=ev.overlap, relation=ev.relation,
                                     large_plane_area=ev.large_plane_area)
                    planes = [{"id": p["id"], "name": plane_name(p["id"]), "area": p["area"],
                               "matched": p["matched"] is not None, "share": p["share"],
                               "fate": None if p["matched"] is not None else fate(p["id"], truth, seg.roof_plane, area)} for p in s["truth_planes"]]
                    median = seg.params["resolved"]["median_edge_length"]
                    runs.append({"building": name, "edge": edge, "noise": noise, "seed": seed, "faces": len(f),
                                 "median_edge": median, "seconds": dt, "n_pred": s["n_pred"], "tp": s["tp"],
                                 "relations": s["relations"], "planes": planes})
                    missed = [p for p in planes if not p["matched"]]
                    print(f"{name:8s} edge {edge:5.3f} (median {median:.3f}) noise {noise:5.3f} seed {seed}: "
                          f"{len(f):7d} faces {dt:6.1f} s  true {s['n_truth']:2d} found {s['n_pred']:2d} TP {s['tp']:2d}",
                          flush=True)
                    for p in sorted(missed, key=lambda p: p["area"]):
                        print(f"    missed {p['name']:5s} {p['area']:7.2f} m2: {p['fate']}")

    summary = []
    for edge in args.edges:
        for noise in args.noise:
            sel = [p for r in runs if r["edge"] == edge and r["noise"] == noise for p in r["planes"]]
            a = np.array([p["area"] for p in sel])
            m = np.array([p["matched"] for p in sel])
            rows = []
            for lo, hi in zip(bins[:-1], bins[1:]):
                k = (a >= lo) & (a < hi)
                rows.append({"lo": lo if np.isfinite(lo) else None, "hi": hi if np.isfinite(hi) else None,
                             "label": bin_label(lo, hi), "n": int(k.sum()), "matched": int(m[k].sum()),
                             "rate": float(m[k].mean()) if k.any() else None,
                             "mean_area": float(a[k].mean()) if k.any() else None})
            med = float(np.median([r["median_edge"] for r in runs if r["edge"] == edge and r["noise"] == noise]))
            summary.append({"edge": edge, "noise": noise, "median_edge": med, "bins": rows,
                            "smallest_reliable": smallest_reliable(a, m, args.reliable),
                            "smallest_matched": float(a[m].min()) if m.any() else None,
                            "largest_missed": float(a[~m].max()) if (~m).any() else None})

    labels = [bin_label(lo, hi) for lo, hi in zip(bins[:-1], bins[1:])]
    print(f"\ndetection rate (matched/true, overlap {ev.overlap}) by true-plane area (m²); buildings {args.building}, "
          f"seeds {args.seeds}")
    print(f"{'edge':>5s} {'median':>6s} {'noise':>5s} " + " ".join(f"{x:>11s}" for x in labels)
          + f"  smallest reliable ({args.reliable:.0%})  largest missed")
    for s in summary:
        cells = " ".join(f"{'-':>11s}" if b["rate"] is None else f"{b['rate']:5.0%} {b['matched']:2d}/{b['n']:<2d}"
                         for b in s["bins"])
        sr = "None" if s["smallest_reliable"] is None else f"{s['smallest_reliable']:.2f} m2"
        lm = "-" if s["largest_missed"] is None else f"{s['largest_missed']:.2f} m2"
        print(f"{s['edge']:5.3f} {s['median_edge']:6.3f} {s['noise']:5.3f} {cells}  {sr:>22s}  {lm:>14s}")

    fates = {}
    for r in runs:
        for p in r["planes"]:
            if p["fate"]:
                key = p["fate"].split(" (")[0]
                fates[key] = fates.get(key, 0) + 1
    print(f"\nmissed planes by fate: {dict(sorted(fates.items(), key=lambda kv: -kv[1]))}")
    path = plot(summary, bins, args.plot, args.reliable)
    elapsed = time.perf_counter() - start
    print(f"plot: {path}")
    print(f"elapsed {elapsed:.0f} s ({len(runs)} segmentations, {sum(r['seconds'] for r in runs):.0f} s segmenting)")
    if args.json:
        buildings = {b: {k: ([list(d) for d in v] if k == "dormers" else v) for k, v in BUILDINGS[b].items()}
                     for b in args.building}
        args.json.write_text(json.dumps({"buildings": buildings, "summary": summary, "runs": runs, "elapsed_s": elapsed,
                                         "parameters": {"reliable": args.reliable, "overlap": ev.overlap,
                                                        "margin": args.margin, "overrides": args.set}}, indent=1))


if __name__ == "__main__":
    main()
