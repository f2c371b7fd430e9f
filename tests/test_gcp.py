"""Ground control points (rooftops.recon.gcp): gcp_list.txt parsed, GCPs
triangulated in a programmatic pycolmap model and the model fitted to them.

The scenario: 12 nadir-ish cameras (SIMPLE_RADIAL, 1000 x 750 px, f = 1000 px)
on a 4 x 3 grid 20 m apart, 60 m above the ground of a UTM-sized site (ground
sample distance 0.06 m), and 12 obliques around it at the same height; the "SfM" model is the true scene under a known
similarity (scale 0.03, heading 37 deg and a tilt); eight GCPs are projected
into the images with 0.3 px noise (seeded) and written in OpenDroneMap's
convention.
"""

from __future__ import annotations

# cv2 before pycolmap (project rule: the other order crashed cv2.imwrite)
import cv2  # noqa: F401  # isort: skip

import json
from dataclasses import dataclass

import numpy as np
import pycolmap
import pytest

from rooftops.core.georef import local_offset
from rooftops.recon.errors import ReconstructError
from rooftops.recon.georeference import apply_similarity
from rooftops.recon.gcp import (
    ODM_TO_COLMAP_PX,
    GcpError,
    GcpPoint,

    find_gcp_file,
    fit_gcps,
    gcp_table,
    read_gcp_file,
    triangulate_gcps,
)

SITE = np.array([600123.4, 5762345.6, 10.0])  # the true similarity's offset (CRS, m)
WIDTH, HEIGHT, FOCAL = 1000, 750, 1000.0
ALTITUDE = 60.0  # m above the ground (z = SITE z)
GSD = ALTITUDE / FOCAL  # 0.06 m
MODEL_SCALE = 0.03  # model units per metre
NOISE_PX = 0.3


def _rot(axis: str, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    R = np.eye(3)
    R[i, i], R[i, j], R[j, i], R[j, j] = c, -s, s, c
    return R


#: the true model -> CRS similarity: X = S Q x + SITE
Q_TRUE = _rot("z", 37.0) @ _rot("x", 8.0) @ _rot("y", -5.0)
S_TRUE = 1.0 / MODEL_SCALE


def true_to_crs(x: np.ndarray) -> np.ndarray:
    """CRS (n, 3) of true model points (n, 3)."""
    return S_TRUE * np.asarray(x) @ Q_TRUE.T + SITE


def crs_to_model(X: np.ndarray) -> np.ndarray:
    return (np.asarray(X) - SITE) @ Q_TRUE / S_TRUE


@dataclass
class Scene:
    rec: pycolmap.Reconstruction  # in the model frame
    crs_rec: pycolmap.Reconstruction  # the same in the CRS frame


def look_at(C: np.ndarray, L: np.ndarray, roll_deg: float) -> np.ndarray:
    """cam_from_world rotation (3, 3) of a camera at C (3,) looking at L (3,), image x horizontal, rolled."""
    z = (L - C) / np.linalg.norm(L - C)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    return _rot("z", roll_deg) @ np.array([x, np.cross(z, x), z])


def make_scene(centres_xy: np.ndarray | None = None, obliques: int = 12, seed: int = 0) -> Scene:
    """Nadir cameras (headings and 3-degree tilts seeded) at SITE + (x, y, ALTITUDE)
    for centres_xy (n, 2) (default a 4 x 3 grid 20 m apart), and ``obliques``
    cameras on a circle of 45 m radius at the same height looking at the site
    centre (about 53 degrees off nadir); two camera models."""
    rng = np.random.default_rng(seed)
    if centres_xy is None:
        gx, gy = np.meshgrid(np.arange(4) * 20.0 - 30.0, np.arange(3) * 20.0 - 20.0)
        centres_xy = np.c_[gx.ravel(), gy.ravel()]
    rec = pycolmap.Reconstruction()
    for cid, k in ((1, -0.03), (2, 0.02)):
        rec.add_camera_with_trivial_rig(pycolmap.Camera(camera_id=cid, model="SIMPLE_RADIAL", width=WIDTH,
                                                        height=HEIGHT, params=[FOCAL, WIDTH / 2, HEIGHT / 2, k]))
    nadir = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # camera looking straight down
    poses = [(_rot("x", rng.normal(0, 3)) @ _rot("y", rng.normal(0, 3)) @ nadir @ _rot("z", rng.uniform(0, 360)).T,
              SITE + np.array([x, y, ALTITUDE])) for x, y in centres_xy]
    for a in np.radians(np.arange(obliques) * 360.0 / max(obliques, 1)):
        C = SITE + np.array([45.0 * np.cos(a), 45.0 * np.sin(a), ALTITUDE])
        poses.append((look_at(C, SITE + np.r_[rng.normal(0, 5, 2), 0.0], rng.normal(0, 3)), C))
    for i, (R, C) in enumerate(poses):
        rec.add_image_with_trivial_frame(
            pycolmap.Image(name=f"IMG_{i:04d}.JPG", camera_id=1 + i % 2, image_id=i + 1),
            pycolmap.Rigid3d(pycolmap.Rotation3d(R), -R @ C))
    crs_rec = pycolmap.Reconstruction(rec)
    sim = pycolmap.Sim3d(S_TRUE, pycolmap.Rotation3d(Q_TRUE), SITE)
    rec.transform(sim.inverse())
    return Scene(rec=rec, crs_rec=crs_rec)


def project(scene: Scene, X: np.ndarray) -> list[tuple[str, np.ndarray]]:
    """[(image name, (2,) COLMAP pixel)] of CRS point X (3,) in the images that see it."""
    out = []
    for im in sorted(scene.crs_rec.images.values(), key=lambda im: im.name):
        p = im.cam_from_world() * X
        if p[2] <= 0:
            continue
        xy = np.asarray(scene.crs_rec.cameras[im.camera_id].img_from_cam(p))
        if 5 <= xy[0] <= WIDTH - 5 and 5 <= xy[1] <= HEIGHT - 5:
            out.append((im.name, xy))
    return out


#: the eight GCPs (CRS offsets from SITE, m)
GCPS = {f"g{i}": SITE + d for i, d in enumerate(np.array([
    [-24.0, -18.0, 0.3], [22.0, -17.0, 1.1], [25.0, 19.0, -0.4], [-23.0, 21.0, 2.0],
    [0.5, 1.0, 6.5], [-11.0, 4.0, 0.0], [12.0, -6.0, 3.2], [4.0, 16.0, 0.8]]))}


def write_gcps(path, scene: Scene, header: str = "EPSG:32632", noise_px: float = NOISE_PX, seed: int = 1,
               shift: dict | None = None, misclick: tuple | None = None, names: bool = True, extra=()) -> None:
    """A gcp_list.txt of GCPS projected into the scene (ODM pixels + noise);
    shift {name: (3,)} moves a GCP's surveyed coordinates; misclick (name, image index, (2,))
    moves one observation."""
    rng = np.random.default_rng(seed)
    lines = [header, "# geo_x geo_y geo_z pixel_x pixel_y image_name gcp_name"]
    for name, X in GCPS.items():
        geo = X + np.asarray((shift or {}).get(name, 0.0))
        for k, (image, xy) in enumerate(project(scene, X)):
            px = xy - ODM_TO_COLMAP_PX + rng.normal(0, noise_px, 2)
            if misclick and misclick[0] == name and misclick[1] == k:
                px = px + np.asarray(misclick[2])
            lines.append(f"{geo[0]:.4f} {geo[1]:.4f} {geo[2]:.4f} {px[0]:.3f} {px[1]:.3f} {image}"
                         + (f" {name}" if names else ""))
    lines += list(extra)
    path.write_text("\n".join(lines) + "\n")


def rotation_error_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R @ Q_TRUE.T) - 1) / 2, -1, 1))))


def position_errors(fit) -> tuple[float, float]:
    """Largest error (m) of the fit's model -> CRS at the GCPs and on a grid over the scene."""
    at_gcps = crs_to_model(np.array(list(GCPS.values())))
    gx, gy, gz = np.meshgrid(np.linspace(-45, 45, 10), np.linspace(-40, 40, 9), np.linspace(-2, 25, 4))
    grid = crs_to_model(SITE + np.c_[gx.ravel(), gy.ravel(), gz.ravel()])
    err = [float(np.linalg.norm(fit.to_crs(p) - true_to_crs(p), axis=1).max()) for p in (at_gcps, grid)]
    return err[0], err[1]


# --- the fit on synthetic data ------------------------------------------------------------


def test_fit_recovers_the_similarity_despite_an_outlier_gcp_and_a_misclick(tmp_path):
    scene = make_scene()
    path = tmp_path / "gcp_list.txt"
    write_gcps(path, scene, shift={"g6": (3.0, 0.0, 0.0)}, misclick=("g2", 1, (40.0, 0.0)),
               extra=["{:.4f} {:.4f} {:.4f} 500 300 NOT_IN_MODEL.JPG g5".format(*GCPS["g5"])])
    gcps = read_gcp_file(path)
    assert gcps.crs_name == "EPSG:32632" and list(gcps.points) == list(GCPS)
    points = triangulate_gcps(scene.rec, gcps, max_reprojection_px=4.0, seed=0)
    by = {p.name: p for p in points}
    assert all(p.triangulated for p in points), [p.reason for p in points]
    assert min(p.used for p in points) >= 10, [(p.name, p.used) for p in points]
    print("\nobservations used per GCP:", {p.name: p.used for p in points})
    # the mis-clicked observation is dropped, the others kept
    misclicked = project(scene, GCPS["g2"])[1][0]
    assert by["g2"].dropped == [misclicked] and misclicked not in by["g2"].images_used
    assert all(not p.dropped for n, p in by.items() if n != "g2")
    # the observation of an image not in the model is counted, not fatal
    assert by["g5"].unknown == ["NOT_IN_MODEL.JPG"] and by["g5"].observations == by["g5"].used + 1
    assert all(p.reprojection_px < 3 * NOISE_PX for p in points)

    offset = local_offset(np.array([p.target for p in points]))
    np.testing.assert_array_equal(offset, [600100.0, 5762300.0, 0.0])
    fit = fit_gcps(points, offset, accuracy_m=0.5, seed=0)
    # the outlier GCP (3 m off) is flagged and does not spoil the fit
    assert fit.inliers == {n: n != "g6" for n in GCPS}
    assert 2.5 < fit.residuals_m["g6"] < 3.5 and fit.residuals_xy_m["g6"] > 2.5
    at_gcps, everywhere = position_errors(fit)
    rot = rotation_error_deg(fit.R)
    print(f"\nGCP fit (outlier + misclick): max error {at_gcps * 100:.2f} cm at the GCPs, "
          f"{everywhere * 100:.2f} cm over the scene (GSD {GSD * 100:.0f} cm), rotation {rot:.4f} deg, "
          f"scale {fit.scale * MODEL_SCALE:.6f} of true, rms {fit.rms_m * 100:.2f} cm, "
          f"loo rms {fit.loo_rms_m * 100:.2f} cm")
    assert at_gcps < 2 * GSD and everywhere < 2 * GSD
    assert rot < 0.05
    assert abs(fit.scale * MODEL_SCALE - 1) < 1e-3
    # residuals and leave-one-out residuals, all present and small for the inliers
    assert fit.rms_m < GSD
    assert all(fit.loo_m[n] is not None and fit.loo_m[n] < 2 * GSD for n in GCPS if n != "g6")
    assert fit.loo_m["g6"] > 2.5 and fit.loo_rms_m < 2 * GSD
    # the same sign convention for z and the 3D distance
    for n in GCPS:
        assert fit.residuals_m[n] == pytest.approx(np.hypot(fit.residuals_xy_m[n], fit.residuals_z_m[n]))

    table = gcp_table(points, fit)
    json.dumps(table)
    row = {r["name"]: r for r in table}
    assert set(row["g2"]) == {"name", "observations", "used", "dropped", "unknown_images", "reprojection_px",
                              "residual_m", "residual_xy_m", "residual_z_m", "loo_m", "inlier", "reason"}
    assert row["g2"]["dropped"] == [misclicked] and row["g2"]["inlier"] is True and row["g2"]["reason"] is None
    assert row["g6"]["inlier"] is False and "outlier" in row["g6"]["reason"]
    # the similarity as a pycolmap Sim3d brings the model into CRS - offset
    rec = pycolmap.Reconstruction(scene.rec)
    apply_similarity(rec, fit.scale, fit.R, fit.t)
    for im in rec.images.values():
        true_centre = scene.crs_rec.images[im.image_id].projection_center()
        assert np.linalg.norm(im.projection_center() + offset - true_centre) < 2 * GSD


def test_fit_is_deterministic_and_exact_without_noise(tmp_path):
    scene = make_scene()
    path = tmp_path / "gcp_list.txt"
    write_gcps(path, scene, noise_px=0.0)
    points = triangulate_gcps(scene.rec, read_gcp_file(path), 4.0)
    # the ODM -> COLMAP half-pixel shift: exact pixels reproject exactly
    assert max(p.reprojection_px for p in points) < 0.01
    fit = fit_gcps(points, local_offset([p.target for p in points]), 0.5)
    at_gcps, everywhere = position_errors(fit)
    assert everywhere < 0.005 and rotation_error_deg(fit.R) < 1e-3
    again = fit_gcps(points, local_offset([p.target for p in points]), 0.5)
    np.testing.assert_array_equal(again.R, fit.R)
    # leave-one-out needs 3 other inliers: none with 3 GCPs, all with 4
    three = fit_gcps(points[:3], fit.offset, 0.5)
    assert set(three.loo_m.values()) == {None} and three.loo_rms_m is None
    four = fit_gcps(points[:4], fit.offset, 0.5)
    assert all(v is not None and v < 0.01 for v in four.loo_m.values())


def test_gcps_that_cannot_be_triangulated_or_fitted(tmp_path):
    scene = make_scene()
    X = GCPS["g4"]
    obs = project(scene, X)
    path = tmp_path / "gcp_list.txt"
    lines = ["WGS84 UTM 32N",
             # g_one: a single observation
             f"{X[0]} {X[1]} {X[2]} {obs[0][1][0] - 0.5} {obs[0][1][1] - 0.5} {obs[0][0]} g_one"]
    # g_bad: two observations that disagree by 40 px
    for k, (image, xy) in enumerate(obs[:2]):
        lines.append(f"{X[0]} {X[1]} {X[2] + 1} {xy[0] - 0.5 + 40 * k} {xy[1] - 0.5} {image} g_bad")
    # three good GCPs on one line
    for name, d in (("a", (-10.0, -10.0, 0.0)), ("b", (0.0, 0.0, 0.0)), ("c", (10.0, 10.0, 0.0))):
        G = SITE + np.array(d)
        for image, xy in project(scene, G):
            lines.append(f"{G[0]} {G[1]} {G[2]} {xy[0] - 0.5} {xy[1] - 0.5} {image} {name}")
    path.write_text("\n".join(lines) + "\n")
    points = triangulate_gcps(scene.rec, read_gcp_file(path), 4.0)
    by = {p.name: p for p in points}
    assert not by["g_one"].triangulated and "1 usable observation" in by["g_one"].reason
    assert not by["g_bad"].triangulated and "dropped" in by["g_bad"].reason and len(by["g_bad"].dropped) == 1
    assert all(by[n].triangulated for n in "abc")
    with pytest.raises(GcpError, match="on one line") as err:
        fit_gcps(points, local_offset([p.target for p in points]), 0.5)
    assert str(path) in str(err.value) and "usable: a, b, c" in str(err.value) and "g_one" in str(err.value)
    assert isinstance(err.value, ReconstructError)
    with pytest.raises(GcpError, match="only 2 of 5 GCPs"):
        fit_gcps([by["a"], by["b"], by["g_one"], by["g_bad"], GcpPoint(name="z", target=SITE)],
                 SITE, 0.5, source=path)

    # two cameras 1 m apart, 60 m up: the rays meet at ~1 degree
    close = make_scene(np.array([[0.0, 0.0], [1.0, 0.0]]), obliques=0)
    path2 = tmp_path / "close.txt"
    write_gcps(path2, close, noise_px=0.0)
    p = triangulate_gcps(close.rec, read_gcp_file(path2), 4.0)[4]
    assert not p.triangulated and "angle" in p.reason and p.angle_deg < 2.0


# --- the file -----------------------------------------------------------------------------


def test_find_gcp_file(tmp_path):
    images = tmp_path / "project" / "images"
    images.mkdir(parents=True)
    assert find_gcp_file(images) is None
    (tmp_path / "project" / "gcp_list.txt").write_text("EPSG:32632\n")
    assert find_gcp_file(images) == tmp_path / "project" / "gcp_list.txt"
    (images / "gcp_list.txt").write_text("EPSG:32632\n")
    assert find_gcp_file(images) == images / "gcp_list.txt"


def test_headers_and_unnamed_gcps(tmp_path):
    path = tmp_path / "gcp_list.txt"
    path.write_text("\n# a comment\nWGS84 UTM 32N   # the CRS\n"
                    "600100 5762300 10 100 200 A.JPG\n"
                    "600200 5762300 11 110 210 A.JPG  # no name\n"
                    "\n"
                    "600100 5762300 10 120 220 B.JPG\n"
                    "600300 5762300 12 130 230 B.JPG gcp1 extra columns ignored\n")
    g = read_gcp_file(path)
    assert g.crs_name == "EPSG:32632" and g.crs.to_epsg() == 32632
    # unnamed GCPs grouped by coordinates; "gcp1" is taken by a named GCP
    assert list(g.points) == ["gcp2", "gcp3", "gcp1"]
    np.testing.assert_array_equal(g.points["gcp2"], [600100, 5762300, 10])
    assert [(n, i) for n, i, _ in g.observations] == [("gcp2", "A.JPG"), ("gcp3", "A.JPG"), ("gcp2", "B.JPG"),
                                                       ("gcp1", "B.JPG")]
    np.testing.assert_array_equal(g.observations[2][2], [120, 220])
    assert g.lines == {"gcp2": 4, "gcp3": 5, "gcp1": 8}

    path.write_text("WGS84 UTM 33S\n1 2 3 4 5 A.JPG\n")
    assert read_gcp_file(path).crs_name == "EPSG:32733"
    path.write_text("+proj=utm +zone=31 +ellps=GRS80 +towgs84=0,0,0,0,0,0,0 +units=m +no_defs\n1 2 3 4 5 A.JPG\n")
    g = read_gcp_file(path)
    assert g.crs.is_projected and g.crs_name.startswith(("EPSG:", "+proj=utm"))
    path.write_text("+proj=tmerc +lat_0=0 +lon_0=9 +k=0.9996 +x_0=500000 +y_0=0 +datum=WGS84 +units=m\n"
                    "1 2 3 4 5 A.JPG g\n")
    assert read_gcp_file(path).crs.is_projected


@pytest.mark.parametrize("text, line, match", [
    ("", 1, "empty"),
    ("\n# only a comment\n\n", 1, "empty"),
    ("EPSG:4326\n1 2 3 4 5 A.JPG\n", 1, "not a projected CRS"),
    ("not a crs at all\n1 2 3 4 5 A.JPG\n", 1, "the first line must be the CRS"),
    ("EPSG:32632\n\n# nothing\n", 1, "no GCP observations"),
    ("EPSG:32632\n1 2 3 4 5 A.JPG\n1 2 3 4 A.JPG\n", 3, "5 columns"),
    ("EPSG:32632\n1 2 3 4 5 A.JPG\n1 2 x3 4 5 A.JPG g\n", 3, "'x3' is not a number"),
    ("EPSG:32632\n1 2 nan 4 5 A.JPG g\n", 2, "'nan' is not a finite number"),
    ("EPSG:32632\n1 2 3 inf 5 A.JPG g\n", 2, "'inf' is not a finite number"),
    ("EPSG:32632\n1 2 3 4 5 A.JPG g\n\n1 2 3.5 4 5 B.JPG g\n", 4, "'g' has coordinates .* at line 2"),
    ("EPSG:32632\n1 2 3 4 5 A.JPG g\n1 2 3 7 8 A.JPG g\n", 3, "observed twice in A.JPG"),
])
def test_parser_errors_name_file_and_line(tmp_path, text, line, match):
    path = tmp_path / "gcp_list.txt"
    path.write_text(text)
    with pytest.raises(GcpError, match=match) as err:
        read_gcp_file(path)
    assert str(err.value).startswith(f"{path}:{line}: ")


def test_missing_file(tmp_path):
    with pytest.raises(ReconstructError, match="not found"):
        read_gcp_file(tmp_path / "nope.txt")
