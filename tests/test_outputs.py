"""Output folders of every subcommand: checked before any work, replaced atomically, interrupted cleanly.

For every subcommand: (1) an output path under a file exits 2 with one
``rooftops: error:`` line and writes nothing; (2) running again into the
same folder works and keeps a file of the user's (``notes.txt``); (3) an own
file of an earlier run that the new run does not write is gone (or
replaced); (4) SIGTERM / SIGINT while a command works leaves no temporary
folder and prints one line, no traceback.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from rooftops.cli import main
from rooftops.core.outputs import OutputError, atomic_file, atomic_output, check_output

from .test_truth import gable_citygml

REPO = Path(__file__).resolve().parents[1]
FACES = 3000  # the smallest building the segmentation handles quickly
SYNTH = ["tiny", "--images", "5", "--size", "160x120", "--quiet"]


def _tmp_items(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.startswith(".") and "tmp" in p.name)


# --- the smallest inputs of every subcommand ----------------------------------------------------


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    d = tmp_path_factory.mktemp("outputs")
    house = d / "house.ply"
    assert main(["synth-building", "gable", "-o", str(house), "--faces", str(FACES), "--quiet"]) == 0
    assert main(["segment", str(house), "-o", str(d / "seg"), "--quiet"]) == 0
    assert main(["tiles", str(house), "-o", str(d / "tiles"), "--quiet"]) == 0
    for t in json.loads((d / "tiles" / "tiles.json").read_text())["tiles"]:
        assert main(["segment", str(d / "tiles" / t["file"]), "-o", str(d / "buildings" / t["name"]), "--quiet"]) == 0
    manifest = {"format": "rooftops.summary_manifest", "format_version": 1, "datasets": [{"name": "house", "kind": "mesh", "archetype": "gable", "results": str(d / "seg"),
                              "reconstruction": None, "manual_planes": 2, "logs": [], "benchmarks": {}}]}
    (d / "manifest.json").write_text(json.dumps(manifest))
    (d / "city.gml").write_text(gable_citygml())
    return d


def _argv(command: str, d: Path, out: Path) -> list[str]:
    """The command line of ``command`` writing into ``out`` (inputs of ``d``; they need not exist for (1))."""
    return {
        "segment": ["segment", str(d / "house.ply"), "-o", str(out), "--quiet"],
        "evaluate": ["evaluate", str(d / "seg"), "--labels", str(d / "house.ply"), "-o", str(out), "--quiet"],
        "summary": ["summary", str(d / "manifest.json"), "-o", str(out), "--quiet"],
        "tiles": ["tiles", str(d / "house.ply"), "-o", str(out), "--quiet"],
        "join": ["join", str(d / "tiles"), str(d / "buildings"), "-o", str(out), "--quiet"],
        "reconstruct": ["reconstruct", str(d / "images"), "-o", str(out), "--quiet"],
        "synth": ["synth", *SYNTH, "-o", str(out)],
        "synth-building": ["synth-building", "gable", "-o", str(out), "--faces", "500", "--quiet"],
        "truth": ["truth", str(d / "city.gml"), "-o", str(out), "--edge", "0.5", "--quiet"],
    }[command]


COMMANDS = ["segment", "evaluate", "summary", "tiles", "join", "reconstruct", "synth", "synth-building", "truth"]


# --- (1) an output path that cannot be written: exit 2 before any work ------------------------------


@pytest.mark.parametrize("command", COMMANDS)
def test_output_under_a_file_exits_2_and_writes_nothing(tmp_path, capsys, command):
    blocker = tmp_path / "notes.txt"
    blocker.write_text("mine")
    out = blocker / ("out.ply" if command == "synth-building" else "out")
    t0 = time.perf_counter()
    assert main(_argv(command, tmp_path, out)) == 2
    assert time.perf_counter() - t0 < 20  # refused before any work (imports only)
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("rooftops: error: ") and "is a file, not a folder" in lines[0], lines
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.txt"] and blocker.read_text() == "mine"


@pytest.mark.parametrize("command", ["segment", "synth-building"])
def test_file_for_folder_and_folder_for_file(tmp_path, capsys, command):
    (tmp_path / "a.txt").write_text("mine")
    (tmp_path / "d").mkdir()
    out = tmp_path / ("d" if command == "synth-building" else "a.txt")
    assert main(_argv(command, tmp_path, out)) == 2
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line.startswith(f"rooftops: error: {out}: ")
    assert (tmp_path / "a.txt").read_text() == "mine" and not any((tmp_path / "d").iterdir())


def test_check_output_cases(tmp_path):
    (tmp_path / "f").write_text("x")
    check_output(tmp_path / "new" / "deeper", "dir")
    check_output(tmp_path / "f", "file")
    for path, kind, message in ((tmp_path / "f", "dir", "exists and is not a folder"),
                                (tmp_path, "file", "is a folder"),
                                (tmp_path / "f" / "x" / "y", "dir", "is a file, not a folder")):
        with pytest.raises(OutputError, match=message):
            check_output(path, kind)
    if os.geteuid() != 0:  # root writes anywhere
        ro = tmp_path / "ro"
        ro.mkdir()
        ro.chmod(0o555)
        try:
            with pytest.raises(OutputError, match="permission denied"):
                check_output(ro / "out", "dir")
        finally:
            ro.chmod(0o755)


# --- (2) + (3) running again into the same folder ---------------------------------------------------

#: per command: an own output of an earlier run that the second run does not write
#: (None: the second run writes every own output again; the planted file must be replaced)
STALE = {
    "segment": ("evaluation.json", True),    # an evaluation of the earlier segmentation
    "evaluate": ("evaluation.png", False),
    "summary": ("time_per_stage.png", False),
    "tiles": ("b007.ply", True),              # a tile the new run does not cut
    "join": ("roofs_local.geojson", True),    # written only with --reconstruction
    "synth": ("images/nadir/9999.jpg", True),  # an image of a longer flight
    "synth-building": (None, False),
    "truth": ("index.json", False),
}


@pytest.mark.parametrize("command", [c for c in COMMANDS if c != "reconstruct"])
def test_rerun_keeps_user_files_and_drops_stale_outputs(inputs, tmp_path, command):
    out = tmp_path / ("house.ply" if command == "synth-building" else "out")
    assert main(_argv(command, inputs, out)) == 0
    first = sorted(p.relative_to(out).as_posix() for p in out.rglob("*")) if out.is_dir() else None
    notes = (out.parent if command == "synth-building" else out) / "notes.txt"
    notes.write_text("mine")
    stale, gone = STALE[command]
    if stale is not None:
        (out / stale).parent.mkdir(parents=True, exist_ok=True)
        (out / stale).write_text("stale")
    else:
        out.write_text("stale")
    argv = _argv(command, inputs, out)
    if command == "segment":
        argv += ["--set", "render.enabled=false"]  # the pictures of the first run are stale too
    assert main(argv) == 0
    assert notes.read_text() == "mine"
    assert not _tmp_items(out.parent) and (not out.is_dir() or not _tmp_items(out))
    if stale is None:
        assert out.read_bytes()[:3] == b"ply"
    elif gone:
        assert not (out / stale).exists()
    else:
        assert (out / stale).read_bytes() != b"stale"
    if command == "segment":
        assert not (out / "segments.png").exists() and not (out / "roofs.png").exists()
        assert (out / "roofs.json").exists()
    if first is not None and command not in ("segment",):
        now = sorted(p.relative_to(out).as_posix() for p in out.rglob("*"))
        assert now == sorted(first + ["notes.txt"])


def test_reconstruct_stage_rerun(tmp_path, capsys):
    """A stage's folder is its own as a whole; the run folder keeps the user's files."""
    from rooftops.recon.stages import StageRunner

    runner = StageRunner(tmp_path, quiet=True)
    (tmp_path / "notes.txt").write_text("mine")
    with runner.stage("mesh", {"a": 1}) as (tmp, stats):
        (tmp / "old.ply").write_text("ply")
    with runner.stage("mesh", {"a": 2}) as (tmp, stats):
        (tmp / "mesh.ply").write_text("ply")
    assert sorted(p.name for p in (tmp_path / "mesh").iterdir()) == ["mesh.ply", "stage.json"]
    assert (tmp_path / "notes.txt").read_text() == "mine" and not _tmp_items(tmp_path)
    with pytest.raises(KeyboardInterrupt):
        with runner.stage("mesh", {"a": 3}) as (tmp, stats):
            (tmp / "half.ply").write_text("p")
            raise KeyboardInterrupt
    assert sorted(p.name for p in (tmp_path / "mesh").iterdir()) == ["mesh.ply", "stage.json"]
    assert not _tmp_items(tmp_path)


def test_atomic_output_failure_changes_nothing(tmp_path):
    out = tmp_path / "out"
    with atomic_output(out, "evaluate") as tmp:
        (tmp / "evaluation.json").write_text("1")
    with pytest.raises(RuntimeError):
        with atomic_output(out, "evaluate") as tmp:
            (tmp / "evaluation.json").write_text("2")
            raise RuntimeError("boom")
    assert (out / "evaluation.json").read_text() == "1" and not _tmp_items(tmp_path)
    with pytest.raises(RuntimeError):
        with atomic_file(tmp_path / "x.ply") as t:
            t.write_text("half")
            raise RuntimeError("boom")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


# --- (4) signals --------------------------------------------------------------------------------------


@pytest.mark.slow  # the scene of 'synth tiny' takes seconds to build before anything is written
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_signal_leaves_no_temporary_folder(tmp_path, sig):
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO), os.environ.get("PYTHONPATH")])))
    # SIGINT back to its default in the child: a test run started in the background by a shell
    # inherits SIGINT ignored, and Python then installs no KeyboardInterrupt handler
    proc = subprocess.Popen([sys.executable, "-m", "rooftops", "synth", "tiny", "-o", str(out), "--quiet"],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        deadline = time.monotonic() + 60
        while not _tmp_items(tmp_path) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, "synth finished before it could be interrupted"
        time.sleep(0.3)  # rendering
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + sig, err
    assert "Traceback" not in err
    assert err.strip().splitlines() == [f"rooftops: interrupted ({signal.Signals(sig).name})"], err
    assert not _tmp_items(tmp_path) and not out.exists()
