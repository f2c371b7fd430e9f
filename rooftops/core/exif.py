"""EXIF of drone photos (Pillow): GPS read from real images, JPEGs written with drone-like tags.

:func:`write_jpeg` writes an RGB image (h, w, 3) with the tags COLMAP reads
(through OpenImageIO) when it imports images:

- IFD0: ``Make``, ``Model``
- Exif IFD: ``DateTimeOriginal`` (when given), ``FocalLength`` (RATIONAL, mm),
  ``FocalLengthIn35mmFilm`` (SHORT, whole mm), ``PixelXDimension``,
  ``PixelYDimension``
- GPS IFD (when ``gps`` is given): ``GPSVersionID`` 2.3.0.0,
  ``GPSLatitudeRef``/``GPSLatitude``, ``GPSLongitudeRef``/``GPSLongitude``
  (degrees, minutes, seconds as RATIONALs, seconds to 1e-6 s = 0.03 mm),
  ``GPSAltitudeRef``/``GPSAltitude`` (RATIONAL to 0.1 mm, ellipsoidal)

What COLMAP (pycolmap 4.2) does with them:

- GPS -> a WGS84 pose prior (lat, lon, alt) per image.  It reads the DMS
  values and the altitude as float32, so it sees the position to ~0.1 mm.
- ``FocalLengthIn35mmFilm`` > 0 -> prior focal length (px)
  ``focal_35mm / 43.27 * hypot(width, height)`` (CIPA, diagonal-based).  As
  the tag is a whole number of millimetres, that prior is only good to about
  1 / (2 focal_35mm), 2 % at 24 mm.  Without it, ``FocalLength`` plus
  ``FocalPlaneXResolution`` / ``FocalPlaneResolutionUnit`` (pass them in
  ``extra``) give ``focal_mm * pixels_per_unit`` exactly; ``FocalLength``
  alone only helps for cameras in COLMAP's sensor database.
- ``Make``, ``Model``, the focal length and the image size form the key that
  groups images into one camera (``CameraMode.AUTO``).
- ``Orientation`` (not written by default; ``orientation=1..8``) turns into
  a gravity prior of (0, 1, 0) in the camera frame — wrong for nadir and
  oblique views.  COLMAP does *not* rotate the pixels by it (nor does
  rooftops: :func:`rooftops.recon.images.read_image`); Pillow's ``size`` is
  the stored size too, while ``cv2.imread`` rotates unless given
  ``cv2.IMREAD_IGNORE_ORIENTATION``.

The output is deterministic (same inputs -> byte-identical file: no
timestamps, thumbnails or software tags are added) and written atomically
(through :func:`rooftops.core.outputs.atomic_file`).
"""

from __future__ import annotations

import re
from fractions import Fraction
from pathlib import Path

import numpy as np
from PIL import ExifTags, Image
from PIL.TiffImagePlugin import IFDRational

from rooftops.core.outputs import atomic_file

#: denominator of the GPS seconds of arc (1e-6 s = 0.03 mm on the ground)
GPS_SECONDS_DENOMINATOR = 1_000_000
#: denominator of the GPS altitude (0.1 mm)
GPS_ALTITUDE_DENOMINATOR = 10_000
#: denominator of the focal length in mm (1 nm)
FOCAL_DENOMINATOR = 1_000_000
#: largest denominator of other float tags written as rationals
RATIONAL_MAX_DENOMINATOR = 1_000_000
#: largest numerator / denominator of an EXIF RATIONAL
RATIONAL_MAX = 2**32 - 1
#: EXIF GPS version written in GPSVersionID
GPS_VERSION = b"\x02\x03\x00\x00"
#: default Make tag
DEFAULT_MAKE = "rooftops"
#: default Model tag: this prefix then the camera name
DEFAULT_MODEL_PREFIX = "synthetic-rig-"
#: EXIF date-time layout
DATETIME_PATTERN = re.compile(r"^\d{4}:\d{2}:\d{2} \d{2}:\d{2}:\d{2}$")
#: tags below this id (TIFF tags, Copyright included) belong to IFD0; the others of ``extra`` to the Exif IFD
EXIF_IFD_FIRST_TAG = 0x829A
#: valid values of the EXIF Orientation tag (1 = as stored; 3 = 180 deg; 6, 8 = 90 deg portrait)
ORIENTATIONS = range(1, 9)
#: JPEG chroma subsampling (Pillow: 0 = 4:4:4, 2 = 4:2:0 as in camera JPEGs)
JPEG_SUBSAMPLING = 2


def _rational(value: float, denominator: int, name: str) -> IFDRational:
    """Non-negative ``value`` as an exact EXIF RATIONAL round(value * denominator) / denominator."""
    numerator = round(float(value) * denominator)
    if numerator < 0 or numerator > RATIONAL_MAX:
        raise ValueError(f"{name}={value} does not fit an EXIF RATIONAL with denominator {denominator}")
    f = Fraction(numerator, denominator)
    return IFDRational(f.numerator, f.denominator)


def dms(degrees: float) -> tuple[IFDRational, IFDRational, IFDRational]:
    """|degrees| as EXIF (degrees, minutes, seconds) RATIONALs, seconds to
    1 / :data:`GPS_SECONDS_DENOMINATOR` (the rounding carries into minutes and
    degrees, so the seconds never reach 60)."""
    units = round(abs(float(degrees)) * 3600 * GPS_SECONDS_DENOMINATOR)
    d, rest = divmod(units, 3600 * GPS_SECONDS_DENOMINATOR)
    m, s = divmod(rest, 60 * GPS_SECONDS_DENOMINATOR)
    f = Fraction(s, GPS_SECONDS_DENOMINATOR)
    return IFDRational(d, 1), IFDRational(m, 1), IFDRational(f.numerator, f.denominator)


def _gps_ifd(gps) -> dict[int, object]:
    lat, lon, alt = (float(v) for v in gps)
    if not np.isfinite([lat, lon, alt]).all():
        raise ValueError(f"gps must be finite (lat, lon, alt), got {gps!r}")
    if abs(lat) > 90.0 or abs(lon) > 180.0:
        raise ValueError(f"gps latitude must lie in [-90, 90] and longitude in [-180, 180], got {gps!r}")
    G = ExifTags.GPS
    return {
        G.GPSVersionID: GPS_VERSION,
        G.GPSLatitudeRef: "N" if lat >= 0 else "S",
        G.GPSLatitude: dms(lat),
        G.GPSLongitudeRef: "E" if lon >= 0 else "W",
        G.GPSLongitude: dms(lon),
        G.GPSAltitudeRef: 0 if alt >= 0 else 1,  # 0: above, 1: below the reference
        G.GPSAltitude: _rational(abs(alt), GPS_ALTITUDE_DENOMINATOR, "gps altitude"),
    }


def _tag_id(key) -> int:
    if isinstance(key, str):
        for table in (ExifTags.Base, ExifTags.GPS):
            if key in table.__members__:
                return int(table[key])
        raise ValueError(f"unknown EXIF tag name {key!r}")
    return int(key)


def _tag_value(value):
    """Floats become RATIONALs (signed when negative); others pass as they are."""
    if isinstance(value, (float, np.floating)):
        f = Fraction(float(value)).limit_denominator(RATIONAL_MAX_DENOMINATOR)
        return IFDRational(f.numerator, f.denominator)
    if isinstance(value, (tuple, list)):
        return tuple(_tag_value(v) for v in value)
    if isinstance(value, np.integer):
        return int(value)
    return value


def exif_bytes(
    width: int,
    height: int,
    *,
    focal_mm: float,
    focal_35mm: float | None,
    gps=None,
    make: str = DEFAULT_MAKE,
    model: str = DEFAULT_MODEL_PREFIX + "camera",
    datetime: str | None = None,
    orientation: int | None = None,
    extra: dict | None = None,
) -> bytes:
    """The EXIF block (APP1 payload) of :func:`write_jpeg` for a width x height image."""
    if orientation is not None and (isinstance(orientation, bool) or int(orientation) != orientation
                                    or int(orientation) not in ORIENTATIONS):
        raise ValueError(f"orientation must be an EXIF Orientation 1..8, got {orientation!r}")
    if not (np.isfinite(focal_mm) and focal_mm > 0):
        raise ValueError(f"focal_mm must be positive, got {focal_mm!r}")
    B = ExifTags.Base
    exif = Image.Exif()
    exif[B.Make] = str(make)
    exif[B.Model] = str(model)
    if orientation is not None:
        exif[B.Orientation] = int(orientation)
    sub = exif.get_ifd(ExifTags.IFD.Exif)
    if datetime is not None:
        if not DATETIME_PATTERN.match(datetime):
            raise ValueError(f"datetime must read 'YYYY:MM:DD HH:MM:SS', got {datetime!r}")
        sub[B.DateTimeOriginal] = datetime
    sub[B.FocalLength] = _rational(focal_mm, FOCAL_DENOMINATOR, "focal_mm")
    if focal_35mm is not None:
        f35 = round(float(focal_35mm))
        if not 0 < f35 < 2**16:
            raise ValueError(f"focal_35mm must round to a SHORT in [1, 65535], got {focal_35mm!r}")
        sub[B.FocalLengthIn35mmFilm] = f35
    sub[B.ExifImageWidth] = int(width)  # PixelXDimension
    sub[B.ExifImageHeight] = int(height)  # PixelYDimension
    if gps is not None:
        gps_ifd = exif.get_ifd(ExifTags.IFD.GPSInfo)
        gps_ifd.update(_gps_ifd(gps))
    for key, value in (extra or {}).items():
        tag = _tag_id(key)
        if isinstance(key, str) and key in ExifTags.GPS.__members__:
            exif.get_ifd(ExifTags.IFD.GPSInfo)[tag] = _tag_value(value)
        elif tag < EXIF_IFD_FIRST_TAG:
            exif[tag] = _tag_value(value)
        else:
            sub[tag] = _tag_value(value)
    return exif.tobytes()


def write_jpeg(
    path,
    image: np.ndarray,
    *,
    quality: int = 92,
    **tags,
) -> Path:
    """Write an RGB image (h, w, 3) uint8 as a JPEG with drone-like EXIF.

    Parameters
    ----------
    path
        Output file; its folder must exist.  Written atomically.
    image
        RGB pixels (h, w, 3), uint8.
    quality
        JPEG quality (1..100).
    tags
        The EXIF content, keywords of :func:`exif_bytes`: ``focal_mm`` (lens
        focal length, mm: ``FocalLength``), ``focal_35mm`` (35 mm equivalent,
        rounded to whole mm, or None), ``gps`` ((lat_deg, lon_deg, alt_m)
        WGS84 ellipsoidal, or None), ``make`` / ``model`` (pass
        ``model="synthetic-rig-<cam>"`` with one name per rig camera so that
        COLMAP gives each its own camera), ``datetime`` (``"YYYY:MM:DD
        HH:MM:SS"`` or None), ``orientation`` (EXIF ``Orientation`` 1..8
        in IFD0, or None for no tag: the pixels are written as given, the
        tag only says how a viewer should turn them) and ``extra`` (more tags by id or
        ``ExifTags.Base`` / ``ExifTags.GPS`` name; GPS names go to the GPS
        IFD, TIFF tags (id < 0x829A) to IFD0, the others to the Exif IFD;
        floats are written as RATIONALs, denominator <= 1e6; they override
        the tags above).

    Returns
    -------
    The path written.
    """
    path = Path(path)
    img = np.asarray(image)
    if img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
        raise ValueError(f"image must be (h, w, 3) uint8 RGB, got {img.shape} {img.dtype}")
    if not 1 <= int(quality) <= 100:
        raise ValueError(f"quality must lie in [1, 100], got {quality!r}")
    h, w = img.shape[:2]
    exif = exif_bytes(w, h, **tags)
    pil = Image.fromarray(np.ascontiguousarray(img))
    with atomic_file(path) as tmp:
        pil.save(tmp, format="JPEG", quality=int(quality), subsampling=JPEG_SUBSAMPLING, exif=exif, optimize=False)
    return path


def _from_dms(values, ref: str, negative: str) -> float:
    d, m, s = (float(v) for v in values)
    return (-1.0 if ref.strip().upper() == negative else 1.0) * (d + m / 60.0 + s / 3600.0)


def read_orientation(path) -> int:
    """EXIF ``Orientation`` of an image (1..8; 1 when absent or invalid)."""
    with Image.open(path) as im:
        value = im.getexif().get(ExifTags.Base.Orientation, 1)
    try:
        value = int(value)
    except (TypeError, ValueError):
        return 1
    return value if value in ORIENTATIONS else 1


def read_gps(path) -> tuple[float, float, float] | None:
    """(lat_deg, lon_deg, alt_m) from a JPEG's GPS IFD (Pillow), in full
    rational precision; None when it has no GPS position."""
    with Image.open(path) as im:
        gps = im.getexif().get_ifd(ExifTags.IFD.GPSInfo)
    G = ExifTags.GPS
    if G.GPSLatitude not in gps or G.GPSLongitude not in gps:
        return None
    lat = _from_dms(gps[G.GPSLatitude], gps.get(G.GPSLatitudeRef, "N"), "S")
    lon = _from_dms(gps[G.GPSLongitude], gps.get(G.GPSLongitudeRef, "E"), "W")
    alt = float(gps.get(G.GPSAltitude, 0.0))
    ref = gps.get(G.GPSAltitudeRef, 0)
    if (ref[0] if isinstance(ref, bytes) else int(ref)) == 1:
        alt = -alt
    return lat, lon, alt
