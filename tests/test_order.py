"""core.order: the stable order from numpy's quicksort and a compiled pass over its ties."""

import numpy as np
import pytest

from rooftops.core.order import lexsort_rows, stable_argsort


def _cases():
    rng = np.random.default_rng(0)
    yield "distinct", rng.normal(size=50_000)
    yield "short ties", np.round(rng.normal(size=50_000), 2)
    yield "dense long run", np.r_[np.zeros(40_000), rng.normal(size=2_000)]
    yield "sparse long run", np.where(rng.random(200_000) < 0.05, 0.5, rng.normal(size=200_000))
    yield "signed zeros and NaNs", np.r_[np.zeros(5_000), -np.zeros(5_000), np.full(10, np.nan), rng.normal(size=100)]
    yield "inf half", np.where(rng.random(20_000) < 0.5, np.inf, 1.0)
    yield "float32", rng.normal(size=10_000).astype(np.float32).round(1)
    yield "integers", rng.integers(0, 5, 10_000)
    yield "empty", np.zeros(0)
    yield "one", np.ones(1)


@pytest.mark.parametrize("name,values", list(_cases()), ids=[c[0] for c in _cases()])
def test_same_order_as_numpys_stable_sort(name, values):
    rng = np.random.default_rng(1)
    values = values.copy()
    rng.shuffle(values)
    order = stable_argsort(values)
    assert order.dtype == np.int64
    assert np.array_equal(order, np.argsort(values, kind="stable"))


def test_refuses_arrays_of_more_than_one_axis():
    with pytest.raises(ValueError, match=r"\(m,\)"):
        stable_argsort(np.zeros((3, 2)))


def _rows():
    rng = np.random.default_rng(2)
    yield "wide signed", rng.integers(-10**12, 10**12, (20_000, 3))
    yield "extreme", rng.integers(-2**62, 2**62, (2_000, 3))
    yield "few values", rng.integers(0, 5, (20_000, 3))
    yield "dense first column, short buckets", np.sort(rng.integers(0, 8_000, (20_000, 3)), axis=1)
    yield "dense first column, long buckets", np.c_[rng.integers(0, 10, (20_000, 1)), rng.integers(-5, 5, (20_000, 2))]
    yield "one column", rng.integers(0, 1000, (5_000, 1))
    yield "all equal", np.zeros((50, 3), dtype=np.int64)
    yield "empty", np.zeros((0, 3), dtype=np.int64)


@pytest.mark.parametrize("name,rows", list(_rows()), ids=[c[0] for c in _rows()])
def test_lexsort_rows_matches_numpys_lexsort(name, rows):
    order = lexsort_rows(rows)
    assert order.dtype == np.int64
    assert np.array_equal(order, np.lexsort(rows.T[::-1]))


def test_lexsort_rows_refuses_floats():
    with pytest.raises(ValueError, match="integer"):
        lexsort_rows(np.zeros((3, 2)))


@pytest.mark.parametrize("a", [np.array([5, 3, 5, 9, 3]), np.array([-4, 2, -4, 0]), np.array([7]),
                               np.array([0, 10**12, 3]), np.arange(6, dtype=np.int32)[::-1], np.zeros(0, dtype=np.int64)])
def test_unique_inverse_is_numpys_unique(a):
    from rooftops.core.order import unique_inverse

    uniq, inverse = unique_inverse(a)
    want, want_inverse = np.unique(a, return_inverse=True)
    np.testing.assert_array_equal(uniq, want)
    assert uniq.dtype == want.dtype
    np.testing.assert_array_equal(inverse, want_inverse.reshape(-1))


@pytest.mark.parametrize("shape,dtype", [((200000, 3), np.float64), ((200000,), np.float64), ((200000, 2), np.int32),
                                         ((200000, 3), np.float32), ((100000,), np.bool_), ((10, 3), np.float64)])
def test_take_is_numpys_fancy_indexing(shape, dtype):
    from rooftops.core.order import take

    rng = np.random.default_rng(len(shape))
    a = (rng.random(shape) * 100).astype(dtype)
    index = rng.integers(-len(a), len(a), size=150000)
    got = take(a, index)
    np.testing.assert_array_equal(got, a[index])
    assert got.dtype == a.dtype and got.flags.c_contiguous
    with pytest.raises(IndexError, match="out of range"):
        take(a, np.array([len(a)]))


def _morton(cells):
    """Reference Z-order codes of (n, 3) non-negative integer cells, bit by bit."""
    code = np.zeros(len(cells), dtype=np.int64)
    for bit in range(21):
        for axis in range(3):
            code |= ((cells[:, axis] >> bit) & 1) << (3 * bit + axis)
    return code


def test_spatial_order_follows_the_z_order_curve_ties_in_index_order():
    from rooftops.core.order import spatial_order

    rng = np.random.default_rng(0)
    points = np.round(rng.random((20_000, 3)) * 5.0, 1)  # many points share a cell of 0.25
    order = spatial_order(points, 0.25)
    cells = np.floor((points - points.min(axis=0)) / 0.25).astype(np.int64)
    assert np.array_equal(order, np.argsort(_morton(cells), kind="stable"))
    # neighbours in space are neighbours in the order: on a 100 x 100 grid, a point's grid
    # neighbour is a few dozen places away on average, against 10,000 in row order
    g = np.stack(np.meshgrid(np.arange(100.0), np.arange(100.0), [0.0], indexing="ij"), -1).reshape(-1, 3)
    rank = np.empty(len(g), dtype=np.int64)
    rank[spatial_order(g[::-1], 1.0)] = np.arange(len(g))
    assert np.abs(np.diff(rank[::-1].reshape(100, 100), axis=0)).mean() < 100


def test_spatial_order_coarsens_the_cell_where_the_extent_needs_more_bits():
    from rooftops.core.order import spatial_order

    points = np.array([[0.0, 0, 0], [1e6, 0, 0], [0.5e6, 1e-3, 0], [2e-3, 0, 0]])
    order = spatial_order(points, 1e-3)  # 1e9 cells across: the cell doubles to fit 21 bits
    assert sorted(order) == [0, 1, 2, 3] and order[0] == 0 and order[-1] == 1
    with pytest.raises(ValueError, match="positive"):
        spatial_order(points, 0.0)
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        spatial_order(points[:, :2], 1.0)
