"""Writing the outputs of ``rooftops segment`` into OUTDIR.

- ``segments.ply``: the input mesh with int face properties ``segment`` and
  ``roof_plane`` and a colour per segment;
- ``segments.json``: per-segment records, parameters, timings;
- ``roofs.json``: roof planes, roof objects, building (schema:
  ``rooftops/schemas/roofs.schema.json``);
- ``roofs.city.json`` (CityJSON 2.0; in the model's CRS when it has one) and
  ``roofs.geojson`` (WGS84 longitude/latitude when the model has a CRS, with
  ``roofs_local.geojson`` in the model frame; else the model frame's coordinates,
  marked by a ``rooftops_frame`` member);
- ``segments.png`` and ``roofs.png``: oblique renders.

Every PLY written carries the input mesh's georeference in its header comments
(:func:`rooftops.core.georef.georeference_comments`).

Outputs are written into a temporary folder beside OUTDIR and moved in only
when every file is complete, so a failed run leaves no half-written result.
"""

from __future__ import annotations

import json
from pathlib import Path

from rooftops import __version__
from rooftops.core.jsonio import load_schema, read_artefact
from rooftops.core.outputs import atomic_output
from rooftops.core.plyio import write_labelled_ply
from rooftops.core.render import segment_colours

#: ``roofs.json`` identifies itself with these; readers refuse other versions
ROOFS_FORMAT = "rooftops.roofs"
ROOFS_FORMAT_VERSION = 1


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


def roofs_record(seg, mesh_path: str | None = None) -> dict:
    """The content of ``roofs.json``."""
    from rooftops.roofs.planes import CLASSES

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
    return load_schema("roofs")


def write_renders(outdir, seg, config) -> list[Path]:
    """``segments.png`` and ``roofs.png``: the mesh coloured by segment and by roof plane."""
    from rooftops.core.render import render_png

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
    from rooftops.core.georef import georeference_comments
    from rooftops.export.cityjson import citymodel
    from rooftops.export.geojson import roof_geojson

    taken = seg.intake
    georeference = taken.georeference
    geojson, local = roof_geojson(seg.roofs.planes, seg.roofs.building, name, georeference)
    name = name or (Path(mesh_path).stem if mesh_path else "building")
    render = seg.params.get("render", {})
    with atomic_output(outdir, "segment") as tmp:
        write_labelled_ply(
            tmp / "segments.ply",
            taken.input_vertices,
            taken.input_faces,
            {"segment": seg.segment, "roof_plane": seg.roof_plane},
            segment_colours(seg.segment),
            comments=georeference_comments(georeference),
        )
        (tmp / "segments.json").write_text(json.dumps(segmentation_record(seg, mesh_path), indent=1))
        (tmp / "roofs.json").write_text(json.dumps(roofs_record(seg, mesh_path), indent=1))
        gap = seg.params["roof"]["outline_tolerance_factor"] * seg.params["resolved"]["median_edge_length"]
        city = citymodel(seg.roofs, name, gap=gap, georeference=georeference)
        (tmp / "roofs.city.json").write_text(json.dumps(city, separators=(",", ":")))
        (tmp / "roofs.geojson").write_text(json.dumps(geojson))
        if local is not None:
            (tmp / "roofs_local.geojson").write_text(json.dumps(local))
        if render.get("enabled", True):
            from rooftops.config import RenderConfig, from_dict

            write_renders(tmp, seg, from_dict(RenderConfig, render))
        written = sorted(p.name for p in tmp.iterdir())
    return [Path(outdir) / n for n in written]


class ResultsError(ValueError):
    """A results folder (OUTDIR) cannot be read; the message names the file."""


def read_outdir_roofs(folder: Path) -> dict:
    """``roofs.json`` of an OUTDIR, checked for this version's format."""
    path = Path(folder) / "roofs.json"
    if not path.exists():
        raise ResultsError(f"{path}: missing" + (" — written by an older rooftops; run 'rooftops segment' again" if (Path(folder) / "segments.json").exists() else ""))
    return read_roofs(path, ResultsError, hint="run 'rooftops segment' again", schema=True)


def read_roofs(path, error=ResultsError, hint: str | None = None, schema: bool = False, missing: str = "missing") -> dict:
    """The content of a ``roofs.json`` (of segment or join), checked for this version's format
    (and, with ``schema``, against ``rooftops/schemas/roofs.schema.json``)."""
    return read_artefact(path, ROOFS_FORMAT, ROOFS_FORMAT_VERSION, schema="roofs" if schema else None,
                         error=error, hint=hint, missing=missing)
