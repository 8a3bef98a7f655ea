"""Compile the numba kernels ahead of time, e.g. in a Dockerfile or at deployment.

The kernels are compiled on their first call and cached on disk (see
``_numba_config``), so only the first run after an install pays for it. numba
compiles one kernel at a time, in one process, so :func:`warmup` splits the
work into *parts* that share few kernels and compiles them in parallel worker
processes, one per core, into the same cache; the calling process then loads
them from there. A part runs a small input through the code paths of some
commands, which compiles every kernel those paths call, for the same argument
types as real data:

``fit``
    the hierarchy, for the three built-in criteria (the largest kernels);
``depth``
    synthetic depth images, 16-bit depth images (PNGs) to points, Euclidean
    segments and the accuracy metrics, and first the K-means iteration and the
    cell-count kernels of the hierarchy (the ``fit`` part, running at the same time, then
    loads them: the two parts share kernels, and each is compiled once);
``map``, ``render`` and ``float``
    fusion and a map's region queries; rendering (and the culling of a map's
    view) and registration; float depth images (ROS ``32FC1``, numpy) to points,
    and a transformer's separate ``fit`` then ``transform``.
    They call kernels of the first two, so they run after ``fit`` and ``depth``.

The ``ihgmm`` commands that turn depth images into models call
:func:`warm_up_if_cold` once their input is read and checked, so that the
first command after an install compiles in parallel too (a wrong path still
fails at once). ``SKLEARN_IHGMM_COMPILE_JOBS=1`` switches that off.
"""

import os
import subprocess
import sys
import time

__all__ = ["warmup", "cache_dir", "warm_up_if_cold"]

#: The parts, in waves: the parts of a wave share few kernels and run at once; a wave
#: starts when the one before has ended (its kernels are then loaded, not compiled).
#: The first wave is what the commands that turn depth images into models need.
WAVES = (("fit", "depth"), ("map", "render", "float"))
PARTS = tuple(part for wave in WAVES for part in wave)
#: Seconds a worker may take (a part compiles in under a minute on a slow laptop core).
WORKER_TIMEOUT = 900
#: Environment variable: the most processes a command's first-run compile uses (1: none
#: besides the command's own, as before the parallel compile); all usable cores if unset.
JOBS_VARIABLE = "SKLEARN_IHGMM_COMPILE_JOBS"

_PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
_PACKAGE_PARENT = os.path.dirname(_PACKAGE_DIR)


def cache_dir():
    """Where numba keeps this package's compiled kernels (``NUMBA_CACHE_DIR`` or in tree)."""
    from ._compat import numba_cache_dir

    return numba_cache_dir() or os.path.join(_PACKAGE_DIR, "_kernels", "__pycache__")


def warmup(n_jobs=-1, parts=PARTS):
    """Compile (or load from the cache) every kernel the ``ihgmm`` commands use.

    Parameters
    ----------
    n_jobs : int, default=-1
        Processes that compile at once, this one included; -1 for one per
        usable core, -2 for all but one, ...; 1 to compile in this process only.
    parts : sequence of str, default=PARTS
        Which parts to compile (see the module docstring): any of
        ``"fit"``, ``"depth"``, ``"map"``, ``"render"`` and ``"float"``.

    Returns
    -------
    seconds : float
        Time taken: the compile time on a fresh install, about a second once
        the kernels are cached.

    Examples
    --------
    >>> from sklearn_ihgmm.warmup import warmup
    >>> warmup(n_jobs=1, parts=["depth"]) >= 0
    True
    """
    unknown = sorted(set(parts) - set(PARTS))
    if unknown:
        raise ValueError(f"unknown warm-up part(s) {unknown}; choose among {list(PARTS)}.")
    if not (isinstance(n_jobs, int) and n_jobs != 0):
        raise ValueError(
            f"n_jobs must be a number of processes (1, 2, ...) or -1 for all cores (-2 all "
            f"but one, ...), got {n_jobs!r}."
        )
    if n_jobs < 0:
        n_jobs = max(1, usable_cores() + 1 + n_jobs)
    start = time.perf_counter()
    for wave in WAVES:
        _run_wave([part for part in wave if part in parts], n_jobs, check=True)
    return time.perf_counter() - start


def warm_up_if_cold(parts=WAVES[0], announce=None):
    """Compile ``parts`` in parallel when their kernels are not cached yet.

    Called by the ``ihgmm`` commands once their input is checked. Does nothing
    when the kernels are cached (for this numba, CPU and source), on one usable
    core, when ``SKLEARN_IHGMM_COMPILE_JOBS=1``, when only one part of a wave is
    cold, or when numba's cache cannot be inspected: the kernels then compile
    on first use, one at a time, as usual. A worker that fails is ignored for
    the same reason.

    Parameters
    ----------
    parts : sequence of str, default=("fit", "depth")
        The parts the command needs (see the module docstring); by default the
        first wave, what the commands that turn depth images into models need.
    announce : callable, default=None
        Called with no argument just before compiling starts.

    Returns
    -------
    compiled : bool
        Whether a wave was compiled in parallel.
    """
    try:
        n_jobs = int(os.environ.get(JOBS_VARIABLE) or usable_cores())
    except ValueError:
        n_jobs = usable_cores()
    if n_jobs < 2:
        return False
    waves = [[p for p in wave if p in parts and not _part_is_cached(p)] for wave in WAVES]
    waves = [wave for wave in waves if len(wave) > 1]
    if waves and announce is not None:
        announce()
    for wave in waves:
        _run_wave(wave, n_jobs, check=False)
    return bool(waves)


# ----------------------------------------------------------------- workers
def usable_cores():
    """The cores this process may run on (its CPU affinity where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def _run_wave(parts, n_jobs, check):
    """Run ``parts``: the first here, the others in fresh Python processes at once.

    The worker processes write their kernels to the cache. With ``check``
    (``warmup``) every part then runs here too, which loads what its worker
    compiled, compiles what a failed worker did not, and shows a real error as
    itself; else (a command's first run) the command loads them when it calls
    them. Workers still running when this returns or raises are killed.
    """
    if not parts:
        return
    workers = [_start_worker(part) for part in parts[1 : max(n_jobs, 1)]]
    try:
        run_part(parts[0])
        for part, proc in zip(parts[1:], workers):
            try:
                proc.communicate(timeout=WORKER_TIMEOUT)
            except subprocess.TimeoutExpired:  # stuck: leave its kernels to compile on use
                pass
            if check:
                run_part(part)
        for part in parts[len(workers) + 1 :]:  # more parts than processes
            run_part(part)
    finally:
        for proc in workers:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()


def _start_worker(part):
    # the same copy of the package as this process, wherever it was imported from
    code = (
        "import sys\n"
        f"if {_PACKAGE_PARENT!r} not in sys.path: sys.path.insert(0, {_PACKAGE_PARENT!r})\n"
        "from sklearn_ihgmm.warmup import run_part\n"
        "run_part(sys.argv[1])"
    )
    return subprocess.Popen(
        [sys.executable, "-c", code, part],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def run_part(part):
    """Run the small inputs of one part through its code paths (compiles or loads)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # tiny synthetic inputs: not the user's data
        _RUNNERS[part]()


def _points(n=600, seed=0):
    """Noisy points on three planes of a box corner, in metres (no kernel needed)."""
    import numpy as np

    rng = np.random.default_rng(seed)
    uv = rng.uniform(0.0, 2.0, size=(n, 2))
    planes = np.zeros((n, 3))
    side = np.arange(n) % 3
    for axis in range(3):
        rows = side == axis
        others = [a for a in range(3) if a != axis]
        planes[np.ix_(rows, others)] = uv[rows]
    return planes + rng.normal(0.0, 0.005, size=planes.shape) + [0.0, 0.0, 2.0]


def _sequence():
    from .camera import Intrinsics
    from .datasets import make_depth_sequence

    seq = make_depth_sequence(2, width=160, height=120, seed=0)
    return seq, Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)


def _fit_part():
    import numpy as np

    from ._estimator import IHGaussianMixture

    X = _points()
    # first a model's precision factors, as the metrics take them: the depth part
    # reaches them last and loads them (which balances the two parts)
    IHGaussianMixture.from_params(np.ones(1), X[:1], np.eye(3)[None])
    # no segmentation here: the segments' kernels are the depth part's. "E" last:
    # only it needs the voxel cells, whose sort and cell kernels the depth part
    # compiles first (so they load from the cache here, not compile twice)
    for criterion in ("aic", "bic", "E"):
        IHGaussianMixture(criterion, segment_distance=None).fit(X)


def _depth_part():
    import numpy as np

    from ._estimator import IHGaussianMixture
    from ._kernels.kmeans import two_means
    from ._kernels.node import KMEANS_TOL
    from .depth import DepthMapTransformer
    from .metrics import (
        compression_rate,
        counts_from_cells,
        coverage_rate,
        point_cells,
        reconstruction_accuracy,
    )
    from .segmentation import segment_labels

    # The parts run at once, so the order matters: a kernel both need is compiled by
    # whichever gets there first and loaded from the cache by the other, if it gets
    # there later. First the K-means iteration (the fit part reaches it some seconds
    # in, after the moments and the PCA start; that also balances the two parts), the
    # voxel cells and their counts, with precisions from numpy (the fit part's
    # reconstruction term reaches them at its end), so the fit part loads them; the
    # metrics come last: their Gaussian kernels are among the first that the fit
    # part compiles.
    X = _points()
    two_means(X, X[:2].copy(), 10, KMEANS_TOL, None)  # None: 3-D points, as in the hierarchy
    parts = np.arange(len(X)) % 3
    means = np.array([X[parts == k].mean(axis=0) for k in range(3)])
    covs = np.array([np.cov(X[parts == k].T) + 1e-6 * np.eye(3) for k in range(3)])
    prec = np.ascontiguousarray(np.linalg.cholesky(np.linalg.inv(covs)))
    cell_ids, centres = point_cells(X, 0.1)
    counts_from_cells(np.ones(len(X), dtype=bool), cell_ids, centres, means, covs, prec, 0.1)
    seq, camera = _sequence()
    _depth_images([seq.depth[0]], camera)  # PNGs; float images are the float part's
    segment_labels(DepthMapTransformer.from_intrinsics(camera).fit_transform(seq.depth[0]), 0.3)
    model = IHGaussianMixture.from_params(np.full(3, 1 / 3), means, covs)
    reconstruction_accuracy(X, model)
    coverage_rate(X, model)
    compression_rate(X, model)


def _depth_images(images, camera):
    from .depth import DepthMapTransformer

    for depth in images:
        DepthMapTransformer.from_intrinsics(camera).fit_transform(depth)


def _float_part():
    import numpy as np

    from .depth import DepthMapTransformer

    seq, camera = _sequence()
    _depth_images([seq.depth[0].astype(np.float64)], camera)
    # fit, then transform, as a user may call them (the commands call fit_transform)
    for depth in (seq.depth[0], seq.depth[0].astype(np.float64)):
        DepthMapTransformer.from_intrinsics(camera).fit(depth).transform(depth)


def _map_part():
    from .maps import GaussianMixtureMap

    seq, camera = _sequence()
    fused = GaussianMixtureMap(intrinsics=camera)
    for depth, pose in zip(seq.depth, seq.poses):
        fused.add(depth, pose=pose)
    centre = fused.means_[0]
    fused.crop(centre - 0.5, centre + 0.5)  # the region queries' kernels
    fused.components_in_box(centre - 0.5, centre + 0.5)
    fused.components_near(centre, 0.5)


def _render_part():
    from ._estimator import IHGaussianMixture
    from ._kernels.render import meets_frustum
    from .registration import register
    from .render import _FRUSTUM_SLACK, _frustum, render_depth

    seq, camera = _sequence()
    model = IHGaussianMixture().fit(_points())
    render_depth(model, camera.fx, camera.fy, camera.cx, camera.cy, 32, 24, pose=seq.poses[0])
    # the culling of a map's view, with the arrays render_depth gives it (the map's
    # own query is the map part's)
    view = (camera.fx, camera.fy, camera.cx, camera.cy, 32, 24)
    _, normals, offsets = _frustum(seq.poses[0], view, 0.1, 5.0)
    meets_frustum(model.means_, model.covariances_, normals, offsets, 3.0, _FRUSTUM_SLACK)
    _ = register(model, model).fitness  # computed when read: its kernel compiles last


_RUNNERS = {
    "fit": _fit_part,
    "depth": _depth_part,
    "map": _map_part,
    "render": _render_part,
    "float": _float_part,
}


# ------------------------------------------------------------- cold or warm
#: Kernels each part compiles, (module, name) or (module, name, first argument type):
#: the part counts as cached when all of its are. Each part's last kernel is among
#: them, so a part stopped half way (a killed worker) counts as cold.
_SENTINELS = {
    "fit": (("hierarchy", "fit_hierarchy"), ("grid", "cell_ids_packed")),
    "depth": (
        ("grid", "union_cell_count"),
        ("voxel", "depth_voxel_means", "array(uint16, 2d, C)"),
        ("segment", "euclidean_labels"),
    ),
    "map": (("fusion", "merge_pairs"),),
    "render": (("render", "render_components"), ("registration", "self_overlap")),
    "float": (
        ("voxel", "depth_voxel_means", "array(float64, 2d, C)"),
        ("voxel", "has_valid_pixel", "array(float64, 2d, C)"),
    ),
}


def _part_is_cached(part):
    import importlib

    from ._compat import numba_has_cached_code

    for module, name, *first_arg in _SENTINELS[part]:
        kernel = getattr(importlib.import_module(f"sklearn_ihgmm._kernels.{module}"), name)
        cached = numba_has_cached_code(kernel, *first_arg)
        if cached is None:  # cannot tell: do not spawn
            return True
        if not cached:
            return False
    return True
