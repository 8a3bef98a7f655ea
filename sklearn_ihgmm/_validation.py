"""Per-call validation shortcuts: ``validate_data`` for a bare array, checked parameters."""

import numpy as np

_PLAIN_TYPES = (int, float, str, bool, type(None), np.integer, np.floating)
_VALID_PARAMS = set()  # keys of parameter sets that passed validation


def plain_params_key(estimator):
    """A hashable key of the constrained parameters, or None if one is not a plain value."""
    key = [type(estimator)]
    for name in estimator._parameter_constraints:
        value = getattr(estimator, name, None)
        if not isinstance(value, _PLAIN_TYPES):
            return None
        key.append((name, type(value), value))
    return tuple(key)


def validate_params_once(estimator, validate):
    """Run ``validate()`` (scikit-learn's ``_validate_params``) unless these plain
    parameter values passed it before.

    Checking a dozen parameters against their constraints costs about 0.05-0.1 ms,
    several per cent of a TUM frame's budget. Values are compared by type and value,
    so a changed parameter (``set_params``) is checked again; non-plain values
    (arrays, objects) are always checked.
    """
    key = plain_params_key(estimator)
    if key is not None and key in _VALID_PARAMS:
        return
    validate()
    if key is not None:
        if len(_VALID_PARAMS) >= 256:
            _VALID_PARAMS.clear()
        _VALID_PARAMS.add(key)


def bare_array_checked(estimator, X, *, reset):
    """Whether ``validate_data(estimator, X, reset=reset, skip_check_array=True)`` can be skipped.

    True for a 2-D ndarray when the estimator has no feature names and, unless
    ``reset``, ``X`` has the fitted width; ``n_features_in_`` is then set as
    ``validate_data`` would set it. Detecting dataframes costs about 0.03 ms a
    call, 1.5 % of a TUM frame's budget. False means: take ``validate_data``,
    which also gives scikit-learn's own messages for a wrong width.
    """
    if not (
        type(X) is np.ndarray
        and X.ndim == 2
        and getattr(estimator, "feature_names_in_", None) is None
        and (reset or X.shape[1] == getattr(estimator, "n_features_in_", None))
    ):
        return False
    if reset:
        estimator.n_features_in_ = X.shape[1]
    return True
