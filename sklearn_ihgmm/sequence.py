"""Compressing many frames: in order, in parallel, with a progress bar.

The kernels release the GIL, so frames run side by side in threads with no
copying of depth images between processes; joblib's other backends (loky
processes, or dask for a cluster via ``joblib.parallel_config(backend="dask")``)
work too.
"""

import sys
import time
from dataclasses import dataclass

import numpy as np
from joblib import Parallel, delayed
from sklearn.base import clone

__all__ = ["CompressedFrame", "compress_frames", "progress"]


@dataclass(frozen=True, eq=False)
class CompressedFrame:
    """One compressed depth frame.

    Attributes
    ----------
    index : int
        Position of the frame in the input.
    model : IHGaussianMixture
        The fitted mixture of the frame's filtered points (camera frame).
    n_points : int
        Filtered points the mixture models.
    seconds : float
        Time from depth image to fitted mixture.
    """

    index: int
    model: object
    n_points: int
    seconds: float


def progress(items, label, *, total=None, enabled=None):
    """Yield ``items``, drawing a progress bar on stderr.

    Parameters
    ----------
    items : iterable
    label : str
        Shown before the bar.
    total : int, default=None
        Number of items, when ``items`` has no length.
    enabled : bool, default=None
        Draw the bar; by default only when stderr is a terminal.
    """
    total = len(items) if total is None else total
    show = (sys.stderr.isatty() if enabled is None else enabled) and total > 1
    done = 0
    for item in items:
        if show:
            filled = int(30 * done / total)
            print(f"\r{label} [{'#' * filled}{'.' * (30 - filled)}] {done}/{total}",
                  end="", file=sys.stderr, flush=True)
        yield item
        done += 1
    if show:
        print(f"\r{label} [{'#' * 30}] {done}/{total}", file=sys.stderr)


def _compress_one(index, depth, transformer, estimator):
    start = time.perf_counter()
    points = transformer.fit_transform(depth)
    model = estimator.fit(points)
    return CompressedFrame(index, model, points.shape[0], time.perf_counter() - start)


def compress_frames(depths, intrinsics, *, estimator=None, voxel_size=0.1, n_jobs=None,
                    prefer="threads", show_progress=None):
    """Compress a sequence of depth images, each into its own mixture.

    Parameters
    ----------
    depths : iterable of ndarray of shape (H, W)
        Depth images as stored (or ``DepthFrame`` objects from
        :func:`sklearn_ihgmm.io.read_tum_folder`).
    intrinsics : Intrinsics or str
        The camera, or a preset name such as ``"tum_fr1"``.
    estimator : IHGaussianMixture, default=None
        Cloned for every frame; ``IHGaussianMixture()`` when None.
    voxel_size : float, default=0.1
        Voxel filter, metres.
    n_jobs : int, default=None
        Frames compressed at once (joblib; -1 for all cores).
    prefer : {"threads", "processes"}, default="threads"
        joblib's backend hint; threads suit the GIL-free kernels.
    show_progress : bool, default=None
        Progress bar on stderr; by default when stderr is a terminal.

    Returns
    -------
    frames : list of CompressedFrame
        In input order.

    Examples
    --------
    >>> from sklearn_ihgmm.datasets import make_depth_sequence
    >>> from sklearn_ihgmm.camera import Intrinsics
    >>> from sklearn_ihgmm.sequence import compress_frames
    >>> seq = make_depth_sequence(2, width=160, height=120, seed=0)
    >>> camera = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    >>> out = compress_frames(seq.depth, camera, n_jobs=2)
    >>> [f.index for f in out]
    [0, 1]
    """
    from ._estimator import IHGaussianMixture
    from .camera import Intrinsics
    from .depth import DepthMapTransformer

    camera = Intrinsics.coerce(intrinsics)
    transformer = DepthMapTransformer.from_intrinsics(camera, voxel_size=voxel_size)
    estimator = IHGaussianMixture() if estimator is None else estimator
    images = [getattr(d, "depth", d) for d in depths]
    jobs = (delayed(_compress_one)(i, np.asarray(d), clone(transformer), clone(estimator))
            for i, d in enumerate(images))
    results = Parallel(n_jobs=n_jobs, prefer=prefer, return_as="generator")(jobs)
    return list(progress(results, "compress", total=len(images), enabled=show_progress))
