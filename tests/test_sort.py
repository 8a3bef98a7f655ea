"""The kernels' one stable argsort against numpy's."""

import numpy as np
import pytest

from sklearn_ihgmm._kernels.sort import argsort_stable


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
