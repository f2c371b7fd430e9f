"""Where the dense stage loses the roof: a stage-by-stage roof coverage of one run.

    .venv/bin/python benchmarks/dense_geometry.py RUN DATASET [--raw] [--mesh] [-o report.json]

RUN is a finished ``rooftops reconstruct`` folder that ``rooftops
evaluate-reconstruction RUN DATASET`` has scored (its ``truth/scene.ply``: the
true scene, labelled, in the run's frame).  Points sampled on the true roofs
are followed through the stages; a sample counts at a stage when, within TAU:

- ``visible``   : some view sees it (the true surface at its pixel is the sample);
- ``raw``       : some view's depth before the consistency filter hits it
                  (``--raw``: recomputed with the run's sources and current code);
- ``filtered``  : some view's stored depth map (after the filter) hits it;
- ``fused``     : a fused point (``mesh/fused.ply``) lies within TAU;
- ``untrimmed`` : the Poisson surface before the density / gap trimming
                  (``--mesh``: recomputed) lies within TAU;
- ``mesh``      : the run's mesh lies within TAU;
- ``aoi``       : the sample lies in the area-of-interest crop box.

Per view it also lists the roof share of its pixels that the raw / filtered
depth gets right, and per pair (``--raw``) the rectification's disparity
range and rectified resolution (how much the pair was downscaled to fit
``num_disparities``).
"""

from __future__ import annotations

import cv2  # noqa: F401  isort: skip  (before pycolmap)

import argparse
import json
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

#: a depth (or surface) within this distance (m) of the truth counts
TAU = 0.10
#: true-roof samples
N_SAMPLES = 40_000
SEED = 0


def _truth_rays(scene, view, offset):
    """(h, w) true camera z (inf where nothing) and (h, w) face index (-1) of a view."""
    import open3d as o3d

    from rooftops.core.camera import camera_rays

    c = view.camera
    rays = camera_rays(c, np.float64).T @ view.pose.R  # world directions, camera z = 1
    origin = np.broadcast_to(view.pose.centre - offset, rays.shape)
    hit = scene.cast_rays(o3d.core.Tensor(np.c_[origin, rays].astype(np.float32)))
    z = hit["t_hit"].numpy().astype(np.float64).reshape(c.height, c.width)
    prim = hit["primitive_ids"].numpy().astype(np.int64).reshape(c.height, c.width)
    prim[~np.isfinite(z)] = -1
    return z, prim


def _hits(samples, views, truth_z, depths, tau):
    """(n,) bool: samples that some view sees (truth) and, per depths list, that it hits within tau."""
    from rooftops.core.camera import project

    seen = np.zeros(len(samples), bool)
    hit = [np.zeros(len(samples), bool) for _ in depths]
    for k, v in enumerate(views):
        z, uv, inside = project(v.camera, v.pose, samples)
        idx = np.flatnonzero(inside)
        col = np.clip(uv[idx, 0].astype(int), 0, v.camera.width - 1)
        row = np.clip(uv[idx, 1].astype(int), 0, v.camera.height - 1)
        tz = truth_z[k][row, col]
        vis = np.abs(tz - z[idx]) <= tau
        seen[idx[vis]] = True
        for h, dl in zip(hit, depths):
            d = dl[k][row, col]
            h[idx[vis & (d > 0) & (np.abs(d - z[idx]) <= tau)]] = True
    return seen, hit


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("run")
    ap.add_argument("dataset")
    ap.add_argument("--raw", action="store_true", help="recompute the raw depth maps (and per-pair statistics)")
    ap.add_argument("--mesh", action="store_true", help="recompute the Poisson surface before trimming")
    ap.add_argument("--dense", action="append", default=[], metavar="KEY=VALUE",
                    help="override the run's dense configuration for --raw (e.g. num_disparities=128 "
                         "max_disparity_share=1 is the fixed 128 px range before 2026-12-16)")
    ap.add_argument("-o", "--output", help="write the report as JSON here")
    args = ap.parse_args(argv)

    import open3d as o3d
    import pycolmap
    from scipy.spatial import cKDTree

    from rooftops.config import DenseConfig, MeshConfig
    from rooftops.core.colmap_model import read_model
    from rooftops.core.plyio import read_ply
    from rooftops.evaluate.surface import point_to_surface, sample_surface
    from rooftops.recon import meshing
    from rooftops.recon.depthio import read_depth_maps
    from rooftops.recon.pipeline import area_of_interest
    from rooftops.recon.rectify import rectify
    from rooftops.recon.sources import MIN_VIEW_POINTS, depth_ranges, select_sources
    from rooftops.recon.stereo import _median, _range_points, _visible_points, pair_depth
    from rooftops.recon.views import load_views

    run, dataset = Path(args.run), Path(args.dataset)
    record = json.loads((run / "reconstruction.json").read_text())
    cfg = record["config"]
    given = dict(cfg["dense"])
    for kv in args.dense:
        key, value = kv.split("=", 1)
        given[key] = type(getattr(DenseConfig(), key))(float(value) if "." in value else int(value)) \
            if not isinstance(getattr(DenseConfig(), key), bool) else value.lower() in ("1", "true", "yes")
    dense = DenseConfig(**given)
    mesh_cfg = MeshConfig(**{k: v for k, v in cfg["mesh"].items()})
    image_dir = Path(record["images"])
    if not image_dir.is_absolute() and not image_dir.exists():
        image_dir = REPO / image_dir
    cameras, images, _ = read_model(run / "sparse" / "model")
    rec = pycolmap.Reconstruction(str(run / "sparse" / "model"))
    points = np.array([p.xyz for p in rec.points3D.values()])
    maps = {m.name: m for m in read_depth_maps(run / "dense")}
    views = load_views(cameras, images, image_dir, dense.max_image_size)
    views = [v for v in views if v.name in maps]
    truth = read_ply(run / "truth" / "scene.ply")
    plane = truth.face_label("gt_plane")
    tv, tf = truth.vertices, truth.faces
    offset = tv.mean(axis=0)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(np.ascontiguousarray((tv - offset).astype(np.float32))),
                        o3d.core.Tensor(np.ascontiguousarray(tf.astype(np.uint32))))
    t0 = time.perf_counter()
    truth_z, truth_face = zip(*[_truth_rays(scene, v, offset) for v in views])
    filtered = [maps[v.name].depth for v in views]

    out = {"run": str(run), "dataset": str(dataset), "tau_m": TAU, "views": len(views), "sparse_points": len(points),
           "dense": {k: getattr(dense, k) for k in ("num_disparities", "max_disparity_share", "num_sources")}}
    ranges = depth_ranges(views, points)
    sources = select_sources(views, points, dense.num_sources)
    per_view, per_pair = [], []
    raw = None
    if args.raw:
        # the pair depths once: their statistics, and their median is the raw map (as raw_depth_maps)
        raw = []
        for k, v in enumerate(views):
            pair_maps = []
            expected = _visible_points(v, points, ranges[k])
            if len(expected) < MIN_VIEW_POINTS:
                expected = _range_points(v, ranges[k])
            roof = (truth_face[k] >= 0) & (plane[np.maximum(truth_face[k], 0)] >= 0)
            for s in sources[k]:
                r = rectify(v, views[s], expected, dense.num_disparities, dense.max_disparity_share)
                wide = rectify(v, views[s], expected, 4096)
                d = pair_depth(v, views[s], expected, dense)
                if d is not None:
                    pair_maps.append(d)
                good = 0.0 if d is None else float((roof & (d > 0) & (np.abs(d - truth_z[k]) <= TAU)).sum() / max(roof.sum(), 1))
                f_ref = 0.5 * (v.camera.fx + v.camera.fy)
                per_pair.append({
                    "ref": v.name, "src": views[s].name,
                    "baseline_m": round(float(np.linalg.norm(v.pose.centre - views[s].pose.centre)), 2),
                    "num_disparities": None if r is None else r.num_disparities,
                    "rect_scale": None if r is None else round(r.focal / f_ref, 3),
                    "wanted_disparities": None if wide is None else wide.num_disparities,
                    "roof_good": round(good, 3)})
            h, w = v.image.shape[:2]
            raw.append(_median(np.stack(pair_maps)) if pair_maps else np.zeros((h, w), np.float32))
    for k, v in enumerate(views):
        roof = (truth_face[k] >= 0) & (plane[np.maximum(truth_face[k], 0)] >= 0)
        n = max(int(roof.sum()), 1)
        row = {"view": v.name, "roof_px": int(roof.sum()), "sources": [views[s].name for s in sources[k]],
               "depth_range": [round(float(x), 2) for x in ranges[k]]}
        for name, dl in (("raw", raw), ("filtered", filtered)):
            if dl is not None:
                d = dl[k]
                row[name] = round(float((roof & (d > 0) & (np.abs(d - truth_z[k]) <= TAU)).sum() / n), 3)
                row[name + "_any"] = round(float((roof & (d > 0)).sum() / n), 3)
        per_view.append(row)

    samples, face = sample_surface(tv, tf, N_SAMPLES, SEED, face_mask=plane >= 0, return_faces=True)
    sample_plane = plane[face]
    seen, hits = _hits(samples, views, truth_z, [dl for dl in (raw, filtered) if dl is not None], TAU)
    stages = {"visible": seen}
    if raw is not None:
        stages["raw"] = hits[0]
    stages["filtered"] = hits[-1]
    fused = read_ply(run / "mesh" / "fused.ply", require_faces=False).vertices
    stages["fused"] = cKDTree(fused).query(samples, distance_upper_bound=TAU)[0] <= TAU
    if args.mesh:
        from rooftops.recon.fusion import PointCloud

        ply = read_ply(run / "mesh" / "fused.ply", require_faces=False)
        normals = ply.normals
        if normals is not None:
            cloud = PointCloud(fused, normals, np.zeros((len(fused), 3), np.uint8), np.ones(len(fused), np.int32))
            keep_gap, meshing.MAX_GAP_VOXELS = meshing.MAX_GAP_VOXELS, 0
            try:
                uv, uf = meshing.poisson_mesh(cloud, replace(mesh_cfg, density_quantile=0.0, target_faces=0), None)
            finally:
                meshing.MAX_GAP_VOXELS = keep_gap
            stages["untrimmed"] = point_to_surface(samples, uv, uf)[0] <= TAU
    mv = read_ply(run / "mesh" / "mesh.ply")
    stages["mesh"] = point_to_surface(samples, mv.vertices, mv.faces)[0] <= TAU
    aoi = area_of_interest(images, points, mesh_cfg.crop_margin)
    if aoi is not None:
        stages["aoi"] = np.all((samples >= aoi[0]) & (samples <= aoi[1]), axis=1)
    out["roof_share"] = {k: round(float(v.mean()), 4) for k, v in stages.items()}
    out["per_plane"] = {int(p): {k: round(float(v[sample_plane == p].mean()), 3) for k, v in stages.items()}
                        for p in np.unique(sample_plane)}
    out["per_view"] = per_view
    out["per_pair"] = per_pair
    out["seconds"] = round(time.perf_counter() - t0, 1)
    print(json.dumps({k: out[k] for k in ("roof_share", "per_plane")}, indent=1))
    #: views seeing less roof than this share of their pixels are not listed
    worst = sorted((r for r in per_view if r["roof_px"] >= 0.02 * views[0].camera.width * views[0].camera.height),
                   key=lambda r: r.get("filtered", 1))[:12]
    for r in worst:
        print(r)
    if per_pair:
        clipped = [p for p in per_pair if p["wanted_disparities"] and p["num_disparities"] and p["wanted_disparities"] > p["num_disparities"]]
        print(f"pairs: {len(per_pair)}, downscaled to fit num_disparities: {len(clipped)}, "
              f"unrectified: {sum(p['num_disparities'] is None for p in per_pair)}")
        for p in sorted(per_pair, key=lambda p: p["roof_good"])[:15]:
            print(p)
    if args.output:
        Path(args.output).write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
