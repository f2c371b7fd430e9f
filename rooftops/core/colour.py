"""Colour indices of vertex and face colours (what tells vegetation from roofs)."""

from __future__ import annotations

import numpy as np


def excess_green(colours) -> np.ndarray:
    """(k,) excess-green index 2g - r - b of RGB colours (k, 3) on chromaticity (r + g + b = 1); 0 for black."""
    rgb = np.asarray(colours, dtype=np.float64)[:, :3]
    total = rgb.sum(axis=1)
    chroma = rgb / np.where(total > 0, total, 1.0)[:, None]
    return 2 * chroma[:, 1] - chroma[:, 0] - chroma[:, 2]
