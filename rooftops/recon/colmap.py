"""pycolmap plumbing shared by the sparse stages (:mod:`rooftops.recon.sfm`)."""

from __future__ import annotations

import contextlib

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # noqa: F401  # isort: skip
import pycolmap


@contextlib.contextmanager
def colmap_log_level(level: int):
    """COLMAP's (glog) minimum log level set to ``level`` inside the block."""
    before = pycolmap.logging.minloglevel
    pycolmap.logging.minloglevel = int(level)
    try:
        yield
    finally:
        pycolmap.logging.minloglevel = before


def colmap_threads(num_threads: int) -> int:
    """COLMAP thread count: 0 in the config (all cores) is -1 for COLMAP."""
    return int(num_threads) if num_threads > 0 else -1


def registered_images(rec: pycolmap.Reconstruction) -> list:
    """The registered images of ``rec`` sorted by name."""
    return sorted((im for im in rec.images.values() if im.has_pose), key=lambda im: im.name)
