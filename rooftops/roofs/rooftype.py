"""Roof type of a building (flat, shed, gable, hip, mansard, complex) from its planes' slopes, aspects and adjacency."""

from __future__ import annotations

import numpy as np

from rooftops.config import RoofConfig

#: roof types and their CityGML / CityJSON ``roofType`` codes (RoofTypeType code list)
ROOF_TYPES = {"none": None, "flat": "1000", "shed": "1010", "gable": "1030", "hip": "1040", "mansard": "1060", "complex": "1130"}


def aspect_deg(normal: np.ndarray, north_deg: float) -> np.ndarray:
    """Azimuth (k,) of the horizontal part of normals (k, 3), degrees clockwise from north."""
    a = (np.degrees(np.arctan2(normal[:, 0], normal[:, 1])) - north_deg) % 360.0
    return np.where(a >= 360.0, a - 360.0, a)  # -tiny % 360 rounds to 360


def roof_type(slope: np.ndarray, aspect: np.ndarray, adjacent: np.ndarray, config: RoofConfig) -> str:
    """Roof type from the planes' slopes (p,), aspects (p,) and adjacency (p, p) bool.

    flat: every plane flat.  shed: one sloped plane.  gable: two adjacent
    planes facing opposite ways at similar pitch.  hip: four planes facing
    four directions 90 degrees apart at similar pitch, each adjacent to two
    others.  mansard: two pitches on every side — four directions with a
    steep and a shallow plane each (eight planes), or two opposite
    directions (four planes, the gambrel form).  Anything else: complex.
    """
    p = len(slope)
    tol = config.type_angle_tolerance_deg
    if p == 0:
        return "none"
    flat = slope <= config.flat_slope_deg
    if flat.all():
        return "flat"
    if flat.any():
        return "complex"
    if p == 1:
        return "shed"

    def diff(a, b):
        d = np.abs(a - b) % 360.0
        return np.minimum(d, 360.0 - d)

    # group the aspects into directions, 90-degree multiples apart from the first
    base = aspect[0]
    quarter = np.round(((aspect - base) % 360.0) / 90.0).astype(int) % 4
    on_grid = diff(aspect, base + 90.0 * quarter) <= tol
    if not on_grid.all():
        return "complex"
    per_dir = np.bincount(quarter, minlength=4)
    similar = slope.max() - slope.min() <= tol
    if p == 2 and adjacent[0, 1] and per_dir.max() == 1 and diff(aspect[0], aspect[1]) >= 180.0 - tol and similar:
        return "gable"
    if p == 4 and (per_dir == 1).all() and similar and (adjacent.sum(axis=1) >= 2).all():
        return "hip"
    if p in (4, 8) and set(per_dir[per_dir > 0]) == {2} and np.count_nonzero(per_dir) == p // 2:
        if p == 4 and not (per_dir[[0, 2]].sum() == 4 or per_dir[[1, 3]].sum() == 4):
            return "complex"
        pitch_gap = [np.ptp(slope[quarter == q]) for q in range(4) if per_dir[q]]
        if min(pitch_gap) > tol:
            return "mansard"
    return "complex"
