"""What ``validate_data`` does for a bare array, without its dataframe detection."""

import numpy as np


def bare_array_checked(estimator, X, *, reset):
    """Whether ``validate_data(estimator, X, reset=reset, skip_check_array=True)`` can be skipped.

    True for a 2-D ndarray when the estimator has no feature names and, unless
    ``reset``, ``X`` has the fitted width; ``n_features_in_`` is then set as
    ``validate_data`` would set it. Detecting dataframes costs about 0.03 ms a
    call, 1.5 % of a TUM frame's budget. False means: take ``validate_data``,
    which also gives scikit-learn's own messages for a wrong width.
    """
    if not (type(X) is np.ndarray and X.ndim == 2
            and getattr(estimator, "feature_names_in_", None) is None
            and (reset or X.shape[1] == getattr(estimator, "n_features_in_", None))):
        return False
    if reset:
        estimator.n_features_in_ = X.shape[1]
    return True
