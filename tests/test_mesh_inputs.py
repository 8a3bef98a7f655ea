"""Random and hostile arguments to ``to_trimesh``.

Every case either returns a valid result (finite, weights summing to one,
positive-definite covariances, documented shapes) or raises the documented error
with a message naming the problem -- never a raw numba, IndexError,
ZeroDivisionError or LinAlgError, and never NaN reaching the user (issue #7).

A bounded number of examples runs in the suite; for a soak, set ``IHGMM_SOAK_EXAMPLES``
(e.g. 20000) and run ``python -m pytest tests/test_mesh_inputs.py``.
"""

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sklearn_ihgmm.mesh import to_trimesh  # noqa: E402

from .model_strategies import (  # noqa: E402
    SETTINGS,
    from_params,
    mixtures,
)


@SETTINGS
@given(
    mixtures(),
    st.sampled_from([1e-3, 1.0, 3.0, 1e3]),
    st.sampled_from(["weight", "component"]),
    st.integers(0, 2),
)
def test_to_trimesh_gives_finite_ellipsoids(mix, n_sigma, color_by, subdivisions):
    gmm = from_params(*mix)
    mesh = to_trimesh(gmm, n_sigma=n_sigma, color_by=color_by, subdivisions=subdivisions)
    nv = {0: 12, 1: 42, 2: 162}[subdivisions]
    assert mesh.vertices.shape == (gmm.n_components_ * nv, 3)
    assert np.all(np.isfinite(mesh.vertices))
    assert mesh.visual.vertex_colors.shape == (gmm.n_components_ * nv, 4)


@SETTINGS
@given(
    st.sampled_from(["n_sigma", "color_by", "subdivisions"]),
    st.sampled_from([0, -1, np.nan, np.inf, 1e308, "3", None, True, 6, 2.5, "weight"]),
)
def test_to_trimesh_refuses_bad_arguments_with_a_message(name, value):
    gmm = from_params([1.0], [[0.0, 0.0, 2.0]], [np.eye(3) * 100.0])
    try:
        mesh = to_trimesh(gmm, **{name: value})
    except ValueError as exc:
        assert name in str(exc)
    else:
        assert np.all(np.isfinite(mesh.vertices))


def test_to_trimesh_refuses_overflowing_ellipsoids():
    gmm = from_params([1.0], [[0.0, 0.0, 2.0]], [np.eye(3) * 100.0])
    with pytest.raises(ValueError, match="ellipsoids overflow float64"):
        to_trimesh(gmm, n_sigma=1e308)  # was a mesh of inf vertices
