"""The triangle mesh of rooftops (:class:`Mesh`, derived data cached once) and mesh reading.

The reading goes through :func:`rooftops.core.plyio.read_ply` for PLY (ASCII or
binary, float64), :func:`rooftops.core.objio.read_obj` for OBJ and trimesh for
the other formats (OFF, STL, GLB/glTF); the repair for segmentation is
:mod:`rooftops.segment.s1_intake`.  Every reader refuses, naming the file: a
file whose content is another format than its suffix says (a PLY named .obj),
a truncated file (against the counts its header declares), NaN or infinite
coordinates, coordinates beyond ±1e9 m, and coordinates stored too coarsely
for the mesh's edges (float32 at UTM northings:
:func:`rooftops.core.errors.check_coordinates`).
"""

from __future__ import annotations

from dataclasses import InitVar, dataclass, field
from functools import cached_property
from pathlib import Path

import numba
import numpy as np

from rooftops.core.errors import (  # MeshError: defined there, imported from here
    MeshError,
    check_coordinates,
    check_input_file,
    rounding_step,
)
from rooftops.core.order import lexsort_rows
from rooftops.core.topology import Topology, face_areas, face_centres, face_normals, topology, vertex_face_matrix


@dataclass(frozen=True, eq=False)
class Mesh:
    """A triangle mesh in a local, z-up frame, with its derived data computed once.

    vertices : (n, 3) float64, local coordinates (``world = R.T @ local + origin``), read-only
    faces    : (m, 3) int64 vertex indices, read-only
    origin   : (3,) float64, the world position of the local origin (default 0)
    rotation : (3, 3) float64, world -> local rotation (identity for z-up input)
    scale    : optional (init only), the length unit of the scale-relative
        tolerances, returned by :attr:`median_edge_length`; computed from
        the mesh when not given (intake gives the input mesh's value)

    The derived data below is computed on first use and cached (the mesh is
    immutable; its arrays are read-only views, so the caller's arrays stay
    writeable — do not modify them behind the mesh's back):

    topology           : :class:`~rooftops.core.topology.Topology` of the faces
    face_normals       : (m, 3) unit geometric normals
    face_areas         : (m,) triangle areas
    face_centres       : (m, 3) centroids
    face_moments       : :class:`~rooftops.core.planes.Moments` of every face
    edge_lengths       : (e,) lengths of the topology's edges
    vertex_face_matrix : sparse (n, m) vertex-face incidence (csr, 0/1)
    median_edge_length : the scale (see ``scale``)

    :meth:`with_vertices` gives the same faces with other vertex positions
    (e.g. denoised ones), sharing the topology and the scale.
    """

    vertices: np.ndarray
    faces: np.ndarray
    origin: np.ndarray = field(default_factory=lambda: np.zeros(3))
    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    scale: InitVar[float | None] = None

    def __post_init__(self, scale):
        vertices = np.asarray(self.vertices, dtype=np.float64)
        faces = np.asarray(self.faces)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise MeshError(f"vertices must be an (n, 3) array, got shape {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3:
            raise MeshError(f"faces must be an (m, 3) array, got shape {faces.shape}")
        faces = faces.astype(np.int64, copy=False)
        if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
            raise MeshError("face indices refer to vertices that do not exist")
        object.__setattr__(self, "vertices", _readonly(vertices))
        object.__setattr__(self, "faces", _readonly(faces))
        object.__setattr__(self, "origin", np.asarray(self.origin, dtype=np.float64))
        object.__setattr__(self, "rotation", np.asarray(self.rotation, dtype=np.float64))
        if scale is not None:
            self.__dict__["median_edge_length"] = float(scale)

    def with_vertices(self, vertices: np.ndarray) -> "Mesh":
        """The same faces, frame, topology and scale with vertices (n, 3) moved (e.g. denoised)."""
        out = Mesh(vertices, self.faces, self.origin, self.rotation, scale=self.median_edge_length)
        if len(out.vertices) != len(self.vertices):
            raise MeshError(f"with_vertices: {len(out.vertices)} vertices for a mesh of {len(self.vertices)}")
        out.__dict__["topology"] = self.topology
        if "vertex_face_matrix" in self.__dict__:
            out.__dict__["vertex_face_matrix"] = self.vertex_face_matrix
        return out

    def forget(self, *names: str) -> None:
        """Drop the cached derived data ``names`` (e.g. ``"vertex_face_matrix"``) to free its
        memory; it is computed again if asked for.  Unknown names are an error."""
        for name in names:
            if not isinstance(getattr(type(self), name, None), cached_property):
                raise AttributeError(f"Mesh.forget: {name!r} is not cached derived data")
            self.__dict__.pop(name, None)

    @cached_property
    def topology(self) -> Topology:
        return topology(self.faces)

    @cached_property
    def face_normals(self) -> np.ndarray:
        normals, areas = face_normals(self.vertices, self.faces)
        self.__dict__.setdefault("face_areas", _readonly(areas))  # the same floats as face_areas'
        return _readonly(normals)

    @cached_property
    def face_areas(self) -> np.ndarray:
        return _readonly(face_areas(self.vertices, self.faces))

    @cached_property
    def face_moments(self):
        from rooftops.core.planes import Moments

        packed = Moments.of_faces(self.vertices, self.faces, self.face_areas).packed()
        return Moments.of_packed(_readonly(packed))

    @cached_property
    def face_centres(self) -> np.ndarray:
        return _readonly(face_centres(self.vertices, self.faces))

    @cached_property
    def edge_lengths(self) -> np.ndarray:
        e = self.topology.edges
        return _readonly(_lengths(self.vertices, e[:, 0], e[:, 1]))

    @cached_property
    def vertex_face_matrix(self):
        return vertex_face_matrix(self.faces, len(self.vertices))

    @cached_property
    def vertex_density(self) -> float:
        """Vertices used by the faces per unit of surface area (per m² on a metric mesh)."""
        return _used_vertices(self.faces, len(self.vertices)) / max(float(self.face_areas.sum()), 1e-300)

    @cached_property
    def median_edge_length(self) -> float:
        """Median length of the faces' non-zero edges (each face's three sides)."""
        return median_edge_length(self.vertices, self.faces)


def _readonly(a: np.ndarray) -> np.ndarray:
    """A read-only view of ``a`` (``a`` itself stays writeable)."""
    view = a.view()
    view.flags.writeable = False
    return view


def read_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """Read vertices (n, 3) float64 and faces (m, 3) int64 from a mesh file.

    Scenes (GLB/glTF with several nodes) are flattened with their transforms.
    Raises :class:`MeshError` naming the file for every problem.
    """
    import trimesh

    path = check_input_file(path)
    suffix = path.suffix.lower()
    if suffix == ".ply":
        from rooftops.core.plyio import read_ply

        ply = read_ply(path)
        return ply.vertices, ply.faces
    _check_content(path, suffix)
    if suffix == ".obj":
        from rooftops.core.objio import read_obj

        vertices, faces = read_obj(path)
        check_coordinates(path, vertices, faces)
        return vertices, faces
    try:
        loaded = trimesh.load(str(path), process=False, force=None)
    except Exception as exc:  # trimesh raises many types for broken files
        if suffix == ".off":
            _check_off_lines(path)
        raise MeshError(f"{path}: not a valid {FORMATS[suffix]} file: damaged or truncated (the reader said "
                        f"{type(exc).__name__}: {exc})") from None
    if isinstance(loaded, trimesh.Scene):
        geoms = [g for g in loaded.dump() if isinstance(g, trimesh.Trimesh)]
        if not geoms and suffix == ".stl":
            raise MeshError(f"{path}: not a valid STL file: no complete triangle (an ASCII STL cut short or damaged?)")
        if not geoms:
            raise MeshError(f"{path}: the scene holds no triangle mesh (point cloud or empty scene?)")
        loaded = trimesh.util.concatenate(geoms)
    if not isinstance(loaded, trimesh.Trimesh):
        raise MeshError(f"{path}: holds a {type(loaded).__name__}, not a triangle mesh (a point cloud?)")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    faces = np.asarray(loaded.faces, dtype=np.int64)
    if len(faces) == 0:
        raise MeshError(f"{path}: the mesh has no faces (a point cloud?)")
    if len(faces) and (faces.min() < 0 or faces.max() >= len(vertices)):
        raise MeshError(f"{path}: faces index vertices that do not exist (the file holds {len(vertices)} vertices)")
    if suffix == ".off":
        _check_off_counts(path, len(vertices), len(faces))
    float32 = suffix in (".glb", ".gltf") or (suffix == ".stl" and _binary_stl(path))
    step = rounding_step(np.abs(vertices).max(axis=0), np.float32) if float32 and len(vertices) else None
    check_coordinates(path, vertices, faces, step)
    return vertices, faces


#: the formats of :func:`read_mesh` other than PLY, by suffix
FORMATS = {".obj": "OBJ", ".off": "OFF", ".stl": "STL", ".glb": "binary glTF (GLB)", ".gltf": "glTF"}
#: the first bytes of formats that a wrong suffix can hide: (magic, format, its suffix)
_MAGIC = ((b"ply", "PLY", ".ply"), (b"glTF", "binary glTF (GLB)", ".glb"), (b"OFF", "OFF", ".off"),
          (b"\x89PNG", "a PNG image", None), (b"\xff\xd8\xff", "a JPEG image", None), (b"PK\x03\x04", "a ZIP archive", None))


def _check_content(path: Path, suffix: str) -> None:
    """Refuse a file whose first bytes say it is another format than its suffix (a PLY renamed .obj)."""
    if suffix not in FORMATS:
        raise MeshError(f"{path}: unknown mesh format {path.suffix!r} (expected .ply, {', '.join(FORMATS)})")
    with open(path, "rb") as fh:
        head = fh.read(84)
    if suffix == ".stl" and _binary_stl(path):
        return  # the 80-byte header of a binary STL may start with anything
    if suffix == ".stl" and not head.lstrip().lower().startswith(b"solid"):
        size = path.stat().st_size
        n = int.from_bytes(head[80:84], "little") if len(head) >= 84 else None
        declared = f"its header declares {n} triangles ({84 + 50 * n} bytes)" if n is not None else "it has no complete header"
        raise MeshError(f"{path}: not a valid STL file: truncated or damaged (a binary STL, {declared}; the file has "
                        f"{size} bytes)")
    for magic, name, own in _MAGIC:
        if head.startswith(magic) and own != suffix:
            hint = f"; rename it {own}" if own else ""
            raise MeshError(f"{path}: not a valid {FORMATS[suffix]} file (its content looks like {name}{hint})")
    if suffix == ".glb" and not head.startswith(b"glTF"):
        raise MeshError(f"{path}: not a valid binary glTF (GLB) file (it does not start with 'glTF')")


def _off_counts(path: Path) -> tuple[int, int, list[str]]:
    """The vertex and face counts of an OFF header and the data lines after it (no comments, no blank lines)."""
    lines = [w for w in (line.split("#", 1)[0].strip() for line in path.read_bytes().decode("latin-1").splitlines()) if w]
    words, k = [], 0
    while k < len(lines) and len(words) < 3:
        words += lines[k].split()
        k += 1
    if words and words[0].upper().endswith("OFF"):
        words = words[1:]
        if len(words) < 2 and k < len(lines):
            words += lines[k].split()
            k += 1
    try:
        return int(words[0]), int(words[1]), lines[k:]
    except (IndexError, ValueError):
        raise MeshError(f"{path}: not a valid OFF file (no vertex and face counts after 'OFF')") from None


def _check_off_lines(path: Path) -> None:
    """Refuse an OFF file with fewer data lines than its header declares, or a line cut short."""
    nv, nf, data = _off_counts(path)
    if len(data) < nv + nf:
        have_v, have_f = min(len(data), nv), max(len(data) - nv, 0)
        raise MeshError(f"{path}: truncated: the header declares {nv} vertices and {nf} faces, the file ends after "
                        f"{have_v} vertices and {have_f} faces")
    for i, line in enumerate(data[:nv]):
        if len(line.split()) < 3:
            raise MeshError(f"{path}: vertex {i} has fewer than 3 coordinates ({line[:60]!r})")


def _check_off_counts(path: Path, n_vertices: int, n_triangles: int) -> None:
    """Refuse an OFF file that holds fewer vertices or faces than its header declares (a truncated file)."""
    nv, nf, _ = _off_counts(path)
    if n_vertices < nv or n_triangles < nf:  # polygons give more triangles than faces, never fewer
        raise MeshError(f"{path}: truncated: the header declares {nv} vertices and {nf} faces, the file holds "
                        f"{n_vertices} vertices and {n_triangles} triangles")


def _binary_stl(path: Path) -> bool:
    """True when the file's size is that of a binary STL with the face count of its header."""
    size = path.stat().st_size
    if size < 84:
        return False
    with open(path, "rb") as fh:
        fh.seek(80)
        n = int.from_bytes(fh.read(4), "little")
    return size == 84 + 50 * n


def read_georeferenced_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray, object]:
    """Vertices (n, 3) float64, faces (m, 3) int64 and the georeference of a mesh file.

    The georeference (:class:`rooftops.core.georef.Georeference`) is that of a
    PLY's header comments (the mesh of ``rooftops reconstruct`` and every PLY
    cut from it); None for a PLY without them and for the other formats (taken
    as metric and unreferenced).  Raises :class:`MeshError` naming the file
    for every problem, a malformed georeference included.
    """
    path = check_input_file(path)
    if path.suffix.lower() != ".ply":
        return (*read_mesh(path), None)
    from rooftops.core.georef import Georeference
    from rooftops.core.plyio import read_ply

    ply = read_ply(path)
    try:
        georeference = Georeference.from_ply_comments(ply.comments, where=str(path))
    except ValueError as exc:
        raise MeshError(str(exc)) from None
    return ply.vertices, ply.faces, georeference


def unique_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First index of each distinct row of (n, k) ``a`` (in sorted row order)
    and the inverse map (n,) — ``np.unique(axis=0)`` by lexsort, much faster."""
    order = lexsort_rows(a) if np.issubdtype(a.dtype, np.integer) else np.lexsort(a.T[::-1])
    s = a[order]
    new = np.ones(len(a), dtype=bool)
    new[1:] = np.any(s[1:] != s[:-1], axis=1)
    inverse = np.empty(len(a), dtype=np.int64)
    inverse[order] = np.cumsum(new) - 1
    return order[new], inverse


@numba.njit(cache=True, nogil=True)
def _used_vertices(faces, n):
    """How many of the n vertices the faces (m, 3) use."""
    used = np.zeros(n, dtype=np.bool_)
    count = 0
    for f in range(len(faces)):
        for k in range(3):
            if not used[faces[f, k]]:
                used[faces[f, k]] = True
                count += 1
    return count


def median_edge_length(vertices: np.ndarray, faces: np.ndarray) -> float:
    """Median length of the non-zero sides of the faces (m, 3) of vertices (n, 3); 0 when none."""
    lengths = _side_lengths(np.ascontiguousarray(vertices, dtype=np.float64), np.ascontiguousarray(faces, dtype=np.int64))
    zero = len(lengths) - np.count_nonzero(lengths)
    return median(lengths, skip=zero, overwrite=True) if zero < len(lengths) else 0.0


def median(x: np.ndarray, skip: int = 0, overwrite: bool = False) -> float:
    """``np.median`` of the values of a 1-D float array ``x`` but its ``skip`` least (the
    same float, by one partition: numpy's median partitions at two places, several times
    slower).  ``overwrite``: partition ``x`` itself (reordered) rather than a copy."""
    n = len(x) - skip
    if n <= 0:
        raise ValueError(f"median: no values left of {len(x)} after skipping {skip}")
    h = skip + n // 2
    if overwrite:
        x.partition(h)
        p = x
    else:
        p = np.partition(x, h)
    return float(p[h]) if n % 2 else float((p[skip:h].max() + p[h]) / 2)


def _lengths(vertices: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(k,) lengths |vertices[b] - vertices[a]| of the edges of vertex ids a, b (k,)."""
    a, b = np.asarray(a), np.asarray(b)  # int32 or int64 (a topology's columns, without a copy)
    return _edge_lengths(np.ascontiguousarray(vertices, dtype=np.float64), a if a.dtype.kind == "i" else a.astype(np.int64),
                         b if b.dtype.kind == "i" else b.astype(np.int64))


@numba.njit(cache=True, nogil=True, parallel=True)
def _edge_lengths(vertices, a, b):
    out = np.empty(len(a))
    for i in numba.prange(len(a)):
        out[i] = _distance(vertices, a[i], b[i])
    return out


@numba.njit(cache=True, nogil=True, inline="always")
def _distance(vertices, a, b):
    """|vertices[b] - vertices[a]|."""
    x = vertices[b, 0] - vertices[a, 0]
    y = vertices[b, 1] - vertices[a, 1]
    z = vertices[b, 2] - vertices[a, 2]
    return np.sqrt(x * x + y * y + z * z)


@numba.njit(cache=True, nogil=True, parallel=True)
def _side_lengths(vertices, faces):
    """(3m,) the lengths of the sides (a, b), (b, c), (c, a) of each face (m, 3), face by face."""
    out = np.empty(3 * len(faces))
    for f in numba.prange(len(faces)):
        for k in range(3):
            out[3 * f + k] = _distance(vertices, faces[f, k], faces[f, (k + 1) % 3])
    return out

