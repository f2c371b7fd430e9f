"""``rooftops reconstruct IMAGE_DIR -o RUN_DIR``: images → cameras → depth → mesh → report.

Stages (one module each, outputs under RUN_DIR, resumable — see
:mod:`rooftops.recon.stages`):

1. ``images``  (:mod:`.images`, :mod:`.rig`): scan and check the images, read
   EXIF; the camera rig, when known (``--rig``, or a ``rig_config.json`` in
   IMAGE_DIR), as ``rig_config.json`` (COLMAP's format)
2. ``sparse``  (:mod:`.sfm`): SIFT, matching, mapping, georeference (:mod:`.georeference`,
   :mod:`.gcp`: GCPs, else GPS, into a real CRS; a model that disagrees with its GPS is refused)
3. ``dense``   (:mod:`.dense`): depth and normal maps on CPU (PatchMatch with CUDA)
4. ``mesh``    (:mod:`.fusion`): fused points, screened Poisson mesh → ``mesh.ply`` / ``mesh.obj``
5. report: ``reconstruction.json`` / ``reconstruction.md`` (+ pictures): the
   reconstruction's own figures.  Errors against a synthetic dataset's truth
   are an evaluation step (``rooftops evaluate-reconstruction``,
   :mod:`rooftops.evaluate.reconstruction`).
"""

from __future__ import annotations

# cv2 before pycolmap (project rule)
import json
from pathlib import Path

import numpy as np

from rooftops import __version__
from rooftops.config import ReconstructConfig, RenderConfig, to_dict
from rooftops.core.georef import SCALE_REMEDY, Georeference, georeference_comments
from rooftops.recon.errors import ReconstructError
from rooftops.recon.stages import StageRunner


def _key(image_dir: Path, config: ReconstructConfig, *sections) -> dict:
    cfg = to_dict(config)
    return {"images": str(Path(image_dir).resolve()), "version": __version__, **{s: cfg[s] for s in sections}}


def reconstruct(image_dir, run_dir, config: ReconstructConfig = ReconstructConfig(), quiet: bool = False) -> dict:
    """Run every stage (reusing finished ones) and write the report; returns reconstruction.json's content."""
    import pycolmap

    from rooftops.core.colmap_model import read_model
    from rooftops.recon.depthio import read_depth_maps, write_depth_maps
    from rooftops.recon.fusion import fuse_depth_maps, write_mesh, write_point_cloud
    from rooftops.recon.images import scan_images
    from rooftops.recon.meshing import mesh_colours, poisson_mesh
    from rooftops.recon.rig import RIG_CONFIG_NAME, resolve_rig, write_rig_config
    from rooftops.recon.sfm import run_sfm
    from rooftops.recon.sources import select_sources
    from rooftops.recon.stereo import depth_maps
    from rooftops.recon.views import load_views

    image_dir, run_dir = Path(image_dir), Path(run_dir)
    # the inputs are checked before RUN_DIR is made: a bad image folder, rig or GCP file leaves no run folder
    image_set = scan_images(image_dir, config.images)
    rig, rig_note = resolve_rig(image_set, image_dir, config.images)
    gcps, gcp_note = resolve_gcps(image_dir, config)
    runner = StageRunner(run_dir, quiet)

    for name, reason in image_set.skipped:
        runner.log(f"warning: skipped {name}: {reason}")
    runner.log(f"{len(image_set.images)} usable images in {image_dir} ({len(image_set.skipped)} skipped)")
    if image_set.orientation_note():
        runner.log(image_set.orientation_note())
    write_image_list(run_dir / "images.json", image_set)
    write_rig_config(run_dir / RIG_CONFIG_NAME, rig)
    runner.log(rig_note + (f" -> {run_dir / RIG_CONFIG_NAME}" if rig is not None else ""))
    runner.log(gcp_note)
    key = _key(image_dir, config, "images", "features", "matching", "mapping", "georeference")
    key["rig"] = rig.configs if rig is not None else None
    key["gcp_list"] = gcps.path.read_text() if gcps is not None else None
    if runner.done("sparse", key) is None:
        with runner.stage("sparse", key) as (tmp, stats):
            from rooftops.core.progress import Progress

            sparse = run_sfm(image_set, image_dir, tmp, config, progress=Progress(quiet), rig=rig, gcps=gcps)
            stats.update(sparse.stats)
            stats["rig"] = {**stats.get("rig", {}), "how": rig_note}
            stats.update(unregistered=sparse.unregistered,
                         skipped=[list(s) for s in image_set.skipped], images_usable=len(image_set.images),
                         images_given=len(image_set.images) + len(image_set.skipped))
    sparse_record = json.loads((run_dir / "sparse" / "stage.json").read_text())
    georef = Georeference.from_dict(sparse_record["stats"]["georeference"], str(run_dir / "sparse" / "stage.json"))
    disagreeing = sparse_record["stats"].get("disagreeing") or []
    if disagreeing:
        write_report(run_dir, image_dir, runner, sparse_record, config)
        worst = ", ".join(f"{d['name']} ({d['residual_m']} m)" if d.get("residual_m") is not None else d["name"]
                          for d in disagreeing[:8])
        raise ReconstructError(
            f"{image_dir}: the model disagrees with the GPS: {len(disagreeing)} of "
            f"{sparse_record['stats'].get('registered', '?')} registered images lie further than "
            f"reconstruct.georeference.gps_accuracy_m = {config.georeference.gps_accuracy_m:g} m from their GPS "
            f"positions ({worst}{', ...' if len(disagreeing) > 8 else ''}): a block of images was probably joined in "
            f"the wrong place (repeated texture, a gap in overlap); see {run_dir / 'reconstruction.md'}. Remedies: "
            f"smaller matching.spatial_max_distance, more overlap, ground control points, or a larger gps_accuracy_m "
            f"if the GPS is that poor")
    if not georef.metric:
        runner.log("warning: no GPS and no ground control points: the model's scale and north are unknown; "
                   "tiles and segment will refuse it. " + SCALE_REMEDY)
    rec = pycolmap.Reconstruction(str(run_dir / "sparse" / "model"))

    cameras, images, _ = read_model(run_dir / "sparse" / "model")
    points = np.array([p.xyz for p in rec.points3D.values()]) if rec.num_points3D() else None

    key_dense = {**_key(image_dir, config, "images", "features", "matching", "mapping", "dense"), "rig": key["rig"]}
    key_mesh = {**_key(image_dir, config, "images", "features", "matching", "mapping", "dense", "mesh"), "rig": key["rig"]}
    views = None
    if runner.done("dense", key_dense) is None or runner.done("mesh", key_mesh) is None:
        views = load_views(cameras, images, image_dir, config.dense.max_image_size)
    if runner.done("dense", key_dense) is None:
        with runner.stage("dense", key_dense) as (tmp, stats):
            sources = select_sources(views, points, config.dense.num_sources)
            maps = depth_maps(views, sources, config.dense, progress=runner.log, points3d=points)
            write_depth_maps(maps, tmp, views)
            valid = [float((m.depth > 0).mean()) for m in maps]
            stats.update(views=len(maps), valid_fraction_mean=float(np.mean(valid)) if valid else 0.0)

    if runner.done("mesh", key_mesh) is None:
        with runner.stage("mesh", key_mesh) as (tmp, stats):
            maps = {m.name: m for m in read_depth_maps(run_dir / "dense")}
            views = [v for v in views if v.name in maps]
            aoi = area_of_interest(images, points, config.mesh.crop_margin)
            cloud = fuse_depth_maps([maps[v.name].depth for v in views], [v.image for v in views], [v.camera for v in views],
                                    [v.pose for v in views], config.mesh, normals=[maps[v.name].normal for v in views], aoi=aoi)
            write_point_cloud(tmp / "fused.ply", cloud, comments=georeference_comments(georef))
            if len(cloud) == 0:
                raise ReconstructError(f"{run_dir / 'dense'}: the depth maps hold no consistent depth; nothing to mesh")
            vertices, faces = poisson_mesh(cloud, config.mesh, aoi)
            colours = mesh_colours(vertices, cloud, 2 * config.mesh.voxel_size)
            write_mesh(tmp / "mesh.ply", tmp / "mesh.obj", vertices, faces, colours=colours,
                       comments=georeference_comments(georef))
            stats.update(points=int(len(cloud.points)), vertices=int(len(vertices)), faces=int(len(faces)))

    return write_report(run_dir, image_dir, runner, sparse_record, config)


def resolve_gcps(image_dir: Path, config: ReconstructConfig):
    """The ground control points of a run (:class:`~rooftops.recon.gcp.GcpFile`
    or None) and a line saying where they came from: ``georeference.gcp``
    (``--gcp``), else a ``gcp_list.txt`` in IMAGE_DIR or its parent."""
    from rooftops.recon.gcp import find_gcp_file, read_gcp_file

    given = config.georeference.gcp
    path = Path(given) if given else find_gcp_file(image_dir)
    if path is None:
        return None, "ground control points: none (no gcp_list.txt in the image folder or its parent)"
    if not path.is_file():
        raise ReconstructError(f"{path}: ground-control-point file not found (reconstruct.georeference.gcp / --gcp)")
    gcps = read_gcp_file(path)
    return gcps, (f"ground control points: {len(gcps.points)} GCPs, {len(gcps.observations)} observations, "
                  f"{gcps.crs_name} ({path}{'' if given else ', found beside the images'})")


def write_image_list(path: Path, image_set) -> None:
    """Stage 1's output: every scanned image with its size, camera group, EXIF and status."""
    rows = [im.row() for im in (image_set.scanned or image_set.images)]
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps({"images": rows, "skipped": [list(x) for x in image_set.skipped],
                               "rig_groups": image_set.rig_groups()}, indent=1))
    tmp.replace(path)


def area_of_interest(images, points, margin: float):
    """(2, 3) box: the cameras' plan extent plus ``margin``, heights of the sparse
    points (1st-99th percentile) plus ``margin``; None when ``margin`` is 0.

    The obliques see far beyond the flown area; the user's area is the one flown over.
    """
    if margin <= 0 or not images:
        return None
    centres = np.array([pose.centre for *_, pose in images])
    lo, hi = centres.min(axis=0), centres.max(axis=0)
    if points is not None and len(points):
        zlo, zhi = np.percentile(points[:, 2], [1, 99])
    else:
        zlo, zhi = -np.inf, np.inf
    return np.array([[lo[0] - margin, lo[1] - margin, zlo - margin], [hi[0] + margin, hi[1] + margin, zhi + margin]])


def write_report(run_dir: Path, image_dir: Path, runner: StageRunner, sparse_record: dict, config) -> dict:
    """``reconstruction.json`` and ``reconstruction.md`` (with a picture of the mesh)."""
    from rooftops.recon.report import report_markdown

    stages = {s: json.loads((run_dir / s / "stage.json").read_text()) for s in ("sparse", "dense", "mesh") if (run_dir / s / "stage.json").exists()}
    st = sparse_record["stats"]
    georeference = {**st["georeference"],
                    **{k: st[k] for k in ("alignment", "gcp_file", "gcps", "gcp_rms_m", "gcp_loo_rms_m", "gps_after_gcp",
                                          "gps_residual_median_m", "gps_residual_rms_m", "gps_residual_max_m",
                                          "disagreeing") if k in st}}
    if st["georeference"]["method"] == "none":
        georeference["note"] = "scale and north unknown (no GPS, no ground control points): " + SCALE_REMEDY
    report = {
        "rooftops_version": __version__,
        "images": str(image_dir),
        "run": str(run_dir),
        "georeference": georeference,
        "status": "refused: the model disagrees with its GPS" if st.get("disagreeing") else "ok",
        "sparse": st,
        "stages": {s: {"seconds": r["seconds"], "peak_rss_gib": r["peak_rss_gib"], **({"stats": r["stats"]} if s != "sparse" else {})}
                   for s, r in stages.items()},
        "mesh": {"ply": "mesh/mesh.ply", "obj": "mesh/mesh.obj"},
        "config": to_dict(config),
    }
    pictures = _pictures(run_dir)
    from rooftops.core.jsonio import write_artefact

    write_artefact(run_dir / "reconstruction.json", "rooftops.reconstruction", 1, report)
    (run_dir / "reconstruction.md").write_text(report_markdown(report, pictures))
    runner.log(f"report: {run_dir / 'reconstruction.md'}")
    return report


def _pictures(run_dir: Path) -> list[str]:
    """An oblique render of the mesh (mesh.png)."""
    from rooftops.core.plyio import read_ply
    from rooftops.core.render import render_png

    path = run_dir / "mesh" / "mesh.ply"
    if not path.exists():
        return []
    mesh = read_ply(path, require_faces=False)
    if len(mesh.faces) == 0:
        return []
    v, f = mesh.vertices, mesh.faces
    colours = np.full((len(f), 3), 200, dtype=np.uint8)
    render_png(run_dir / "mesh.png", v, f, colours, RenderConfig())
    return ["mesh.png"]
