"""Compile the numba kernels ahead of time, e.g. in a Dockerfile or at deployment.

The kernels are compiled on their first call and cached on disk (see
``_numba_config``), so only the first run after an install pays for it. A
small synthetic scene run through every command's code path (depth image to
points, for uint16 and float images; the three criteria; the accuracy metrics;
fusion; rendering) compiles every kernel those paths call.
"""

import os
import time

__all__ = ["warmup", "cache_dir"]


def cache_dir():
    """Where numba keeps this package's compiled kernels (``NUMBA_CACHE_DIR`` or in tree)."""
    from ._compat import numba_cache_dir

    if numba_cache_dir():
        return numba_cache_dir()
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "_kernels", "__pycache__")


def warmup():
    """Compile (or load from the cache) every kernel the ``ihgmm`` commands use.

    Returns
    -------
    seconds : float
        Time taken: the compile time on a fresh install, about a second once
        the kernels are cached.

    Examples
    --------
    >>> from sklearn_ihgmm.warmup import warmup
    >>> warmup() >= 0
    True
    """
    import numpy as np

    from ._estimator import IHGaussianMixture
    from .camera import Intrinsics
    from .datasets import make_depth_sequence
    from .depth import DepthMapTransformer
    from .fusion import GaussianMixtureMap
    from .metrics import compression_rate, coverage_rate, reconstruction_accuracy
    from .render import render_depth

    start = time.perf_counter()
    seq = make_depth_sequence(2, width=160, height=120, seed=0)
    camera = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    for depth in (seq.depth[0], seq.depth[0].astype(np.float64)):  # PNGs, and float images
        points = DepthMapTransformer.from_intrinsics(camera).fit_transform(depth)
    for criterion in ("E", "aic", "bic"):
        model = IHGaussianMixture(criterion).fit(points)
    reconstruction_accuracy(points, model)
    coverage_rate(points, model)
    compression_rate(points, model)
    fused = GaussianMixtureMap(intrinsics=camera)
    for depth, pose in zip(seq.depth, seq.poses):
        fused.add(depth, pose=pose)
    render_depth(fused, camera.fx, camera.fy, camera.cx, camera.cy, 32, 24, pose=seq.poses[0])
    return time.perf_counter() - start
