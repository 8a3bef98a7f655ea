"""The compile flags of every kernel, in one place.

``cache=True``: compiled once per install (see ``sklearn_ihgmm._numba_config``).
``nogil=True``: threads can run frames side by side. ``no_cfunc_wrapper=True``: no
kernel is called from C, so numba need not build and compile a C entry point for
each (a sixth of the LLVM code of a first fit). One set of flags for all also makes
numba compile each of its own helpers (``np.empty`` and the like) once rather than
once per set. Kernels add only what is theirs: ``fastmath``, ``error_model`` or
``inline``.

What a kernel calls of numpy is compiled too, once per process and per argument
types, on a first run. So the kernels of the first run (all but ``fusion``,
``registration`` and ``render``) allocate with ``np.empty`` and fill
(``a[:] = 0.0``) instead of calling ``np.zeros``, ``np.ones`` or ``np.full`` (each
compiles helpers of its own for every shape and dtype: 25 compiles of the two
warm-up parts ``fit`` and ``depth``),
read ``np.finfo`` and ``np.iinfo`` as module constants, sum small arrays in loops
(``.sum()`` compiles four helpers), and pass ``np.int64`` counters, not literal ints
(numba compiles a callee once more for each literal argument). A test holds them to
the first three.
"""

import functools

from numba import njit as _numba_njit

njit = functools.partial(_numba_njit, cache=True, nogil=True, no_cfunc_wrapper=True)


def target_has(feature):
    """Whether numba compiles for a CPU with ``feature`` (LLVM's name, e.g. ``"avx512dq"``).

    As numba decides it: ``NUMBA_CPU_FEATURES`` when set (``NUMBA_CPU_NAME=generic``
    sets none), else the host's. numba keys its cache by CPU name and features, so
    a kernel that branches on this at compile time never loads the other branch
    from a cache.
    """
    from .._compat import numba_cpu_settings

    features, enable_avx = numba_cpu_settings()
    if features is not None:
        return f"+{feature}" in features.split(",")
    if feature.startswith("avx") and not enable_avx:
        return False
    import llvmlite.binding as llvm

    try:
        return bool(llvm.get_host_cpu_features().get(feature, False))
    except RuntimeError:  # LLVM cannot read this host's features
        return False
