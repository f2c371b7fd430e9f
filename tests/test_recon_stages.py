"""StageRunner: finished stages are reused, and run again when their outputs are gone."""

from rooftops.recon.stages import StageRunner


def _run(runner, key, calls):
    if runner.done("mesh", key) is None:
        with runner.stage("mesh", key) as (tmp, stats):
            calls.append(1)
            (tmp / "mesh.ply").write_text("ply")
            (tmp / "sub").mkdir()
            (tmp / "sub" / "part.txt").write_text("x")
            stats["faces"] = 1


def test_stage_reused_only_while_key_and_outputs_hold(tmp_path):
    runner, calls = StageRunner(tmp_path, quiet=True), []
    _run(runner, {"a": 1}, calls)
    _run(runner, {"a": 1}, calls)
    assert len(calls) == 1
    assert runner.done("mesh", {"a": 1})["files"] == ["mesh.ply", "sub/part.txt"]
    _run(runner, {"a": 2}, calls)  # other inputs
    assert len(calls) == 2
    (tmp_path / "mesh" / "mesh.ply").unlink()  # an output deleted since
    assert runner.done("mesh", {"a": 2}) is None
    _run(runner, {"a": 2}, calls)
    assert len(calls) == 3 and (tmp_path / "mesh" / "mesh.ply").exists()


def test_failed_stage_leaves_nothing(tmp_path):
    runner = StageRunner(tmp_path, quiet=True)
    try:
        with runner.stage("dense", {}) as (tmp, stats):
            (tmp / "half.npy").write_text("x")
            raise RuntimeError("boom")
    except RuntimeError:
        pass
    assert not (tmp_path / "dense").exists() and not list(tmp_path.glob(".dense*"))
