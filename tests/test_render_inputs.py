"""Random and hostile arguments to ``render_depth``.

Every case either returns a valid result (finite, weights summing to one,
positive-definite covariances, documented shapes) or raises the documented error
with a message naming the problem -- never a raw numba, IndexError,
ZeroDivisionError or LinAlgError, and never NaN reaching the user (issue #7).

A bounded number of examples runs in the suite; for a soak, set ``IHGMM_SOAK_EXAMPLES``
(e.g. 20000) and run ``python -m pytest tests/test_render_inputs.py``.
"""

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sklearn_ihgmm.render import render_depth  # noqa: E402

from .model_strategies import (  # noqa: E402
    SETTINGS,
    from_params,
    mixtures,
    rigid_poses,
)


@SETTINGS
@given(
    mixtures(z=2.0),
    st.integers(1, 12),
    st.integers(1, 12),
    st.sampled_from([1e-3, 1.0, 20.0, 1e6]),
    st.sampled_from([-5.0, 0.0, 6.0]),
    st.sampled_from(["mode", "first", "entry"]),
    st.sampled_from([0.5, 1.0, 3.0, 30.0]),
    st.sampled_from([0.0, 1e-3, 1.0]),
    st.one_of(st.none(), rigid_poses(2.0)),
)
def test_render_depth_is_finite_and_non_negative(
    mix, width, height, f, c, method, n_sigma, near, pose
):
    gmm = from_params(*mix)
    depth = render_depth(
        gmm, f, f, c, c, width, height, pose, n_sigma=n_sigma, method=method, near=near
    )
    assert depth.shape == (height, width) and depth.dtype == np.float64
    assert np.all(np.isfinite(depth)) and np.all(depth >= 0)
    assert np.all((depth == 0) | (depth > near))


@SETTINGS
@given(
    st.sampled_from(["fx", "width", "height", "n_sigma", "near", "method", "cx"]),
    st.sampled_from([0, -1, np.nan, np.inf, 1.5, "3", None, True, 2**70, -np.inf]),
)
def test_render_depth_refuses_bad_arguments_with_a_message(name, value):
    gmm = from_params([1.0], [[0.0, 0.0, 2.0]], [np.eye(3) * 0.01])
    kwargs = dict(
        fx=10.0, fy=10.0, cx=2.0, cy=2.0, width=4, height=4, n_sigma=3.0, near=1e-3, method="mode"
    )
    kwargs[name] = value
    try:
        depth = render_depth(gmm, **kwargs)
    except ValueError as exc:
        assert name in str(exc) or "too large to render" in str(exc)
    else:
        assert np.all(np.isfinite(depth)) and np.all(depth >= 0)


def test_render_depth_refuses_huge_image_sizes_with_a_message():
    gmm = from_params([1.0], [[0.0, 0.0, 2.0]], [np.eye(3) * 0.01])
    with pytest.raises(ValueError, match="width must be a positive integer"):
        render_depth(gmm, 10.0, 10.0, 2.0, 2.0, width=np.inf, height=4)  # was OverflowError
    with pytest.raises(ValueError, match="too large to render"):
        render_depth(gmm, 10.0, 10.0, 2.0, 2.0, width=2**70, height=4)
