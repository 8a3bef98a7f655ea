"""Real-time compression of depth maps into Gaussian mixture models (IH-GMM)."""

from ._numba_config import configure_numba_cache

configure_numba_cache()  # before any kernel is decorated: each picks its cache folder then

from ._estimator import IHGaussianMixture
from .camera import Intrinsics
from .criteria import AIC, BIC, CandidateModel, Criterion, EvaluationIndex
from .depth import DepthMapTransformer, depth_to_points, voxel_filter
from .fusion import GaussianMixtureMap
from .mesh import to_trimesh
from .registration import register, track
from .render import render_depth
from .segmentation import euclidean_segments

__version__ = "0.1.0.dev0"

__all__ = [
    "IHGaussianMixture",
    "DepthMapTransformer",
    "Intrinsics",
    "depth_to_points",
    "voxel_filter",
    "euclidean_segments",
    "GaussianMixtureMap",
    "render_depth",
    "register",
    "track",
    "to_trimesh",
    "Criterion",
    "CandidateModel",
    "EvaluationIndex",
    "AIC",
    "BIC",
    "__version__",
]
