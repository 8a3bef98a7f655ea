"""Random frames, thresholds and moments for the fusion of mixtures into maps.

Every case either returns a valid result (finite, weights summing to one,
positive-definite covariances, documented shapes) or raises the documented error
with a message naming the problem -- never a raw numba, IndexError,
ZeroDivisionError or LinAlgError, and never NaN reaching the user (issue #7).

A bounded number of examples runs in the suite; for a soak, set ``IHGMM_SOAK_EXAMPLES``
(e.g. 20000) and run ``python -m pytest tests/test_fusion_inputs.py``.
"""

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sklearn_ihgmm.fusion import GaussianMixtureMap, gaussian_distance, merge_moments  # noqa: E402

from .model_strategies import (  # noqa: E402
    SETTINGS,
    assert_valid_mixture,
    assert_valid_model,
    decodes_or_value_error,
    from_params,
    mixtures,
    rigid_poses,
)


@SETTINGS
@given(
    st.lists(
        st.tuples(
            mixtures(),
            st.one_of(st.none(), rigid_poses(10.0)),
            st.one_of(st.none(), st.sampled_from([1e-6, 1.0, 1e6])),
        ),
        min_size=1,
        max_size=4,
    ),
    st.sampled_from([None, 0.0, 0.5, 0.9, 0.999999]),
    st.sampled_from(["hellinger", "bhattacharyya"]),
)
def test_map_of_random_frames_stays_a_valid_mixture(frames, threshold, distance):
    if distance == "bhattacharyya" and threshold is not None:
        threshold = threshold * 10
    gmap = GaussianMixtureMap(threshold, distance)
    total = 0
    for mix, pose, n_points in frames:
        gmap.add(from_params(*mix), pose=pose, n_points=n_points)
        total += len(mix[0])
    assert 1 <= gmap.n_components_ <= total and gmap.n_frames_ == len(frames)
    assert np.all(gmap.masses_ > 0) and np.all(np.isfinite(gmap.masses_))
    assert_valid_mixture(gmap.weights_, gmap.means_, gmap.covariances_)
    assert_valid_model(gmap.model_, 3)
    assert not np.any(np.isnan(gmap.model_.score_samples(gmap.means_)))
    try:
        blob = gmap.to_bytes()
    except ValueError as exc:
        assert "ill-conditioned" in str(exc) or "exceeds the range" in str(exc)
    else:
        assert len(blob) == gmap.nbytes_ and decodes_or_value_error(blob)


@SETTINGS
@given(
    st.sampled_from([-0.1, 1.0, 1.5, np.nan, np.inf, "0.5", True, [0.5]]),
    st.sampled_from(["hellinger", "bhattacharyya", "euclid", None]),
    st.sampled_from([None, 0, -1.0, np.nan, np.inf, "3", True]),
)
def test_map_refuses_bad_thresholds_distances_and_masses(threshold, distance, n_points):
    gmap = GaussianMixtureMap(threshold, distance)
    model = from_params([1.0], [[0.0, 0.0, 1.0]], [np.eye(3)])
    try:
        gmap.add(model, n_points=n_points)
    except ValueError as exc:
        assert any(
            word in str(exc) for word in ("merge_threshold", "distance", "n_points", "masses")
        )
    else:
        assert_valid_mixture(gmap.weights_, gmap.means_, gmap.covariances_)


@pytest.mark.parametrize(
    "args, match",
    [
        (([0.0, 0.0], [1.0, 1.0], [[1.0, 0.0]]), "masses must be"),
        (([1.0], [[0.0, 0.0]], [[[1.0, 2.0], [2.0, 1.0]]]), "not positive definite"),
        (([np.nan], [[0.0]], [[[1.0]]]), "masses must be"),
        (([1e308, 1e308], [[0.0], [1.0]], [[[1.0]], [[1.0]]]), "masses overflow"),
    ],
)
def test_merge_moments_refuses_invalid_input(args, match):
    with pytest.raises(ValueError, match=match):
        merge_moments(*args)  # was NaN (zero masses) or a silent indefinite covariance


def test_gaussian_distance_refuses_invalid_input():
    I3 = np.eye(3)
    with pytest.raises(ValueError, match="not positive definite"):
        gaussian_distance([0, 0, 0], np.zeros((3, 3)), [0, 0, 0], I3)  # was LinAlgError
    with pytest.raises(ValueError, match="same shape"):
        gaussian_distance([0, 0, 0], I3, [[0, 0, 0]] * 2, [I3] * 2)
    with pytest.raises(ValueError, match="finite"):
        gaussian_distance([np.nan, 0, 0], I3, [0, 0, 0], I3)


@SETTINGS
@given(mixtures(max_k=3), mixtures(max_k=3), st.sampled_from(["hellinger", "bhattacharyya"]))
def test_gaussian_distance_is_finite_and_in_range(a, b, distance):
    k = min(len(a[0]), len(b[0]))
    dist = gaussian_distance(a[1][:k], a[2][:k], b[1][:k], b[2][:k], distance)
    assert dist.shape == (k,) and np.all(np.isfinite(dist)) and np.all(dist >= 0)
    if distance == "hellinger":
        assert np.all(dist <= 1.0)
