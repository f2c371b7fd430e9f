"""Bad input never crashes, blows up or lies (issue 16).

Every case: exit code 2, one ``rooftops: error:`` line naming the file or key
and the problem, no traceback, nothing written to the output path; the cases
that used to allocate by a label id, a size or a coordinate run in a child
process under a 3 GiB address-space limit (a regression fails with a
MemoryError there instead of swapping the machine) and report their peak
memory.  Inputs are tiny: one ~1,500-face gable segmented once.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

from rooftops.cli import main
from rooftops.core.plyio import read_ply, write_labelled_ply, write_ply
from rooftops.synth.buildings import building_mesh

REPO = Path(__file__).resolve().parents[1]


def fails(capsys, args, *needles, out=None):
    """Run ``rooftops ARGS`` in-process: exit 2, stderr one ``rooftops: error:`` line holding every needle."""
    try:
        code = main(args)
    except SystemExit as exc:  # argparse
        code = exc.code
    err = capsys.readouterr().err
    assert code == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rooftops: error: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in lines[0], lines[0]
    if out is not None:
        assert not Path(out).exists(), f"{out} was written"
    return lines[0]


@pytest.fixture(scope="module")
def seg(tmp_path_factory):
    """A segmented small gable (OUTDIR ``out``), its labelled mesh, and the labels as .npy."""
    d = tmp_path_factory.mktemp("bad_input")
    b = building_mesh("gable", target_faces=2000, seed=1)
    write_labelled_ply(d / "gable.ply", b.vertices, b.faces, {"gt_plane": b.plane})
    np.save(d / "labels.npy", b.plane)
    assert main(["segment", str(d / "gable.ply"), "-o", str(d / "out"), "--quiet", "--set", "render.enabled=false"]) == 0
    (d / "results").mkdir()
    os.symlink(d / "out", d / "results" / "gable")
    (d / "norender.yaml").write_text("segment:\n  render:\n    enabled: false\n")  # evaluations without evaluation.png
    return d


# --- 1. evaluate --labels --------------------------------------------------------------------


def test_label_ids_below_minus_one_are_refused(seg, tmp_path, capsys):
    label = np.load(seg / "labels.npy")
    label[3] = -5
    np.save(tmp_path / "neg.npy", label)
    ev = tmp_path / "ev"
    fails(capsys, ["evaluate", str(seg / "out"), "--labels", str(tmp_path / "neg.npy"), "-o", str(ev), "--quiet"],
          "neg.npy", "below -1", "face 3: -5", out=ev)
    m = read_ply(seg / "gable.ply")
    write_labelled_ply(tmp_path / "neg.ply", m.vertices, m.faces, {"gt_plane": label})
    fails(capsys, ["evaluate", str(seg / "out"), "--labels", str(tmp_path / "neg.ply"), "-o", str(ev), "--quiet"],
          "neg.ply", "'gt_plane'", "below -1", out=ev)


def test_non_integer_float_labels_are_refused_integer_valued_ones_read(seg, tmp_path, capsys):
    m = read_ply(seg / "gable.ply")
    label = m.face_label("gt_plane")
    write_labelled_ply(tmp_path / "half.ply", m.vertices, m.faces, {"gt_plane": label.astype(np.float32) - 0.5})
    ev = tmp_path / "ev"
    fails(capsys, ["evaluate", str(seg / "out"), "--labels", str(tmp_path / "half.ply"), "-o", str(ev), "--quiet"],
          "half.ply", "non-integer", "-0.5", out=ev)
    write_labelled_ply(tmp_path / "whole.ply", m.vertices, m.faces, {"gt_plane": label.astype(np.float32)})
    assert main(["evaluate", str(seg / "out"), "--labels", str(tmp_path / "whole.ply"), "-o", str(ev), "--quiet",
                 "--config", str(seg / "norender.yaml")]) == 0
    write_labelled_ply(tmp_path / "huge.ply", m.vertices, m.faces, {"gt_plane": np.where(label >= 0, 1e30, -1.0)})
    fails(capsys, ["evaluate", str(seg / "out"), "--labels", str(tmp_path / "huge.ply"), "-o", str(tmp_path / "e2"),
                   "--quiet"], "huge.ply", "too large", out=tmp_path / "e2")


def test_ground_truth_in_another_frame_is_an_error_not_a_score(seg, tmp_path, capsys):
    ev = tmp_path / "ev"
    m = read_ply(seg / "gable.ply")  # the same faces, moved: compared face by face
    write_labelled_ply(tmp_path / "moved.ply", m.vertices + [1000.0, 0, 0], m.faces, {"gt_plane": m.face_label("gt_plane")})
    fails(capsys, ["evaluate", str(seg / "out"), "--labels", str(tmp_path / "moved.ply"), "-o", str(ev), "--quiet"],
          "moved.ply", "do not overlap", "transfer_max_distance", out=ev)
    other = building_mesh("gable", target_faces=1200, seed=5)  # another meshing, moved: labels by closest point
    write_labelled_ply(tmp_path / "other.ply", other.vertices + [0, 0, 500.0], other.faces, {"gt_plane": other.plane})
    fails(capsys, ["evaluate", str(seg / "out"), "--labels", str(tmp_path / "other.ply"), "-o", str(ev), "--quiet"],
          "other.ply", "do not overlap", out=ev)


def test_a_plane_id_per_face_is_refused_before_the_overlap_table(seg, tmp_path, capsys, monkeypatch):
    import rooftops.evaluate.labels as labels

    monkeypatch.setattr(labels, "MAX_TABLE", 1000)  # (50 million cells by default: 400 MB)
    n = len(read_ply(seg / "gable.ply").faces)
    np.save(tmp_path / "face_ids.npy", np.arange(n) * 7)
    ev = tmp_path / "ev"
    fails(capsys, ["evaluate", str(seg / "out"), "--labels", str(tmp_path / "face_ids.npy"), "-o", str(ev), "--quiet"],
          f"face_ids.npy: {n} distinct true plane ids", "are these plane labels", out=ev)


# --- 2. evaluate: thresholds, counts CSV, roofs.json -------------------------------------------


@pytest.mark.parametrize("setting, message", [
    ("overlap=2", "overlap: 2.0 is out of range"),
    ("overlap=nan", "overlap: nan is not allowed"),
    ("relation=0", "relation: 0.0 is out of range"),
    ("transfer_max_distance=inf", "transfer_max_distance: inf is not allowed"),
])
def test_evaluate_thresholds_are_checked(seg, tmp_path, capsys, setting, message):
    ev = tmp_path / "ev"
    fails(capsys, ["evaluate", str(seg / "out"), "--labels", str(seg / "labels.npy"), "-o", str(ev), "--set", setting,
                   "--quiet"], message, out=ev)


@pytest.mark.parametrize("content, message", [
    (b"model,manual_planes\ngable,-2\n", "line 2: negative count"),
    (b"model,manual_planes,triangles\ngable,2,-5\n", "triangles -5"),
    ("model,manual_planes\ngäble,2\n".encode("latin-1"), "line 2: not UTF-8 text"),
    (bytes(range(256)) * 4, "binary content"),
    (b"model,manual_planes\ngable,2\ngable,3\n", "line 3: model 'gable' again (first on line 2)"),
    (b'model,manual_planes\n"gable,2\n', "not a valid CSV (unexpected end of data)"),  # an unterminated quote
])
def test_bad_counts_csv(seg, tmp_path, capsys, content, message):
    csv = tmp_path / "counts.csv"
    csv.write_bytes(content)
    ev = tmp_path / "ev"
    fails(capsys, ["evaluate", str(seg / "results"), "--counts", str(csv), "-o", str(ev), "--quiet"], "counts.csv",
          message, out=ev)


def test_counts_folder_list_roofs_and_bom(seg, tmp_path, capsys):
    ev = tmp_path / "ev"
    (tmp_path / "counts").mkdir()
    fails(capsys, ["evaluate", str(seg / "results"), "--counts", str(tmp_path / "counts"), "-o", str(ev), "--quiet"],
          "counts: is a folder", out=ev)
    csv = tmp_path / "bom.csv"
    csv.write_bytes("model,manual_planes\ngable,2\n".encode("utf-8-sig"))  # Excel's "CSV UTF-8"
    assert main(["evaluate", str(seg / "results"), "--counts", str(csv), "-o", str(ev), "--quiet"]) == 0
    assert json.loads((ev / "evaluation.json").read_text())["models"][0]["manual_planes"] == 2
    import shutil

    broken = tmp_path / "results" / "gable"
    shutil.copytree(seg / "out", broken)
    (broken / "roofs.json").write_text("[]")
    fails(capsys, ["evaluate", str(tmp_path / "results"), "--counts", str(csv), "-o", str(tmp_path / "e2"), "--quiet"],
          "roofs.json: holds a JSON list, expected a JSON object", out=tmp_path / "e2")


# --- 3. parameters and sizes ----------------------------------------------------------------------


@pytest.mark.parametrize("args, message", [
    (["--set", "curvature.radius_factor=inf"], "curvature.radius_factor: inf is not allowed"),
    (["--set", "merge.threshold=nan"], "merge.threshold: nan is not allowed"),
    (["--set", "render.width=20000"], "render.width: 20000 is out of range: it must be in [1, 8192] px"),
    (["--set", "render.height=15000"], "render.height: 15000 is out of range"),
])
def test_segment_parameters_are_checked(seg, tmp_path, capsys, args, message):
    out = tmp_path / "out"
    fails(capsys, ["segment", str(seg / "gable.ply"), "-o", str(out), "--quiet"] + args, message, out=out)


@pytest.mark.parametrize("args, message", [
    (["--faces", "0"], "--faces 0: out of range: it must be in [1, 5,000,000]"),
    (["--faces", "-5"], "--faces -5: out of range"),
    (["--faces", "100000000"], "--faces 100000000: out of range"),
    (["--noise", "-1"], "--noise -1.0: out of range"),
    (["--noise", "nan"], "--noise nan: out of range"),
    (["--seed", "-3"], "--seed -3: out of range"),
])
def test_synth_building_sizes_are_bounded(tmp_path, capsys, args, message):
    out = tmp_path / "b.ply"
    fails(capsys, ["synth-building", "gable", "-o", str(out), "--quiet"] + args, message, out=out)


@pytest.mark.parametrize("args, message", [
    (["--images", "0"], "--images 0: out of range"),
    (["--images", "100000000"], "flight.images: 100000000 is out of range"),
    (["--set", "flight.images=-1"], "flight.images: -1 is out of range"),
])
def test_synth_image_counts_are_bounded(tmp_path, capsys, args, message):
    out = tmp_path / "ds"
    fails(capsys, ["synth", "gable", "-o", str(out), "--quiet"] + args, message, out=out)


def test_a_flight_plan_of_millions_of_images_is_refused():
    from rooftops.config import ConfigError, FlightConfig, RigConfig
    from rooftops.synth.flight import MAX_IMAGES, flight_plan

    with pytest.raises(ConfigError, match=f"more than {MAX_IMAGES:,}"):
        flight_plan([0, 0], [20, 20], RigConfig(), FlightConfig(gsd=1e-5))
    # asked for 30 images at that GSD: a small grid about the centre, planned at once
    plan = flight_plan([0, 0], [20, 20], RigConfig(), FlightConfig(gsd=1e-5, images=30))
    assert plan.n_images <= 30


# --- 4. tiles and coordinates -----------------------------------------------------------------


def test_tiles_cell_size_nan(seg, tmp_path, capsys):
    out = tmp_path / "tiles"
    fails(capsys, ["tiles", str(seg / "gable.ply"), "-o", str(out), "--set", "cell_size=nan", "--quiet"],
          "cell_size: nan is not allowed", out=out)


def test_float32_utm_coordinates_too_coarse_for_the_edges(seg, tmp_path, capsys):
    import plyfile

    m = read_ply(seg / "gable.ply")

    def float32_ply(path, vertices):
        vert = np.empty(len(vertices), dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
        vert["x"], vert["y"], vert["z"] = vertices.T
        face = np.empty(len(m.faces), dtype=[("vertex_indices", "i4", (3,))])
        face["vertex_indices"] = m.faces
        plyfile.PlyData([plyfile.PlyElement.describe(vert, "vertex"), plyfile.PlyElement.describe(face, "face")]).write(str(path))

    float32_ply(tmp_path / "utm.ply", m.vertices + [500_000.0, 5_700_000.0, 0])  # 0.5 m steps at y = 5.7e6
    out = tmp_path / "out"
    fails(capsys, ["segment", str(tmp_path / "utm.ply"), "-o", str(out), "--quiet"], "utm.ply",
          "precision of the input is too coarse for its coordinates", "steps of 0.5", out=out)
    float32_ply(tmp_path / "local.ply", m.vertices)  # float32 near the origin: fine
    assert np.allclose(read_ply(tmp_path / "local.ply").vertices, m.vertices, atol=1e-4)


# --- 5. configuration files ---------------------------------------------------------------------


@pytest.mark.parametrize("content, message", [
    (bytes(range(256)), "not a YAML configuration file (binary content)"),
    (b"segmnet:\n  merge:\n    threshold: 0.3\n", "unknown section 'segmnet' (did you mean 'segment'?"),
    (b"segment: 3\n", "section 'segment' must be a mapping, got 3"),
    (b"segment:\n  merg:\n    threshold: 0.3\n", "unknown configuration key 'segment.merg' (did you mean 'merge'?"),
])
def test_bad_config_files(seg, tmp_path, capsys, content, message):
    cfg = tmp_path / "c.yaml"
    cfg.write_bytes(content)
    out = tmp_path / "out"
    fails(capsys, ["segment", str(seg / "gable.ply"), "-o", str(out), "--config", str(cfg), "--quiet"], "c.yaml",
          message, out=out)


def test_config_folder(seg, tmp_path, capsys):
    out = tmp_path / "out"
    fails(capsys, ["evaluate", str(seg / "out"), "--labels", str(seg / "labels.npy"), "-o", str(out), "--config",
                   str(tmp_path), "--quiet"], "is a folder, not a YAML configuration file", out=out)


# --- 6. mesh files, reconstruct ------------------------------------------------------------------


def test_ply_renamed_obj(seg, tmp_path, capsys):
    (tmp_path / "mesh.obj").write_bytes((seg / "gable.ply").read_bytes())
    out = tmp_path / "out"
    fails(capsys, ["segment", str(tmp_path / "mesh.obj"), "-o", str(out), "--quiet"],
          "mesh.obj: not a valid OBJ file (its content looks like PLY; rename it .ply)", out=out)


def test_obj_relative_indices_count_back_from_the_last_vertex_read(tmp_path):
    from rooftops.core.mesh import MeshError, read_mesh

    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [5, 5, 5], [6, 5, 5], [5, 6, 5], [7, 7, 7]], float)
    text = "".join(f"v {x} {y} {z}\n" for x, y, z in v[:3]) + "f -3 -2 -1\n"
    text += "".join(f"v {x} {y} {z}\n" for x, y, z in v[3:6]) + "f -3 -2 -1\nf 1/1/1 4//2 -1\n"
    text += "v 7 7 7\nf 4 5 6 7\n"  # a quad, fan-triangulated
    (tmp_path / "rel.obj").write_text(text)
    vertices, faces = read_mesh(tmp_path / "rel.obj")
    assert np.array_equal(vertices, v)  # every vertex, in file order
    assert faces.tolist() == [[0, 1, 2], [3, 4, 5], [0, 3, 5], [3, 4, 5], [3, 5, 6]]
    plain = "".join(f"v {x} {y} {z}\r\n" for x, y, z in v) + "f 1 2 3\r\nf 4/1 5/2 6/3\r\n"  # the vectorised reader
    (tmp_path / "plain.obj").write_text(plain)
    vertices, faces = read_mesh(tmp_path / "plain.obj")
    assert np.array_equal(vertices, v) and faces.tolist() == [[0, 1, 2], [3, 4, 5]]
    for body, message in [("f 0 1 2\n", "face corner 0"), ("f -4 -2 -1\n", "refers back past the first vertex"),
                          ("f 1 2 9\n", "line 4: face corner 9 refers to a vertex that does not exist")]:
        (tmp_path / "bad.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n" + body)
        with pytest.raises(MeshError, match=message):
            read_mesh(tmp_path / "bad.obj")


def test_truncated_files_say_so(seg, tmp_path, capsys):
    import trimesh

    data = (seg / "gable.ply").read_bytes()
    n = len(read_ply(seg / "gable.ply").faces)
    (tmp_path / "cut.ply").write_bytes(data[:-500])
    out = tmp_path / "out"
    fails(capsys, ["segment", str(tmp_path / "cut.ply"), "-o", str(out), "--quiet"],
          f"cut.ply: truncated: the header declares {n} faces, the file ends after", out=out)
    m = read_ply(seg / "gable.ply")
    write_ply(tmp_path / "ascii.ply", m.vertices, m.faces, ascii=True)
    (tmp_path / "cut_ascii.ply").write_bytes((tmp_path / "ascii.ply").read_bytes()[:-500])
    fails(capsys, ["segment", str(tmp_path / "cut_ascii.ply"), "-o", str(out), "--quiet"],
          f"truncated: the header declares {n} faces", out=out)  # and no numpy warning on stderr
    mesh = trimesh.Trimesh(m.vertices, m.faces, process=False)
    for ext, message in [("off", f"truncated: the header declares {len(m.vertices)} vertices and {n} faces"),
                         ("stl", f"not a valid STL file: truncated or damaged (a binary STL, its header declares {n} triangles")]:
        mesh.export(tmp_path / f"whole.{ext}")
        raw = (tmp_path / f"whole.{ext}").read_bytes()
        for cut in (len(raw) // 2, len(raw) - 7):
            (tmp_path / f"cut.{ext}").write_bytes(raw[:cut])
            line = fails(capsys, ["segment", str(tmp_path / f"cut.{ext}"), "-o", str(out), "--quiet"], f"cut.{ext}",
                         message, out=out)
            assert "list index out of range" not in line and "unexpected length" not in line


def test_reconstruct_input_errors_leave_no_run_folder(tmp_path, capsys):
    import cv2

    (tmp_path / "empty").mkdir()
    run = tmp_path / "run"
    fails(capsys, ["reconstruct", str(tmp_path / "empty"), "-o", str(run), "--quiet"], "no images found", out=run)
    images = tmp_path / "images"
    images.mkdir()
    cv2.imwrite(str(images / "a.jpg"), np.full((240, 320, 3), 128, np.uint8))
    os.symlink(tmp_path / "nowhere" / "b.jpg", images / "b.jpg")
    fails(capsys, ["reconstruct", str(images), "-o", str(run), "--quiet"],
          "b.jpg: broken link (to ", "which does not exist", out=run)
    from rooftops.config import ReconstructConfig
    from rooftops.recon.images import scan_images

    cv2.imwrite(str(images / "c.jpg"), np.full((240, 320, 3), 90, np.uint8))
    cv2.imwrite(str(images / "d.jpg"), np.full((240, 320, 3), 30, np.uint8))
    skipped = dict(scan_images(images, ReconstructConfig().images).skipped)  # three usable images: a warning
    assert skipped == {"b.jpg": f"broken link (to {tmp_path / 'nowhere' / 'b.jpg'}, which does not exist)"}


# --- 7. the workflow's dataset names ----------------------------------------------------------------


def test_dataset_names_of_the_workflow(tmp_path):
    from rooftops.evaluate.manifest import (
        count_images,
        dataset_name_problem,
        flight_name,
    )

    for name in ("summary", "benchmarks", "config", "Summary"):
        assert "reserved" in dataset_name_problem(name)
    assert "not a valid dataset name" in dataset_name_problem("bad name")
    assert dataset_name_problem("north") is None
    (tmp_path / "north" / "images").mkdir(parents=True)
    assert flight_name(tmp_path / "north" / "images") == "north"  # as OpenDroneMap names the project
    assert flight_name(tmp_path / "north") == "north"
    assert count_images(tmp_path / "north") == 0
    (tmp_path / "north" / "images" / "0001.JPG").write_bytes(b"")
    (tmp_path / "north" / "notes.txt").write_text("")
    assert count_images(tmp_path / "north", ".jpg,.png") == 1


def _refused_dry_run(tmp_path, cfg: dict) -> str:
    """The output of a dry run of the workflow with configuration ``cfg`` in ``tmp_path``, which must fail."""
    import yaml

    (tmp_path / "config.yaml").write_text(yaml.safe_dump(cfg))
    proc = subprocess.run([sys.executable, "-m", "snakemake", "-s", str(REPO / "Snakefile"), "--directory", str(tmp_path),
                           "--cores", "1", "--dry-run", "--configfile", str(tmp_path / "config.yaml")],
                          cwd=REPO, capture_output=True, text=True, timeout=120)
    assert proc.returncode != 0
    return proc.stdout + proc.stderr


def test_workflow_refuses_a_reserved_dataset_name(tmp_path):
    import yaml

    cfg = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    cfg["synthetic"].update(presets=["tiny"], images=None, size=None, gsd=None)
    (tmp_path / "flight" / "images").mkdir(parents=True)
    (tmp_path / "flight" / "images" / "0001.jpg").write_bytes(b"")
    (tmp_path / "samples.tsv").write_text("name\timages\nbenchmarks\tflight/images\n")
    cfg["samples"] = str(tmp_path / "samples.tsv")
    out = _refused_dry_run(tmp_path, cfg)
    assert "line 2, column 'name': 'benchmarks' is reserved: results/benchmarks" in out, out[-2000:]



@pytest.mark.parametrize("value, message", [(-1.0, "tiles.cell_size: -1"), (float("nan"), "tiles.cell_size: nan")])
def test_workflow_config_ranges_and_nan_stop_the_dry_run(tmp_path, value, message):
    """The generated schema refuses out-of-range values and NaN (a finite-number clause: NaN compares false
    with every bound) at the dry run, before any job."""
    import yaml

    cfg = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    cfg["synthetic"].update(presets=["tiny"], images=None, size=None, gsd=None)
    cfg["tiles"]["cell_size"] = value
    out = _refused_dry_run(tmp_path, cfg)
    assert "cell_size" in out and ("nan" in out or "-1" in out), out[-2000:]
    assert not (tmp_path / "results").exists()

# --- end to end: a real process, no traceback; the blow-up cases under a memory limit -----------------


CHILD = textwrap.dedent('''
    import json, resource, sys, tracemalloc
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))  # a regression: MemoryError, not a swapped machine
    from rooftops.cli import main

    cases, report = json.loads(sys.argv[1]), sys.argv[2]
    main(cases.pop(0)[1])  # warm-up: imports and caches are not the cases' memory
    results = {}
    for name, args in cases:
        base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        tracemalloc.start()
        code = main(args)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        results[name] = {"code": code, "traced_mib": peak / 2**20,
                         "rss_growth_mib": (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) / 1024}
        with open(report, "w") as fh:  # after every case: a crash still shows which case it was
            json.dump(results, fh)
''')

#: the most memory (MiB, numpy's allocations as tracemalloc sees them, and growth of the peak RSS) a blow-up case may take
MEMORY_CAP_MIB = 200


def test_blow_up_cases_run_in_bounded_memory(seg, tmp_path):
    """Label ids near 1e12 and 2e9 (arrays were sized by them: 7 TiB, 16 GiB), a mesh scaled by 1e30 (the ground
    filter segfaulted), 1e8 faces, a 20000 x 15000 render: each in bounded memory, the ids scored as their small twins."""
    m = read_ply(seg / "gable.ply")
    label = m.face_label("gt_plane")
    np.save(tmp_path / "ids_1e12.npy", np.where(label >= 0, label + 10**12, -1))
    write_labelled_ply(tmp_path / "ids_2e9.ply", m.vertices, m.faces, {"gt_plane": np.where(label >= 0, label + 2 * 10**9, -1)})
    write_ply(tmp_path / "huge.ply", m.vertices * 1e30, m.faces)
    out, quiet = str(seg / "out"), ["--quiet", "--config", str(seg / "norender.yaml")]
    cases = [
        ("warm-up", ["evaluate", out, "--labels", str(seg / "labels.npy"), "-o", str(tmp_path / "ev0")] + quiet),
        ("ids 1e12", ["evaluate", out, "--labels", str(tmp_path / "ids_1e12.npy"), "-o", str(tmp_path / "ev1")] + quiet),
        ("ids 2e9", ["evaluate", out, "--labels", str(tmp_path / "ids_2e9.ply"), "-o", str(tmp_path / "ev2")] + quiet),
        ("tiles 1e30", ["tiles", str(tmp_path / "huge.ply"), "-o", str(tmp_path / "tiles"), "--quiet"]),
        ("faces 1e8", ["synth-building", "gable", "-o", str(tmp_path / "b.ply"), "--faces", "100000000", "--quiet"]),
        ("render 20000", ["segment", str(seg / "gable.ply"), "-o", str(tmp_path / "s"), "--set", "render.width=20000",
                          "--set", "render.height=15000", "--quiet"]),
    ]
    report = tmp_path / "report.json"
    proc = subprocess.run([sys.executable, "-c", CHILD, json.dumps(cases), str(report)], cwd=REPO, capture_output=True,
                          text=True, timeout=300)
    results = json.loads(report.read_text()) if report.exists() else {}
    assert proc.returncode == 0 and len(results) == len(cases) - 1, (results, proc.stderr[-3000:])
    assert "Traceback" not in proc.stderr
    errors = [line for line in proc.stderr.splitlines() if line.startswith("rooftops: error: ")]
    assert len(errors) == 3 and len(proc.stderr.strip().splitlines()) == 3, proc.stderr
    assert "huge.ply: coordinates up to 1.9e+31" in errors[0] and "--faces 100000000" in errors[1]
    assert "render.width: 20000 is out of range" in errors[2]
    expected = {"ids 1e12": 0, "ids 2e9": 0, "tiles 1e30": 2, "faces 1e8": 2, "render 20000": 2}
    for name, r in results.items():
        assert r["code"] == expected[name], (name, r)
        assert r["traced_mib"] < MEMORY_CAP_MIB and r["rss_growth_mib"] < MEMORY_CAP_MIB, (name, r)
    for p in ("tiles", "b.ply", "s"):
        assert not (tmp_path / p).exists()
    # the large ids are scored like the small ones, and reported as themselves
    small = json.loads((tmp_path / "ev0" / "evaluation.json").read_text())["scores"]
    for folder, offset in (("ev1", 10**12), ("ev2", 2 * 10**9)):
        big = json.loads((tmp_path / folder / "evaluation.json").read_text())["scores"]
        assert (big["completeness"], big["correctness"], big["n_truth"]) == (
            small["completeness"], small["correctness"], small["n_truth"])
        assert [t["id"] for t in big["truth_planes"]] == [t["id"] + offset for t in small["truth_planes"]]


def test_end_to_end_no_traceback(seg, tmp_path):
    """Two real processes: a binary counts CSV and a PLY named .obj give exit 2 and one error line."""
    (tmp_path / "counts.csv").write_bytes(b"\x00\x01\x02 model,manual_planes")
    (tmp_path / "mesh.obj").write_bytes((seg / "gable.ply").read_bytes())
    for args in (["evaluate", str(seg / "results"), "--counts", str(tmp_path / "counts.csv"), "-o", str(tmp_path / "ev")],
                 ["segment", str(tmp_path / "mesh.obj"), "-o", str(tmp_path / "out")]):
        proc = subprocess.run([sys.executable, "-m", "rooftops"] + args, cwd=REPO, capture_output=True, text=True, timeout=120)
        assert proc.returncode == 2, proc.stderr
        lines = proc.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("rooftops: error: ") and "Traceback" not in proc.stderr, proc.stderr
    assert not (tmp_path / "ev").exists() and not (tmp_path / "out").exists()


# --- the segmentation: a fan of slivers, a mesh read with the wrong up axis -------------------------

FAN_CHILD = textwrap.dedent('''
    import resource, sys
    resource.setrlimit(resource.RLIMIT_AS, (3 << 30, 3 << 30))
    import numpy as np
    from rooftops.segment.pipeline import segment_mesh

    n = 20000  # a disc fan-triangulated around its centre: one vertex of 20,000 faces
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)
    v = np.vstack([[0.0, 0.0, 3.0], np.c_[10 * np.cos(t), 10 * np.sin(t), np.full(n, 3.0)]])
    f = np.c_[np.zeros(n, int), 1 + np.arange(n), 1 + (np.arange(n) + 1) % n]
    base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    seg = segment_mesh(v, f)
    grown = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) / 1024
    print(len(seg.segments), round(grown))
''')


def test_a_fan_of_slivers_is_segmented_in_bounded_memory():
    """A fan of 20,000 slivers around one vertex (the median edge is a 10 m spoke: balls of a few median
    edges held the whole mesh, and the bilateral filter 4e8 face pairs; over 6 GB): bounded, one plane."""
    proc = subprocess.run([sys.executable, "-c", FAN_CHILD], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    segments, grown_mib = map(int, proc.stdout.split())
    assert segments == 1
    assert grown_mib < 1500


def test_a_y_up_mesh_read_as_z_up_gets_a_hint(capsys):
    from rooftops.core.progress import Progress
    from rooftops.segment.pipeline import segment_mesh, up_axis_hint
    from rooftops.segment.s1_intake import intake

    from rooftops.core.topology import face_normals

    b = building_mesh("gable", target_faces=2000, seed=1)
    n, _ = face_normals(b.vertices, b.faces)
    faces = b.faces[n[:, 2] > -0.5]  # open, as a reconstruction is: no ground surface facing down
    y_up = b.vertices @ np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # (x, y, z) -> (x, z, -y)
    assert up_axis_hint(intake(b.vertices, faces).mesh, "z") is None
    assert up_axis_hint(intake(y_up, faces, up="y").mesh, "y") is None
    hint = up_axis_hint(intake(y_up, faces).mesh, "z")
    assert hint is not None and "--up y" in hint
    segment_mesh(y_up, faces, progress=Progress(), name="gable_y_up.ply")
    assert "warning: gable_y_up.ply:" in capsys.readouterr().err
