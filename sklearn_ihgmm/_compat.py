"""The private scikit-learn and numba API the package relies on, in one place.

Every use of a private name of scikit-learn or numba goes through this module, so
that a release that moves one needs a change here only. The versions these names
are tested with are the ranges of ``scikit-learn`` and ``numba`` in
``pyproject.toml`` (upper bounds included: the next minor release is untested);
``tests/test_compat.py`` fails, naming the range, when the installed versions lie
outside it. Where a name has a public equivalent or a safe fallback, the shim
uses it when the private one is missing; otherwise the import fails with a message
naming the supported range.

scikit-learn (imported on first use of one of these names, so that the numba half
serves the package's import without importing scikit-learn)
    ``_fit_context`` (parameter validation around ``fit``), ``_param_validation``
    (``Interval``, ``StrOptions``, ``HasMethods``, ``InvalidParameterError``: the
    constraint language of ``_parameter_constraints``), ``_check_feature_names_in``,
    and the
    ``BaseEstimator._validate_params`` method (called through
    :func:`check_parameters`; ``IHGaussianMixture`` overrides it to remember valid
    parameter sets, which ``_fit_context`` then calls).
numba (imported lazily: :mod:`sklearn_ihgmm._numba_config` runs before numba is)
    ``numba.core.caching.IndexDataCacheFile`` (its ``_load_index`` and
    ``_load_data`` are wrapped to treat corrupt cache files as misses),
    ``numba.core.config`` (``reload_config``, ``CACHE_DIR``, ``CPU_FEATURES``,
    ``ENABLE_AVX``) and ``numba.core.event``
    (the CLI's one-line compile notice).
"""

import sys

import numpy as np

# scikit-learn's names, imported on first use (see __getattr__ below)
_SKLEARN_NAMES = (
    "HasMethods",
    "Interval",
    "InvalidParameterError",
    "StrOptions",
    "check_feature_names_in",
    "fit_context",
)

__all__ = [
    *_SKLEARN_NAMES,
    "check_parameters",
    "numba_cache_dir",
    "numba_cache_file_class",
    "numba_cpu_settings",
    "numba_event_module",
    "reload_numba_config",
]

#: Where the supported ranges are written (and tested).
SUPPORTED = "the ranges of scikit-learn and numba in sklearn-ihgmm's pyproject.toml"


def _missing(what, exc):
    import sklearn

    return ImportError(
        f"sklearn-ihgmm needs {what}, which scikit-learn {sklearn.__version__} does not "
        f"provide ({exc}); install a scikit-learn within {SUPPORTED}."
    )


# -------------------------------------------------------------- scikit-learn
# Imported on first use (the module's __getattr__): the numba half is needed before
# any kernel is decorated, and scikit-learn (about a second) would delay the start of
# a first run's parallel compile (see sklearn_ihgmm.warmup).


def __getattr__(name):
    if name in _SKLEARN_NAMES:
        globals().update(_sklearn_names())
        return globals()[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def _sklearn_names():
    try:
        from sklearn.utils._param_validation import (
            HasMethods,
            Interval,
            InvalidParameterError,
            StrOptions,
        )
    except ImportError as exc:  # pragma: no cover - outside the supported range
        raise _missing("sklearn.utils._param_validation (Interval, StrOptions)", exc) from None
    try:
        from sklearn.base import _fit_context as fit_context
    except ImportError:  # pragma: no cover - outside the supported range
        fit_context = _fit_context_fallback
    try:
        from sklearn.utils.validation import (
            _check_feature_names_in as check_feature_names_in,
        )
    except ImportError:  # pragma: no cover - outside the supported range
        check_feature_names_in = _check_feature_names_in_fallback
    return {
        "HasMethods": HasMethods,
        "Interval": Interval,
        "InvalidParameterError": InvalidParameterError,
        "StrOptions": StrOptions,
        "check_feature_names_in": check_feature_names_in,
        "fit_context": fit_context,
    }


def _fit_context_fallback(*, prefer_skip_nested_validation):
    """Fallback of scikit-learn's ``_fit_context``: validate the parameters, then fit."""
    import functools

    del prefer_skip_nested_validation  # nested validation is always on here

    def decorator(fit_method):
        @functools.wraps(fit_method)
        def wrapper(estimator, *args, **kwargs):
            estimator._validate_params()
            return fit_method(estimator, *args, **kwargs)

        return wrapper

    return decorator


def _check_feature_names_in_fallback(estimator, input_features=None):
    """Fallback of scikit-learn's ``_check_feature_names_in`` (its documented rules)."""
    names = getattr(estimator, "feature_names_in_", None)
    if input_features is not None:
        input_features = np.asarray(input_features, dtype=object)
        if names is not None and not np.array_equal(names, input_features):
            raise ValueError("input_features is not equal to feature_names_in_")
        n = getattr(estimator, "n_features_in_", None)
        if n is not None and len(input_features) != n:
            raise ValueError(
                f"input_features should have length equal to number of features ({n}), "
                f"got {len(input_features)}"
            )
        return input_features
    if names is not None:
        return names
    n = getattr(estimator, "n_features_in_", None)
    if n is None:
        raise ValueError("Unable to generate feature names without n_features_in_")
    return np.asarray([f"x{i}" for i in range(n)], dtype=object)


def check_parameters(estimator):
    """Check an estimator's constructor parameters against its ``_parameter_constraints``
    (scikit-learn's ``InvalidParameterError``, a ValueError, if one is wrong)."""
    estimator._validate_params()


# --------------------------------------------------------------------- numba
def numba_cache_file_class():
    """``numba.core.caching.IndexDataCacheFile``, or None when numba moved it."""
    try:
        from numba.core.caching import IndexDataCacheFile
    except ImportError:
        return None
    return IndexDataCacheFile


def numba_event_module():
    """``numba.core.event`` (compilation events, for the CLI's compile notice), or None."""
    try:
        from numba.core import event
    except ImportError:
        return None
    return event


def numba_cache_dir():
    """``NUMBA_CACHE_DIR`` as numba reads it (``numba.core.config.CACHE_DIR``), or ''."""
    from numba.core import config

    return getattr(config, "CACHE_DIR", "") or ""


def numba_cpu_settings():
    """``(NUMBA_CPU_FEATURES, NUMBA_ENABLE_AVX)`` as numba reads them
    (``numba.core.config.CPU_FEATURES``: None or a string such as ``"+avx2,-avx512dq"``)."""
    from numba.core import config

    return getattr(config, "CPU_FEATURES", None), bool(getattr(config, "ENABLE_AVX", True))


def reload_numba_config():
    """Make an imported numba re-read its ``NUMBA_*`` environment variables (else no-op)."""
    config = sys.modules.get("numba.core.config")
    if config is not None and hasattr(config, "reload_config"):
        config.reload_config()


def numba_has_cached_code(dispatcher, first_arg=None):
    """Whether numba's on-disk cache holds machine code of ``dispatcher`` for this CPU.

    With ``first_arg`` (a numba type as text, e.g. ``"array(float64, 2d, C)"``),
    only code compiled for that first argument counts. True or False; None when
    numba's cache internals (``_cache._cache_file``, ``magic_tuple``) are not where
    numba 0.59-0.68 keeps them. An index written for older source, another numba
    or another CPU does not count.
    """
    try:
        index = dispatcher._cache._cache_file._load_index()
        magic = dispatcher.targetctx.codegen().magic_tuple()
    except (AttributeError, OSError, EOFError, ValueError, TypeError):
        return None

    def counts(key):
        if not (isinstance(key, tuple) and len(key) > 1 and key[1] == magic):
            return False
        return first_arg is None or (len(key[0]) > 0 and str(key[0][0]) == first_arg)

    return any(counts(key) for key in index)
