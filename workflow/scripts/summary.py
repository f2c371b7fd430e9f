"""The workflow's accuracy summary: resolve the manifest of common.smk, then `rooftops summary`.

Resolving means: the manual / true roof-plane count of each dataset (a synthetic
dataset's manual_counts.csv, or the distinct labels of a labelled mesh), and one
stage entry per tile of its segmentation (the tile names of tiles.json; without it,
the files that exist).  The result is a manifest of rooftops.evaluate.manifest's
format: it names no rule, only stages with their log and benchmark files.  Run by the
`summary` rule (every dataset's results are its inputs: status "ok"), or after a failed
run by the Snakefile's onerror handler (status left to the summary):
``python workflow/scripts/summary.py MANIFEST.json OUTDIR`` (reads a raw manifest).
"""

import csv
import json
import sys
from pathlib import Path

import numpy as np

from rooftops.cli import main as rooftops
from rooftops.core.plyio import read_face_property


def manual_count(counts_from: dict | None) -> int | None:
    """The roof-plane count a dataset's ground truth gives, if it exists yet."""
    if not counts_from:
        return None
    try:
        if "csv" in counts_from:
            with open(counts_from["csv"], newline="") as fh:
                return sum(int(row["manual_planes"]) for row in csv.DictReader(fh))
        label = read_face_property(counts_from["labels"], counts_from["property"])
        return int(len(np.unique(label[label >= 0])))
    except (OSError, KeyError, ValueError):
        return None


def tile_names(folder: str, pattern: str) -> list[str]:
    """The tiles of a dataset: those of its tiles.json, else the names the files of ``pattern`` (with {tile}) give."""
    try:
        return [t["name"] for t in json.loads((Path(folder) / "tiles.json").read_text())["tiles"]]
    except (OSError, ValueError, KeyError, TypeError):
        head, _, tail = pattern.partition("{tile}")
        return sorted(str(p)[len(head): len(str(p)) - len(tail)] for p in Path(".").glob(pattern.replace("{tile}", "*")))


def expand_stage(entry: dict) -> list[dict]:
    """One stage entry per tile of a per-tile stage (its paths hold {tile}); others as they are."""
    entry = dict(entry)
    folder = entry.pop("tiles", None)
    if folder is None:
        return [entry]
    names = tile_names(folder, entry.get("benchmark") or entry["log"])
    if not names:  # not run yet: the log folder stands for the stage
        return [{"stage": entry["stage"]}]
    return [{k: (v.replace("{tile}", t) if k in ("benchmark", "log") and v else v) for k, v in entry.items()} for t in names]


def resolve(manifest: dict, status=None) -> dict:
    rows = []
    for d in manifest["datasets"]:
        d = dict(d)
        if d.get("manual_planes") is None:
            d["manual_planes"] = manual_count(d.get("counts_from"))
        d.pop("counts_from", None)
        d["status"] = status
        d["stages"] = [e for s in d["stages"] for e in expand_stage(s)]
        rows.append(d)
    return {"format": manifest["format"], "format_version": manifest["format_version"], "datasets": rows}


def main(manifest: dict, outdir, status=None) -> int:
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "manifest.json"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(resolve(manifest, status), indent=1))
    tmp.replace(path)
    return rooftops(["summary", str(path), "-o", str(out)])


if "snakemake" in globals():  # the summary rule
    with open(snakemake.log[0], "w") as log:  # noqa: F821
        sys.stderr = log
        if main(snakemake.params.manifest, Path(snakemake.output.md).parent, status="ok") != 0:  # noqa: F821
            sys.exit(1)
elif __name__ == "__main__":
    sys.exit(main(json.loads(Path(sys.argv[1]).read_text()), sys.argv[2]))
