"""The figures of ``rooftops summary``: one record per dataset of a manifest, and their aggregate.

:func:`summarise` reads a manifest (:mod:`rooftops.evaluate.manifest`) and,
per dataset, its files: ``roofs.json``, ``segments.json`` and
``evaluation.json`` of its results folder, ``reconstruction.json`` of its
reconstruction, the benchmark TSVs and logs of its stages.  Each dataset
gets a status: ``ok`` when its ``roofs.json`` exists and reads; ``failed``
when ``roofs.json`` (or ``evaluation.json``) exists but cannot be read, or
when it is missing and the manifest marks the dataset failed or one of its
stages' logs shows an error (the log and its most telling line are
reported); ``not run`` otherwise.  Failed and not-run datasets are left out
of the overall scores.

The overall figures are the thesis's Table 2 (sum(detected) / sum(manual),
mean min/max, exact-count share), the mean per-plane scores and the seconds
per stage, in the stages' order of the manifest.
"""

from __future__ import annotations

import math
import re
from datetime import datetime, timezone
from pathlib import Path

from rooftops import __version__
from rooftops.core.jsonio import read_artefact, read_json
from rooftops.evaluate.manifest import FAILED, NOT_RUN, OK, read_manifest
from rooftops.evaluate.metrics import count_scores
from rooftops.evaluate.reconstruction import TRUTH_DIR, TRUTH_JSON

#: the surface-score distance of the reconstruction table
TAU = "0.1"
#: a log line that tells of an error
_ERROR_LINE = re.compile(r"(?i:^\s*(\S+: )?error\b)|\b\w*Error\b|\b\w*Exception\b|^Killed\b|(?i:\bout of memory\b)")
_MAX_LINE = 300
#: the name of the part of a stage's time beyond its ``parts``
REST = "{stage} (rest)"


# --- reading one dataset's files -------------------------------------------------------


def _path(p, base: Path) -> Path:
    p = Path(p)
    return p if p.is_absolute() else base / p


def log_error(path) -> str | None:
    """The most telling error line of a log file, or None when it shows no error.

    That is the last line that reads like an error (``rooftops: error: ...``,
    ``ValueError: ...``, ``Error in rule ...``, ``Killed``); after a bare
    ``Traceback`` without one, the log's last line.
    """
    try:
        lines = [ln.rstrip() for ln in Path(path).read_text(errors="replace").splitlines()]
    except OSError:
        return None
    lines = [ln for ln in lines if ln.strip()]
    hits = [ln for ln in lines if _ERROR_LINE.search(ln)]
    if hits:
        line = hits[-1]
    elif any(ln.startswith("Traceback") for ln in lines):
        line = lines[-1]
    else:
        return None
    line = line.strip()
    return line if len(line) <= _MAX_LINE else line[: _MAX_LINE - 1] + "…"


def _number(text: str):
    try:
        x = float(text)
    except ValueError:
        return None
    return x if math.isfinite(x) else None


def read_benchmark(path) -> dict:
    """A Snakemake benchmark TSV: ``seconds`` (mean over its rows), ``max_rss_gib`` (max), ``cpu_seconds`` (mean).

    Raises ValueError (naming the file) when it has no ``s`` column or no rows.
    """
    path = Path(path)
    rows = [ln.split("\t") for ln in path.read_text().splitlines() if ln.strip()]
    if not rows or "s" not in rows[0]:
        raise ValueError(f"{path}: not a Snakemake benchmark (no column 's')")
    head, body = rows[0], rows[1:]
    if not body:
        raise ValueError(f"{path}: benchmark without rows")

    def column(name):
        if name not in head:
            return []
        k = head.index(name)
        return [v for v in (_number(r[k]) for r in body if len(r) > k) if v is not None]

    seconds, rss, cpu = column("s"), column("max_rss"), column("cpu_time")
    if not seconds:
        raise ValueError(f"{path}: no seconds in column 's'")
    return {
        "seconds": sum(seconds) / len(seconds),
        "max_rss_gib": max(rss) / 1024.0 if rss else None,  # Snakemake writes MB (2**20 bytes)
        "cpu_seconds": sum(cpu) / len(cpu) if cpu else None,
    }


#: the message of a missing file (the manifest names files that should exist)
NO_FILE = "unreadable (no such file)"


def _read_json(path: Path):
    return read_json(path, ValueError, missing=NO_FILE)


def read_roofs(path: Path) -> dict:
    """``detected_planes`` and ``roof_type`` from a roofs.json; ValueError naming the file when unreadable."""
    from rooftops.export.segmentation import read_roofs as read_roofs_json

    roofs = read_roofs_json(path, ValueError, missing=NO_FILE)
    b = roofs.get("building")
    count = b.get("roof_plane_count") if isinstance(b, dict) else None
    if isinstance(count, bool) or not isinstance(count, int) or count < 0:
        raise ValueError(f"{path}: no whole building.roof_plane_count")
    return {"detected_planes": count, "roof_type": b.get("roof_type")}


#: scalar scores of evaluation.json kept in the summary
_SCORE_KEYS = ("n_truth", "n_pred", "tp", "fn", "fp", "completeness", "correctness", "quality", "accuracy",
               "rand_index", "normal_error_median", "normal_error_p90")


def read_evaluation(path: Path) -> dict:
    """The scalar per-plane scores of a label evaluation.json (plus ``large``, ``relations``, ``parameters``)."""
    from rooftops.evaluate.report import EVALUATION_FORMAT, EVALUATION_FORMAT_VERSION

    ev = read_artefact(path, EVALUATION_FORMAT, EVALUATION_FORMAT_VERSION, error=ValueError,
                       hint="run 'rooftops evaluate' again", missing=NO_FILE)
    if ev.get("kind") != "labels" or not isinstance(ev.get("scores"), dict):
        raise ValueError(f"{path}: not a label evaluation of 'rooftops evaluate --labels' (kind {ev.get('kind')!r})")
    s = ev["scores"]
    missing = [k for k in ("completeness", "correctness", "quality", "n_truth", "n_pred", "large", "relations") if k not in s]
    if missing:
        raise ValueError(f"{path}: scores lack {', '.join(missing)}")
    for k in ("completeness", "correctness", "quality"):
        if isinstance(s[k], bool) or not isinstance(s[k], (int, float)):
            raise ValueError(f"{path}: scores.{k} is not a number ({s[k]!r})")  # noqa: TRY004 (a bad file, not a bad argument)
    out = {k: s.get(k) for k in _SCORE_KEYS}
    out["large"] = dict(s["large"])
    out["relations"] = dict(s["relations"])
    out["parameters"] = dict(s.get("parameters") or {})
    out["exact_count"] = bool(ev.get("exact_count", s["n_truth"] == s["n_pred"]))
    return out


def read_reconstruction(path: Path, truth_path: Path | None = None) -> dict:
    """The figures of a reconstruction.json the report shows, and its stages; the errors against
    a synthetic truth from its ``truth`` or from ``truth_path`` (truth.json of ``rooftops evaluate-reconstruction``)."""
    r = _read_json(path)
    if not isinstance(r, dict) or not isinstance(r.get("sparse"), dict):
        raise ValueError(f"{path}: not a reconstruction report (no 'sparse')")  # noqa: TRY004 (a bad file, not a bad argument)
    s = r["sparse"]
    truth = r.get("truth") or {}
    if not truth and truth_path is not None and truth_path.is_file():
        truth = _read_json(truth_path)
        truth = truth if isinstance(truth, dict) else {}
    cams = truth.get("cameras") or {}
    roofs = (truth.get("surface") or {}).get("roofs") or {}
    stages = {}
    for name, st in (r.get("stages") or {}).items():
        if isinstance(st, dict) and isinstance(st.get("seconds"), (int, float)):
            stages[name] = {"seconds": float(st["seconds"]), "peak_rss_gib": st.get("peak_rss_gib")}
    return {
        "images_given": s.get("images_given"),
        "images_usable": s.get("images_usable"),
        "registered": s.get("registered"),
        "mean_reprojection_error_px": s.get("mean_reprojection_error_px"),
        "gps_residual_median_m": s.get("gps_residual_median_m"),
        "camera_position_error_median_m": (cams.get("position_error_m") or {}).get("median"),
        "camera_rotation_error_median_deg": (cams.get("rotation_error_deg") or {}).get("median"),
        "roof_accuracy_10cm": (roofs.get("accuracy") or {}).get(TAU),
        "roof_completeness_10cm": (roofs.get("completeness") or {}).get(TAU),
        "mesh_faces": ((r.get("stages") or {}).get("mesh") or {}).get("stats", {}).get("faces"),
        "stages": stages,
    }


def read_parts(path: Path) -> dict:
    """``{name: {"seconds", "peak_rss_gib"}}`` of the ``stages`` of a JSON report (a reconstruction.json)."""
    r = _read_json(path)
    stages = r.get("stages") if isinstance(r, dict) else None
    if not isinstance(stages, dict):
        raise ValueError(f"{path}: no object 'stages' to break a stage's time down")  # noqa: TRY004 (a bad file)
    out = {}
    for name, st in stages.items():
        if isinstance(st, dict) and isinstance(st.get("seconds"), (int, float)) and not isinstance(st.get("seconds"), bool):
            rss = st.get("peak_rss_gib")
            out[name] = {"seconds": float(st["seconds"]), "peak_rss_gib": rss if isinstance(rss, (int, float)) else None}
    return out


def stage_timings(entry: dict, base: Path, warnings: list) -> tuple[dict, list]:
    """``{stage: {"seconds", "peak_rss_gib", "jobs"}}`` of one dataset (in the manifest's order),
    and the benchmark files that are missing."""
    out: dict = {}
    missing = []

    def add(stage, seconds, rss, jobs=1):
        t = out.setdefault(stage, {"seconds": 0.0, "peak_rss_gib": None, "jobs": 0})
        t["seconds"] += seconds
        t["jobs"] += jobs
        if rss is not None:
            t["peak_rss_gib"] = rss if t["peak_rss_gib"] is None else max(t["peak_rss_gib"], rss)

    for s in entry["stages"]:
        parts = {}
        if s["parts"] is not None and _path(s["parts"], base).is_file():
            try:
                parts = read_parts(_path(s["parts"], base))
            except _BAD_CONTENT as exc:
                warnings.append(_reason(_path(s["parts"], base), exc))
        for name, part in parts.items():
            add(name, part["seconds"], part["peak_rss_gib"])
        if s["seconds"] is not None:
            seconds, rss = float(s["seconds"]), s["peak_rss_gib"]
        elif s["benchmark"] is not None:
            path = _path(s["benchmark"], base)
            if not path.is_file():
                missing.append(s["benchmark"])
                continue
            try:
                b = read_benchmark(path)
            except (ValueError, OSError, UnicodeDecodeError) as exc:
                warnings.append(str(exc))
                continue
            seconds, rss = b["seconds"], b["max_rss_gib"]
        else:
            continue
        if s["parts"] is not None:  # the time beyond the parts (their memory is theirs)
            known = sum(p["seconds"] for p in parts.values())
            add(REST.format(stage=s["stage"]), max(seconds - known, 0.0), None if parts else rss)
        else:
            add(s["stage"], seconds, rss)
    return out, missing


#: what a reader may raise on a file of the wrong content
_BAD_CONTENT = (ValueError, TypeError, AttributeError, KeyError)


def _reason(path: Path, exc: Exception) -> str:
    """The message of a reader's exception, naming the file."""
    text = str(exc)
    return text if isinstance(exc, ValueError) and text.startswith(str(path)) else f"{path}: unexpected content ({type(exc).__name__}: {text})"


def dataset_record(entry: dict, base: Path) -> dict:
    """Status, Table 2 row, scores, reconstruction figures, timings and pictures of one dataset."""
    results = _path(entry["results"], base)
    run = _path(entry["reconstruction"], base) if entry["reconstruction"] else None
    rec = dict(entry)
    rec.update(status=NOT_RUN, reason=None, errors=[], warnings=[], triangles=None, detected_planes=None,
               roof_type=None, min_max=None, scores=None, reconstruction_figures=None, pictures={})
    warnings = rec["warnings"]
    logs = list(dict.fromkeys(s["log"] for s in entry["stages"] if s["log"]))
    errors = [{"log": p, "line": line} for p in logs if (line := log_error(_path(p, base))) is not None]
    rec["errors"] = errors

    roofs_path = results / "roofs.json"
    if roofs_path.exists():
        try:
            rec.update(read_roofs(roofs_path))
            rec["status"] = OK
        except _BAD_CONTENT as exc:
            rec["status"], rec["reason"] = FAILED, _reason(roofs_path, exc)
    elif errors or entry["status"] in (FAILED, OK):  # ok: the manifest expected results
        rec["status"] = FAILED
        rec["reason"] = f"{roofs_path} missing"

    if rec["status"] == OK:
        seg_path = results / "segments.json"
        if seg_path.exists():
            try:
                faces = _read_json(seg_path).get("faces")
                rec["triangles"] = faces if isinstance(faces, int) and not isinstance(faces, bool) else None
            except _BAD_CONTENT as exc:
                warnings.append(_reason(seg_path, exc))
        m, d = entry["manual_planes"], rec["detected_planes"]
        if m is not None:
            rec["min_max"] = min(d, m) / max(d, m) if max(d, m) else 1.0
        ev_path = results / "evaluation.json"
        if ev_path.exists():
            try:
                rec["scores"] = read_evaluation(ev_path)
            except _BAD_CONTENT as exc:
                rec["status"], rec["reason"] = FAILED, _reason(ev_path, exc)
        for err in errors:  # e.g. an evaluation that failed after the segmentation
            warnings.append(f"{err['log']}: {err['line']}")

    if run is not None and (run / "reconstruction.json").exists():
        try:
            rec["reconstruction_figures"] = read_reconstruction(run / "reconstruction.json", run / TRUTH_DIR / TRUTH_JSON)
        except _BAD_CONTENT as exc:
            warnings.append(_reason(run / "reconstruction.json", exc))
    timings, missing = stage_timings(entry, base, warnings)
    rec["timings"] = timings
    rec["missing_benchmarks"] = missing
    rec["total_seconds"] = sum(t["seconds"] for t in timings.values()) if timings else None
    for key, path in (("roofs", results / "roofs.png"), ("evaluation", results / "evaluation.png"),
                      ("mesh", run / "mesh.png" if run else None)):
        if path is not None and path.is_file():
            rec["pictures"][key] = str(path)
    return rec


# --- the summary -----------------------------------------------------------------------


def _mean(values):
    values = [v for v in values if v is not None]
    return sum(values) / len(values) if values else None


def summarise(manifest, base=None) -> dict:
    """Everything of the report as plain values (the content of summary.json).

    Relative paths of the manifest are taken from ``base`` (default: the
    current directory).  Raises :class:`SummaryError` for a missing or
    invalid manifest; a dataset whose files cannot be read is marked failed.
    """
    base = Path(".") if base is None else Path(base)
    entries = read_manifest(manifest)
    datasets = [dataset_record(e, base) for e in entries]
    status = {s: [d["name"] for d in datasets if d["status"] == s] for s in (OK, FAILED, NOT_RUN)}

    counted = [d for d in datasets if d["status"] == OK and d["manual_planes"] is not None]
    counts = None
    if counted:
        counts = count_scores([d["detected_planes"] for d in counted], [d["manual_planes"] for d in counted])
        counts["exact_share"] = counts["exact"] / counts["n_models"]
        tri = [d["triangles"] for d in counted]
        counts["triangles"] = None if None in tri else sum(tri)
        counts["models"] = [d["name"] for d in counted]
        if not math.isfinite(counts["ratio"]):  # planes found where the manual counts say none: no ratio
            counts["ratio"] = None
    scored = [d for d in datasets if d["status"] == OK and d["scores"]]
    plane = None
    if scored:
        sc = [d["scores"] for d in scored]
        plane = {k: _mean([s[k] for s in sc]) for k in ("completeness", "correctness", "quality", "accuracy", "rand_index")}
        plane["large"] = {k: _mean([s["large"].get(k) for s in sc]) for k in ("completeness", "correctness", "quality")}
        plane["relations"] = {k: sum(s["relations"].get(k, 0) for s in sc) for k in sc[0]["relations"]}
        plane["exact_count"] = sum(s["exact_count"] for s in sc)
        plane["datasets"] = [d["name"] for d in scored]
    stage_totals = {}
    for d in datasets:
        for stage, t in d["timings"].items():
            stage_totals[stage] = stage_totals.get(stage, 0.0) + t["seconds"]
    return {
        "rooftops_version": __version__,
        "created": datetime.now(timezone.utc).replace(microsecond=0).isoformat(),
        "manifest": str(manifest),
        "status": {"datasets": len(datasets), "ok": len(status[OK]), "failed": len(status[FAILED]),
                   "not_run": len(status[NOT_RUN]), "failed_names": status[FAILED], "not_run_names": status[NOT_RUN]},
        "counts": counts,
        "not_counted": [d["name"] for d in datasets if d["name"] not in {e["name"] for e in counted}],
        "plane_scores": plane,
        "timings": {"stages": stage_order(datasets), "total_seconds": stage_totals,
                    "total": sum(stage_totals.values()) if stage_totals else None},
        "datasets": datasets,
    }


def stage_order(datasets) -> list[str]:
    """The stages that have a timing for some dataset, in the datasets' order: a stage first
    seen in a later dataset follows the stage before it there."""
    order: list[str] = []
    for d in datasets:
        after = -1
        for s in d["timings"]:
            if s in order:
                after = order.index(s)
            else:
                order.insert(after + 1, s)
                after += 1
    return order
