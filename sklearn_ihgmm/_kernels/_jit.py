"""The compile flags of every kernel, in one place.

``cache=True``: compiled once per install (see ``sklearn_ihgmm._numba_config``).
``nogil=True``: threads can run frames side by side. ``no_cfunc_wrapper=True``: no
kernel is called from C, so numba need not build and compile a C entry point for
each (a sixth of the LLVM code of a first fit). One set of flags for all also makes
numba compile each of its own helpers (``np.empty`` and the like) once rather than
once per set. Kernels add only what is theirs: ``fastmath``, ``error_model`` or
``inline``.
"""

import functools

from numba import njit as _numba_njit

njit = functools.partial(_numba_njit, cache=True, nogil=True, no_cfunc_wrapper=True)
