#!/usr/bin/env python3
"""Write the workflow's config/config.yaml and workflow/schemas/config.schema.yaml.

Both follow from the parameter declarations of ``rooftops/config/`` (defaults,
ranges, choices, units, documentation); the workflow-only keys (synthetic,
buildings, image_folders, samples) are described here.

    python scripts/make_config.py           # write both files
    python scripts/make_config.py --check   # exit 1 if they differ from the declarations
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import fields
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from rooftops.config import EvaluateConfig, ReconstructConfig, SegmentConfig, TileConfig, json_schema  # noqa: E402
from rooftops.config.base import SCHEMA_DEFS, doc_with_unit  # noqa: E402
from rooftops.cli import MAX_SYNTH_FACES  # noqa: E402
from rooftops.synth.flight import MAX_IMAGES  # noqa: E402

WORKFLOW_CONFIG = REPO / "config" / "config.yaml"
WORKFLOW_SCHEMA = REPO / "workflow" / "schemas" / "config.schema.yaml"
SCHEMA_HEADER = "# JSON Schema of config/config.yaml (generated: python scripts/make_config.py).\n"

#: the package's sections of the workflow config: (key, class, comment)
WORKFLOW_SECTIONS = (
    ("reconstruct", ReconstructConfig, "Photogrammetry (`rooftops reconstruct`, rooftops.config.ReconstructConfig)."),
    ("tiles", TileConfig, "Per-building tiles of a mesh (`rooftops tiles`, rooftops.config.TileConfig): each tile is segmented as its own job."),
    ("segment", SegmentConfig, "Segmentation (`rooftops segment`, rooftops.config.SegmentConfig; lengths are factors of the median edge length)."),
    ("evaluate", EvaluateConfig, "Thresholds of `rooftops evaluate` (rooftops.config.EvaluateConfig)."),
)

WORKFLOW_HEAD = """\
# rooftops workflow configuration, checked at start-up by workflow/schemas/config.schema.yaml.
# Generated from the declarations of rooftops/config/ (python scripts/make_config.py); copy it
# and pass --configfile to change it.  Results: results/<dataset>/, results/summary/accuracy.{md,html}.
# Each parameter's comment ends with its unit in [brackets]; its range is in the schema.

# Synthetic UAV datasets (presets of synthetic/presets, or archetypes) rendered into
# resources/datasets/<preset>/ and run through the whole workflow: images -> cameras ->
# mesh -> per-building tiles -> roof planes -> scores against their exact ground truth.
synthetic:
  presets: [gable, mansard, flat, dormer]
  images: 40      # images per dataset (null: as many as the preset's flight plan needs); 40 = 2 lines of 4
                  # exposures: with 30 (2 x 3) the mansard's steep slopes had too few views (roofs 79 % complete)
  size: 800x600   # image size, WxH (null: the preset's own, 1600x1200 by default)
  gsd: 0.07       # nadir ground sample distance, m (null: the preset's own); sets the flying height (37 m at 800x600)
  seed: 0

# Synthetic building meshes without images (exact labels), segmented directly.
buildings:
  archetypes: []  # any of: flat gable hip mansard cross_gable dormer chimney complex
  faces: 50000    # approximate triangles per building
  seed: 0
  noise: 0.0      # Gaussian vertex noise, fraction of the building size

# Your own image folders, one dataset each, named after the folder (a folder called images after its parent, as
# OpenDroneMap does: flights/north/images -> north; not summary, benchmarks or config), e.g. [flights/north, flights/south].
image_folders: []

# Or a sample sheet (tab-separated, header row, one dataset per row;
# checked by workflow/schemas/samples.schema.yaml):
#   name           the dataset's name (results/<name>/; not summary, benchmarks or config)
#   images         a folder of images (nadir + obliques, GPS EXIF used)  } exactly one
#   mesh           a ready mesh (PLY/OBJ/OFF/STL/glTF): no reconstruction } of the two
#   rig            optional: COLMAP rig configuration (JSON) of the images
#   gcp            optional: ground control points (OpenDroneMap's gcp_list.txt) of the
#                  images; empty: a gcp_list.txt in the images folder or its parent
#   manual_planes  optional: manually counted roof planes (the count table)
#   labels         optional: ground truth, a PLY with an integer face property
#                  (evaluate.label_property) in the frame of the mesh / reconstruction
# Relative paths are relative to the working directory.  Example: config/datasets.example.tsv
samples: null
"""


def _scalar(value) -> str:
    text = yaml.safe_dump(value, default_flow_style=True).strip().removesuffix("...").strip()
    if isinstance(value, float) and "e" in text and "." not in text:
        text = text.replace("e", ".0e")  # YAML 1.1 needs the dot
    return text


def workflow_config_yaml() -> str:
    """``config/config.yaml``: the workflow's keys and every package default, commented from its declaration."""
    out = [WORKFLOW_HEAD.rstrip("\n")]

    def emit(obj, indent):
        for f in fields(obj):
            value = getattr(obj, f.name)
            meta = f.metadata
            if meta.get("section"):
                out.append(" " * indent + f"{f.name}:" + (f"  # {meta['doc']}" if meta.get("doc") else ""))
                emit(value, indent + 2)
                continue
            note = doc_with_unit(meta)
            out.append(" " * indent + f"{f.name}: {_scalar(value)}  # {note}")

    for section, cls, note in WORKFLOW_SECTIONS:
        out += ["", f"# {note}", f"{section}:"]
        emit(cls(), 2)
    return "\n".join(out) + "\n"


def workflow_schema() -> dict:
    """JSON Schema of the workflow's ``config/config.yaml``."""
    from rooftops.synth.buildings import ARCHETYPES
    from rooftops.synth.presets import preset_names

    scenes = sorted(set(preset_names()) | set(ARCHETYPES))
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "description": "rooftops workflow configuration",
        "type": "object",
        "additionalProperties": False,
        "$defs": SCHEMA_DEFS,
        "required": ["synthetic", "buildings", "image_folders", "samples"] + [s for s, *_ in WORKFLOW_SECTIONS],
        "properties": {
            "synthetic": {
                "type": "object",
                "additionalProperties": False,
                "required": ["presets", "images", "size", "gsd", "seed"],
                "properties": {
                    "presets": {"type": "array", "items": {"enum": scenes}, "uniqueItems": True},
                    "images": {"type": ["integer", "null"], "minimum": 1, "maximum": MAX_IMAGES},
                    "size": {"type": ["string", "null"], "pattern": "^[0-9]+x[0-9]+$"},
                    "gsd": {"type": ["number", "null"], "exclusiveMinimum": 0, "$ref": "#/$defs/finite"},
                    "seed": {"type": "integer", "minimum": 0},
                },
            },
            "buildings": {
                "type": "object",
                "additionalProperties": False,
                "required": ["archetypes", "faces", "seed", "noise"],
                "properties": {
                    "archetypes": {"type": "array", "items": {"enum": list(ARCHETYPES)}, "uniqueItems": True},
                    "faces": {"type": "integer", "minimum": 100, "maximum": MAX_SYNTH_FACES},
                    "seed": {"type": "integer", "minimum": 0},
                    "noise": {"type": "number", "minimum": 0, "maximum": 1, "$ref": "#/$defs/finite"},
                },
            },
            "image_folders": {"type": "array", "items": {"type": "string"}, "uniqueItems": True},
            "samples": {"type": ["string", "null"]},
            **{section: json_schema(cls, defs=False) for section, cls, _ in WORKFLOW_SECTIONS},
        },
    }


def workflow_schema_yaml() -> str:
    return SCHEMA_HEADER + yaml.safe_dump(workflow_schema(), sort_keys=False, allow_unicode=True)


def outputs() -> dict[Path, str]:
    return {WORKFLOW_CONFIG: workflow_config_yaml(), WORKFLOW_SCHEMA: workflow_schema_yaml()}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="exit 1 if the committed files differ (write nothing)")
    args = parser.parse_args(argv)
    stale = []
    for path, text in outputs().items():
        current = path.read_text() if path.is_file() else None
        if args.check:
            if current != text:
                stale.append(path)
        elif current != text:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            print(f"wrote {path.relative_to(REPO)}")
    if stale:
        for path in stale:
            print(f"{path.relative_to(REPO)} differs from the declarations of rooftops/config/; "
                  "run: python scripts/make_config.py", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
