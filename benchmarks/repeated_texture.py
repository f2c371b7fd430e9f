"""A flight that COLMAP may join wrongly: ground texture repeating every 74.6 m (issue 12).

Renders the ``repeated`` preset (two buildings 60 m apart, 45 images at 800x600, exact GPS,
``scene.ground_period_m`` 74.6 m, three flight lines with 30 % side overlap), reconstructs it
with ``rooftops reconstruct`` (capped sizes) and prints the exit code, the registered images,
the images that disagreed with their GPS and what the repair made of them
(RUN/sparse/stage.json ``repair``, ``disagreeing``) and, from
``rooftops evaluate-reconstruction`` (RUN/truth/truth.json), each camera's position error
against the truth.  "Right" means every camera within 1 % of the flight altitude of its true
position; otherwise the run must have been refused with exit 2.  With ``--old`` the same again
with ``georeference.gps_accuracy_m=1000`` (nothing disagrees: no repair, no refusal), for
comparison.  Not a test; about 5-15 minutes on 2 cores.

    .venv/bin/python benchmarks/repeated_texture.py [--old] [--keep DIR] [--set KEY=VALUE ...]
"""

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from rooftops.cli import main  # noqa: E402

#: sizes capped to keep a run short on a small machine
CAPS = ["features.max_num_features=2048", "mesh.target_faces=60000"]


def _similarity(a: np.ndarray, b: np.ndarray):
    """Umeyama: the similarity x -> s R x + t taking points a (k, 3) onto b (k, 3)."""
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    u, sv, vt = np.linalg.svd((b - mb).T @ (a - ma))
    d = np.eye(3)
    d[2, 2] = np.sign(np.linalg.det(u @ vt))
    r = u @ d @ vt
    s = float((sv * np.diag(d)).sum() / max(((a - ma) ** 2).sum(), 1e-12))
    return lambda x: s * (x - ma) @ r.T + mb


def glue_offsets(run_dir: Path, data: Path, tol: float) -> str:
    """Per flight line, the mean offset (m, ENU) of its cameras from the truth when the model
    is brought onto the truth by the cameras of the line that agrees with most others
    (a block glued one texture period away shows as an offset of about the period)."""
    import pycolmap

    rec = pycolmap.Reconstruction(str(run_dir / "sparse" / "model"))
    images = json.loads((data / "dataset.json").read_text())["images"]
    true = {im["name"]: (np.asarray(im["centre"], float), im["line"]) for im in images}
    names = [im.name for im in rec.images.values() if im.name in true]
    if len(names) < 3:
        return "too few cameras"
    model = np.array([rec.images[i].projection_center() for i in rec.images if rec.images[i].name in true])
    truth = np.array([true[n][0] for n in names])
    line = np.array([true[n][1] for n in names])
    best = None
    for ln in np.unique(line):
        sel = line == ln
        if sel.sum() < 3:
            continue
        err = _similarity(model[sel], truth[sel])(model) - truth
        agree = int((np.linalg.norm(err, axis=1) <= tol).sum())
        if best is None or agree > best[0]:
            best = (agree, err)
    if best is None:
        return "no line with 3 cameras"
    return "; ".join(f"line {ln}: {np.round(best[1][line == ln].mean(axis=0), 1).tolist()}" for ln in np.unique(line))


def run(data: Path, run_dir: Path, label: str, extra: list[str]) -> None:
    args = ["reconstruct", str(data / "images"), "-o", str(run_dir), "--quiet"]
    for s in CAPS + extra:
        args += ["--set", s]
    t = time.perf_counter()
    rc = main(args)
    print(f"[{label}] rooftops {' '.join(args[1:])}\n[{label}] exit {rc} after {time.perf_counter() - t:.0f} s", flush=True)
    stage = run_dir / "sparse" / "stage.json"
    if not stage.exists():
        print(f"[{label}] no sparse model")
        return
    st = json.loads(stage.read_text())["stats"]
    print(f"[{label}] registered {st.get('registered')} of {st.get('images_usable')} "
          f"({st.get('mean_reprojection_error_px')} px); GPS fit inliers {st.get('gps_inliers')} of {st.get('gps_images')}")
    print(f"[{label}] GPS residual (after any repair) median "
          f"{st.get('gps_residual_median_m', float('nan')):.2f} m, max {st.get('gps_residual_max_m', float('nan')):.2f} m")
    rep = st.get("repair")
    if rep:
        print(f"[{label}] repair: {len(rep['tried'])} images tried in {rep['blocks']} block(s), {len(rep['placed'])} placed "
              f"by their GPS, {len(rep['not_placed'])} not placed"
              + (f", block residual max {rep['block_residual_max_m']:.2f} m" if rep.get("block_residual_max_m") is not None else ""))
    else:
        print(f"[{label}] no images disagreed with their GPS after the fit (no repair)")
    alt = json.loads((data / "dataset.json").read_text())["flight"]["altitude"]
    if (run_dir / "sparse" / "model").is_dir():
        print(f"[{label}] mean camera offset per flight line after a similarity on the best line (ENU, m): "
              f"{glue_offsets(run_dir, data, 0.01 * alt)}")
    still = st.get("disagreeing") or []
    print(f"[{label}] still disagreeing: {len(still)}" + (": " + ", ".join(d["name"] for d in still[:10]) if still else ""))
    if not (run_dir / "reconstruction.json").exists():
        return
    if main(["evaluate-reconstruction", str(run_dir), str(data), "--quiet"]) != 0:
        print(f"[{label}] evaluate-reconstruction failed")
        return
    truth = json.loads((run_dir / "truth" / "truth.json").read_text())
    c = truth.get("cameras")
    if not c or not c.get("compared"):
        print(f"[{label}] no camera comparison: {truth.get('note')}")
        return
    worst = c["position_error_m"]["max"]
    e = c["position_error_m"]
    print(f"[{label}] cameras compared {c['compared']}: position error median {e['median']:.3f} m, p90 {e['p90']:.3f} m, "
          f"max {worst:.3f} m ({100 * worst / alt:.2f} % of the {alt:.0f} m altitude); rotation error max "
          f"{c['rotation_error_deg']['max']:.3f} deg")
    roofs = (truth.get("surface") or {}).get("roofs")
    if roofs:  # a building lost or doubled by a wrong glue shows here
        print(f"[{label}] roofs at 10 cm: accuracy {roofs['accuracy']['0.1']:.1%}, completeness {roofs['completeness']['0.1']:.1%}")
    right = worst <= 0.01 * alt
    verdict = "reconstructed right" if right else ("refused (exit 2)" if rc == 2 else "WRONG MODEL ACCEPTED")
    print(f"[{label}] verdict: {verdict}", flush=True)


def cli() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", action="store_true", help="also run with gps_accuracy_m=1000 (no repair, no refusal)")
    ap.add_argument("--keep", type=Path, help="work folder to keep (default: a temporary one)")
    ap.add_argument("--set", action="append", default=[], help="extra reconstruct override (repeatable)")
    ap.add_argument("--synth-set", action="append", default=[], help="override of the preset, e.g. scene.ground_period_m=0")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        work = args.keep or Path(tmp)
        data = work / "data"
        if not (data / "dataset.json").exists():
            t = time.perf_counter()
            synth = ["synth", "repeated", "-o", str(data), "--quiet"] + [a for s in args.synth_set for a in ("--set", s)]
            assert main(synth) == 0
            print(f"synthesised {data} in {time.perf_counter() - t:.0f} s", flush=True)
        run(data, work / "run", "default", args.set)
        if args.old:
            run(data, work / "run_old", "gps_accuracy_m=1000", args.set + ["georeference.gps_accuracy_m=1000"])


if __name__ == "__main__":
    cli()
