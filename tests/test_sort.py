"""The kernels' one stable argsort against numpy's."""

import numpy as np
import pytest

from sklearn_ihgmm._kernels.sort import argsort_stable, column_range, int_range


@pytest.mark.parametrize("n", [0, 1, 2, 15, 16, 17, 33, 100, 1000, 4099])
def test_argsort_stable_equals_numpy_stable(n):
    rng = np.random.default_rng(n)
    for keys in (
        rng.integers(-5, 5, n),
        rng.integers(-(2**62), 2**62, n),  # ties, and none
        rng.normal(size=n),
        np.round(rng.normal(size=n), 1),
        np.sort(rng.integers(0, 9, n))[::-1].copy(),
        np.zeros(n),
    ):
        assert np.array_equal(argsort_stable(keys), np.argsort(keys, kind="stable"))
    signed_zeros = np.array([0.0, -0.0, 0.0, -0.0] * (n // 4 + 1))[:n]
    assert np.array_equal(argsort_stable(signed_zeros), np.arange(n))  # -0.0 == 0.0: ties


@pytest.mark.parametrize("n", [1, 2, 3, 17, 1000])
def test_int_range_equals_numpy_min_and_max(n):
    rng = np.random.default_rng(n)
    for a in (
        rng.integers(-(2**62), 2**62, size=n),
        np.full(n, 7, dtype=np.int64),
        np.arange(n, dtype=np.int64)[::-1].copy(),  # descending: the minimum comes last
        np.arange(n, dtype=np.int64),
    ):
        assert int_range(a) == (a.min(), a.max())


@pytest.mark.parametrize("n", [1, 2, 50])
def test_column_range_equals_numpy_per_column(n):
    c = np.random.default_rng(n).integers(-1000, 1000, size=(n, 3))
    for j in range(3):
        assert column_range(c, j) == (c[:, j].min(), c[:, j].max())


@pytest.mark.parametrize(("side", "d2"), [(0.1, 0.01), (0.1732, 0.09), (0.3, 0.2), (0.1, 1.0)])
def test_neighbour_offsets_are_numpys_stable_sort_by_gap(side, d2):
    from sklearn_ihgmm._kernels.segment import _neighbour_offsets

    rows, gaps = [], []
    for dx in range(0, 3):
        for dy in range(-2, 3):
            for dz in range(-2, 3):
                if dx == 0 and (dy < 0 or (dy == 0 and dz <= 0)):
                    continue
                g = (
                    max(dx - 1, 0) ** 2 + max(abs(dy) - 1, 0) ** 2 + max(abs(dz) - 1, 0) ** 2
                ) * side**2
                if g < d2:
                    rows.append((dx, dy, dz))
                    gaps.append(max(abs(dx), abs(dy), abs(dz)) + g)
    expected = np.array(rows)[np.argsort(gaps, kind="stable")]
    np.testing.assert_array_equal(_neighbour_offsets(side, d2), expected)
