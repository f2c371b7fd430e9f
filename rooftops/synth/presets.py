"""Scene and flight definitions of ``rooftops synth``: archetypes, presets, scene files.

A scene file (YAML) holds the scene (``archetypes:`` or ``buildings:``, see
:func:`rooftops.synth.scene.scene_from_dict`) and optionally a ``synth:``
section with :class:`rooftops.config.SynthConfig` values.  Presets are the
scene files of the repository's ``synthetic/presets/``.
"""

from __future__ import annotations

import re
from pathlib import Path

import yaml

from rooftops.config import ConfigError, SynthConfig, apply_overrides, from_dict
from rooftops.synth.buildings import ARCHETYPES
from rooftops.synth.scene import SceneSpec, scene_from_dict

PRESETS = Path(__file__).resolve().parents[2] / "synthetic" / "presets"


def preset_names() -> list[str]:
    return sorted(p.stem for p in PRESETS.glob("*.yaml"))


def resolve(scene: str, seed=None, images=None, size=None, gsd=None, overrides=()) -> tuple[str, SceneSpec, SynthConfig]:
    """(name, scene, configuration) of an archetype, a preset name or a scene file."""
    if scene in ARCHETYPES:
        name, data = scene, {"archetypes": [scene]}
    else:
        path = PRESETS / f"{scene}.yaml" if (PRESETS / f"{scene}.yaml").exists() else Path(scene)
        if not path.exists():
            raise ConfigError(f"{scene}: not an archetype ({', '.join(ARCHETYPES)}), a preset ({', '.join(preset_names())}) or a scene file")
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML ({exc})") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping")
        name = path.stem
    synth = dict(data.pop("synth", None) or {})
    if seed is not None:
        synth["seed"] = seed
    extra = list(overrides)
    if images is not None:
        if isinstance(images, bool) or not isinstance(images, int) or images < 1:
            raise ConfigError(f"--images {images!r}: out of range: it must be an integer >= 1 (flight.images)")
        extra.append(f"flight.images={images}")
    if gsd is not None:
        extra.append(f"flight.gsd={gsd}")
    if size is not None:
        m = re.fullmatch(r"(\d+)[xX](\d+)", size.strip())
        if not m:
            raise ConfigError(f"--size {size!r}: expected WxH, e.g. 1600x1200")
        extra += [f"rig.width={m.group(1)}", f"rig.height={m.group(2)}"]
    config = from_dict(SynthConfig, apply_overrides(synth, extra))
    try:
        spec = scene_from_dict(data, config.seed, config.scene, where=name)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None
    return name, spec, config
