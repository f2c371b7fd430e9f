"""PLY reading and writing with face properties."""

from __future__ import annotations

import numpy as np

from rooftops import __version__


def write_labelled_ply(path, vertices: np.ndarray, faces: np.ndarray, face_properties: dict, colours: np.ndarray | None = None):
    """Binary little-endian PLY with double vertices and int32 face properties.

    vertices (n, 3), faces (m, 3), face_properties {name: (m,) ints}, colours (m, 3) uint8
    """
    vertices = np.asarray(vertices, dtype="<f8")
    faces = np.asarray(faces)
    m = len(faces)
    fields = [("n", "u1"), ("v", "<i4", (3,))]
    fields += [(name, "<i4") for name in face_properties]
    if colours is not None:
        fields += [("red", "u1"), ("green", "u1"), ("blue", "u1")]
    rec = np.empty(m, dtype=fields)
    rec["n"] = 3
    rec["v"] = faces
    for name, values in face_properties.items():
        rec[name] = values
    if colours is not None:
        rec["red"], rec["green"], rec["blue"] = colours[:, 0], colours[:, 1], colours[:, 2]
    header = ["ply", "format binary_little_endian 1.0", f"comment rooftops {__version__}"]
    header += [f"element vertex {len(vertices)}", "property double x", "property double y", "property double z"]
    header += [f"element face {m}", "property list uchar int vertex_indices"]
    header += [f"property int {name}" for name in face_properties]
    if colours is not None:
        header += ["property uchar red", "property uchar green", "property uchar blue"]
    header += ["end_header"]
    with open(path, "wb") as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        fh.write(vertices.tobytes())
        fh.write(rec.tobytes())


def ply_face_data(path):
    """(mesh, face records) of a PLY file read by trimesh: the records are the
    structured array of the face element (``vertex_indices`` and every face
    property), None when trimesh kept none."""
    import trimesh

    mesh = trimesh.load(str(path), process=False)
    return mesh, mesh.metadata.get("_ply_raw", {}).get("face", {}).get("data")


def read_face_property(path, name: str) -> np.ndarray:
    """An integer face property of a PLY file (through trimesh's PLY reader)."""
    _, raw = ply_face_data(path)
    names = () if raw is None else (raw.dtype.names or tuple(raw))
    if name not in names:
        have = ", ".join(k for k in names if k != "vertex_indices") or "none"
        raise KeyError(f"{path}: no face property {name!r} (has: {have})")
    return np.asarray(raw[name]).reshape(-1).astype(np.int64)
