"""Real-time compression of depth maps into Gaussian mixture models (IH-GMM)."""

from ._estimator import IHGaussianMixture
from .criteria import AIC, BIC, CandidateModel, Criterion, EvaluationIndex

__version__ = "0.1.0.dev0"

__all__ = [
    "IHGaussianMixture",
    "Criterion",
    "CandidateModel",
    "EvaluationIndex",
    "AIC",
    "BIC",
    "__version__",
]
