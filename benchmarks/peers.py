"""rooftops against peer plane detectors, on the same meshes in one run (issue 15).

Methods (every one gets the mesh's vertices and faces; the peers see each face
as a point: its centroid with its face normal):

- ``rooftops``: :func:`rooftops.segment.pipeline.segment_mesh` with the defaults;
- ``rooftops_thesis``: the same with :data:`THESIS_OVERRIDES` (the thesis's rules
  without this project's additions);
- ``cgal_rg``: CGAL region growing on the point set (PyPI ``cgal``,
  ``CGAL.CGAL_Shape_detection.region_growing``);
- ``cgal_ransac``: CGAL efficient RANSAC, planes only (``efficient_RANSAC``);
- ``o3d_ransac``: Open3D ``PointCloud.segment_plane`` repeated on the points
  left over, each plane's inliers split into connected components by mesh face
  adjacency;
- ``o3d_patches``: Open3D ``PointCloud.detect_planar_patches``; each point goes
  to the nearest patch whose oriented box holds it, then split the same way.

The peers find all planes (walls and ground too); rooftops finds roof planes
only.  Every peer's segments pass the same physical roof filter before scoring
(:func:`roof_filter`): a segment is a roof-plane candidate when its area-weighted
mean normal is at most 80 deg from +z and its area is at least 1 m²; by
default (``--peer-ground-rule``) a candidate that is the ground (at most 10 deg
from horizontal, lowest point within 1 m of the mesh's lowest point: rooftops'
own ground rule) is dropped too, since every mesh has a ground apron that no
truth counts as a roof; ``--no-peer-ground-rule`` gives the bare filter.

Each peer's parameters are swept (:data:`SWEEPS`; distances in multiples of the
mesh's median edge length, so one setting serves every density) on a tuning
subset disjoint from the scored meshes (archetypes with seed 1, real buildings
not taken by ``--every``); the setting of the best mean quality
TP/(TP+FN+FP) over it is applied to every scored mesh.  Random steps are seeded
(meshes and noise by their seeds, Open3D by ``o3d.utility.random.seed(0)``)
except CGAL's efficient RANSAC: the bindings take no seed and CGAL's default
generator differs from run to run, so its figures vary a little between runs.

Data groups: ``synthetic`` (every archetype of :mod:`rooftops.synth.buildings`,
seed 0, clean and with 0.5 % and 1 % vertex noise), ``real`` (the LoD2 buildings
of ``benchmarks/real_roofs.py``'s ``SOURCES``, meshed by
:func:`rooftops.synth.citymodel.labelled_mesh` at 25 cm with 3 cm Gaussian
vertex noise), ``density`` (a few real buildings and archetypes at edges
0.05-0.4 m and noise 1-3 cm) and ``scaling`` (the mansard at 50k faces up to
``--max-scaling-faces``, 0.5 % noise).  Scores: :func:`rooftops.evaluate.metrics.plane_scores`
with the :class:`rooftops.config.EvaluateConfig` defaults, on the clean
geometry's face areas; planes pooled over a group's meshes.

Time: wall seconds of one call from (vertices, faces) to per-face labels (the
peers' point-set construction included: the CGAL bindings take no arrays, so
the points go through a binary PLY in a temporary folder; the roof filter and
the scoring are not timed).  Every worker runs one call at a time on one
thread (``OMP_NUM_THREADS=1``, ``NUMBA_NUM_THREADS=1`` and the like; Open3D is told the same), so
``--jobs 2`` runs two meshes side by side.  ``ratio`` is a call's seconds over
rooftops' default seconds on the same mesh in the same worker.

Peak memory: before each call the worker resets its peak RSS (``echo 5 >
/proc/self/clear_refs``, Linux >= 4.0) and reads VmRSS; after the call it reads
VmHWM, the peak resident set size during the call.  ``peak_mib`` is that peak
less the RSS before the call (the memory the call needed, its input copies
included); ``peak_abs_mib`` the whole process's peak.

    .venv/bin/python benchmarks/peers.py [--quick] [--out benchmarks/results] [--jobs 2]
        [--every 4] [--max-scaling-faces 2000000] [--no-peer-ground-rule]

Writes ``peers.md`` (tables per data group and method, the chosen parameters,
date and command line), ``peers.json`` (every record), ``peers_scaling.png``
(seconds and peak memory against faces) and ``peers_density.png`` (quality
against edge length).  ``--quick`` (two small archetypes clean and noisy, three
real buildings at 25 cm, a tiny sweep, scaling 50k-200k) takes about a minute
on 2 cores and writes the same files.  Progress: one line per mesh and method on stderr.
"""

from __future__ import annotations

import argparse
import ctypes
import datetime
import gc
import importlib.util
import itertools
import json
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_context
from pathlib import Path

THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS")
for _var in THREAD_VARS:  # one thread per call, before numpy and Open3D load (workers inherit it)
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("real_roofs", HERE / "real_roofs.py")
real_roofs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(real_roofs)
SOURCES, SMALL_PLANE, ratio = real_roofs.SOURCES, real_roofs.SMALL_PLANE, real_roofs.ratio

ROOF_MAX_TILT_DEG = 80.0  # the peers' roof filter: tilt of the area-weighted mean normal from +z
ROOF_MIN_AREA = 1.0  # m², and area
GROUND_MAX_TILT_DEG = 10.0  # ground rule (rooftops' roof.ground_max_tilt_deg)
GROUND_MAX_HEIGHT = 1.0  # m, lowest point within this of the mesh's lowest point (roof.ground_max_height)
MIN_SEGMENT_AREA = 0.5  # m²: the peers' smallest segment, as a point count (area / median face area)
REAL_EDGE = 0.25  # m, the real group's mesh edge
REAL_NOISE = 0.03  # m, Gaussian vertex noise of real buildings
SYNTH_NOISES = (0.0, 0.005, 0.01)  # relative to the building size (building_mesh's noise)
SYNTH_FACES = 20_000
DENSITY_EDGES = (0.05, 0.1, 0.2, 0.4)
DENSITY_NOISES = (0.01, 0.02, 0.03)
DENSITY_ARCHETYPES = ("gable",)
DENSITY_PARAMS = {"L": 10.0, "W": 7.0, "H": 5.0, "margin": 1.5}  # a small gable: about 200k faces at 5 cm
DENSITY_MAX_FACES = 150_000
SCALING_ARCHETYPE, SCALING_NOISE = "mansard", 0.005
SCALING_FACES = (50_000, 100_000, 200_000, 500_000, 1_000_000, 2_000_000, 5_000_000)
QUICK_SCALING_FACES = 100_000
SCALING_METHODS = ("rooftops", "cgal_rg", "cgal_ransac")
QUICK_SCALING_METHODS = ("rooftops", "cgal_rg")
THESIS_MAX_FACES = 100_000  # rooftops_thesis runs on meshes of at most this many faces (unfiltered noisy meshes merge for minutes)
METHODS = ("rooftops", "rooftops_thesis", "cgal_rg", "cgal_ransac", "o3d_ransac", "o3d_patches")
PEERS = METHODS[2:]

#: rooftops with the thesis's rules alone ("--set" keys of the segment section);
#: "{small_area}" is filled in per mesh
THESIS_OVERRIDES = {
    # a triangle joins a region by the thesis's curvature-class rule alone, no normal-angle limit
    "grow.max_normal_angle_deg": 0,
    # the thesis's S_ij reference area: 1 % of the mesh's area (filled in per mesh)
    "merge.small_area": "{small_area}",
    # no planarity guard on merges (this project's addition against careless merges)
    "merge.guard": False,
    # no splitting of off-plane faces from a merged region (added in issue 14)
    "merge.split_sigmas": 0,
    # no normal filtering of noisy meshes (the thesis segments the normals as they are)
    "denoise.mode": "off",
}

#: each peer's parameter grid; ``*_f`` are multiples of the median edge length
SWEEPS = {
    "cgal_rg": {"epsilon_f": [0.5, 1.0, 2.0], "cluster_epsilon_f": [3.0], "normal_threshold": [0.7, 0.85, 0.95]},
    "cgal_ransac": {"epsilon_f": [0.5, 1.0, 2.0], "cluster_epsilon_f": [3.0], "normal_threshold": [0.7, 0.9]},
    "o3d_ransac": {"distance_f": [0.5, 1.0, 2.0], "iterations": [1000]},
    "o3d_patches": {"normal_variance_threshold_deg": [30.0, 60.0], "coplanarity_deg": [75.0, 85.0], "knn": [30]},
}
QUICK_SWEEPS = {
    "cgal_rg": {"epsilon_f": [0.5, 1.0], "cluster_epsilon_f": [3.0], "normal_threshold": [0.85]},
    "cgal_ransac": {"epsilon_f": [0.5, 1.0], "cluster_epsilon_f": [3.0], "normal_threshold": [0.9]},
    "o3d_ransac": {"distance_f": [0.5, 1.0], "iterations": [500]},
    "o3d_patches": {"normal_variance_threshold_deg": [60.0], "coplanarity_deg": [75.0, 85.0], "knn": [30]},
}


def grid(sweep: dict) -> list[dict]:
    keys = list(sweep)
    return [dict(zip(keys, values)) for values in itertools.product(*(sweep[k] for k in keys))]


def log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


# --- meshes ---------------------------------------------------------------------------------------

def archetype_mesh(archetype: str, target_faces: int, seed: int, noise_rel: float = 0.0, noise_m: float = 0.0,
                   params: dict | None = None):
    """(clean vertices, noisy vertices, faces, true plane per face, name) of an archetype.

    ``noise_rel`` is :func:`building_mesh`'s relative noise (the same draw: seed + 7919);
    ``noise_m`` an absolute one (metres) drawn from ``default_rng(seed)``.
    """
    from rooftops.synth.buildings import building_mesh

    b = building_mesh(archetype, target_faces=target_faces, seed=seed, noise=0.0, **(params or {}))
    v = b.vertices
    if noise_rel:
        v = v + np.random.default_rng(seed + 7919).normal(scale=noise_rel * b.size, size=v.shape)
    if noise_m:
        v = v + np.random.default_rng(seed).normal(scale=noise_m, size=v.shape)
    return b.vertices, v, b.faces, b.plane


def faces_for_edge(archetype: str, edge: float, params: dict | None = None) -> int:
    """target_faces that gives an archetype a median edge near ``edge`` (m)."""
    from rooftops.core.mesh import median_edge_length
    from rooftops.synth.buildings import building_mesh

    t0 = 20_000
    b = building_mesh(archetype, target_faces=t0, seed=0, **(params or {}))
    return int(t0 * (median_edge_length(b.vertices, b.faces) / edge) ** 2)


def build_mesh(spec: dict):
    """Mesh of a task's spec: (clean vertices, vertices, faces, plane) or a skip reason (str)."""
    if spec["kind"] == "archetype":
        return archetype_mesh(spec["archetype"], spec["target_faces"], spec["seed"], spec.get("noise_rel", 0.0),
                              spec.get("noise_m", 0.0), spec.get("params"))
    from rooftops.synth.citymodel import BuildingSkipped, labelled_mesh

    try:
        b = labelled_mesh(spec["building"], edge=spec["edge"], noise=0.0, seed=spec["seed"],
                          max_faces=spec["max_faces"])
    except BuildingSkipped as exc:
        return str(exc)
    rng = np.random.default_rng(spec["seed"])
    v = b.vertices + rng.normal(scale=spec["noise_m"], size=b.vertices.shape)
    return b.vertices, v, b.faces, b.plane


# --- measurement ----------------------------------------------------------------------------------

def _status_kib(field: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1])
    return 0


def _release() -> None:
    """Collect garbage and give the allocator's free pages back, so that VmRSS is the live memory."""
    gc.collect()
    try:
        ctypes.CDLL("libc.so.6").malloc_trim(0)
    except (OSError, AttributeError):
        pass


def measured(fn, *args):
    """(result, seconds, peak MiB above the RSS before, whole-process peak MiB) of fn(*args)."""
    _release()
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        pass
    before = _status_kib("VmRSS")
    t = time.perf_counter()
    out = fn(*args)
    dt = time.perf_counter() - t
    peak = _status_kib("VmHWM")
    return out, dt, max(peak - before, 0) / 1024, peak / 1024


# --- methods --------------------------------------------------------------------------------------

def _face_points(vertices, faces):
    from rooftops.core.topology import face_normals

    normals, area = face_normals(vertices, faces)
    return vertices[faces].mean(axis=1), normals, area


def _scale(vertices, faces):
    """(median edge length, smallest segment as a point count)."""
    from rooftops.core.mesh import median_edge_length
    from rooftops.core.topology import face_normals

    _, area = face_normals(vertices, faces)
    return median_edge_length(vertices, faces), max(10, int(np.ceil(MIN_SEGMENT_AREA / np.median(area))))


def split_components(label: np.ndarray, faces: np.ndarray, min_faces: int = 1) -> np.ndarray:
    """Split every label >= 0 into connected components across manifold mesh edges; smaller than min_faces: -1."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components

    from rooftops.core.topology import topology

    ef = topology(faces).edge_faces
    ef = ef[ef[:, 0] >= 0]
    same = (label[ef[:, 0]] == label[ef[:, 1]]) & (label[ef[:, 0]] >= 0)
    m = len(label)
    g = sp.coo_matrix((np.ones(int(same.sum())), (ef[same, 0], ef[same, 1])), shape=(m, m))
    _, comp = connected_components(g, directed=False)
    comp = np.where(label >= 0, comp, -1)
    out = np.full(m, -1, dtype=np.int64)
    on = comp >= 0
    ids, inv, counts = np.unique(comp[on], return_inverse=True, return_counts=True)
    keep = counts >= min_faces
    new_id = np.where(keep, np.cumsum(keep) - 1, -1)
    out[on] = new_id[inv]
    return out


def _write_ply(path: str, points: np.ndarray, normals: np.ndarray) -> None:
    rec = np.empty(len(points), dtype=[(k, "<f8") for k in ("x", "y", "z", "nx", "ny", "nz")])
    for i, k in enumerate("xyz"):
        rec[k] = points[:, i]
        rec["n" + k] = normals[:, i]
    head = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(points)}\n"
            + "".join(f"property double {k}\n" for k in rec.dtype.names) + "end_header\n")
    with open(path, "wb") as f:
        f.write(head.encode())
        f.write(rec.tobytes())


def run_cgal(vertices, faces, params, ransac: bool) -> np.ndarray:
    from CGAL.CGAL_Point_set_3 import Point_set_3
    from CGAL.CGAL_Shape_detection import efficient_RANSAC, region_growing

    edge, min_points = _scale(vertices, faces)
    pts, normals, _ = _face_points(vertices, faces)
    with tempfile.TemporaryDirectory() as tmp:
        path = os.path.join(tmp, "points.ply")
        _write_ply(path, pts, normals)
        ps = Point_set_3()
        ps.read(path)
    if ps.size() != len(faces):
        raise RuntimeError(f"CGAL read {ps.size()} of {len(faces)} points")
    labels = ps.add_int_map("plane_index")
    kw = dict(min_points=min_points, epsilon=params["epsilon_f"] * edge,
              cluster_epsilon=params["cluster_epsilon_f"] * edge)
    if ransac:
        efficient_RANSAC(ps, labels, normal_threshold=params["normal_threshold"], probability=0.01, **kw)
    else:
        region_growing(ps, labels, normal_treshold=params["normal_threshold"], k=0, **kw)
    # the detection permutes the point set's index order (RANSAC does): put labels back by index
    order = np.fromiter(ps.indices(), dtype=np.int64, count=ps.size())
    out = np.empty(len(order), dtype=np.int64)
    out[order] = np.fromiter(ps.range(labels), dtype=np.int64, count=ps.size())
    return out


def _o3d_cloud(vertices, faces):
    import open3d as o3d

    pts, normals, _ = _face_points(vertices, faces)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    pcd.normals = o3d.utility.Vector3dVector(normals)
    return pcd, pts


def run_o3d_ransac(vertices, faces, params, max_planes: int = 200) -> np.ndarray:
    import open3d as o3d

    o3d.utility.random.seed(0)
    edge, min_points = _scale(vertices, faces)
    pcd, _ = _o3d_cloud(vertices, faces)
    label = np.full(len(faces), -1, dtype=np.int64)
    left = np.arange(len(faces))
    for k in range(max_planes):
        if len(left) < max(min_points, 3):
            break
        sub = pcd.select_by_index(left.tolist()) if k else pcd
        _, inliers = sub.segment_plane(distance_threshold=params["distance_f"] * edge, ransac_n=3,
                                       num_iterations=params["iterations"])
        inliers = np.asarray(inliers, dtype=np.int64)
        if len(inliers) < min_points:
            break
        label[left[inliers]] = k
        keep = np.ones(len(left), bool)
        keep[inliers] = False
        left = left[keep]
    return split_components(label, faces, min_points)


def run_o3d_patches(vertices, faces, params) -> np.ndarray:
    import open3d as o3d

    o3d.utility.random.seed(0)
    edge, min_points = _scale(vertices, faces)
    pcd, pts = _o3d_cloud(vertices, faces)
    boxes = pcd.detect_planar_patches(normal_variance_threshold_deg=params["normal_variance_threshold_deg"],
                                      coplanarity_deg=params["coplanarity_deg"], outlier_ratio=0.75,
                                      min_plane_edge_length=0.0, min_num_points=0,
                                      search_param=o3d.geometry.KDTreeSearchParamKNN(knn=params["knn"]))
    label = np.full(len(pts), -1, dtype=np.int64)
    best = np.full(len(pts), np.inf)
    for i, box in enumerate(boxes):
        r, c, half = np.asarray(box.R), np.asarray(box.center), np.asarray(box.extent) / 2 + edge
        local = (pts - c) @ r
        inside = np.all(np.abs(local) <= half, axis=1)
        thin = int(np.argmin(box.extent))
        d = np.abs(local[:, thin])
        take = inside & (d < best)
        label[take], best[take] = i, d[take]
    return split_components(label, faces, min_points)


def run_rooftops(vertices, faces, overrides: list[str]) -> np.ndarray:
    from rooftops.config import load_config
    from rooftops.segment.pipeline import segment_mesh

    return np.asarray(segment_mesh(vertices, faces, load_config(overrides=overrides)).roof_plane)


def thesis_overrides(vertices, faces) -> list[str]:
    from rooftops.core.topology import face_normals

    small = f"{0.01 * float(face_normals(vertices, faces)[1].sum()):.6g}"
    # strings are quoted (YAML reads a bare off as False), the placeholder becomes a number
    return [f"{k}={small if v == '{small_area}' else repr(v) if isinstance(v, str) else str(v).lower()}"
            for k, v in THESIS_OVERRIDES.items()]


def call(method: str, vertices, faces, params):
    if method == "rooftops":
        return run_rooftops(vertices, faces, [])
    if method == "rooftops_thesis":
        return run_rooftops(vertices, faces, thesis_overrides(vertices, faces))
    if method in ("cgal_rg", "cgal_ransac"):
        return run_cgal(vertices, faces, params, ransac=method == "cgal_ransac")
    if method == "o3d_ransac":
        return run_o3d_ransac(vertices, faces, params)
    if method == "o3d_patches":
        return run_o3d_patches(vertices, faces, params)
    raise ValueError(method)


# --- roof filter and scores -----------------------------------------------------------------------

def roof_filter(label: np.ndarray, vertices, faces, ground_rule: bool = True) -> np.ndarray:
    """Per-face roof-plane ids of a peer's segments: -1 for every face of a segment that is no roof candidate."""
    from rooftops.core.topology import face_normals

    on = label >= 0
    out = np.full(len(label), -1, dtype=np.int64)
    if not on.any():
        return out
    ids, inv = np.unique(label[on], return_inverse=True)
    normals, area = face_normals(vertices, faces)
    k = len(ids)
    acc = np.zeros((k, 3))
    np.add.at(acc, inv, normals[on] * area[on, None])
    seg_area = np.bincount(inv, weights=area[on], minlength=k)
    length = np.linalg.norm(acc, axis=1)
    cos_tilt = np.divide(acc[:, 2], length, out=np.zeros(k), where=length > 0)
    tilt = np.degrees(np.arccos(np.clip(cos_tilt, -1, 1)))
    roof = (tilt <= ROOF_MAX_TILT_DEG) & (seg_area >= ROOF_MIN_AREA)
    if ground_rule:
        low = np.full(k, np.inf)
        np.minimum.at(low, inv, vertices[faces[on]][:, :, 2].min(axis=1))
        ground = (tilt <= GROUND_MAX_TILT_DEG) & (low <= vertices[:, 2].min() + GROUND_MAX_HEIGHT)
        roof &= ~ground
    new_id = np.where(roof, np.cumsum(roof) - 1, -1)
    out[on] = new_id[inv]
    return out


def score(truth, pred, clean_vertices, faces) -> dict:
    from rooftops.config import EvaluateConfig
    from rooftops.core.topology import face_normals
    from rooftops.evaluate.labels import plane_normals
    from rooftops.evaluate.metrics import plane_scores

    _, area = face_normals(clean_vertices, faces)
    ev = EvaluateConfig()
    s = plane_scores(truth, pred, area, overlap=ev.overlap, relation=ev.relation, large_plane_area=ev.large_plane_area,
                     truth_normals=plane_normals(clean_vertices, faces, truth),
                     pred_normals=plane_normals(clean_vertices, faces, pred))
    angles = [e["angle_deg"] for e in s["normal_errors"]]
    return {
        "n_truth": s["n_truth"], "n_pred": s["n_pred"], "tp": s["tp"], "quality": s["quality"],
        "large": {k: s["large"][k] for k in ("n_truth", "n_pred", "tp_truth", "tp_pred")},
        "count_true": int(sum(p["area"] >= SMALL_PLANE for p in s["truth_planes"])),
        "count_found": int(sum(p["area"] >= SMALL_PLANE for p in s["pred_planes"])),
        "normal_error_sum": float(sum(angles)), "normal_error_n": len(angles),
    }


_WARM: set = set()


def warm_up(runs) -> None:
    """Run each method once, untimed, on a tiny mesh: imports and first-call costs stay out of the timings."""
    for method, params in runs:
        if method not in _WARM:
            _, v, f, _ = archetype_mesh("gable", 2000, 0, 0.002)
            call(method, v, f, params)
            _WARM.add(method)


def run_mesh(task: dict) -> dict:
    """Build one mesh and run every (method, params) of the task on it, one at a time: a JSON-able record."""
    try:
        from threadpoolctl import threadpool_limits

        threadpool_limits(1)
    except ImportError:
        pass
    warm_up(task["runs"])
    spec = task["spec"]
    built = build_mesh(spec)
    head = {k: v for k, v in spec.items() if k != "building"}
    if isinstance(built, str):
        log(f"  {spec['group']:9s} {spec['name'][:40]:40s} skipped: {built[:60]}")
        return {**head, "skipped": built}
    clean, v, f, truth = built
    from rooftops.core.mesh import median_edge_length

    rec = {**head, "faces": int(len(f)), "edge": median_edge_length(clean, f), "runs": []}
    for method, params in task["runs"]:
        if method == "rooftops_thesis" and len(f) > THESIS_MAX_FACES:
            rec["runs"].append({"method": method, "params": params, "skipped": f"over {THESIS_MAX_FACES} faces"})
            continue
        try:
            raw, dt, peak, peak_abs = measured(call, method, v, f, params)
        except Exception as exc:  # a peer failing on a mesh is a result, not a crash
            log(f"  {spec['group']:9s} {spec['name'][:40]:40s} {method:16s} FAILED {exc!r}")
            rec["runs"].append({"method": method, "params": params, "error": repr(exc)})
            continue
        pred = raw if method.startswith("rooftops") else roof_filter(raw, v, f, task["ground_rule"])
        s = score(truth, pred, clean, f)
        rec["runs"].append({"method": method, "params": params, "seconds": dt, "peak_mib": peak,
                            "peak_abs_mib": peak_abs, **s})
        log(f"  {spec['group']:9s} {spec['name'][:40]:40s} {len(f):8d} f {method:16s} {dt:7.2f} s"
            f" {peak:7.0f} MiB  true {s['n_truth']:3d} found {s['n_pred']:3d} TP {s['tp']:3d}")
    base = {r["method"]: r for r in rec["runs"] if r.get("params") == {} and "seconds" in r}
    if "rooftops" in base:
        for r in rec["runs"]:
            if "seconds" in r:
                r["ratio"] = r["seconds"] / base["rooftops"]["seconds"]
    return rec


# --- tasks ----------------------------------------------------------------------------------------

def real_buildings(every: int, offset: int = 0, sources=None) -> list[tuple[str, object]]:
    from rooftops.synth.citymodel import read_city_buildings

    out = []
    for source in sources or SOURCES:
        found = [b for path in SOURCES[source] for b in read_city_buildings(path)]
        out += [(source, b) for b in found[offset::every]]
    return out


def real_spec(group, source, b, edge, noise, seed, max_faces) -> dict:
    return {"group": group, "kind": "real", "source": source, "name": f"{source}/{b.name.rsplit('.', 1)[-1]}/{edge:g}m/{noise:g}m",
            "building": b, "edge_target": edge, "edge": edge, "noise_m": noise, "seed": seed, "max_faces": max_faces}


def arch_spec(group, archetype, target_faces, seed, noise_rel=0.0, noise_m=0.0, edge_target=None, params=None) -> dict:
    noise = f"{noise_rel:g}rel" if noise_rel else f"{noise_m:g}m"
    return {"group": group, "kind": "archetype", "archetype": archetype, "target_faces": int(target_faces),
            "seed": seed, "noise_rel": noise_rel, "noise_m": noise_m, "edge_target": edge_target, "params": params,
            "name": f"{archetype}/{noise}/" + (f"{edge_target:g}m" if edge_target else f"{target_faces // 1000}k")}


def density_archetypes(edges, noises) -> list[dict]:
    return [arch_spec("density", a, faces_for_edge(a, e, DENSITY_PARAMS), 0, noise_m=n, edge_target=e,
                      params=DENSITY_PARAMS) for a in DENSITY_ARCHETYPES for e in edges for n in noises]


def by_faces(buildings, edge, limit):
    """Buildings whose expected mesh at ``edge`` is at most ``limit`` faces, smallest first."""
    from rooftops.synth.citymodel import estimate_faces

    est = [(estimate_faces(b.polygons, edge), s, b) for s, b in buildings]
    return [(s, b) for n, s, b in sorted(est, key=lambda t: t[0]) if n <= limit]


def plan(args) -> tuple[list[dict], list[dict], dict]:
    """(tuning specs, scored specs, the sweeps)."""
    sweeps = QUICK_SWEEPS if args.quick else SWEEPS
    have_data = all(p.exists() for paths in SOURCES.values() for p in paths) and any(SOURCES.values())
    if not have_data:
        log(f"no real buildings: {real_roofs.DATA} missing; synthetic groups only")
    if args.quick:
        tuning = [arch_spec("tuning", "gable", 10_000, 1, 0.005)]
        scored = [arch_spec("synthetic", a, 10_000, 0, n) for a, n in (("gable", 0.0), ("gable", 0.005), ("mansard", 0.0))]
        if have_data:
            bag = real_buildings(1, sources=["3dbag"])
            small = by_faces(bag, REAL_EDGE, 8_000)  # the largest buildings under 8k faces at 25 cm
            tuning += [real_spec("tuning", s, b, REAL_EDGE, REAL_NOISE, 0, 60_000) for s, b in small[-4:-3]]
            scored += [real_spec("real", s, b, REAL_EDGE, REAL_NOISE, 0, 60_000) for s, b in small[-3:]]
            scored += [real_spec("density", s, b, 0.4, 0.03, 0, 60_000) for s, b in small[-1:]]
        scored += density_archetypes((0.4,), (0.01, 0.03))
        sizes = [n for n in SCALING_FACES if n <= min(args.max_scaling_faces, QUICK_SCALING_FACES)]
    else:
        from rooftops.synth.buildings import ARCHETYPES

        tuning = [arch_spec("tuning", a, SYNTH_FACES, 1, n) for a in ("gable", "dormer", "complex")
                  for n in (0.0, 0.005)]
        scored = [arch_spec("synthetic", a, SYNTH_FACES, 0, n) for a in ARCHETYPES for n in SYNTH_NOISES]
        if have_data:
            every = max(args.every, 2)
            tuning += [real_spec("tuning", s, b, REAL_EDGE, REAL_NOISE, 0, args.max_faces)
                       for s, b in real_buildings(every * 6, offset=1, sources=["3dbag", "fuerth"])]
            scored += [real_spec("real", s, b, REAL_EDGE, REAL_NOISE, 0, args.max_faces)
                       for s, b in real_buildings(args.every)]
            dens = by_faces(real_buildings(1, sources=["3dbag"]), 0.05, DENSITY_MAX_FACES)
            pick = dens[len(dens) // 2:len(dens) // 2 + 1]  # a middling 3D BAG building
            scored += [real_spec("density", s, b, e, n, 0, DENSITY_MAX_FACES) for s, b in pick
                       for e in DENSITY_EDGES for n in DENSITY_NOISES]
        scored += [s for s in density_archetypes(DENSITY_EDGES, DENSITY_NOISES) if s["target_faces"] <= DENSITY_MAX_FACES]
        sizes = [n for n in SCALING_FACES if n <= args.max_scaling_faces]
    # --quick: a clean mansard (rooftops' normal filtering alone takes ~70 s at 200k faces with 0.5 % noise)
    scored += [arch_spec("scaling", SCALING_ARCHETYPE, n, 0, 0.0 if args.quick else SCALING_NOISE) for n in sizes]
    return tuning, scored, sweeps


def run_all(tasks: list[dict], jobs: int, done=None) -> list[dict]:
    """Records of the tasks, in their order; ``done(records so far)`` after each one finishes."""
    from rooftops.core.heap import keep_freed_memory

    out = [None] * len(tasks)
    if jobs <= 1:
        keep_freed_memory()  # as ``rooftops segment`` does; every method's runs share the setting
        for i, t in enumerate(tasks):
            out[i] = run_mesh(t)
            if done:
                done([r for r in out if r is not None])
        return out
    # biggest first, so that the last task is not the longest
    order = sorted(range(len(tasks)), key=lambda i: -tasks[i]["cost"])
    with ProcessPoolExecutor(jobs, mp_context=get_context("spawn"), initializer=keep_freed_memory) as pool:
        futures = {pool.submit(run_mesh, tasks[i]): i for i in order}
        for fut in as_completed(futures):
            out[futures[fut]] = fut.result()
            if done:
                done([r for r in out if r is not None])
    return out


def cost(spec: dict) -> float:
    if spec["kind"] == "archetype":
        return spec["target_faces"]
    from rooftops.synth.citymodel import estimate_faces

    return estimate_faces(spec["building"].polygons, spec["edge"])


# --- summaries ------------------------------------------------------------------------------------

def summarise(runs: list[dict]) -> dict:
    """Pooled scores of one method's runs over a group's meshes."""
    runs = [r for r in runs if "seconds" in r]
    if not runs:
        return {"meshes": 0}

    def tot(key, sub=None):
        return sum((r[sub] if sub else r)[key] for r in runs)

    tp, nt, npd = tot("tp"), tot("n_truth"), tot("n_pred")
    ratios = [r["ratio"] for r in runs if "ratio" in r]
    secs, faces = tot("seconds"), tot("faces")
    nerr = tot("normal_error_n")
    return {
        "meshes": len(runs), "planes_true": nt, "planes_found": npd, "tp": tp,
        "completeness": ratio(tp, nt), "correctness": ratio(tp, npd), "quality": ratio(tp, nt + npd - tp),
        "large_completeness": ratio(tot("tp_truth", "large"), tot("n_truth", "large")),
        "large_correctness": ratio(tot("tp_pred", "large"), tot("n_pred", "large")),
        "exact_count_share": ratio(sum(r["count_true"] == r["count_found"] for r in runs), len(runs)),
        "normal_error_mean_deg": tot("normal_error_sum") / nerr if nerr else None,
        "seconds": secs, "seconds_median": float(np.median([r["seconds"] for r in runs])),
        "faces_per_s": faces / secs if secs else None,
        "peak_mib_max": max(r["peak_mib"] for r in runs), "peak_abs_mib_max": max(r["peak_abs_mib"] for r in runs),
        "ratio_median": float(np.median(ratios)) if ratios else None,
        "ratio_geomean": float(np.exp(np.mean(np.log(ratios)))) if ratios else None,
    }


def flat_runs(records: list[dict]) -> list[dict]:
    """One dict per (mesh, run) with the mesh's fields."""
    out = []
    for rec in records:
        for r in rec.get("runs", []):
            out.append({**{k: v for k, v in rec.items() if k != "runs"}, **r})
    return out


def choose(tuning_records: list[dict], sweeps: dict) -> tuple[dict, dict]:
    """Best parameters per peer by mean per-mesh quality over the tuning meshes; and the whole table."""
    runs = flat_runs(tuning_records)
    best, table = {}, {}
    for method in PEERS:
        rows = []
        for params in grid(sweeps[method]):
            q = [r["quality"] for r in runs if r["method"] == method and r["params"] == params and "quality" in r]
            rows.append({"params": params, "mean_quality": float(np.mean(q)) if q else -1.0, "meshes": len(q)})
        table[method] = rows
        best[method] = max(rows, key=lambda r: r["mean_quality"])["params"]
    return best, table


def fmt(x, spec=".3f"):
    return "—" if x is None else format(x, spec)


def write_md(path: Path, summary: dict, best: dict, table: dict, args, wall: float, records: list[dict],
             partial: str | None = None) -> None:
    L = ["# rooftops against peer plane detectors (`benchmarks/peers.py`)", "",
         *([f"**Partial: {partial} so far.**", ""] if partial else []),
         f"Run {datetime.datetime.now(datetime.timezone.utc):%Y-%m-%d %H:%M} UTC, {os.cpu_count()} cores, "
         f"{wall:.0f} s wall, `--jobs {args.jobs}`.", "",
         "Command: `" + " ".join([Path(sys.executable).name, *sys.argv]) + "`", "",
         "Peers find every plane; before scoring their segments pass the same physical roof filter: a segment is "
         f"a roof-plane candidate when its area-weighted mean normal is at most {ROOF_MAX_TILT_DEG:g}° from +z and "
         f"its area is at least {ROOF_MIN_AREA:g} m²"
         + (f"; and a candidate that is the ground (at most {GROUND_MAX_TILT_DEG:g}° from horizontal, its lowest "
            f"point within {GROUND_MAX_HEIGHT:g} m of the mesh's lowest) is dropped" if args.peer_ground_rule
            else "; no ground rule (`--no-peer-ground-rule`): the ground apron counts as a roof candidate")
         + ".  rooftops' `.roof_plane` is scored as it is.", "",
         "Scores: `plane_scores` at 50 % mutual overlap (EvaluateConfig defaults), planes pooled over a group's "
         "meshes: C completeness, R correctness, Q quality TP/(TP+FN+FP); > 10 m² C / R; exact: share of meshes "
         f"whose count of planes ≥ {SMALL_PLANE:g} m² is right; normal error: mean angle of matched planes; "
         "seconds: sum over the group; faces/s: faces / seconds; peak: largest peak RSS of one call above the RSS "
         "before it (`/proc/self/clear_refs` + VmHWM); ratio: median over meshes of the call's seconds / "
         "rooftops' default seconds on the same mesh in the same worker, one thread each.", ""]
    for group, per in summary.items():
        L += [f"## {group}", "",
              "| method | meshes | true | found | TP | C | R | Q | >10 m² C | >10 m² R | exact | normal err ° | s | faces/s | peak MiB | ratio |",
              "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|"]
        for method, s in per.items():
            if not s.get("meshes"):
                continue
            L.append(f"| {method} | {s['meshes']} | {s['planes_true']} | {s['planes_found']} | {s['tp']} | "
                     f"{fmt(s['completeness'])} | {fmt(s['correctness'])} | {fmt(s['quality'])} | "
                     f"{fmt(s['large_completeness'])} | {fmt(s['large_correctness'])} | {fmt(s['exact_count_share'], '.0%')} | "
                     f"{fmt(s['normal_error_mean_deg'], '.2f')} | {s['seconds']:.1f} | {fmt(s['faces_per_s'], ',.0f')} | "
                     f"{s['peak_mib_max']:.0f} | {fmt(s['ratio_median'], '.2f')} |")
        L.append("")
    L += ["## Parameters", "", "Peers: swept on the tuning meshes "
          f"({', '.join(r['name'] for r in records if r.get('group') == 'tuning')}); "
          "`*_f` are multiples of the mesh's median edge length; smallest segment "
          f"{MIN_SEGMENT_AREA:g} m² as a point count (min_points).  Best by mean quality:", ""]
    for method in PEERS:
        L.append(f"- **{method}**: `{json.dumps(best[method])}`; sweep: "
                 + ", ".join(f"{json.dumps(r['params'])} → {r['mean_quality']:.3f}" for r in table[method]))
    L += ["", "rooftops: defaults.  rooftops_thesis: `" + " ".join(f"{k}={v}" for k, v in THESIS_OVERRIDES.items())
          + "` (`{small_area}`: 1 % of the mesh's area), see `THESIS_OVERRIDES` in `benchmarks/peers.py`; it runs on "
          f"meshes of at most {THESIS_MAX_FACES:,} faces.", ""]
    scaling = [r for r in flat_runs(records) if r.get("group") == "scaling" and "seconds" in r]
    if scaling:
        L += ["## Scaling (per mesh)", "", "| faces | method | s | faces/s | peak MiB | ratio | Q |", "|---:|---|---:|---:|---:|---:|---:|"]
        for r in sorted(scaling, key=lambda r: (r["faces"], r["method"])):
            L.append(f"| {r['faces']:,} | {r['method']} | {r['seconds']:.2f} | {r['faces'] / r['seconds']:,.0f} | "
                     f"{r['peak_mib']:.0f} | {fmt(r.get('ratio'), '.2f')} | {r['quality']:.3f} |")
        L.append("")
    skipped = [r for r in records if "skipped" in r]
    if skipped:
        L += [f"Skipped meshes: {len(skipped)} ({', '.join(r['name'] for r in skipped[:10])}"
              + (", …" if len(skipped) > 10 else "") + ").", ""]
    path.write_text("\n".join(L))


#: one marker and line style per method, so that lines on top of each other stay visible
STYLES = dict(zip(METHODS, ("o-", "s--", "^-", "v-.", "D:", "x--")))


def plots(out: Path, records: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = flat_runs(records)
    sc = [r for r in runs if r.get("group") == "scaling" and "seconds" in r]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for method in dict.fromkeys(r["method"] for r in sc):
        rs = sorted((r for r in sc if r["method"] == method), key=lambda r: r["faces"])
        x = [r["faces"] for r in rs]
        ax[0].loglog(x, [r["seconds"] for r in rs], STYLES[method], label=method)
        ax[1].loglog(x, [max(r["peak_mib"], 1e-1) for r in rs], STYLES[method], label=method)
    noise = sc[0]["noise_rel"] if sc else SCALING_NOISE
    ax[0].set(xlabel="faces", ylabel="seconds", title=f"time, {SCALING_ARCHETYPE} {noise:.1%} noise")
    ax[1].set(xlabel="faces", ylabel="peak MiB above the RSS before the call", title="peak memory")
    for a in ax:
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "peers_scaling.png", dpi=110)
    plt.close(fig)

    de = [r for r in runs if r.get("group") == "density" and "seconds" in r]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4.2))
    for method in dict.fromkeys(r["method"] for r in de):
        edges = sorted({r["edge_target"] for r in de if r["method"] == method})
        for j, key in enumerate(("completeness", "quality")):
            ys = []
            for e in edges:
                rs = [r for r in de if r["method"] == method and r["edge_target"] == e]
                tp, nt, npd = (sum(r[k] for r in rs) for k in ("tp", "n_truth", "n_pred"))
                ys.append(ratio(tp, nt) if key == "completeness" else ratio(tp, nt + npd - tp))
            ax[j].semilogx(edges, ys, STYLES[method], label=method, alpha=0.8, markersize=7 - METHODS.index(method) * 0.6)
    for a, key in zip(ax, ("completeness", "quality")):
        a.set(xlabel="target median edge (m)", ylabel=key, title=f"{key} vs density (noise 1-3 cm pooled)", ylim=(0, 1.02))
        a.grid(True, which="both", alpha=0.3)
        a.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "peers_density.png", dpi=110)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=HERE / "results")
    parser.add_argument("--quick", action="store_true", help="small meshes, tiny sweep, scaling to 200k (about a minute)")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--every", type=int, default=4, help="take every N-th real building of each source")
    parser.add_argument("--max-scaling-faces", type=int, default=5_000_000)
    parser.add_argument("--max-faces", type=int, default=150_000, help="skip real buildings meshed larger than this")
    parser.add_argument("--peer-ground-rule", action=argparse.BooleanOptionalAction, default=True,
                        help="drop the ground from the peers' roof candidates (rooftops' ground rule)")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    tuning, scored, sweeps = plan(args)
    log(f"tuning on {len(tuning)} meshes, then {len(scored)} meshes; {args.jobs} jobs")

    def task(spec, runs):
        return {"spec": spec, "runs": runs, "ground_rule": args.peer_ground_rule, "cost": cost(spec) * len(runs)}

    tun_runs = [(m, p) for m in PEERS for p in grid(sweeps[m])]  # rooftops has no tuning
    tuning_records = run_all([task(s, tun_runs) for s in tuning], args.jobs)
    best, table = choose(tuning_records, sweeps)
    log("best parameters: " + json.dumps(best))
    tasks = []
    for s in scored:
        methods = (QUICK_SCALING_METHODS if args.quick else SCALING_METHODS) if s["group"] == "scaling" else METHODS
        tasks.append(task(s, [(m, {} if m.startswith("rooftops") else best[m]) for m in methods]))

    def write(records: list[dict], final: bool) -> None:
        runs = flat_runs(records)
        summary = {}
        for group in dict.fromkeys(r["group"] for r in records):
            summary[group] = {m: summarise([r for r in runs if r["group"] == group and r["method"] == m
                                            and (group != "tuning" or r["params"] in ({}, best.get(m)))])
                              for m in METHODS}
        wall = time.perf_counter() - t0
        done = sum(r.get("group") != "tuning" for r in records)
        (args.out / "peers.json").write_text(json.dumps({
            "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
            "command": [Path(sys.executable).name, *sys.argv], "wall_seconds": wall, "quick": args.quick,
            "complete": final, "meshes_done": done, "meshes_planned": len(tasks),
            "peer_ground_rule": args.peer_ground_rule, "thesis_overrides": THESIS_OVERRIDES,
            "best_params": best, "sweep": table, "summary": summary, "meshes": records}, indent=1, default=str))
        write_md(args.out / "peers.md", summary, best, table, args, wall, records,
                 None if final else f"{done} of {len(tasks)} meshes")
        if final:
            plots(args.out, records)

    # partial outputs as meshes finish (a long run stopped early still leaves its figures so far)
    scored = run_all(tasks, args.jobs, None if args.quick else lambda rs: write(tuning_records + rs, False))
    write(tuning_records + scored, True)
    log(f"wrote {args.out}/peers.md, peers.json, peers_scaling.png, peers_density.png "
        f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
