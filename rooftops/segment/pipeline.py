"""The segmentation pipeline: intake -> (denoise) -> sharp features ->
curvature -> vertex classes -> region growing -> merging -> roof planes.

:func:`segment_mesh` is what the CLI, the workflow scripts and the tests
call; each stage is a function of its own module.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from rooftops import config as cfgmod
from rooftops.config import SegmentConfig
from rooftops.core.progress import Progress
from rooftops.core.topology import face_normals, topology
from rooftops.roofs.planes import CLASSES, RoofPlanes, find_roof_planes, segment_planes
from rooftops.segment.s1_intake import Intake, intake
from rooftops.segment.s2_denoise import filter_normals
from rooftops.segment.s3_sharp import enriched_mesh, undo_enrichment
from rooftops.segment.s4_curvature import curvature_tensor
from rooftops.segment.s5_classify import classify_vertices
from rooftops.segment.s6_grow import grow_regions
from rooftops.segment.s7_merge import merge_regions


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


def segment_mesh(vertices, faces, config: SegmentConfig = SegmentConfig(), progress: Progress | None = None, name="mesh"):
    """Segment a triangle mesh (vertices (n, 3), faces (m, 3)) into surface segments."""
    progress = progress or Progress(quiet=True)
    progress.stage("intake")
    taken = intake(vertices, faces, config.intake, up=config.up, name=name)
    mesh = taken.mesh
    scale = taken.stats["median_edge_length"]
    progress.done(f"({len(mesh.faces)} faces, median edge {scale:.4g})")
    return _segment_intake(taken, config, progress, scale)


def _segment_intake(taken: Intake, config: SegmentConfig, progress: Progress, scale: float) -> Segmentation:
    mesh = taken.mesh
    progress.stage("normal filtering")
    topo = kept_topo = topology(mesh.faces)
    kept_normals, kept_areas = face_normals(mesh.vertices, mesh.faces)
    verts, face_normal, denoise_info = filter_normals(mesh.vertices, mesh.faces, config.denoise, scale, topo, kept_normals)
    if denoise_info["applied"]:  # plane fits use the filtered geometry
        kept_normals, kept_areas = face_normals(verts, mesh.faces)
    progress.done(denoise_info["applied"] and "(applied)" or "(not needed)")

    progress.stage("sharp features")
    enr, topo, normals, areas, sharp = enriched_mesh(verts, mesh.faces, config.sharp, face_normal, topo, kept_areas)
    progress.done(f"({int(sharp.edge.sum())} sharp edges, {enr.n_added} triangles enriched)")

    progress.stage("curvature")
    curv = curvature_tensor(enr.vertices, enr.faces, topo, normals, areas, sharp.edge, config.curvature, scale)
    unit = curv.radius if np.isfinite(curv.radius) else scale * (config.curvature.rings + 0.5)
    progress.done()

    progress.stage("vertex classification")
    cluster, centres = classify_vertices(curv.features * unit, sharp.vertex, config.classify, config.seed)
    progress.done(f"({len(centres)} clusters)")

    progress.stage("region growing")
    flatness = curv.features.sum(axis=1)[enr.faces].sum(axis=1)
    grown, values = grow_regions(
        enr.faces, topo, sharp.edge, cluster, normals,
        config.grow.leftover_max_iterations, config.grow.max_normal_angle_deg, flatness,
    )
    # region values: the seed's cluster centre; leftover components (value -1)
    # take the mean feature of their faces' vertices
    face_feature = (curv.features * unit)[enr.faces].mean(axis=1)
    n_faces = np.maximum(np.bincount(grown, minlength=len(values)), 1)
    mean_feature = np.stack([np.bincount(grown, weights=face_feature[:, d], minlength=len(values)) for d in range(2)], axis=1)
    mean_feature /= n_faces[:, None]
    region_value = centres[np.maximum(values, 0)] if len(centres) else np.zeros((len(values), 2))
    region_value = np.where(values[:, None] >= 0, region_value, mean_feature)
    progress.done(f"({len(values)} regions)")

    progress.stage("region merging")
    measured = None
    if denoise_info["applied"]:  # the enriched mesh's vertices at their measured positions
        added = mesh.vertices[mesh.faces[enr.parent[len(mesh.faces) : len(mesh.faces) + enr.n_added]]].mean(axis=1)
        measured = np.concatenate([mesh.vertices, added])
    merged = merge_regions(
        grown, region_value, enr.vertices, enr.faces, topo, normals, areas, curv.boundary * unit, scale, config.merge,
        measured,
    )
    kept_label = undo_enrichment(merged.label, areas, enr.parent, len(mesh.faces))
    _, kept_label = np.unique(kept_label, return_inverse=True)
    progress.done(f"({int(kept_label.max()) + 1} segments, {merged.refused_by_guard} merges refused by the guard)")

    progress.stage("roof planes")
    planes = segment_planes(kept_label, verts, mesh.faces, kept_normals, kept_areas)
    # renumber segments by decreasing area (stable), then the roof planes
    # (areas rounded to 1e-9 of the total, so that equal planes keep a stable
    # order under float noise, e.g. after a shift of the origin; ties by first face)
    first_face = np.full(len(planes.area), len(kept_label))
    np.minimum.at(first_face, kept_label, np.arange(len(kept_label)))
    order = np.lexsort((first_face, -np.round(planes.area / (planes.area.sum() * 1e-9))))
    rank = np.empty(len(order), dtype=np.int64)
    rank[order] = np.arange(len(order))
    kept_label = rank[kept_label]
    roofs = find_roof_planes(
        kept_label, verts, mesh.faces, face_normal, kept_areas, kept_topo, scale, config.roof, mesh.rotation @ mesh.origin
    )
    roof_of_segment = roofs.segment_plane
    seg_area, seg_normal, seg_offset, seg_rms = (x[order] for x in (planes.area, planes.normal, planes.offset, planes.rms))
    segment = kept_label[taken.input_to_kept]
    roof_plane = roof_of_segment[segment]
    # per-segment curvature: area-weighted region values carried through merging
    merged_value = np.zeros((len(order), 2))
    w = np.zeros(len(order))
    # value of the merged region each kept face came from (first sub-triangle)
    face_value = merged.value[merged.label[: len(mesh.faces)]]
    np.add.at(merged_value, kept_label, face_value * kept_areas[:, None])
    np.add.at(w, kept_label, kept_areas)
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
        "curvature_radius": float(curv.radius) if np.isfinite(curv.radius) else None,
        "curvature_unit": float(unit),
        "guard_rms_distance": config.merge.guard_rms_factor * scale,
        "merge_reference_area": config.merge.small_area_fraction * float(areas.sum()),
        "denoise_applied": bool(denoise_info["applied"]),
        "median_dihedral_deg": denoise_info["median_dihedral_deg"],
        "clusters": [[float(a), float(b)] for a, b in centres],
    }
    stats = dict(taken.stats)
    stats.update(
        sharp_edges=int(sharp.edge.sum()),
        enriched_triangles=int(enr.n_added),
        grown_regions=int(len(values)),
        merges=int(merged.merges),
        guard_refusals=int(merged.refused_by_guard),
        segments=int(len(order)),
        roof_planes=len(roofs.planes),
    )
    progress.done()
    return Segmentation(segment, roof_plane, segments, params, dict(progress.timings), stats, taken, roofs)
