"""The workflow's accuracy summary: resolve the manifest of common.smk, then `rooftops summary`.

Resolving means: the manual / true roof-plane count of each dataset (a synthetic
dataset's manual_counts.csv, or the distinct labels of a labelled mesh), and the
per-tile log and benchmark files of its segmentation.  Run by the `summary` rule,
or after a failed run by the Snakefile's onerror handler:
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


def expand_folder(paths: list[str], pattern: str) -> list[str]:
    out = []
    for p in map(Path, paths):
        out += sorted(map(str, p.glob(pattern))) if p.is_dir() else [str(p)]
    return out


def resolve(manifest: dict) -> dict:
    rows = []
    for d in manifest["datasets"]:
        d = dict(d)
        if d.get("manual_planes") is None:
            d["manual_planes"] = manual_count(d.get("counts_from"))
        d.pop("counts_from", None)
        d["logs"] = expand_folder(d["logs"], "*.log")
        d["benchmarks"] = {k: expand_folder(v, "*.tsv") for k, v in d["benchmarks"].items()}
        rows.append(d)
    return {"datasets": rows}


def main(manifest: dict, outdir: str) -> int:
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "manifest.json"
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(resolve(manifest), indent=1))
    tmp.replace(path)
    return rooftops(["summary", str(path), "-o", str(out)])


if "snakemake" in globals():  # the summary rule
    with open(snakemake.log[0], "w") as log:  # noqa: F821
        sys.stderr = log
        if main(snakemake.params.manifest, Path(snakemake.output.md).parent) != 0:  # noqa: F821
            sys.exit(1)
elif __name__ == "__main__":
    sys.exit(main(json.loads(Path(sys.argv[1]).read_text()), sys.argv[2]))
