"""Every parameter's declared range, refused values and the generated schema."""

import dataclasses
import importlib.util
import math
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest
import yaml

from rooftops import config as cfgmod
from rooftops.config import (
    ConfigError,
    EvaluateConfig,
    ReconstructConfig,
    RenderConfig,
    SegmentConfig,
    SynthConfig,
    TileConfig,
    json_schema,
    load_config,
    param,
)
from rooftops.config.base import config_class

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts" / "make_config.py"
ROOTS = (SegmentConfig, TileConfig, EvaluateConfig, SynthConfig, ReconstructConfig)


def _script():
    spec = importlib.util.spec_from_file_location("make_config", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _leaves(cls, prefix=""):
    """(dotted key, field) of every parameter of ``cls``."""
    for f in dataclasses.fields(cls):
        if f.metadata.get("section"):
            yield from _leaves(f.default_factory, f"{prefix}{f.name}.")
        else:
            yield f"{prefix}{f.name}", f


def test_every_parameter_is_declared_with_a_doc_and_numbers_with_a_range():
    for root in ROOTS:
        for key, f in _leaves(root):
            assert f.metadata["doc"], key
            if f.type in ("int", "float"):
                assert f.metadata["min"] is not None or f.metadata["max"] is not None, f"{root.__name__}: {key} has no range"


@pytest.mark.parametrize("override, words", [
    ("merge.threshold=.nan", ["merge.threshold", "finite", ">= 0"]),
    ("merge.threshold=nan", ["merge.threshold", "finite"]),
    ("curvature.radius_factor=.inf", ["curvature.radius_factor", "finite", "positive (> 0)"]),
    ("curvature.radius_factor=-.inf", ["curvature.radius_factor", "finite"]),
    ("sharp.angle_deg=200", ["sharp.angle_deg", "out of range", "in [0, 180] deg"]),
    ("roof.max_tilt_deg=-1", ["roof.max_tilt_deg", "in [0, 90] deg"]),
    ("merge.planar_fraction=1.5", ["merge.planar_fraction", "in [0, 1]"]),
    ("classify.clusters=0", ["classify.clusters", ">= 1"]),
    ("render.width=100000", ["render.width", "in [1, 8192] px"]),
    ("render.fov_deg=180", ["render.fov_deg", "in (0, 180) deg"]),
    ("seed=-1", ["seed", ">= 0"]),
    ("classify.max_iter=.inf", ["classify.max_iter", "expected an integer"]),
])
def test_out_of_range_overrides_name_the_parameter_and_its_range(override, words):
    with pytest.raises(ConfigError) as info:
        load_config(overrides=[override])
    for word in words:
        assert word in str(info.value), (override, str(info.value))


@pytest.mark.parametrize("cls, section, override, words", [
    (TileConfig, "tiles", "cell_size=0", ["cell_size", "positive"]),
    (TileConfig, "tiles", "margin=.nan", ["margin", "finite"]),
    (EvaluateConfig, "evaluate", "overlap=1.2", ["overlap", "in (0, 1]"]),
    (SynthConfig, "synth", "flight.front_overlap=1", ["flight.front_overlap", "in [0, 1)"]),
    (SynthConfig, "synth", "scene.latitude=91", ["scene.latitude", "in [-90, 90] deg"]),
    (SynthConfig, "synth", "imaging.jpeg_quality=0", ["imaging.jpeg_quality", "in [1, 100]"]),
    (ReconstructConfig, "reconstruct", "mesh.density_quantile=-0.1", ["mesh.density_quantile", "in [0, 1)"]),
    (ReconstructConfig, "reconstruct", "dense.num_disparities=8", ["dense.num_disparities", "in [16, 4096] px"]),
])
def test_ranges_of_the_other_domains(cls, section, override, words):
    with pytest.raises(ConfigError) as info:
        load_config(overrides=[override], cls=cls, section=section)
    for word in words:
        assert word in str(info.value)


def test_direct_construction_is_checked_too():
    with pytest.raises(ConfigError, match=r"RenderConfig.height: 0 is out of range"):
        RenderConfig(height=0)
    with pytest.raises(ConfigError, match=r"MergeConfig.threshold: nan"):
        cfgmod.MergeConfig(threshold=math.nan)


def test_inf_only_where_declared():
    @config_class
    class Limits:
        cap: float = param(math.inf, min=0, allow_inf=True, doc="no cap by default")
        size: float = param(1.0, min=0, doc="finite")

    assert Limits().cap == math.inf
    with pytest.raises(ConfigError, match="finite"):
        Limits(cap=math.nan)
    with pytest.raises(ConfigError, match="finite"):
        Limits(size=math.inf)
    with pytest.raises(TypeError, match="param"):
        @config_class
        class Undeclared:
            x: float = 1.0


BAD_FILES = [
    ("typo.yaml", "segmnet:\n  merge:\n    threshold: 0.3\n", r"typo.yaml: unknown section 'segmnet' \(did you mean 'segment'"),
    ("typo.yaml", "segment:\n  seed: 1\nevaluat:\n  overlap: 0.5\n", r"typo.yaml: unknown section 'evaluat' \(did you mean 'evaluate'"),
    ("wrong.yaml", "segment: 5\n", r"wrong.yaml: section 'segment' must be a mapping"),
    ("wrong.yaml", "segment:\n  merge: 0.3\n", r"wrong.yaml: segment.merge: expected a mapping"),
    ("wrong.yaml", "- a\n- b\n", r"wrong.yaml: expected a mapping at the top level"),
    ("wrong.yaml", "segment: {merge: {threshold: 1\n", r"wrong.yaml: not valid YAML"),
    ("wrong.yaml", "segment:\n  merge:\n    threshold: .nan\n", r"wrong.yaml: segment.merge.threshold: nan is not allowed"),
    ("mesh.ply", b"ply\nformat binary_little_endian 1.0\n\x00\x01\x02\xff\xfe", r"mesh.ply: not a YAML configuration file \(binary"),
]


@pytest.mark.parametrize(("name", "content", "message"), BAD_FILES)
def test_config_files_refused_naming_the_file_and_the_problem(tmp_path, name, content, message):
    path = tmp_path / name
    (path.write_bytes if isinstance(content, bytes) else path.write_text)(content)
    with pytest.raises(ConfigError, match=message):
        load_config(path)


def test_a_folder_as_config_is_refused(tmp_path):
    with pytest.raises(ConfigError, match=r"is a folder"):
        load_config(tmp_path)
    # the other sections of a workflow config are accepted (and a missing one gives the defaults)
    ok = tmp_path / "ok.yaml"
    ok.write_text(yaml.safe_dump({"synthetic": {"presets": []}, "segment": {"seed": 2}, "tiles": {"margin": 3}}))
    assert load_config(ok).seed == 2
    assert load_config(ok, cls=EvaluateConfig, section="evaluate") == EvaluateConfig()


def test_cli_reports_a_bad_config_without_a_traceback(tmp_path, capsys):
    from rooftops.cli import main

    typo = tmp_path / "typo.yaml"
    typo.write_text("segmnet: {}\n")
    assert main(["segment", str(tmp_path / "none.ply"), "-o", str(tmp_path / "out"), "--config", str(typo)]) != 0
    assert "unknown section 'segmnet'" in capsys.readouterr().err


def test_synth_images_at_least_one():
    from rooftops.synth.presets import resolve

    with pytest.raises(ConfigError, match=r"--images 0: out of range"):
        resolve("tiny", images=0)


def test_schema_has_the_same_ranges():
    schema = _script().workflow_schema()
    cfg = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    jsonschema.validate(cfg, schema)
    assert schema["properties"]["segment"] == json_schema(SegmentConfig, defs=False)
    entry = schema["properties"]["segment"]["properties"]["sharp"]["properties"]["angle_deg"]
    assert (entry["minimum"], entry["maximum"], entry["default"]) == (0, 180, 25.0) and "[deg]" in entry["description"]
    for section, key, bad in (("segment", ("sharp", "angle_deg"), 181.0), ("segment", ("render", "width"), 9000),
                              ("segment", ("curvature", "radius_factor"), 0.0), ("tiles", ("cell_size",), -1.0),
                              ("evaluate", ("overlap",), 2.0), ("reconstruct", ("dense", "num_disparities"), 0),
                              ("segment", ("denoise", "mode"), "maybe"), ("segment", ("merge", "threshold"), math.inf),
                              ("segment", ("merge", "threshold"), math.nan), ("tiles", ("margin",), -math.inf)):
        changed = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
        node = changed[section]
        for part in key[:-1]:
            node = node[part]
        node[key[-1]] = bad
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(changed, schema)
        # ... and the package refuses the same value
        cls = {"segment": SegmentConfig, "tiles": TileConfig, "evaluate": EvaluateConfig, "reconstruct": ReconstructConfig}[section]
        with pytest.raises(ConfigError):
            load_config(overrides=[f"{'.'.join(key)}={yaml.safe_dump(bad).splitlines()[0]}"], cls=cls, section=section)


def test_make_config_check_passes():
    proc = subprocess.run([sys.executable, str(SCRIPT), "--check"], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, proc.stderr
