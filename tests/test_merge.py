from dataclasses import asdict

import numpy as np

from rooftops.config import MergeConfig
from rooftops.core.planes import Moments, plane_fit
from rooftops.core.mesh import Mesh
from rooftops.core.topology import face_normals, region_boundaries, topology
from rooftops.segment.s7_merge import merge_regions

from .test_grow import grid


def strips(n=30, bend_deg=0.0):
    """A grid folded along x = n/2 by ``bend_deg``, cut into vertical strips of regions."""
    v, f, _ = grid(n)
    x = v[:, 0] - n / 2
    t = np.radians(bend_deg)
    v[:, 0] = np.where(x > 0, n / 2 + x * np.cos(t), v[:, 0])
    v[:, 2] = np.where(x > 0, x * np.sin(t), 0.0)
    centre_x = v[f].mean(axis=1)[:, 0]
    label = np.minimum((centre_x // 5).astype(int), n // 5 - 1)
    return v, f, label


def run(v, f, label, value=None, scale=1.0, **cfg):
    r = label.max() + 1
    value = np.zeros((r, 2)) if value is None else value
    boundary = np.zeros((len(v), 2))
    return merge_regions(Mesh(v, f, scale=scale), label, value, boundary_curvature=boundary, **asdict(MergeConfig(**cfg)))


def test_equal_curvature_regions_merge_into_one():
    v, f, label = strips()
    out = run(v, f, label, rectify_iterations=0)
    assert out.label.max() == 0


def test_target_region_count_stops_merging():
    v, f, label = strips()
    value = np.arange(6, dtype=float)[:, None].repeat(2, axis=1)  # every pair has a cost
    out = run(v, f, label, value, threshold=1e9, target_regions=3, rectify_iterations=0, min_region_faces=0, min_width_factor=0)
    assert out.label.max() + 1 == 3


def test_threshold_stops_merging():
    v, f, label = strips()
    value = np.arange(6, dtype=float)[:, None].repeat(2, axis=1) * 10
    out = run(v, f, label, value, threshold=0.01, rectify_iterations=0, min_region_faces=0, min_width_factor=0)
    assert out.label.max() + 1 == 6


def test_planarity_guard_keeps_two_planes_apart():
    v, f, label = strips(bend_deg=30)
    guarded = run(v, f, label, guard=True)
    free = run(v, f, label, guard=False)
    assert guarded.label.max() + 1 == 2 and free.label.max() == 0
    centre_x = v[f].mean(axis=1)[:, 0]
    left = centre_x < 14.5
    assert len(np.unique(guarded.label[left])) == 1 and len(np.unique(guarded.label[~left & (centre_x > 15.5)])) == 1


def test_boundaries_and_perimeters():
    v, f, label = strips()
    topo = topology(f)
    lengths = np.linalg.norm(v[topo.edges[:, 1]] - v[topo.edges[:, 0]], axis=1)
    i, j, length, vsum, vcount, perimeter = region_boundaries(label, topo, np.ones((len(v), 1)), lengths)
    assert list(zip(i.tolist(), j.tolist())) == [(0, 1), (1, 2), (2, 3), (3, 4), (4, 5)]
    assert np.allclose(length, 29.0)  # a straight cut across the 29-unit grid
    assert np.allclose(vsum[:, 0] / vcount, 1.0)
    assert np.isclose(perimeter[0], 2 * 5 + 2 * 29)


def test_plane_fit_from_moments_is_exact():
    v, f, label = strips(bend_deg=30)
    normals, areas = face_normals(v, f)
    m = Moments.of_faces(v, f, areas).reduce(label, label.max() + 1)
    n, mu, rms = plane_fit(m.area, m.first, m.second)
    assert np.allclose(rms[:2], 0, atol=1e-7)
    assert np.allclose(np.abs(n[-1]), np.abs(normals[label == 5][0]), atol=1e-9)


def test_rectification_stops_when_its_passes_repeat(monkeypatch):
    """A few border faces on a tie between two planes flip with every pass; the passes
    then only repeat those two states.  On a gable at 1 % noise the merging used to run
    every rectification to its 24-pass limit (13 robust plane fits, half the merging's
    time); it stops at the repeat (5 fits) with the same roof planes."""
    import rooftops.segment.s7_merge as s7
    from rooftops.segment.pipeline import segment_mesh
    from rooftops.synth.buildings import building_mesh

    fits = []
    fit = s7.robust_planes
    monkeypatch.setattr(s7, "robust_planes", lambda *a, **k: fits.append(1) or fit(*a, **k))
    b = building_mesh("gable", target_faces=40000, seed=0, noise=0.01)
    seg = segment_mesh(b.vertices, b.faces)
    assert len(fits) <= 8
    assert int(seg.roof_plane.max()) + 1 == b.n_planes


def test_normal_error_of_a_plane_fit():
    """atan(sigma / sqrt(N lambda_1)): more faces, a wider patch or less noise determine a plane better."""
    from rooftops.core.planes import normal_error_deg

    v, f, _ = grid(11)  # a 10 x 10 m square of 200 faces
    _, areas = face_normals(v, f)
    m = Moments.of_faces(v, f, areas).reduce(np.zeros(len(f), dtype=int), 1)
    error = normal_error_deg(m.area, m.first, m.second, len(f), 0.1)
    assert np.isclose(error[0], np.degrees(np.arctan(0.1 / np.sqrt(200 * 100 / 12))), rtol=0.02)
    strip = np.flatnonzero(v[f].mean(axis=1)[:, 1] < 1)  # the 1 m wide strip along one side: 20 faces
    ms = Moments.of_faces(v, f[strip], areas[strip]).reduce(np.zeros(len(strip), dtype=int), 1)
    assert normal_error_deg(ms.area, ms.first, ms.second, len(strip), 0.1)[0] > 3 * error[0]
    assert normal_error_deg(m.area, m.first, m.second, len(f), 0.3)[0] > 2.9 * error[0]


def test_a_small_well_determined_plane_is_not_merged_away():
    """18 faces tilted 20° on a 30 x 30 m plane (a 9.6 m² dormer slope of a coarse, uneven mesh
    whose median edge is half the patch's: scale 0.5 m): the clean-up of regions under
    ``min_region_faces`` keeps it, as a plane its faces determine to better than 1°."""
    v, f, _ = grid(30)
    in_patch = (v[:, 0] >= 12) & (v[:, 0] <= 15) & (v[:, 1] >= 12) & (v[:, 1] <= 15)
    v[in_patch, 2] = np.tan(np.radians(20)) * (v[in_patch, 0] - 12)
    centre = v[f].mean(axis=1)
    label = ((centre[:, 0] > 12) & (centre[:, 0] < 15) & (centre[:, 1] > 12) & (centre[:, 1] < 15)).astype(int)
    assert label.sum() == 18
    kept = run(v, f, label, scale=0.5, rectify_iterations=0, split_sigmas=0)
    assert kept.label.max() == 1 and np.array_equal(kept.label == kept.label[label == 1][0], label == 1)
    by_count = run(v, f, label, scale=0.5, rectify_iterations=0, split_sigmas=0, small_plane_normal_error_deg=0)
    assert by_count.label.max() == 0


def _tent(pitch_deg=35.0):
    """A 30 x 30 m plane (scale 0.5 m, as a coarse mesh) with a small tent on it, its ridge
    along y at x = 14: a west and an east slope of 12 faces each (7.3 m², 2.4 m wide), and
    one face of the plane at the west slope's foot labelled with it (as growing leaves a
    face of a dormer's surroundings in its slope)."""
    v, f, _ = grid(30)
    inside = (v[:, 0] >= 12) & (v[:, 0] <= 16) & (v[:, 1] >= 12) & (v[:, 1] <= 15)
    v[inside, 2] = np.tan(np.radians(pitch_deg)) * (2.0 - np.abs(v[inside, 0] - 14.0))
    c = v[f].mean(axis=1)
    on = (c[:, 1] > 12) & (c[:, 1] < 15)
    label = np.where(on & (c[:, 0] > 12) & (c[:, 0] < 14), 1, np.where(on & (c[:, 0] > 14) & (c[:, 0] < 16), 2, 0))
    assert (label == 1).sum() == 12 and (label == 2).sum() == 12
    foreign = np.flatnonzero((c[:, 0] > 11) & (c[:, 0] < 12) & (c[:, 1] > 12) & (c[:, 1] < 13))[0]
    label[foreign] = 1
    return v, f, label


def test_small_well_determined_planes_are_guarded():
    """Two slopes of 12-13 faces 70° apart: the guard used to pass every merge of regions under
    ``guard_min_faces`` faces, so the slopes merged and the clean-up then joined them to the
    plane (a coarse mesh's dormer lost).  Well-determined on their robust planes (the foreign
    face is no inlier), they are trusted: the guard keeps them apart, and the clean-up keeps
    them."""
    v, f, label = _tent()
    out = run(v, f, label, scale=0.5, rectify_iterations=0, split_sigmas=0)
    assert out.label.max() + 1 == 3
    slopes = [np.unique(out.label[label == k]) for k in (1, 2)]
    assert all(len(s) == 1 for s in slopes) and slopes[0][0] != slopes[1][0]
    by_count = run(v, f, label, scale=0.5, rectify_iterations=0, split_sigmas=0, small_plane_normal_error_deg=0)
    assert by_count.label.max() == 0


def test_a_chamfer_between_two_planes_is_no_small_plane():
    """A patch of faces along a crease whose plane lies between the two planes beside it (the
    bent faces of a noisy mesh's crease) is joined to a neighbour, however well it fits a
    plane: a fold of 40° whose 2 m wide crease is tilted 20°, 16 of its faces a region, on a
    mesh of 0.9 m edges (its mean width 2 A / P, 1.4 m, under the 1.8 m of 2 edges; its width,
    2.1 m, over them)."""
    v, f, _ = grid(30)
    x = v[:, 0] - 15.0
    v[:, 2] = np.tan(np.radians(20)) * np.clip(x, 0.0, 2.0) + np.tan(np.radians(40)) * np.maximum(x - 2.0, 0.0)
    c = v[f].mean(axis=1)
    cx = c[:, 0] - 15.0
    label = np.where(cx > 2, 2, 0)
    label[(cx > 0) & (cx < 2) & (c[:, 1] > 10) & (c[:, 1] < 14)] = 1
    assert (label == 1).sum() == 16
    out = run(v, f, label, scale=0.9, rectify_iterations=0, split_sigmas=0)
    assert out.label.max() + 1 == 2


def test_plane_width_is_the_width_of_a_rectangle():
    """sqrt(12 lambda_1): a 10 x 10 m square is 10 m wide, its 1 m strip 1 m, whatever the length."""
    from rooftops.core.planes import plane_width

    v, f, _ = grid(11)
    _, areas = face_normals(v, f)
    m = Moments.of_faces(v, f, areas).reduce(np.zeros(len(f), dtype=int), 1)
    assert np.isclose(plane_width(m.area, m.first, m.second)[0], 10.0)
    strip = np.flatnonzero(v[f].mean(axis=1)[:, 1] < 1)
    ms = Moments.of_faces(v, f[strip], areas[strip]).reduce(np.zeros(len(strip), dtype=int), 1)
    assert np.isclose(plane_width(ms.area, ms.first, ms.second)[0], 1.0)


def test_a_region_of_two_shallow_planes_is_parted_on_its_crease():
    """Two slopes 6° apart (a ridge at 3° each way) in one region of a coarse (40 cm) mesh
    with 2 cm noise, beside three flat regions: the bent region's RMS stands out from the
    noise, and it is parted on the ridge; the flat regions stay whole."""
    from rooftops.segment.s7_merge import split_bent

    v, f, rng = grid(n=60)
    v = v * 0.4
    c = v[f].mean(axis=1)
    left = c[:, 0] < 12.0
    slope = np.tan(np.radians(3.0))
    v[:, 2] = np.where(v[:, 0] <= 12.0, slope * (6.0 - np.abs(v[:, 0] - 6.0)), 0.0)  # eaves at the flat's height
    v[:, 2] += rng.normal(scale=0.02, size=len(v))
    label = np.where(left, 0, 1 + np.minimum((c[:, 1] // 8.0).astype(int), 2))
    mesh = Mesh(v, f)
    value = np.zeros((4, 2))
    normals = mesh.face_normals
    out, out_value = split_bent(label, value, mesh.face_centres, normals, mesh.face_moments,
                                mesh.median_edge_length, MergeConfig())
    assert out.max() == 4 and len(out_value) == 5
    for k in (1, 2, 3):
        assert np.array_equal(out == k, label == k)
    # the two parts are the two slopes, but for a band of faces along the ridge that the
    # boundary rectification after it settles
    east = c[:, 0] > 6.0
    for part in (0, 4):
        side = east[out == part]
        assert max(side.mean(), 1 - side.mean()) > 0.9
    # one plane (a flat region with the same noise) is not parted
    flat = np.where(left, 0, label)
    v2 = v.copy()
    v2[:, 2] = rng.normal(scale=0.02, size=len(v))
    m2 = Mesh(v2, f)
    out2, _ = split_bent(flat, value, m2.face_centres, m2.face_normals, m2.face_moments, m2.median_edge_length,
                         MergeConfig())
    assert np.array_equal(out2, flat)


def _plain_greedy(v, f, label, value, boundary, small_area, threshold):
    """ALGORITHM.md §5 merging from scratch: every weight recomputed from the face labels
    after every merge (region values area-weighted), the cheapest pair merged into the
    smaller label, until the cheapest exceeds ``threshold``."""
    topo, areas = topology(f), face_normals(v, f)[1]
    lengths = np.linalg.norm(v[topo.edges[:, 1]] - v[topo.edges[:, 0]], axis=1)
    label, orig = label.copy(), label.copy()
    while True:
        ids, lab = np.unique(label, return_inverse=True)
        area = np.bincount(lab, weights=areas)
        val = np.stack([np.bincount(lab, weights=areas * value[orig, d]) for d in range(2)], axis=1) / area[:, None]
        i, j, length, vsum, vcount, per = region_boundaries(lab, topo, boundary, lengths)
        c = vsum / vcount[:, None]
        dc = np.linalg.norm(val[i] - c, axis=1) + np.linalg.norm(val[j] - c, axis=1)
        d = dc * (1 - length / (2 * np.minimum(per[i], per[j]))) * np.minimum(1, np.minimum(area[i], area[j]) / small_area)
        best = np.argmin(d) if len(d) else None
        if best is None or d[best] > threshold:
            return lab
        label[label == ids[j[best]]] = ids[i[best]]


def test_the_heap_merges_as_the_plain_greedy_rule_does():
    # 100 regions of random curvature on a grid, random boundary curvature: the heap's
    # lazily refreshed per-region keys must give the very partition of the plain rule
    v, f, rng = grid(41, seed=3)
    centre = v[f].mean(axis=1)
    label = (centre[:, 0] // 4).astype(int) * 10 + (centre[:, 1] // 4).astype(int)
    label = np.unique(label, return_inverse=True)[1]
    value = rng.random((label.max() + 1, 2))
    boundary = rng.random((len(v), 2))
    cfg = dict(threshold=0.38, small_area=20.0, guard=False, rectify_iterations=0, min_region_faces=1, min_width_factor=0)
    out = merge_regions(Mesh(v, f, scale=1.0), label, value, boundary_curvature=boundary,
                        **asdict(MergeConfig(**cfg)))
    plain = _plain_greedy(v, f, label, value, boundary, 20.0, 0.38)
    assert 10 < out.label.max() + 1 < 60, out.label.max() + 1  # many merges, not all
    # the same partition (labels may be numbered differently)
    pairs = np.unique(np.c_[out.label, plain], axis=0)
    assert len(pairs) == out.label.max() + 1 == plain.max() + 1
