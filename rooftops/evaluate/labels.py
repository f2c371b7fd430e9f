"""``rooftops evaluate``: scores of a segmentation against ground truth.

Two comparisons:

- :func:`evaluate_labels` — per-face ground-truth roof-plane labels (a
  ``.npy`` array in face order, or a PLY whose faces carry an integer
  property).  When the labelled mesh has the same faces as the predicted one
  its labels and (clean) geometry are used directly; otherwise labels move
  to the predicted faces by closest point (reconstructed meshes).  Scores:
  those of :func:`rooftops.evaluate.metrics.plane_scores`, plus the area-weighted Rand
  index over the faces that are roof in the truth or the prediction.
- :func:`evaluate_counts` — the thesis's comparison of automatically
  detected and manually counted planes per model (``manual_counts.csv``).

:func:`write_report` writes ``evaluation.json``, ``evaluation.md`` and, for
label comparisons, ``evaluation.png`` (faces in a matched plane green, wrong
roof faces red, missed roof faces orange).
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rooftops import __version__
from rooftops.config import EvaluateConfig
from rooftops.core.planes import Moments, plane_fit
from rooftops.core.plyio import read_face_property
from rooftops.core.topology import face_normals
from rooftops.evaluate.metrics import count_scores, plane_scores, rand_index
from rooftops.export.segmentation import ResultsError, read_outdir_roofs

#: columns a counts CSV must have; ``triangles`` is optional
COUNT_COLUMNS = ("model", "manual_planes")


class EvaluationError(ValueError):
    """The inputs of an evaluation are missing or inconsistent; the message names the file."""


@dataclass
class Predicted:
    """A ``rooftops segment`` OUTDIR: the mesh (world coordinates), roof plane per face, roofs.json."""

    path: Path
    vertices: np.ndarray
    faces: np.ndarray
    roof_plane: np.ndarray
    roofs: dict


def read_outdir(outdir) -> Predicted:
    """Read and check an OUTDIR of ``rooftops segment`` (this version's format)."""
    from rooftops.core.mesh import MeshError, read_mesh

    outdir = Path(outdir)
    if not outdir.is_dir():
        raise EvaluationError(f"{outdir}: not a folder (expected the OUTDIR of 'rooftops segment')")
    roofs = _read_roofs(outdir)
    ply = outdir / "segments.ply"
    try:
        vertices, faces = read_mesh(ply)
        roof_plane = read_face_property(ply, "roof_plane")
    except (MeshError, KeyError) as exc:
        raise EvaluationError(str(exc).strip("'\"")) from None
    if len(roof_plane) != len(faces):
        raise EvaluationError(f"{ply}: {len(roof_plane)} roof_plane values for {len(faces)} faces")
    return Predicted(outdir, vertices, faces, roof_plane, roofs)


def plane_normals(vertices: np.ndarray, faces: np.ndarray, label: np.ndarray) -> dict[int, list]:
    """Area-weighted least-squares plane normal of each label >= 0: {label: (3,)}."""
    on = label >= 0
    if not on.any():
        return {}
    ids, inv = np.unique(label[on], return_inverse=True)
    _, area = face_normals(vertices, faces[on])
    mom = Moments.of_faces(vertices[faces[on]], area).reduce(inv, len(ids))
    normal, _, _ = plane_fit(mom.area, mom.first, mom.second)
    return {int(i): n for i, n in zip(ids, normal)}


@dataclass
class Truth:
    """Ground truth on the predicted faces: label (m,), face areas (m,), plane normals, how it got there."""

    label: np.ndarray
    area: np.ndarray
    normals: dict
    source: dict


def _read_roofs(folder) -> dict:
    try:
        return read_outdir_roofs(folder)
    except ResultsError as exc:
        raise EvaluationError(str(exc)) from None


def read_truth(path, pred: Predicted, config: EvaluateConfig) -> Truth:
    """Ground-truth roof-plane labels for the faces of ``pred``.

    ``path``: ``.npy`` (m,) ints in the predicted mesh's face order, or a
    PLY with the integer face property ``config.label_property``.
    """
    path = Path(path)
    m = len(pred.faces)
    _, pred_area = face_normals(pred.vertices, pred.faces)
    if not path.exists():
        raise EvaluationError(f"{path}: label file not found")
    if path.suffix.lower() == ".npy":
        try:
            label = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise EvaluationError(f"{path}: not a NumPy .npy array ({exc})") from None
        if label.ndim != 1 or not np.issubdtype(label.dtype, np.integer):
            raise EvaluationError(f"{path}: expected a 1-D integer array, got shape {label.shape} of {label.dtype}")
        if len(label) != m:
            raise EvaluationError(f"{path}: {len(label)} labels for the {m} faces of {pred.path / 'segments.ply'}")
        label = label.astype(np.int64)
        return Truth(label, pred_area, plane_normals(pred.vertices, pred.faces, label), {"labels": str(path), "transfer": "none"})
    if path.suffix.lower() != ".ply":
        raise EvaluationError(f"{path}: labels must be a .npy array or a .ply mesh with a face property")
    from rooftops.core.mesh import MeshError, read_mesh

    try:
        gt_vertices, gt_faces = read_mesh(path)
        gt_label = read_face_property(path, config.label_property)
    except (MeshError, KeyError) as exc:
        raise EvaluationError(str(exc).strip("'\"")) from None
    if len(gt_label) != len(gt_faces):
        raise EvaluationError(f"{path}: {len(gt_label)} {config.label_property} values for {len(gt_faces)} faces")
    normals = plane_normals(gt_vertices, gt_faces, gt_label)
    if gt_faces.shape == pred.faces.shape and np.array_equal(gt_faces, pred.faces):
        # the same mesh (perhaps with clean vertex positions): areas of the labelled geometry
        _, area = face_normals(gt_vertices, gt_faces)
        return Truth(gt_label, area, normals, {"labels": str(path), "transfer": "none"})
    label, distance = transfer_labels(gt_vertices, gt_faces, gt_label, pred.vertices, pred.faces, config.transfer_max_distance)
    source = {
        "labels": str(path), "transfer": "closest point",
        "max_distance": config.transfer_max_distance,
        "median_distance": float(np.median(distance)), "p90_distance": float(np.percentile(distance, 90)),
        "faces_beyond_max_distance": int((distance > config.transfer_max_distance).sum()),
    }
    return Truth(label, pred_area, normals, source)


def transfer_labels(src_vertices, src_faces, src_label, dst_vertices, dst_faces, max_distance: float):
    """Label (m_dst,) of the source face closest to each destination face's centroid.

    Faces farther than ``max_distance`` from the source surface get -1.
    Returns the labels and the distances (m_dst,).  Uses Open3D's ray-casting
    scene (a BVH) for the closest-point queries.
    """
    import open3d as o3d

    centre = src_vertices.min(axis=0)  # float32 precision near the data
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(
        o3d.core.Tensor((src_vertices - centre).astype(np.float32)), o3d.core.Tensor(src_faces.astype(np.uint32))
    )
    query = (dst_vertices[dst_faces].mean(axis=1) - centre).astype(np.float32)
    hit = scene.compute_closest_points(o3d.core.Tensor(query))
    prim = hit["primitive_ids"].numpy().astype(np.int64)
    distance = np.linalg.norm(hit["points"].numpy() - query, axis=1)
    label = src_label[prim]
    return np.where(distance <= max_distance, label, -1), distance


def evaluate_labels(outdir, labels, config: EvaluateConfig = EvaluateConfig()) -> dict:
    """Per-plane scores of OUTDIR's roof planes against ground-truth labels."""
    pred = read_outdir(outdir)
    truth = read_truth(labels, pred, config)
    pred_normals = plane_normals(pred.vertices, pred.faces, pred.roof_plane)
    scores = plane_scores(
        truth.label, pred.roof_plane, truth.area,
        overlap=config.overlap, relation=config.relation, large_plane_area=config.large_plane_area,
        truth_normals=truth.normals, pred_normals=pred_normals,
    )
    roofish = (truth.label >= 0) | (pred.roof_plane >= 0)
    scores["rand_index"] = rand_index(truth.label[roofish], pred.roof_plane[roofish], truth.area[roofish]) if roofish.any() else 1.0
    b = pred.roofs["building"]
    return {
        "rooftops_version": __version__,
        "kind": "labels",
        "predicted": str(pred.path),
        "truth": truth.source,
        "faces": int(len(pred.faces)),
        "roof_type": b["roof_type"],
        "exact_count": scores["n_truth"] == scores["n_pred"],
        "scores": scores,
        "_faces": (pred, truth),  # for the picture; not written
    }


def read_counts(path) -> list[dict]:
    """Rows of a manual-counts CSV: model, manual_planes, optional triangles."""
    path = Path(path)
    if not path.exists():
        raise EvaluationError(f"{path}: counts file not found")
    with open(path, newline="") as fh:
        reader = csv.DictReader(fh)
        cols = [c.strip() for c in (reader.fieldnames or [])]
        missing = [c for c in COUNT_COLUMNS if c not in cols]
        if missing:
            raise EvaluationError(f"{path}: missing column(s) {', '.join(missing)} (has: {', '.join(cols) or 'none'}; needs {', '.join(COUNT_COLUMNS)}[, triangles])")
        rows = []
        for n, raw in enumerate(reader, start=2):
            row = {k.strip(): (v or "").strip() for k, v in raw.items() if k}
            try:
                manual = int(row["manual_planes"])
                triangles = int(row["triangles"]) if row.get("triangles") else None
            except ValueError:
                raise EvaluationError(f"{path}, line {n}: manual_planes and triangles must be whole numbers") from None
            if not row["model"]:
                raise EvaluationError(f"{path}, line {n}: empty model name")
            rows.append({"model": row["model"], "manual_planes": manual, "triangles": triangles})
    if not rows:
        raise EvaluationError(f"{path}: no rows")
    return rows


def evaluate_counts(results_dir, counts, config: EvaluateConfig = EvaluateConfig()) -> dict:
    """Detected against manually counted roof planes per model.

    Each model of the CSV is the folder ``RESULTS_DIR/<model>`` (an OUTDIR of
    ``rooftops segment``), or RESULTS_DIR itself when its name is the model.
    """
    results_dir = Path(results_dir)
    rows = read_counts(counts)
    table = []
    for row in rows:
        folder = results_dir / row["model"]
        if not folder.is_dir() and results_dir.name == row["model"]:
            folder = results_dir
        if not folder.is_dir():
            raise EvaluationError(f"{counts}: model {row['model']!r} has no results folder {folder}")
        roofs = _read_roofs(folder)
        seg_json = folder / "segments.json"
        faces = json.loads(seg_json.read_text())["faces"] if seg_json.exists() else None
        detected = roofs["building"]["roof_plane_count"]
        table.append({
            "model": row["model"], "triangles": row["triangles"] if row["triangles"] is not None else faces,
            "detected_planes": detected, "manual_planes": row["manual_planes"],
            "min_max": (min(detected, row["manual_planes"]) / max(detected, row["manual_planes"])) if max(detected, row["manual_planes"]) else 1.0,
            "roof_type": roofs["building"]["roof_type"],
            "picture": str(folder / "roofs.png") if (folder / "roofs.png").exists() else None,
        })
    scores = count_scores([r["detected_planes"] for r in table], [r["manual_planes"] for r in table])
    return {"rooftops_version": __version__, "kind": "counts", "results": str(results_dir), "counts": str(counts), "models": table, "scores": scores}


# --- reports ---------------------------------------------------------------------------

MATCHED, WRONG, MISSED, NOT_ROOF = 0, 1, 2, 3
_STATE_COLOURS = np.array([[60, 170, 75], [215, 50, 40], [245, 150, 30], [175, 175, 175]], dtype=np.uint8)


def face_states(truth: np.ndarray, pred: np.ndarray, matches: list) -> np.ndarray:
    """(m,) per face: MATCHED (in the matched partner of its true plane), WRONG
    (predicted roof elsewhere), MISSED (true roof, predicted not roof), NOT_ROOF."""
    want = np.full(max(int(truth.max()), 0) + 1 if len(truth) else 1, -2, dtype=np.int64)
    for m in matches:
        want[m["truth"]] = m["pred"]
    want = np.where(truth >= 0, want[np.maximum(truth, 0)], -2)
    state = np.full(len(truth), NOT_ROOF, dtype=np.int64)
    state[(pred >= 0) | (truth >= 0)] = WRONG
    state[(truth >= 0) & (pred < 0)] = MISSED
    state[(pred >= 0) & (pred == want)] = MATCHED
    return state


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def labels_markdown(ev: dict, picture: str | None, roofs_picture: str | None) -> str:
    s = ev["scores"]
    lg = s["large"]
    rel = s["relations"]
    out = [
        f"# Evaluation of {ev['predicted']}",
        "",
        f"Ground truth: `{ev['truth']['labels']}` (transfer: {ev['truth']['transfer']}); {ev['faces']} faces; "
        f"roof type guess: **{ev['roof_type']}**; rooftops {ev['rooftops_version']}.",
        "",
        "| planes | true | predicted | TP | completeness | correctness | quality |",
        "|---|---:|---:|---:|---:|---:|---:|",
        f"| all | {s['n_truth']} | {s['n_pred']} | {s['tp']} | {_pct(s['completeness'])} | {_pct(s['correctness'])} | {_pct(s['quality'])} |",
        f"| > {lg['area']:g} m² | {lg['n_truth']} | {lg['n_pred']} | {lg['tp_truth']} / {lg['tp_pred']} | {_pct(lg['completeness'])} | {_pct(lg['correctness'])} | {_pct(lg['quality'])} |",
        "",
        f"- exact plane count: {'yes' if ev['exact_count'] else 'no'} ({s['n_pred']} found, {s['n_truth']} true)",
        f"- relations: " + ", ".join(f"{k} {v}" for k, v in rel.items()),
        f"- area-weighted face accuracy: {_pct(s['accuracy'])}; Rand index (area-weighted, roof faces): {s['rand_index']:.4f}",
        f"- normal angle error of matched planes: median {_deg(s['normal_error_median'])}, 90th percentile {_deg(s['normal_error_p90'])}",
        "",
        "A true plane and a predicted plane match when each holds at least "
        f"{100 * s['parameters']['overlap']:.0f} % of the other's area (ISPRS benchmark, Rottensteiner et al. 2014).",
        "",
    ]
    if picture or roofs_picture:
        out += ["| roof planes | faces: matched (green), wrong (red), missed (orange) |", "|---|---|",
                f"| ![roof planes]({roofs_picture or ''}) | ![evaluation]({picture or ''}) |", ""]
    out += ["## True planes", "", "| true plane | area | matched | best predicted | share |", "|---:|---:|---:|---:|---:|"]
    for t in s["truth_planes"]:
        out.append(f"| {t['id']} | {t['area']:.2f} | {'–' if t['matched'] is None else t['matched']} | "
                   f"{'–' if t['best'] is None else t['best']} | {_pct(t['share'])} |")
    return "\n".join(out) + "\n"


def counts_markdown(ev: dict, base: Path) -> str:
    s = ev["scores"]
    out = [
        f"# Roof-plane counts: {ev['results']}",
        "",
        f"Manual counts: `{ev['counts']}`; rooftops {ev['rooftops_version']}.",
        "",
        "| model | triangles | detected planes | manual planes | min/max | roof type | picture |",
        "|---|---:|---:|---:|---:|---|---|",
    ]
    for r in ev["models"]:
        pic = f"![{r['model']}]({_rel(r['picture'], base)})" if r["picture"] else ""
        out.append(f"| {r['model']} | {r['triangles'] if r['triangles'] is not None else '–'} | {r['detected_planes']} | "
                   f"{r['manual_planes']} | {r['min_max']:.3f} | {r['roof_type']} | {pic} |")
    out += [
        "",
        f"- overall ratio (the thesis's measure): {s['detected']} / {s['manual']} = {_pct(s['ratio'])}",
        f"- models with the exact count: {s['exact']} of {s['n_models']}",
        f"- mean of min(detected, manual) / max(detected, manual): {s['mean_min_max']:.4f} "
        "(a split plus a merge cannot hide in it, as it can in the overall ratio)",
    ]
    return "\n".join(out) + "\n"


def _deg(x) -> str:
    return "–" if x is None else f"{x:.2f}°"


def _rel(path: str, base: Path) -> str:
    import os

    return os.path.relpath(path, base)


def write_report(ev: dict, output, render_config=None) -> list[Path]:
    """``evaluation.json``, ``evaluation.md`` (and ``evaluation.png``) into ``output``."""
    from rooftops.core.outputs import atomic_outdir

    output = Path(output)
    ev = dict(ev)
    faces = ev.pop("_faces", None)
    with atomic_outdir(output) as tmp:
        picture = roofs_picture = None
        if ev["kind"] == "labels":
            pred, truth = faces
            if render_config is not None and render_config.enabled:
                from rooftops.core.render import render_png

                state = face_states(truth.label, pred.roof_plane, ev["scores"]["matches"])
                render_png(tmp / "evaluation.png", pred.vertices, pred.faces, _STATE_COLOURS[state], render_config,
                           outline_labels=pred.roof_plane)
                picture = "evaluation.png"
            if (pred.path / "roofs.png").exists():
                roofs_picture = _rel(str(pred.path / "roofs.png"), output.resolve())
            text = labels_markdown(ev, picture, roofs_picture)
        else:
            text = counts_markdown(ev, output.resolve())
        (tmp / "evaluation.json").write_text(json.dumps(ev, indent=1))
        (tmp / "evaluation.md").write_text(text)
        written = sorted(p.name for p in tmp.iterdir())
    return [output / n for n in written]
