"""Command-line interface: ``rooftops reconstruct | tiles | segment | join | evaluate | summary | synth | synth-building``."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from rooftops import __version__

EXIT_BAD_INPUT = 2


def _segment(args) -> int:
    from rooftops.config import load_config
    from rooftops.core.mesh import read_mesh
    from rooftops.core.progress import Progress
    from rooftops.export.segmentation import write_segmentation
    from rooftops.segment.pipeline import segment_mesh

    config = load_config(args.config, args.set, up=args.up, seed=args.seed)
    vertices, faces = read_mesh(args.mesh)
    progress = Progress(quiet=args.quiet)
    try:
        seg = segment_mesh(vertices, faces, config, progress, name=str(args.mesh))
        paths = write_segmentation(args.output, seg, args.mesh)
    except BaseException:
        progress.fail()
        raise
    if not args.quiet:
        roofs = int(seg.roof_plane.max()) + 1
        print(f"[rooftops] {len(seg.segments)} segments, {roofs} roof planes -> {', '.join(map(str, paths))}", file=sys.stderr)
    return 0


def _evaluate(args) -> int:
    from rooftops.config import EvaluateConfig, RenderConfig, SegmentConfig, load_config
    from rooftops.evaluate.labels import (
        EvaluationError,
        evaluate_counts,
        evaluate_labels,
        write_report,
    )

    if (args.labels is None) == (args.counts is None):
        raise EvaluationError("give exactly one of --labels GT.ply|GT.npy and --counts manual_counts.csv")
    overrides = list(args.set) + ([f"label_property={args.label_property}"] if args.label_property else [])
    config = load_config(args.config, overrides, cls=EvaluateConfig, section="evaluate")
    render = load_config(args.config, cls=SegmentConfig).render if args.config else RenderConfig()
    if args.labels is not None:
        ev = evaluate_labels(args.path, args.labels, config)
    else:
        ev = evaluate_counts(args.path, args.counts, config)
    paths = write_report(ev, args.output or args.path, render)
    if not args.quiet:
        s = ev["scores"]
        if ev["kind"] == "labels":
            summary = (f"completeness {s['completeness']:.1%}, correctness {s['correctness']:.1%}, quality {s['quality']:.1%} "
                       f"({s['n_pred']} planes found, {s['n_truth']} true)")
        else:
            summary = f"{s['detected']}/{s['manual']} = {s['ratio']:.2%}, mean min/max {s['mean_min_max']:.3f}"
        print(f"[rooftops] {summary} -> {', '.join(map(str, paths))}", file=sys.stderr)
    return 0


def _summary(args) -> int:
    from rooftops.evaluate.summary import summarise, write_summary

    summary = summarise(args.manifest)
    paths = write_summary(summary, args.output)
    if not args.quiet:
        st, c = summary["status"], summary["counts"]
        ratio = f"; detected/manual {c['detected']}/{c['manual']}" + (f" = {c['ratio']:.2%}" if c["ratio"] is not None else "") if c else ""
        print(f"[rooftops] {st['datasets']} datasets: {st['ok']} ok, {st['failed']} failed, {st['not_run']} not run{ratio} "
              f"-> {', '.join(map(str, paths))}", file=sys.stderr)
    return 0


def _tiles(args) -> int:
    from rooftops.config import TileConfig, load_config
    from rooftops.tiles.split import write_tiles

    config = load_config(args.config, args.set, cls=TileConfig, section="tiles")
    rec = write_tiles(args.mesh, args.output, config)
    if not args.quiet:
        names = ", ".join(f"{t['name']} ({t['faces']} faces, {t['footprint_area']:.0f} m²)" for t in rec["tiles"]) or "none"
        print(f"[rooftops] {len(rec['tiles'])} building tile(s) of {rec['mesh_faces']} faces: {names}; "
              f"{rec['unassigned_faces']} faces in no tile -> {args.output / 'tiles.json'}", file=sys.stderr)
    return 0


def _join(args) -> int:
    import json

    from rooftops.tiles.join import join_tiles

    paths = join_tiles(args.tiles, args.buildings, args.output, reconstruction=args.reconstruction, mesh=args.mesh)
    if not args.quiet:
        b = json.loads((args.output / "roofs.json").read_text())["building"]
        n = len(json.loads((args.output / "buildings.json").read_text())["buildings"])
        where = "WGS84 GeoJSON" if (args.output / "roofs_local.geojson").exists() else "local coordinates"
        print(f"[rooftops] {n} tile(s) joined: {b['roof_plane_count']} roof planes ({b['roof_type']}, {where}) -> "
              f"{', '.join(map(str, paths))}", file=sys.stderr)
    return 0


def _reconstruct(args) -> int:
    from rooftops.config import ReconstructConfig, load_config
    from rooftops.recon.pipeline import reconstruct

    config = load_config(args.config, args.set, cls=ReconstructConfig, section="reconstruct")
    if args.rig is not None:
        import dataclasses

        config = dataclasses.replace(config, images=dataclasses.replace(config.images, rig=str(args.rig)))
    report = reconstruct(args.images, args.output, config, quiet=args.quiet)
    if not args.quiet:
        s = report["sparse"]
        print(f"[rooftops] {s.get('registered')}/{s.get('images_usable')} images registered, mean reprojection error "
              f"{s.get('mean_reprojection_error_px', float('nan')):.2f} px -> {args.output / 'mesh' / 'mesh.ply'}, "
              f"{args.output / 'reconstruction.md'}", file=sys.stderr)
    return 0


def _synth(args) -> int:
    from rooftops.synth.dataset import generate
    from rooftops.synth.presets import resolve

    name, scene, config = resolve(args.scene, seed=args.seed, images=args.images, size=args.size, gsd=args.gsd, overrides=args.set)
    generate(args.output, scene, config, name=args.name or name, progress=not args.quiet)
    return 0


def _synth_building(args) -> int:
    from rooftops.core.plyio import write_labelled_ply
    from rooftops.core.render import segment_colours
    from rooftops.synth.buildings import KINDS, building_mesh

    b = building_mesh(args.archetype, target_faces=args.faces, seed=args.seed, noise=args.noise)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(f".{out.name}.tmp")
    write_labelled_ply(tmp, b.vertices, b.faces, {"gt_plane": b.plane, "kind": b.kind}, segment_colours(b.plane))
    tmp.replace(out)
    if not args.quiet:
        print(f"[rooftops] {args.archetype}: {len(b.faces)} faces, {b.n_planes} roof planes, kinds {KINDS} -> {out}", file=sys.stderr)
    return 0


def build_parser() -> argparse.ArgumentParser:
    from rooftops.synth.buildings import ARCHETYPES

    parser = argparse.ArgumentParser(prog="rooftops", description=__doc__)
    parser.add_argument("--version", action="version", version=f"rooftops {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    seg = sub.add_parser("segment", help="find the planar segments and roof planes of a building mesh")
    seg.add_argument("mesh", type=Path, help="OBJ, PLY, OFF, STL, GLB or glTF mesh")
    seg.add_argument("-o", "--output", type=Path, required=True, help="output folder")
    seg.add_argument("--config", type=Path, help="YAML file with parameters (see config/config.yaml, section 'segment')")
    seg.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one parameter, e.g. merge.threshold=0.3")
    seg.add_argument("--up", choices=("z", "y"), help="up axis of the input (default z)")
    seg.add_argument("--seed", type=int, help="random seed (K-means)")
    seg.add_argument("--quiet", action="store_true", help="no progress output")
    seg.set_defaults(func=_segment)

    ev = sub.add_parser("evaluate", help="score roof planes against ground-truth labels or manual counts")
    ev.add_argument("path", type=Path, help="OUTDIR of 'rooftops segment' (--labels), or a folder of them (--counts)")
    ev.add_argument("--labels", type=Path, help="ground truth: per-face roof-plane ids (.npy), or a PLY with a face property")
    ev.add_argument("--label-property", help="face property of a labelled PLY (default gt_plane)")
    ev.add_argument("--counts", type=Path, help="CSV with columns model, manual_planes[, triangles]")
    ev.add_argument("-o", "--output", type=Path, help="where evaluation.json/.md go (default: PATH)")
    ev.add_argument("--config", type=Path, help="YAML file; its 'evaluate' section sets the thresholds")
    ev.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a threshold, e.g. overlap=0.6")
    ev.add_argument("--quiet", action="store_true")
    ev.set_defaults(func=_evaluate)

    sm = sub.add_parser("summary", help="the cross-dataset accuracy report of a workflow run (Markdown, HTML, plots)")
    sm.add_argument("manifest", type=Path, help="MANIFEST.json written by the workflow (datasets, results, logs, benchmarks)")
    sm.add_argument("-o", "--output", type=Path, required=True, help="output folder (accuracy.md/.html/.png, time_per_stage.png, summary.json)")
    sm.add_argument("--quiet", action="store_true")
    sm.set_defaults(func=_summary)

    tl = sub.add_parser("tiles", help="split a scene mesh into per-building tiles, each segmented on its own")
    tl.add_argument("mesh", type=Path, help="z-up metric mesh of the scene (OBJ, PLY, OFF, STL, GLB or glTF)")
    tl.add_argument("-o", "--output", type=Path, required=True, help="tiles folder: tiles.json, <tile>.ply, tiles.png (replaced)")
    tl.add_argument("--config", type=Path, help="YAML file; its 'tiles' section sets the parameters")
    tl.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override, e.g. margin=6")
    tl.add_argument("--quiet", action="store_true")
    tl.set_defaults(func=_tiles)

    jn = sub.add_parser("join", help="join the segmentations of the tiles into the roof planes of the scene")
    jn.add_argument("tiles", type=Path, help="tiles folder of 'rooftops tiles'")
    jn.add_argument("buildings", type=Path, help="folder of the tiles' 'rooftops segment' OUTDIRs, one per tile name")
    jn.add_argument("-o", "--output", type=Path, required=True, help="output folder (the scene's segments.ply, roofs.json, ...)")
    jn.add_argument("--reconstruction", type=Path, help="reconstruction.json of 'rooftops reconstruct' (or a synthetic "
                    "dataset.json): its origin puts roofs.geojson in WGS84 longitude/latitude")
    jn.add_argument("--mesh", type=Path, help="the mesh the tiles were cut from (default: the one tiles.json names)")
    jn.add_argument("--quiet", action="store_true")
    jn.set_defaults(func=_join)

    rc = sub.add_parser("reconstruct", help="images -> cameras -> depth maps -> georeferenced mesh, on CPU")
    rc.add_argument("images", type=Path, help="folder of images (sub-folders = rig cameras)")
    rc.add_argument("-o", "--output", type=Path, required=True, help="run folder (finished stages are reused)")
    rc.add_argument("--config", type=Path, help="YAML file; its 'reconstruct' section sets the parameters")
    rc.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override, e.g. dense.max_image_size=1200")
    rc.add_argument("--rig", type=Path, metavar="RIG.json",
                    help="camera rig in COLMAP's rig_config.json format (images.rig; default: a synthetic dataset's own rig)")
    rc.add_argument("--quiet", action="store_true")
    rc.set_defaults(func=_reconstruct)

    sy = sub.add_parser("synth", help="render a synthetic oblique UAV dataset with exact ground truth")
    sy.add_argument("scene", help="an archetype, a preset of synthetic/presets (e.g. tiny, street), or a scene YAML file")
    sy.add_argument("-o", "--output", type=Path, required=True, help="dataset folder")
    sy.add_argument("--seed", type=int, help="random seed (building parameters, clutter, textures)")
    sy.add_argument("--images", type=int, help="number of images wanted (the flight's spacings scale to it)")
    sy.add_argument("--size", help="image size WxH, e.g. 1600x1200")
    sy.add_argument("--gsd", type=float, help="ground sample distance of the nadir camera (m/px)")
    sy.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override, e.g. rig.oblique_tilt_deg=40")
    sy.add_argument("--name", help="dataset name (default: the scene's)")
    sy.add_argument("--quiet", action="store_true")
    sy.set_defaults(func=_synth)

    syn = sub.add_parser("synth-building", help="write a synthetic building mesh with ground-truth plane labels (PLY)")
    syn.add_argument("archetype", choices=ARCHETYPES)
    syn.add_argument("-o", "--output", type=Path, required=True, help="output PLY")
    syn.add_argument("--faces", type=int, default=50_000, help="approximate face count")
    syn.add_argument("--noise", type=float, default=0.0, help="Gaussian vertex noise, fraction of the building size")
    syn.add_argument("--seed", type=int, default=0)
    syn.add_argument("--quiet", action="store_true")
    syn.set_defaults(func=_synth_building)
    return parser


def main(argv=None) -> int:
    from rooftops.config import ConfigError
    from rooftops.core.mesh import MeshError
    from rooftops.evaluate.labels import EvaluationError
    from rooftops.evaluate.summary import SummaryError
    from rooftops.recon.errors import ReconstructError
    from rooftops.tiles.split import TileError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (MeshError, ConfigError, EvaluationError, ReconstructError, SummaryError, TileError) as exc:
        print(f"rooftops: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
