"""Scene and flight definitions of ``rooftops synth``: archetypes, presets, scene files.

A scene file (YAML) holds the scene (``archetypes:`` or ``buildings:``, see
:func:`rooftops.synth.scene.scene_from_dict`) and optionally a ``synth:``
section with :class:`rooftops.config.SynthConfig` values.  Presets are the
scene files of the package data folder ``rooftops/synth/preset_files/`` (read
with :mod:`importlib.resources`, so an installed package has them too; the
repository's ``synthetic/presets`` is a link to it).
"""

from __future__ import annotations

import re
from importlib import resources
from pathlib import Path

import yaml

from rooftops.config import ConfigError, SynthConfig, apply_overrides, from_dict
from rooftops.synth.buildings import ARCHETYPES
from rooftops.synth.scene import SceneSpec, scene_from_dict

#: the package data folder of the presets (an importlib.resources Traversable)
PRESETS = resources.files("rooftops.synth").joinpath("preset_files")


def preset_names() -> list[str]:
    return sorted(p.name[: -len(".yaml")] for p in PRESETS.iterdir() if p.name.endswith(".yaml"))


def preset(name: str):
    """The scene file (Traversable) of the preset ``name``; None when there is none."""
    path = PRESETS.joinpath(f"{name}.yaml")
    return path if "/" not in name and path.is_file() else None


def resolve(scene: str, seed=None, images=None, size=None, gsd=None, overrides=()) -> tuple[str, SceneSpec, SynthConfig]:
    """(name, scene, configuration) of an archetype, a preset name or a scene file."""
    if scene in ARCHETYPES:
        name, data = scene, {"archetypes": [scene]}
    else:
        path = preset(scene) or Path(scene)
        if not path.is_file():
            raise ConfigError(f"{scene}: not an archetype ({', '.join(ARCHETYPES)}), a preset ({', '.join(preset_names())}) or a scene file")
        try:
            data = yaml.safe_load(path.read_text()) or {}
        except yaml.YAMLError as exc:
            raise ConfigError(f"{path}: not valid YAML ({exc})") from None
        if not isinstance(data, dict):
            raise ConfigError(f"{path}: expected a mapping")
        name = Path(path.name).stem
    synth = dict(data.pop("synth", None) or {})
    if seed is not None:
        synth["seed"] = seed
    extra = list(overrides)
    if images is not None:
        if isinstance(images, bool) or not isinstance(images, int) or images < 1:
            raise ConfigError(f"--images {images!r}: out of range: it must be an integer in [1, 10000] (flight.images; "
                              "leave it out for as many as the overlaps give)")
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


def preset_scene(scene: str, seed=None, overrides=()):
    """(name, :class:`~rooftops.synth.scene.Scene`, configuration) of an archetype, preset or scene
    file (as :func:`resolve` reads it): the scene mesh with its per-face ground truth, nothing
    rendered (seconds, where ``rooftops synth`` renders for minutes or hours).  Write it with
    :func:`rooftops.synth.dataset.write_scene_mesh`."""
    from rooftops.synth.scene import build_scene

    name, spec, config = resolve(scene, seed=seed, overrides=overrides)
    return name, build_scene(spec, config.scene.edge_length), config
