"""Compressing many frames: in order, in parallel, with a progress bar.

The kernels release the GIL, so frames run side by side in threads with no
copying of depth images between processes; joblib's other backends (loky
processes) work too. Past one machine, ``scheduler=`` runs the frames on the
workers of a Dask cluster (``dask.distributed``, through joblib's dask backend);
frames given as file paths are then read by the workers themselves.

A frame that cannot be compressed (no valid pixel, wrong shape, ...) stops the
run with a :class:`FrameError` that names the frame's index (and file, for
frames read from disk) and the cause; with ``return_as="generator"`` the frames
before it have been yielded already, so a caller can keep them.
"""

import contextlib
import os
import sys
import time
from dataclasses import dataclass

import numpy as np
from joblib import Parallel, delayed, parallel_config
from sklearn.base import clone

__all__ = ["CompressedFrame", "FrameError", "compress_frames", "progress"]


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


class FrameError(ValueError):
    """A frame of :func:`compress_frames` could not be compressed.

    Attributes
    ----------
    index : int
        Position of the frame in the input.
    path : str or None
        The frame's file, when the input was a ``DepthFrame``.
    reason : str
        What went wrong (the message of the original error, which is chained
        as ``__cause__``).
    """

    def __init__(self, index, path, reason):
        where = f"frame {index}" + (f" ({path})" if path else "")
        super().__init__(f"{where}: {reason}")
        self.index, self.path, self.reason = index, path, reason

    def __reduce__(self):  # picklable, so it crosses process boundaries (loky)
        return type(self), (self.index, self.path, self.reason)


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
            print(
                f"\r{label} [{'#' * filled}{'.' * (30 - filled)}] {done}/{total}",
                end="",
                file=sys.stderr,
                flush=True,
            )
        yield item
        done += 1
    if show:
        print(f"\r{label} [{'#' * 30}] {done}/{total}", file=sys.stderr)


def _points(depth, transformer, fitted):
    """Voxel means of ``depth``; ``fitted`` holds transformers fitted per image width.

    Fitting only checks the parameters and the image, so one fitted transformer
    serves every frame of its width (transform only reads it, from any
    thread): about 0.2 ms of Python less per frame, which threads would
    otherwise take turns at.
    """
    depth = np.asarray(depth)
    width = depth.shape[1] if depth.ndim == 2 else None
    fitted_one = fitted.get(width)
    if fitted_one is None:
        fitted_one = clone(transformer).fit(depth)  # the clear errors of fit, if any
        fitted[width] = fitted_one
    points = fitted_one.transform(depth)
    if points.shape[0] == 0:  # no valid pixel: let fit say so
        clone(transformer).fit(depth)
    return points


def _compress_one(index, path, depth, transformer, estimator, fitted):
    start = time.perf_counter()
    try:
        if depth is None:  # a file path: read where the frame runs (a Dask worker, say)
            from .io import read_depth_png

            depth = read_depth_png(path)
        points = _points(depth, transformer, fitted)
        model = estimator.fit(points)
    except ValueError as exc:
        raise FrameError(index, path, str(exc)) from exc
    except Exception as exc:  # MemoryError, ...: keep the type, say which frame
        if hasattr(exc, "add_note"):  # Python 3.11+
            exc.add_note(f"while compressing frame {index}" + (f" ({path})" if path else ""))
        raise
    return CompressedFrame(index, model, points.shape[0], time.perf_counter() - start)


def _frame_source(item):
    """(path or None, depth image or None) of one input item; a path is read later."""
    if isinstance(item, (str, os.PathLike)):
        return os.fspath(item), None
    return getattr(item, "path", None), getattr(item, "depth", item)


def _dask_client(scheduler, stack):
    """The ``distributed.Client`` of ``scheduler`` (an address or a Client); a client
    opened here is closed by ``stack``."""
    try:
        from dask.distributed import Client
    except ImportError:
        raise ImportError(
            "scheduler= runs the frames on a Dask cluster, which needs dask.distributed: "
            "pip install 'sklearn-ihgmm[dask]' (or pip install 'dask[distributed]')."
        ) from None
    if isinstance(scheduler, Client):
        return scheduler
    if not isinstance(scheduler, str):
        raise ValueError(
            "scheduler must be the address of a Dask scheduler (e.g. 'tcp://10.0.0.1:8786') "
            f"or a dask.distributed.Client, got {type(scheduler).__name__} {scheduler!r:.60}."
        )
    try:
        client = Client(scheduler, set_as_default=False, timeout=30)
    except (OSError, ValueError, TypeError) as exc:
        raise ValueError(
            f"scheduler={scheduler!r}: cannot reach a Dask scheduler there ({exc}). Give "
            "the address that 'dask scheduler' prints, e.g. 'tcp://10.0.0.1:8786'."
        ) from None
    stack.callback(client.close)
    return client


def compress_frames(
    depths,
    intrinsics,
    *,
    estimator=None,
    voxel_size=0.1,
    pixel_stride=1,
    n_jobs=None,
    prefer="threads",
    scheduler=None,
    show_progress=None,
    return_as="list",
    min_depth=0.0,
    max_depth=None,
):
    """Compress a sequence of depth images, each into its own mixture.

    Parameters
    ----------
    depths : iterable of ndarray of shape (H, W), DepthFrame or path
        Depth images as stored, ``DepthFrame`` objects from
        :func:`sklearn_ihgmm.io.read_tum_folder`, or paths of 16-bit depth PNGs
        (str or path-like), each read by :func:`~sklearn_ihgmm.io.read_depth_png`
        only when its frame runs, where it runs: thousands of frames need not fit
        in memory, and cluster workers read them from a shared file system.
    intrinsics : Intrinsics or str
        The camera, or a preset name such as ``"tum_fr1"``.
    estimator : IHGaussianMixture, default=None
        Cloned for every frame; ``IHGaussianMixture()`` when None.
    voxel_size : float, default=0.1
        Voxel filter, metres.
    pixel_stride : int, default=1
        Read every ``pixel_stride``-th pixel of every ``pixel_stride``-th row
        (a speed option, see :class:`~sklearn_ihgmm.depth.DepthMapTransformer`).
    n_jobs : int, default=None
        Frames compressed at once (joblib; -1 for all cores).
    prefer : {"threads", "processes"}, default="threads"
        joblib's backend hint; threads suit the GIL-free kernels.
    scheduler : str, dask.distributed.Client or None, default=None
        Run the frames on a Dask cluster: the address of its scheduler (e.g.
        ``"tcp://10.0.0.1:8786"``; a client is opened and closed around the
        call) or a ``Client`` (such as one of a ``LocalCluster``). Every worker
        thread of the cluster takes frames (``n_jobs`` and ``prefer`` are then
        not used); joblib's dask backend sends them in batches. Needs the
        ``dask`` extra. The workers must import the same sklearn-ihgmm, and
        their CPUs support the instructions the main process's kernels use for
        results bitwise equal to a local run.
    show_progress : bool, default=None
        Progress bar on stderr; by default when stderr is a terminal.
    return_as : {"list", "generator"}, default="list"
        ``"generator"`` yields each frame, in input order, as soon as it and
        the frames before it are done (e.g. to save every result at once, so
        that an interrupted run keeps its finished frames).
    min_depth, max_depth : float, float or None, default=0.0, None
        Depth range kept, metres (as in
        :class:`~sklearn_ihgmm.depth.DepthMapTransformer`).

    Returns
    -------
    frames : list of CompressedFrame, or a generator of them
        In input order. With several jobs the results are bitwise identical
        to ``n_jobs=1`` (threads, processes, or a Dask cluster of the same
        CPUs): every frame gets its own clones of the transformer and estimator.

    Raises
    ------
    FrameError
        A ``ValueError`` naming the first frame (index, and file for
        ``DepthFrame`` input) that could not be compressed, and why, e.g. an
        image without a valid pixel. Other errors (``MemoryError``...) keep
        their type, with a note naming the frame (Python 3.11+).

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
    from ._compat import check_parameters
    from ._estimator import IHGaussianMixture
    from .camera import Intrinsics
    from .depth import DepthMapTransformer

    if return_as not in ("list", "generator"):
        raise ValueError(f"return_as must be 'list' or 'generator', got {return_as!r}.")
    camera = Intrinsics.coerce(intrinsics)
    transformer = DepthMapTransformer.from_intrinsics(
        camera,
        voxel_size=voxel_size,
        pixel_stride=pixel_stride,
        min_depth=min_depth,
        max_depth=max_depth,
    )
    check_parameters(transformer)  # a bad voxel_size or pixel_stride fails here, not per frame
    estimator = IHGaussianMixture() if estimator is None else estimator
    frames = list(depths)
    fitted = {}  # image width -> fitted transformer (shared by threads; per process otherwise)
    jobs = (
        delayed(_compress_one)(i, *_frame_source(d), transformer, clone(estimator), fitted)
        for i, d in enumerate(frames)
    )
    stack = contextlib.ExitStack()  # a Dask client opened here lives until the last frame
    try:
        if scheduler is None:
            results = Parallel(n_jobs=n_jobs, prefer=prefer, return_as="generator")(jobs)
        else:
            with parallel_config(backend="dask", client=_dask_client(scheduler, stack)):
                results = Parallel(n_jobs=-1, return_as="generator")(jobs)
    except BaseException:
        stack.close()
        raise
    shown = progress(results, "compress", total=len(frames), enabled=show_progress)
    if return_as == "list":
        with stack:
            return list(shown)
    return _closing(shown, results, stack)


def _closing(shown, results, stack):
    """Yield from ``shown``; if the caller stops early, cancel the pending jobs."""
    with stack:
        try:
            yield from shown
        finally:
            shown.close()
            results.close()  # joblib aborts the frames not started yet
