"""Depth maps of the dense stage (:class:`DepthMap`) and their files
(:func:`write_depth_maps`, :func:`read_depth_maps`).

Depth maps hold camera z (m), 0 = invalid.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rooftops.recon.views import View

#: output file names of :func:`write_depth_maps`
INDEX_NAME = "depth_maps.json"
INDEX_FORMAT = "rooftops.depth_maps"
INDEX_VERSION = 1


@dataclass
class DepthMap:
    """Dense result of one view.

    depth      : (h, w) float32 camera z (m), 0 = invalid
    normal     : (h, w, 3) float32 camera-frame unit normals towards the camera, 0 = invalid
    confidence : (h, w) float32 in [0, 1], the share of the checked views that agree
                 (:func:`check_views`), 0 = invalid
    """

    name: str
    depth: np.ndarray
    normal: np.ndarray
    confidence: np.ndarray



def _stem(name: str) -> str:
    """File stem of an image name: "/" -> "__" (as the pipeline reads them)."""
    return name.replace("/", "__")


def write_depth_maps(maps: Sequence[DepthMap], folder, views: Sequence[View] | None = None) -> Path:
    """Write ``<stem>.depth.npy`` (h, w) float32, ``<stem>.normal.npy`` (h, w, 3)
    float32 and ``<stem>.confidence.npy`` (h, w) float32 per map (stem = the
    image name with "/" -> "__") and the index ``depth_maps.json`` (names, files,
    sizes, valid shares; with ``views`` also each pinhole camera and pose)."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    entries = []
    for k, m in enumerate(maps):
        stem = _stem(m.name)
        files = {"depth": f"{stem}.depth.npy", "normal": f"{stem}.normal.npy", "confidence": f"{stem}.confidence.npy"}
        np.save(folder / files["depth"], np.asarray(m.depth, np.float32))
        np.save(folder / files["normal"], np.asarray(m.normal, np.float32))
        np.save(folder / files["confidence"], np.asarray(m.confidence, np.float32))
        entry = {"name": m.name, **files, "width": int(m.depth.shape[1]), "height": int(m.depth.shape[0]),
                 "valid_fraction": round(float((m.depth > 0).mean()), 6)}
        if views is not None:
            v = views[k]
            c = v.camera
            entry["camera"] = {"model": "PINHOLE", "width": c.width, "height": c.height, "params": [c.fx, c.fy, c.cx, c.cy]}
            entry["pose"] = {"R": np.asarray(v.pose.R).tolist(), "t": np.asarray(v.pose.t).tolist()}
        entries.append(entry)
    index = {"format": INDEX_FORMAT, "format_version": INDEX_VERSION, "maps": entries}
    (folder / INDEX_NAME).write_text(json.dumps(index, indent=1))
    return folder


def read_depth_maps(folder) -> list[DepthMap]:
    """The maps written by :func:`write_depth_maps`, in index order."""
    folder = Path(folder)
    index = json.loads((folder / INDEX_NAME).read_text())
    return [DepthMap(e["name"], np.load(folder / e["depth"]), np.load(folder / e["normal"]), np.load(folder / e["confidence"]))
            for e in index["maps"]]
