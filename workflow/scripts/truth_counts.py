"""Roof-plane counts of labelled meshes as a counts CSV (model, triangles, manual_planes).

For the synthetic demo datasets the "manual" count is the exact one of their
ground truth (the distinct non-negative ``gt_plane`` face labels).
"""

import csv
import sys
from pathlib import Path

import numpy as np

from rooftops.export import read_face_property


def main(out: str, meshes: list[str]) -> None:
    rows = []
    for path in meshes:
        label = read_face_property(path, "gt_plane")
        rows.append({"model": Path(path).stem, "triangles": len(label), "manual_planes": len(np.unique(label[label >= 0]))})
    tmp = Path(out).with_suffix(".tmp")
    with open(tmp, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["model", "triangles", "manual_planes"])
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(out)


if "snakemake" in globals():  # run by the workflow's script directive
    main(snakemake.output[0], list(snakemake.input))  # noqa: F821
elif __name__ == "__main__":
    main(sys.argv[1], sys.argv[2:])
