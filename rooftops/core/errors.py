"""Error types shared by the core modules (kept here, below them all, so that
:mod:`rooftops.core.mesh` and :mod:`rooftops.core.plyio` need not import each other)."""

from __future__ import annotations

from pathlib import Path


class MeshError(ValueError):
    """The input is not a usable triangle mesh; the message names file and problem."""


def check_input_file(path, error=MeshError, expected: str = "a mesh file") -> Path:
    """``path`` as a Path if it is a non-empty file; ``error`` naming it otherwise."""
    path = Path(path)
    if not path.exists():
        raise error(f"{path}: no such file")
    if path.is_dir():
        raise error(f"{path}: is a directory, expected {expected}")
    if path.stat().st_size == 0:
        raise error(f"{path}: the file is empty")
    return path
