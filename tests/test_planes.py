"""Plane models of face regions (rooftops.core.planes)."""

import numpy as np
import pytest

from rooftops.core.planes import weighted_median


def _by_sorting(values, weights, label, k):
    """The weighted median by its definition: each label's values in ascending order,
    the first where the running weight reaches half the label's weight."""
    out = np.zeros(k)
    for i in range(k):
        v, w = values[label == i], weights[label == i]
        if len(v):
            o = np.argsort(v, kind="stable")
            run = np.cumsum(w[o])
            out[i] = v[o][min(np.searchsorted(run, 0.5 * run[-1]), len(v) - 1)]
    return out


CASES = {
    "normal values": lambda rng, m: rng.normal(size=m),
    "few distinct values (ties)": lambda rng, m: rng.integers(0, 5, size=m).astype(float),
    "a heavy tail": lambda rng, m: rng.standard_cauchy(size=m) ** 2,
    "one level and outliers": lambda rng, m: np.where(rng.random(m) < 0.95, 3.25, rng.normal(size=m) * 1e6),
    "infinities (excluded faces)": lambda rng, m: np.where(rng.random(m) < 0.3, np.inf, rng.normal(size=m)),
}


@pytest.mark.parametrize("name", sorted(CASES))
@pytest.mark.parametrize("m", [1, 7, 40, 3000, 60000])
def test_weighted_median_is_the_sorted_definition(name, m):
    rng = np.random.default_rng(m)
    values = CASES[name](rng, m)
    weights = rng.random(m) * (rng.random(m) < 0.8)  # a fifth weigh nothing
    label = rng.integers(0, 6, size=m)
    np.testing.assert_array_equal(weighted_median(values, weights, label, 7),
                                  _by_sorting(values, weights, label, 7))


def test_weighted_median_of_weightless_and_empty_labels():
    values = np.array([4.0, 2.0, 9.0, 1.0])
    label = np.array([0, 0, 0, 2])
    # no weight: the smallest value; no faces: 0
    np.testing.assert_array_equal(weighted_median(values, np.zeros(4), label, 3), [2.0, 0.0, 1.0])
    # the weight decides, not the count: 9 holds more than half
    np.testing.assert_array_equal(weighted_median(values, np.array([1.0, 1.0, 3.0, 1.0]), label, 3), [9.0, 0.0, 1.0])


def test_weighted_median_refuses_bad_labels_and_nans():
    with pytest.raises(ValueError, match="labels must lie in 0..1"):
        weighted_median(np.ones(3), np.ones(3), np.array([0, 1, 2]), 2)
    with pytest.raises(ValueError, match="NaN"):
        weighted_median(np.array([1.0, np.nan]), np.ones(2), np.zeros(2, int), 1)


def test_weighted_median_mask_is_inf_and_no_weight_off_the_mask():
    rng = np.random.default_rng(3)
    m = 5000
    values, weights, label = rng.normal(size=m), rng.random(m), rng.integers(0, 9, size=m)
    mask = rng.random(m) < 0.4
    mask[label == 4] = False  # a label with faces, none on the mask: +inf
    label[label == 7] = 8  # an empty label: 0
    got = weighted_median(values, weights, label, 9, mask=mask)
    np.testing.assert_array_equal(got, weighted_median(np.where(mask, values, np.inf), weights * mask, label, 9))
    assert got[4] == np.inf and got[7] == 0.0
    values[~mask] = np.nan  # values off the mask are never read
    np.testing.assert_array_equal(weighted_median(values, weights, label, 9, mask=mask), got)


def _at_threads(k, fn):
    """fn() with numba's parallel kernels on k threads."""
    import numba

    before = numba.get_num_threads()
    numba.set_num_threads(k)
    try:
        return fn()
    finally:
        numba.set_num_threads(before)


def test_per_region_sums_in_parallel_runs_are_the_same_floats_at_any_thread_count():
    import numba

    from rooftops.core.planes import Moments, area_normal_sums

    rng = np.random.default_rng(5)
    m, k = 200_000, 40
    label = rng.integers(0, k, size=m)
    area, normals = rng.random(m), rng.normal(size=(m, 3))
    vertices, faces = rng.normal(size=(1000, 3)), rng.integers(0, 1000, size=(m, 3))

    def sums():
        mom = Moments.of_faces(vertices, faces, area).reduce(label, k)
        return area_normal_sums(label, k, area, normals), mom.area, mom.first, mom.second

    threads = {t: _at_threads(t, sums) for t in sorted({1, numba.config.NUMBA_NUM_THREADS})}
    for got in threads.values():
        for a, b in zip(got, threads[1]):
            np.testing.assert_array_equal(a, b)
    # and the sums of numpy's bincount, to rounding
    want = np.stack([np.bincount(label, weights=area * normals[:, d], minlength=k) for d in range(3)], axis=1)
    np.testing.assert_allclose(threads[1][0], want, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(threads[1][1], np.bincount(label, weights=area, minlength=k), rtol=1e-12)


def test_curvature_vertex_terms_are_the_same_floats_at_any_thread_count():
    import numba

    from rooftops.core.mesh import Mesh
    from rooftops.segment.s4_curvature import curvature_tensor
    from rooftops.synth.buildings import building_mesh

    b = building_mesh("gable", target_faces=20000, seed=0, noise=0.02)
    mesh = Mesh(vertices=b.vertices, faces=b.faces)
    sharp = np.zeros(len(mesh.topology.edges), dtype=bool)
    sharp[::7] = True
    runs = {t: _at_threads(t, lambda: curvature_tensor(mesh, sharp_edges=sharp))
            for t in sorted({1, numba.config.NUMBA_NUM_THREADS})}
    for c in runs.values():
        for name in ("k_min", "k_max", "normal", "boundary"):
            np.testing.assert_array_equal(getattr(c, name), getattr(runs[1], name))
