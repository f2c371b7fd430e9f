"""The roof rules where they matter: real LoD2 buildings (../shared/data, 3 cm vertex noise,
meshed by ``rooftops truth``) and a stepped flat roof.

Each real building here lost a roof plane to one of the rules as they were before
issue 14 (measured with ``benchmarks/real_roofs.py`` on the commit before it):

- 3D BAG 0503100000012869, a 7 m² shed roof whose segment keeps a strip of wall faces
  along its border: the mean-normal spread rule refused it; the median rule keeps it;
- 3D BAG 0503100000033931 and 0503100000033933, single small roofs dropped the same way;
- 3D BAG 0503100000028341: its 11 m² and 25 m² planes were taken into wall segments;
  robust plane models in the boundary rectification give the 11 m² one back (the 25 m²
  flat roof is still mostly in a wall segment, which then passes as a steep roof: a
  known gap, see the README).
"""

from pathlib import Path

import numpy as np
import pytest

from rooftops.config import EvaluateConfig
from rooftops.core.topology import face_normals
from rooftops.evaluate.metrics import plane_scores
from rooftops.segment.pipeline import segment_mesh
from rooftops.synth.polymesh import Polygon, mesh_polygons

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
BAG = DATA / "3dbag" / "3dbag_v210908_tile901_trimmed.city.jsonl"
NOISE = 0.03


def _scores(vertices, faces, plane, seed=0):
    rng = np.random.default_rng(seed)
    seg = segment_mesh(vertices + rng.normal(scale=NOISE, size=vertices.shape), faces)
    _, area = face_normals(vertices, faces)
    ev = EvaluateConfig()
    return seg, plane_scores(plane, seg.roof_plane, area, overlap=ev.overlap, relation=ev.relation,
                             large_plane_area=ev.large_plane_area)


@pytest.fixture(scope="module")
def bag():
    if not DATA.exists():
        pytest.skip("../shared/data not present")
    from rooftops.synth.citymodel import read_city_buildings

    return {b.name.rsplit(".", 1)[-1]: b for path in sorted((DATA / "3dbag").glob("*.city.json*"))
            for b in read_city_buildings(path)}


@pytest.mark.parametrize("name", ["0503100000012869", "0503100000033931", "0503100000033933"])
def test_small_real_roofs_are_found(bag, name):
    from rooftops.synth.citymodel import labelled_mesh

    m = labelled_mesh(bag[name], edge=0.25)
    seg, s = _scores(m.vertices, m.faces, m.plane)
    assert s["n_truth"] == 1 and s["tp"] == 1 and s["n_pred"] == 1
    assert all(bool(ok[seg.segment[m.plane == 0]].mean() > 0.5) for ok in seg.roofs.rules.values())


def test_planes_next_to_walls_are_won_back(bag):
    from rooftops.synth.citymodel import labelled_mesh

    m = labelled_mesh(bag["0503100000028341"], edge=0.25)
    _, s = _scores(m.vertices, m.faces, m.plane)
    assert s["n_truth"] == 5 and s["tp"] >= 4  # 3 before issue 14


def test_the_halves_of_a_noisy_small_plane_are_joined(bag):
    """3D BAG 0503100000031927 at 25 cm edges: a 7.4 m² dormer slope grows as two segments of
    22 and 26 faces whose fits are 9.5° apart, more than ``roof.join_angle_deg`` (4°) but
    within three standard errors of their normals at 3 cm noise.  They are one plane (before:
    a spurious 3.6 m² plane, which a width rule on mesh edges dropped by luck, 0.49 m wide).
    The merging's guard now joins them already (both halves are well-determined small
    planes, ``merge.small_plane_normal_error_deg``, 9.5° apart: within its 12°); with the
    halves left to the roof rules, as before, the join rule joins them.  Since the patch
    normals of faces that contradict their patch are mended (``rooftops.segment.s2_denoise``),
    the slope no longer ends up in halves that need either: it is one plane with both off."""
    from rooftops.config import load_config
    from rooftops.synth.citymodel import labelled_mesh

    m = labelled_mesh(bag["0503100000031927"], edge=0.25)
    seg, s = _scores(m.vertices, m.faces, m.plane)
    assert s["n_truth"] == 5 and s["tp"] == 5 and s["n_pred"] == 5

    def planes(*overrides):
        rng = np.random.default_rng(0)
        noisy = m.vertices + rng.normal(scale=NOISE, size=m.vertices.shape)
        return len(segment_mesh(noisy, m.faces, load_config(overrides=list(overrides))).roofs.planes)

    assert planes("roof.join_error_sigmas=0") == 5  # joined in the merging
    assert planes("merge.small_plane_normal_error_deg=0") == 5  # joined by the roof rule
    # without the normals' errors in either (the halves stayed apart before the mended normals)
    assert planes("merge.small_plane_normal_error_deg=0", "roof.join_error_sigmas=0") == 5


def test_a_large_low_roof_is_no_vehicle():
    """Fürth DEBY_LOD2_2870516: a 20.7 m² flat annex roof 1.45 m above the ground.  The
    height rule (2 m: cars) refused it; candidates of ``roof.vehicle_max_area`` (15 m²) and
    more need only stand ``roof.ground_max_height`` clear of the ground."""
    if not DATA.exists():
        pytest.skip("../shared/data not present")
    from rooftops.synth.citymodel import labelled_mesh, read_city_buildings

    b = next(b for b in read_city_buildings(DATA / "citygml" / "fuerth_lod2_111_buildings.gml")
             if b.name.endswith("2870516"))
    m = labelled_mesh(b, edge=0.25)
    seg, s = _scores(m.vertices, m.faces, m.plane)
    _, area = face_normals(m.vertices, m.faces)
    low = min(range(s["n_truth"]), key=lambda p: m.vertices[m.faces[m.plane == p]][..., 2].mean())
    assert area[m.plane == low].sum() == pytest.approx(20.7, abs=0.2)
    assert s["n_truth"] == 2 and s["tp"] == 2 and s["n_pred"] == 2
    # the 2 m rule alone refuses it
    from rooftops.config import load_config

    cfg = load_config(overrides=["roof.vehicle_max_area=1e9"])
    rng = np.random.default_rng(0)
    seg2 = segment_mesh(m.vertices + rng.normal(scale=NOISE, size=m.vertices.shape), m.faces, cfg)
    assert len(seg2.roofs.planes) == 1


def _box(x0, x1, y0, y1, z, wall_sides):
    """The roof (plane id) and the walls of an axis-aligned box part of height z."""
    roof = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], float)
    walls = []
    for side in wall_sides:
        a, b, n = {"s": ((x0, y0), (x1, y0), (0, -1, 0)), "e": ((x1, y0), (x1, y1), (1, 0, 0)),
                   "n": ((x1, y1), (x0, y1), (0, 1, 0)), "w": ((x0, y1), (x0, y0), (-1, 0, 0))}[side]
        walls.append(Polygon(np.array([[*a, 0], [*b, 0], [*b, z], [*a, z]], float), "wall", np.array(n, float), -1, []))
    return roof, walls


@pytest.mark.parametrize("step", [0.4, 0.0])
def test_a_step_between_parallel_roofs_is_a_boundary(step):
    """Two flat roofs side by side, 0.4 m apart in height: two planes (one when level)."""
    up = np.array([0.0, 0.0, 1.0])
    low, walls_a = _box(0.0, 10.0, 0.0, 10.0, 6.0, "snw")
    high, walls_b = _box(10.0, 20.0, 0.0, 10.0, 6.0 + step, "sen")
    polys = [Polygon(low, "roof", up, 0, []), Polygon(high, "roof", up, 1 if step else 0, []), *walls_a, *walls_b]
    if step:
        polys.append(Polygon(np.array([[10, 10, 6], [10, 0, 6], [10, 0, 6 + step], [10, 10, 6 + step]], float),
                             "wall", np.array([-1.0, 0, 0]), -1, []))
    polys.append(Polygon(np.array([[0, 0, 0], [0, 10, 0], [20, 10, 0], [20, 0, 0]], float), "ground", -up, -1, []))
    v, f, face_poly = mesh_polygons(polys, 0.5, seed=3, uneven=True, anchor_tolerance=2e-3)
    plane = np.array([p.plane for p in polys])[face_poly]
    _, s = _scores(v, f, plane)
    assert s["n_truth"] == (2 if step else 1)
    assert s["tp"] == s["n_truth"] == s["n_pred"]


@pytest.mark.parametrize("noise", [0.0, 0.02])
def test_a_wall_strip_leaves_the_roof_slope_it_was_merged_into(noise):
    """A 3 m² dormer slope whose segment took in the dormer's 1 m² cheek (the demo's
    Poisson-meshed dormer lost both its slopes to the planarity rule this way):
    the cheek leaves as a segment of its own, the slope keeps its faces."""
    from rooftops.core.mesh import Mesh
    from rooftops.roofs.planes import release_off_plane
    from rooftops.segment.s2_denoise import filter_normals

    t = np.radians(35.0)
    slope = np.array([[0, 0, 3], [2, 0, 3], [2, 1.5 * np.cos(t), 3 + 1.5 * np.sin(t)],
                      [0, 1.5 * np.cos(t), 3 + 1.5 * np.sin(t)]], float)
    cheek = np.array([[2, 0, 3], [2, 0, 2.5], [2, 1.5 * np.cos(t), 2.5], [2, 1.5 * np.cos(t), 3 + 1.5 * np.sin(t)]],
                     float)
    polys = [Polygon(slope, "roof", np.array([0, -np.sin(t), np.cos(t)]), 0, []),
             Polygon(cheek, "wall", np.array([1.0, 0, 0]), -1, [])]
    v, f, face_poly = mesh_polygons(polys, 0.1, seed=1, uneven=True)
    v = v + np.random.default_rng(0).normal(scale=noise, size=v.shape)
    mesh, normals, _ = filter_normals(Mesh(v, f))  # as the pipeline does: denoised, filtered when noisy
    one = np.zeros(len(f), dtype=np.int64)
    out = release_off_plane(mesh, one, normals)
    area = mesh.face_areas
    on_roof = face_poly == 0
    assert np.isin(out, [0, 1]).all()  # the cheek is one new segment, whole
    assert area[on_roof & (out == 0)].sum() >= 0.97 * area[on_roof].sum()
    assert area[~on_roof & (out == 1)].sum() >= 0.8 * area[~on_roof].sum()
    # off: nothing changes
    assert np.array_equal(release_off_plane(mesh, one, angle_deg=0.0), one)


@pytest.mark.parametrize("noise", [0.0, 0.03])
def test_the_walls_of_a_box_leave_its_top_one_segment_per_side(noise):
    """A 4 x 3.6 m box, 1 m tall, whose top took in its four walls (Berlin 223c804e at
    25 cm edges: its 14 m² top held under half of such a segment, which no rule could
    then call a roof): the walls leave, one new segment per side (walls, not one
    crumpled piece), and the top keeps its faces."""
    from rooftops.core.mesh import Mesh
    from rooftops.roofs.planes import release_off_plane
    from rooftops.segment.s2_denoise import filter_normals

    x, y, h = 4.0, 3.6, 1.0
    corners = np.array([[0, 0], [x, 0], [x, y], [0, y]], float)
    polys = [Polygon(np.c_[corners, np.full(4, h)], "roof", np.array([0, 0, 1.0]), 0, [])]
    for i in range(4):
        a, b = corners[i], corners[(i + 1) % 4]
        quad = np.array([[*a, 0], [*b, 0], [*b, h], [*a, h]], float)
        out = np.cross(quad[1] - quad[0], [0, 0, 1.0])
        polys.append(Polygon(quad, "wall", out / np.linalg.norm(out), -1, []))
    v, f, face_poly = mesh_polygons(polys, 0.25, seed=1, uneven=True)
    v = v + np.random.default_rng(0).normal(scale=noise, size=v.shape)
    mesh, normals, _ = filter_normals(Mesh(v, f))
    one = np.zeros(len(f), dtype=np.int64)
    out = release_off_plane(mesh, one, normals)
    area = mesh.face_areas
    top = face_poly == 0
    assert area[top & (out == 0)].sum() >= 0.95 * area[top].sum()
    sides = []
    for i in range(1, 5):
        wall = face_poly == i
        labels, weight = np.unique(out[wall], return_counts=True)
        main = labels[np.argmax(weight)]
        assert main != 0 and area[wall & (out == main)].sum() >= 0.7 * area[wall].sum()
        sides.append(main)
    assert len(set(sides)) == 4


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_a_slope_and_a_wall_of_the_same_size_in_one_segment_come_apart(noise):
    """A 3.1 m² dormer slope (45°) and the 3.4 m² front wall below it in one segment (a
    fresh clone's demo run, dormer house: its second dormer's slope, its walls and a strip
    of the other slope, 1054 faces).  The mean shift from the segment's mean normal, 22°
    from both, settles on the bent faces between them and finds no dominant plane (4 %
    of the area), so nothing was released and both of that dormer's slopes were lost (4 /
    6).  Started again from the largest normal mode, the wall is the dominant plane
    and the slope leaves it, whole."""
    from rooftops.core.mesh import Mesh
    from rooftops.core.planes import robust_planes
    from rooftops.roofs.planes import release_off_plane
    from rooftops.segment.s2_denoise import filter_normals

    w, d, h = 2.2, 1.0, 1.55  # slope: 2.2 m wide, 1 m deep, 1 m rise; wall 2.2 x 1.55 m under its lower edge
    slope = np.array([[0, 0, h], [w, 0, h], [w, d, h + d], [0, d, h + d]], float)
    wall = np.array([[0, 0, 0], [w, 0, 0], [w, 0, h], [0, 0, h]], float)
    polys = [Polygon(slope, "roof", np.array([0, -1.0, 1.0]) / np.sqrt(2), 0, []),
             Polygon(wall, "wall", np.array([0, -1.0, 0]), -1, [])]
    v, f, face_poly = mesh_polygons(polys, 0.12, seed=1, uneven=True)
    v = v + np.random.default_rng(0).normal(scale=noise, size=v.shape)
    mesh, normals, _ = filter_normals(Mesh(v, f))
    one = np.zeros(len(f), dtype=np.int64)
    area = mesh.face_areas
    on_roof = face_poly == 0
    assert 0.85 < area[on_roof].sum() / area[~on_roof].sum() < 1.0
    fits = {start: robust_planes(one, 1, mesh.face_moments, normals, mesh.face_centres, 20.0, floor=0.012, start=start)
            for start in ("mean", "mode")}
    assert fits["mode"][4][0] > 0.45
    if noise == 0:  # on the clean mesh the mean start finds no dominant plane (with noise it may drift to one)
        assert fits["mean"][4][0] < 0.35
    out = release_off_plane(mesh, one, normals)
    assert np.isin(out, [0, 1]).all()
    moved = [area[part & (out == 1)].sum() / area[part].sum() for part in (on_roof, ~on_roof)]
    assert max(moved) >= 0.9 and min(moved) <= 0.1  # one of the two left, whole, the other stayed


@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_a_speckle_far_off_its_segments_plane_leaves_it(noise):
    """A fresh clone's demo run, dormer house: a 3.07 m² dormer slope's segment held 16
    faces (0.06 m², under the release's 4 edge² of a piece) of the main roof 1.2 m off
    its plane; they alone made its RMS distance 15 cm, the planarity rule refused the
    slope and the house had 5 of its 6 planes.  A speckle that near the plane stays
    (it hardly moves it); one beyond the planarity tolerance leaves, however small."""
    from rooftops.core.mesh import Mesh
    from rooftops.roofs.planes import release_off_plane, segment_planes
    from rooftops.segment.s2_denoise import filter_normals

    w, d = 2.2, 1.0  # a 45° slope and, 1.2 m above it, a 0.15 m square of flat roof
    slope = np.array([[0, 0, 0], [w, 0, 0], [w, d, d], [0, d, d]], float)
    patch = np.array([[1.0, 0.4, 1.6], [1.15, 0.4, 1.6], [1.15, 0.55, 1.6], [1.0, 0.55, 1.6]], float)
    polys = [Polygon(slope, "roof", np.array([0, -1.0, 1.0]) / np.sqrt(2), 0, []),
             Polygon(patch, "roof", np.array([0, 0, 1.0]), 1, [])]
    v, f, face_poly = mesh_polygons(polys, 0.12, seed=1, uneven=False)
    v = v + np.random.default_rng(0).normal(scale=noise, size=v.shape)
    mesh, normals, _ = filter_normals(Mesh(v, f))
    one = np.zeros(len(f), dtype=np.int64)
    speck = face_poly == 1
    assert mesh.face_areas[speck].sum() < 4 * mesh.median_edge_length**2  # a speckle by the old rule
    assert segment_planes(mesh, one).rms[0] > 0.05
    planarity = (20.0, 0.25, 0.3)  # the roof defaults: max_rms_sigmas, max_rms_factor, max_rms
    out = release_off_plane(mesh, one, normals, planarity=planarity)
    assert (out[speck] != 0).all() and (out[~speck] == 0).all()
    assert segment_planes(mesh, out).rms[0] < max(3 * noise, 0.01)
    # without the planarity tolerance the speckle is under the release's size and stays
    assert (release_off_plane(mesh, one, normals)[speck] == 0).all()


def test_the_width_rule_measures_the_outline_not_the_zigzag_of_mesh_edges():
    """The same demo run's other dormer failure: a clean 3.1 m² slope (RMS 2 cm), 0.75 m wide
    on the ground, measured 0.48 m by 2A/P on its 10.6 m of mesh edges (their zigzag along
    the segment's border), under the 0.5 m of ``roof.min_width``.  Its outline gives 0.64 m.
    Here: the faces of a finely meshed 35° roof whose centres fall in a 2.4 x 1.1 m
    footprint, a segment with a border as ragged as a merged one."""
    import shapely

    from rooftops.core.mesh import Mesh
    from rooftops.roofs.planes import outline_widths, segment_adjacency, segment_planes

    t = np.tan(np.radians(35.0))
    roof = np.array([[0, 0, 0], [4, 0, 0], [4, 3, 3 * t], [0, 3, 3 * t]], float)
    normal = np.array([0, -t, 1.0]) / np.hypot(t, 1.0)
    v, f, _ = mesh_polygons([Polygon(roof, "roof", normal, 0, [])], 0.14, seed=3, uneven=False)
    mesh = Mesh(v, f)
    c = mesh.face_centres
    inside = (np.abs(c[:, 0] - 2.0) < 1.2) & (np.abs(c[:, 1] - 1.5) < 0.55)
    label = np.where(inside, 0, 1)
    truth = shapely.box(0.8, 0.95, 3.2, 2.05)
    true_width = 2 * truth.area / truth.length  # 0.76 m
    planes, adj = segment_planes(mesh, label), segment_adjacency(mesh, label)
    raw = 2 * planes.area[0] * abs(planes.normal[0, 2]) / adj.perimeter[0]
    scale = mesh.median_edge_length
    measured = outline_widths(mesh, label, np.array([0]), planes, 1.5 * scale, 20 * scale**2)[0]
    assert raw < 0.85 * true_width  # the zigzag of the mesh edges
    assert abs(measured - true_width) < 0.1 * true_width


def test_a_narrow_piece_of_a_wide_plane_is_judged_with_it():
    """A fresh clone's demo run (sixth stop's code), mansard: its 66.6 m² steep (62°) lower slope
    grew as two segments, 22.5 m² and 29.6 m²; the second, ragged, measures 0.39 m wide on its
    outline and failed the width rule, so the plane was found at 34 % of its area and missed.
    A segment that fails the width rule alone takes the width of the plane it joins (0.52 m
    there).  Here: a 62° slope, 10 m long and 1.2 m deep on the ground, as three segments,
    one a strip 0.35 m deep along its top, 4 m long, with a wall below and a ground beside it."""
    from rooftops.core.mesh import Mesh
    from rooftops.roofs.planes import find_roof_planes, outline_widths, segment_planes

    t = np.tan(np.radians(62.0))
    depth, z0 = 1.2, 4.0
    slope = np.array([[0, 0, z0], [10, 0, z0], [10, depth, z0 + depth * t], [0, depth, z0 + depth * t]], float)
    ground = np.array([[-2, -3, 0], [12, -3, 0], [12, -1, 0], [-2, -1, 0]], float)
    wall = np.array([[0, 0, 0], [10, 0, 0], [10, 0, z0], [0, 0, z0]], float)
    normal = np.array([0, -t, 1.0]) / np.hypot(t, 1.0)
    v, f, face_poly = mesh_polygons([Polygon(slope, "roof", normal, 0, []), Polygon(ground, "ground", np.array([0, 0, 1.0]), -1, []),
                                     Polygon(wall, "wall", np.array([0, -1.0, 0]), -1, [])],
                                    0.12, seed=2, uneven=False)
    mesh = Mesh(v, f)
    c = mesh.face_centres
    strip = (face_poly == 0) & (c[:, 0] > 6) & (c[:, 1] > depth - 0.35)
    label = np.select([face_poly == 2, face_poly == 1, strip, (face_poly == 0) & (c[:, 0] > 6)], [4, 3, 2, 1], 0)
    scale = mesh.median_edge_length
    alone = outline_widths(mesh, label, np.array([2]), segment_planes(mesh, label), 1.5 * scale, 20 * scale**2)[0]
    assert alone < 0.5  # the strip alone fails roof.min_width
    r = find_roof_planes(mesh, label)
    assert r.segment_plane[2] >= 0 and len(set(r.segment_plane[:3].tolist())) == 1
    assert len(r.planes) == 1


def test_coarse_meshes_keep_small_flat_roofs_and_shallow_creases(bag):
    """At 40 cm edges (the density issue's coarsest), two losses of the coarse mesh:

    - 3D BAG 0503100000033962: a 7.3 m² flat roof 3 m below the main roof, walls on all
      sides, 25 faces: every corner's best patch lay on a wall, so its border faces took
      the walls' normals and the roof grew into a wall segment;
    - Berlin DEB_LOD2_UUID_02467df1: slopes 5-8° apart (93.6 and 161 m², 39 and 72 m²,
      26 and 52 m²) grew as single regions, one plane each (:func:`split_bent`);
    - Berlin DEB_LOD2_UUID_45dfcefd: two flat roofs of 622 and 893 m², side by side and
      0.40 m apart in height (one edge): their joint fit tilts through both and implied a
      step of 0.20 m, under the join's 0.21 m, and the roof rules joined them; the levels'
      own centroids give 0.40 m (``rooftops.roofs.planes._level_step``).
    """
    from rooftops.synth.citymodel import labelled_mesh, read_city_buildings

    m = labelled_mesh(bag["0503100000033962"], edge=0.4)
    _, s = _scores(m.vertices, m.faces, m.plane)
    assert s["n_truth"] == 2 and s["tp"] == 2
    b = next(b for b in read_city_buildings(DATA / "citygml" / "berlin_lod2_61_buildings.gml")
             if b.name.startswith("DEB_LOD2_UUID_02467df1"))
    m = labelled_mesh(b, edge=0.4)
    _, s = _scores(m.vertices, m.faces, m.plane)
    assert s["n_truth"] == 25 and s["tp"] >= 18  # 15 before
    b = next(b for b in read_city_buildings(DATA / "citygml" / "berlin_lod2_61_buildings.gml")
             if b.name.startswith("DEB_LOD2_UUID_45dfcefd"))
    m = labelled_mesh(b, edge=0.4)
    _, s = _scores(m.vertices, m.faces, m.plane)
    assert s["n_truth"] == 2 and s["tp"] == 2


def test_every_roof_plane_has_its_outline():
    """Berlin DEB_LOD2_UUID_4e3dbf4b5b and 002837e8 at 40 cm: an 82 m² slope whose border
    touches itself, so that ``make_valid`` returned a collection of a MultiPolygon and lines
    that the outline read as no polygon, and a 3.2 m² plane of 8 faces smaller than the
    outline's old part limit (20 median edges²): both had no outline and an area of 0 in
    roofs.json, CityJSON and GeoJSON."""
    from rooftops.synth.citymodel import labelled_mesh, read_city_buildings

    found = {b.name[-10:]: b for b in read_city_buildings(DATA / "citygml" / "berlin_lod2_61_buildings.gml")
             if b.name[-10:] in ("4e3dbf4b5b", "0e002837e8")}
    for name, b in sorted(found.items()):
        m = labelled_mesh(b, edge=0.4)
        seg, _ = _scores(m.vertices, m.faces, m.plane)
        ratio = [p["area"] / p["mesh_area"] for p in seg.roofs.planes]
        assert len(ratio) >= 4 and min(ratio) > 0.5, (name, ratio)
        assert all(p["outline"] for p in seg.roofs.planes)
