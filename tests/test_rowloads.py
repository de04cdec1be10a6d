"""The branch-free loads of ``hybrid.rowloads`` and the pair helpers written with them give
the values of plain indexing in 1D, 2D and 3D (the speed is ``hybrid bench``'s)."""
import numpy as np
import pytest

from hybrid.particles.neighbours import min_image, pair_offset
from hybrid.rowloads import block3, row3
from hybrid.schemes.sph_weak import _store_rates


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_row_loads_and_pair_offset_match_indexing(dim):
    rng = np.random.default_rng(dim)
    x = rng.uniform(-2.0, 2.0, (7, dim))
    A = rng.normal(size=(7, dim, dim))
    period = np.array([1.5, 0.0, 2.5][:dim])
    for i in range(7):
        r = row3(x, i)
        assert r[:dim] == tuple(x[i])
        b = np.array(block3(A, i)).reshape(3, 3)
        assert np.array_equal(b[:dim, :dim], A[i])
        for j in range(7):
            d = np.array([min_image(x[i, a] - x[j, a], period[a]) for a in range(dim)])
            d0, d1, d2, r2 = pair_offset(x, i, j, period)
            assert np.array_equal(np.array([d0, d1, d2])[:dim], d)
            assert [d0, d1, d2][dim:] == [0.0] * (3 - dim)
            assert r2 == sum(d[a] * d[a] for a in range(dim))  # the same order of the sum


@pytest.mark.parametrize("dim", [1, 2, 3])
def test_store_rates_writes_each_column_once_right(dim):
    dU = np.full((3, dim + 2), np.nan)
    _store_rates(dU, 1, 1.0, 2.0, 3.0, 9.0, dim)
    assert list(dU[1]) == [0.0] + [1.0, 2.0, 3.0][:dim] + [9.0]
    assert np.isnan(dU[[0, 2]]).all()
