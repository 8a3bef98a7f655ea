"""Choosing parameters: scorers for GridSearchCV, and a search over many frames.

A depth frame is one fit. ``GridSearchCV`` cross-validates within one point
cloud (held-out points of the same frame); :class:`FrameGridSearch` instead
fits every setting to every frame of a set and keeps the one that does best
over all of them, optionally within a byte budget -- one setting for a robot's
whole sequence.
"""

import time

import numpy as np
from joblib import Parallel, delayed
from sklearn.base import clone
from sklearn.model_selection import ParameterGrid

from .metrics import compression_rate, coverage_rate, reconstruction_accuracy

__all__ = ["reconstruction_scorer", "coverage_scorer", "FrameGridSearch"]


def _points_and_mixture(estimator, X):
    """The points a fitted estimator or pipeline models, and its mixture step."""
    if hasattr(estimator, "steps"):  # a Pipeline: pretreatment first
        return estimator[:-1].transform(X), estimator[-1]
    return X, estimator


def reconstruction_scorer(estimator, X, y=None):
    """Scorer: reconstruction accuracy R of a fitted model on ``X``.

    Works with an :class:`~sklearn_ihgmm.IHGaussianMixture` and with a pipeline
    ending in one (``X`` then goes through the pipeline's pretreatment). The
    grid is the mixture's ``grid_size``. Pass it as ``scoring=`` to
    :class:`~sklearn.model_selection.GridSearchCV`.

    Parameters
    ----------
    estimator : fitted estimator or Pipeline
    X : array-like
        Points, or what the pipeline's first step takes.
    y : None
        Ignored.

    Returns
    -------
    R : float
    """
    points, mixture = _points_and_mixture(estimator, X)
    return reconstruction_accuracy(points, mixture, getattr(mixture, "grid_size", 0.1))


def coverage_scorer(estimator, X, y=None):
    """Scorer: coverage rate of a fitted model on ``X`` (see :func:`reconstruction_scorer`).

    Parameters
    ----------
    estimator : fitted estimator or Pipeline
    X : array-like
        Points, or what the pipeline's first step takes.
    y : None
        Ignored.

    Returns
    -------
    coverage : float
    """
    points, mixture = _points_and_mixture(estimator, X)
    return coverage_rate(points, mixture, getattr(mixture, "grid_size", 0.1))


def _fit_and_score(estimator, params, frame, scoring):
    est = clone(estimator).set_params(**params)
    start = time.perf_counter()
    est.fit(frame)
    elapsed = time.perf_counter() - start
    points, mixture = _points_and_mixture(est, frame)
    return (scoring(est, frame), compression_rate(points, mixture), mixture.n_components_, elapsed)


class FrameGridSearch:
    """Fit every parameter setting to every frame; keep the best setting overall.

    Parameters
    ----------
    estimator : IHGaussianMixture or Pipeline
        A pipeline such as ``make_pipeline(DepthMapTransformer(...),
        IHGaussianMixture())`` takes depth images as frames; a bare
        estimator takes point clouds.
    param_grid : dict or list of dicts
        As for :class:`~sklearn.model_selection.GridSearchCV` (use
        ``"ihgaussianmixture__lambda_c"`` names inside a pipeline).
    scoring : callable, default=None
        ``scoring(fitted_estimator, frame) -> float``, higher is better;
        :func:`reconstruction_scorer` when None.
    max_compression : float, default=None
        Byte budget: only settings whose mean compression rate (mixture bytes
        over filtered-point bytes) is at most this can be chosen.
    n_jobs : int, default=None
        Parallel fits (joblib).

    Attributes
    ----------
    cv_results_ : dict of ndarrays
        ``params``, ``mean_score``, ``std_score``, ``mean_compression``,
        ``mean_n_components``, ``mean_fit_time``, ``rank_score`` (1 is best
        among the settings within the budget; settings over it rank last),
        one entry per setting.
    best_index_ : int
    best_params_ : dict
    best_score_ : float

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm import IHGaussianMixture
    >>> from sklearn_ihgmm.model_selection import FrameGridSearch
    >>> rng = np.random.default_rng(0)
    >>> frames = [np.c_[rng.uniform(0, 2, (400, 2)), rng.normal(0, 0.01, 400)]
    ...           for _ in range(3)]
    >>> search = FrameGridSearch(IHGaussianMixture(), {"lambda_c": [50.0, 500.0]},
    ...                          max_compression=0.25).fit(frames)
    >>> sorted(search.best_params_)
    ['lambda_c']
    """

    def __init__(self, estimator, param_grid, *, scoring=None, max_compression=None, n_jobs=None):
        self.estimator = estimator
        self.param_grid = param_grid
        self.scoring = scoring
        self.max_compression = max_compression
        self.n_jobs = n_jobs

    def fit(self, frames):
        """Fit every setting to every frame.

        Parameters
        ----------
        frames : sequence
            Point clouds (n_i, 3), or depth images for a pipeline.

        Returns
        -------
        self : FrameGridSearch
        """
        frames = list(frames)
        if not frames:
            raise ValueError("frames is empty: pass at least one point cloud or depth image.")
        scoring = reconstruction_scorer if self.scoring is None else self.scoring
        settings = list(ParameterGrid(self.param_grid))
        jobs = [(p, f) for p in settings for f in frames]
        out = Parallel(n_jobs=self.n_jobs)(
            delayed(_fit_and_score)(self.estimator, p, f, scoring) for p, f in jobs
        )
        table = np.array(out, dtype=np.float64).reshape(len(settings), len(frames), 4)
        score, rate = table[..., 0], table[..., 1]
        results = {
            "params": settings,
            "mean_score": score.mean(1),
            "std_score": score.std(1),
            "mean_compression": rate.mean(1),
            "mean_n_components": table[..., 2].mean(1),
            "mean_fit_time": table[..., 3].mean(1),
        }
        eligible = np.ones(len(settings), dtype=bool)
        if self.max_compression is not None:
            eligible = results["mean_compression"] <= self.max_compression
        if not eligible.any():
            raise ValueError(
                f"no setting meets max_compression={self.max_compression}: the smallest mean "
                f"compression rate was {results['mean_compression'].min():.3f}. Raise the "
                "budget or add settings with larger lambda_c."
            )
        scored = eligible & ~np.isnan(results["mean_score"])
        if not scored.any():
            raise ValueError(
                "scoring returned NaN for every setting"
                + (" within max_compression" if self.max_compression is not None else "")
                + "; check the scoring function on these frames."
            )
        key = np.where(scored, results["mean_score"], -np.inf)
        order = np.argsort(-key, kind="stable")
        rank = np.empty(len(settings), dtype=np.int64)
        rank[order] = np.arange(1, len(settings) + 1)
        results["rank_score"] = rank
        self.cv_results_ = results
        self.best_index_ = int(order[0])
        self.best_params_ = settings[self.best_index_]
        self.best_score_ = float(results["mean_score"][self.best_index_])
        return self
