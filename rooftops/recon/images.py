"""Stage 1 of ``rooftops reconstruct``: find the usable images of a folder.

:func:`scan_images` walks an image folder (recursively), decodes every file
whose extension is one of :attr:`~rooftops.config.ImagesConfig.extensions`
in full, and sorts the files into usable images and skipped ones, each
skipped file with its reason:

- unreadable or corrupt (the decoder fails or the data is truncated);
- a byte-identical duplicate of an earlier image (SHA-256 of the file);
- smaller than :attr:`~rooftops.config.ImagesConfig.min_size` on either side;
- of another size than the majority of its camera group (one camera shares
  one set of intrinsics, so its images must share one size).

Files with other extensions are ignored silently.  A folder that is missing,
empty, holds no images or fewer than :data:`MIN_IMAGES` usable ones raises
:class:`ReconstructError` naming the folder and what was found.

Pixels are read as stored, exactly as COLMAP reads them: an EXIF
``Orientation`` tag is recorded (:attr:`ImageInfo.orientation`) but never
applied.  :func:`read_image` is the one function through which every stage
reads pixels (``cv2.imread`` alone would turn them by the tag, and a
portrait-tagged 4608x3456 image would come out 3456x4608, no longer the size
of its COLMAP camera); Pillow's ``Image.size`` is the stored size as long as
``ImageOps.exif_transpose`` is not applied.

Camera groups (:attr:`ImageInfo.camera`) decide which images share intrinsics
in the reconstruction: the first folder level of the image's relative path
(``nadir/0001.jpg`` -> ``nadir``); for images directly in the folder the file
name's prefix before its last ``_`` or its trailing digits
(``DJI_0018.JPG`` -> ``DJI``, ``left0003.jpg`` -> ``left``); else
:data:`DEFAULT_CAMERA`.  The groups are also the cameras of a rig
(:mod:`rooftops.recon.rig`: one exposure = the same name under each camera's
folder or prefix, as COLMAP's rig support expects).
"""

from __future__ import annotations

import hashlib
import os
import re
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

# cv2 before anything that may import pycolmap (project rule)
import cv2  # isort: skip
import numpy as np
from PIL import ExifTags, Image, UnidentifiedImageError

from rooftops.core.exif import read_gps, read_orientation

try:  # the package's shared error class (the CLI turns it into exit code 2)
    from rooftops.recon.errors import ReconstructError
except ImportError:  # pragma: no cover - errors.py absent

    class ReconstructError(ValueError):
        """The input of ``rooftops reconstruct`` cannot be used (the message
        names the file(s) or folder and the problem)."""


#: fewer usable images than this cannot be reconstructed
MIN_IMAGES = 3
#: camera group of images whose path gives no group name
DEFAULT_CAMERA = "default"
#: status of a usable image
STATUS_OK = "ok"
#: file names shown in an error message before "... and N more"
MAX_NAMES_IN_MESSAGE = 12
#: bytes read at a time when hashing
HASH_CHUNK = 1 << 20
#: a flat file name's camera prefix: everything before the last "_", or before trailing digits
_PREFIX_UNDERSCORE = re.compile(r"^(.*)_[^_]*$")
_PREFIX_DIGITS = re.compile(r"^(.*?)\d+$")
#: characters stripped from the ends of a camera prefix
_PREFIX_STRIP = "_-. "
#: cv2.imread flags of :func:`read_image`: never apply the EXIF orientation (COLMAP does not)
READ_COLOUR = cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION
READ_GREY = cv2.IMREAD_GRAYSCALE | cv2.IMREAD_IGNORE_ORIENTATION
#: EXIF Orientation of an image whose pixels need no turning
ORIENTATION_AS_STORED = 1


@dataclass
class ImageInfo:
    """One image file of the folder.

    name      : path relative to the image folder, ``/`` separators (COLMAP's image name)
    path      : absolute path of the file
    width, height : pixel size as stored (EXIF orientation is not applied, as in COLMAP)
    camera    : camera group (images of one group share intrinsics)
    gps       : (lat_deg, lon_deg, alt_m) from the EXIF GPS tags, or None
    focal_mm  : EXIF ``FocalLength`` (mm), or None
    orientation : EXIF ``Orientation`` (1..8; 1 when absent): recorded only,
                the pixels are read as stored (as COLMAP does)
    status    : :data:`STATUS_OK`, or why the image is skipped
    """

    name: str
    path: Path
    width: int = 0
    height: int = 0
    camera: str = DEFAULT_CAMERA
    gps: tuple[float, float, float] | None = None
    focal_mm: float | None = None
    orientation: int = ORIENTATION_AS_STORED
    status: str = STATUS_OK

    @property
    def ok(self) -> bool:
        return self.status == STATUS_OK

    def row(self) -> dict:
        """The image's row of ``images.json``."""
        return {"name": self.name, "width": self.width, "height": self.height, "camera": self.camera,
                "gps": list(self.gps) if self.gps else None, "focal_mm": self.focal_mm,
                "orientation": self.orientation, "status": self.status}


@dataclass
class ImageSet:
    """Result of :func:`scan_images`.

    root    : the image folder
    images  : the usable images, sorted by name
    skipped : (name, reason) of every image file that is not used, sorted by name
    scanned : every image file examined (usable and skipped), sorted by name
    """

    root: Path
    images: list[ImageInfo]
    skipped: list[tuple[str, str]] = field(default_factory=list)
    scanned: list[ImageInfo] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.images)

    @property
    def names(self) -> list[str]:
        """Names of the usable images (sorted)."""
        return [im.name for im in self.images]

    def by_name(self) -> dict[str, ImageInfo]:
        """{name: ImageInfo} of the usable images."""
        return {im.name: im for im in self.images}

    def rig_groups(self) -> dict[str, list[str]]:
        """{camera group: [image names, sorted]} of the usable images, groups sorted by name."""
        groups: dict[str, list[str]] = {}
        for im in self.images:
            groups.setdefault(im.camera, []).append(im.name)
        return dict(sorted(groups.items()))

    def gps_array(self) -> tuple[list[str], np.ndarray]:
        """Names (k,) and GPS positions (k, 3) (lat_deg, lon_deg, alt_m) of
        the usable images that have one."""
        with_gps = [im for im in self.images if im.gps is not None]
        gps = np.array([im.gps for im in with_gps], dtype=np.float64).reshape(-1, 3)
        return [im.name for im in with_gps], gps

    def orientation_note(self) -> str | None:
        """A note for the log when usable images carry an EXIF Orientation other
        than 1 (None when none does): the pixels are read as stored."""
        turned = [im for im in self.images if im.orientation != ORIENTATION_AS_STORED]
        if not turned:
            return None
        tags = ", ".join(f"{t} ({n} image(s))" for t, n in sorted(Counter(im.orientation for im in turned).items()))
        return (f"note: {len(turned)} of {len(self.images)} images carry an EXIF Orientation other than 1 "
                f"({tags}; e.g. {format_names([im.name for im in turned][:3])}): pixels read as stored, "
                "as COLMAP does; the tag is ignored")

    @property
    def gps_fraction(self) -> float:
        """Share of the usable images with a GPS position (0 when there are none)."""
        if not self.images:
            return 0.0
        return sum(im.gps is not None for im in self.images) / len(self.images)


def _extensions(config) -> set[str]:
    exts = {e.strip().lower() for e in str(config.extensions).split(",") if e.strip()}
    return {e if e.startswith(".") else "." + e for e in exts}


def camera_group(name: str) -> str:
    """Camera group of an image name (relative path, ``/`` separators): the
    first folder level, else the file name's prefix before its last ``_`` or
    trailing digits, else :data:`DEFAULT_CAMERA`."""
    parts = name.split("/")
    if len(parts) > 1:
        return parts[0]
    stem = Path(parts[0]).stem
    m = _PREFIX_UNDERSCORE.match(stem) or _PREFIX_DIGITS.match(stem)
    prefix = m.group(1).strip(_PREFIX_STRIP) if m else ""
    return prefix or DEFAULT_CAMERA


def format_names(names: list[str]) -> str:
    """``names`` joined by commas, the first :data:`MAX_NAMES_IN_MESSAGE` then "and N more"."""
    names = list(names)
    shown = ", ".join(names[:MAX_NAMES_IN_MESSAGE])
    more = len(names) - MAX_NAMES_IN_MESSAGE
    return shown + (f" and {more} more" if more > 0 else "")


def read_image(path, colour: bool = True) -> np.ndarray:
    """The pixels of an image file exactly as COLMAP reads them: as stored,
    the EXIF ``Orientation`` tag ignored.  The one pixel reader of the package.

    path   : image file
    colour : True -> (h, w, 3) uint8 RGB; False -> (h, w) uint8 grey
    (h, w) is the stored size (the one :func:`scan_images` reports).

    Raises :class:`ReconstructError` naming the file when it cannot be decoded.
    """
    pixels = cv2.imread(str(path), READ_COLOUR if colour else READ_GREY)
    if pixels is None or pixels.size == 0:
        raise ReconstructError(f"{path}: cannot be read as an image")
    return cv2.cvtColor(pixels, cv2.COLOR_BGR2RGB) if colour else pixels


def _file_hash(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(HASH_CHUNK), b""):
            h.update(chunk)
    return h.hexdigest()


def _decode(path: Path) -> tuple[int, int, str | None]:
    """(width, height, problem) of an image file, decoding all its pixels;
    problem is None when it decodes.  The size is the stored one (the EXIF
    orientation is not applied, as in COLMAP).

    Pillow decodes first (it refuses truncated data); formats that Pillow does
    not know are tried with OpenCV.
    """
    try:
        with Image.open(path) as im:
            im.load()
            return int(im.width), int(im.height), None
    except UnidentifiedImageError:
        pass  # not a format Pillow reads: try OpenCV
    except (OSError, SyntaxError, ValueError, Image.DecompressionBombError) as exc:
        return 0, 0, f"unreadable or corrupt image ({exc})"
    try:
        pixels = read_image(path, colour=False)
    except ReconstructError:
        return 0, 0, "not a readable image (neither Pillow nor OpenCV can decode it)"
    return int(pixels.shape[1]), int(pixels.shape[0]), None


def _focal_mm(path: Path) -> float | None:
    """EXIF ``FocalLength`` (mm) of an image, or None."""
    try:
        with Image.open(path) as im:
            value = im.getexif().get_ifd(ExifTags.IFD.Exif).get(ExifTags.Base.FocalLength)
        focal = float(value) if value is not None else None
    except (OSError, SyntaxError, ValueError, TypeError, ZeroDivisionError):
        return None
    return focal if focal is not None and np.isfinite(focal) and focal > 0 else None


def _orientation(path: Path) -> int:
    """EXIF Orientation (1..8) of an image; 1 when absent or unreadable."""
    try:
        return read_orientation(path)
    except (OSError, SyntaxError, ValueError, TypeError):
        return ORIENTATION_AS_STORED


def _gps(path: Path) -> tuple[float, float, float] | None:
    """EXIF GPS (lat_deg, lon_deg, alt_m) of an image, or None when absent or
    invalid (out of range, non-finite, or the (0, 0) "no fix" placeholder)."""
    try:
        gps = read_gps(path)
    except (OSError, SyntaxError, ValueError, TypeError, ZeroDivisionError, KeyError, IndexError):
        return None
    if gps is None:
        return None
    lat, lon, alt = (float(v) for v in gps)
    if not np.isfinite([lat, lon, alt]).all() or abs(lat) > 90.0 or abs(lon) > 180.0 or (lat == 0.0 and lon == 0.0):
        return None
    return lat, lon, alt


def _inspect(path: Path, name: str, min_size: int) -> tuple[ImageInfo, str | None]:
    """ImageInfo of one file (status set when it is unusable on its own) and its content hash."""
    info = ImageInfo(name=name, path=path, camera=camera_group(name))
    if path.is_symlink() and not path.exists():
        info.status = f"broken link (to {os.readlink(path)}, which does not exist)"
        return info, None
    try:
        digest = _file_hash(path)
    except OSError as exc:
        info.status = f"unreadable file ({exc.strerror or exc})"
        return info, None
    width, height, problem = _decode(path)
    info.width, info.height = width, height
    if problem is not None:
        info.status = problem
        return info, digest
    if min(width, height) < min_size:
        info.status = f"too small ({width}x{height} px; images.min_size is {min_size} px)"
        return info, digest
    info.gps = _gps(path)
    info.focal_mm = _focal_mm(path)
    info.orientation = _orientation(path)
    return info, digest


def _candidates(root: Path, extensions: set[str]) -> tuple[list[tuple[str, Path]], int]:
    """(name, path) of the files under ``root`` with one of ``extensions``,
    sorted by name, and the number of other files."""
    found, others = [], 0
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames.sort()
        for fn in filenames:
            path = Path(dirpath) / fn
            broken = path.is_symlink() and not path.exists()  # kept: skipped by name, not silently
            if not path.is_file() and not broken:
                continue
            if path.suffix.lower() in extensions:
                found.append((path.relative_to(root).as_posix(), path if broken else path.resolve()))
            else:
                others += 1
    return sorted(found), others


def scan_images(image_dir, config) -> ImageSet:
    """The usable images of ``image_dir`` (searched recursively).

    Parameters
    ----------
    image_dir
        Folder of the images (subfolders are camera groups).
    config
        :class:`~rooftops.config.ImagesConfig` (``min_size``, ``extensions``).

    Returns
    -------
    :class:`ImageSet` with the usable images (n >= :data:`MIN_IMAGES`) and
    the skipped ones with their reasons.

    Raises
    ------
    ReconstructError
        The folder is missing, not a folder, empty, holds no image files, or
        fewer than :data:`MIN_IMAGES` usable images.
    """
    root = Path(image_dir)
    if not root.exists():
        raise ReconstructError(f"{root}: image folder not found")
    if not root.is_dir():
        raise ReconstructError(f"{root}: not a folder (give the folder that holds the images)")
    root = root.resolve()
    extensions = _extensions(config)
    candidates, others = _candidates(root, extensions)
    if not candidates:
        what = "it is empty" if others == 0 else f"it holds {others} file(s), none with an image extension"
        raise ReconstructError(f"{root}: no images found ({what}; extensions read: {config.extensions})")

    infos: list[ImageInfo] = []
    first_of_hash: dict[str, str] = {}
    for name, path in candidates:
        info, digest = _inspect(path, name, int(config.min_size))
        if digest is not None:
            if digest in first_of_hash:
                info.status = f"duplicate of {first_of_hash[digest]} (identical file)"
            else:
                first_of_hash[digest] = name
        infos.append(info)

    # one size per camera group: keep the most common (ties: the largest, then the widest)
    sizes: dict[str, Counter] = {}
    for info in infos:
        if info.ok:
            sizes.setdefault(info.camera, Counter())[(info.width, info.height)] += 1
    for info in infos:
        if not info.ok:
            continue
        counts = sizes[info.camera]
        w0, h0 = max(counts, key=lambda wh: (counts[wh], wh[0] * wh[1], wh[0]))
        if (info.width, info.height) != (w0, h0):
            info.status = (
                f"size {info.width}x{info.height} differs from the {w0}x{h0} of the other "
                f"{counts[(w0, h0)]} image(s) of camera group '{info.camera}'"
            )

    usable = [i for i in infos if i.ok]
    skipped = [(i.name, i.status) for i in infos if not i.ok]
    if len(usable) < MIN_IMAGES:
        detail = "; ".join(f"{n}: {r}" for n, r in skipped[:MAX_NAMES_IN_MESSAGE])
        more = len(skipped) - MAX_NAMES_IN_MESSAGE
        detail += f"; and {more} more skipped" if more > 0 else ""
        raise ReconstructError(
            f"{root}: only {len(usable)} usable image(s) of {len(infos)} image file(s) "
            f"(at least {MIN_IMAGES} are needed)" + (f"; skipped: {detail}" if skipped else "")
        )
    return ImageSet(root=root, images=usable, skipped=skipped, scanned=infos)
