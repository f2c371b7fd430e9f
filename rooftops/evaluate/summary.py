"""``rooftops summary``: the cross-dataset accuracy report of the workflow.

Input: a manifest (JSON) written by the workflow, one entry per dataset::

    {"datasets": [{"name": "gable", "kind": "synthetic", "archetype": "gable",
                   "results": "results/gable", "reconstruction": "results/gable/reconstruct",
                   "manual_planes": 2, "logs": ["logs/segment/gable.log"],
                   "benchmarks": {"segment": ["results/benchmarks/segment/gable.tsv"], ...}}]}

``results`` is a (joined) OUTDIR of ``rooftops segment`` (``roofs.json``,
``segments.json``, ``roofs.png``, and ``evaluation.json`` / ``evaluation.png``
where labels exist), ``reconstruction`` the RUN_DIR of ``rooftops
reconstruct`` (``reconstruction.json``, ``mesh.png``).  Relative paths are
taken from the current directory; any file may be missing.

Each dataset gets a status: ``ok`` when its ``roofs.json`` exists and reads;
``failed`` when ``roofs.json`` (or ``evaluation.json``) exists but cannot be
read, or when it is missing and one of the dataset's logs shows an error (the
log and its most telling line are reported); ``not run`` otherwise.  Failed
and not-run datasets are rows of every table, marked so, and are left out of
the overall scores.

Outputs in OUTDIR (written atomically): ``summary.json`` (everything,
machine-readable), ``accuracy.md`` and ``accuracy.html`` (the same report;
the HTML page embeds its pictures and is viewable offline), ``accuracy.png``
(per-plane completeness / correctness / quality and detected / manual plane
counts per dataset) and ``time_per_stage.png`` (seconds per stage per
dataset).  The report holds the thesis's Table 2 (model, triangles,
detected and manual roof planes, min/max per model; overall ratio
sum(detected) / sum(manual), mean min/max, exact-count share), the
per-plane scores, the reconstruction figures, the timings per stage and a
picture per model.
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import re
from datetime import datetime, timezone
from pathlib import Path

from rooftops import __version__
from rooftops.evaluate.metrics import count_scores

#: dataset kinds a manifest may name
KINDS = ("synthetic", "images", "mesh")
OK, FAILED, NOT_RUN = "ok", "failed", "not run"
#: stages of the timings, in pipeline order.  ``sparse``, ``dense`` and ``mesh``
#: come from reconstruction.json; ``reconstruct (rest)`` is the reconstruct
#: job's benchmark time beyond them (report, truth comparison), or all of it
#: when reconstruction.json gives no stages; the others from benchmark TSVs.
STAGES = ("synth", "sparse", "dense", "mesh", "reconstruct (rest)", "tiles", "segment", "join", "evaluate")
RECON_STAGES = ("sparse", "dense", "mesh")
#: benchmark keys of the manifest -> stage
BENCHMARK_STAGES = {"synth_dataset": "synth", "synth_building": "synth", "tiles": "tiles", "segment": "segment",
                    "join": "join", "evaluate": "evaluate", "evaluate_labels": "evaluate"}
#: the surface-score distance of the reconstruction table
TAU = "0.1"
#: a log line that tells of an error
_ERROR_LINE = re.compile(r"(?i:^\s*(\S+: )?error\b)|\b\w*Error\b|\b\w*Exception\b|^Killed\b|(?i:\bout of memory\b)")
_MAX_LINE = 300


class SummaryError(ValueError):
    """The manifest of a summary is missing or invalid; the message names the file."""


# --- the manifest ----------------------------------------------------------------------


def read_manifest(path) -> list[dict]:
    """The checked dataset entries of a manifest, with defaults filled in."""
    path = Path(path)
    if not path.is_file():
        raise SummaryError(f"{path}: manifest not found")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise SummaryError(f"{path}: not valid JSON ({exc})") from None
    if not isinstance(data, dict) or not isinstance(data.get("datasets"), list):
        raise SummaryError(f"{path}: expected an object with a list 'datasets'")
    if not data["datasets"]:
        raise SummaryError(f"{path}: 'datasets' is empty")
    entries, seen = [], set()
    for i, raw in enumerate(data["datasets"]):
        where = f"{path}: datasets[{i}]"
        if not isinstance(raw, dict):
            raise SummaryError(f"{where}: expected an object, got {type(raw).__name__}")
        name = raw.get("name")
        if not isinstance(name, str) or not name:
            raise SummaryError(f"{where}: 'name' must be a non-empty string")
        where = f"{where} ({name!r})"
        if name in seen:
            raise SummaryError(f"{where}: name given twice")
        seen.add(name)
        if raw.get("kind") not in KINDS:
            raise SummaryError(f"{where}: 'kind' must be one of {', '.join(KINDS)}, got {raw.get('kind')!r}")
        if not isinstance(raw.get("results"), str) or not raw["results"]:
            raise SummaryError(f"{where}: 'results' must be a path (string)")
        for key in ("archetype", "reconstruction"):
            if raw.get(key) is not None and not isinstance(raw[key], str):
                raise SummaryError(f"{where}: {key!r} must be a string or null, got {raw[key]!r}")
        manual = raw.get("manual_planes")
        if manual is not None and (isinstance(manual, bool) or not isinstance(manual, int) or manual < 0):
            raise SummaryError(f"{where}: 'manual_planes' must be a whole number >= 0 or null, got {manual!r}")
        logs = raw.get("logs") or []
        if not isinstance(logs, list) or not all(isinstance(x, str) for x in logs):
            raise SummaryError(f"{where}: 'logs' must be a list of paths")
        benchmarks = raw.get("benchmarks") or {}
        if not isinstance(benchmarks, dict):
            raise SummaryError(f"{where}: 'benchmarks' must be an object {{stage: [paths]}}")
        checked = {}
        for key, value in benchmarks.items():
            value = [value] if isinstance(value, str) else (value or [])
            if not isinstance(value, list) or not all(isinstance(x, str) for x in value):
                raise SummaryError(f"{where}: benchmarks[{key!r}] must be a list of paths")
            checked[key] = value
        entries.append({
            "name": name, "kind": raw["kind"], "archetype": raw.get("archetype"), "results": raw["results"],
            "reconstruction": raw.get("reconstruction"), "manual_planes": manual, "logs": logs, "benchmarks": checked,
        })
    return entries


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


def _read_json(path: Path):
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: unreadable ({exc})") from None


def read_roofs(path: Path) -> dict:
    """``detected_planes`` and ``roof_type`` from a roofs.json; ValueError naming the file when unreadable."""
    from rooftops.export.segmentation import ROOFS_FORMAT, ROOFS_FORMAT_VERSION

    roofs = _read_json(path)
    if not isinstance(roofs, dict) or roofs.get("format") != ROOFS_FORMAT or roofs.get("format_version") != ROOFS_FORMAT_VERSION:
        got = (roofs.get("format"), roofs.get("format_version")) if isinstance(roofs, dict) else (None, None)
        raise ValueError(f"{path}: format {got[0]!r} version {got[1]!r}, expected {ROOFS_FORMAT!r} version {ROOFS_FORMAT_VERSION}")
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
    ev = _read_json(path)
    if not isinstance(ev, dict) or ev.get("kind") != "labels" or not isinstance(ev.get("scores"), dict):
        what = f"kind {ev.get('kind')!r}" if isinstance(ev, dict) else f"a JSON {type(ev).__name__}, not an object"
        raise ValueError(f"{path}: not a label evaluation of 'rooftops evaluate --labels' ({what})")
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


def read_reconstruction(path: Path) -> dict:
    """The figures of a reconstruction.json the report shows, and its stages."""
    r = _read_json(path)
    if not isinstance(r, dict) or not isinstance(r.get("sparse"), dict):
        raise ValueError(f"{path}: not a reconstruction report (no 'sparse')")  # noqa: TRY004 (a bad file, not a bad argument)
    s = r["sparse"]
    truth = r.get("truth") or {}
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


def _timings(entry: dict, recon: dict | None, base: Path, warnings: list) -> tuple[dict, list]:
    """{stage: {"seconds", "peak_rss_gib", "jobs"}} of one dataset, and the benchmark files that are missing."""
    out: dict = {}
    missing = []

    def add(stage, seconds, rss, jobs=1):
        t = out.setdefault(stage, {"seconds": 0.0, "peak_rss_gib": None, "jobs": 0})
        t["seconds"] += seconds
        t["jobs"] += jobs
        if rss is not None:
            t["peak_rss_gib"] = rss if t["peak_rss_gib"] is None else max(t["peak_rss_gib"], rss)

    recon_stages = (recon or {}).get("stages", {})
    for name in RECON_STAGES:
        if name in recon_stages:
            add(name, recon_stages[name]["seconds"], recon_stages[name]["peak_rss_gib"])
    for key, paths in entry["benchmarks"].items():
        for p in paths:
            path = _path(p, base)
            if not path.is_file():
                missing.append(p)
                continue
            try:
                b = read_benchmark(path)
            except (ValueError, OSError, UnicodeDecodeError) as exc:
                warnings.append(str(exc))
                continue
            if key == "reconstruct":
                known = sum(recon_stages[s]["seconds"] for s in RECON_STAGES if s in recon_stages)
                rss = None if known else b["max_rss_gib"]
                add("reconstruct (rest)", max(b["seconds"] - known, 0.0), rss)
            else:
                add(BENCHMARK_STAGES.get(key, key), b["seconds"], b["max_rss_gib"])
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
    errors = [{"log": p, "line": line} for p in entry["logs"] if (line := log_error(_path(p, base))) is not None]
    rec["errors"] = errors

    roofs_path = results / "roofs.json"
    if roofs_path.exists():
        try:
            rec.update(read_roofs(roofs_path))
            rec["status"] = OK
        except _BAD_CONTENT as exc:
            rec["status"], rec["reason"] = FAILED, _reason(roofs_path, exc)
    elif errors:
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
            rec["reconstruction_figures"] = read_reconstruction(run / "reconstruction.json")
        except _BAD_CONTENT as exc:
            warnings.append(_reason(run / "reconstruction.json", exc))
    timings, missing = _timings(entry, rec["reconstruction_figures"], base, warnings)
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
        "timings": {"stages": [s for s in _stage_order(datasets)], "total_seconds": stage_totals,
                    "total": sum(stage_totals.values()) if stage_totals else None},
        "datasets": datasets,
    }


def _stage_order(datasets) -> list[str]:
    """The stages that have a timing for some dataset: known ones in pipeline order, then others."""
    present = {s for d in datasets for s in d["timings"]}
    return [s for s in STAGES if s in present] + sorted(present - set(STAGES))


# --- the report as blocks (rendered to Markdown and HTML) ------------------------------


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def _num(x, fmt="{:g}") -> str:
    return "–" if x is None else fmt.format(x)


def _mark(d) -> str | None:
    """The cell text of a dataset that is not ok, else None."""
    return {FAILED: "**failed**", NOT_RUN: "*not run*"}.get(d["status"])


def _label(d, archetype: bool = False) -> str:
    """The first cell of a dataset's row: its name (and archetype), marked when it is not ok."""
    text = d["name"]
    if archetype and d["archetype"] and d["archetype"] != d["name"]:
        text += f" ({d['archetype']})"
    return text if d["status"] == OK else f"{text} — {_mark(d)}"


def _blank(d, n) -> list[str]:
    """The row of a dataset without values: its marked name and n - 1 dashes."""
    return [_label(d, archetype=True)] + ["–"] * (n - 1)


def report_blocks(summary: dict, outdir: Path, plots: dict[str, Path]) -> list:
    """The report as a list of blocks: ("h", level, text), ("p", text), ("ul", [text]),
    ("table", header, aligns, rows, row_classes), ("figures", [(caption, link, file)]).

    Text may hold `code`, **bold** and *italic*; links of pictures are relative to ``outdir``.
    """
    ds = summary["datasets"]
    st = summary["status"]
    out: list = [("h", 1, "Roof-plane accuracy across datasets")]
    out.append(("p", f"Created {summary['created']} with rooftops {summary['rooftops_version']} from `{summary['manifest']}`."))
    line = f"**{st['datasets']} datasets**: {st['ok']} ok, {st['failed']} failed, {st['not_run']} not run."
    if st["failed"]:
        line += f" Failed: {', '.join(st['failed_names'])}."
    if st["not_run"]:
        line += f" Not run: {', '.join(st['not_run_names'])}."
    out.append(("p", line))
    classes = [d["status"].replace(" ", "") for d in ds]

    # Table 2
    out.append(("h", 2, "Roof planes per model (Table 2)"))
    rows = []
    for d in ds:
        if d["status"] != OK:
            rows.append(_blank(d, 6))
            continue
        rows.append([_label(d, archetype=True), _num(d["triangles"]), str(d["detected_planes"]), _num(d["manual_planes"]),
                     _num(d["min_max"], "{:.3f}"), d["roof_type"] or "–"])
    c = summary["counts"]
    row_classes = list(classes)
    if c:
        rows.append([f"**all ({c['n_models']})**", f"**{_num(c['triangles'])}**", f"**{c['detected']}**", f"**{c['manual']}**",
                     f"**{c['mean_min_max']:.3f}**", ""])
        row_classes.append("total")
    out.append(("table", ["model", "triangles", "detected planes", "manual planes", "min/max", "roof type"],
                "lrrrrl", rows, row_classes))
    items = []
    if c:
        items += [
            f"overall ratio (the thesis's measure): {c['detected']} / {c['manual']} = **{_pct(c['ratio'])}**",
            (f"mean of min(detected, manual) / max(detected, manual): **{c['mean_min_max']:.4f}** "
             "(misses and extra planes of different models cannot cancel in it, as they can in the ratio)"),
            f"models with the exact count: {c['exact']} of {c['n_models']} ({_pct(c['exact_share'])})",
        ]
    else:
        items.append("no dataset with a result and a manual count: no overall ratio")
    left = [n for n in summary["not_counted"]]
    if left:
        why = []
        if st["failed"]:
            why.append(f"{st['failed']} failed")
        if st["not_run"]:
            why.append(f"{st['not_run']} not run")
        nomanual = [d["name"] for d in ds if d["status"] == OK and d["manual_planes"] is None]
        if nomanual:
            why.append(f"{len(nomanual)} without a manual count")
        items.append(f"left out of the overall figures: {', '.join(left)} ({', '.join(why)})")
    out.append(("ul", items))

    # per-plane scores
    out.append(("h", 2, "Per-plane scores"))
    labelled = [d for d in ds if d["status"] != OK or d["scores"]]
    large_area = next((d["scores"]["large"].get("area") for d in ds if d["scores"]), None)
    big = f"> {large_area:g} m²" if large_area is not None else "large"
    header = ["dataset", "true", "found", "completeness", "correctness", "quality", f"C {big}", f"R {big}", f"Q {big}",
              "over-seg. (1:M)", "under-seg. (N:1)", "N:M", "missed (1:0)", "spurious (0:1)", "Rand index"]
    rows, row_classes = [], []
    for d in labelled:
        row_classes.append(d["status"].replace(" ", ""))
        if d["status"] != OK:
            rows.append(_blank(d, len(header)))
            continue
        s = d["scores"]
        lg, rel = s["large"], s["relations"]
        rows.append([_label(d, archetype=True), str(s["n_truth"]), str(s["n_pred"]), _pct(s["completeness"]), _pct(s["correctness"]),
                     _pct(s["quality"]), _pct(lg.get("completeness")), _pct(lg.get("correctness")), _pct(lg.get("quality")),
                     str(rel.get("1:M", 0)), str(rel.get("N:1", 0)), str(rel.get("N:M", 0)), str(rel.get("1:0", 0)),
                     str(rel.get("0:1", 0)), _num(s["rand_index"], "{:.4f}")])
    p = summary["plane_scores"]
    if p:
        rel, lg = p["relations"], p["large"]
        rows.append([f"**mean / sum ({len(p['datasets'])})**", "", "", *(f"**{_pct(p[k])}**" for k in ("completeness", "correctness", "quality")),
                     *(f"**{_pct(lg[k])}**" for k in ("completeness", "correctness", "quality")),
                     *(f"**{rel.get(k, 0)}**" for k in ("1:M", "N:1", "N:M", "1:0", "0:1")), f"**{_num(p['rand_index'], '{:.4f}')}**"])
        row_classes.append("total")
    if rows:
        out.append(("table", header, "l" + "r" * (len(header) - 1), rows, row_classes))
    notes = []
    if p:
        notes.append(f"exact plane count: {p['exact_count']} of {len(p['datasets'])} labelled datasets; "
                     "scores per ISPRS benchmark (planes match when each holds at least "
                     f"{_pct(next(d['scores']['parameters'].get('overlap') for d in ds if d['scores']))} of the other's area)")
    nolabels = [d["name"] for d in ds if d["status"] == OK and not d["scores"]]
    if nolabels:
        notes.append(f"no ground-truth labels: {', '.join(nolabels)}")
    if not rows:
        notes.append("no dataset has ground-truth labels")
    out.append(("ul", notes))

    # reconstruction
    recon = [d for d in ds if d["kind"] != "mesh" and (d["status"] != OK or d["reconstruction_figures"])]
    if recon:
        out.append(("h", 2, "Reconstruction"))
        header = ["dataset", "registered / given", "reprojection error", "GPS residual (median)", "camera position error (median)",
                  "roof accuracy @ 10 cm", "roof completeness @ 10 cm", "mesh triangles"]
        rows, row_classes = [], []
        for d in recon:
            r = d["reconstruction_figures"]
            row_classes.append(d["status"].replace(" ", ""))
            if r is None:
                rows.append(_blank(d, len(header)))
                continue
            rows.append([_label(d, archetype=True), f"{_num(r['registered'])} / {_num(r['images_given'])}", _num(r["mean_reprojection_error_px"], "{:.2f} px"),
                         _num(r["gps_residual_median_m"], "{:.3f} m"), _num(r["camera_position_error_median_m"], "{:.3f} m"),
                         _pct(r["roof_accuracy_10cm"]), _pct(r["roof_completeness_10cm"]), _num(r["mesh_faces"])])
        out.append(("table", header, "l" + "r" * (len(header) - 1), rows, row_classes))
        out.append(("p", ("Camera and surface errors against the synthetic ground truth where the dataset has it; "
                          "surface scores on the true roof planes (share of reconstructed / true samples within 10 cm).")))

    # timings
    stages = summary["timings"]["stages"]
    out.append(("h", 2, "Timings"))
    if stages:
        header = ["dataset"] + stages + ["total"]
        rows, mem_rows = [], []
        for d in ds:
            t = d["timings"]
            name = _label(d, archetype=True)
            rows.append([name] + [_num((t.get(s) or {}).get("seconds"), "{:.1f}") for s in stages] + [_num(d["total_seconds"], "{:.1f}")])
            peaks = [(t.get(s) or {}).get("peak_rss_gib") for s in stages]
            mem_rows.append([name] + [_num(x, "{:.2f}") for x in peaks] + [_num(max([x for x in peaks if x is not None], default=None), "{:.2f}")])
        tot = summary["timings"]["total_seconds"]
        rows.append(["**total**"] + [f"**{tot[s]:.1f}**" for s in stages] + [f"**{summary['timings']['total']:.1f}**"])
        out.append(("p", ("Seconds per stage (sparse, dense, mesh: reconstruction.json; the other stages: Snakemake benchmarks; "
                          "segment sums its tiles; reconstruct (rest): the reconstruct job beyond its three stages):")))
        out.append(("table", header, "l" + "r" * (len(header) - 1), rows, classes + ["total"]))
        out.append(("p", "Peak memory (GiB, resident) per stage:"))
        out.append(("table", header[:-1] + ["max"], "l" + "r" * (len(header) - 1), mem_rows, classes))
    else:
        out.append(("p", "No timings: no benchmark file and no reconstruction.json found."))
    if "time_per_stage" in plots:
        out.append(("figures", [("time per stage", "time_per_stage.png", plots["time_per_stage"])]))

    # plots and pictures
    out.append(("h", 2, "Accuracy per dataset"))
    if "accuracy" in plots:
        out.append(("figures", [("accuracy per dataset", "accuracy.png", plots["accuracy"])]))
    out.append(("h", 2, "Pictures"))
    captions = {"roofs": "roof planes", "evaluation": "matched (green), wrong (red), missed (orange)", "mesh": "reconstructed mesh"}
    for d in ds:
        out.append(("h", 3, _label(d, archetype=True)))
        figs = [(f"{d['name']}: {captions[k]}", os.path.relpath(v, outdir.resolve()), Path(v)) for k, v in d["pictures"].items()]
        if figs:
            out.append(("figures", figs))
        else:
            out.append(("p", "No picture."))

    # failures and problems
    bad = [d for d in ds if d["status"] == FAILED]
    if bad:
        out.append(("h", 2, "Failed datasets"))
        items = []
        for d in bad:
            text = f"**{d['name']}**: {_code(d['reason'])}"
            for e in d["errors"]:
                text += f"; log `{e['log']}`: {_code(e['line'])}"
            items.append(text)
        out.append(("ul", items))
    warned = [d for d in ds if d["warnings"]]
    if warned:
        out.append(("h", 2, "Warnings"))
        out.append(("ul", [f"**{d['name']}**: " + "; ".join(_code(w) for w in d["warnings"]) for d in warned]))
    return out


def _code(text: str) -> str:
    return "`" + str(text).replace("`", "'") + "`"


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def render_markdown(blocks: list) -> str:
    out = []
    for b in blocks:
        kind = b[0]
        if kind == "h":
            out += ["#" * b[1] + " " + b[2], ""]
        elif kind == "p":
            out += [b[1], ""]
        elif kind == "ul":
            out += [f"- {x}" for x in b[1]] + [""]
        elif kind == "table":
            _, header, aligns, rows, _ = b
            out.append("| " + " | ".join(_md_cell(h) for h in header) + " |")
            out.append("|" + "|".join("---:" if a == "r" else "---" for a in aligns) + "|")
            out += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in rows]
            out.append("")
        elif kind == "figures":
            out += [" ".join(f"![{cap}]({link.replace(os.sep, '/')})" for cap, link, _ in b[1]), ""]
    return "\n".join(out).rstrip("\n") + "\n"


def _inline_html(text: str) -> str:
    parts = re.split(r"(`[^`]*`)", str(text))
    out = []
    for part in parts:
        if part.startswith("`") and part.endswith("`") and len(part) >= 2:
            out.append(f"<code>{html.escape(part[1:-1])}</code>")
        else:
            t = html.escape(part)
            t = re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", t)
            t = re.sub(r"\*(.+?)\*", r"<em>\1</em>", t)
            out.append(t)
    return "".join(out)


_CSS = """
body { font-family: system-ui, -apple-system, 'Segoe UI', sans-serif; margin: 2em auto; max-width: 90em; padding: 0 1em; color: #222; }
h1 { border-bottom: 2px solid #456; padding-bottom: .2em; }
h2 { margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table { border-collapse: collapse; margin: .6em 0; font-size: .92em; }
th, td { border: 1px solid #ccc; padding: .25em .6em; }
th { background: #eef2f5; }
td.r, th.r { text-align: right; }
tr.failed td { background: #fde2e0; }
tr.notrun td { background: #f1f1f1; color: #777; }
tr.total td { background: #f6f8fa; }
code { background: #f3f3f3; padding: 0 .2em; }
figure { display: inline-block; margin: .4em; vertical-align: top; }
figure img { max-width: 32em; border: 1px solid #ddd; }
figure.wide img { max-width: 100%; }
figcaption { font-size: .85em; color: #555; }
"""


def render_html(blocks: list, title: str = "Roof-plane accuracy across datasets") -> str:
    """A self-contained page: pictures embedded as base64 PNG."""
    out = ["<!DOCTYPE html>", '<html lang="en"><head><meta charset="utf-8">', f"<title>{html.escape(title)}</title>",
           f"<style>{_CSS}</style></head><body>"]
    for b in blocks:
        kind = b[0]
        if kind == "h":
            out.append(f"<h{b[1]}>{_inline_html(b[2])}</h{b[1]}>")
        elif kind == "p":
            out.append(f"<p>{_inline_html(b[1])}</p>")
        elif kind == "ul":
            out.append("<ul>" + "".join(f"<li>{_inline_html(x)}</li>" for x in b[1]) + "</ul>")
        elif kind == "table":
            _, header, aligns, rows, row_classes = b
            out.append("<table><thead><tr>" + "".join(f'<th class="{a}">{_inline_html(h)}</th>' for h, a in zip(header, aligns)) + "</tr></thead><tbody>")
            for row, cls in zip(rows, row_classes):
                out.append(f'<tr class="{cls}">' + "".join(f'<td class="{a}">{_inline_html(c)}</td>' for c, a in zip(row, aligns)) + "</tr>")
            out.append("</tbody></table>")
        elif kind == "figures":
            wide = len(b[1]) == 1 and b[1][0][1] in ("accuracy.png", "time_per_stage.png")
            for cap, _, path in b[1]:
                try:
                    data = base64.b64encode(Path(path).read_bytes()).decode("ascii")
                except OSError:
                    out.append(f"<p><em>{html.escape(cap)}: picture unreadable</em></p>")
                    continue
                cls = ' class="wide"' if wide else ""
                out.append(f'<figure{cls}><img alt="{html.escape(cap)}" src="data:image/png;base64,{data}">'
                           f"<figcaption>{html.escape(cap)}</figcaption></figure>")
    out.append("</body></html>")
    return "\n".join(out) + "\n"


# --- plots -----------------------------------------------------------------------------


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _tick(d) -> str:
    return d["name"] if not d["archetype"] or d["archetype"] == d["name"] else f"{d['name']}\n({d['archetype']})"


def plot_accuracy(summary: dict, path: Path) -> Path:
    """Per-plane completeness / correctness / quality (grouped bars) and detected / manual planes per dataset."""
    plt = _pyplot()
    ds = summary["datasets"]
    n = len(ds)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(max(7.5, 1.3 * n + 3.5), 7.5), constrained_layout=True)
    width = 0.26
    colours = {"completeness": "#4c72b0", "correctness": "#55a868", "quality": "#c44e52"}
    for k, (key, colour) in enumerate(colours.items()):
        xs = [i + (k - 1) * width for i, d in enumerate(ds) if d["status"] == OK and d["scores"]]
        ys = [d["scores"][key] for d in ds if d["status"] == OK and d["scores"]]
        ax1.bar(xs, ys, width, label=key, color=colour)
    maxcount = max([x for d in ds for x in (d["detected_planes"], d["manual_planes"]) if x is not None] + [1])
    for i, d in enumerate(ds):
        if d["status"] == OK and d["scores"]:
            continue
        text = {FAILED: "failed", NOT_RUN: "not run"}.get(d["status"], "no labels")
        _empty_bar(ax1, i, 3 * width, 1.0, text, d["status"])
    ax1.set_ylim(0, 1.05)
    ax1.set_ylabel("per-plane score")
    ax1.set_title("Per-plane scores against ground truth")
    ax1.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    w2 = 0.38
    ok = [(i, d) for i, d in enumerate(ds) if d["status"] == OK]
    ax2.bar([i - w2 / 2 for i, _ in ok], [d["detected_planes"] for _, d in ok], w2, color="#4c72b0", label="detected")
    manual = [(i, d) for i, d in ok if d["manual_planes"] is not None]
    ax2.bar([i + w2 / 2 for i, _ in manual], [d["manual_planes"] for _, d in manual], w2, color="#dd8452", label="manual")
    for i, d in enumerate(ds):
        if d["status"] != OK:
            _empty_bar(ax2, i, 2 * w2, maxcount, {FAILED: "failed", NOT_RUN: "not run"}[d["status"]], d["status"])
    c = summary["counts"]
    ax2.set_title("Roof planes per model" + (f": overall {c['detected']} / {c['manual']}" + (f" = {100 * c['ratio']:.1f} %" if c["ratio"] is not None else "") if c else ""))
    ax2.set_ylabel("roof planes")
    ax2.set_ylim(0, maxcount * 1.2)
    if ok:
        ax2.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    for ax in (ax1, ax2):
        ax.set_xticks(range(n), [_tick(d) for d in ds], fontsize="small")
        ax.set_xlim(-0.6, n - 0.4)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _empty_bar(ax, x, width, height, text, status):
    """A hatched empty bar with a word on it: a dataset without a value, shown rather than left out."""
    edge = "#c44e52" if status == FAILED else "#999999"
    ax.bar(x, height, width, fill=False, hatch="//", edgecolor=edge, linewidth=0.8, label="_nolegend_")
    ax.text(x, height * 0.5, text, ha="center", va="center", rotation=90, fontsize="small", color=edge,
            bbox={"facecolor": "white", "edgecolor": "none", "pad": 1})


def plot_times(summary: dict, path: Path) -> Path:
    """Stacked horizontal bars of seconds per stage per dataset."""
    plt = _pyplot()
    ds = summary["datasets"]
    stages = summary["timings"]["stages"]
    n = len(ds)
    fig, ax = plt.subplots(figsize=(10, max(2.5, 0.55 * n + 1.6)), constrained_layout=True)
    cmap = plt.get_cmap("tab10")
    total = max([d["total_seconds"] or 0.0 for d in ds] + [1e-9])
    for k, stage in enumerate(stages):
        left = [sum((d["timings"].get(s) or {}).get("seconds", 0.0) for s in stages[:k]) for d in ds]
        width = [(d["timings"].get(stage) or {}).get("seconds", 0.0) for d in ds]
        ax.barh(range(n), width, left=left, color=cmap(k % 10), label=stage, height=0.6)
    for i, d in enumerate(ds):
        end = d["total_seconds"] or 0.0
        if d["status"] != OK:
            edge = "#c44e52" if d["status"] == FAILED else "#999999"
            if not end:
                ax.barh(i, total, height=0.6, fill=False, hatch="//", edgecolor=edge, linewidth=0.8)
            ax.text(end + total * 0.01, i, d["status"], va="center", fontsize="small", color=edge,
                    bbox={"facecolor": "white", "edgecolor": "none", "pad": 1})
        elif end:
            ax.text(end + total * 0.01, i, f"{end:.1f} s", va="center", fontsize="small")
        else:
            ax.text(total * 0.01, i, "no timings", va="center", fontsize="small", color="#999999")
    ax.set_yticks(range(n), [_tick(d).replace("\n", " ") for d in ds], fontsize="small")
    ax.invert_yaxis()
    ax.set_xlim(0, total * 1.18)
    ax.set_xlabel("seconds")
    ax.set_title("Time per stage")
    if stages:
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize="small")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# --- writing ---------------------------------------------------------------------------


def write_summary(summary: dict, outdir) -> list[Path]:
    """summary.json, accuracy.md, accuracy.html, accuracy.png and time_per_stage.png into ``outdir`` (atomically)."""
    from rooftops.core.outputs import atomic_outdir

    outdir = Path(outdir)
    with atomic_outdir(outdir) as tmp:
        plots = {"accuracy": plot_accuracy(summary, tmp / "accuracy.png"),
                 "time_per_stage": plot_times(summary, tmp / "time_per_stage.png")}
        blocks = report_blocks(summary, outdir, plots)
        (tmp / "summary.json").write_text(json.dumps(summary, indent=1))
        (tmp / "accuracy.md").write_text(render_markdown(blocks))
        (tmp / "accuracy.html").write_text(render_html(blocks))
        written = sorted(p.name for p in tmp.iterdir())
    return [outdir / n for n in written]
