"""The reconstruction report: statistics, and errors against synthetic ground truth.

With a synthetic dataset (``dataset.json`` + ``gt/``): camera position and
rotation errors after alignment (the run's ENU frame and the dataset's are
related by their geographic origins), and mesh accuracy / completeness /
F-score at τ = 5, 10, 20 cm on the roof surfaces and on all building
surfaces (:func:`rooftops.recon.accuracy.surface_scores`).  The true scene
mesh is also written into the run's frame (``truth/scene.ply``, labels kept)
so ``rooftops evaluate`` can score a segmentation of the reconstructed mesh.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

#: distances (m) of the surface scores
TAUS = (0.05, 0.10, 0.20)


def frame_shift(run_origin, truth_origin) -> np.ndarray:
    """(3,) position of the truth frame's origin in the run's ENU frame (origins (lat, lon, alt))."""
    from ..synth.geo import wgs84_to_enu

    return np.asarray(wgs84_to_enu(np.asarray(truth_origin, float), np.asarray(run_origin, float)), float).reshape(3)


def truth_comparison(dataset: Path, run_dir: Path, images, sparse_stats: dict) -> dict:
    """Camera and surface errors of a run against its synthetic dataset.

    images: the run's registered images [(image_id, camera_id, name, Pose)].
    """
    import trimesh

    from ..export import read_face_property, write_labelled_ply
    from ..synth.colmap_model import read_model
    from .accuracy import surface_scores

    record = json.loads((dataset / "dataset.json").read_text())
    o = record["origin"]
    truth_origin = (o["latitude"], o["longitude"], o["altitude"])
    run_origin = sparse_stats.get("origin")
    out: dict = {"dataset": str(dataset), "frame": sparse_stats.get("frame")}
    if run_origin is None:
        out["note"] = "no GPS alignment: camera and surface errors need a georeferenced run"
        return out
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
    out["cameras"] = {
        "compared": len(pos_err),
        "position_error_m": {"median": _q(pos_err, 50), "p90": _q(pos_err, 90), "max": _q(pos_err, 100)},
        "position_error_of_altitude": {"median": _q(pos_err, 50, altitude), "max": _q(pos_err, 100, altitude)},
        "rotation_error_deg": {"median": _q(rot_err, 50), "p90": _q(rot_err, 90), "max": _q(rot_err, 100)},
        "flight_altitude_m": altitude,
    }
    gt_path = dataset / "gt" / "scene.ply"
    gt = trimesh.load(gt_path, process=False)
    gv, gf = np.asarray(gt.vertices) + shift, np.asarray(gt.faces)
    plane = read_face_property(gt_path, "gt_plane")
    building = read_face_property(gt_path, "building")
    kind = read_face_property(gt_path, "kind")
    (run_dir / "truth").mkdir(exist_ok=True)
    write_labelled_ply(run_dir / "truth" / "scene.ply", gv, gf, {"gt_plane": plane, "building": building, "kind": kind})
    mesh_path = run_dir / "mesh" / "mesh.ply"
    mesh = trimesh.load(mesh_path, process=False) if mesh_path.exists() else None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        out["note"] = "the run produced no mesh: no surface scores"
    else:
        rv, rf = np.asarray(mesh.vertices), np.asarray(mesh.faces)
        out["surface"] = {
            "roofs": surface_scores(rv, rf, gv, gf, TAUS, true_mask=plane >= 0),
            "buildings": surface_scores(rv, rf, gv, gf, TAUS, true_mask=building >= 0),
        }
    return out


def _q(values, q, scale=1.0):
    return float(np.percentile(values, q) / scale) if values else None


def _fmt(x, unit="", digits=3):
    return "–" if x is None else f"{x:.{digits}g}{unit}"


def report_markdown(report: dict, pictures: list[str]) -> str:
    s = report["sparse"]
    lines = [
        f"# Reconstruction of {report['images']}",
        "",
        f"rooftops {report['rooftops_version']}; run folder `{report['run']}`.",
        "",
        "| images given | usable | registered | mean reprojection error | mean track length | 3D points | GPS residual (median / max) | frame |",
        "|---:|---:|---:|---:|---:|---:|---:|---|",
        f"| {s.get('images_given', '–')} | {s.get('images_usable', '–')} | {s.get('registered', '–')} ({_fmt(100 * s.get('registered_fraction', 0), ' %')}) | "
        f"{_fmt(s.get('mean_reprojection_error_px'), ' px')} | {_fmt(s.get('mean_track_length'))} | {s.get('points3d', '–')} | "
        f"{_fmt(s.get('gps_residual_median_m'), ' m')} / {_fmt(s.get('gps_residual_max_m'), ' m')} | {s.get('frame', '–')} |",
        "",
    ]
    rig = s.get("rig") or {}
    if rig.get("used"):
        poses = {"given": "as given" + (", refined by bundle adjustment" if rig.get("refined") else ", kept fixed"),
                 "estimated": "estimated from the reconstruction, then refined"}.get(rig.get("poses"), rig.get("poses"))
        lines += [(f"Rig ({rig.get('source')}: `{rig.get('origin')}`): {rig.get('sensors')} cameras, {rig.get('frames')} exposures "
                   f"of up to {rig.get('max_images_per_frame')} images posed as one; sensor poses {poses}."), ""]
    elif rig:
        lines += [f"Rig: none used ({rig.get('note') or rig.get('how') or 'none known'}).", ""]
    if s.get("gsd_m"):
        lines += [f"Ground sample distance (nadir, median): {s['gsd_m'] * 100:.2f} cm.", ""]
    if s.get("skipped"):
        lines += ["Skipped images: " + "; ".join(f"`{n}` ({r})" for n, r in s["skipped"]), ""]
    if s.get("unregistered"):
        lines += ["Not registered: " + ", ".join(f"`{n}`" for n in s["unregistered"]), ""]
    lines += ["| stage | seconds | peak memory |", "|---|---:|---:|"]
    for name, st in report["stages"].items():
        lines.append(f"| {name} | {st['seconds']:.1f} | {st['peak_rss_gib']:.2f} GiB |")
    lines.append("")
    t = report.get("truth")
    if t:
        lines += ["## Against the ground truth", "", f"Dataset `{t['dataset']}`."]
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
                    k = f"{tau:g}"
                    lines.append(f"| {part} | {tau * 100:.0f} cm | {100 * sc['accuracy'][k]:.1f} % | {100 * sc['completeness'][k]:.1f} % | {100 * sc['fscore'][k]:.1f} % |")
        if "note" in t:
            lines += ["", t["note"]]
        lines.append("")
    for p in pictures:
        lines += [f"![{p}]({p})", ""]
    return "\n".join(lines)
