"""Gaussian mixtures as triangle meshes of ellipsoids, for viewers and files.

:func:`to_trimesh` draws every component as the ``n_sigma`` ellipsoid
``(x - mu)^T Sigma^-1 (x - mu) = n_sigma^2``: an icosphere (vertices on the unit
sphere) mapped by ``x = mu + n_sigma Sigma^(1/2) s``, with the symmetric square root
``Sigma^(1/2) = V diag(sqrt(lambda)) V^T`` from the eigendecomposition
``Sigma = V diag(lambda) V^T``, so that each vertex is at Mahalanobis distance exactly
``n_sigma`` (and an axis-aligned covariance keeps the icosphere's orientation). All
ellipsoids are one :class:`trimesh.Trimesh` with per-vertex colours (constant over each
ellipsoid), which exports to PLY, GLB, OBJ and the other formats trimesh writes::

    to_trimesh(gmm).export("map.glb")

Examples
--------
>>> import numpy as np
>>> from sklearn_ihgmm import IHGaussianMixture
>>> from sklearn_ihgmm.mesh import to_trimesh
>>> rng = np.random.default_rng(0)
>>> X = np.vstack([rng.normal(c, 0.05, (200, 3)) for c in (0.0, 1.0)])
>>> mesh = to_trimesh(IHGaussianMixture().fit(X), subdivisions=1)
>>> len(mesh.vertices), len(mesh.faces)  # two ellipsoids of 42 vertices, 80 faces
(84, 160)
>>> mesh.visual.vertex_colors.shape
(84, 4)
"""

from numbers import Integral, Real

import numpy as np

from ._checks import mixture_arrays
from ._colors import distinct_colors, viridis

__all__ = ["to_trimesh", "ellipsoid_vertices"]


def ellipsoid_vertices(unit, mean, covariance, n_sigma=3.0):
    """Map points of the unit sphere onto the ``n_sigma`` ellipsoid of a Gaussian.

    Parameters
    ----------
    unit : ndarray of shape (n, d)
        Points on the unit sphere.
    mean : ndarray of shape (d,)
    covariance : ndarray of shape (d, d)
        Symmetric positive definite.
    n_sigma : float, default=3.0

    Returns
    -------
    points : ndarray of shape (n, d)
        ``mean + n_sigma Sigma^(1/2) unit`` (symmetric square root); a unit
        vector ``s`` lands at Mahalanobis distance ``n_sigma |s| = n_sigma``.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.mesh import ellipsoid_vertices
    >>> ellipsoid_vertices(np.eye(3), np.zeros(3), np.diag([4.0, 1.0, 0.25]), 1.0)
    array([[2. , 0. , 0. ],
           [0. , 1. , 0. ],
           [0. , 0. , 0.5]])
    """
    return mean + unit @ (n_sigma * _sqrtm(np.asarray(covariance, dtype=float)[None])[0]).T


def _sqrtm(covs):
    """Symmetric square roots ``V diag(sqrt(lambda)) V^T`` of (K, d, d) covariances."""
    lam, V = np.linalg.eigh(covs)
    return np.einsum("kij,kj,klj->kil", V, np.sqrt(np.maximum(lam, 0.0)), V)


def _rgba(rgb):
    return np.c_[np.round(255 * rgb), np.full(len(rgb), 255)].astype(np.uint8)


def _component_colors(k):
    """Distinct RGBA colours, hues spread by the golden ratio."""
    return _rgba(distinct_colors(k))


def _weight_colors(weights):
    """Viridis colours of the weights, from the lowest (dark) to the highest (yellow)."""
    return _rgba(viridis(weights))


def to_trimesh(model, n_sigma=3.0, color_by="weight", subdivisions=2):
    """The components of a 3-D mixture as one mesh of ellipsoids.

    Parameters
    ----------
    model : fitted mixture
        An :class:`~sklearn_ihgmm.IHGaussianMixture`, a
        :class:`sklearn.mixture.GaussianMixture` with full covariances, or a
        :class:`~sklearn_ihgmm.GaussianMixtureMap`.
    n_sigma : float, default=3.0
        Mahalanobis radius of the ellipsoids (3: the ellipsoids of the
        reconstruction accuracy R).
    color_by : {"weight", "component"}, default="weight"
        ``"weight"``: viridis from the lightest component (dark blue) to the
        heaviest (yellow), linear in the weight. ``"component"``: a distinct hue
        per component.
    subdivisions : int, default=2
        Subdivisions of the icosphere: 0 gives 12 vertices and 20 faces per
        ellipsoid, 1 gives 42 and 80, 2 gives 162 and 320, 3 gives 642 and 1280.

    Returns
    -------
    mesh : trimesh.Trimesh
        Component ``k`` owns vertices ``k * n_v`` to ``(k + 1) * n_v - 1`` and
        faces ``k * n_f`` to ``(k + 1) * n_f - 1``; ``mesh.visual.vertex_colors``
        (and so the face colours) are RGBA uint8.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm import IHGaussianMixture
    >>> from sklearn_ihgmm._mixture import fitted_from_params
    >>> from sklearn_ihgmm.mesh import to_trimesh
    >>> gmm = fitted_from_params(IHGaussianMixture, [1.0], [[0.0, 0.0, 2.0]],
    ...                          [np.diag([0.04, 0.01, 1e-4])])
    >>> mesh = to_trimesh(gmm, n_sigma=1.0, subdivisions=0)
    >>> bool(np.all(np.abs(mesh.vertices - [0.0, 0.0, 2.0]) <= [0.2, 0.1, 0.01]))
    True
    >>> data = mesh.export(file_type="ply")  # bytes, ready to send or save
    """
    import trimesh

    if (
        isinstance(n_sigma, bool)
        or not isinstance(n_sigma, Real)
        or not (np.isfinite(n_sigma) and n_sigma > 0)
    ):
        raise ValueError(f"n_sigma must be a positive number; got {n_sigma!r}.")
    if color_by not in ("weight", "component"):
        raise ValueError(f"color_by must be 'weight' or 'component'; got {color_by!r}.")
    if (
        isinstance(subdivisions, bool)
        or not isinstance(subdivisions, Integral)
        or not (0 <= subdivisions <= 5)
    ):
        raise ValueError(f"subdivisions must be an integer in 0..5; got {subdivisions!r}.")
    weights, means, covs = mixture_arrays(model)
    if means.shape[1] != 3:
        raise ValueError(f"to_trimesh needs a 3-D model; this one has {means.shape[1]} features.")
    sphere = trimesh.creation.icosphere(subdivisions=int(subdivisions), radius=1.0)
    unit = np.asarray(sphere.vertices, dtype=float)
    unit /= np.linalg.norm(unit, axis=1, keepdims=True)  # exactly on the unit sphere
    faces = np.asarray(sphere.faces, dtype=np.int64)
    k, nv = means.shape[0], unit.shape[0]
    with np.errstate(over="ignore", invalid="ignore"):
        A = float(n_sigma) * _sqrtm(covs)
        vertices = (means[:, None, :] + np.einsum("vj,kij->kvi", unit, A)).reshape(-1, 3)
    if not np.all(np.isfinite(vertices)):
        raise ValueError(
            f"The n_sigma={n_sigma!r} ellipsoids overflow float64 (a vertex is not finite); "
            "use a smaller n_sigma or a model with smaller covariances or means."
        )
    all_faces = (faces[None] + (np.arange(k) * nv)[:, None, None]).reshape(-1, 3)
    colors = _weight_colors(weights) if color_by == "weight" else _component_colors(k)
    mesh = trimesh.Trimesh(vertices=vertices, faces=all_faces, process=False)
    mesh.visual.vertex_colors = np.repeat(colors, nv, axis=0)
    return mesh
