"""A reconstruction compared with its synthetic truth: ``rooftops evaluate-reconstruction``.

``rooftops evaluate-reconstruction RUN_DIR DATASET_DIR [-o OUT]`` reads a
finished run of ``rooftops reconstruct`` (``reconstruction.json``,
``sparse/model``, ``mesh/mesh.ply``) and the synthetic dataset its images
came from (``dataset.json``, ``gt/sparse``, ``gt/scene.ply`` of ``rooftops
synth``), and writes into OUT (default ``RUN_DIR/truth``):

- ``truth.json``: the run's and the dataset's paths, the run's frame, and

  - ``cameras``: camera position and rotation errors of the registered
    images (median, p90, max; positions also as a share of the flight
    altitude) after the dataset's truth (a local ENU frame about its
    geographic origin) is mapped into the run's frame, the
    :class:`~rooftops.core.georef.Georeference` of its ``reconstruction.json``
    (CRS coordinates minus an offset): ENU -> WGS84 -> CRS -> model, point by
    point (:func:`truth_to_run`), rotations by the map's local rotation
    (:func:`local_rotation`: meridian convergence included);
  - ``surface``: mesh accuracy / completeness / F-score at τ = 5, 10, 20 cm
    on the roof surfaces and on all building surfaces
    (:func:`rooftops.evaluate.surface.surface_scores`);
  - ``note``: why a part is missing (a run without a CRS — no GPS and no
    ground control points, or a scale only: the truth cannot be placed —, a
    run without mesh);

- ``truth.md``: the same as Markdown;
- ``scene.ply``: the true scene mesh in the run's frame, its face labels
  (``gt_plane``, ``building``, ``kind``) kept, so ``rooftops evaluate
  SEGMENT_OUT --labels OUT/scene.ply`` scores a segmentation of the
  reconstructed mesh; it carries the run's georeference (PLY comments).  Not
  written for a run without a CRS.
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


def truth_to_run(points, truth_origin, georeference) -> np.ndarray:
    """The run-frame positions (n, 3) of truth points (n, 3) in the dataset's ENU frame
    about ``truth_origin`` (lat, lon, alt): ENU -> WGS84 -> the run's CRS -> its model frame
    (:class:`~rooftops.core.georef.Georeference` with a CRS), all points at once."""
    from rooftops.core.geodesy import enu_to_wgs84

    p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros((0, 3))
    return georeference.from_wgs84(np.asarray(enu_to_wgs84(p, truth_origin)).reshape(-1, 3))


def local_rotation(centre, truth_origin, georeference, step: float = 10.0) -> np.ndarray:
    """(3, 3) rotation of :func:`truth_to_run` about the ENU point ``centre`` (3,):
    the nearest rotation (SVD) to its Jacobian, by differences of ``step`` metres.
    Run-frame directions = rotation @ ENU directions (the grid's meridian
    convergence; the projection's scale factor is left out)."""
    c = np.asarray(centre, dtype=np.float64).reshape(3)
    mapped = truth_to_run(c + step * np.vstack([np.zeros(3), np.eye(3)]), truth_origin, georeference)
    jac = (mapped[1:] - mapped[0]).T / step  # columns: images of east, north, up
    u, _, vt = np.linalg.svd(jac)
    d = np.sign(np.linalg.det(u @ vt))
    return u @ np.diag([1.0, 1.0, d]) @ vt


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
    if not isinstance(report.get("georeference"), dict):
        raise _error(f"{path}: no 'georeference' section (written by an older rooftops); run 'rooftops reconstruct' again")
    if not (Path(run_dir) / "sparse" / "model").is_dir():
        raise _error(f"{Path(run_dir) / 'sparse' / 'model'} not found: the run has no camera model")
    return report


def evaluate_reconstruction(run_dir, dataset, out=None) -> tuple[dict, list[Path]]:
    """Compare the run with its dataset's truth; write truth.json, truth.md and
    scene.ply into ``out`` (default RUN_DIR/truth).  Returns truth.json's
    content and the paths written."""
    from rooftops.core.colmap_model import read_model
    from rooftops.core.georef import Georeference

    run_dir, dataset = Path(run_dir), Path(dataset)
    out = Path(out) if out is not None else run_dir / TRUTH_DIR
    report = read_run(run_dir)
    try:
        georeference = Georeference.from_dict(report["georeference"], where=f"{run_dir / 'reconstruction.json'}: georeference")
    except ValueError as exc:
        raise _error(str(exc)) from None
    read_dataset(dataset)
    images = read_model(run_dir / "sparse" / "model").images
    mesh = run_dir / (report.get("mesh") or {}).get("ply", "mesh/mesh.ply")
    out.mkdir(parents=True, exist_ok=True)
    truth = {"rooftops_version": __version__, "run": str(run_dir),
             **truth_comparison(dataset, out, images, georeference, mesh)}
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


def truth_comparison(dataset: Path, out: Path, images, georeference, mesh_path: Path) -> dict:
    """Camera and surface errors of a run against its synthetic dataset; the true
    scene in the run's frame as ``out/scene.ply`` (removed when there is no frame).

    images: the run's registered images [(image_id, camera_id, name, Pose)];
    georeference: the run's :class:`~rooftops.core.georef.Georeference` (its
    ``reconstruction.json``'s); without a CRS (method "none" or "scale") the
    truth cannot be placed in the run's frame and only a note is returned.
    """
    from rooftops.core.colmap_model import read_model
    from rooftops.core.georef import describe, georeference_comments
    from rooftops.core.plyio import read_ply, write_labelled_ply
    from rooftops.evaluate.surface import surface_scores

    dataset, out = Path(dataset), Path(out)
    record = json.loads((dataset / "dataset.json").read_text())
    o = record["origin"]
    truth_origin = (o["latitude"], o["longitude"], o["altitude"])
    result: dict = {"dataset": str(dataset), "frame": describe(georeference),
                    "georeference": None if georeference is None else georeference.to_dict()}
    if georeference is None or not georeference.crs:
        (out / SCENE_PLY).unlink(missing_ok=True)
        why = ("its scale is arbitrary (no GPS, no ground control points)" if georeference is None or not georeference.metric
               else "it has a scale but no CRS (no GPS, no ground control points)")
        result["note"] = (f"the run's frame cannot be placed on the earth, {why}: camera and surface errors "
                          "need a run georeferenced by GPS or ground control points")
        return result
    model = read_model(dataset / "gt" / "sparse")
    true = {name: pose for _, _, name, pose in model.images}
    pairs = [(pose, true[name]) for _, _, name, pose in images if name in true]
    pos_err, rot_err = [], []
    if pairs:
        centres = np.array([tp.centre for _, tp in pairs])  # (k, 3) true centres, ENU
        mapped = truth_to_run(centres, truth_origin, georeference)  # (k, 3) in the run's frame
        rot = local_rotation(centres.mean(axis=0), truth_origin, georeference)  # run <- ENU directions
        run_c = np.array([pose.centre for pose, _ in pairs])
        pos_err = np.linalg.norm(run_c - mapped, axis=1).tolist()
        run_r = np.stack([pose.R for pose, _ in pairs])  # (k, 3, 3) world -> camera
        true_r = np.stack([tp.R for _, tp in pairs]) @ rot.T  # the true rotations, run frame -> camera
        cos = (np.einsum("kij,kij->k", run_r, true_r) - 1.0) / 2.0  # trace(R_run @ R_true.T)
        rot_err = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))).tolist()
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
    gv, gf = truth_to_run(gt.vertices, truth_origin, georeference), gt.faces
    plane, building, kind = (gt.face_label(k) for k in ("gt_plane", "building", "kind"))
    tmp = out / ".scene.tmp.ply"
    write_labelled_ply(tmp, gv, gf, {"gt_plane": plane, "building": building, "kind": kind},
                       comments=georeference_comments(georeference))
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
