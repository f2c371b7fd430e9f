"""The thesis's count table: detected against manually counted roof planes per model.

:func:`evaluate_counts` reads ``manual_counts.csv`` (columns ``model``,
``manual_planes``, optional ``triangles``) and the OUTDIR of ``rooftops
segment`` of each model; its scores are those of
:func:`rooftops.evaluate.metrics.count_scores` (overall ratio, exact counts,
mean min/max).
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

from rooftops import __version__
from rooftops.config import EvaluateConfig
from rooftops.core.jsonio import read_json
from rooftops.evaluate.labels import EvaluationError, read_roofs
from rooftops.evaluate.metrics import count_scores

#: columns a counts CSV must have; ``triangles`` is optional
COUNT_COLUMNS = ("model", "manual_planes")


def read_counts(path) -> list[dict]:
    """Rows of a manual-counts CSV: model, manual_planes, optional triangles.

    The file is UTF-8 text (a byte-order mark is allowed); counts are whole
    numbers >= 0 and every model appears once.
    """
    path = Path(path)
    if not path.exists():
        raise EvaluationError(f"{path}: counts file not found")
    if path.is_dir():
        raise EvaluationError(f"{path}: is a folder, expected a CSV file with columns {', '.join(COUNT_COLUMNS)}[, triangles]")
    try:
        raw = path.read_bytes()
    except OSError as exc:
        raise EvaluationError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    if b"\0" in raw:
        raise EvaluationError(f"{path}: not a CSV text file (binary content: NUL bytes)")
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise EvaluationError(f"{path}, line {line}: not UTF-8 text (byte 0x{raw[exc.start]:02x}; save the CSV as UTF-8)") from None
    reader = csv.DictReader(io.StringIO(text, newline=""), strict=True)
    try:
        cols = [c.strip() for c in (reader.fieldnames or [])]
        missing = [c for c in COUNT_COLUMNS if c not in cols]
        if missing:
            raise EvaluationError(f"{path}: missing column(s) {', '.join(missing)} (has: {', '.join(cols) or 'none'}; needs {', '.join(COUNT_COLUMNS)}[, triangles])")
        rows, seen = [], {}
        for raw_row in reader:
            n = reader.line_num
            row = {k.strip(): (v or "").strip() for k, v in raw_row.items() if isinstance(k, str) and isinstance(v, (str, type(None)))}
            try:
                manual = int(row["manual_planes"])
                triangles = int(row["triangles"]) if row.get("triangles") else None
            except ValueError:
                raise EvaluationError(f"{path}, line {n}: manual_planes and triangles must be whole numbers") from None
            if manual < 0 or (triangles is not None and triangles < 0):
                raise EvaluationError(f"{path}, line {n}: negative count (manual_planes {manual}"
                                      + (f", triangles {triangles}" if triangles is not None else "") + "); counts are 0 or more")
            if not row["model"]:
                raise EvaluationError(f"{path}, line {n}: empty model name")
            if row["model"] in seen:
                raise EvaluationError(f"{path}, line {n}: model {row['model']!r} again (first on line {seen[row['model']]}); "
                                      "one row per model")
            seen[row["model"]] = n
            rows.append({"model": row["model"], "manual_planes": manual, "triangles": triangles})
    except csv.Error as exc:
        raise EvaluationError(f"{path}, line {reader.line_num}: not a valid CSV ({exc})") from None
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
        faces = None
        if seg_json.exists():
            record = read_json(seg_json, EvaluationError)
            faces = record.get("faces") if isinstance(record, dict) else None
            if not (isinstance(faces, int) and not isinstance(faces, bool) and faces >= 0):
                raise EvaluationError(f"{seg_json}: no face count ('faces': a whole number); run 'rooftops segment' again")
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
