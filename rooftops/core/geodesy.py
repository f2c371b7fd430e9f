"""Exact conversions between the local ENU world frame and WGS84.

The synthetic datasets live in a local, metric, z-up frame: x east, y north,
z up (ENU) about a geographic origin ``(lat_deg, lon_deg, alt_m)``, the
altitude being ellipsoidal (height above the WGS84 ellipsoid, which is what
COLMAP treats the EXIF GPS altitude as).  The conversions go through
earth-centred, earth-fixed (ECEF) coordinates on the WGS84 ellipsoid and are
exact to floating-point rounding (well under a micrometre near the origin):

- :func:`wgs84_to_ecef` / :func:`ecef_to_wgs84`: geodetic (n, 3) <-> ECEF (n, 3)
- :func:`enu_to_wgs84` / :func:`wgs84_to_enu`: local ENU (n, 3) <-> geodetic (n, 3)

Every function also takes a single point (3,) and then returns one (3,).
"""

from __future__ import annotations

import numpy as np

#: WGS84 semi-major axis (m)
WGS84_A = 6378137.0
#: WGS84 flattening
WGS84_F = 1.0 / 298.257223563
#: WGS84 semi-minor axis (m)
WGS84_B = WGS84_A * (1.0 - WGS84_F)
#: WGS84 first eccentricity squared
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
#: WGS84 second eccentricity squared
WGS84_EP2 = WGS84_E2 / (1.0 - WGS84_E2)

#: Bowring iterations of :func:`ecef_to_wgs84` (2 reach float64 precision for |h| < 10,000 km)
BOWRING_ITERATIONS = 3


def as_points(points, name: str) -> np.ndarray:
    """``points`` as float64 (n, 3) (a single point (3,) becomes (1, 3))."""
    p = np.asarray(points, dtype=np.float64)
    if p.ndim == 1:
        p = p[None, :]
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"{name} must have shape (n, 3) or (3,), got {np.shape(points)}")
    if not np.isfinite(p).all():
        raise ValueError(f"{name} has non-finite values")
    return p


def _geodetic(lla, name: str) -> np.ndarray:
    """Validated geodetic coordinates (n, 3): latitude, longitude (degrees), altitude (m)."""
    p = as_points(lla, name)
    if (np.abs(p[:, 0]) > 90.0).any():
        raise ValueError(f"{name}: latitudes must lie in [-90, 90] degrees")
    return p


def _like(result: np.ndarray, template) -> np.ndarray:
    """``result`` (n, 3) shaped like the input: (3,) for a single point."""
    return result[0] if np.ndim(template) == 1 else result


def wgs84_to_ecef(lla) -> np.ndarray:
    """ECEF coordinates (n, 3) (m) of geodetic points (n, 3): latitude,
    longitude (degrees), ellipsoidal altitude (m)."""
    p = _geodetic(lla, "lla")
    lat, lon, alt = np.radians(p[:, 0]), np.radians(p[:, 1]), p[:, 2]
    sin_lat, cos_lat = np.sin(lat), np.cos(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)  # prime-vertical radius (n,)
    xyz = np.stack(
        [
            (n + alt) * cos_lat * np.cos(lon),
            (n + alt) * cos_lat * np.sin(lon),
            (n * (1.0 - WGS84_E2) + alt) * sin_lat,
        ],
        axis=1,
    )
    return _like(xyz, lla)


def ecef_to_wgs84(xyz) -> np.ndarray:
    """Geodetic coordinates (n, 3) — latitude, longitude (degrees), ellipsoidal
    altitude (m) — of ECEF points (n, 3) (m).

    Bowring's formula, iterated (:data:`BOWRING_ITERATIONS`); the altitude uses
    the form that stays accurate at the poles.
    """
    p = as_points(xyz, "xyz")
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    r = np.hypot(x, y)  # distance from the polar axis (n,)
    lon = np.arctan2(y, x)
    beta = np.arctan2(WGS84_A * z, WGS84_B * r)  # parametric latitude, first guess
    for _ in range(BOWRING_ITERATIONS):
        sin_b, cos_b = np.sin(beta), np.cos(beta)
        lat = np.arctan2(z + WGS84_EP2 * WGS84_B * sin_b**3, r - WGS84_E2 * WGS84_A * cos_b**3)
        beta = np.arctan2((1.0 - WGS84_F) * np.sin(lat), np.cos(lat))
    sin_lat, cos_lat = np.sin(lat), np.cos(lat)
    alt = r * cos_lat + z * sin_lat - WGS84_A * np.sqrt(1.0 - WGS84_E2 * sin_lat * sin_lat)
    return _like(np.stack([np.degrees(lat), np.degrees(lon), alt], axis=1), xyz)


def enu_rotation(lat_deg: float, lon_deg: float) -> np.ndarray:
    """Rotation (3, 3) from ECEF to the ENU axes at (lat_deg, lon_deg): rows are
    the east, north and up unit vectors in ECEF."""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.array(
        [
            [-so, co, 0.0],
            [-sl * co, -sl * so, cl],
            [cl * co, cl * so, sl],
        ]
    )


def _origin(origin) -> np.ndarray:
    o = np.asarray(origin, dtype=np.float64)
    if o.shape != (3,):
        raise ValueError(f"origin must be (lat_deg, lon_deg, alt_m), got {origin!r}")
    return _geodetic(o, "origin")[0]


def enu_to_wgs84(points, origin) -> np.ndarray:
    """Geodetic coordinates (n, 3) — latitude, longitude (degrees), ellipsoidal
    altitude (m) — of local ENU points (n, 3) (m) about ``origin`` =
    (lat_deg, lon_deg, alt_m)."""
    o = _origin(origin)
    p = as_points(points, "points")
    ecef = p @ enu_rotation(o[0], o[1]) + wgs84_to_ecef(o)
    return _like(ecef_to_wgs84(ecef), points)


def wgs84_to_enu(lla, origin) -> np.ndarray:
    """Local ENU coordinates (n, 3) (m) about ``origin`` = (lat_deg, lon_deg,
    alt_m) of geodetic points (n, 3): latitude, longitude (degrees),
    ellipsoidal altitude (m).  Inverse of :func:`enu_to_wgs84`."""
    o = _origin(origin)
    ecef = wgs84_to_ecef(_geodetic(lla, "lla"))
    return _like((ecef - wgs84_to_ecef(o)) @ enu_rotation(o[0], o[1]).T, lla)
