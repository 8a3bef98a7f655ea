"""Baseline point-cloud-to-GMM methods the benchmark compares IH-GMM against.

All return an object with ``means_``, ``covariances_`` (full) and
``weights_``, which is all :mod:`sklearn_ihgmm.metrics` needs for R and the
coverage rate:

- :func:`flat_em`: scikit-learn ``GaussianMixture(K, covariance_type="full")``.
- :func:`flat_kmeans`: ``KMeans(K, n_init=1)``, one Gaussian per hard cluster.
- :func:`hierarchical_em`: H-EM-GMM in the style of Eckart et al. (2016), a
  binary hierarchy with ``GaussianMixture(2, "full")`` at every split.
- :func:`hierarchical_kmeans`: the same hierarchy with ``KMeans(2, n_init=1)``
  splits.

The hierarchies use the same pretreatment as IH-GMM: Euclidean segments
(:func:`sklearn_ihgmm.depth.euclidean_segments`, 0.3 m) as roots and a
minimum leaf size of 4. A split is kept when the BIC of the two-component
model on the node's points is lower than that of one Gaussian. Every leaf
becomes one Gaussian fitted to its points (as in IH-GMM), weighted by its
share of the points.
"""

import warnings

import numpy as np
from scipy.special import logsumexp
from sklearn.cluster import KMeans
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture

from sklearn_ihgmm.depth import euclidean_segments

REG_COVAR = 1e-6  # as IHGaussianMixture's default
SEGMENT_DISTANCE = 0.3
MIN_SAMPLES_LEAF = 4

__all__ = ["Mixture", "flat_em", "flat_kmeans", "hierarchical_em", "hierarchical_kmeans"]


class Mixture:
    """A fitted full-covariance mixture: just the arrays the metrics read."""

    def __init__(self, weights, means, covariances):
        self.weights_ = np.asarray(weights, dtype=np.float64)
        self.means_ = np.asarray(means, dtype=np.float64)
        self.covariances_ = np.asarray(covariances, dtype=np.float64)

    @property
    def n_components_(self):
        return self.means_.shape[0]


# ------------------------------------------------------------ Gaussian helpers
def gaussian(X):
    """Maximum-likelihood mean and covariance (+ REG_COVAR) of the rows of X."""
    mean = X.mean(axis=0)
    diff = X - mean
    cov = diff.T @ diff / X.shape[0]
    cov.flat[:: X.shape[1] + 1] += REG_COVAR
    return mean, cov


def log_gaussian(X, mean, cov):
    """log N(x | mean, cov) of every row of X."""
    chol = np.linalg.cholesky(cov)
    z = np.linalg.solve(chol, (X - mean).T)
    log_det = 2.0 * np.log(np.diag(chol)).sum()
    return -0.5 * (X.shape[1] * np.log(2 * np.pi) + log_det + (z * z).sum(axis=0))


def n_parameters(k, d):
    """Free parameters of a k-component full-covariance mixture in d dimensions."""
    return k * d + k * d * (d + 1) // 2 + k - 1


def bic_from_log_lik(log_lik, k, n, d):
    return -2.0 * log_lik + n_parameters(k, d) * np.log(n)


def mixture_from_groups(X, groups):
    """A Mixture with one Gaussian per non-empty group of row indices."""
    groups = [g for g in groups if len(g)]
    stats = [gaussian(X[g]) for g in groups]
    return Mixture(
        [len(g) / len(X) for g in groups],
        [m for m, _ in stats],
        [c for _, c in stats],
    )


def label_groups(labels):
    """Row indices of each distinct label, in label order."""
    order = np.argsort(labels, kind="stable")
    return np.split(order, np.flatnonzero(np.diff(labels[order])) + 1)


def gaussians_from_labels(X, labels):
    """A Mixture with one Gaussian per non-empty label, weighted by its share."""
    return mixture_from_groups(X, label_groups(labels))


def hard_mixture_log_lik(X, labels):
    """Log-likelihood of X under the mixture of its labelled clusters' Gaussians."""
    mix = gaussians_from_labels(X, labels)
    log_prob = np.stack(
        [
            np.log(w) + log_gaussian(X, m, c)
            for w, m, c in zip(mix.weights_, mix.means_, mix.covariances_)
        ],
        axis=1,
    )
    return float(logsumexp(log_prob, axis=1).sum())


# ------------------------------------------------------------------ flat ones
def flat_em(X, k, random_state=0):
    """scikit-learn EM with k full-covariance components (k-means initialised)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return GaussianMixture(
            n_components=k,
            covariance_type="full",
            reg_covar=REG_COVAR,
            random_state=random_state,
        ).fit(X)


def flat_kmeans(X, k, random_state=0):
    """KMeans(k, n_init=1), then one Gaussian per hard cluster."""
    labels = KMeans(n_clusters=k, n_init=1, random_state=random_state).fit_predict(X)
    return gaussians_from_labels(X, labels)


# ------------------------------------------------------------- hierarchies
def _split_em(Xn, random_state):
    """(labels, BIC) of a two-component EM fit of the node."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        gm = GaussianMixture(
            n_components=2,
            covariance_type="full",
            reg_covar=REG_COVAR,
            random_state=random_state,
        ).fit(Xn)
    return gm.predict(Xn), gm.bic(Xn)


def _split_kmeans(Xn, random_state):
    """(labels, BIC) of a two-means split, BIC of its hard-assignment Gaussians."""
    labels = KMeans(n_clusters=2, n_init=1, random_state=random_state).fit_predict(Xn)
    if np.bincount(labels, minlength=2).min() == 0:
        return labels, np.inf
    n, d = Xn.shape
    return labels, bic_from_log_lik(hard_mixture_log_lik(Xn, labels), 2, n, d)


def _hierarchy(X, split, random_state):
    leaves = []
    segments = euclidean_segments(X, SEGMENT_DISTANCE)
    stack = list(reversed(label_groups(segments)))
    while stack:
        idx = stack.pop()
        Xn = X[idx]
        n, d = Xn.shape
        if n >= 2 * MIN_SAMPLES_LEAF:
            labels, bic_two = split(Xn, random_state)
            counts = np.bincount(labels, minlength=2)
            mean, cov = gaussian(Xn)
            bic_one = bic_from_log_lik(log_gaussian(Xn, mean, cov).sum(), 1, n, d)
            if counts.min() >= MIN_SAMPLES_LEAF and bic_two < bic_one:
                stack.extend([idx[labels == 1], idx[labels == 0]])
                continue
        leaves.append(idx)
    return mixture_from_groups(X, leaves)


def hierarchical_em(X, random_state=0):
    """H-EM-GMM: binary EM splits with a BIC stop, per Euclidean segment."""
    return _hierarchy(np.asarray(X, dtype=np.float64), _split_em, random_state)


def hierarchical_kmeans(X, random_state=0):
    """H-K-means: binary 2-means splits with a BIC stop, per Euclidean segment."""
    return _hierarchy(np.asarray(X, dtype=np.float64), _split_kmeans, random_state)
