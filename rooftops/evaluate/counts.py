"""The thesis's count table: detected against manually counted roof planes per model.

:func:`evaluate_counts` reads ``manual_counts.csv`` (columns ``model``,
``manual_planes``, optional ``triangles``) and the OUTDIR of ``rooftops
segment`` of each model; its scores are those of
:func:`rooftops.evaluate.metrics.count_scores` (overall ratio, exact counts,
mean min/max).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from rooftops import __version__
from rooftops.config import EvaluateConfig
from rooftops.evaluate.labels import EvaluationError, read_roofs
from rooftops.evaluate.metrics import count_scores

#: columns a counts CSV must have; ``triangles`` is optional
COUNT_COLUMNS = ("model", "manual_planes")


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
        roofs = read_roofs(folder)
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
