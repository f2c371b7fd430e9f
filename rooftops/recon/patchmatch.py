"""COLMAP PatchMatch stereo for the dense stage, where pycolmap has CUDA
(:func:`patch_match_depth_maps`): the views and their sources written as a
COLMAP dense workspace, PatchMatch with geometric consistency, its geometric
depth and normal maps read back as :class:`~rooftops.recon.depthio.DepthMap`."""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # isort: skip

import tempfile
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import pycolmap

from rooftops.config import DenseConfig
from rooftops.recon.depthio import DepthMap
from rooftops.recon.sources import depth_ranges
from rooftops.recon.views import View

#: COLMAP workspace file names
PATCH_MATCH_CONFIG = "patch-match.cfg"
COLMAP_DEPTH_SUFFIX = ".geometric.bin"
#: a COLMAP dense array starts with "width&height&channels&"
COLMAP_HEADER_FIELDS = 3


def write_patch_match_workspace(folder, views: Sequence[View], sources: dict[int, list[int]]) -> Path:
    """A COLMAP dense workspace for ``patch_match_stereo``: images/ (the views,
    already undistorted), sparse/ (pinhole cameras, poses), stereo/ with
    patch-match.cfg (each image and its sources) and the output folders."""
    from rooftops.core.colmap_model import write_model

    folder = Path(folder)
    for sub in ("images", "sparse", "stereo/depth_maps", "stereo/normal_maps", "stereo/consistency_graphs"):
        (folder / sub).mkdir(parents=True, exist_ok=True)
    cameras, images = {}, []
    for k, v in enumerate(views):
        path = folder / "images" / v.name
        path.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(path), cv2.cvtColor(v.image, cv2.COLOR_RGB2BGR)):
            raise OSError(f"{path}: cannot be written")
        cameras[k + 1] = v.camera
        images.append((k + 1, k + 1, v.name, v.pose))
    write_model(folder / "sparse", cameras, images)
    lines = []
    for k, v in enumerate(views):
        src = [views[s].name for s in sources.get(k, []) if s != k]
        if src:
            lines += [v.name, ", ".join(src)]
    (folder / "stereo" / PATCH_MATCH_CONFIG).write_text("\n".join(lines) + "\n")
    return folder


def read_colmap_array(path) -> np.ndarray:
    """A COLMAP dense array file (``w&h&c&`` then float32, channel-major):
    (h, w) for one channel, else (h, w, c)."""
    data = Path(path).read_bytes()
    pos = 0
    dims = []
    for _ in range(COLMAP_HEADER_FIELDS):
        end = data.index(b"&", pos)
        dims.append(int(data[pos:end]))
        pos = end + 1
    w, h, c = dims
    arr = np.frombuffer(data, dtype="<f4", count=w * h * c, offset=pos).reshape(c, h, w)
    return arr[0].copy() if c == 1 else np.ascontiguousarray(arr.transpose(1, 2, 0))


def patch_match_depth_maps(views: Sequence[View], sources: dict[int, list[int]], config: DenseConfig,
                           progress: Callable[[str], None] | None = None,
                           points3d: np.ndarray | None = None) -> list[DepthMap]:
    """:func:`~rooftops.recon.stereo.depth_maps` by COLMAP PatchMatch stereo (needs pycolmap with CUDA).

    Depth limits come from :func:`depth_ranges` (all views together); COLMAP's
    defaults otherwise, with geometric consistency on and ``min_consistent_views``
    as its filter_min_num_consistent.  The confidence is 1 where a depth survives.
    Untested here (the CPU wheel of pycolmap has no CUDA; pycolmap-cuda12 has).
    """
    if not getattr(pycolmap, "has_cuda", False):
        raise RuntimeError("COLMAP PatchMatch needs pycolmap built with CUDA")
    say = progress or (lambda msg: None)
    ranges = depth_ranges(views, points3d)
    with tempfile.TemporaryDirectory(prefix="rooftops-pm-") as tmp:
        ws = write_patch_match_workspace(tmp, views, sources)
        options = pycolmap.PatchMatchOptions()
        options.max_image_size = -1
        options.depth_min = float(ranges[:, 0].min())
        options.depth_max = float(ranges[:, 1].max())
        options.geom_consistency = True
        options.allow_missing_files = True  # views without sources have no maps
        options.filter_min_num_consistent = int(config.min_consistent_views)
        say(f"dense: COLMAP PatchMatch on {len(views)} views (CUDA)")
        pycolmap.patch_match_stereo(ws, workspace_format="COLMAP", options=options)
        out = []
        for v in views:
            h, w = v.image.shape[:2]
            dpath = ws / "stereo" / "depth_maps" / f"{v.name}{COLMAP_DEPTH_SUFFIX}"
            npath = ws / "stereo" / "normal_maps" / f"{v.name}{COLMAP_DEPTH_SUFFIX}"
            depth = read_colmap_array(dpath).astype(np.float32) if dpath.exists() else np.zeros((h, w), np.float32)
            normal = read_colmap_array(npath).astype(np.float32) if npath.exists() else np.zeros((h, w, 3), np.float32)
            depth[~np.isfinite(depth) | (depth < 0)] = 0.0
            normal[depth <= 0] = 0.0
            out.append(DepthMap(v.name, depth, normal, (depth > 0).astype(np.float32)))
    return out
