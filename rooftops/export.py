"""Writing the outputs of ``rooftops segment`` into OUTDIR.

- ``segments.ply``: the input mesh with int face properties ``segment`` and
  ``roof_plane`` and a colour per segment;
- ``segments.json``: per-segment records, parameters, timings;
- ``roofs.json``: roof planes, roof objects, building (schema:
  ``rooftops/schemas/roofs.schema.json``);
- ``roofs.city.json`` (CityJSON 2.0) and ``roofs.geojson``;
- ``segments.png`` and ``roofs.png``: oblique renders.

Outputs are written into a temporary folder beside OUTDIR and moved in only
when every file is complete, so a failed run leaves no half-written result.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from . import __version__

#: ``roofs.json`` identifies itself with these; readers refuse other versions
ROOFS_FORMAT = "rooftops.roofs"
ROOFS_FORMAT_VERSION = 1
SCHEMA_DIR = Path(__file__).resolve().parent / "schemas"


def segment_colours(labels: np.ndarray) -> np.ndarray:
    """(m, 3) uint8 colour per label: golden-ratio hues, distinct for neighbours in id."""
    labels = np.asarray(labels)
    hue = (labels * 0.618033988749895) % 1.0
    sat = np.where(labels % 2 == 0, 0.65, 0.85)
    val = np.where(labels % 3 == 0, 0.95, 0.8)
    h6 = hue * 6.0
    i = np.floor(h6).astype(int) % 6
    f = h6 - np.floor(h6)
    p, q, t = val * (1 - sat), val * (1 - sat * f), val * (1 - sat * (1 - f))
    table = np.stack(
        [np.stack(x, axis=-1) for x in ((val, t, p), (q, val, p), (p, val, t), (p, q, val), (t, p, val), (val, p, q))]
    )
    rgb = table[i, np.arange(len(labels))]
    rgb = np.where((labels < 0)[:, None], 0.55, rgb)  # unlabelled: grey
    return np.round(rgb * 255).astype(np.uint8)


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


def segmentation_record(seg, mesh_path: str | None = None) -> dict:
    """The content of ``segments.json``."""
    return {
        "rooftops_version": __version__,
        "mesh": None if mesh_path is None else str(mesh_path),
        "faces": int(len(seg.segment)),
        "segment_count": len(seg.segments),
        "roof_plane_count": int(seg.roof_plane.max()) + 1 if len(seg.roof_plane) else 0,
        "segments": seg.segments,
        "parameters": seg.params,
        "timings_s": seg.timings,
        "stats": seg.stats,
    }


@contextmanager
def atomic_outdir(outdir):
    """Yield a temporary folder; on success move its files into ``outdir``.

    On an exception the temporary folder is removed and ``outdir`` untouched.
    """
    outdir = Path(outdir)
    parent = outdir.resolve().parent
    parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{outdir.name}.", dir=parent))
    try:
        yield tmp
        outdir.mkdir(parents=True, exist_ok=True)
        for item in tmp.iterdir():
            os.replace(item, outdir / item.name)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def roofs_record(seg, mesh_path: str | None = None) -> dict:
    """The content of ``roofs.json``."""
    from .roofs import CLASSES

    r = seg.roofs
    return {
        "format": ROOFS_FORMAT,
        "format_version": ROOFS_FORMAT_VERSION,
        "rooftops_version": __version__,
        "mesh": None if mesh_path is None else str(mesh_path),
        "frame": {"up_axis_of_input": seg.params["up"], "north_deg": seg.params["roof"]["north_deg"], "units": "mesh units"},
        "building": r.building,
        "planes": r.planes,
        "objects": r.objects,
        "segments": [
            {"id": i, "class": CLASSES[c], "roof_plane": int(pl), "roof_object": int(ob)}
            for i, (c, pl, ob) in enumerate(zip(r.segment_class, r.segment_plane, r.segment_object))
        ],
    }


def roofs_schema() -> dict:
    return json.loads((SCHEMA_DIR / "roofs.schema.json").read_text())


def write_renders(outdir, seg, config) -> list[Path]:
    """``segments.png`` and ``roofs.png``: the mesh coloured by segment and by roof plane."""
    from .render import render_png

    mesh = seg.intake.mesh
    kept_segment = seg.segment[seg.intake.face_source]
    kept_plane = seg.roof_plane[seg.intake.face_source]
    out = []
    for name, labels in (("segments.png", kept_segment), ("roofs.png", kept_plane)):
        render_png(Path(outdir) / name, mesh.vertices, mesh.faces, segment_colours(labels), config, outline_labels=labels)
        out.append(Path(outdir) / name)
    return out


def write_segmentation(outdir, seg, mesh_path=None, name: str | None = None) -> list[Path]:
    """Write every output of a segmentation into ``outdir`` (atomically)."""
    from .geo import citymodel, roof_features

    taken = seg.intake
    name = name or (Path(mesh_path).stem if mesh_path else "building")
    render = seg.params.get("render", {})
    with atomic_outdir(outdir) as tmp:
        write_labelled_ply(
            tmp / "segments.ply",
            taken.input_vertices,
            taken.input_faces,
            {"segment": seg.segment, "roof_plane": seg.roof_plane},
            segment_colours(seg.segment),
        )
        (tmp / "segments.json").write_text(json.dumps(segmentation_record(seg, mesh_path), indent=1))
        (tmp / "roofs.json").write_text(json.dumps(roofs_record(seg, mesh_path), indent=1))
        gap = seg.params["roof"]["outline_tolerance_factor"] * seg.params["resolved"]["median_edge_length"]
        (tmp / "roofs.city.json").write_text(json.dumps(citymodel(seg.roofs, name, gap=gap), separators=(",", ":")))
        (tmp / "roofs.geojson").write_text(json.dumps(roof_features(seg.roofs, name)))
        if render.get("enabled", True):
            from .config import RenderConfig, from_dict

            write_renders(tmp, seg, from_dict(RenderConfig, render))
        written = sorted(p.name for p in tmp.iterdir())
    return [Path(outdir) / n for n in written]
