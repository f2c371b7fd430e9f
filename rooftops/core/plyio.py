"""The one PLY reader and writer of rooftops (built on :mod:`plyfile`).

Every PLY that rooftops reads or writes goes through :func:`read_ply` and
:func:`write_ply`:

- vertices are float64 (``property double x y z``) so UTM-size coordinates
  (5e6 m) keep sub-millimetre precision; faces are ``property list uchar int
  vertex_indices``; extra vertex and face properties are typed (``int`` for
  integer labels, ``float`` / ``double`` for floats, ``uchar`` for colours);
- files are binary little-endian by default, ASCII on request; reading takes
  ASCII, binary little-endian and binary big-endian;
- polygons with more than three corners are **fan-triangulated** on reading
  (corner 0 with every following pair), their face properties repeated for
  each triangle; :attr:`PlyMesh.polygon` maps every triangle to its input face;
- every problem (missing, empty, truncated or non-PLY file, no vertex or face
  element, NaN or infinite coordinates, coordinates beyond ±1e9 m or stored
  in a type too coarse for the mesh's edges, e.g. float32 at UTM northings,
  face indices out of range, a missing, non-integer or too large label
  property) raises :class:`PlyError` (a :class:`rooftops.core.mesh.MeshError`)
  whose message names the file; a truncated file's says what its header
  declares and where the file ends.

Binary files are read by :meth:`plyfile.PlyData.read` (memory-mapped when all
faces are triangles, element by element otherwise).  ASCII files whose lines
are regular (a fixed number of numbers per line in each element: the common
case) are parsed in one vectorised pass; any other ASCII file goes through
plyfile's line-by-line reader, which also words the parse errors.  Writing
takes the header from plyfile's element descriptions and writes the body with
numpy (plyfile writes list properties row by row, ~100x slower).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rooftops import __version__
from rooftops.core.errors import MeshError, check_coordinates, check_input_file, rounding_step

#: PLY type names -> numpy type codes (both spellings of the PLY spec)
PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1",
    "short": "i2", "int16": "i2", "ushort": "u2", "uint16": "u2",
    "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}

#: vertex properties read into :attr:`PlyMesh.normals` / ``vertex_colours``
#: rather than ``vertex_properties`` (likewise colours of faces)
NORMAL_NAMES = ("nx", "ny", "nz")
COLOUR_NAMES = ("red", "green", "blue", "alpha")
FACE_LIST_NAMES = ("vertex_indices", "vertex_index")

_INT32 = np.iinfo(np.int32)
_INT53 = 2**53  # the largest integers a float64 holds exactly


class PlyError(MeshError):
    """A PLY file cannot be read or written; the message names the file and the problem."""


@dataclass(frozen=True)
class PlyMesh:
    """The content of a PLY file.

    path              : the file read
    vertices          : (n, 3) float64
    faces             : (m, 3) int64 triangles ((0, 3) for a point cloud)
    vertex_properties : {name: (n,) array} every other scalar vertex property, file types
    face_properties   : {name: (m,) array} every other scalar face property, file types
    normals           : (n, 3) float64 or None (``nx ny nz``)
    vertex_colours    : (n, 3 | 4) uint8 or None (``red green blue [alpha]``)
    face_colours      : (m, 3 | 4) uint8 or None
    polygon           : (m,) int64 input face of each triangle, None when all were triangles
    text              : True for an ASCII file
    comments          : the header's comments
    """

    path: Path
    vertices: np.ndarray
    faces: np.ndarray
    vertex_properties: dict = field(default_factory=dict)
    face_properties: dict = field(default_factory=dict)
    normals: np.ndarray | None = None
    vertex_colours: np.ndarray | None = None
    face_colours: np.ndarray | None = None
    polygon: np.ndarray | None = None
    text: bool = False
    comments: tuple = ()

    def face_label(self, name: str) -> np.ndarray:
        """The face property ``name`` as (m,) int64 labels.

        Raises :class:`PlyError` when the property is missing or holds a
        non-integer (or non-finite) value: labels are never truncated.
        """
        if name not in self.face_properties:
            have = ", ".join(self.face_properties) or "none"
            raise PlyError(f"{self.path}: no face property {name!r} (has: {have})")
        return _as_labels(self.face_properties[name], f"{self.path}: face property {name!r}")


def _as_labels(values: np.ndarray, what: str) -> np.ndarray:
    values = np.asarray(values)
    if values.dtype == bool:
        return values.astype(np.int64)
    if np.issubdtype(values.dtype, np.integer):
        if values.dtype.kind == "u" and values.dtype.itemsize == 8 and len(values) and values.max() > _INT53:
            i = int(np.argmax(values))
            raise PlyError(f"{what}: label {values[i].item()} (face {i}) is too large (at most {_INT53})")
        return values.astype(np.int64)
    if not np.issubdtype(values.dtype, np.floating):
        raise PlyError(f"{what}: {values.dtype} values, expected integer labels")
    bad = ~np.isfinite(values) | (values != np.round(values))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise PlyError(f"{what}: {int(bad.sum())} non-integer value(s) (face {i}: {values[i].item()!r}), expected integer labels")
    huge = np.abs(values) > _INT53
    if huge.any():
        i = int(np.flatnonzero(huge)[0])
        raise PlyError(f"{what}: {int(huge.sum())} label(s) too large to be exact integers (face {i}: {values[i].item()!r}; "
                       f"at most {_INT53})")
    return values.astype(np.int64)


# --- reading -------------------------------------------------------------------------------


def read_ply(path, *, require_faces: bool = True) -> PlyMesh:
    """Read a PLY file (ASCII or binary, either byte order).

    Returns a :class:`PlyMesh`: vertices (n, 3) float64, faces (m, 3) int64
    (polygons fan-triangulated), the other vertex and face properties, normals
    and colours.  With ``require_faces=False`` a file without a face element
    (a point cloud) gives (0, 3) faces.  Raises :class:`PlyError` naming the
    file for every problem.
    """
    path = check_input_file(path, PlyError, "a PLY file")
    with open(path, "rb") as fh:
        if fh.read(3) != b"ply":
            raise PlyError(f"{path}: not a PLY file (it does not start with 'ply')")
    elements, text, comments = _read_elements(path)
    return _to_mesh(path, elements, text, comments, require_faces)


def _read_elements(path: Path) -> tuple[dict, bool, tuple]:
    """{element: {property: (count,) or (count, k) or object (count,) array}}, text, comments."""
    import plyfile

    header = _scan_header(path)
    if header is not None and header["text"]:
        fast = _read_ascii_regular(path, header)
        if fast is not None:
            return fast, True, tuple(header["comments"])
    import warnings

    known = {"face": {name: 3 for name in FACE_LIST_NAMES}}
    try:
        with warnings.catch_warnings():  # numpy's "input contained no data" of a truncated ASCII body: the error says it
            warnings.simplefilter("ignore")
            try:
                ply = plyfile.PlyData.read(str(path), known_list_len=known)
            except plyfile.PlyElementParseError as exc:
                if exc.message != "unexpected list length":
                    raise
                ply = plyfile.PlyData.read(str(path), mmap=False)  # polygons: row by row
    except (plyfile.PlyParseError, ValueError, UnicodeDecodeError, OSError, EOFError, IndexError, MemoryError) as exc:
        raise PlyError(f"{path}: {_plyfile_message(exc)}") from None
    elements = {}
    for el in ply.elements:
        data = el.data
        elements[el.name] = {p.name: np.array(data[p.name]) for p in el.properties}
    return elements, bool(ply.text), tuple(ply.comments)


def _plyfile_message(exc: Exception) -> str:
    import plyfile

    if isinstance(exc, plyfile.PlyElementParseError):
        el = exc.element
        if exc.message in ("early end-of-file", "early end-of-line") and el is not None and exc.row is not None:
            # a row cut short: the file ends (or, in ASCII, the line ends) before the header's count
            what = {"vertex": "vertices", "face": "faces"}.get(el.name, f"{el.name!r} elements")
            return (f"truncated: the header declares {el.count} {what}, the file ends after {exc.row}"
                    + (f" (the next lacks {exc.prop.name!r})" if exc.prop is not None else ""))
        where = f"element {el.name!r}" if el is not None else "data"
        if exc.row is not None:
            where += f", row {exc.row}"
        if exc.prop is not None:
            where += f", property {exc.prop.name!r}"
        return f"not a valid PLY file: {exc.message} in {where}"
    if isinstance(exc, plyfile.PlyHeaderParseError):
        return f"not a valid PLY file: bad header: {exc.message}" + (f" (line {exc.line})" if exc.line else "")
    if isinstance(exc, MemoryError):
        return "not a valid PLY file: its header declares more data than memory holds (a damaged header?)"
    return f"not a valid PLY file: damaged or truncated (the reader said {type(exc).__name__}: {exc})"


def read_ply_comments(path) -> tuple:
    """The header comments (tuple of str) of a PLY file, read without its body.

    Raises :class:`PlyError` naming the file when it is not a PLY file.
    """
    path = check_input_file(path, PlyError, "a PLY file")
    with open(path, "rb") as fh:
        if fh.read(3) != b"ply":
            raise PlyError(f"{path}: not a PLY file (it does not start with 'ply')")
    header = _scan_header(path)
    return tuple(header["comments"]) if header is not None else _read_elements(path)[2]


def _scan_header(path: Path) -> dict | None:
    """The header as {text, comments, elements: [(name, count, [(prop, type) | (prop, len type, value type)])],
    offset}; None when anything is unusual (plyfile then reads, and words the error)."""
    with open(path, "rb") as fh:
        head = fh.read(1 << 16)
    end = head.find(b"end_header")
    if end < 0:
        return None
    stop = head.find(b"\n", end)
    if stop < 0:
        return None
    try:
        lines = head[:end].decode("ascii").splitlines()
    except UnicodeDecodeError:
        return None
    out = {"text": None, "comments": [], "elements": [], "offset": stop + 1}
    for line in lines[1:]:
        words = line.split()
        if not words:
            continue
        if words[0] == "format" and len(words) == 3:
            out["text"] = words[1] == "ascii"
        elif words[0] == "comment":
            out["comments"].append(line.strip()[len("comment"):].strip())
        elif words[0] == "obj_info":
            continue
        elif words[0] == "element" and len(words) == 3 and words[2].isdigit():
            out["elements"].append((words[1], int(words[2]), []))
        elif words[0] == "property" and out["elements"]:
            props = out["elements"][-1][2]
            if len(words) == 3 and words[1] in PLY_TYPES:
                props.append((words[2], PLY_TYPES[words[1]]))
            elif len(words) == 5 and words[1] == "list" and words[2] in PLY_TYPES and words[3] in PLY_TYPES:
                props.append((words[4], PLY_TYPES[words[2]], PLY_TYPES[words[3]]))
            else:
                return None
        else:
            return None
    return out if out["text"] is not None else None


def _read_ascii_regular(path: Path, header: dict) -> dict | None:
    """Vectorised ASCII body reading when each element's lines hold a fixed number of
    numbers (list properties of one length per element); None otherwise."""
    with open(path, "rb") as fh:
        fh.seek(header["offset"])
        try:
            lines = fh.read().decode("ascii").splitlines()
        except UnicodeDecodeError:
            return None
    elements, row = {}, 0
    for name, count, props in header["elements"]:
        chunk = lines[row : row + count]
        row += count
        if len(chunk) < count:
            return None
        out = {}
        if count == 0:
            for p in props:
                out[p[0]] = np.zeros((0,) if len(p) == 2 else (0, 3), dtype=p[-1])
            elements[name] = out
            continue
        first = chunk[0].split()
        widths, pos = [], 0
        for p in props:  # numbers per property, from the first line
            if len(p) == 2:
                widths.append(1)
                pos += 1
            else:
                try:
                    k = int(first[pos])
                except (IndexError, ValueError):
                    return None
                widths.append(1 + k)
                pos += 1 + k
        try:
            values = np.array(" ".join(chunk).split(), dtype=np.float64)
        except ValueError:
            return None
        if len(values) != count * pos:
            return None
        values = values.reshape(count, pos)
        col = 0
        for p, w in zip(props, widths):
            if len(p) == 2:
                out[p[0]] = _typed(values[:, col], p[1])
            else:
                if not np.all(values[:, col] == w - 1):
                    return None
                out[p[0]] = _typed(values[:, col + 1 : col + w], p[2])
            if out[p[0]] is None:
                return None
            col += w
        elements[name] = out
    return elements


def _typed(values: np.ndarray, code: str) -> np.ndarray | None:
    """``values`` (float64) as numpy type ``code``; None when an integer type gets a non-integer
    or an out-of-range value (plyfile then reads the file and words the error)."""
    dtype = np.dtype(code)
    if dtype.kind == "f":
        return values.astype(dtype)
    info = np.iinfo(dtype)
    if not np.all((values == np.round(values)) & (values >= info.min) & (values <= info.max)):
        return None
    return values.astype(dtype)


def _to_mesh(path: Path, elements: dict, text: bool, comments: tuple, require_faces: bool) -> PlyMesh:
    if "vertex" not in elements:
        raise PlyError(f"{path}: no 'vertex' element (has: {', '.join(elements) or 'none'})")
    vprops = dict(elements["vertex"])
    missing = [c for c in "xyz" if c not in vprops]
    if missing:
        raise PlyError(f"{path}: the vertex element has no {', '.join(missing)} property")
    types = [np.asarray(vprops[c]).dtype for c in "xyz"]
    vertices = np.stack([np.asarray(vprops.pop(c), np.float64).reshape(-1) for c in "xyz"], axis=1)
    n = len(vertices)
    check_coordinates(path, vertices, error=PlyError)
    normals = None
    if all(c in vprops for c in NORMAL_NAMES):
        normals = np.stack([np.asarray(vprops.pop(c), np.float64) for c in NORMAL_NAMES], axis=1)
    vertex_colours = _pop_colours(vprops)
    vertex_properties = _scalars(vprops)

    face_list = None
    fprops = {}
    if "face" in elements:
        fprops = dict(elements["face"])
        name = next((k for k in FACE_LIST_NAMES if k in fprops), None)
        if name is None:
            raise PlyError(f"{path}: the face element has no vertex_indices list")
        face_list = fprops.pop(name)
    if face_list is None or len(face_list) == 0:
        if require_faces:
            raise PlyError(f"{path}: " + ("no 'face' element (a point cloud?)" if face_list is None else "the mesh has no faces"))
        return PlyMesh(path, vertices, np.zeros((0, 3), np.int64), vertex_properties, {},
                       normals, vertex_colours, None, None, text, comments)
    faces, polygon = _triangles(path, face_list)
    if faces.min() < 0 or faces.max() >= n:
        bad = np.flatnonzero(((faces < 0) | (faces >= n)).any(axis=1))
        k = int(bad[0] if polygon is None else polygon[bad[0]])
        raise PlyError(f"{path}: {len(bad)} face(s) index vertices outside 0..{n - 1} (first: face {k}, {faces[bad[0]].tolist()})")
    coarsest = min(types, key=lambda t: (t.kind == "f", t.itemsize))  # integers, then the narrowest float
    if n and not (coarsest.kind == "f" and coarsest.itemsize >= 8):
        check_coordinates(path, vertices, faces, rounding_step(np.abs(vertices).max(axis=0), coarsest), error=PlyError)
    face_colours = _pop_colours(fprops)
    face_properties = _scalars(fprops)
    if polygon is not None:
        face_properties = {k: v[polygon] for k, v in face_properties.items()}
        face_colours = None if face_colours is None else face_colours[polygon]
    return PlyMesh(path, vertices, faces, vertex_properties, face_properties,
                   normals, vertex_colours, face_colours, polygon, text, comments)


def _pop_colours(props: dict) -> np.ndarray | None:
    rgb = COLOUR_NAMES[:3]
    if not all(c in props and np.asarray(props[c]).dtype == np.uint8 for c in rgb):
        return None
    names = COLOUR_NAMES if "alpha" in props and np.asarray(props["alpha"]).dtype == np.uint8 else rgb
    return np.stack([np.asarray(props.pop(c)) for c in names], axis=1)


def _scalars(props: dict) -> dict:
    """The scalar properties, native byte order (list properties other than the faces' are dropped)."""
    out = {}
    for k, v in props.items():
        v = np.asarray(v)
        if v.dtype != object and v.ndim == 1:
            out[k] = v.astype(v.dtype.newbyteorder("="), copy=False)
    return out


def _triangles(path: Path, face_list: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
    """(m, 3) int64 triangles of the face lists, polygons fanned; and the input face of
    each triangle (None when all faces were triangles)."""
    if face_list.dtype != object:
        rows = np.asarray(face_list, np.int64).reshape(len(face_list), -1)
        lists = None
        sizes = np.full(len(rows), rows.shape[1])
    else:
        lists = [np.asarray(f, np.int64).reshape(-1) for f in face_list]
        sizes = np.array([len(f) for f in lists])
        if np.all(sizes == 3):
            rows, lists = np.stack(lists), None
    if (sizes < 3).any():
        k = int(np.flatnonzero(sizes < 3)[0])
        raise PlyError(f"{path}: face {k} has {sizes[k]} corner(s), a face needs at least 3")
    if lists is None and rows.shape[1] == 3:
        return rows, None
    if lists is None:
        lists = list(rows)
    polygon = np.repeat(np.arange(len(lists)), sizes - 2)
    tris = np.empty((len(polygon), 3), np.int64)
    t = 0
    for f in lists:
        k = len(f) - 2
        tris[t : t + k, 0] = f[0]
        tris[t : t + k, 1] = f[1:-1]
        tris[t : t + k, 2] = f[2:]
        t += k
    return tris, polygon


def read_face_property(path, name: str) -> np.ndarray:
    """The integer face property ``name`` (m,) int64 of a PLY file (:meth:`PlyMesh.face_label`)."""
    return read_ply(path).face_label(name)


# --- writing -------------------------------------------------------------------------------


def write_ply(path, vertices, faces=None, *, vertex_properties: dict | None = None, face_properties: dict | None = None,
              vertex_colours=None, face_colours=None, normals=None, ascii: bool = False,
              comments: list[str] | None = None) -> Path | None:
    """Write a PLY file: binary little-endian (default) or ASCII.

    path              : file path, or a binary file object (then None is returned)
    vertices          : (n, 3) float, written as ``double x y z``
    faces             : (m, 3) int triangles (``list uchar int vertex_indices``) or None for a point cloud
    vertex_properties : {name: (n,)} extra vertex properties after the colours
    face_properties   : {name: (m,)} extra face properties after ``vertex_indices``
    vertex_colours    : (n, 3 | 4) uint8, ``uchar red green blue [alpha]``
    face_colours      : (m, 3 | 4) uint8, written after the face properties
    normals           : (n, 3) float, ``nx ny nz`` after ``x y z`` (``float`` when given
                        as float32, else ``double``)
    comments          : header comments (default: ``rooftops <version>``)

    Integer and bool properties are written as ``int`` (int32; values must fit),
    float32 ones as ``float``, other floats as ``double``.  Raises
    :class:`PlyError` for inconsistent input (nothing is written then).
    """
    import plyfile

    name = path if not hasattr(path, "write") else getattr(path, "name", "<stream>")
    vertices = np.asarray(vertices, dtype=np.float64)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise PlyError(f"{name}: vertices must be (n, 3), got {vertices.shape}")
    n = len(vertices)
    vcols = [("x", vertices[:, 0]), ("y", vertices[:, 1]), ("z", vertices[:, 2])]
    if normals is not None:
        normals = np.asarray(normals)
        if normals.shape != (n, 3):
            raise PlyError(f"{name}: normals must be ({n}, 3), got {normals.shape}")
        normals = normals.astype(np.float32 if normals.dtype == np.float32 else np.float64)
        vcols += list(zip(NORMAL_NAMES, normals.T))
    vcols += _colour_columns(name, vertex_colours, n, "vertex")
    vcols += _property_columns(name, vertex_properties, n, "vertex")
    elements = [_element("vertex", vcols, None)]
    if faces is not None:
        faces = np.asarray(faces)
        if faces.ndim != 2 or faces.shape[1] != 3 or not (np.issubdtype(faces.dtype, np.integer) or faces.size == 0):
            raise PlyError(f"{name}: faces must be (m, 3) integers, got {faces.shape} {faces.dtype}")
        faces = faces.astype(np.int64)
        m = len(faces)
        if m and (faces.min() < 0 or faces.max() >= n):
            raise PlyError(f"{name}: faces index vertices outside 0..{n - 1}")
        fcols = _property_columns(name, face_properties, m, "face")
        fcols += _colour_columns(name, face_colours, m, "face")
        elements.append(_element("face", fcols, faces.astype(np.int32)))
    elif face_properties or face_colours is not None:
        raise PlyError(f"{name}: face properties given without faces")
    comments = [f"rooftops {__version__}"] if comments is None else list(comments)
    header = plyfile.PlyData([e for e, _ in elements], text=ascii, byte_order="<", comments=comments).header

    def body(fh):
        fh.write((header + "\n").encode("ascii"))
        for _, rec in elements:
            if ascii:
                _write_ascii(fh, rec)
            else:
                fh.write(rec.tobytes())

    if hasattr(path, "write"):
        body(path)
        return None
    path = Path(path)
    with open(path, "wb") as fh:
        body(fh)
    return path


def write_labelled_ply(path, vertices, faces, face_properties: dict, colours=None, comments: list[str] | None = None) -> Path:
    """Binary PLY of a labelled mesh: :func:`write_ply` with face properties and face colours.

    vertices (n, 3), faces (m, 3), face_properties {name: (m,) ints}, colours (m, 3) uint8 or None,
    comments: header comments (default ``rooftops <version>``; a georeference's: see
    :func:`rooftops.core.georef.georeference_comments`)
    """
    return write_ply(path, vertices, faces, face_properties=face_properties, face_colours=colours, comments=comments)


def _colour_columns(name, colours, count: int, what: str) -> list:
    if colours is None:
        return []
    colours = np.asarray(colours)
    if colours.ndim != 2 or colours.shape[0] != count or colours.shape[1] not in (3, 4):
        raise PlyError(f"{name}: {what} colours must be ({count}, 3 or 4), got {colours.shape}")
    return list(zip(COLOUR_NAMES, colours.astype(np.uint8).T))


def _property_columns(name, props: dict | None, count: int, what: str) -> list:
    out = []
    for key, values in (props or {}).items():
        values = np.asarray(values)
        if values.shape != (count,):
            raise PlyError(f"{name}: {what} property {key!r} must be ({count},), got {values.shape}")
        if values.dtype == bool or np.issubdtype(values.dtype, np.integer):
            if count and (values.min() < _INT32.min or values.max() > _INT32.max):
                raise PlyError(f"{name}: {what} property {key!r} does not fit a PLY int (int32)")
            values = values.astype(np.int32)
        elif values.dtype != np.float32:
            if not np.issubdtype(values.dtype, np.floating):
                raise PlyError(f"{name}: {what} property {key!r} has type {values.dtype}, expected numbers")
            values = values.astype(np.float64)
        out.append((key, values))
    return out


def _element(name: str, columns: list, faces: np.ndarray | None):
    """(plyfile element description, little-endian numpy records of the body)."""
    import plyfile

    fields, props = [], []
    if faces is not None:
        fields += [(" n", "u1"), (" v", "<i4", (3,))]
        props.append(plyfile.PlyListProperty("vertex_indices", "uchar", "int"))
    for key, values in columns:
        fields.append((key, values.dtype.newbyteorder("<")))
        props.append(plyfile.PlyProperty(key, values.dtype.str[1:]))
    count = len(faces) if faces is not None else len(columns[0][1]) if columns else 0
    rec = np.empty(count, dtype=fields)
    if faces is not None:
        rec[" n"], rec[" v"] = 3, faces
    for key, values in columns:
        rec[key] = values
    return plyfile.PlyElement(name, props, count), rec


def _write_ascii(fh, rec: np.ndarray) -> None:
    """The records as text lines: integers exactly, float64 with 17, float32 with 9 significant digits."""
    if len(rec) == 0:
        return
    cols, fmts = [], []
    for key in rec.dtype.names:
        col = rec[key]
        kind = col.dtype.kind
        col = col.reshape(len(rec), -1)
        cols.append(col.astype(np.float64) if kind == "f" else col.astype(np.int64))
        fmts += ["%d" if kind in "iu" else "%.9g" if col.dtype == np.float32 else "%.17g"] * col.shape[1]
    table = np.concatenate([c.astype(object) for c in cols], axis=1) if len(cols) > 1 else cols[0].astype(object)
    np.savetxt(fh, table, fmt=" ".join(fmts))
