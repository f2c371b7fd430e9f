"""From segments to roof planes: the simple rule of ALGORITHM.md §6.

A segment is a roof plane when its plane is within ``max_tilt_deg`` of
horizontal, its faces look up, it is not the ground (near-horizontal and
at the level of the mesh's lowest points) and its area is at least
``min_area_fraction`` of the largest candidate.  (The full classification —
walls, roof objects, joined planes, outlines — is a later stage.)
"""

from __future__ import annotations

import numpy as np

from .config import RoofConfig
from .merge import Moments, plane_fit


def segment_planes(label: np.ndarray, vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, areas: np.ndarray):
    """Per segment: area (r,), unit normal facing its faces (r, 3), offset (r,), RMS (r,), mean height (r,)."""
    r = int(label.max()) + 1
    mom = Moments.of_faces(vertices[faces], areas).reduce(label, r)
    normal, centre, rms = plane_fit(mom.area, mom.first, mom.second)
    facing = np.stack([np.bincount(label, weights=normals[:, d] * areas, minlength=r) for d in range(3)], axis=1)
    flip = np.einsum("ij,ij->i", normal, facing) < 0
    normal[flip] *= -1
    offset = np.einsum("ij,ij->i", normal, centre)
    return mom.area, normal, offset, rms, centre[:, 2]


def roof_plane_labels(area, normal, height, z_range, config: RoofConfig = RoofConfig()) -> np.ndarray:
    """Roof-plane id per segment (r,), -1 for segments that are not roof planes.

    area (r,), normal (r, 3) facing the faces, height (r,) mean z of each
    segment, z_range (min, max) of the mesh.
    """
    tilt = np.degrees(np.arccos(np.clip(normal[:, 2], -1.0, 1.0)))
    candidate = tilt <= config.max_tilt_deg
    zmin, zmax = z_range
    ground = (tilt <= config.ground_max_tilt_deg) & (height - zmin <= config.ground_height_fraction * max(zmax - zmin, 1e-9))
    candidate &= ~ground
    if candidate.any():
        candidate &= area >= config.min_area_fraction * area[candidate].max()
    ids = np.full(len(area), -1, dtype=np.int64)
    ids[candidate] = np.arange(int(candidate.sum()))
    return ids
