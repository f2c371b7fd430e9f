"""Error types shared by the core modules (kept here, below them all, so that
:mod:`rooftops.core.mesh` and :mod:`rooftops.core.plyio` need not import each other)."""

from __future__ import annotations


class MeshError(ValueError):
    """The input is not a usable triangle mesh; the message names file and problem."""
