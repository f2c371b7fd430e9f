"""Segmentation of real LoD2.2 roofs from 3D BAG (../shared/data/3dbag), against their planes.

Every building is meshed densely (about --faces triangles) with per-face roof-plane
labels (RoofSurface polygons that are coplanar and adjacent form one plane), then
segmented with the default configuration.  Prints per building the true roof-plane
count and the number of segments lying mostly on roof planes, then

- the share of buildings whose roof-plane count comes out exactly right, and
- the area-weighted share of roof faces that lie in a correctly matched plane
  (true plane and segment matched one-to-one with >= 50 % mutual overlap).

Data: 3D BAG by tudelft3d and 3DGI, CC BY 4.0.  Not a test.

    .venv/bin/python benchmarks/eval_3dbag.py [--faces 60000] [--noise 0.0]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from rooftops.segment import segment_mesh
from rooftops.synth.cityjson import cityjson_building_meshes
from rooftops.topology import face_normals

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "3dbag"


def score(b, segment, area):
    k = int(segment.max()) + 1
    table = np.zeros((k, b.n_planes + 1))
    np.add.at(table, (segment, b.plane + 1), area)
    on_roof = int((table.argmax(axis=1) >= 1).sum())
    roof = table[:, 1:]
    # one-to-one matches with >= 50 % overlap both ways
    seg_share = roof / np.maximum(table.sum(axis=1, keepdims=True), 1e-300)
    plane_share = roof / np.maximum(roof.sum(axis=0, keepdims=True), 1e-300)
    matched = (seg_share >= 0.5) & (plane_share >= 0.5)
    return on_roof, float((roof * matched).sum()), float(roof.sum())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--faces", type=int, default=60_000)
    parser.add_argument("--noise", type=float, default=0.0)
    parser.add_argument("--set", action="append", default=[])
    args = parser.parse_args()
    from rooftops.config import load_config

    config = load_config(overrides=args.set)
    files = sorted(DATA.glob("*.city.json*"))
    exact, n, good_area, roof_area = 0, 0, 0.0, 0.0
    rng = np.random.default_rng(0)
    for path in files:
        for b in cityjson_building_meshes(path, target_faces=args.faces):
            _, area = face_normals(b.vertices, b.faces)
            v = b.vertices + (rng.normal(scale=args.noise * b.size, size=b.vertices.shape) if args.noise else 0)
            t = time.perf_counter()
            seg = segment_mesh(v, b.faces, config)
            on_roof, good, total = score(b, seg.segment, area)
            exact += on_roof == b.n_planes
            n += 1
            good_area += good
            roof_area += total
            print(f"{path.name[:28]:28s} {b.name:34s} faces {len(b.faces):7d} planes {b.n_planes:3d} found {on_roof:3d}"
                  f" matched area {good / max(total, 1e-9):6.1%}  {time.perf_counter() - t:5.1f} s", flush=True)
    print(f"\nbuildings: {n}; roof-plane count exactly right: {exact}/{n} = {exact / max(n, 1):.1%}; "
          f"roof area in a correctly matched plane: {good_area / max(roof_area, 1e-9):.1%}")


if __name__ == "__main__":
    main()
