"""The plots of ``rooftops summary`` (matplotlib, headless: the Agg backend).

- :func:`plot_accuracy`: per-plane completeness / correctness / quality
  (grouped bars) and detected / manual roof planes per dataset;
- :func:`plot_times`: stacked bars of seconds per stage per dataset, the
  stages in the summary's order.

Datasets without a value (failed, not run, no labels) are hatched empty bars
with a word on them, shown rather than left out.
"""

from __future__ import annotations

from pathlib import Path

from rooftops.evaluate.manifest import FAILED, NOT_RUN, OK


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
