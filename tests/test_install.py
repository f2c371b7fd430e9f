"""``pip install .`` of a clean copy works: presets, schemas and templates are package data.

The package is installed (no dependencies, no build isolation: offline) into
a folder of its own and run from outside the repository, with that folder on
PYTHONPATH before the virtual environment's site-packages (the dependencies).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

CHECK = r"""
import json, sys
from pathlib import Path
import rooftops
from rooftops.core.jsonio import load_schema
from rooftops.synth.presets import preset_names, resolve

name, spec, config = resolve("tiny")
templates = {}
for pkg in sys.argv[1].split(",") if sys.argv[1] else []:
    from importlib import resources
    folder = resources.files(pkg).joinpath("templates")
    templates[pkg] = sorted(p.name for p in folder.iterdir()) if folder.is_dir() else None
print(json.dumps({"file": rooftops.__file__, "presets": preset_names(), "tiny": [name, config.rig.width],
                  "schema": load_schema("roofs").get("title") or sorted(load_schema("roofs")), "templates": templates}))
"""


def _source_copy(dest: Path) -> Path:
    """What a clean clone holds of the package (no build/, egg-info or caches of the working tree)."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    shutil.copytree(REPO / "rooftops", dest / "rooftops", ignore=ignore)
    for f in ("pyproject.toml", "README.md", "LICENSE"):
        if (REPO / f).exists():
            shutil.copy(REPO / f, dest / f)
    return dest


@pytest.mark.slow
def test_pip_install_has_presets_schemas_templates(tmp_path):
    src = _source_copy(tmp_path / "src")
    site = tmp_path / "site"
    pip = subprocess.run([sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-build-isolation",
                          "--no-index", "--target", str(site), str(src)], capture_output=True, text=True)
    assert pip.returncode == 0, pip.stdout + pip.stderr
    assert (site / "rooftops" / "synth" / "preset_files" / "tiny.yaml").is_file()
    assert (site / "rooftops" / "schemas" / "roofs.schema.json").is_file()

    run_dir = tmp_path / "elsewhere"
    run_dir.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env["PYTHONPATH"] = str(site)
    packages = sorted(".".join(p.parent.relative_to(REPO).parts) for p in (REPO / "rooftops").rglob("templates")
                      if p.is_dir() and (p.parent / "__init__.py").exists())
    check = subprocess.run([sys.executable, "-c", CHECK, ",".join(packages)], cwd=run_dir, env=env,
                           capture_output=True, text=True)
    assert check.returncode == 0, check.stderr
    got = json.loads(check.stdout.strip().splitlines()[-1])
    assert Path(got["file"]).resolve().is_relative_to(site.resolve()), got["file"]  # the installed copy, not the checkout
    assert "tiny" in got["presets"] and "street" in got["presets"] and got["tiny"] == ["tiny", 640]
    assert got["schema"]
    for pkg, names in got["templates"].items():
        folder = REPO.joinpath(*pkg.split("."), "templates")
        assert names == sorted(p.name for p in folder.iterdir() if p.is_file()), pkg

    for argv, rc, text in ((["synth", "--help"], 0, "preset"),
                           (["synth", "no-such-scene", "-o", "out"], 2, "tiny")):  # the error lists the presets
        proc = subprocess.run([sys.executable, "-m", "rooftops", *argv], cwd=run_dir, env=env,
                              capture_output=True, text=True)
        assert proc.returncode == rc and text in proc.stdout + proc.stderr, proc.stdout + proc.stderr
        assert "Traceback" not in proc.stderr
    assert not (run_dir / "out").exists()
