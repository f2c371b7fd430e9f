"""core.order: the stable order from numpy's quicksort and a compiled pass over its ties."""

import numpy as np
import pytest

from rooftops.core.order import stable_argsort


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
