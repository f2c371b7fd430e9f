"""Command-line interface: ``rooftops reconstruct | tiles | segment | join | evaluate | evaluate-reconstruction | summary | synth | synth-building | truth``."""

from __future__ import annotations

import argparse
import os
import signal
import sys
from pathlib import Path

from rooftops import __version__

EXIT_BAD_INPUT = 2
#: the largest ``synth-building --faces`` (2.6 GiB of memory and half a minute at 5 million faces)
MAX_SYNTH_FACES = 5_000_000


class Interrupted(KeyboardInterrupt):
    """SIGTERM (``timeout``, SLURM) raised like Ctrl-C, so that every temporary output is removed."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def _raise_interrupted(signum, frame):
    signal.signal(signum, signal.SIG_IGN)  # a second SIGTERM must not cut the clean-up short
    raise Interrupted(signum)


class _RearmAfterImport:
    """pycolmap (its glog) installs a SIGTERM handler of its own when imported, which dumps a
    stack trace and kills the process: put ours back once it is imported (a meta-path finder)."""

    modules = ("pycolmap",)

    def find_spec(self, name, path=None, target=None):
        if name not in self.modules:
            return None
        import importlib.util

        sys.meta_path.remove(self)
        try:
            spec = importlib.util.find_spec(name)
        finally:
            sys.meta_path.insert(0, self)
        if spec is None or spec.loader is None or not hasattr(spec.loader, "exec_module"):
            return spec
        exec_module = spec.loader.exec_module

        def exec_and_rearm(module):
            exec_module(module)
            _arm()

        spec.loader.exec_module = exec_and_rearm
        return spec


def _arm() -> None:
    """SIGTERM raises :class:`Interrupted` (main thread only)."""
    try:
        signal.signal(signal.SIGTERM, _raise_interrupted)
    except ValueError:  # not the main thread
        pass


def _check(path, kind: str = "dir") -> None:
    """Refuse an output path that cannot be written before any work (exit 2)."""
    from rooftops.core.outputs import check_output

    check_output(path, kind)


def _segment(args) -> int:
    from rooftops.config import load_config
    from rooftops.core.mesh import read_georeferenced_mesh
    from rooftops.core.progress import Progress
    from rooftops.export.segmentation import write_segmentation
    from rooftops.segment.pipeline import load_kernels, segment_mesh

    _check(args.output)
    config = load_config(args.config, args.set, up=args.up, seed=args.seed)
    load_kernels()  # the compiled kernels, once per process: each stage's timing is then its own work
    vertices, faces, georeference = read_georeferenced_mesh(args.mesh)
    progress = Progress(quiet=args.quiet)
    try:
        seg = segment_mesh(vertices, faces, config, progress, name=str(args.mesh), georeference=georeference)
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
    from rooftops.evaluate.counts import evaluate_counts
    from rooftops.evaluate.labels import EvaluationError, evaluate_labels
    from rooftops.evaluate.report import write_report

    _check(args.output or args.path)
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


def _evaluate_reconstruction(args) -> int:
    from rooftops.evaluate.reconstruction import TRUTH_DIR, evaluate_reconstruction

    _check(args.output or args.run / TRUTH_DIR)
    truth, paths = evaluate_reconstruction(args.run, args.dataset, args.output)
    if not args.quiet:
        c, roofs = truth.get("cameras"), (truth.get("surface") or {}).get("roofs")
        parts = [f"cameras: position error median {c['position_error_m']['median']:.3g} m, rotation error median "
                 f"{c['rotation_error_deg']['median']:.3g}°"] if c and c["compared"] else []
        if roofs:
            parts.append(f"roofs at 10 cm: accuracy {roofs['accuracy']['0.1']:.1%}, completeness {roofs['completeness']['0.1']:.1%}")
        if "note" in truth:
            parts.append(truth["note"])
        print(f"[rooftops] {'; '.join(parts)} -> {', '.join(map(str, paths))}", file=sys.stderr)
    return 0


def _summary(args) -> int:
    from rooftops.evaluate.aggregate import summarise
    from rooftops.evaluate.summary import write_summary

    _check(args.output)
    summary = summarise(args.manifest)
    paths = write_summary(summary, args.output)
    if not args.quiet:
        st, c = summary["status"], summary["counts"]
        ratio = f"; detected/manual {c['detected']}/{c['manual']}" + (f" = {c['ratio']:.2%}" if c["ratio"] is not None else "") if c else ""
        print(f"[rooftops] {st['datasets']} datasets: {st['ok']} ok, {st['failed']} failed, {st['not_run']} not run{ratio} "
              f"-> {', '.join(map(str, paths))}", file=sys.stderr)
    return 0


def _tiles(args) -> int:
    from rooftops.config import ConfigError, TileConfig, load_config
    from rooftops.tiles.split import write_tiles

    _check(args.output)
    config = load_config(args.config, args.set, cls=TileConfig, section="tiles")
    if args.threads < 0:
        raise ConfigError(f"--threads {args.threads}: out of range: it must be 0 (all cores) or more")
    threads = args.threads or os.cpu_count() or 1
    progress = None if args.quiet else (lambda line: print(f"[rooftops] {line}", file=sys.stderr, flush=True))
    rec = write_tiles(args.mesh, args.output, config, points=args.points, threads=threads, progress=progress)
    if not args.quiet:
        names = ", ".join(f"{t['name']} ({t['faces']} faces{' from the points' if t.get('source') == 'points' else ''}, "
                          f"{t['footprint_area']:.0f} m²)" for t in rec["tiles"]) or "none"
        print(f"[rooftops] {len(rec['tiles'])} building tile(s) of {rec['mesh_faces']} faces: {names}; "
              f"{rec['unassigned_faces']} faces in no tile -> {args.output / 'tiles.json'}", file=sys.stderr)
        for r in rec["rejected"]:
            print(f"[rooftops]   no building: {r['footprint_area']:.0f} m² at {r['centroid']}: {r['reason']}", file=sys.stderr)
    return 0


def _join(args) -> int:
    from rooftops.export.segmentation import read_roofs
    from rooftops.tiles.join import join_tiles, read_buildings

    _check(args.output)
    paths = join_tiles(args.tiles, args.buildings, args.output, reconstruction=args.reconstruction, mesh=args.mesh)
    if not args.quiet:
        b = read_roofs(args.output / "roofs.json")["building"]
        n = len(read_buildings(args.output / "buildings.json")["buildings"])
        where = "WGS84 GeoJSON" if (args.output / "roofs_local.geojson").exists() else "local coordinates"
        print(f"[rooftops] {n} tile(s) joined: {b['roof_plane_count']} roof planes ({b['roof_type']}, {where}) -> "
              f"{', '.join(map(str, paths))}", file=sys.stderr)
    return 0


def _reconstruct(args) -> int:
    from rooftops.config import ReconstructConfig, load_config
    from rooftops.recon.pipeline import reconstruct

    _check(args.output)
    config = load_config(args.config, args.set, cls=ReconstructConfig, section="reconstruct")
    if args.rig is not None:
        import dataclasses

        config = dataclasses.replace(config, images=dataclasses.replace(config.images, rig=str(args.rig)))
    if args.gcp is not None:
        import dataclasses

        config = dataclasses.replace(config, georeference=dataclasses.replace(config.georeference, gcp=str(args.gcp)))
    report = reconstruct(args.images, args.output, config, quiet=args.quiet)
    if not args.quiet:
        s, g = report["sparse"], report["georeference"]
        frame = {"gcp": f"GCPs, {g['crs']}", "gps": f"GPS, {g['crs']}", "scale": "metric (given scale), no CRS",
                 "none": "SCALE AND NORTH UNKNOWN (no GPS, no GCPs)"}[g["method"]]
        print(f"[rooftops] {s.get('registered')}/{s.get('images_usable')} images registered, mean reprojection error "
              f"{s.get('mean_reprojection_error_px', float('nan')):.2f} px, {frame} -> "
              f"{args.output / 'mesh' / 'mesh.ply'}, {args.output / 'reconstruction.md'}", file=sys.stderr)
    return 0


def _synth(args) -> int:
    from rooftops.synth.dataset import generate
    from rooftops.synth.presets import resolve

    _check(args.output)
    name, scene, config = resolve(args.scene, seed=args.seed, images=args.images, size=args.size, gsd=args.gsd, overrides=args.set)
    generate(args.output, scene, config, name=args.name or name, progress=not args.quiet)
    return 0


def _synth_building(args) -> int:
    from rooftops.core.outputs import atomic_file
    from rooftops.core.plyio import write_labelled_ply
    from rooftops.core.render import segment_colours
    from rooftops.synth.buildings import KINDS, building_mesh

    from rooftops.config import ConfigError

    if not 1 <= args.faces <= MAX_SYNTH_FACES:
        raise ConfigError(f"--faces {args.faces}: out of range: it must be in [1, {MAX_SYNTH_FACES:,}] (approximate face count)")
    if not 0 <= args.noise <= 1:  # also refuses nan
        raise ConfigError(f"--noise {args.noise}: out of range: it must be a finite number in [0, 1] (fraction of the "
                          "building size)")
    if args.seed < 0:
        raise ConfigError(f"--seed {args.seed}: out of range: it must be 0 or more")
    _check(args.output, "file")
    b = building_mesh(args.archetype, target_faces=args.faces, seed=args.seed, noise=args.noise)
    out = Path(args.output)
    with atomic_file(out) as tmp:
        write_labelled_ply(tmp, b.vertices, b.faces, {"gt_plane": b.plane, "kind": b.kind}, segment_colours(b.plane))
    if not args.quiet:
        print(f"[rooftops] {args.archetype}: {len(b.faces)} faces, {b.n_planes} roof planes, kinds {KINDS} -> {out}", file=sys.stderr)
    return 0


def _safe_name(name: str, taken: set) -> str:
    """A file name stem for a building id: [A-Za-z0-9._-] only, no leading dot, unique in ``taken``."""
    import re

    stem = re.sub(r"[^A-Za-z0-9._-]+", "_", name).lstrip(".")[:150] or "building"
    out, k = stem, 2
    while out.lower() in taken:
        out, k = f"{stem}_{k}", k + 1
    taken.add(out.lower())
    return out


def _truth(args) -> int:
    import json
    import re
    import time

    from rooftops import __version__
    from rooftops.config import ConfigError
    from rooftops.core.outputs import atomic_output
    from rooftops.core.plyio import write_labelled_ply
    from rooftops.core.progress import Progress
    from rooftops.core.render import segment_colours
    from rooftops.synth.buildings import KINDS
    from rooftops.synth.citymodel import BuildingSkipped, CityModelError, city_model_format, labelled_mesh, read_city_buildings

    if not args.edge > 0:
        raise ConfigError(f"--edge {args.edge}: out of range: it must be > 0 (metres)")
    if not args.noise >= 0:
        raise ConfigError(f"--noise {args.noise}: out of range: it must be 0 or more (metres)")
    if args.max_faces < 1:
        raise ConfigError(f"--max-faces {args.max_faces}: out of range: it must be 1 or more")
    _check(args.output)
    source = Path(args.citymodel)
    fmt = city_model_format(source)  # missing, empty or unknown files fail here, before any output
    out = Path(args.output)
    # this command's own outputs in OUT: index.json and the PLYs an earlier index lists
    own = ["index.json"]
    try:
        earlier = json.loads((out / "index.json").read_text())
        own += [b["file"] for b in earlier.get("buildings", []) if isinstance(b, dict) and isinstance(b.get("file"), str)
                and re.fullmatch(r"[A-Za-z0-9_-][A-Za-z0-9._-]*\.ply", b["file"])]
    except (OSError, ValueError, AttributeError):
        pass
    params = {"edge": args.edge, "noise": args.noise, "seed": args.seed, "lod": args.lod, "max_faces": args.max_faces}
    progress = Progress(quiet=args.quiet)
    written, skipped, taken = [], [], set()
    started = time.perf_counter()
    try:
        with atomic_output(out, own=tuple(own)) as tmp:
            progress.stage(f"truth {source.name}")
            for i, b in enumerate(read_city_buildings(source, lod=args.lod), 1):
                t = time.perf_counter()
                try:
                    m = labelled_mesh(b, edge=args.edge, noise=args.noise, seed=args.seed, max_faces=args.max_faces)
                except BuildingSkipped as exc:
                    skipped.append({"name": b.name, "reason": str(exc)})
                    progress.note(f"{i} {b.name}: skipped: {exc}")
                    continue
                stem = _safe_name(b.name, taken)
                crs = " ".join(str(b.crs).split()) if b.crs else None
                comments = [f"rooftops {__version__}", f"truth building {' '.join(b.name.split())}",
                            f"truth origin {' '.join(repr(float(v)) for v in b.origin)}"] + ([f"truth crs {crs}"] if crs else [])
                write_labelled_ply(tmp / f"{stem}.ply", m.vertices, m.faces, {"gt_plane": m.plane, "kind": m.kind},
                                   segment_colours(m.plane), comments=comments)
                areas = b.plane_areas()
                written.append({"name": b.name, "file": f"{stem}.ply", "faces": int(len(m.faces)),
                                "vertices": int(len(m.vertices)), "n_planes": int(b.n_planes),
                                "roof_area": round(float(sum(areas)), 4), "plane_areas": [round(a, 4) for a in areas],
                                "origin": [float(v) for v in b.origin], "crs": b.crs, "source": b.source})
                progress.note(f"{i} {b.name}: {len(m.faces)} faces, {b.n_planes} roof planes, "
                              f"{time.perf_counter() - t:.1f} s")
            if not written:
                why = f"; skipped: {skipped[0]['reason']}" + (f" (and {len(skipped) - 1} more)" if len(skipped) > 1 else "") if skipped else ""
                raise CityModelError(f"{source}: no buildings with LoD{args.lod} roof surfaces ({len(skipped)} "
                                     f"building(s) read{why})")
            index = {"source": str(source), "format": fmt, "parameters": params,
                     "kinds": list(KINDS),
                     "buildings": written, "skipped": skipped,
                     "seconds": round(time.perf_counter() - started, 3)}
            (tmp / "index.json").write_text(json.dumps(index, indent=1) + "\n")
        progress.done(f"({len(written)} buildings, {len(skipped)} skipped)")
    except BaseException:
        progress.fail()
        raise
    if not args.quiet:
        faces = sum(w["faces"] for w in written)
        planes = sum(w["n_planes"] for w in written)
        print(f"[rooftops] {len(written)} building(s), {planes} roof planes, {faces} faces; {len(skipped)} skipped "
              f"-> {out / 'index.json'}", file=sys.stderr)
    return 0


def _options(config: str | None = None, set_: str | None = None) -> argparse.ArgumentParser:
    """The options several subcommands share (--config, --set, --quiet), as a parent parser.

    ``config`` and ``set_`` are the help texts of --config and --set (None: the
    subcommand has no such option); --quiet is always there.
    """
    p = argparse.ArgumentParser(add_help=False)
    if config is not None:
        p.add_argument("--config", type=Path, help=config)
    if set_ is not None:
        p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help=set_)
    p.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def build_parser() -> argparse.ArgumentParser:
    from rooftops.synth.buildings import ARCHETYPES

    parser = argparse.ArgumentParser(prog="rooftops", description=__doc__)
    parser.add_argument("--version", action="version", version=f"rooftops {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    seg = sub.add_parser("segment", help="find the planar segments and roof planes of a building mesh", parents=[_options(
        "YAML file with parameters (see config/config.yaml, section 'segment')",
        "override one parameter, e.g. merge.threshold=0.3")])
    seg.add_argument("mesh", type=Path, help="OBJ, PLY, OFF, STL, GLB or glTF mesh")
    seg.add_argument("-o", "--output", type=Path, required=True, help="output folder")
    seg.add_argument("--up", choices=("z", "y"), help="up axis of the input (default z)")
    seg.add_argument("--seed", type=int, help="random seed (K-means)")
    seg.set_defaults(func=_segment)

    ev = sub.add_parser("evaluate", help="score roof planes against ground-truth labels or manual counts", parents=[_options(
        "YAML file; its 'evaluate' section sets the thresholds", "override a threshold, e.g. overlap=0.6")])
    ev.add_argument("path", type=Path, help="OUTDIR of 'rooftops segment' (--labels), or a folder of them (--counts)")
    ev.add_argument("--labels", type=Path, help="ground truth: per-face roof-plane ids (.npy), or a PLY with a face property")
    ev.add_argument("--label-property", help="face property of a labelled PLY (default gt_plane)")
    ev.add_argument("--counts", type=Path, help="CSV with columns model, manual_planes[, triangles]")
    ev.add_argument("-o", "--output", type=Path, help="where evaluation.json/.md go (default: PATH)")
    ev.set_defaults(func=_evaluate)

    er = sub.add_parser("evaluate-reconstruction", help="camera and surface errors of a reconstruction of a synthetic dataset",
                        parents=[_options()])
    er.add_argument("run", type=Path, help="run folder of 'rooftops reconstruct'")
    er.add_argument("dataset", type=Path, help="the synthetic dataset ('rooftops synth' folder) the run's images came from")
    er.add_argument("-o", "--output", type=Path, help="where truth.json/.md and scene.ply (the true scene in the run's frame, "
                    "labelled, for 'rooftops evaluate --labels') go (default: RUN/truth)")
    er.set_defaults(func=_evaluate_reconstruction)

    sm = sub.add_parser("summary", help="the cross-dataset accuracy report of a workflow run (Markdown, HTML, plots)",
                        parents=[_options()])
    sm.add_argument("manifest", type=Path, help="MANIFEST.json written by the workflow (datasets, results, logs, benchmarks)")
    sm.add_argument("-o", "--output", type=Path, required=True, help="output folder (accuracy.md/.html/.png, time_per_stage.png, summary.json)")
    sm.set_defaults(func=_summary)

    tl = sub.add_parser("tiles", help="split a scene mesh into per-building tiles, each segmented on its own", parents=[_options(
        "YAML file; its 'tiles' section sets the parameters", "override, e.g. margin=6")])
    tl.add_argument("mesh", type=Path, help="z-up metric mesh of the scene (OBJ, PLY, OFF, STL, GLB or glTF)")
    tl.add_argument("-o", "--output", type=Path, required=True, help="tiles folder: tiles.json, <tile>.ply, tiles.png (replaced)")
    tl.add_argument("--points", type=Path, help="the dense points of the mesh (fused.ply of 'rooftops reconstruct', beside "
                    "mesh.ply): every building's tile is meshed again from them at full density (tiles.remesh)")
    tl.add_argument("--threads", type=int, default=0, help="worker processes meshing the tiles from the points (0: all cores)")
    tl.set_defaults(func=_tiles)

    jn = sub.add_parser("join", help="join the segmentations of the tiles into the roof planes of the scene", parents=[_options()])
    jn.add_argument("tiles", type=Path, help="tiles folder of 'rooftops tiles'")
    jn.add_argument("buildings", type=Path, help="folder of the tiles' 'rooftops segment' OUTDIRs, one per tile name")
    jn.add_argument("-o", "--output", type=Path, required=True, help="output folder (the scene's segments.ply, roofs.json, ...)")
    jn.add_argument("--reconstruction", type=Path, help="reconstruction.json of 'rooftops reconstruct' (its georeference; "
                    "the mesh's own PLY comments serve without it) or a synthetic dataset.json (its ENU origin): "
                    "roofs.geojson in WGS84 longitude/latitude")
    jn.add_argument("--mesh", type=Path, help="the mesh the tiles were cut from (default: the one tiles.json names)")
    jn.set_defaults(func=_join)

    rc = sub.add_parser("reconstruct", help="images -> cameras -> depth maps -> georeferenced mesh, on CPU", parents=[_options(
        "YAML file; its 'reconstruct' section sets the parameters", "override, e.g. dense.max_image_size=1200")])
    rc.add_argument("images", type=Path, help="folder of images (sub-folders = rig cameras)")
    rc.add_argument("-o", "--output", type=Path, required=True, help="run folder (finished stages are reused)")
    rc.add_argument("--rig", type=Path, metavar="RIG.json",
                    help="camera rig in COLMAP's rig_config.json format (images.rig; default: IMAGES/rig_config.json if there is one)")
    rc.add_argument("--gcp", type=Path, metavar="FILE",
                    help="ground control points in OpenDroneMap's gcp_list.txt format (georeference.gcp; default: a "
                         "gcp_list.txt in IMAGES or its parent, if any)")
    rc.set_defaults(func=_reconstruct)

    sy = sub.add_parser("synth", help="render a synthetic oblique UAV dataset with exact ground truth", parents=[_options(
        None, "override, e.g. rig.oblique_tilt_deg=40")])
    sy.add_argument("scene", help="an archetype, a preset (e.g. tiny, street; see synthetic/presets), or a scene YAML file")
    sy.add_argument("-o", "--output", type=Path, required=True, help="dataset folder")
    sy.add_argument("--seed", type=int, help="random seed (building parameters, clutter, textures)")
    sy.add_argument("--images", type=int, help="number of images wanted (the flight's spacings scale to it)")
    sy.add_argument("--size", help="image size WxH, e.g. 1600x1200")
    sy.add_argument("--gsd", type=float, help="ground sample distance of the nadir camera (m/px)")
    sy.add_argument("--name", help="dataset name (default: the scene's)")
    sy.set_defaults(func=_synth)

    syn = sub.add_parser("synth-building", help="write a synthetic building mesh with ground-truth plane labels (PLY)",
                         parents=[_options()])
    syn.add_argument("archetype", choices=ARCHETYPES)
    syn.add_argument("-o", "--output", type=Path, required=True, help="output PLY")
    syn.add_argument("--faces", type=int, default=50_000, help=f"approximate face count, 1 to {MAX_SYNTH_FACES:,} "
                     "(small buildings have a few dozen at least)")
    syn.add_argument("--noise", type=float, default=0.0, help="Gaussian vertex noise, fraction of the building size (0 to 1)")
    syn.add_argument("--seed", type=int, default=0, help="random seed (0 or more)")
    syn.set_defaults(func=_synth_building)

    tr = sub.add_parser("truth", help="labelled ground-truth meshes (PLY per building) of a LoD2 city model",
                        parents=[_options()])
    tr.add_argument("citymodel", type=Path, help="CityGML (.gml/.xml; 1.0, 2.0, 3.0), CityJSON (.json) or CityJSON Lines (.jsonl)")
    tr.add_argument("-o", "--output", type=Path, required=True, help="output folder: <building>.ply per building, index.json")
    tr.add_argument("--edge", type=float, default=0.1, help="target median edge length of the mesh (m; uneven: varies per polygon)")
    tr.add_argument("--noise", type=float, default=0.0, help="Gaussian vertex noise, standard deviation in metres")
    tr.add_argument("--seed", type=int, default=0, help="random seed (mesh sizing, noise)")
    tr.add_argument("--lod", default="2", help="level of detail (CityJSON: '2' takes a building's highest 2.x, e.g. 2.2)")
    tr.add_argument("--max-faces", type=int, default=3_000_000, help="skip a building whose mesh would have more faces")
    tr.set_defaults(func=_truth)
    return parser


def main(argv=None) -> int:
    from rooftops.config import ConfigError
    from rooftops.core.georef import CRSError, ScaleUnknownError
    from rooftops.core.jsonio import ArtefactError
    from rooftops.core.mesh import MeshError
    from rooftops.core.outputs import OutputError
    from rooftops.evaluate.labels import EvaluationError
    from rooftops.evaluate.manifest import SummaryError
    from rooftops.recon.errors import ReconstructError
    from rooftops.synth.citymodel import CityModelError
    from rooftops.tiles.split import TileError

    from rooftops.core.heap import keep_freed_memory

    parser = build_parser()
    args = parser.parse_args(argv)
    keep_freed_memory()
    # SIGTERM (timeout, SLURM) unwinds like Ctrl-C: the temporary outputs are removed on the way out
    previous = signal.getsignal(signal.SIGTERM)
    _arm()
    rearm = _RearmAfterImport()
    sys.meta_path.insert(0, rearm)
    try:
        return args.func(args)
    except (MeshError, ConfigError, EvaluationError, ReconstructError, SummaryError, TileError, OutputError,
            ArtefactError, ScaleUnknownError, CRSError, CityModelError) as exc:
        print(f"rooftops: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt as exc:
        signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
        print(f"rooftops: interrupted ({signal.Signals(signum).name})", file=sys.stderr, flush=True)
        return 128 + signum
    finally:
        sys.meta_path.remove(rearm)
        try:
            signal.signal(signal.SIGTERM, previous if previous is not None else signal.SIG_DFL)
        except ValueError:  # not the main thread
            pass


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
