"""Termination criteria: when is a split of a node worth keeping?

At every node the hierarchy builds two candidate models of the node's points:
the node kept whole (one Gaussian) and the node split in two (two Gaussians,
each estimated from its child's points, weighted by the child's share). A
criterion gives each candidate a score, **higher is better**, and the split
is kept only when it scores strictly higher (the paper's Eq. 16).

To write your own, subclass :class:`Criterion` and implement ``score``; pass
an instance as ``IHGaussianMixture(criterion=...)``. Keep it a module-level
class with no state changed by ``score``, so that estimators using it can be
cloned and pickled.
"""

import copy

import numpy as np

from ._kernels.gaussian import n_parameters
from ._kernels.grid import SIGMA2
from ._kernels.hierarchy import CRIT_AIC, CRIT_BIC, CRIT_E
from .metrics import counts_from_cells, point_cells

__all__ = ["Criterion", "CandidateModel", "EvaluationIndex", "AIC", "BIC"]


class CandidateModel:
    """A candidate mixture of one node's points, as a criterion sees it.

    Attributes
    ----------
    X : ndarray of shape (n_samples, n_features)
        The node's points (do not modify).
    labels : ndarray of shape (n_samples,)
        Component of each point (all zeros for the unsplit node).
    weights : ndarray of shape (n_components,)
        Share of the node's points in each component.
    means : ndarray of shape (n_components, n_features)
    covariances : ndarray of shape (n_components, n_features, n_features)
        Maximum-likelihood covariances plus ``reg_covar`` on the diagonal.
    precisions_cholesky : ndarray of shape (n_components, n_features, n_features)
        Upper factors ``U`` with ``inv(covariances[k]) = U @ U.T``.
    log_likelihood : float
        Total log-likelihood of ``X`` under the mixture.
    mahalanobis_sq : ndarray of shape (n_samples, n_components)
        Squared Mahalanobis distance of every point to every component.
    grid_size : float
        Cell size of the voxel grid behind ``reconstruction_accuracy``.
    """

    def __init__(
        self,
        X,
        labels,
        weights,
        means,
        covariances,
        precisions_cholesky,
        log_likelihood,
        mahalanobis_sq,
        grid_size,
        cells=None,
    ):
        self.X = X
        self.labels = labels
        self.weights = weights
        self.means = means
        self.covariances = covariances
        self.precisions_cholesky = precisions_cholesky
        self.log_likelihood = float(log_likelihood)
        self.mahalanobis_sq = mahalanobis_sq
        self.grid_size = grid_size
        self._cells = cells  # (cell id of each point, centres of all cells)
        self._voxel_counts = None

    @property
    def n_samples(self):
        """Number of points in the node."""
        return self.X.shape[0]

    @property
    def n_features(self):
        """Dimensionality of the points."""
        return self.X.shape[1]

    @property
    def n_components(self):
        """Number of Gaussians in the candidate (1 or 2)."""
        return self.means.shape[0]

    @property
    def n_parameters(self):
        """Free parameters of a full-covariance mixture: weights, means, covariances."""
        return n_parameters(self.n_components, self.n_features)

    @property
    def mean_log_likelihood(self):
        """Log-likelihood per point."""
        return self.log_likelihood / self.n_samples

    @property
    def voxel_counts(self):
        """:class:`~sklearn_ihgmm.metrics.VoxelCounts` on the node's points.

        Only defined for 3-D points (a ``ValueError`` otherwise).
        """
        if self._voxel_counts is None:
            if self.n_features != 3:
                raise ValueError(
                    "reconstruction accuracy is a voxel measure in 3-D; "
                    f"these points have {self.n_features} features."
                )
            if self._cells is None:
                self._cells = point_cells(self.X, self.grid_size)
            covered = self.mahalanobis_sq.min(axis=1) <= SIGMA2
            self._voxel_counts = counts_from_cells(
                covered,
                *self._cells,
                self.means,
                self.covariances,
                self.precisions_cholesky,
                self.grid_size,
            )
        return self._voxel_counts

    @property
    def reconstruction_accuracy(self):
        """R = 2A / (2A + A_model + A_point) on the node's points (3-D only)."""
        return self.voxel_counts.reconstruction_accuracy

    @property
    def coverage_rate(self):
        """A / (A + A_point) on the node's points (3-D only)."""
        return self.voxel_counts.coverage_rate


class Criterion:
    """Base class of termination criteria.

    Subclasses implement :meth:`score`. A split is kept when the split
    candidate's score is strictly higher than the unsplit one's.

    Attributes
    ----------
    needs_voxels : bool, default=True
        Class attribute. When True the fit prepares the voxel grid once so
        that ``candidate.reconstruction_accuracy`` and ``coverage_rate`` are
        cheap; set it to False in a criterion that never reads them (the grid
        is then built on first use only).

    Examples
    --------
    A criterion that keeps splitting while the mean log-likelihood per point
    gains more than a fixed margin:

    >>> from sklearn_ihgmm.criteria import Criterion
    >>> class LikelihoodGain(Criterion):
    ...     def __init__(self, margin=0.5):
    ...         self.margin = margin
    ...     def score(self, candidate):
    ...         return (candidate.mean_log_likelihood
    ...                 - self.margin * (candidate.n_components - 1))
    """

    needs_voxels = True

    def score(self, candidate):
        """Score a candidate model of a node; higher is better.

        Parameters
        ----------
        candidate : CandidateModel
            The node's points and a one- or two-component model of them.

        Returns
        -------
        score : float
            A real number; ``+inf`` and ``-inf`` are allowed (always / never
            preferred). The fit raises a ValueError naming the criterion for
            a NaN score and a TypeError for a value that is not a real number;
            an exception raised by ``score`` itself propagates unchanged.
        """
        raise NotImplementedError(f"{type(self).__name__} must implement score(candidate).")

    def __repr__(self):
        params = ", ".join(f"{k}={v!r}" for k, v in sorted(vars(self).items()))
        return f"{type(self).__name__}({params})"

    def __eq__(self, other):
        return type(self) is type(other) and vars(self) == vars(other)

    def __hash__(self):
        return hash((type(self), tuple(sorted(vars(self).items()))))


class EvaluationIndex(Criterion):
    """The paper's evaluation index ``E = lambda_h H - lambda_c C + lambda_r R``.

    - ``H`` is the **mean** log-likelihood per point of the node under the
      candidate (the paper's Eq. 11 is the total; see the user guide for why
      the mean is used: the total outgrows the other terms on any node of more
      than a few dozen points).
    - ``C`` is the number of components over the number of points (Eq. 12).
    - ``R`` is the reconstruction accuracy on the node's points (Eq. 14) on
      a grid of ``grid_size``.

    ``R`` is a voxel measure of 3-D space; on data with another number of
    features the index is ``lambda_h H - lambda_c C``.

    Parameters
    ----------
    lambda_h, lambda_c, lambda_r : float, default=1.0, 150.0, 100.0
        Weights of the three terms (the paper's values).
    """

    def __init__(self, lambda_h=1.0, lambda_c=150.0, lambda_r=100.0):
        self.lambda_h = lambda_h
        self.lambda_c = lambda_c
        self.lambda_r = lambda_r

    def score(self, candidate):
        e = (
            self.lambda_h * candidate.mean_log_likelihood
            - self.lambda_c * candidate.n_components / candidate.n_samples
        )
        if candidate.n_features == 3 and self.lambda_r != 0.0:
            e += self.lambda_r * candidate.reconstruction_accuracy
        return e


class AIC(Criterion):
    """Akaike information criterion, ``-2 log L + 2 p``; the score is its negative."""

    needs_voxels = False

    def score(self, candidate):
        return 2.0 * candidate.log_likelihood - 2.0 * candidate.n_parameters


class BIC(Criterion):
    """Bayesian information criterion, ``-2 log L + p log n``; the score is its negative."""

    needs_voxels = False

    def score(self, candidate):
        return 2.0 * candidate.log_likelihood - candidate.n_parameters * np.log(candidate.n_samples)


# The built-in criteria in one table: the name ``IHGaussianMixture(criterion=...)``
# takes, the class, and the code of the hierarchy kernel that runs exactly that class
# without a Python call per node (a subclass takes the Python loop: it may override score).
_BUILTINS = (("E", EvaluationIndex, CRIT_E), ("aic", AIC, CRIT_AIC), ("bic", BIC, CRIT_BIC))
#: Name -> class of the built-in criteria.
BUILTIN_CRITERIA = {name: cls for name, cls, _ in _BUILTINS}
_KERNEL_CODES = {cls: code for _, cls, code in _BUILTINS}


def make_criterion(criterion, lambda_h=1.0, lambda_c=150.0, lambda_r=100.0):
    """The criterion instance of a fit: a copy of a user's, or a built-in by name.

    The lambdas weigh the terms of ``"E"`` (:class:`EvaluationIndex`); AIC and BIC
    have no weights.
    """
    if isinstance(criterion, Criterion):
        return copy.deepcopy(criterion)
    cls = BUILTIN_CRITERIA[criterion]
    return cls(lambda_h, lambda_c, lambda_r) if cls is EvaluationIndex else cls()


def kernel_code(criterion):
    """The hierarchy kernel's code of a built-in criterion (exactly its class), else None."""
    return _KERNEL_CODES.get(type(criterion))
