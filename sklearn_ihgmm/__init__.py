"""Real-time compression of depth maps into Gaussian mixture models (IH-GMM)."""

import importlib
import importlib.util

from ._numba_config import configure_numba_cache

configure_numba_cache()  # before any kernel is decorated: each picks its cache folder then

__version__ = "0.1.0.dev0"

#: Each public name and the module that defines it. They are imported on first use
#: (PEP 562), so that ``import sklearn_ihgmm`` and the ``ihgmm`` command start without
#: importing scikit-learn, and a first run starts its parallel compile
#: a second earlier (see :mod:`sklearn_ihgmm.warmup`).
_PUBLIC = {
    "IHGaussianMixture": "_estimator",
    "DepthMapTransformer": "depth",
    "Intrinsics": "camera",
    "depth_to_points": "depth",
    "voxel_filter": "depth",
    "euclidean_segments": "segmentation",
    "GaussianMixtureMap": "maps",
    "render_depth": "render",
    "register": "registration",
    "track": "registration",
    "to_trimesh": "mesh",
    "Criterion": "criteria",
    "CandidateModel": "criteria",
    "EvaluationIndex": "criteria",
    "AIC": "criteria",
    "BIC": "criteria",
}

__all__ = [*_PUBLIC, "__version__"]


def __getattr__(name):
    if name in _PUBLIC:
        value = getattr(importlib.import_module(f".{_PUBLIC[name]}", __name__), name)
    elif importlib.util.find_spec(f"{__name__}.{name}") is not None:  # a submodule
        value = importlib.import_module(f".{name}", __name__)
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # once: later lookups do not come here
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
