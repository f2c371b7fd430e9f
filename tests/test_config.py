import importlib.util
from pathlib import Path

import pytest
import yaml

from rooftops.config import ConfigError, SegmentConfig, load_config, to_dict

REPO = Path(__file__).resolve().parents[1]


def _make_config():
    """scripts/make_config.py, the generator of the workflow's config files."""
    spec = importlib.util.spec_from_file_location("make_config", REPO / "scripts" / "make_config.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


make_config = _make_config()
workflow_config_yaml, workflow_schema = make_config.workflow_config_yaml, make_config.workflow_schema


def test_workflow_config_files_mirror_the_config_classes():
    """config/config.yaml and its schema are generated (python scripts/make_config.py)."""
    assert (REPO / "config" / "config.yaml").read_text() == workflow_config_yaml()
    assert yaml.safe_load((REPO / "workflow" / "schemas" / "config.schema.yaml").read_text()) == workflow_schema()
    cfg = yaml.safe_load((REPO / "config" / "config.yaml").read_text())
    assert cfg["segment"] == to_dict(SegmentConfig())


def test_overrides_and_errors(tmp_path):
    cfg = load_config(overrides=["merge.threshold=0.5", "sharp.enrich=false", "seed=3"])
    assert cfg.merge.threshold == 0.5 and cfg.sharp.enrich is False and cfg.seed == 3
    with pytest.raises(ConfigError, match="unknown configuration key 'merge.treshold'"):
        load_config(overrides=["merge.treshold=0.5"])
    with pytest.raises(ConfigError, match="expected an integer"):
        load_config(overrides=["classify.clusters=many"])
    with pytest.raises(ConfigError, match="not one of"):
        load_config(overrides=["curvature.neighbourhood=sphere"])
    with pytest.raises(ConfigError, match="must be positive"):
        load_config(overrides=["curvature.radius_factor=0"])
    p = tmp_path / "c.yaml"
    p.write_text("segment:\n  classify:\n    clusters: 7\n")
    assert load_config(p).classify.clusters == 7
    with pytest.raises(ConfigError, match="not found"):
        load_config(tmp_path / "missing.yaml")
