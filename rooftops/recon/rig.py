"""The camera rig of ``rooftops reconstruct``: which images were taken together.

A rig is a set of cameras mounted rigidly and exposed together (the nadir
and four obliques of a UAV oblique head).  COLMAP (>= 3.12) models it as a
*rig* of sensors with fixed ``cam_from_rig`` poses and one *frame* per
exposure that holds that exposure's images; bundle adjustment then estimates
one pose per frame instead of one per image, and the cameras of a frame stay
rigid relative to each other.

The rig is described in COLMAP's rig-configuration JSON
(``colmap rig_configurator --rig_config_path``, ``pycolmap.read_rig_config``)::

    [{"cameras": [
        {"image_prefix": "nadir/", "ref_sensor": true},
        {"image_prefix": "forward/",
         "cam_from_rig_rotation": [w, x, y, z], "cam_from_rig_translation": [x, y, z]},
        ...]}]

An image belongs to the camera whose ``image_prefix`` its name (relative to
the image folder) starts with; images whose names agree after their prefixes
(``nadir/0003.jpg``, ``left/0003.jpg``) are one frame.  The reference sensor
defines the rig frame and has no pose; a camera without the two pose fields
has an unknown pose.

:func:`resolve_rig` finds the rig of a run, in this order:

1. ``images.rig``: a rig-config file of the user's (``--rig RIG.json``);
   checked here against the images (clear :class:`ReconstructError` naming
   the file);
2. a ``rig_config.json`` that came with the images (:func:`rig_file_beside`):
   ``IMAGE_DIR/rig_config.json``, else the one of the only sub-folder of
   IMAGE_DIR that holds one (its image prefixes are then relative to that
   sub-folder, e.g. ``images/rig_config.json`` when IMAGE_DIR is the folder
   above ``images/``); checked like ``--rig``.  ``rooftops synth`` writes its
   exact rig so (``DATASET/images/rig_config.json``);
3. with ``images.folder_rig``: the camera folders (or file-name prefixes) as
   one rig with *unknown* poses, when at least two groups share exposure
   names (off by default: folders of separate flights with restarting file
   counters would look the same);
4. else no rig: every camera is its own trivial rig (COLMAP's default).

How the sparse stage uses it (:mod:`rooftops.recon.sfm`): a rig whose poses
are all known is applied to the database before matching, and mapping keeps
it rigid (``mapping.refine_rig`` lets bundle adjustment refine it).  COLMAP's
incremental mapper cannot start from unknown sensor poses (it builds no model
at all: measured on ``tiny``), so a rig with unknown poses is COLMAP's
two-step workflow in a cheap form: the images are mapped without the rig,
the sensor poses are the averages over the registered frames
(``pycolmap.apply_rig_config`` with the reconstruction) and one bundle
adjustment with the rig follows — not a second mapping.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from pathlib import Path

# cv2 before pycolmap (project rule)
import cv2  # noqa: F401  # isort: skip

from rooftops.recon.errors import ReconstructError
from rooftops.recon.images import ImageSet

#: the rig configuration written into RUN_DIR by the images stage, and the name of
#: the one that comes with the images (IMAGE_DIR/rig_config.json, see :func:`rig_file_beside`)
RIG_CONFIG_NAME = "rig_config.json"
#: where the rig came from: a rig-config file (``--rig`` or the images' own), or the camera folders
SOURCE_FILE = "file"
SOURCE_FOLDERS = "folders"
#: a quaternion's norm may differ this much from 1 (it is normalised)
QUATERNION_TOLERANCE = 1e-3
#: keys of a camera entry (COLMAP reads these; others are refused as typos)
CAMERA_KEYS = {"image_prefix", "ref_sensor", "cam_from_rig_rotation", "cam_from_rig_translation",
               "camera_model_name", "camera_params"}
#: characters that separate a flat file name's camera prefix from its frame name
PREFIX_SEPARATORS = "_-. "
#: a folder rig needs this share of its images in frames of several images
FOLDER_RIG_MIN_SHARED = 0.5


@dataclass(frozen=True)
class Rig:
    """A rig configuration for the sparse stage.

    configs : COLMAP rig-config JSON content (list of rigs, see the module doc)
    source  : :data:`SOURCE_FILE` or :data:`SOURCE_FOLDERS`
    origin  : the file or folder it came from
    """

    configs: list
    source: str
    origin: str

    @property
    def poses_known(self) -> bool:
        """Every non-reference camera has a ``cam_from_rig`` pose."""
        return all(c.get("ref_sensor") or "cam_from_rig_rotation" in c for r in self.configs for c in r["cameras"])

    @property
    def num_sensors(self) -> int:
        return sum(len(r["cameras"]) for r in self.configs)

    def summary(self) -> dict:
        return {"source": self.source, "origin": self.origin, "rigs": len(self.configs), "sensors": self.num_sensors,
                "poses": "given" if self.poses_known else "unknown"}


def _numbers(value, n: int, what: str) -> list[float]:
    if not isinstance(value, list) or len(value) != n:
        raise ValueError(f"{what} must be a list of {n} numbers, got {value!r}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ValueError(f"{what} must be a list of {n} finite numbers, got {value!r}")
        out.append(float(v))
    return out


def normalise_configs(data) -> list:
    """The rig configurations ``data`` (parsed JSON) checked and normalised:
    one reference sensor per rig (first in its list), quaternions of unit
    norm, only COLMAP's keys.  Raises ValueError saying what is wrong."""
    if isinstance(data, dict) and "cameras" in data:
        data = [data]  # one rig given without the surrounding list
    if not isinstance(data, list) or not data:
        raise ValueError("expected a list of rigs, each {\"cameras\": [...]}")
    out = []
    for i, rig in enumerate(data):
        where = f"rig {i + 1}"
        if not isinstance(rig, dict) or not isinstance(rig.get("cameras"), list) or not rig["cameras"]:
            raise ValueError(f"{where}: expected {{\"cameras\": [...]}} with at least one camera")
        cameras, refs = [], 0
        for j, cam in enumerate(rig["cameras"]):
            cw = f"{where}, camera {j + 1}"
            if not isinstance(cam, dict):
                raise ValueError(f"{cw}: expected an object with image_prefix")
            unknown = sorted(set(cam) - CAMERA_KEYS)
            if unknown:
                raise ValueError(f"{cw}: unknown key(s) {', '.join(unknown)} (known: {', '.join(sorted(CAMERA_KEYS))})")
            prefix = cam.get("image_prefix")
            if not isinstance(prefix, str) or not prefix:
                raise ValueError(f"{cw}: image_prefix must be a non-empty string")
            cw = f"{where}, camera {prefix!r}"
            entry: dict = {"image_prefix": prefix}
            ref = cam.get("ref_sensor", False)
            if not isinstance(ref, bool):
                raise ValueError(f"{cw}: ref_sensor must be true or false")
            has_r, has_t = "cam_from_rig_rotation" in cam, "cam_from_rig_translation" in cam
            if ref:
                refs += 1
                if has_r or has_t:
                    raise ValueError(f"{cw}: the reference sensor defines the rig frame and has no cam_from_rig pose")
                entry["ref_sensor"] = True
            elif has_r != has_t:
                raise ValueError(f"{cw}: give both cam_from_rig_rotation and cam_from_rig_translation, or neither")
            elif has_r:
                q = _numbers(cam["cam_from_rig_rotation"], 4, f"{cw}: cam_from_rig_rotation [w, x, y, z]")
                norm = math.sqrt(sum(v * v for v in q))
                if abs(norm - 1.0) > QUATERNION_TOLERANCE:
                    raise ValueError(f"{cw}: cam_from_rig_rotation {q} is not a unit quaternion [w, x, y, z] (norm {norm:.4g})")
                entry["cam_from_rig_rotation"] = [v / norm for v in q]
                entry["cam_from_rig_translation"] = _numbers(cam["cam_from_rig_translation"], 3, f"{cw}: cam_from_rig_translation")
            if ("camera_model_name" in cam) != ("camera_params" in cam):
                raise ValueError(f"{cw}: give both camera_model_name and camera_params, or neither")
            if "camera_model_name" in cam:
                if not isinstance(cam["camera_model_name"], str):
                    raise ValueError(f"{cw}: camera_model_name must be a string")
                params = cam["camera_params"]
                if not isinstance(params, list) or not params:
                    raise ValueError(f"{cw}: camera_params must be a list of numbers")
                entry["camera_model_name"] = cam["camera_model_name"]
                entry["camera_params"] = _numbers(params, len(params), f"{cw}: camera_params")
            cameras.append(entry)
        if refs != 1:
            raise ValueError(f"{where}: exactly one camera must have \"ref_sensor\": true (found {refs})")
        cameras.sort(key=lambda c: not c.get("ref_sensor", False))
        out.append({"cameras": cameras})
    prefixes = [c["image_prefix"] for r in out for c in r["cameras"]]
    for a in prefixes:
        for b in prefixes:
            if a != b and b.startswith(a):
                raise ValueError(f"image prefix {a!r} is a prefix of {b!r}: their images cannot be told apart")
    dup = sorted({p for p in prefixes if prefixes.count(p) > 1})
    if dup:
        raise ValueError(f"image prefix(es) given twice: {', '.join(map(repr, dup))}")
    return out


def frames_of(configs: list, names: list[str]) -> dict[str, dict[str, list[str]]]:
    """{image_prefix: {frame name: [image names]}} as COLMAP groups ``names``."""
    out: dict[str, dict[str, list[str]]] = {}
    for rig in configs:
        for cam in rig["cameras"]:
            p = cam["image_prefix"]
            out[p] = {}
            for n in names:
                if n.startswith(p):
                    out[p].setdefault(n[len(p):], []).append(n)
    return out


def check_against_images(configs: list, image_set: ImageSet) -> dict:
    """Check that COLMAP can apply ``configs`` to ``image_set``; raises
    ValueError saying what does not fit.  Returns {rigs, sensors, frames,
    images_in_rig} (frames: the exposures with more than one image)."""
    names = image_set.names
    group = {im.name: im.camera for im in image_set.images}
    frames_total, in_rig = 0, 0
    for i, rig in enumerate(configs):
        frame_names: dict[str, int] = {}
        for cam in rig["cameras"]:
            p = cam["image_prefix"]
            mine = [n for n in names if n.startswith(p)]
            if not mine:
                raise ValueError(f"rig {i + 1}: no usable image name starts with {p!r}")
            groups = sorted({group[n] for n in mine})
            if len(groups) > 1:
                raise ValueError(f"rig {i + 1}: the images of {p!r} belong to several camera groups "
                                 f"({', '.join(groups)}); one rig camera is one group (folder or file-name prefix)")
            for n in mine:
                frame_names[n[len(p):]] = frame_names.get(n[len(p):], 0) + 1
            in_rig += len(mine)
        shared = sum(1 for c in frame_names.values() if c > 1)
        if len(rig["cameras"]) > 1 and shared == 0:
            raise ValueError(f"rig {i + 1}: no two of its images share a name after their prefixes, so no exposure "
                             f"groups several images (one exposure = the same name under each camera's prefix)")
        frames_total += shared
    return {"rigs": len(configs), "sensors": sum(len(r["cameras"]) for r in configs), "frames": frames_total,
            "images_in_rig": in_rig}


def rig_from_file(path, image_set: ImageSet, prefix: str = "") -> Rig:
    """The rig of a rig-config JSON file, checked against the images.

    prefix: put before every ``image_prefix`` of the file (a file of a
    sub-folder of the image folder: ``"images/"``).

    Raises
    ------
    ReconstructError
        The file is missing, not JSON, not a rig configuration, or does not
        fit the images; the message names the file.
    """
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ReconstructError(f"{path}: rig configuration file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ReconstructError(f"{path}: rig configuration file cannot be read ({exc})") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ReconstructError(f"{path}: rig configuration is not valid JSON ({exc})") from None
    try:
        configs = normalise_configs(data)
        if prefix:
            configs = [{"cameras": [{**c, "image_prefix": prefix + c["image_prefix"]} for c in r["cameras"]]} for r in configs]
        check_against_images(configs, image_set)
    except ValueError as exc:
        raise ReconstructError(f"{path}: bad rig configuration: {exc} (format: COLMAP's rig_config.json, see "
                               f"https://colmap.github.io/rigs.html)") from None
    return Rig(configs, SOURCE_FILE, str(path.resolve()))


def rig_file_beside(image_dir) -> tuple[Path, str] | None:
    """The rig configuration that came with the images and the image prefix
    it is relative to: ``IMAGE_DIR/rig_config.json`` (prefix ""), else the
    ``rig_config.json`` of the only direct sub-folder of IMAGE_DIR that has
    one (prefix ``"<sub-folder>/"``); None when there is none (or several
    sub-folders have one: which one is meant is unclear)."""
    image_dir = Path(image_dir)
    own = image_dir / RIG_CONFIG_NAME
    if own.is_file():
        return own, ""
    try:
        found = sorted(d / RIG_CONFIG_NAME for d in image_dir.iterdir() if d.is_dir() and (d / RIG_CONFIG_NAME).is_file())
    except OSError:
        return None
    if len(found) != 1:
        return None
    return found[0], found[0].parent.name + "/"


def _literal_prefix(camera: str, names: list[str]) -> str | None:
    """The literal prefix of the names of one camera group: ``group/`` for a
    folder, else the group name with its separator (``left_``)."""
    if all(n.startswith(camera + "/") for n in names):
        return camera + "/"
    if any("/" in n for n in names) or not all(n.startswith(camera) for n in names):
        return None
    common = os.path.commonprefix(names)
    i = len(camera)
    while i < len(common) and common[i] in PREFIX_SEPARATORS:
        i += 1
    return common[:i]


def rig_from_folders(image_set: ImageSet) -> tuple[Rig | None, str]:
    """The camera groups as one rig with unknown sensor poses, or None and
    why not: at least two groups, and at least :data:`FOLDER_RIG_MIN_SHARED`
    of the images in exposures shared by several groups.  The reference
    sensor is the group with the most images (ties: the first by name)."""
    groups = image_set.rig_groups()
    if len(groups) < 2:
        return None, f"{len(groups)} camera group: no rig"
    prefixes = {}
    for camera, names in groups.items():
        p = _literal_prefix(camera, names)
        if p is None:
            return None, f"camera group {camera!r} has no common image prefix"
        prefixes[camera] = p
    ref = sorted(groups, key=lambda g: (-len(groups[g]), g))[0]
    cameras = [{"image_prefix": prefixes[ref], "ref_sensor": True}]
    cameras += [{"image_prefix": prefixes[g]} for g in groups if g != ref]
    try:
        configs = normalise_configs([{"cameras": cameras}])
        stats = check_against_images(configs, image_set)
    except ValueError as exc:
        return None, f"the camera groups do not form a rig ({exc})"
    frames = frames_of(configs, image_set.names)
    members: dict[str, int] = {}
    for by_frame in frames.values():
        for f, ns in by_frame.items():
            members[f] = members.get(f, 0) + len(ns)
    shared = sum(c for c in members.values() if c > 1)
    if shared < FOLDER_RIG_MIN_SHARED * stats["images_in_rig"]:
        return None, (f"only {shared} of {stats['images_in_rig']} images share an exposure name with another camera group: "
                      f"not a rig")
    return Rig(configs, SOURCE_FOLDERS, str(image_set.root)), ""


def resolve_rig(image_set: ImageSet, image_dir, config) -> tuple[Rig | None, str]:
    """The rig of a run and a note on how it was found (see the module doc).

    config: :class:`~rooftops.config.ImagesConfig` (``rig``, ``folder_rig``).
    """
    if config.rig:
        rig = rig_from_file(config.rig, image_set)
        return rig, f"rig from {rig.origin}"
    beside = rig_file_beside(image_dir)
    if beside is not None:
        path, prefix = beside
        rig = rig_from_file(path, image_set, prefix)
        return rig, f"rig from {rig.origin} (the {RIG_CONFIG_NAME} of the image folder" + (
            f", image prefixes under {prefix})" if prefix else ")")
    notes = []
    if config.folder_rig:
        rig, why = rig_from_folders(image_set)
        if rig is not None:
            return rig, "rig from the camera groups (sensor poses unknown: estimated after mapping)"
        notes.append(f"folder rig not used: {why}")
    return None, "; ".join(notes) or (f"no rig (give one with --rig RIG.json or as IMAGE_DIR/{RIG_CONFIG_NAME}, "
                                      f"or set images.folder_rig)")


def write_rig_config(path, rig: Rig | None) -> None:
    """Write ``rig``'s configuration as COLMAP rig-config JSON (remove a stale
    file when there is no rig)."""
    path = Path(path)
    if rig is None:
        path.unlink(missing_ok=True)
        return
    tmp = path.with_suffix(".tmp")
    tmp.write_text(json.dumps(rig.configs, indent=2) + "\n")
    tmp.replace(path)
