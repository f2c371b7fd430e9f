"""Coordinate reference systems (pyproj) and the georeference of a model.

A reconstruction's model, its meshes and every result derived from them are
in one metric, z-up *model frame*: the coordinates of a projected CRS minus a
local ``offset`` (so that float32 viewers and float64 arithmetic both stay
exact to well under a millimetre)::

    crs_coordinates (n, 3) = model_coordinates (n, 3) + offset (3,)

:class:`Georeference` records how the frame was obtained (``method``):

- ``"gcp"``: ground control points; the CRS is that of the GCP file.
- ``"gps"``: the images' GPS; the CRS is the site's UTM zone (WGS84 datum,
  EPSG:326xx north / 327xx south) unless the configuration names another.
- ``"scale"``: no GPS, no GCPs, a scale given by the user: metric, but the
  position and heading are arbitrary (``crs`` is None).
- ``"none"``: no GPS, no GCPs: the frame is z-up only; **its scale is
  arbitrary** and metric thresholds mean nothing in it (:meth:`require_metric`).

Heights pass through the horizontal transformations unchanged: they are what
the GPS or the GCP file gave (``vertical`` says which).

The georeference travels with every PLY in header comments
(:meth:`Georeference.ply_comments`, :meth:`Georeference.from_ply_comments`), so
a tile or a building cut from a mesh keeps it; a PLY without them (a mesh of
the user's own, a synthetic scene) is taken as metric and unreferenced.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field

import numpy as np

from rooftops.core.geodesy import as_points

#: how a model frame was obtained (see the module docstring)
METHODS = ("gcp", "gps", "scale", "none")
#: the PLY header comments of a georeference start with this word
PLY_COMMENT_KEY = "rooftops-georeference"
#: the remedy named wherever an arbitrary-scale model is refused
SCALE_REMEDY = ("reconstruct again with ground control points (`rooftops reconstruct --gcp gcp_list.txt`, or a "
                "gcp_list.txt beside the images), with images that have GPS, or with a known scale (`rooftops "
                "reconstruct --set georeference.scale=METRES_PER_UNIT`; the workflow: reconstruct.georeference.scale)")
#: ODM's "WGS84 UTM <zone><N|S>" CRS line
_ODM_UTM = re.compile(r"^\s*WGS\s*84\s+UTM\s+(\d{1,2})\s*([NS])\s*$", re.IGNORECASE)


class CRSError(ValueError):
    """A CRS that pyproj cannot read, or one that is not projected and metric."""


class ScaleUnknownError(ValueError):
    """A model frame of arbitrary scale given to a stage whose thresholds are metric."""


def parse_crs(text: str):
    """The :class:`pyproj.CRS` of ``text``: ``EPSG:<code>``, ODM's
    ``WGS84 UTM <zone><N|S>``, a PROJ string or WKT.

    Raises :class:`CRSError` when pyproj cannot read it, or when it is not a
    projected CRS in metres (a geographic CRS in degrees cannot hold a metric
    model frame).
    """
    import pyproj

    text = str(text).strip()
    m = _ODM_UTM.match(text)
    if m:
        zone, hemi = int(m.group(1)), m.group(2).upper()
        if not 1 <= zone <= 60:
            raise CRSError(f"UTM zone {zone} is not in 1..60 ({text!r})")
        text = f"EPSG:{32600 + zone if hemi == 'N' else 32700 + zone}"
    try:
        crs = pyproj.CRS.from_user_input(text)
    except pyproj.exceptions.CRSError as exc:
        raise CRSError(f"{text!r} is not a coordinate reference system pyproj knows ({exc})") from None
    if not crs.is_projected:
        raise CRSError(f"{text!r} ({crs.name}) is not a projected CRS: a model in metres needs one (e.g. a UTM zone)")
    units = {a.unit_name for a in crs.axis_info[:2]}
    if units - {"metre", "meter"}:
        raise CRSError(f"{text!r} ({crs.name}) has axes in {', '.join(sorted(units))}, not metres")
    return crs


def crs_name(crs) -> str:
    """``EPSG:<code>`` of a CRS where it has one, else the text it was made from
    (a PROJ string or WKT: :func:`parse_crs` reads it back)."""
    code = crs.to_epsg()
    return f"EPSG:{code}" if code else crs.srs


def crs_uri(crs) -> str | None:
    """The OGC URI of a CRS with an EPSG code (CityJSON's ``referenceSystem``), else None."""
    code = crs.to_epsg()
    return f"https://www.opengis.net/def/crs/EPSG/0/{code}" if code else None


def utm_crs(lat_deg: float, lon_deg: float):
    """The WGS84 UTM zone (EPSG:326xx north, 327xx south) of a point, as a :class:`pyproj.CRS`
    (the regular 6-degree zones; Norway's and Svalbard's exceptions are not applied)."""
    import pyproj

    zone = int(np.clip(np.floor((float(lon_deg) + 180.0) / 6.0) + 1, 1, 60))
    return pyproj.CRS.from_epsg((32600 if lat_deg >= 0 else 32700) + zone)


def wgs84_to_crs(lla, crs) -> np.ndarray:
    """CRS coordinates (n, 3) — x, y, height — of geodetic points (n, 3):
    latitude, longitude (degrees), height (m, passed through)."""
    import pyproj

    p = as_points(lla, "lla")
    t = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)
    x, y = t.transform(p[:, 1], p[:, 0])
    out = np.column_stack([x, y, p[:, 2]])
    return out[0] if np.ndim(lla) == 1 else out


def crs_to_wgs84(xyz, crs) -> np.ndarray:
    """Geodetic points (n, 3) — latitude, longitude (degrees), height (m,
    passed through) — of CRS coordinates (n, 3)."""
    import pyproj

    p = as_points(xyz, "xyz")
    t = pyproj.Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
    lon, lat = t.transform(p[:, 0], p[:, 1])
    out = np.column_stack([lat, lon, p[:, 2]])
    return out[0] if np.ndim(xyz) == 1 else out


@dataclass(frozen=True)
class Georeference:
    """How a model frame relates to the world (see the module docstring).

    method   : one of :data:`METHODS`
    crs      : ``EPSG:<code>`` or a PROJ string (None for "scale" and "none")
    offset   : (3,) float64, CRS coordinates of the model frame's origin
    vertical : what the heights are (e.g. "GPS altitude", "GCP heights")
    """

    method: str = "none"
    crs: str | None = None
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vertical: str = ""

    def __post_init__(self):
        if self.method not in METHODS:
            raise ValueError(f"georeference method {self.method!r} is not one of {', '.join(METHODS)}")
        off = np.asarray(self.offset, dtype=np.float64).reshape(-1)
        if off.shape != (3,) or not np.isfinite(off).all():
            raise ValueError(f"georeference offset must be 3 finite numbers, got {self.offset!r}")
        object.__setattr__(self, "offset", off)
        if (self.crs is None) != (self.method in ("scale", "none")):
            raise ValueError(f"georeference method {self.method!r} {'needs' if self.crs is None else 'takes no'} CRS")

    # --- what it allows ------------------------------------------------------------------

    @property
    def metric(self) -> bool:
        """True when model units are metres (every method but "none")."""
        return self.method != "none"

    def require_metric(self, what: str) -> None:
        """Raise :class:`ScaleUnknownError` (naming ``what`` and the remedy) when the scale is arbitrary."""
        if not self.metric:
            raise ScaleUnknownError(
                f"{what}: the model's scale and north are unknown (reconstructed without GPS or ground control "
                f"points), so metric thresholds cannot apply; {SCALE_REMEDY}")

    @property
    def pyproj_crs(self):
        """The :class:`pyproj.CRS` (None without a CRS)."""
        return parse_crs(self.crs) if self.crs else None

    # --- coordinates ---------------------------------------------------------------------

    def to_crs(self, points) -> np.ndarray:
        """CRS coordinates (n, 3) of model points (n, 3): ``points + offset`` ((3,) for one point (3,))."""
        out = as_points(points, "points") + self.offset
        return out[0] if np.ndim(points) == 1 else out

    def from_crs(self, xyz) -> np.ndarray:
        """Model coordinates (n, 3) of CRS coordinates (n, 3) ((3,) for one point (3,))."""
        out = as_points(xyz, "xyz") - self.offset
        return out[0] if np.ndim(xyz) == 1 else out

    def to_wgs84(self, points) -> np.ndarray:
        """Latitude, longitude (degrees), height (m) (n, 3) of model points (n, 3); needs a CRS."""
        if not self.crs:
            raise ValueError(f"a {self.method!r} model frame has no CRS: it cannot be placed on the earth")
        return crs_to_wgs84(self.to_crs(points), self.pyproj_crs)

    def from_wgs84(self, lla) -> np.ndarray:
        """Model points (n, 3) of latitude, longitude (degrees), height (m) (n, 3); needs a CRS."""
        if not self.crs:
            raise ValueError(f"a {self.method!r} model frame has no CRS: it cannot be placed on the earth")
        return self.from_crs(wgs84_to_crs(lla, self.pyproj_crs))

    # --- records -------------------------------------------------------------------------

    def to_dict(self) -> dict:
        return {"method": self.method, "crs": self.crs, "offset": [float(v) for v in self.offset],
                "vertical": self.vertical}

    @classmethod
    def from_dict(cls, d: dict, where: str = "georeference") -> "Georeference":
        try:
            return cls(method=d["method"], crs=d.get("crs"), offset=d.get("offset", (0.0, 0.0, 0.0)),
                       vertical=d.get("vertical", ""))
        except (KeyError, TypeError, ValueError) as exc:
            raise ValueError(f"{where}: not a georeference ({exc})") from None

    def ply_comments(self) -> list[str]:
        """PLY header comments that carry this georeference (one line each)."""
        out = [f"{PLY_COMMENT_KEY} method {self.method}",
               f"{PLY_COMMENT_KEY} offset {' '.join(repr(float(v)) for v in self.offset)}"]
        if self.crs:
            out.append(f"{PLY_COMMENT_KEY} crs {self.crs}")
        if self.vertical:
            out.append(f"{PLY_COMMENT_KEY} vertical {self.vertical}")
        return out

    @classmethod
    def from_ply_comments(cls, comments, where: str = "PLY") -> "Georeference | None":
        """The georeference of a PLY's header comments; None when it has none."""
        fields = {}
        for c in comments:
            words = str(c).split(None, 2)
            if len(words) == 3 and words[0] == PLY_COMMENT_KEY:
                fields[words[1]] = words[2].strip()
        if not fields:
            return None
        try:
            offset = [float(v) for v in fields.get("offset", "0 0 0").split()]
            return cls(method=fields.get("method", "none"), crs=fields.get("crs"), offset=offset,
                       vertical=fields.get("vertical", ""))
        except ValueError as exc:
            raise ValueError(f"{where}: bad {PLY_COMMENT_KEY} comments ({exc})") from None


#: :func:`local_offset` rounds the horizontal offset to this step (m)
OFFSET_STEP_M = 100.0


def local_offset(xyz) -> np.ndarray:
    """The offset (3,) of a model frame for CRS points (n, 3) of the site: their
    horizontal median rounded to :data:`OFFSET_STEP_M`, height 0 (model heights
    are CRS heights)."""
    p = as_points(xyz, "xyz")
    xy = np.round(np.median(p[:, :2], axis=0) / OFFSET_STEP_M) * OFFSET_STEP_M
    return np.array([xy[0], xy[1], 0.0])


def transform_crs(xyz, src, dst) -> np.ndarray:
    """Points (n, 3) from CRS ``src`` to CRS ``dst`` (horizontal; heights pass through)."""
    import pyproj

    p = as_points(xyz, "xyz")
    if pyproj.CRS.from_user_input(src) == pyproj.CRS.from_user_input(dst):
        return p.copy()
    t = pyproj.Transformer.from_crs(src, dst, always_xy=True)
    x, y = t.transform(p[:, 0], p[:, 1])
    return np.column_stack([x, y, p[:, 2]])


# --- reading a georeference from files ---------------------------------------------------------

def read_georeference(path) -> "Georeference | None":
    """The georeference of a file: a ``reconstruction.json`` (its ``georeference``
    section) or a PLY (its header comments, :meth:`Georeference.from_ply_comments`).

    Returns None for a PLY without georeference comments (a mesh of the user's
    own: metric, unreferenced) and for a JSON file without a ``georeference``
    section.  Raises :class:`ValueError` naming the file when it cannot be read
    or its georeference is malformed.
    """
    import json
    from pathlib import Path

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such file")
    if path.suffix.lower() == ".ply":
        from rooftops.core.plyio import PlyError, read_ply_comments

        try:
            comments = read_ply_comments(path)
        except PlyError as exc:
            raise ValueError(str(exc)) from None
        return Georeference.from_ply_comments(comments, where=str(path))
    try:
        record = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise ValueError(f"{path}: not valid JSON ({exc})") from None
    section = record.get("georeference") if isinstance(record, dict) else None
    if section is None:
        return None
    if not isinstance(section, dict):
        raise ValueError(f"{path}: 'georeference' is not an object")
    return Georeference.from_dict(section, where=f"{path}: georeference")


def georeference_comments(georeference: "Georeference | None") -> list[str]:
    """The header comments of a PLY rooftops writes in a model frame: ``rooftops <version>``
    and, for a georeferenced frame, :meth:`Georeference.ply_comments`."""
    from rooftops import __version__

    return [f"rooftops {__version__}", *(georeference.ply_comments() if georeference is not None else [])]


def describe(georeference: "Georeference | None") -> str:
    """One line saying what a model frame is (reports, titles)."""
    if georeference is None:
        return "local coordinates (metres assumed; not georeferenced)"
    g = georeference
    if g.crs:
        off = ", ".join(f"{v:.3f}" for v in g.offset)
        return f"{g.crs} minus offset ({off}) ({g.method})"
    if g.method == "scale":
        return "metric local frame of unknown position and heading (scale given)"
    return "arbitrary-scale local frame (no GPS, no ground control points)"
