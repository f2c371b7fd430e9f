"""A reconstruction compared with its synthetic truth: cameras and surfaces."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from rooftops.evaluate.surface import TAUS


def frame_shift(run_origin, truth_origin) -> np.ndarray:
    """(3,) position of the truth frame's origin in the run's ENU frame (origins (lat, lon, alt))."""
    from rooftops.core.geodesy import wgs84_to_enu

    return np.asarray(wgs84_to_enu(np.asarray(truth_origin, float), np.asarray(run_origin, float)), float).reshape(3)


def truth_comparison(dataset: Path, run_dir: Path, images, sparse_stats: dict) -> dict:
    """Camera and surface errors of a run against its synthetic dataset.

    images: the run's registered images [(image_id, camera_id, name, Pose)].
    """
    import trimesh

    from rooftops.core.colmap_model import read_model
    from rooftops.core.plyio import read_face_property, write_labelled_ply
    from rooftops.evaluate.surface import surface_scores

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
