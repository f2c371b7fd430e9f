"""The declaration machinery of the configuration: one declaration per parameter.

A parameter is declared once, in its class::

    @config_class
    class SharpConfig:
        angle_deg: float = param(25.0, min=0, max=180, unit="deg",
                                 doc="an edge is sharp when the angle between its two face normals exceeds this")

and everything else follows from that declaration: the frozen dataclass (its
``__post_init__`` checks every range, choice and finiteness), :func:`from_dict`,
:func:`to_dict`, :func:`apply_overrides` (``--set a.b=c``), :func:`load_config`
(``--config FILE``) and :func:`json_schema` (the workflow's schema).

Floats must be finite (no nan, no inf) unless a declaration says ``allow_inf=True``
(nan is never accepted).  This module imports nothing from the rest of rooftops.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import math
import typing
from dataclasses import dataclass, field, fields
from pathlib import Path

import yaml

__all__ = [
    "ConfigError", "param", "section", "config_class", "check", "from_dict", "to_dict", "apply_overrides",
    "load_config", "read_config_file", "json_schema", "describe_range", "doc_with_unit", "register_section", "register_keys",
    "SECTIONS", "WORKFLOW_KEYS",
]


class ConfigError(ValueError):
    """A configuration file or override is invalid."""


#: the sections of a (workflow) configuration file that hold a class of the package: {name: class}
SECTIONS: dict[str, type] = {}
#: the other top-level keys of the workflow's config/config.yaml (no class of the package)
WORKFLOW_KEYS: list[str] = []


def register_section(name: str, cls: type) -> None:
    """``cls`` is read from the section ``name`` of a configuration file."""
    SECTIONS[name] = cls


def register_keys(*names: str) -> None:
    """Top-level keys of the workflow configuration that are not package classes (accepted, not read)."""
    WORKFLOW_KEYS.extend(n for n in names if n not in WORKFLOW_KEYS)


# --- declarations -------------------------------------------------------------------


def param(default, *, doc: str, unit: str | None = None, min=None, max=None, exclusive_min: bool = False,
          exclusive_max: bool = False, choices=None, allow_inf: bool = False):
    """Declare one parameter: its default, one-line documentation, unit, range or choices.

    ``min`` / ``max`` are inclusive unless ``exclusive_min`` / ``exclusive_max``.
    Floats must be finite unless ``allow_inf``.
    """
    if not doc:
        raise TypeError("param(): doc is required")
    meta = {"doc": doc, "unit": unit, "min": min, "max": max, "exclusive_min": exclusive_min,
            "exclusive_max": exclusive_max, "choices": tuple(choices) if choices is not None else None,
            "allow_inf": allow_inf}
    return field(default=default, metadata=meta)


def section(cls, *, doc: str = ""):
    """Declare a nested parameter group (a field holding another config class)."""
    return field(default_factory=cls, metadata={"doc": doc, "section": True})


def config_class(cls):
    """Make ``cls`` a frozen dataclass whose instances check their declarations.

    Every field must be declared with :func:`param` or :func:`section`; the
    defaults are checked here, at import.
    """
    own_post = cls.__dict__.get("__post_init__")

    def __post_init__(self):
        check(self)
        if own_post is not None:
            own_post(self)

    cls.__post_init__ = __post_init__
    cls = dataclass(frozen=True)(cls)
    for f in fields(cls):
        if "doc" not in f.metadata:
            raise TypeError(f"{cls.__name__}.{f.name}: declare it with param(...) or section(...)")
    cls()  # the defaults lie inside their ranges
    return cls


@functools.lru_cache(maxsize=None)
def _hints(cls) -> dict:
    return typing.get_type_hints(cls)


def _is_section(f) -> bool:
    return bool(f.metadata.get("section"))


def _fmt(x) -> str:
    return "inf" if x == math.inf else "-inf" if x == -math.inf else repr(x) if isinstance(x, float) else str(x)


def describe_range(meta) -> str:
    """The range of a declaration in words, e.g. ``in [0, 90] deg`` or ``positive (> 0)``."""
    lo, hi = meta.get("min"), meta.get("max")
    unit = f" {meta['unit']}" if meta.get("unit") else ""
    if lo is None and hi is None:
        text = "a finite number" if not meta.get("allow_inf") else "a number"
        return text
    if hi is None:
        if lo == 0 and meta.get("exclusive_min"):
            return "positive (> 0)" + unit
        return (f"> {_fmt(lo)}" if meta.get("exclusive_min") else f">= {_fmt(lo)}") + unit
    if lo is None:
        return (f"< {_fmt(hi)}" if meta.get("exclusive_max") else f"<= {_fmt(hi)}") + unit
    left = "(" if meta.get("exclusive_min") else "["
    right = ")" if meta.get("exclusive_max") else "]"
    return f"in {left}{_fmt(lo)}, {_fmt(hi)}{right}" + unit


def doc_with_unit(meta) -> str:
    """The documentation of a declaration followed by its unit in [brackets] (unless the text names it)."""
    unit = meta.get("unit")
    if not unit or unit.removeprefix("x ") in meta["doc"]:
        return meta["doc"]
    return f"{meta['doc']} [{unit}]"


def _check_value(meta, value, where: str) -> None:
    choices = meta.get("choices")
    if choices is not None and value not in choices:
        raise ConfigError(f"{where}: {value!r} is not one of {choices}")
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return
    if isinstance(value, float) and (math.isnan(value) or (math.isinf(value) and not meta.get("allow_inf"))):
        raise ConfigError(f"{where}: {value!r} is not allowed: it must be a finite number, {describe_range(meta)}")
    lo, hi = meta.get("min"), meta.get("max")
    if lo is not None and (value <= lo if meta.get("exclusive_min") else value < lo):
        raise ConfigError(f"{where}: {value!r} is out of range: it must be {describe_range(meta)}")
    if hi is not None and (value >= hi if meta.get("exclusive_max") else value > hi):
        raise ConfigError(f"{where}: {value!r} is out of range: it must be {describe_range(meta)}")


def check(cfg) -> None:
    """Check every declared parameter of ``cfg`` (nested sections check themselves)."""
    for f in fields(cfg):
        if not _is_section(f):
            _check_value(f.metadata, getattr(cfg, f.name), f"{type(cfg).__name__}.{f.name}")


# --- from / to mappings ---------------------------------------------------------------


def _coerce(cls, f, value, where: str):
    kind = _hints(cls)[f.name]
    if value is None and type(None) in typing.get_args(kind):
        return None
    if _is_section(f):
        if value is None:
            value = {}
        if not isinstance(value, dict):
            raise ConfigError(f"{where}: expected a mapping (section), got {value!r}")
        return from_dict(kind, value, where)
    args = [k for k in typing.get_args(kind) if k is not type(None)]
    if args:
        kind = args[0]
    if kind is bool:
        if isinstance(value, str) and value.lower() in ("true", "false", "yes", "no", "on", "off", "1", "0"):
            return value.lower() in ("true", "yes", "on", "1")
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: expected true or false, got {value!r}")
        return value
    if kind is int:
        try:
            if isinstance(value, (bool, dict, list)) or float(value) != int(float(value)):
                raise ValueError
            return int(float(value))
        except (TypeError, ValueError, OverflowError):
            raise ConfigError(f"{where}: expected an integer, got {value!r}") from None
    if kind is float:
        try:
            if isinstance(value, (bool, dict, list)):
                raise ValueError
            return float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{where}: expected a number, got {value!r}") from None
    if isinstance(value, (dict, list)) or value is None:
        raise ConfigError(f"{where}: expected a string, got {value!r}")
    return str(value)


def from_dict(cls, data: dict, where: str = ""):
    """Build ``cls`` from a (possibly partial) nested mapping; unknown keys are errors."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{where or cls.__name__}: expected a mapping, got {data!r}")
    by_name = {f.name: f for f in fields(cls)}
    kwargs = {}
    for key, value in data.items():
        path = f"{where}.{key}" if where else str(key)
        if key not in by_name:
            close = difflib.get_close_matches(str(key), list(by_name), n=1)
            hint = f"did you mean {close[0]!r}? " if close else ""
            raise ConfigError(f"unknown configuration key {path!r} ({hint}known: {', '.join(sorted(by_name))})")
        f = by_name[key]
        kwargs[key] = _coerce(cls, f, value, path)
        if not _is_section(f):
            _check_value(f.metadata, kwargs[key], path)
    return cls(**kwargs)


def to_dict(cfg) -> dict:
    return dataclasses.asdict(cfg)


def apply_overrides(data: dict, overrides: list[str]) -> dict:
    """Apply ``key.sub=value`` strings (values parsed as YAML scalars) to a nested dict."""
    data = dict(data)
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--set {item!r}: expected key=value")
        key, raw = item.split("=", 1)
        parts = key.strip().split(".")
        if not all(p.strip() for p in parts):
            raise ConfigError(f"--set {item!r}: expected key=value, e.g. merge.threshold=0.3")
        node = data
        for i, part in enumerate(parts[:-1]):
            sub = node.get(part)
            if sub is not None and not isinstance(sub, dict):
                raise ConfigError(f"--set {item!r}: {'.'.join(parts[:i + 1])} is a value, not a section")
            node[part] = dict(sub or {})
            node = node[part]
        try:
            node[parts[-1]] = yaml.safe_load(raw)
        except yaml.YAMLError:
            raise ConfigError(f"--set {item!r}: the value is not a YAML scalar") from None
    return data


# --- configuration files --------------------------------------------------------------


def read_config_file(path: str | Path, cls, section: str) -> dict:
    """The mapping of ``cls``'s values in a YAML file, checked against the declarations.

    The file is either a sectioned (workflow) configuration, whose top-level keys
    are section names (``segment:``, ``tiles:``, ... see :data:`SECTIONS`), or a
    mapping of ``cls``'s own keys.
    """
    path = Path(path)
    if path.is_dir():
        raise ConfigError(f"{path}: is a folder, not a YAML configuration file")
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"{path}: configuration file not found") from None
    except OSError as exc:
        raise ConfigError(f"{path}: cannot be read ({exc.strerror or exc})") from None
    try:
        if b"\0" in raw:
            raise UnicodeDecodeError("utf-8", raw, 0, 1, "NUL byte")
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ConfigError(f"{path}: not a YAML configuration file (binary content)") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})") from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping at the top level, got {type(data).__name__} {data!r:.60}")
    known = list(SECTIONS) + WORKFLOW_KEYS
    where = ""
    if any(k in known for k in data):  # a sectioned configuration
        for key, value in data.items():
            if key not in known:
                close = difflib.get_close_matches(str(key), known, n=1)
                hint = f"did you mean {close[0]!r}? " if close else ""
                raise ConfigError(f"{path}: unknown section {key!r} ({hint}known: {', '.join(known)})")
            if key in SECTIONS and value is not None and not isinstance(value, dict):
                raise ConfigError(f"{path}: section {key!r} must be a mapping, got {value!r:.60}")
        data, where = (data.get(section) or {}), section
    else:
        fieldnames = {f.name for f in fields(cls)}
        for key in data:
            close = difflib.get_close_matches(str(key), list(SECTIONS), n=1)
            if key not in fieldnames and close:
                raise ConfigError(f"{path}: unknown section {key!r} (did you mean {close[0]!r}? known: {', '.join(known)})")
    try:
        from_dict(cls, data, where)
    except ConfigError as exc:
        raise ConfigError(f"{path}: {exc}") from None
    return data


def load_config(path: str | Path | None = None, overrides: list[str] | None = None, *, cls=None, section: str = "segment", **top):
    """Read a YAML file (optional), apply ``--set`` overrides and top-level values.

    Returns a ``cls`` (default: the class of ``section``, :class:`SegmentConfig`
    for ``segment``); a workflow ``config.yaml`` keeps each class under its
    ``section`` key.
    """
    cls = cls or SECTIONS[section]
    data: dict = read_config_file(path, cls, section) if path is not None else {}
    data = apply_overrides(data, overrides or [])
    for key, value in top.items():
        if value is not None:
            data[key] = value
    return from_dict(cls, data)


# --- JSON Schema ----------------------------------------------------------------------


def _json_number(x):
    return int(x) if isinstance(x, float) and x.is_integer() and abs(x) < 2**53 else x


#: JSON Schema of a finite number.  nan passes every comparison of JSON Schema, so it is
#: refused as the only number that satisfies the empty range {minimum: 1, maximum: 0}
SCHEMA_DEFS = {
    "finite": {
        "$comment": "finite: not inf, -inf or nan (only nan lies in the empty range minimum 1, maximum 0)",
        "not": {"anyOf": [{"enum": [math.inf, -math.inf]}, {"type": "number", "minimum": 1, "maximum": 0}]},
    },
    "not_nan": {
        "$comment": "not nan (the only number in the empty range minimum 1, maximum 0)",
        "not": {"type": "number", "minimum": 1, "maximum": 0},
    },
}


def json_schema(cls, *, defs: bool = True) -> dict:
    """JSON Schema of a config class: types, ranges, finiteness, choices, documentation, defaults.

    Float parameters refer to ``#/$defs/finite`` (or ``not_nan``); with ``defs``
    the schema holds those :data:`SCHEMA_DEFS` (a schema that embeds this one as
    a property passes ``defs=False`` and holds them at its own root).
    """
    schema = _json_schema(cls)
    return {"$defs": SCHEMA_DEFS, **schema} if defs else schema


def _json_schema(cls) -> dict:
    hints = _hints(cls)
    props = {}
    for f in fields(cls):
        kind = hints[f.name]
        meta = f.metadata
        if _is_section(f):
            sub = _json_schema(kind)
            if meta.get("doc"):
                sub = {"description": meta["doc"], **sub}
            props[f.name] = sub
            continue
        optional = type(None) in typing.get_args(kind)
        if optional:
            kind = next(k for k in typing.get_args(kind) if k is not type(None))
        entry = dict({bool: {"type": "boolean"}, int: {"type": "integer"}, float: {"type": "number"}}.get(
            kind, {"type": "string"}))
        if optional:
            entry["type"] = [entry["type"], "null"]
        if meta.get("choices") is not None:
            entry["enum"] = list(meta["choices"])
        if meta.get("min") is not None:
            entry["exclusiveMinimum" if meta.get("exclusive_min") else "minimum"] = _json_number(meta["min"])
        if meta.get("max") is not None:
            entry["exclusiveMaximum" if meta.get("exclusive_max") else "maximum"] = _json_number(meta["max"])
        if kind is float:
            entry["$ref"] = "#/$defs/not_nan" if meta.get("allow_inf") else "#/$defs/finite"
        entry["description"] = doc_with_unit(meta)
        entry["default"] = f.default
        props[f.name] = entry
    return {"type": "object", "additionalProperties": False, "properties": props}
