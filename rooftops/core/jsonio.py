"""Versioned JSON artefacts: written with ``format`` + ``format_version``, read back checked.

Each artefact (``roofs.json``, ``tiles.json``, ``buildings.json``,
``reconstruction.json``, ``evaluation.json``, ``summary.json``) has one
reader next to its writer; both go through these two functions, so every
reader refuses another format or version with one message naming the file.
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from pathlib import Path


class ArtefactError(ValueError):
    """A JSON artefact that cannot be read; the message names the file."""


@lru_cache(maxsize=None)
def load_schema(name: str) -> dict:
    """The JSON Schema ``rooftops/schemas/<name>.schema.json`` (package data)."""
    return json.loads(resources.files("rooftops").joinpath("schemas", f"{name}.schema.json").read_text())


def write_artefact(path, kind: str, version: int, data: dict, indent=1) -> Path:
    """Write ``data`` as ``path`` (atomically) with ``format: kind`` and ``format_version: version`` first."""
    from rooftops.core.outputs import atomic_file

    record = {"format": kind, "format_version": version,
              **{k: v for k, v in data.items() if k not in ("format", "format_version")}}
    text = json.dumps(record, indent=indent) if indent is not None else json.dumps(record, separators=(",", ":"))
    path = Path(path)
    with atomic_file(path) as tmp:
        tmp.write_text(text)
    return path


def read_json(path, error=ArtefactError, missing: str = "missing"):
    """The JSON content of ``path``; ``error`` naming the file when it is absent, unreadable or invalid."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{path}: {missing}")
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise error(f"{path}: not valid JSON ({exc})") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise error(f"{path}: unreadable ({exc})") from None


def check_artefact(record, path, kind: str, version: int, schema: str | None = None, error=ArtefactError,
                   hint: str | None = None) -> dict:
    """``record`` (read from ``path``) if it is a ``kind`` artefact of ``version`` (and matches ``schema``)."""
    if not isinstance(record, dict):
        what = {list: "a JSON list", str: "a JSON string", bool: "a JSON boolean", type(None): "JSON null"}.get(
            type(record), "a JSON number")
        raise error(f"{path}: holds {what}, expected a JSON object (a {kind!r} version {version} artefact)"
                    + (f"; {hint}" if hint else ""))
    got = (record.get("format"), record.get("format_version"))
    if got != (kind, version):
        raise error(f"{path}: format {got[0]!r} version {got[1]!r}, expected {kind!r} version {version}"
                    + (f"; {hint}" if hint else ""))
    if schema is not None:
        import jsonschema

        try:
            jsonschema.validate(record, load_schema(schema))
        except jsonschema.ValidationError as exc:
            where = "/".join(map(str, exc.absolute_path)) or "top level"
            raise error(f"{path}: does not match {schema}.schema.json at {where}: {exc.message}"
                        + (f"; {hint}" if hint else "")) from None
    return record


def read_artefact(path, kind: str, version: int, schema: str | None = None, error=ArtefactError,
                  hint: str | None = None, missing: str = "missing") -> dict:
    """The content of the artefact ``path``, checked: ``format``/``format_version`` (and the schema).

    One ``error`` (default :class:`ArtefactError`) naming the file otherwise;
    ``hint`` is appended to a format message (e.g. "run 'rooftops tiles' again").
    """
    return check_artefact(read_json(path, error, missing), path, kind, version, schema, error, hint)
