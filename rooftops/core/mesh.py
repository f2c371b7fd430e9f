"""Mesh data type, reading, and intake (repair while keeping the input order).

The reading goes through trimesh (OBJ, PLY ascii/binary, OFF, STL, GLB/glTF);
intake then merges duplicate vertices, drops zero-area and duplicate faces and
moves the mesh to a local origin, remembering how every input face maps to a
kept face so that outputs line up with the input file face by face.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np


class MeshError(ValueError):
    """The input is not a usable triangle mesh; the message names file and problem."""


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh in a local, z-up frame.

    vertices : (n, 3) float64, local coordinates (``world = R.T @ local + origin``)
    faces    : (m, 3) int64
    origin   : (3,) float64, the world position of the local origin
    rotation : (3, 3) float64, world -> local rotation (identity for z-up input)
    """

    vertices: np.ndarray
    faces: np.ndarray
    origin: np.ndarray
    rotation: np.ndarray


def read_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read vertices (n, 3) float64 and faces (m, 3) int64 from a mesh file.

    Scenes (GLB/glTF with several nodes) are flattened with their transforms.
    Raises :class:`MeshError` naming the file for every problem.
    """
    import trimesh

    path = Path(path)
    if not path.exists():
        raise MeshError(f"{path}: no such file")
    if path.is_dir():
        raise MeshError(f"{path}: is a directory, expected a mesh file")
    if path.stat().st_size == 0:
        raise MeshError(f"{path}: the file is empty")
    try:
        loaded = trimesh.load(str(path), process=False, force=None)
    except Exception as exc:  # trimesh raises many types for broken files
        raise MeshError(f"{path}: cannot be read as a mesh ({type(exc).__name__}: {exc})") from None
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        if not geoms:
            raise MeshError(f"{path}: the scene holds no triangle mesh (point cloud or empty scene?)")
        loaded = trimesh.util.concatenate(geoms)
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{path}: holds a {type(loaded).__name__}, not a triangle mesh (a point cloud?)")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces, dtype=np.int64)
    if len(faces) == 0:
        raise MeshError(f"{path}: the mesh has no faces (a point cloud?)")
    return vertices, faces


def unique_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First index of each distinct row of (n, k) ``a`` (in sorted row order)
    and the inverse map (n,) — ``np.unique(axis=0)`` by lexsort, much faster."""
    order = np.lexsort(a.T[::-1])
    s = a[order]
    new = np.ones(len(a), dtype=bool)
    new[1:] = np.any(s[1:] != s[:-1], axis=1)
    inverse = np.empty(len(a), dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    return order[new], inverse


def face_areas(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(m,) triangle areas of vertices (n, 3), faces (m, 3)."""
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    return 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]), axis=1)
