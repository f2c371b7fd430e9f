"""The segmentation pipeline: intake -> (denoise) -> sharp features ->
curvature -> vertex classes -> region growing -> merging -> roof planes.

:func:`segment_mesh` is what the CLI, the workflow scripts and the tests
call; each stage is a function of its own module.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from rooftops import config as cfgmod
from rooftops.config import SegmentConfig
from rooftops.core.order import unique_inverse
from rooftops.core.progress import Progress
from rooftops.core.topology import corner_sums, face_centres
from rooftops.roofs.planes import CLASSES, RoofPlanes, find_roof_planes, release_off_plane, segment_planes
from rooftops.segment.s1_intake import Intake, intake
from rooftops.segment.s2_denoise import filter_normals
from rooftops.segment.s3_sharp import enriched_mesh
from rooftops.segment.s4_curvature import curvature_tensor
from rooftops.segment.s5_classify import classify_vertices
from rooftops.segment.s6_grow import grow_regions
from rooftops.segment.s7_merge import merge_regions


def _small_gable(noise: float) -> tuple[np.ndarray, np.ndarray]:
    """A gable roof on its ground, a 12 x 8 m grid of 1,058 faces (noise: Gaussian vertex
    noise in metres, seed 0): the smallest building that runs every stage."""
    x, y = np.meshgrid(np.linspace(-6.0, 6.0, 24), np.linspace(-4.0, 4.0, 24))
    z = np.where((np.abs(x) < 4.0) & (np.abs(y) < 3.0), 5.0 - 0.5 * np.abs(x), 0.0)
    vertices = np.c_[x.ravel(), y.ravel(), z.ravel()]
    vertices += np.random.default_rng(0).normal(scale=noise, size=vertices.shape)
    i = np.arange(24 * 24).reshape(24, 24)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, 1:].ravel(), i[1:, :-1].ravel()
    return vertices, np.r_[np.c_[a, b, c], np.c_[a, c, d]]


def load_kernels() -> float:
    """Load the compiled kernels of every stage once per process (numba's typing
    registries, about 0.3 s at the first kernel, its thread pool at the first parallel
    one, then each kernel from its cache: 0.6-0.8 s in all, whatever the mesh) by
    segmenting a small clean and a small noisy gable; returns the seconds it took.
    ``rooftops segment`` and the speed benchmark call it before they read the mesh, so
    that each stage's timing is the stage's own work (the fixed cost landed in the first
    mesh's intake), and report it apart."""
    import time

    from rooftops.core.order import take

    t = time.perf_counter()
    for noise in (0.0, 0.05):
        segment_mesh(*_small_gable(noise), progress=Progress(quiet=True))
    rows = 1 << 16  # the compiled gather serves large arrays only: its kinds of rows and indices
    for dtype, index in ((np.float64, np.int64), (np.float32, np.int64), (np.int64, np.int64), (np.int64, np.int32),
                         (np.int32, np.int32)):
        take(np.zeros((rows, 1), dtype=dtype), np.zeros(rows, dtype=index))
    frozen = np.zeros((rows, 1))
    frozen.flags.writeable = False  # a mesh's read-only arrays
    take(frozen, np.zeros(rows, dtype=np.int64))
    return time.perf_counter() - t


@dataclass
class Segmentation:
    """Result of :func:`segment_mesh`, aligned with the *input* faces.

    segment    : (m_in,) segment id per input face, 0..k-1 by decreasing area
    roof_plane : (m_in,) roof-plane id per input face, -1 off roof planes
    segments   : per-segment records (id, faces, area, curvature, plane, class)
    roofs      : the roof planes, roof objects and building attributes
    params     : the configuration used, with scale-relative values resolved
    timings    : seconds per stage
    """

    segment: np.ndarray
    roof_plane: np.ndarray
    segments: list
    params: dict
    timings: dict
    stats: dict = field(default_factory=dict)
    intake: Intake | None = None
    roofs: RoofPlanes | None = None


def segment_mesh(vertices, faces, config: SegmentConfig = SegmentConfig(), progress: Progress | None = None, name="mesh",
                 georeference=None):
    """Segment a triangle mesh (vertices (n, 3), faces (m, 3)) into surface segments.

    ``georeference``: the mesh's :class:`~rooftops.core.georef.Georeference` (None:
    metric, unreferenced); one of arbitrary scale is refused at intake
    (:class:`~rooftops.core.georef.ScaleUnknownError`), the others travel to the outputs.
    """
    progress = progress or Progress(quiet=True)
    progress.stage("intake")
    taken = intake(vertices, faces, **asdict(config.intake), up=config.up, name=name, georeference=georeference)
    mesh = taken.mesh
    progress.done(f"({len(mesh.faces)} faces, median edge {mesh.median_edge_length:.4g})")
    if (hint := up_axis_hint(mesh, config.up)) is not None:
        progress.note(f"warning: {name}: {hint}")
    return _segment_intake(taken, config, progress)


def up_axis_hint(mesh, up: str) -> str | None:
    """A hint when the mesh looks like it has another up axis than ``up``, else None.

    The ground and the roofs of a reconstructed scene face up, and little faces
    down, while walls face both ways of every horizontal axis: the area facing
    +axis less the area facing -axis (within 60°: steep roofs too), as a share of the whole,
    is large along the true up axis and small across it.  When that share is
    over a third along the local y axis and larger than along the up axis, the
    mesh is likely y-up (glTF and many exporters) read as z-up, or the reverse.
    A closed model (ground faces down) gives no hint either way.
    """
    n, a = mesh.face_normals, mesh.face_areas
    total = float(a.sum())
    if total <= 0:
        return None
    cos = np.cos(np.radians(60.0))
    lean = [float(a[n[:, k] > cos].sum() - a[n[:, k] < -cos].sum()) / total for k in (2, 1)]  # up, local y
    if abs(lean[1]) > max(1.0 / 3.0, lean[0]):
        axis, other = ("y", "y") if up == "z" else ("z", "z")
        return (f"{abs(lean[1]):.0%} more of its surface faces one way of the {axis} axis than the other, and "
                f"{lean[0]:.0%} up ({up}): is it {other}-up? (--up {other})")
    return None


def _segment_intake(taken: Intake, config: SegmentConfig, progress: Progress) -> Segmentation:
    mesh = taken.mesh  # as measured
    scale = mesh.median_edge_length
    progress.stage("normal filtering")
    # the analysis geometry: denoised vertices (plane fits) and filtered normals (everything else)
    denoised, normals, denoise_info = filter_normals(mesh, **asdict(config.denoise))
    progress.done(denoise_info["applied"] and "(applied)" or "(not needed)")
    for m in (mesh, denoised):  # the same mesh where nothing was filtered: forgetting twice is harmless
        m.forget("vertex_face_matrix")  # the filter's: no later stage uses it
    # the enriched mesh and the per-vertex stage data live only in _regions: they are
    # freed before the roof planes (on a mesh of millions of faces, a GiB or more)
    kept_label, face_value, found = _regions(mesh, denoised, normals, denoise_info["applied"], config, progress)
    unit = found["curvature_unit"]

    progress.stage("roof planes")
    roof = config.roof
    kept_label = release_off_plane(denoised, kept_label, normals, angle_deg=roof.release_angle_deg,
                                   sigmas=roof.release_sigmas, spread_deg=roof.max_normal_spread_deg,
                                   planarity=(roof.max_rms_sigmas, roof.max_rms_factor, roof.max_rms))
    planes = segment_planes(denoised, kept_label)
    order, kept_label = _by_area(planes.area, kept_label)
    roofs = find_roof_planes(denoised, kept_label, normals=normals, **asdict(config.roof))
    roof_of_segment = roofs.segment_plane
    seg_area, seg_normal, seg_offset, seg_rms = (x[order] for x in (planes.area, planes.normal, planes.offset, planes.rms))
    segment = kept_label[taken.input_to_kept]
    roof_plane = roof_of_segment[segment]
    # per-segment curvature: area-weighted region values carried through merging
    kept_areas = denoised.face_areas
    weighted = face_value * kept_areas[:, None]
    merged_value = np.stack([np.bincount(kept_label, weights=weighted[:, d], minlength=len(order)) for d in range(2)],
                            axis=1)
    w = np.bincount(kept_label, weights=kept_areas, minlength=len(order))
    merged_value /= np.maximum(w, 1e-300)[:, None]
    counts = np.bincount(segment, minlength=len(order))
    progress.done(f"({len(roofs.planes)} roof planes, {roofs.building['roof_type']}, {len(roofs.objects)} roof objects)")

    # planes back to world coordinates: n_w = R^T n, d_w = d + n_w . origin
    world_n = seg_normal @ mesh.rotation
    world_d = seg_offset + world_n @ mesh.origin
    segments = [
        {
            "id": int(i),
            "faces": int(counts[i]),
            "area": float(seg_area[i]),
            "curvature": [float(merged_value[i, 0]), float(merged_value[i, 1])],
            "plane": {"normal": [float(x) for x in world_n[i]], "offset": float(world_d[i]), "rms": float(seg_rms[i])},
            "class": CLASSES[roofs.segment_class[i]],
            "roof_plane": int(roof_of_segment[i]),
            "roof_object": int(roofs.segment_object[i]),
        }
        for i in range(len(order))
    ]
    params = cfgmod.to_dict(config)
    params["resolved"] = {
        "median_edge_length": scale,
        "curvature_radius": found["curvature_radius"],
        "curvature_unit": float(unit),
        "guard_rms_distance": config.merge.guard_rms_factor * scale,
        "merge_reference_area": config.merge.small_area,
        "denoise_applied": bool(denoise_info["applied"]),
        "median_dihedral_deg": denoise_info["median_dihedral_deg"],
        "clusters": found["clusters"],
    }
    stats = dict(taken.stats)
    stats.update(
        **found["stats"],
        segments=int(len(order)),
        roof_planes=len(roofs.planes),
    )
    progress.done()
    return Segmentation(segment, roof_plane, segments, params, dict(progress.timings), stats, taken, roofs)


def _regions(mesh, denoised, normals, denoised_applied: bool, config: SegmentConfig, progress: Progress):
    """Sharp features, curvature, classification, growing and merging of the denoised mesh.

    Returns the merged region of each kept face (m,), the region curvature value
    of each kept face (m, 2), and a dict of what the result reports (resolved
    values and counts).
    """
    scale = mesh.median_edge_length
    progress.stage("sharp features")
    enr, enr_normals, sharp = enriched_mesh(denoised, normals=normals, **asdict(config.sharp))
    progress.done(f"({int(sharp.edge.sum())} sharp edges, {enr.n_added} triangles enriched)")

    progress.stage("curvature")
    curv = curvature_tensor(enr, sharp_edges=sharp.edge, normals=enr_normals, **asdict(config.curvature))
    unit = curv.radius if np.isfinite(curv.radius) else scale * (config.curvature.rings + 0.5)
    raw = curv.features
    features = raw * unit
    boundary = curv.boundary * unit
    radius = float(curv.radius) if np.isfinite(curv.radius) else None
    del curv  # the directions and vertex normals are not used further
    progress.done()

    progress.stage("vertex classification")
    cluster, centres = classify_vertices(features, sharp.vertex, **asdict(config.classify), seed=config.seed)
    progress.done(f"({len(centres)} clusters)")

    progress.stage("region growing")
    flatness = corner_sums(raw.sum(axis=1), enr.faces)
    del raw
    grown, values = grow_regions(
        enr, cluster, sharp_edges=sharp.edge, normals=enr_normals, seed_score=flatness, **asdict(config.grow)
    )
    region_value = _region_values(enr, grown, values, centres, features)
    progress.done(f"({len(values)} regions)")

    progress.stage("region merging")
    merged = merge_regions(
        enr, grown, region_value, boundary_curvature=boundary, normals=enr_normals,
        measured_vertices=_measured(mesh, enr) if denoised_applied else None, **asdict(config.merge),
    )
    kept_label = enr.undo(merged.label)
    _, kept_label = unique_inverse(kept_label)
    progress.done(f"({int(kept_label.max()) + 1} segments, {merged.refused_by_guard} merges refused by the guard)")
    # value of the merged region each kept face came from (first sub-triangle)
    face_value = merged.value[merged.label[: len(mesh.faces)]]
    found = {
        "curvature_radius": radius,
        "curvature_unit": float(unit),
        "clusters": [[float(a), float(b)] for a, b in centres],
        "stats": dict(sharp_edges=int(sharp.edge.sum()), enriched_triangles=int(enr.n_added),
                      grown_regions=int(len(values)), merges=int(merged.merges),
                      guard_refusals=int(merged.refused_by_guard)),
    }
    return kept_label, face_value, found


def _region_values(enr, grown, values, centres, features):
    """(r, 2) value of each grown region: its seed's cluster centre; leftover
    components (value -1) take the mean feature of their faces' vertices."""
    face_feature = corner_sums(features, enr.faces) / 3.0  # the mean of the three corners' features (m, 2)
    n_faces = np.maximum(np.bincount(grown, minlength=len(values)), 1)
    mean_feature = np.stack([np.bincount(grown, weights=face_feature[:, d], minlength=len(values)) for d in range(2)], axis=1)
    mean_feature /= n_faces[:, None]
    region_value = centres[np.maximum(values, 0)] if len(centres) else np.zeros((len(values), 2))
    return np.where(values[:, None] >= 0, region_value, mean_feature)


def _measured(mesh, enr):
    """(n', 3) the enriched mesh's vertices at their measured positions (``mesh``'s vertices and face centroids)."""
    m = len(mesh.faces)
    added = face_centres(mesh.vertices, mesh.faces[enr.parent[m : m + enr.n_added]])
    return np.concatenate([mesh.vertices, added])


def _by_area(area, label):
    """Renumber segments by decreasing area (stable): (order (k,), new labels (m,)).

    Areas are rounded to 1e-9 of the total, so that equal planes keep a stable
    order under float noise (e.g. after a shift of the origin); ties by first face.
    """
    first_face = np.full(len(area), len(label))
    np.minimum.at(first_face, label, np.arange(len(label)))
    order = np.lexsort((first_face, -np.round(area / (area.sum() * 1e-9))))
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    return order, rank[label]
