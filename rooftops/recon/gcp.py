"""Ground control points: OpenDroneMap's ``gcp_list.txt`` read
(:func:`read_gcp_file`), each GCP triangulated in a sparse model
(:func:`triangulate_gcps`) and the model fitted to the GCPs' surveyed
positions by a robust similarity (:func:`fit_gcps`), with a leave-one-out
check; :func:`gcp_table` gives the per-GCP report rows.

The file (OpenDroneMap's format)::

    EPSG:32632                      <- CRS: EPSG:<code>, WGS84 UTM <zone><N|S>, a PROJ string or WKT
    # geo_x geo_y geo_z pixel_x pixel_y image_name [gcp_name] [extra ...]
    600312.41 5762211.08 47.20 2011.5 1388.0 DJI_0012.JPG gcp_a
    600312.41 5762211.08 47.20  511.0  920.5 DJI_0013.JPG gcp_a

one line per observation of a GCP in an image; ``#`` starts a comment, blank
lines are ignored.  GCPs without a name are grouped by identical coordinates
(named ``gcp1``, ``gcp2``, ... in file order).

**Pixel convention.**  OpenDroneMap (like OpenSfM) puts pixel (0, 0) at the
*centre* of the top-left pixel; COLMAP puts (0.5, 0.5) there (its image
corner is (0, 0)), so ``colmap_xy = odm_xy + ODM_TO_COLMAP_PX``.  Pixels are
in the image's stored (raw) pixel frame, the one COLMAP reads: an EXIF
orientation tag is ignored (a viewer that rotates the image shows other
coordinates).

**Frames.**  The fit maps model coordinates to ``CRS - offset`` (the
project's model frame, :mod:`rooftops.core.georef`), with ``offset`` from
:func:`rooftops.core.georef.local_offset` so that model coordinates stay small.
"""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # noqa: F401  # isort: skip

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pycolmap

from rooftops.core.georef import CRSError, Georeference, crs_name, local_offset, parse_crs, transform_crs, wgs84_to_crs
from rooftops.recon.colmap import registered_images
from rooftops.recon.errors import ReconstructError
from rooftops.recon.georeference import (
    VERTICAL_GCP,
    apply_similarity,
    collinear,
    fit_similarity,
    gps_disagreement,
    residual_stats,
    robust_similarity,
    target_crs,
)

#: the file looked for in IMAGE_DIR, then in its parent (OpenDroneMap's layout)
GCP_FILE_NAME = "gcp_list.txt"
#: OpenDroneMap pixel -> COLMAP pixel: ODM's (0, 0) is the centre of the
#: top-left pixel, COLMAP's (0.5, 0.5) is: colmap_xy = odm_xy + 0.5
ODM_TO_COLMAP_PX = 0.5
#: a GCP whose used rays all meet at less than this angle (degrees) is not triangulated
MIN_TRIANGULATION_ANGLE_DEG = 2.0
#: a GCP needs at least this many usable observations
MIN_OBSERVATIONS = 2
#: the fit needs at least this many triangulated, non-collinear GCPs
MIN_GCPS = 3
#: name of the n-th (1-based) unnamed GCP
UNNAMED_FORMAT = "gcp{}"
#: columns of an observation line before the optional gcp_name
_COLUMNS = 6


class GcpError(ReconstructError):
    """A GCP file that cannot be read, or GCPs that cannot georeference the model;
    the message starts with ``FILE:LINE:`` (or ``FILE:``)."""


# --- the file -----------------------------------------------------------------------------


@dataclass(frozen=True)
class GcpFile:
    """A parsed ``gcp_list.txt``.

    path         : the file
    crs          : :class:`pyproj.CRS` of the coordinates
    crs_name     : ``EPSG:<code>`` or a PROJ string (:func:`rooftops.core.georef.crs_name`)
    points       : {gcp_name: (3,) float64 CRS coordinates}, in file order
    observations : [(gcp_name, image_name, (2,) float64 pixel in ODM's convention)], in file order
    lines        : {gcp_name: line number (1-based) of its first observation}
    """

    path: Path
    crs: object
    crs_name: str
    points: dict[str, np.ndarray]
    observations: list[tuple[str, str, np.ndarray]]
    lines: dict[str, int] = field(default_factory=dict)

    def observations_of(self, name: str) -> list[tuple[str, np.ndarray]]:
        """[(image_name, (2,) ODM pixel)] of GCP ``name``."""
        return [(image, px) for gcp, image, px in self.observations if gcp == name]


def find_gcp_file(image_dir) -> Path | None:
    """``IMAGE_DIR/gcp_list.txt``, else ``IMAGE_DIR/../gcp_list.txt`` (OpenDroneMap's
    project layout), else None."""
    image_dir = Path(image_dir)
    for candidate in (image_dir / GCP_FILE_NAME, image_dir.parent / GCP_FILE_NAME):
        if candidate.is_file():
            return candidate
    return None


def _strip(line: str) -> str:
    """A line without its ``#`` comment and surrounding whitespace."""
    return line.split("#", 1)[0].strip()


def read_gcp_file(path) -> GcpFile:
    """Parse OpenDroneMap's ``gcp_list.txt`` (see the module docstring).

    Raises :class:`GcpError` ("FILE:LINE: problem") for a missing or unreadable
    file, an empty one, a CRS pyproj cannot read (or not projected in metres),
    a line with fewer than 6 columns, a number that is not a finite number, a
    gcp_name given different coordinates on two lines, the same GCP observed
    twice in one image, or a file without observations.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise GcpError(f"{path}: GCP file not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise GcpError(f"{path}: cannot read the GCP file ({exc})") from None
    lines = text.splitlines()
    crs = crs_line = None
    rows = []  # (line number, (3,) coordinates, (2,) pixel, image name, gcp name or None)
    for number, raw in enumerate(lines, start=1):
        line = _strip(raw)
        if not line:
            continue
        if crs is None:
            try:
                crs = parse_crs(line)
            except CRSError as exc:
                raise GcpError(f"{path}:{number}: the first line must be the CRS (EPSG:<code>, "
                               f"'WGS84 UTM <zone><N|S>' or a PROJ string): {exc}") from None
            crs_line = number
            continue
        words = line.split()
        if len(words) < _COLUMNS:
            raise GcpError(f"{path}:{number}: {len(words)} columns, expected at least {_COLUMNS} "
                           f"(geo_x geo_y geo_z pixel_x pixel_y image_name [gcp_name]): {raw.strip()!r}")
        try:
            values = np.array([float(w) for w in words[:5]], dtype=np.float64)
        except ValueError:
            bad = next(w for w in words[:5] if not _is_float(w))
            raise GcpError(f"{path}:{number}: {bad!r} is not a number (columns 1-5: geo_x geo_y geo_z "
                           f"pixel_x pixel_y)") from None
        if not np.isfinite(values).all():
            bad = words[int(np.flatnonzero(~np.isfinite(values))[0])]
            raise GcpError(f"{path}:{number}: {bad!r} is not a finite number")
        rows.append((number, values[:3], values[3:5], words[5], words[6] if len(words) > _COLUMNS else None))
    if crs is None:
        raise GcpError(f"{path}:1: empty GCP file (expected a CRS line, then one line per GCP observation)")
    if not rows:
        raise GcpError(f"{path}:{crs_line}: no GCP observations after the CRS line")

    # names: explicit ones first (their coordinates must agree), then unnamed
    # GCPs grouped by identical coordinates (joining a named GCP there, if any)
    points: dict[str, np.ndarray] = {}
    first_line: dict[str, int] = {}
    by_coords: dict[tuple, str] = {}
    for number, xyz, _, _, name in rows:
        if name is None:
            continue
        if name in points:
            if not np.array_equal(points[name], xyz):
                raise GcpError(f"{path}:{number}: GCP {name!r} has coordinates {_fmt(xyz)} here but "
                               f"{_fmt(points[name])} at line {first_line[name]}")
        else:
            points[name], first_line[name] = xyz, number
            by_coords.setdefault(tuple(xyz), name)
    counter = 0
    names = []
    for number, xyz, _, _, name in rows:
        if name is None:
            name = by_coords.get(tuple(xyz))
            if name is None:
                counter += 1
                while UNNAMED_FORMAT.format(counter) in points:
                    counter += 1
                name = UNNAMED_FORMAT.format(counter)
                points[name], first_line[name] = xyz, number
                by_coords[tuple(xyz)] = name
        names.append(name)
    seen: dict[tuple[str, str], int] = {}
    observations = []
    for (number, _, px, image, _), name in zip(rows, names):
        key = (name, image)
        if key in seen:
            raise GcpError(f"{path}:{number}: GCP {name!r} is observed twice in {image} "
                           f"(also at line {seen[key]})")
        seen[key] = number
        observations.append((name, image, px))
    # points in the order of their first line
    order = sorted(points, key=first_line.__getitem__)
    return GcpFile(path=path, crs=crs, crs_name=crs_name(crs), points={n: points[n] for n in order},
                   observations=observations, lines={n: first_line[n] for n in order})


def _is_float(word: str) -> bool:
    try:
        float(word)
    except ValueError:
        return False
    return True


def _fmt(xyz: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in xyz) + ")"


# --- triangulation ------------------------------------------------------------------------


@dataclass
class GcpPoint:
    """One GCP triangulated in a model (:func:`triangulate_gcps`).

    name            : the GCP's name
    target          : (3,) float64 surveyed CRS coordinates
    model_xyz       : (3,) float64 model coordinates, None when not triangulated
    observations    : observations in the file (all images)
    used            : observations used for the triangulation
    images_used     : their image names
    dropped         : image names of observations dropped (reprojecting worse than the
                      threshold, or outside the image)
    unknown         : image names of observations in images not registered in the model
    reprojection_px : mean reprojection error (px) over the used observations (None when
                      not triangulated)
    angle_deg       : largest triangulation angle (degrees) between the used rays
    reason          : why it is not triangulated (None when it is)
    source          : the GCP file (for messages)
    """

    name: str
    target: np.ndarray
    model_xyz: np.ndarray | None = None
    observations: int = 0
    used: int = 0
    images_used: list[str] = field(default_factory=list)
    dropped: list[str] = field(default_factory=list)
    unknown: list[str] = field(default_factory=list)
    reprojection_px: float | None = None
    angle_deg: float | None = None
    reason: str | None = None
    source: str = ""

    @property
    def triangulated(self) -> bool:
        return self.model_xyz is not None


def _image_index(rec: pycolmap.Reconstruction) -> dict[str, object]:
    """{name: registered image}, also under the base name where that is unique
    (OpenDroneMap names images by their file name; a model may hold relative paths)."""
    images = registered_images(rec)
    index = {im.name: im for im in images}
    base: dict[str, list] = {}
    for im in images:
        base.setdefault(Path(im.name).name, []).append(im)
    for b, ims in base.items():
        if len(ims) == 1:
            index.setdefault(b, ims[0])
    return index


def _reprojection(xyz: np.ndarray, poses: list, cameras: list, pixels: np.ndarray) -> np.ndarray:
    """Reprojection errors (k,) px of a world point (3,) in k views (poses: Rigid3d
    cam_from_world, cameras: pycolmap.Camera, pixels: (k, 2) COLMAP pixels); inf
    behind a camera."""
    cam_pts = np.array([p * xyz for p in poses]).reshape(-1, 3)  # (k, 3)
    out = np.full(len(poses), np.inf)
    front = cam_pts[:, 2] > 0
    for i in np.flatnonzero(front):
        out[i] = float(np.linalg.norm(np.asarray(cameras[i].img_from_cam(cam_pts[i]), np.float64) - pixels[i]))
    out[~np.isfinite(out)] = np.inf
    return out


def _max_angle_deg(xyz: np.ndarray, centres: np.ndarray) -> float:
    """Largest angle (degrees) at world point xyz (3,) between rays to centres (k, 3)."""
    v = centres - xyz
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    cos = np.clip(v @ v.T, -1.0, 1.0)
    return float(np.degrees(np.arccos(cos.min())))


def _triangulate_ls(poses: list, bearings: np.ndarray) -> np.ndarray | None:
    """Least-squares multi-view point (3,) of unit bearings (k, 3) (``pycolmap.triangulate_multi_view_point``)."""
    xyz = pycolmap.triangulate_multi_view_point([p.matrix() for p in poses], bearings)
    if xyz is None:
        return None
    xyz = np.asarray(xyz, np.float64).reshape(3)
    return xyz if np.isfinite(xyz).all() else None


def triangulate_gcps(rec: pycolmap.Reconstruction, gcps: GcpFile, max_reprojection_px: float,
                     seed: int = 0) -> list[GcpPoint]:
    """Each GCP of ``gcps`` triangulated from its observations in the registered
    images of ``rec`` (matched by name, or by base name where unique).

    Observations of images not registered in the model are counted
    (``GcpPoint.unknown``), not fatal; observations outside their image are
    dropped.  The others: COLMAP's LO-RANSAC triangulation
    (``pycolmap.estimate_triangulation``, reprojection residuals, inlier
    threshold ``max_reprojection_px``, seeded) chooses the first set; then,
    repeatedly, the least-squares point of the set's undistorted unit bearings
    (``Camera.cam_from_img``, ``pycolmap.triangulate_multi_view_point``) and the
    worst observation dropped while it reprojects worse than
    ``max_reprojection_px``.  A GCP with fewer than :data:`MIN_OBSERVATIONS`
    usable observations, or whose rays meet at less than
    :data:`MIN_TRIANGULATION_ANGLE_DEG`, is not triangulated (``reason``).

    Returns one :class:`GcpPoint` per GCP, in file order; ``reprojection_px``
    is the mean over the used observations.
    """
    thr = float(max_reprojection_px)
    if not thr > 0:
        raise ValueError(f"max_reprojection_px must be > 0, got {max_reprojection_px!r}")
    index = _image_index(rec)
    out = []
    for name, target in gcps.points.items():
        obs = gcps.observations_of(name)
        gp = GcpPoint(name=name, target=np.asarray(target, np.float64), observations=len(obs), source=str(gcps.path))
        images, poses, cameras, pixels = [], [], [], []
        for image_name, px in obs:
            im = index.get(image_name)
            if im is None:
                gp.unknown.append(image_name)
                continue
            cam = rec.cameras[im.camera_id]
            xy = np.asarray(px, np.float64) + ODM_TO_COLMAP_PX
            if not (0.0 <= xy[0] <= cam.width and 0.0 <= xy[1] <= cam.height):
                gp.dropped.append(image_name)
                continue
            images.append(image_name)
            poses.append(im.cam_from_world())
            cameras.append(cam)
            pixels.append(xy)
        if len(images) < MIN_OBSERVATIONS:
            gp.reason = _few(gp, len(images), thr)
            out.append(gp)
            continue
        pixels = np.array(pixels).reshape(-1, 2)  # (k, 2) COLMAP pixels
        rays = np.array([np.append(np.asarray(c.cam_from_img(p), np.float64).reshape(2), 1.0)
                         for c, p in zip(cameras, pixels)])
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)  # (k, 3) unit bearings, camera frames
        centres = np.array([p.inverse().translation for p in poses]).reshape(-1, 3)  # (k, 3)
        keep = np.ones(len(images), dtype=bool)
        if len(images) > MIN_OBSERVATIONS:
            options = pycolmap.EstimateTriangulationOptions()
            options.residual_type = pycolmap.TriangulationResidualType.REPROJECTION_ERROR
            options.ransac.max_error = thr
            options.ransac.random_seed = int(seed)
            ransac = pycolmap.estimate_triangulation(pixels, poses, cameras, options)
            if ransac is not None and int(np.sum(ransac["inliers"])) >= MIN_OBSERVATIONS:
                keep = np.asarray(ransac["inliers"], dtype=bool)
        xyz = err = None
        while keep.sum() >= MIN_OBSERVATIONS:
            idx = np.flatnonzero(keep)
            xyz = _triangulate_ls([poses[i] for i in idx], rays[idx])
            if xyz is None:
                break
            err = _reprojection(xyz, [poses[i] for i in idx], [cameras[i] for i in idx], pixels[idx])
            worst = int(np.argmax(err))
            if err[worst] <= thr:
                break
            keep[idx[worst]] = False
            xyz = None
        gp.dropped += [images[i] for i in np.flatnonzero(~keep)]
        if xyz is None:
            gp.reason = (_few(gp, int(keep.sum()), thr) if keep.sum() < MIN_OBSERVATIONS
                         else "triangulation failed (rays do not meet in front of the cameras)")
            out.append(gp)
            continue
        idx = np.flatnonzero(keep)
        angle = _max_angle_deg(xyz, centres[idx])
        gp.angle_deg = angle
        if angle < MIN_TRIANGULATION_ANGLE_DEG:
            gp.reason = (f"triangulation angle {angle:.2f} deg < {MIN_TRIANGULATION_ANGLE_DEG} deg "
                         f"(its {len(idx)} images see it from nearly the same place)")
            out.append(gp)
            continue
        gp.model_xyz = xyz
        gp.used = len(idx)
        gp.images_used = [images[i] for i in idx]
        gp.reprojection_px = float(np.mean(err))
        out.append(gp)
    return out


def _few(gp: GcpPoint, usable: int, thr: float) -> str:
    parts = [f"{usable} usable observation{'s' if usable != 1 else ''} (needs {MIN_OBSERVATIONS})"]
    if gp.unknown:
        parts.append(f"{len(gp.unknown)} in images not registered in the model")
    if gp.dropped:
        parts.append(f"{len(gp.dropped)} dropped (reprojecting worse than {thr:g} px or outside the image)")
    return "; ".join(parts)


# --- the fit ------------------------------------------------------------------------------


@dataclass
class GcpFit:
    """The similarity model -> CRS - offset fitted to the GCPs (:func:`fit_gcps`):
    ``crs_xyz = scale * R @ model_xyz + t + offset``.

    scale, R (3, 3), t (3,)  : the similarity to the model frame (CRS - offset)
    offset                   : (3,) float64
    inliers                  : {name: bool} for the triangulated GCPs
    residuals_m              : {name: 3D distance (m) fitted - surveyed}
    residuals_xy_m           : {name: horizontal distance (m)}
    residuals_z_m            : {name: signed vertical difference fitted - surveyed (m)}
    loo_m                    : {name: leave-one-out 3D distance (m), None where the other
                               inliers are fewer than 3 or collinear}
    rms_m, loo_rms_m         : RMS over the inliers (loo_rms_m over inliers with a loo_m;
                               None without one)
    source                   : the GCP file
    """

    scale: float
    R: np.ndarray
    t: np.ndarray
    offset: np.ndarray
    inliers: dict[str, bool]
    residuals_m: dict[str, float]
    residuals_xy_m: dict[str, float]
    residuals_z_m: dict[str, float]
    loo_m: dict[str, float | None]
    rms_m: float
    loo_rms_m: float | None
    source: str = ""

    def apply(self, model_xyz) -> np.ndarray:
        """Model-frame coordinates (CRS - offset) (n, 3) of model points (n, 3)."""
        p = np.asarray(model_xyz, np.float64).reshape(-1, 3)
        return self.scale * p @ self.R.T + self.t

    def to_crs(self, model_xyz) -> np.ndarray:
        """CRS coordinates (n, 3) of model points (n, 3)."""
        return self.apply(model_xyz) + self.offset


def fit_gcps(points: list[GcpPoint], offset, accuracy_m: float, seed: int = 0, source=None) -> GcpFit:
    """The robust similarity model -> (CRS - offset) of the triangulated GCPs.

    :func:`rooftops.recon.georeference.robust_similarity` (seeded LO-RANSAC,
    inliers within ``accuracy_m`` metres, then least squares on the inliers).
    Residuals (3D, horizontal, vertical) for every triangulated GCP; the
    leave-one-out check predicts each GCP by the least-squares fit
    (:func:`fit_similarity`) on the *other* inliers.

    Parameters
    ----------
    points : from :func:`triangulate_gcps`
    offset : (3,) the model frame's offset (:func:`rooftops.core.georef.local_offset`)
    accuracy_m : inlier threshold (m)
    source : the GCP file named in errors (default: the points' ``source``)

    Raises :class:`GcpError` (naming the file and the usable GCPs) with fewer
    than :data:`MIN_GCPS` triangulated GCPs, or when they are collinear.
    """
    offset = np.asarray(offset, np.float64).reshape(3)
    source = str(source if source is not None else next((p.source for p in points if p.source), "GCP file"))
    good = [p for p in points if p.triangulated]
    names = [p.name for p in good]
    src = np.array([p.model_xyz for p in good]).reshape(-1, 3)  # (n, 3) model
    dst = np.array([p.target for p in good]).reshape(-1, 3) - offset  # (n, 3) CRS - offset
    if len(good) < MIN_GCPS or collinear(dst):
        usable = ", ".join(names) if names else "none"
        others = "; ".join(f"{p.name}: {p.reason}" for p in points if not p.triangulated)
        problem = (f"only {len(good)} of {len(points)} GCPs could be triangulated" if len(good) < MIN_GCPS
                   else f"the {len(good)} triangulated GCPs lie on one line (the roll about it is unknown)")
        raise GcpError(f"{source}: {problem}; the fit needs at least {MIN_GCPS} not on one line "
                       f"(usable: {usable})" + (f"; not triangulated: {others}" if others else ""))
    s, R, t, inl = robust_similarity(src, dst, float(accuracy_m), seed)
    fitted = s * src @ R.T + t
    d = fitted - dst
    res = np.linalg.norm(d, axis=1)
    res_xy = np.linalg.norm(d[:, :2], axis=1)

    # leave-one-out: each inlier predicted by the fit on the other inliers (one
    # batch), each outlier by the fit on all inliers
    loo = np.full(len(good), np.nan)
    ii = np.flatnonzero(inl)
    m = len(ii)
    if m - 1 >= MIN_GCPS:
        others = np.array([np.delete(ii, k) for k in range(m)])  # (m, m-1)
        ok = np.array([not collinear(dst[o]) for o in others])
        if ok.any():
            bs, bR, bt = fit_similarity(src[others[ok]], dst[others[ok]])
            pred = bs[:, None] * np.einsum("kij,kj->ki", bR, src[ii[ok]]) + bt  # (k, 3)
            loo[ii[ok]] = np.linalg.norm(pred - dst[ii[ok]], axis=1)
    out_idx = np.flatnonzero(~inl)
    if len(out_idx) and not collinear(dst[ii]):
        loo[out_idx] = res[out_idx]  # the fit on the other inliers is the fit itself
    loo_vals = loo[ii][np.isfinite(loo[ii])]
    return GcpFit(
        scale=float(s), R=np.asarray(R, np.float64), t=np.asarray(t, np.float64), offset=offset,
        inliers={n: bool(v) for n, v in zip(names, inl)},
        residuals_m={n: float(v) for n, v in zip(names, res)},
        residuals_xy_m={n: float(v) for n, v in zip(names, res_xy)},
        residuals_z_m={n: float(v) for n, v in zip(names, d[:, 2])},
        loo_m={n: (float(v) if np.isfinite(v) else None) for n, v in zip(names, loo)},
        rms_m=float(np.sqrt(np.mean(res[inl] ** 2))),
        loo_rms_m=float(np.sqrt(np.mean(loo_vals**2))) if len(loo_vals) else None,
        source=source,
    )


def gcp_table(points: list[GcpPoint], fit: GcpFit | None) -> list[dict]:
    """Per GCP (file order) a JSON-ready row for ``reconstruction.json``'s
    ``georeference.gcps``: name, observations, used, dropped (image names),
    unknown_images, reprojection_px (mean over used), residual_m, residual_xy_m,
    residual_z_m (fitted - surveyed), loo_m, inlier, reason (None where fitted)."""
    rows = []
    for p in points:
        fitted = fit is not None and p.name in fit.residuals_m
        inlier = fit.inliers[p.name] if fitted else None
        reason = p.reason
        if reason is None and inlier is False:
            reason = f"outlier of the fit: {fit.residuals_m[p.name]:.3f} m from its surveyed position"
        rows.append({
            "name": p.name,
            "observations": int(p.observations),
            "used": int(p.used),
            "dropped": list(p.dropped),
            "unknown_images": list(p.unknown),
            "reprojection_px": _num(p.reprojection_px),
            "residual_m": _num(fit.residuals_m[p.name]) if fitted else None,
            "residual_xy_m": _num(fit.residuals_xy_m[p.name]) if fitted else None,
            "residual_z_m": _num(fit.residuals_z_m[p.name]) if fitted else None,
            "loo_m": _num(fit.loo_m[p.name]) if fitted else None,
            "inlier": inlier,
            "reason": reason,
        })
    return rows


def _num(v) -> float | None:
    return None if v is None or not math.isfinite(v) else float(v)


def align_to_gcps(rec: pycolmap.Reconstruction, image_set, gcps: GcpFile, config,
                  seed: int = 0) -> tuple[Georeference, dict]:
    """Georeference ``rec`` in place by its ground control points (they override GPS).

    The GCPs are triangulated (:func:`triangulate_gcps`), brought into the
    output CRS (``config.crs``, "auto": the GCP file's), and the robust
    similarity of :func:`fit_gcps` takes the model there (offset:
    :func:`~rooftops.core.georef.local_offset` of the GCPs).  With GPS, the
    registered camera centres are then compared with their GPS positions
    (``gps_after_gcp``; the median height difference removed, GPS altitudes
    often carry a datum offset), and those further than
    ``config.gps_accuracy_m`` are ``disagreeing``.

    config : :class:`~rooftops.config.GeoreferenceConfig`

    Returns the :class:`~rooftops.core.georef.Georeference` (``method="gcp"``)
    and stats (alignment, gcp_file, gcps (:func:`gcp_table`), gcp_rms_m,
    gcp_loo_rms_m, gps_after_gcp, disagreeing).
    """
    from rooftops.recon.georeference import centres_of, registered_gps

    crs = target_crs(config, gcps.crs)
    points = triangulate_gcps(rec, gcps, config.gcp_max_reprojection_px, seed)
    for p in points:  # the GCP coordinates in the output CRS
        p.target = transform_crs(np.asarray(p.target, np.float64)[None], gcps.crs, crs)[0]
    offset = local_offset(np.array([p.target for p in points]))
    fit = fit_gcps(points, offset, config.gcp_accuracy_m, seed, source=gcps.path)
    apply_similarity(rec, fit.scale, fit.R, fit.t)
    geo = Georeference("gcp", crs_name(crs), offset, VERTICAL_GCP)
    stats = {"alignment": f"ground control points ({sum(bool(v) for v in fit.inliers.values())} of {len(points)} used)",
             "alignment_scale": float(fit.scale), "gcp_file": str(gcps.path), "gcps": gcp_table(points, fit),
             "gcp_rms_m": fit.rms_m, "gcp_loo_rms_m": fit.loo_rms_m, "disagreeing": []}
    names, _, gps_lla = registered_gps(rec, image_set)
    if names:
        gps_model = wgs84_to_crs(gps_lla, crs) - offset
        res, bad = gps_disagreement(names, centres_of(rec, names), gps_model, config.gps_accuracy_m,
                                    remove_vertical_bias=True)
        stats["gps_after_gcp"] = {"images": len(names), **residual_stats(res, "residual"),
                                  "note": "camera centres after the GCP fit vs their GPS positions (median height "
                                          "difference removed)"}
        stats["disagreeing"] = bad
    return geo, stats
