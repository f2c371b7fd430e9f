"""Typed parameter objects, one per stage, with documented defaults and ranges.

Every parameter is declared once (:func:`rooftops.config.base.param`): type,
default, range or choices, unit and documentation.  The domains:

- :mod:`.segment`: the segmentation (``rooftops segment``), :class:`SegmentConfig`;
- :mod:`.render`: the images of a result, :class:`RenderConfig`;
- :mod:`.tiles`: per-building tiles (``rooftops tiles``), :class:`TileConfig`;
- :mod:`.evaluate`: the evaluation (``rooftops evaluate``), :class:`EvaluateConfig`;
- :mod:`.synth`: synthetic datasets (``rooftops synth``), :class:`SynthConfig`;
- :mod:`.reconstruct`: photogrammetry (``rooftops reconstruct``), :class:`ReconstructConfig`.

The workflow's ``config/config.yaml`` and ``workflow/schemas/config.schema.yaml``
are generated from the declarations by ``python scripts/make_config.py``.  This
package imports nothing from the rest of rooftops.
"""

from __future__ import annotations

from . import base
from .base import (
    SECTIONS,
    WORKFLOW_KEYS,
    ConfigError,
    apply_overrides,
    config_class,
    describe_range,
    from_dict,
    load_config,
    param,
    read_config_file,
    register_keys,
    section,
    to_dict,
)
from .evaluate import EvaluateConfig
from .reconstruct import (
    DenseConfig,
    FeaturesConfig,
    ImagesConfig,
    MappingConfig,
    MatchingConfig,
    GeoreferenceConfig,
    MeshConfig,
    ReconstructConfig,
)
from .render import RenderConfig
from .segment import (
    ClassifyConfig,
    CurvatureConfig,
    DenoiseConfig,
    GrowConfig,
    IntakeConfig,
    MergeConfig,
    RoofConfig,
    SegmentConfig,
    SharpConfig,
)
from .synth import FlightConfig, ImagingConfig, RigConfig, SceneConfig, SynthConfig
from .tiles import TileConfig

#: the workflow's top-level keys that hold no class of the package (config/config.yaml)
register_keys("synthetic", "buildings", "image_folders", "samples")


def json_schema(cls=SegmentConfig, *, defs: bool = True) -> dict:
    """JSON Schema of a config class (the workflow schema holds those of its sections)."""
    return base.json_schema(cls, defs=defs)


__all__ = [
    "ConfigError", "param", "section", "config_class", "from_dict", "to_dict", "apply_overrides", "load_config",
    "read_config_file", "json_schema", "describe_range", "register_keys", "SECTIONS", "WORKFLOW_KEYS",
    "IntakeConfig", "DenoiseConfig", "SharpConfig", "CurvatureConfig", "ClassifyConfig", "GrowConfig", "MergeConfig",
    "RoofConfig", "SegmentConfig", "RenderConfig", "EvaluateConfig", "TileConfig",
    "RigConfig", "FlightConfig", "ImagingConfig", "SceneConfig", "SynthConfig",
    "ImagesConfig", "FeaturesConfig", "MatchingConfig", "MappingConfig", "DenseConfig", "MeshConfig", "GeoreferenceConfig", "ReconstructConfig",
]
