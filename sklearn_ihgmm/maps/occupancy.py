"""The questions a planner asks of a Gaussian map: free, occupied or unknown?

A map of occupied (surface) and free-space Gaussians answers occupancy at a point as
GMMap does (Li, Karaman and Sze, T-RO 2024):

    p(x) = (prior / 2 + sum_k W_k g_k(x) o_k) / (prior + sum_k W_k g_k(x)),

``W_k`` the component's mass, ``g_k`` its normalised Gaussian density, ``o_k`` 1 for
an occupied and 0 for a free component, ``prior`` the weight of "unknown" (mass per
cubic metre). Each component reaches only the points within ``reach`` standard
deviations (Mahalanobis distance), so a point no component reaches is exactly 0.5.
Occupied components are taken at least ``min_thickness`` thick (their covariance's
eigenvalues floored at its square): a surface fitted to one sweep of noise-free or
filtered points can be a millimetre thin, and the next view of it, a centimetre off
with the depth noise and the pose error, would then fall outside it, in the free
space in front.
The components' boxes are listed in a uniform grid, so a query visits only the few
that can reach it; scattered points are answered cell by cell, and a ray reads the
components of each cell it enters from one block (``_kernels/occupancy.py``). Speed on
one thread at 10^5 components: ``benchmarks/bench_occupancy_queries.py``.
"""

import numpy as np

from .._checks import check_points, check_real, kernel_array
from .._kernels import occupancy as _k
from .._mixture import floor_eigenvalues

__all__ = ["GaussianOccupancy"]

_MAX_CELLS = 1 << 22  # grid cells at most (32 MB of int64 starts)
_MAX_ITEMS = 1 << 24  # listed (component, cell) pairs at most
_CELL_FACTOR = 0.5  # grid cell over the median box's longest side


class GaussianOccupancy:
    """Occupancy queries on occupied and free Gaussians.

    Parameters
    ----------
    masses : array-like of shape (n_components,)
        Positive masses ``W_k`` (a map's ``masses_``; free space in the same units:
        see :func:`~sklearn_ihgmm.maps.free_space.free_space_gaussians`).
    means : array-like of shape (n_components, 3)
    covariances : array-like of shape (n_components, 3, 3)
        Symmetric positive definite.
    free : array-like of bool, shape (n_components,)
        True for free-space components, False for occupied ones.
    prior : float, default=1.0
        Weight of "unknown" (mass per cubic metre), positive.
    reach : float, default=3.0
        Mahalanobis distance beyond which a component counts for nothing.
    min_thickness : float, default=0.02
        Smallest standard deviation (metres) of an occupied component along any axis;
        0 takes them as given. The default is the measured trade-off of the user
        guide's "Occupancy" page.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.maps.occupancy import GaussianOccupancy
    >>> occ = GaussianOccupancy(
    ...     [100.0, 100.0], [[0, 0, 1.0], [0, 0, 2.0]],
    ...     [np.diag([0.1, 0.1, 0.1]), np.diag([0.1, 0.1, 1e-4])], [True, False])
    >>> occ.classify([[0, 0, 1.0], [0, 0, 2.0], [5, 5, 5]]).tolist()
    [0, 1, -1]
    >>> float(occ.raycast([[0, 0, 0.0]], [[0, 0, 1.0]], 5.0)[0]) > 1.9
    True
    """

    def __init__(
        self, masses, means, covariances, free, *, prior=1.0, reach=3.0, min_thickness=0.02
    ):
        masses = np.array(masses, dtype=np.float64).reshape(-1)
        K = masses.shape[0]
        means = np.array(means, dtype=np.float64).reshape(K, 3)
        covs = np.array(covariances, dtype=np.float64).reshape(K, 3, 3)
        free = np.asarray(free, dtype=bool).reshape(K)
        if not (np.all(np.isfinite(masses)) and np.all(masses > 0)):
            raise ValueError("masses must be finite and positive.")
        if not (np.all(np.isfinite(means)) and np.all(np.isfinite(covs))):
            raise ValueError("means and covariances must be finite.")
        self.prior = check_real(prior, "prior (weight of unknown)", positive=True)
        self.reach = check_real(reach, "reach (Mahalanobis distance)", positive=True)
        self.min_thickness = check_real(min_thickness, "min_thickness (metres)", nonnegative=True)
        covs = 0.5 * (covs + covs.transpose(0, 2, 1))
        try:
            chol = np.linalg.cholesky(covs) if K else np.zeros((0, 3, 3))
        except np.linalg.LinAlgError:
            chol = np.full((K, 3, 3), np.nan)
        if not np.all(np.isfinite(chol)) or np.any(np.diagonal(chol, axis1=1, axis2=2) <= 0):
            raise ValueError("covariances must be positive definite.")
        if self.min_thickness > 0 and np.any(~free):  # the surfaces as the queries see them
            covs = covs.copy()
            covs[~free] = floor_eigenvalues(covs[~free], self.min_thickness**2)
            chol = np.linalg.cholesky(covs)
        self.masses, self.means, self.covariances, self.free = masses, means, covs, free
        half = np.sqrt(np.diagonal(covs, axis1=1, axis2=2)) * self.reach
        self._origin, self._cell, self._dims, order = _grid(means, half)
        a, b, c = chol[order, 0, 0], chol[order, 1, 0], chol[order, 1, 1]
        d, e, f = chol[order, 2, 0], chol[order, 2, 1], chol[order, 2, 2]
        # the inverse of the lower triangle [[a, 0, 0], [b, c, 0], [d, e, f]], row by row
        inv_chol = np.c_[
            1 / a, -b / (a * c), 1 / c, (b * e - c * d) / (a * c * f), -e / (c * f), 1 / f
        ]
        coef = masses[order] / ((2 * np.pi) ** 1.5 * (a * c * f))
        # one row per component, in grid order: mean, inverse factor, c_k, o_k
        self._params = kernel_array(np.c_[means[order], inv_chol, coef, ~free[order]])
        # a cell is listed if its centre is within reach + half its diagonal (in the
        # component's shortest standard deviation) of the mean
        shortest = np.sqrt(np.linalg.eigvalsh(covs[order])[:, 0]) if K else np.zeros(0)
        limits = self.reach + 0.5 * np.sqrt(3) * self._cell / shortest
        self._starts, self._items = _k.grid_items(
            kernel_array(means[order] - half[order]),
            kernel_array(means[order] + half[order]),
            self._params,
            kernel_array(limits),
            self._origin,
            self._cell,
            self._dims,
        )
        self._widest = int(np.max(np.diff(self._starts)))  # the most components of a cell

    # ------------------------------------------------------------ queries
    def _grid_args(self):
        return self._origin, self._cell, self._dims, self._starts, self._items, self._params

    def _march(self, origins, directions, lengths, step, mode, below=0.0, above=1.0):
        out = np.empty(origins.shape[0])
        _k.march(
            origins, directions, lengths, step, mode, below, above, *self._grid_args(),
            self._widest, self.reach * self.reach, self.prior, out,
        )  # fmt: skip
        return out

    def occupancy(self, X):
        """Probability that each point is occupied; 0.5 where nothing is known.

        Parameters
        ----------
        X : array-like of shape (n, 3)
            Finite points.

        Returns
        -------
        p : ndarray of shape (n,)
            In [0, 1].
        """
        X = check_points(X, "X (query points)", n_features=3)
        out = np.empty(X.shape[0])
        _k.occupancy(X, *self._grid_args(), self.reach * self.reach, self.prior, out)
        return out

    def classify(self, X, free_below=0.2, occupied_above=0.8):
        """-1 unknown, 0 free (``p < free_below``), 1 occupied (``p > occupied_above``).

        Parameters
        ----------
        X : array-like of shape (n, 3)
        free_below, occupied_above : float, default=0.2, 0.8
            Thresholds in [0, 1], ``free_below <= occupied_above``.

        Returns
        -------
        labels : ndarray of shape (n,), dtype int64
        """
        free_below, occupied_above = _check_thresholds(free_below, occupied_above)
        p = self.occupancy(X)
        labels = np.full(p.shape[0], -1, dtype=np.int64)
        labels[p < free_below] = 0
        labels[p > occupied_above] = 1
        return labels

    def raycast(self, origins, directions, max_range, *, occupied_above=0.8, step=0.02):
        """Distance along each ray to the first point with ``p > occupied_above``.

        The rays are sampled every ``step`` metres, so an obstacle thinner than that
        may be missed; a hit is refined to ``step / 1024``. A ray that starts inside
        an obstacle hits at 0.

        Parameters
        ----------
        origins : array-like of shape (n, 3)
        directions : array-like of shape (n, 3)
            Non-zero; normalised here.
        max_range : float or array-like of shape (n,)
            Non-negative metres.
        occupied_above : float, default=0.8
        step : float, default=0.02
            Sampling step, metres.

        Returns
        -------
        distances : ndarray of shape (n,)
            ``inf`` where nothing is hit within ``max_range``.
        """
        _, occupied_above = _check_thresholds(0.0, occupied_above)
        origins, directions, lengths, step = self._check_rays(origins, directions, max_range, step)
        return self._march(origins, directions, lengths, step, 1, above=occupied_above)

    def segment_is_free(
        self, starts, ends, *, free_below=0.2, occupied_above=0.8, unknown_is_free=False,
        step=0.02,
    ):  # fmt: skip
        """Whether every point of each segment is free (sampled every ``step`` metres).

        Parameters
        ----------
        starts, ends : array-like of shape (n, 3)
            A zero-length segment is its one point.
        free_below, occupied_above : float, default=0.2, 0.8
            As for :meth:`classify`.
        unknown_is_free : bool, default=False
            Accept unknown points (``p <= occupied_above``) as well as free ones.
        step : float, default=0.02

        Returns
        -------
        free : ndarray of shape (n,), dtype bool
        """
        free_below, occupied_above = _check_thresholds(free_below, occupied_above)
        starts = check_points(starts, "starts", n_features=3)
        ends = check_points(ends, "ends", n_features=3)
        if starts.shape != ends.shape:
            raise ValueError(
                f"starts and ends must have the same shape; got {starts.shape} and {ends.shape}."
            )
        step = check_real(step, "step (metres)", positive=True)
        delta = ends - starts
        lengths = np.sqrt(np.einsum("ij,ij->i", delta, delta))
        directions = kernel_array(delta / np.where(lengths > 0, lengths, 1.0)[:, None])
        mode = 3 if unknown_is_free else 2
        out = self._march(starts, directions, lengths, step, mode, free_below, occupied_above)
        return out > 0.5

    def _check_rays(self, origins, directions, max_range, step):
        origins = check_points(origins, "origins", n_features=3)
        directions = check_points(directions, "directions", n_features=3)
        if directions.shape != origins.shape:
            raise ValueError(
                f"directions must have the shape of origins {origins.shape}; got "
                f"{directions.shape}."
            )
        norms = np.sqrt(np.einsum("ij,ij->i", directions, directions))
        if np.any(norms == 0) or not np.all(np.isfinite(norms)):
            raise ValueError(
                "directions must be non-zero (and not so large they overflow); ray "
                f"{int(np.argmin(norms))} has a zero direction."
            )
        lengths = np.asarray(max_range, dtype=np.float64)
        if lengths.ndim > 1 or lengths.size not in (1, norms.shape[0]):
            raise ValueError(
                f"max_range must be one number or one per ray ({norms.shape[0]}); got shape "
                f"{lengths.shape}."
            )
        lengths = np.broadcast_to(lengths.reshape(-1), norms.shape)
        if not np.all(np.isfinite(lengths)) or np.any(lengths < 0):
            raise ValueError("max_range must be finite and non-negative (metres).")
        step = check_real(step, "step (metres)", positive=True)
        return origins, kernel_array(directions / norms[:, None]), kernel_array(lengths), step

    def to_octomap(self, path=None, resolution=0.05, *, free_below=0.2, occupied_above=0.8):
        """The map as an OctoMap (``octomap-python``, the ``occupancy`` extra).

        Every voxel of side ``resolution`` that a component reaches is classified at its
        centre (:meth:`classify`); occupied voxels are inserted as hits, free ones as
        misses, unknown ones not at all, so a ROS planner can load the ``.bt`` file.

        Parameters
        ----------
        path : str or path-like or None, default=None
            Where to write the ``.bt`` (binary, free/occupied) file, atomically; None
            writes nothing.
        resolution : float, default=0.05
            Voxel side, metres.
        free_below, occupied_above : float, default=0.2, 0.8
            As for :meth:`classify`.

        Returns
        -------
        tree : octomap.OcTree
        """
        try:
            import octomap
        except ImportError:  # pragma: no cover - the extra is installed in the tests
            raise ImportError(
                "to_octomap needs octomap-python: pip install 'sklearn-ihgmm[occupancy]'."
            ) from None
        resolution = check_real(resolution, "resolution (metres)", positive=True)
        free_below, occupied_above = _check_thresholds(free_below, occupied_above)
        tree = octomap.OcTree(resolution)
        if self.n_components:
            half = np.sqrt(np.diagonal(self.covariances, axis1=1, axis2=2)) * self.reach
            lo = np.floor((self.means - half).min(axis=0) / resolution)
            hi = np.floor((self.means + half).max(axis=0) / resolution)
            n_voxels = int(np.prod(hi - lo + 1))
            if n_voxels > 1 << 27:
                raise ValueError(
                    f"to_octomap would classify {n_voxels:,} voxels of {resolution} m; "
                    "choose a coarser resolution."
                )
            axes = [(np.arange(a, b + 1) + 0.5) * resolution for a, b in zip(lo, hi)]
            for x in axes[0]:  # one slab of voxels at a time: bounded memory
                grid = np.stack(np.meshgrid([x], axes[1], axes[2], indexing="ij"), -1)
                centres = grid.reshape(-1, 3)
                labels = self.classify(centres, free_below, occupied_above)
                for value, label in ((True, 1), (False, 0)):
                    chosen = np.ascontiguousarray(centres[labels == label])
                    if len(chosen):
                        tree.updateNodes(chosen, value, lazy_eval=True)
            tree.updateInnerOccupancy()
        if path is not None:
            import os
            import tempfile

            from .._atomic import write_atomic

            with tempfile.TemporaryDirectory() as tmp:
                name = os.path.join(tmp, "map.bt")
                tree.writeBinary(name.encode())
                with open(name, "rb") as f:
                    write_atomic(path, f.read())
        return tree

    @property
    def n_components(self):
        """Components (occupied and free)."""
        return int(self.masses.shape[0])


def _grid(means, half):
    """(origin, cell, dims, order) of the grid of the boxes ``means +- half``; ``order``
    puts the components in grid order (neighbours near in memory)."""
    if half.shape[0] == 0:
        return np.zeros(3), 1.0, np.ones(3, dtype=np.int64), np.zeros(0, dtype=np.int64)
    lower, upper = means - half, means + half
    origin = lower.min(axis=0)
    extent = upper.max(axis=0) - origin
    # cells of half a typical box: a query meets few boxes, a box lists few cells
    cell = max(_CELL_FACTOR * float(np.median(2 * half.max(axis=1))), 1e-6)
    cell = max(cell, float(extent.max()) / 4096)
    while True:  # coarser until both the cells and the listed pairs fit
        dims = np.floor(extent / cell).astype(np.int64) + 1
        n_items = np.sum(np.prod(np.floor(2 * half / cell) + 2, axis=1))
        if np.prod(dims) <= _MAX_CELLS and n_items <= _MAX_ITEMS:
            break
        cell *= 1.25
    key = np.floor((means - origin) / cell).astype(np.int64)
    order = np.lexsort((key[:, 2], key[:, 1], key[:, 0]))
    return kernel_array(origin), cell, dims, order


def _check_thresholds(free_below, occupied_above):
    free_below = check_real(free_below, "free_below")
    occupied_above = check_real(occupied_above, "occupied_above")
    if not 0.0 <= free_below <= occupied_above <= 1.0:
        raise ValueError(
            "Thresholds must satisfy 0 <= free_below <= occupied_above <= 1; got "
            f"free_below={free_below!r}, occupied_above={occupied_above!r}."
        )
    return free_below, occupied_above
