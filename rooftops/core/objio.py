"""The OBJ reader of rooftops: vertices and (fan-triangulated) faces of a Wavefront OBJ file.

trimesh's OBJ reader takes a negative (relative) index as counted from the end
of the file rather than from the vertices read so far, keeps only the vertices
that faces use and accepts index 0; this one follows the format:

- ``v x y z [w | r g b]``: a vertex (the extra numbers are ignored);
- ``f a b c ...``: a face, each corner ``v``, ``v/vt``, ``v//vn`` or ``v/vt/vn``;
  ``v`` counts from 1, a negative ``v`` counts back from the last vertex read
  so far (-1 is that vertex); polygons are fan-triangulated (corner 0 with
  every following pair);
- every other statement (``vt``, ``vn``, ``g``, ``o``, ``usemtl``, ``l``, ...) and
  ``#`` comments are ignored; a line ending in ``\\`` continues on the next.

Every problem raises :class:`rooftops.core.errors.MeshError` naming the file
and the line.
"""

from __future__ import annotations

import re

import numpy as np

from rooftops.core.errors import MeshError, check_input_file

_V3 = re.compile(r"^v[ \t]+(\S+[ \t]+\S+[ \t]+\S+)[ \t]*$", re.M)
_F3 = re.compile(r"^f[ \t]+(\S+[ \t]+\S+[ \t]+\S+)[ \t]*$", re.M)
_VF = re.compile(r"^[ \t]*[vf][ \t]", re.M)


def _read_plain(text: str):
    """Vertices and triangles of the common plain file (every ``v`` line ``v x y z``, every ``f`` line a
    triangle of positive indices, ``vt``/``vn`` parts allowed, no comment after them), parsed in one
    vectorised pass; None for any other file (the line-by-line reader takes it)."""
    v, f = _V3.findall(text), _F3.findall(text)
    if not v or not f or len(v) + len(f) != len(_VF.findall(text)):  # a line of other form: line by line
        return None
    vtext, ftext = " ".join(v), " ".join(f)
    if "#" in vtext or "#" in ftext or "-" in ftext:
        return None
    if "/" in ftext:
        ftext = re.sub(r"/\S*", "", ftext)
    try:
        vertices = np.array(vtext.split(), dtype=np.float64).reshape(-1, 3)
        faces = np.array(ftext.split(), dtype=np.int64).reshape(-1, 3) - 1
    except ValueError:
        return None
    if faces.min() < 0 or faces.max() >= len(vertices):
        return None  # the line-by-line reader names the line
    return vertices, faces


def read_obj(path) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (n, 3) float64 and triangles (m, 3) int64 of an OBJ file (every vertex kept, in file order)."""
    path = check_input_file(path, MeshError, "an OBJ file")
    raw = path.read_bytes()
    if b"\0" in raw:
        raise MeshError(f"{path}: not a valid OBJ file (binary content: NUL bytes)")
    text = raw.decode("latin-1")  # OBJ is ASCII; names in comments and groups may be anything
    if "\r" in text:
        text = text.replace("\r\n", "\n")
    if "\\\n" in text:
        text = text.replace("\\\n", " ")
    fast = _read_plain(text)
    if fast is not None:
        return fast
    lines = text.splitlines()
    vertex_text: list[list[str]] = []
    vertex_line: list[int] = []
    tris: list[tuple[int, int, int]] = []
    tri_line: list[int] = []
    for number, line in enumerate(lines, 1):
        if not line or line[0] not in "vf \t":
            continue
        parts = line.split("#", 1)[0].split()
        if not parts:
            continue
        key = parts[0]
        if key == "v":
            if len(parts) < 4:
                raise MeshError(f"{path}, line {number}: a vertex needs x y z, got {line.strip()[:60]!r}")
            vertex_text.append(parts[1:4])
            vertex_line.append(number)
        elif key == "f":
            if len(parts) < 4:
                raise MeshError(f"{path}, line {number}: a face needs at least 3 corners, got {line.strip()[:60]!r}")
            n = len(vertex_text)
            corners = []
            for corner in parts[1:]:
                try:
                    k = int(corner.split("/", 1)[0])
                except ValueError:
                    raise MeshError(f"{path}, line {number}: face corner {corner!r} is not a vertex number") from None
                if k > 0:
                    corners.append(k - 1)
                elif k < 0:
                    if n + k < 0:
                        raise MeshError(f"{path}, line {number}: face corner {k} refers back past the first vertex "
                                        f"({n} read so far)")
                    corners.append(n + k)
                else:
                    raise MeshError(f"{path}, line {number}: face corner 0 (OBJ counts vertices from 1)")
            for i in range(1, len(corners) - 1):
                tris.append((corners[0], corners[i], corners[i + 1]))
                tri_line.append(number)
    if not vertex_text:
        raise MeshError(f"{path}: not a valid OBJ file (no vertex lines 'v x y z')")
    if not tris:
        raise MeshError(f"{path}: the mesh has no faces (a point cloud?)")
    try:
        vertices = np.array(vertex_text, dtype=np.float64)
    except ValueError:
        for row, number in zip(vertex_text, vertex_line):
            try:
                [float(x) for x in row]
            except ValueError:
                raise MeshError(f"{path}, line {number}: vertex coordinates {' '.join(row)!r} are not numbers") from None
        raise  # pragma: no cover
    faces = np.array(tris, dtype=np.int64)
    beyond = faces.max(axis=1) >= len(vertices)
    if beyond.any():
        k = int(np.flatnonzero(beyond)[0])
        raise MeshError(f"{path}, line {tri_line[k]}: face corner {int(faces[k].max()) + 1} refers to a vertex that "
                        f"does not exist (the file holds {len(vertices)} vertices)")
    return vertices, faces

