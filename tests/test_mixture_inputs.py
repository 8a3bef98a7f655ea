"""Models made from parameters (``from_params``) and moved by poses (``apply_pose``).

Every case either returns a valid result (finite, weights summing to one,
positive-definite covariances, documented shapes) or raises the documented error
with a message naming the problem -- never a raw numba, IndexError,
ZeroDivisionError or LinAlgError, and never NaN reaching the user (issue #7).

A bounded number of examples runs in the suite; for a soak, set ``IHGMM_SOAK_EXAMPLES``
(e.g. 20000) and run ``python -m pytest tests/test_mixture_inputs.py``.
"""

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402
from sklearn.utils._param_validation import InvalidParameterError  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture  # noqa: E402

from .model_strategies import (  # noqa: E402
    SETTINGS,
    WEIRD,
    assert_inference_is_valid,
    assert_valid_model,
    from_params,
    mixtures,
    rigid_poses,
)


@SETTINGS
@given(mixtures(), st.data())
def test_from_params_models_support_every_inference_method(mix, data):
    gmm = from_params(*mix, random_state=0)
    assert_valid_model(gmm, 3)
    X = gmm.means_ + data.draw(arrays(np.float64, gmm.means_.shape, elements=st.floats(-1, 1)))
    assert_inference_is_valid(gmm, X)
    S, y = gmm.sample(5)
    assert np.all(np.isfinite(S)) and S.shape == (5, 3)
    assert np.all(gmm.weights_[y] > 0)  # never a sample of a zero-weight component


@SETTINGS
@given(
    mixtures(),
    st.sampled_from(sorted(IHGaussianMixture._parameter_constraints)),
    st.sampled_from(WEIRD),
)
def test_from_params_checks_constructor_parameters(mix, name, value):
    try:
        gmm = from_params(*mix, **{name: value})
    except InvalidParameterError as exc:
        assert f"'{name}' parameter of IHGaussianMixture must be" in str(exc)
    else:
        assert_valid_model(gmm, 3)


def test_from_params_and_from_bytes_refuse_invalid_constructor_parameters():
    blob = from_params([1.0], [[0.0, 0.0, 1.0]], [np.eye(3)]).to_bytes()
    with pytest.raises(InvalidParameterError, match="'grid_size' parameter"):
        IHGaussianMixture.from_params([1.0], [[0.0, 0.0, 1.0]], [np.eye(3)], grid_size=-1)
    with pytest.raises(InvalidParameterError, match="'random_state' parameter"):
        IHGaussianMixture.from_bytes(blob, random_state=-5)


@SETTINGS
@given(mixtures(), rigid_poses())
def test_apply_pose_keeps_the_density_of_moved_points(mix, pose):
    gmm = from_params(*mix)
    moved = gmm.apply_pose(pose)
    assert_valid_model(moved, 3)
    X = gmm.means_
    Y = X @ pose[:3, :3].T + pose[:3, 3]
    a, b = gmm.score_samples(X), moved.score_samples(Y)
    np.testing.assert_allclose(b, a, rtol=1e-5, atol=1e-5 * (1 + np.abs(a).max()))


@SETTINGS
@given(
    mixtures(),
    st.sampled_from(
        [
            np.eye(3),
            np.eye(4) * 2,
            np.full((4, 4), np.nan),
            np.diag([1.0, 1.0, -1.0, 1.0]),
            "pose",
            None,
            np.eye(5),
            [[1, 0], [0, 1]],
        ]
    ),
)
def test_apply_pose_refuses_non_rigid_poses(mix, pose):
    with pytest.raises(ValueError, match="pose"):
        from_params(*mix).apply_pose(pose)
