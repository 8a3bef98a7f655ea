"""Mixture weights by the surface each Gaussian explains (``weights="surface"``)."""

from numbers import Real

import numpy as np

from .._checks import check_mixture
from ._patterns import unit_pattern

__all__ = ["surface_weights"]

_SURFACE_SAMPLES = 256  # samples of a component for weights="surface", at least
_SURFACE_SAMPLES_MAX = 16384  # and at most (four per cell of its footprint between)
_SURFACE_TOTAL_MAX = 1 << 21  # samples of all components together, at most (~50 MB)


def surface_weights(masses, means, covariances, grid_size=0.1):
    """Mixture weights by the surface each Gaussian explains (``weights="surface"``).

    Each component is represented by fixed samples (a pattern uniform in its
    ellipsoid with exactly its mean and covariance; 256, or four per cell of its
    footprint up to 16384 for a wide one), each sample weighing the component's mass
    over their number. Every cell of the grid (side ``grid_size``, aligned at
    its multiples) that holds a sample counts once, shared between the components in
    proportion to the mass they put in it; a component's weight is its total share
    over the number of cells. This is how a fit on voxel-filtered points weighs its
    leaves (by the cells they hold), whereas the masses count how often a surface was
    seen.

    Parameters
    ----------
    masses : array-like of shape (n,)
        Positive masses.
    means : array-like of shape (n, 3)
    covariances : array-like of shape (n, 3, 3)
    grid_size : float, default=0.1

    Returns
    -------
    weights : ndarray of shape (n,)
        Positive, summing to one.

    Notes
    -----
    Memory: the samples of all components are held at once, at least 256 per
    component (a peak of about 35 kB per component with their cells and shares,
    measured on 20,000 components: 0.7 GB), so a map of 100,000 components needs
    about 3.5 GB here; wide components get more samples only while the total stays
    below about two million.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.maps import surface_weights
    >>> wall = np.diag([0.1, 0.1, 1e-4])  # two equal walls, one seen ten times as often
    >>> w = surface_weights([1000, 100], [[0, 0, 0], [0, 0, 1]], [wall, wall])
    >>> np.round(w, 2).tolist()
    [0.5, 0.5]
    """
    from ..metrics import point_cells

    m = np.asarray(masses, dtype=float)
    if m.ndim != 1 or m.shape[0] == 0 or not np.all(np.isfinite(m)) or np.any(m <= 0):
        raise ValueError("masses must be a non-empty 1-D array of finite positive numbers.")
    _, mu, c = check_mixture(m / m.sum(), means, covariances)
    if mu.shape[1] != 3:
        raise ValueError(f"surface_weights needs 3-D Gaussians; got {mu.shape[1]} features.")
    if isinstance(grid_size, bool) or not (isinstance(grid_size, Real) and grid_size > 0):
        raise ValueError(f"grid_size must be a positive number; got {grid_size!r}.")
    k = m.shape[0]
    # enough samples to reach every cell of a component's footprint: its ellipse (the
    # pattern's radius, sqrt 5 sigma, on its two largest axes) in cells, four times
    lam = np.linalg.eigvalsh(c)
    footprint = 5.0 * np.pi * np.sqrt(lam[:, 1] * lam[:, 2]) / grid_size**2 + 1.0
    steps = np.ceil(np.log(np.maximum(4.0 * footprint / _SURFACE_SAMPLES, 1.0)) / np.log(4.0))
    n = np.minimum(_SURFACE_SAMPLES * 4**steps, _SURFACE_SAMPLES_MAX).astype(np.int64)
    while n.sum() > max(_SURFACE_TOTAL_MAX, _SURFACE_SAMPLES * k) and n.max() > _SURFACE_SAMPLES:
        n = np.maximum(n // 4, _SURFACE_SAMPLES)  # bounded memory: a grid far finer than the map
    chol = np.linalg.cholesky(c)
    samples, sample_mass, owner = [], [], []
    for size in np.unique(n).tolist():
        rows = np.flatnonzero(n == size)
        pattern = unit_pattern(size)
        samples.append(
            (mu[rows, None, :] + np.einsum("kij,nj->kni", chol[rows], pattern)).reshape(-1, 3)
        )
        sample_mass.append(np.repeat(m[rows] / size, size))
        owner.append(np.repeat(rows, size))
    cells, _ = point_cells(np.ascontiguousarray(np.vstack(samples)), float(grid_size))
    sample_mass = np.concatenate(sample_mass)
    cell_mass = np.bincount(cells, weights=sample_mass)
    share = sample_mass / cell_mass[cells]
    weights = np.bincount(np.concatenate(owner), weights=share, minlength=k)
    return weights / weights.sum()
