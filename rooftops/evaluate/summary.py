"""``rooftops summary``: the cross-dataset accuracy report of a workflow run.

Input: a manifest (:mod:`rooftops.evaluate.manifest`): per dataset its name,
kind, result paths and timed stages.  The figures are gathered by
:func:`rooftops.evaluate.aggregate.summarise`; :func:`write_summary` writes,
atomically into OUTDIR: ``summary.json`` (everything, machine-readable),
``accuracy.md`` and ``accuracy.html`` (the same report from the templates
``templates/summary.md.j2`` and ``templates/summary.html.j2``; the HTML page
embeds its pictures as base64 and is viewable offline), ``accuracy.png``
and ``time_per_stage.png`` (:mod:`rooftops.evaluate.plots`).  The report
holds the thesis's Table 2 (model, triangles, detected and manual roof
planes, min/max per model; overall ratio sum(detected) / sum(manual), mean
min/max, exact-count share), the per-plane scores, the reconstruction
figures, the timings per stage (in the manifest's order) and a picture per
model.  Failed and not-run datasets are rows of every table, marked so.
"""

from __future__ import annotations

import base64
import json
import os
from pathlib import Path

from rooftops.core.templates import render_template
from rooftops.evaluate.aggregate import summarise
from rooftops.evaluate.manifest import FAILED, NOT_RUN, OK, SummaryError
from rooftops.evaluate.plots import plot_accuracy, plot_times

__all__ = ["SummaryError", "report_context", "summarise", "write_summary"]

TITLE = "Roof-plane accuracy across datasets"
#: captions of a dataset's pictures
CAPTIONS = {"roofs": "roof planes", "evaluation": "matched (green), wrong (red), missed (orange)", "mesh": "reconstructed mesh"}
#: pictures shown wide in the HTML page
WIDE = ("accuracy.png", "time_per_stage.png")


# --- cell texts (plain: the templates add the markup) ---------------------------------------


def _pct(x) -> str:
    return "–" if x is None else f"{100 * x:.1f} %"


def _num(x, fmt="{:g}") -> str:
    return "–" if x is None else fmt.format(x)


def _name(d, archetype: bool = True) -> str:
    text = d["name"]
    if archetype and d["archetype"] and d["archetype"] != d["name"]:
        text += f" ({d['archetype']})"
    return text


def _cls(d) -> str:
    return d["status"].replace(" ", "")


def _row(d, cells: list) -> dict:
    """A table row of a dataset: its cells, its class (status), the mark of its first cell when it is not ok."""
    return {"cls": _cls(d), "mark": None if d["status"] == OK else d["status"], "cells": [_name(d)] + cells}


def _blank(d, n: int) -> dict:
    """The row of a dataset without values: its marked name and n - 1 dashes."""
    return _row(d, ["–"] * (n - 1))


def _total(cells: list) -> dict:
    return {"cls": "total", "mark": None, "cells": cells}


def _table(header, aligns, rows) -> dict:
    return {"header": header, "aligns": aligns, "rows": rows}


def _figure(caption: str, link: str, path) -> dict:
    return {"caption": caption, "link": link.replace(os.sep, "/"), "path": str(path)}


def report_context(summary: dict, outdir: Path, plots: dict[str, Path]) -> dict:
    """What the report templates show, as plain values: tables of text cells (rows with a class
    and a status mark), lists, figures (links relative to ``outdir``)."""
    ds = summary["datasets"]
    st = summary["status"]
    c = summary["counts"]
    p = summary["plane_scores"]

    # Table 2
    rows = [_row(d, [_num(d["triangles"]), str(d["detected_planes"]), _num(d["manual_planes"]), _num(d["min_max"], "{:.3f}"),
                     d["roof_type"] or "–"]) if d["status"] == OK else _blank(d, 6) for d in ds]
    if c:
        rows.append(_total([f"all ({c['n_models']})", _num(c["triangles"]), str(c["detected"]), str(c["manual"]),
                            f"{c['mean_min_max']:.3f}", ""]))
    table2 = _table(["model", "triangles", "detected planes", "manual planes", "min/max", "roof type"], "lrrrrl", rows)
    why = []
    if st["failed"]:
        why.append(f"{st['failed']} failed")
    if st["not_run"]:
        why.append(f"{st['not_run']} not run")
    nomanual = [d["name"] for d in ds if d["status"] == OK and d["manual_planes"] is None]
    if nomanual:
        why.append(f"{len(nomanual)} without a manual count")

    # per-plane scores
    labelled = [d for d in ds if d["status"] != OK or d["scores"]]
    large_area = next((d["scores"]["large"].get("area") for d in ds if d["scores"]), None)
    big = f"> {large_area:g} m²" if large_area is not None else "large"
    header = ["dataset", "true", "found", "completeness", "correctness", "quality", f"C {big}", f"R {big}", f"Q {big}",
              "over-seg. (1:M)", "under-seg. (N:1)", "N:M", "missed (1:0)", "spurious (0:1)", "Rand index"]
    rows = []
    for d in labelled:
        if d["status"] != OK:
            rows.append(_blank(d, len(header)))
            continue
        s = d["scores"]
        lg, rel = s["large"], s["relations"]
        rows.append(_row(d, [str(s["n_truth"]), str(s["n_pred"]), _pct(s["completeness"]), _pct(s["correctness"]),
                             _pct(s["quality"]), _pct(lg.get("completeness")), _pct(lg.get("correctness")), _pct(lg.get("quality")),
                             *(str(rel.get(k, 0)) for k in ("1:M", "N:1", "N:M", "1:0", "0:1")), _num(s["rand_index"], "{:.4f}")]))
    if p:
        rel, lg = p["relations"], p["large"]
        rows.append(_total([f"mean / sum ({len(p['datasets'])})", "", "", *(_pct(p[k]) for k in ("completeness", "correctness", "quality")),
                            *(_pct(lg[k]) for k in ("completeness", "correctness", "quality")),
                            *(str(rel.get(k, 0)) for k in ("1:M", "N:1", "N:M", "1:0", "0:1")), _num(p["rand_index"], "{:.4f}")]))
    scores = _table(header, "l" + "r" * (len(header) - 1), rows) if rows else None
    overlap = next((d["scores"]["parameters"].get("overlap") for d in ds if d["scores"]), None)

    # reconstruction
    recon = [d for d in ds if d["kind"] != "mesh" and (d["status"] != OK or d["reconstruction_figures"])]
    reconstruction = None
    if recon:
        header = ["dataset", "registered / given", "reprojection error", "GPS residual (median)", "camera position error (median)",
                  "roof accuracy @ 10 cm", "roof completeness @ 10 cm", "mesh triangles"]
        rows = []
        for d in recon:
            r = d["reconstruction_figures"]
            if r is None:
                rows.append(_blank(d, len(header)))
                continue
            rows.append(_row(d, [f"{_num(r['registered'])} / {_num(r['images_given'])}", _num(r["mean_reprojection_error_px"], "{:.2f} px"),
                                 _num(r["gps_residual_median_m"], "{:.3f} m"), _num(r["camera_position_error_median_m"], "{:.3f} m"),
                                 _pct(r["roof_accuracy_10cm"]), _pct(r["roof_completeness_10cm"]), _num(r["mesh_faces"])]))
        reconstruction = _table(header, "l" + "r" * (len(header) - 1), rows)

    # timings
    stages = summary["timings"]["stages"]
    seconds = memory = None
    if stages:
        header = ["dataset"] + stages + ["total"]
        rows, mem_rows = [], []
        for d in ds:
            t = d["timings"]
            rows.append(_row(d, [_num((t.get(s) or {}).get("seconds"), "{:.1f}") for s in stages] + [_num(d["total_seconds"], "{:.1f}")]))
            peaks = [(t.get(s) or {}).get("peak_rss_gib") for s in stages]
            mem_rows.append(_row(d, [_num(x, "{:.2f}") for x in peaks] + [_num(max([x for x in peaks if x is not None], default=None), "{:.2f}")]))
        tot = summary["timings"]["total_seconds"]
        rows.append(_total(["total"] + [f"{tot[s]:.1f}" for s in stages] + [f"{summary['timings']['total']:.1f}"]))
        seconds = _table(header, "l" + "r" * (len(header) - 1), rows)
        memory = _table(header[:-1] + ["max"], "l" + "r" * (len(header) - 1), mem_rows)

    base = outdir.resolve()
    pictures = [{"dataset": _row(d, []), "figures": [_figure(f"{d['name']}: {CAPTIONS[k]}", os.path.relpath(v, base), v)
                                                     for k, v in d["pictures"].items()]} for d in ds]
    return {
        "title": TITLE, "summary": summary, "status": st, "counts": c, "plane_scores": p,
        "table2": table2, "not_counted": summary["not_counted"], "not_counted_why": why,
        "scores": scores, "overlap": overlap, "no_labels": [d["name"] for d in ds if d["status"] == OK and not d["scores"]],
        "reconstruction": reconstruction, "seconds": seconds, "memory": memory,
        "plots": {k: _figure(cap, f"{k}.png", plots[k]) for k, cap in (("accuracy", "accuracy per dataset"), ("time_per_stage", "time per stage"))
                  if k in plots},
        "pictures": pictures,
        "failed": [d for d in ds if d["status"] == FAILED],
        "warned": [d for d in ds if d["warnings"]],
        "marks": {FAILED: "failed", NOT_RUN: "not run"},
        "pct": _pct,
    }


# --- helpers of the templates -----------------------------------------------------------------


def _md_cell(text) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _md_code(text) -> str:
    return "`" + str(text).replace("`", "'") + "`"


def _embed(path) -> str | None:
    """A picture file as base64 (None when it cannot be read)."""
    try:
        return base64.b64encode(Path(path).read_bytes()).decode("ascii")
    except OSError:
        return None


def render_markdown(context: dict) -> str:
    text = render_template("rooftops.evaluate", "summary.md.j2", md_cell=_md_cell, code=_md_code, **context)
    return text.rstrip("\n") + "\n"


def render_html(context: dict) -> str:
    """A self-contained page: pictures embedded as base64 PNG."""
    return render_template("rooftops.evaluate", "summary.html.j2", embed=_embed, wide=WIDE, **context)


# --- writing ------------------------------------------------------------------------------


#: ``summary.json`` identifies itself with these
SUMMARY_FORMAT = "rooftops.summary"
SUMMARY_FORMAT_VERSION = 1


def write_summary(summary: dict, outdir) -> list[Path]:
    """summary.json, accuracy.md, accuracy.html, accuracy.png and time_per_stage.png into ``outdir`` (atomically)."""
    from rooftops.core.outputs import atomic_output

    outdir = Path(outdir)
    with atomic_output(outdir, "summary") as tmp:
        plots = {"accuracy": plot_accuracy(summary, tmp / "accuracy.png"),
                 "time_per_stage": plot_times(summary, tmp / "time_per_stage.png")}
        context = report_context(summary, outdir, plots)
        (tmp / "summary.json").write_text(json.dumps({"format": SUMMARY_FORMAT, "format_version": SUMMARY_FORMAT_VERSION, **summary}, indent=1))
        (tmp / "accuracy.md").write_text(render_markdown(context))
        (tmp / "accuracy.html").write_text(render_html(context))
        written = sorted(p.name for p in tmp.iterdir())
    return [outdir / n for n in written]
