"""The manifest of ``rooftops summary``: the list of datasets a report covers.

A JSON file, versioned (``format`` + ``format_version``)::

    {"format": "rooftops.summary_manifest", "format_version": 1,
     "datasets": [
       {"name": "gable", "kind": "synthetic", "status": null, "archetype": "gable",
        "results": "results/gable", "reconstruction": "results/gable/reconstruct",
        "manual_planes": 2,
        "stages": [
          {"stage": "synth", "benchmark": "results/benchmarks/synth/gable.tsv", "log": "logs/synth/gable.log"},
          {"stage": "reconstruct", "benchmark": "results/benchmarks/reconstruct/gable.tsv",
           "log": "logs/reconstruct/gable.log", "parts": "results/gable/reconstruct/reconstruction.json"},
          {"stage": "segment", "benchmark": "results/benchmarks/segment/gable/b000.tsv"},
          {"stage": "segment", "benchmark": "results/benchmarks/segment/gable/b001.tsv"},
          {"stage": "manual work", "seconds": 120.0}]}]}

Per dataset: ``name`` (unique), ``kind`` (one of :data:`KINDS`), ``status``
(optional: ``null`` lets the summary judge from the files and logs;
``"failed"`` / ``"not run"`` mark a dataset without results so), the result
paths ``results`` (a joined OUTDIR of ``rooftops segment``, with
``evaluation.json`` where labels exist) and ``reconstruction`` (a RUN_DIR of
``rooftops reconstruct`` or null), ``archetype`` and ``manual_planes``
(optional), and ``stages``: the timed steps in the order the report shows
them.  A stage entry names its ``stage`` and gives its time either as
``benchmark`` (a Snakemake benchmark TSV; missing files are listed, not an
error) or as ``seconds`` (with optional ``peak_rss_gib``); optional ``log``
is a log file the summary scans for errors, and optional ``parts`` a JSON
file with ``stages: {name: {seconds, peak_rss_gib}}`` (a
``reconstruction.json``) that breaks the stage's time down: its parts become
stages, the benchmark's time beyond them ``"<stage> (rest)"``.  Entries of
the same stage add up (the tiles of a segmentation).  The summary knows no
stage names: they are the manifest's.  Relative paths are taken from the
current directory.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

#: the manifest's format name and version (``format`` / ``format_version``)
MANIFEST_FORMAT = "rooftops.summary_manifest"
MANIFEST_VERSION = 1
#: dataset kinds a manifest may name
KINDS = ("synthetic", "images", "mesh")
#: dataset statuses
OK, FAILED, NOT_RUN = "ok", "failed", "not run"
STATUSES = (OK, FAILED, NOT_RUN)
#: keys of a stage entry
STAGE_KEYS = ("stage", "benchmark", "seconds", "peak_rss_gib", "log", "parts")


class SummaryError(ValueError):
    """The manifest of a summary is missing or invalid; the message names the file."""


# --- dataset names (the workflow's results/<name>/) ------------------------------------

#: a dataset's name: results/<name>/ and the summary's row
NAME_PATTERN = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")
#: names of the workflow's own folders beside the datasets' in results/ (results/summary, ...)
RESERVED_NAMES = ("summary", "benchmarks", "config")


def dataset_name_problem(name: str) -> str | None:
    """Why ``name`` cannot name a dataset (None when it can): not a valid name, or one of :data:`RESERVED_NAMES`."""
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        return f"{name!r} is not a valid dataset name (letters, digits, _ . -; starting with a letter or digit)"
    if name.lower() in RESERVED_NAMES:
        return (f"{name!r} is reserved: results/{name.lower()} holds the workflow's own "
                f"{'report' if name.lower() == 'summary' else name.lower()} (reserved: {', '.join(RESERVED_NAMES)})")
    return None


def flight_name(folder) -> str:
    """The dataset name of an image folder, as OpenDroneMap names a project: the folder's own name, or
    its parent's when the folder is called ``images`` (ODM's layout ``PROJECT/images``: flight/images -> flight)."""
    path = Path(folder).resolve()
    return path.parent.name if path.name.lower() == "images" and path.parent.name else path.name


def count_images(folder, extensions=(".jpg", ".jpeg", ".png", ".tif", ".tiff"), stop: int | None = None) -> int:
    """The number of files under ``folder`` (recursively) whose extension is one of ``extensions``
    (case-insensitive; a comma-separated string or a sequence); counting stops at ``stop``."""
    if isinstance(extensions, str):
        extensions = extensions.split(",")
    exts = {e.strip().lower() if e.strip().startswith(".") else "." + e.strip().lower() for e in extensions if e.strip()}
    n = 0
    for dirpath, _, filenames in os.walk(folder):
        n += sum(1 for f in filenames if os.path.splitext(f)[1].lower() in exts)
        if stop is not None and n >= stop:
            break
    return n


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _check_stage(raw, where: str) -> dict:
    if not isinstance(raw, dict):
        raise SummaryError(f"{where}: expected an object {{stage, benchmark | seconds, log}}, got {type(raw).__name__}")
    unknown = sorted(set(raw) - set(STAGE_KEYS))
    if unknown:
        raise SummaryError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))} (a stage has {', '.join(STAGE_KEYS)})")
    if not isinstance(raw.get("stage"), str) or not raw["stage"]:
        raise SummaryError(f"{where}: 'stage' must be a non-empty string")
    where = f"{where} ({raw['stage']!r})"
    if raw.get("benchmark") is not None and raw.get("seconds") is not None:
        raise SummaryError(f"{where}: give 'benchmark' or 'seconds', not both")
    for key in ("benchmark", "log", "parts"):
        if raw.get(key) is not None and (not isinstance(raw[key], str) or not raw[key]):
            raise SummaryError(f"{where}: {key!r} must be a path (string) or null, got {raw[key]!r}")
    for key in ("seconds", "peak_rss_gib"):
        if raw.get(key) is not None and (not _number(raw[key]) or raw[key] < 0):
            raise SummaryError(f"{where}: {key!r} must be a number >= 0 or null, got {raw[key]!r}")
    if raw.get("peak_rss_gib") is not None and raw.get("seconds") is None:
        raise SummaryError(f"{where}: 'peak_rss_gib' goes with 'seconds' (a benchmark file has its own)")
    return {k: raw.get(k) for k in STAGE_KEYS}


def check_manifest(data, path) -> list[dict]:
    """The checked dataset entries of a manifest's content (read from ``path``), with defaults filled in."""
    from rooftops.core.jsonio import check_artefact

    check_artefact(data, path, MANIFEST_FORMAT, MANIFEST_VERSION, error=SummaryError,
                   hint="a manifest lists datasets with their result paths and stages (see rooftops.evaluate.manifest)")
    if not isinstance(data.get("datasets"), list):
        raise SummaryError(f"{path}: expected an object with a list 'datasets'")
    if not data["datasets"]:
        raise SummaryError(f"{path}: 'datasets' is empty")
    entries, seen = [], set()
    for i, raw in enumerate(data["datasets"]):
        where = f"{path}: datasets[{i}]"
        if not isinstance(raw, dict):
            raise SummaryError(f"{where}: expected an object, got {type(raw).__name__}")
        name = raw.get("name")
        if not isinstance(name, str) or not name:
            raise SummaryError(f"{where}: 'name' must be a non-empty string")
        where = f"{where} ({name!r})"
        if name in seen:
            raise SummaryError(f"{where}: name given twice")
        seen.add(name)
        if raw.get("kind") not in KINDS:
            raise SummaryError(f"{where}: 'kind' must be one of {', '.join(KINDS)}, got {raw.get('kind')!r}")
        if raw.get("status") is not None and raw["status"] not in STATUSES:
            raise SummaryError(f"{where}: 'status' must be one of {', '.join(STATUSES)} or null, got {raw['status']!r}")
        if not isinstance(raw.get("results"), str) or not raw["results"]:
            raise SummaryError(f"{where}: 'results' must be a path (string)")
        for key in ("archetype", "reconstruction"):
            if raw.get(key) is not None and not isinstance(raw[key], str):
                raise SummaryError(f"{where}: {key!r} must be a string or null, got {raw[key]!r}")
        manual = raw.get("manual_planes")
        if manual is not None and (isinstance(manual, bool) or not isinstance(manual, int) or manual < 0):
            raise SummaryError(f"{where}: 'manual_planes' must be a whole number >= 0 or null, got {manual!r}")
        stages = raw.get("stages") or []
        if not isinstance(stages, list):
            raise SummaryError(f"{where}: 'stages' must be a list of {{stage, benchmark | seconds, log}}")
        entries.append({
            "name": name, "kind": raw["kind"], "status": raw.get("status"), "archetype": raw.get("archetype"),
            "results": raw["results"], "reconstruction": raw.get("reconstruction"), "manual_planes": manual,
            "stages": [_check_stage(s, f"{where}: stages[{k}]") for k, s in enumerate(stages)],
        })
    return entries


def read_manifest(path) -> list[dict]:
    """The checked dataset entries of the manifest file ``path``."""
    from rooftops.core.jsonio import read_json

    path = Path(path)
    return check_manifest(read_json(path, error=SummaryError, missing="manifest not found"), path)
