"""Ellipsoid meshes of mixtures, and their export."""

import io

import numpy as np
import pytest
import trimesh
from scipy.spatial.transform import Rotation

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm._params import fitted_from_params
from sklearn_ihgmm.mesh import ellipsoid_vertices, to_trimesh


@pytest.fixture
def model(rng):
    k = 4
    covs = []
    for i in range(k):
        R = Rotation.random(random_state=i).as_matrix()
        covs.append(R @ np.diag([0.09, 0.01, 1e-6]) @ R.T)  # flat, like a wall
    w = np.array([0.1, 0.2, 0.3, 0.4])
    return fitted_from_params(IHGaussianMixture, w, rng.normal(0, 2, (k, 3)), covs)


@pytest.mark.parametrize("n_sigma", [1.0, 3.0])
@pytest.mark.parametrize("subdivisions", [0, 2])
def test_vertices_are_at_mahalanobis_n_sigma(model, n_sigma, subdivisions):
    mesh = to_trimesh(model, n_sigma=n_sigma, subdivisions=subdivisions)
    nv = len(trimesh.creation.icosphere(subdivisions=subdivisions).vertices)
    assert len(mesh.vertices) == model.n_components_ * nv
    V = np.asarray(mesh.vertices).reshape(model.n_components_, nv, 3)
    for k in range(model.n_components_):
        diff = V[k] - model.means_[k]
        maha = np.sqrt(np.einsum("ni,ij,nj->n", diff, model.precisions_[k], diff))
        np.testing.assert_allclose(maha, n_sigma, rtol=1e-6)


def test_faces_stay_within_their_component(model):
    mesh = to_trimesh(model, subdivisions=1)
    nv, nf = 42, 80
    owner = np.asarray(mesh.faces) // nv
    np.testing.assert_array_equal(owner, np.repeat(np.arange(4), nf)[:, None].repeat(3, 1))
    assert mesh.is_watertight


def test_colours(model):
    by_weight = to_trimesh(model, color_by="weight", subdivisions=0).visual.vertex_colors
    per = by_weight.reshape(4, 12, 4)
    assert np.all(per == per[:, :1])  # one colour per ellipsoid
    # viridis: brightness rises with the weight (0.1 ... 0.4)
    assert np.all(np.diff(per[:, 0, :3].astype(int).sum(axis=1)) > 0)
    by_comp = to_trimesh(model, color_by="component", subdivisions=0).visual.vertex_colors
    assert len({tuple(c) for c in by_comp.reshape(4, 12, 4)[:, 0]}) == 4
    one = fitted_from_params(IHGaussianMixture, [1.0], [[0.0, 0.0, 0.0]], [np.eye(3)])
    assert to_trimesh(one).visual.vertex_colors.shape == (162, 4)


@pytest.mark.parametrize("file_type", ["ply", "glb"])
def test_export_and_reload(model, file_type):
    mesh = to_trimesh(model, subdivisions=1)
    data = mesh.export(file_type=file_type)
    assert isinstance(data, bytes) and len(data) > 0
    back = trimesh.load(io.BytesIO(data), file_type=file_type, force="mesh", process=False)
    assert len(back.vertices) == len(mesh.vertices)
    assert len(back.faces) == len(mesh.faces)
    np.testing.assert_allclose(np.asarray(back.vertices), np.asarray(mesh.vertices), atol=1e-5)
    np.testing.assert_array_equal(back.visual.vertex_colors, mesh.visual.vertex_colors)


def test_ellipsoid_vertices_axes():
    cov = np.diag([4.0, 1.0, 0.25])
    out = ellipsoid_vertices(-np.eye(3), np.ones(3), cov, 2.0)
    np.testing.assert_allclose(out, np.ones(3) - np.diag([4.0, 2.0, 1.0]))


def test_fitted_model_and_errors(rng):
    X = np.vstack([rng.normal(c, 0.05, (200, 3)) for c in (0.0, 1.0)])
    gmm = IHGaussianMixture().fit(X)
    mesh = to_trimesh(gmm)
    assert len(mesh.faces) == gmm.n_components_ * 320
    with pytest.raises(ValueError, match="color_by"):
        to_trimesh(gmm, color_by="depth")
    with pytest.raises(ValueError, match="n_sigma"):
        to_trimesh(gmm, n_sigma=-1)
    with pytest.raises(ValueError, match="subdivisions"):
        to_trimesh(gmm, subdivisions=9)
    with pytest.raises(TypeError, match="fitted Gaussian mixture"):
        to_trimesh(IHGaussianMixture())
    flat = fitted_from_params(IHGaussianMixture, [1.0], [[0.0, 0.0]], [np.eye(2)])
    with pytest.raises(ValueError, match="3-D model"):
        to_trimesh(flat)
