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


#: coordinates (metres) of a larger magnitude are refused: beyond it float64 arithmetic on the mesh
#: (areas, plane fits, distances of points a few centimetres apart) loses its meaning
MAX_COORDINATE = 1e9
#: the rounding step of the file's coordinates may be at most this share of the median edge
MAX_ROUNDING_SHARE = 0.1


def check_coordinates(path, vertices, faces=None, step=None, error=MeshError) -> None:
    """Refuse coordinates that are not finite, beyond :data:`MAX_COORDINATE`, or stored too coarsely.

    ``step`` (3,) is the rounding step of the file's coordinate type at the
    largest magnitude of each axis (None: float64, nothing to check); with
    ``faces`` (m, 3) a step above :data:`MAX_ROUNDING_SHARE` of the median
    edge length is refused (e.g. float32 at UTM northings, 0.5 m steps at 5.7e6).
    """
    import numpy as np

    vertices = np.asarray(vertices)
    if len(vertices) == 0:
        return
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise error(f"{path}: {int(bad.sum())} vertices with NaN or infinite coordinates (first: vertex {int(np.flatnonzero(bad)[0])})")
    size = np.abs(vertices).max(axis=0)
    if size.max() > MAX_COORDINATE:
        i = int(np.abs(vertices).max(axis=1).argmax())
        raise error(f"{path}: coordinates up to {float(size.max()):.3g} (vertex {i}): beyond ±{MAX_COORDINATE:.0e} m no "
                    "arithmetic on the mesh is meaningful; wrong units or a broken export? (metres expected)")
    if step is None or faces is None or len(faces) == 0:
        return
    step = np.asarray(step, dtype=np.float64)
    v, f = np.asarray(vertices, np.float64), np.asarray(faces)
    lengths = np.linalg.norm(v[f[:, [1, 2, 0]]] - v[f], axis=2)
    lengths = lengths[lengths > 0]
    edge = float(np.median(lengths)) if len(lengths) else 0.0
    if step.max() > MAX_ROUNDING_SHARE * edge:
        axis = int(step.argmax())
        raise error(f"{path}: the precision of the input is too coarse for its coordinates: at {'xyz'[axis]} = "
                    f"{float(size[axis]):.7g} its coordinate type rounds to steps of {float(step.max()):.3g}, "
                    f"against a median edge of {edge:.3g} (at most {MAX_ROUNDING_SHARE:g} of it is usable); "
                    "write the vertices as double, or in a local frame near the origin")


def rounding_step(size, dtype):
    """(3,) rounding step of coordinates of type ``dtype`` at magnitudes ``size`` (3,); None for float64."""
    import numpy as np

    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        if dtype.itemsize >= 8:
            return None
        return np.spacing(np.asarray(size, dtype=dtype)).astype(np.float64)
    return np.ones(3)  # integer coordinates
