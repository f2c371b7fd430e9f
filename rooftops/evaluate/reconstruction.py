"""A reconstruction compared with its synthetic truth: ``rooftops evaluate-reconstruction``.

``rooftops evaluate-reconstruction RUN_DIR DATASET_DIR [-o OUT]`` reads a
finished run of ``rooftops reconstruct`` (``reconstruction.json``,
``sparse/model``, ``mesh/mesh.ply``) and the synthetic dataset its images
came from (``dataset.json``, ``gt/sparse``, ``gt/scene.ply`` of ``rooftops
synth``), and writes into OUT (default ``RUN_DIR/truth``):

- ``truth.json``: the run's and the dataset's paths, the run's frame, and

  - ``cameras``: camera position and rotation errors of the registered
    images (median, p90, max; positions also as a share of the flight
    altitude) after the run's ENU frame and the dataset's are related by
    their geographic origins (:func:`frame_shift`);
  - ``surface``: mesh accuracy / completeness / F-score at τ = 5, 10, 20 cm
    on the roof surfaces and on all building surfaces
    (:func:`rooftops.evaluate.surface.surface_scores`);
  - ``note``: why a part is missing (a run without GPS, a run without mesh);

- ``truth.md``: the same as Markdown;
- ``scene.ply``: the true scene mesh in the run's frame, its face labels
  (``gt_plane``, ``building``, ``kind``) kept, so ``rooftops evaluate
  SEGMENT_OUT --labels OUT/scene.ply`` scores a segmentation of the
  reconstructed mesh.  Not written for a run without GPS alignment.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from rooftops import __version__
from rooftops.core.jsonio import read_json
from rooftops.evaluate.surface import TAUS, tau_key

#: the default output folder, under RUN_DIR
TRUTH_DIR = "truth"
TRUTH_JSON, TRUTH_MD, SCENE_PLY = "truth.json", "truth.md", "scene.ply"
#: dataset.json's format of a synthetic dataset
SYNTHETIC_FORMAT = "rooftops.synthetic"


def frame_shift(run_origin, truth_origin) -> np.ndarray:
    """(3,) position of the truth frame's origin in the run's ENU frame (origins (lat, lon, alt))."""
    from rooftops.core.geodesy import wgs84_to_enu

    return np.asarray(wgs84_to_enu(np.asarray(truth_origin, float), np.asarray(run_origin, float)), float).reshape(3)


def _error(message: str):
    from rooftops.evaluate.labels import EvaluationError

    return EvaluationError(message)


def read_dataset(dataset) -> dict:
    """dataset.json of a synthetic dataset folder, checked (with its gt/sparse and gt/scene.ply)."""
    dataset = Path(dataset)
    path = dataset / "dataset.json"
    record = read_json(path, _error, missing=f"not found: {dataset} is not a synthetic dataset of 'rooftops synth'")
    if not isinstance(record, dict) or record.get("format") != SYNTHETIC_FORMAT:
        raise _error(f"{path}: not a synthetic dataset (format {SYNTHETIC_FORMAT!r} expected)")
    for part in ("gt/sparse", "gt/scene.ply"):
        if not (dataset / part).exists():
            raise _error(f"{dataset / part} not found: the dataset has no ground truth")
    return record


def read_run(run_dir) -> dict:
    """reconstruction.json of a finished ``rooftops reconstruct`` run, checked."""
    path = Path(run_dir) / "reconstruction.json"
    report = read_json(path, _error, missing=f"not found: {run_dir} is not a finished run of 'rooftops reconstruct'")
    if not isinstance(report, dict) or not isinstance(report.get("sparse"), dict):
        raise _error(f"{path}: not a reconstruction report (no 'sparse')")
    if not (Path(run_dir) / "sparse" / "model").is_dir():
        raise _error(f"{Path(run_dir) / 'sparse' / 'model'} not found: the run has no camera model")
    return report


def evaluate_reconstruction(run_dir, dataset, out=None) -> tuple[dict, list[Path]]:
    """Compare the run with its dataset's truth; write truth.json, truth.md and
    scene.ply into ``out`` (default RUN_DIR/truth).  Returns truth.json's
    content and the paths written."""
    from rooftops.core.colmap_model import read_model

    run_dir, dataset = Path(run_dir), Path(dataset)
    out = Path(out) if out is not None else run_dir / TRUTH_DIR
    report = read_run(run_dir)
    read_dataset(dataset)
    images = read_model(run_dir / "sparse" / "model").images
    mesh = run_dir / (report.get("mesh") or {}).get("ply", "mesh/mesh.ply")
    out.mkdir(parents=True, exist_ok=True)
    truth = {"rooftops_version": __version__, "run": str(run_dir),
             **truth_comparison(dataset, out, images, report["sparse"], mesh)}
    paths = []
    if (out / SCENE_PLY).exists():
        truth["scene"] = SCENE_PLY
        paths.append(out / SCENE_PLY)
    for name, text in ((TRUTH_JSON, json.dumps(truth, indent=1)), (TRUTH_MD, truth_markdown(truth))):
        tmp = out / f".{name}.tmp"
        tmp.write_text(text)
        tmp.replace(out / name)
        paths.append(out / name)
    return truth, paths


def truth_comparison(dataset: Path, out: Path, images, sparse_stats: dict, mesh_path: Path) -> dict:
    """Camera and surface errors of a run against its synthetic dataset; the true
    scene in the run's frame as ``out/scene.ply`` (removed when there is no frame).

    images: the run's registered images [(image_id, camera_id, name, Pose)];
    sparse_stats: reconstruction.json's ``sparse`` (``origin``, ``frame``).
    """
    from rooftops.core.colmap_model import read_model
    from rooftops.core.plyio import read_ply, write_labelled_ply
    from rooftops.evaluate.surface import surface_scores

    dataset, out = Path(dataset), Path(out)
    record = json.loads((dataset / "dataset.json").read_text())
    o = record["origin"]
    truth_origin = (o["latitude"], o["longitude"], o["altitude"])
    run_origin = sparse_stats.get("origin")
    result: dict = {"dataset": str(dataset), "frame": sparse_stats.get("frame")}
    if run_origin is None:
        (out / SCENE_PLY).unlink(missing_ok=True)
        result["note"] = "no GPS alignment: camera and surface errors need a georeferenced run"
        return result
    shift = frame_shift(run_origin, truth_origin)  # truth coordinates + shift = run coordinates
    model = read_model(dataset / "gt" / "sparse")
    true = {name: pose for _, _, name, pose in model.images}
    pos_err, rot_err = [], []
    for _, _, name, pose in images:
        if name not in true:
            continue
        tp = true[name]
        pos_err.append(float(np.linalg.norm(pose.centre - (tp.centre + shift))))
        cos = (np.trace(pose.R @ tp.R.T) - 1.0) / 2.0
        rot_err.append(float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))))
    altitude = float(record["flight"]["altitude"])
    result["cameras"] = {
        "compared": len(pos_err),
        "position_error_m": {"median": _q(pos_err, 50), "p90": _q(pos_err, 90), "max": _q(pos_err, 100)},
        "position_error_of_altitude": {"median": _q(pos_err, 50, altitude), "max": _q(pos_err, 100, altitude)},
        "rotation_error_deg": {"median": _q(rot_err, 50), "p90": _q(rot_err, 90), "max": _q(rot_err, 100)},
        "flight_altitude_m": altitude,
    }
    gt_path = dataset / "gt" / "scene.ply"
    gt = read_ply(gt_path)
    gv, gf = gt.vertices + shift, gt.faces
    plane, building, kind = (gt.face_label(k) for k in ("gt_plane", "building", "kind"))
    tmp = out / ".scene.tmp.ply"
    write_labelled_ply(tmp, gv, gf, {"gt_plane": plane, "building": building, "kind": kind})
    tmp.replace(out / SCENE_PLY)
    mesh_path = Path(mesh_path)
    mesh = read_ply(mesh_path, require_faces=False) if mesh_path.exists() else None
    if mesh is None or len(mesh.faces) == 0:
        result["note"] = "the run produced no mesh: no surface scores"
    else:
        rv, rf = mesh.vertices, mesh.faces
        result["surface"] = {
            "roofs": surface_scores(rv, rf, gv, gf, TAUS, true_mask=plane >= 0),
            "buildings": surface_scores(rv, rf, gv, gf, TAUS, true_mask=building >= 0),
        }
    return result


def _q(values, q, scale=1.0):
    return float(np.percentile(values, q) / scale) if values else None


def _fmt(x, unit="", digits=3):
    return "–" if x is None else f"{x:.{digits}g}{unit}"


def truth_markdown(t: dict) -> str:
    """``truth.md``: the content of truth.json as Markdown."""
    lines = ["# Reconstruction against the ground truth", "",
             f"Run `{t.get('run', '–')}` against the synthetic dataset `{t['dataset']}` (run frame: {t.get('frame') or '–'})."]
    if "cameras" in t:
        c = t["cameras"]
        lines += [
            "",
            f"Cameras ({c['compared']}): position error median {_fmt(c['position_error_m']['median'], ' m')}, max "
            f"{_fmt(c['position_error_m']['max'], ' m')} ({_fmt(100 * (c['position_error_of_altitude']['max'] or 0), ' %')} of the "
            f"{c['flight_altitude_m']:.1f} m flight altitude); rotation error median {_fmt(c['rotation_error_deg']['median'], '°')}, max "
            f"{_fmt(c['rotation_error_deg']['max'], '°')}.",
        ]
    if "surface" in t:
        lines += ["", "| surface | τ | accuracy | completeness | F-score |", "|---|---:|---:|---:|---:|"]
        for part, sc in t["surface"].items():
            for tau in TAUS:
                k = tau_key(tau)
                lines.append(f"| {part} | {tau * 100:.0f} cm | {100 * sc['accuracy'][k]:.1f} % | {100 * sc['completeness'][k]:.1f} % | {100 * sc['fscore'][k]:.1f} % |")
    if "scene" in t:
        lines += ["", f"The true scene in the run's frame, with its labels: `{t['scene']}` "
                      f"(for `rooftops evaluate SEGMENT_OUT --labels {t['scene']}`)."]
    if "note" in t:
        lines += ["", t["note"]]
    lines.append("")
    return "\n".join(lines)
