"""Every numba kernel of the package: plain float64 C-contiguous arrays in and out.

One module per job: ``checks`` (finiteness and magnitude scans), ``fma`` (fused
multiply-add), ``gaussian`` (log-densities, 3x3 Cholesky, moments), ``em`` and
``kmeans`` (the two-way splits), ``node`` (a node's candidate statistics),
``hierarchy`` (the split loop of the built-in criteria), ``grid`` (cells behind R),
``segment`` (Euclidean segmentation), ``voxel`` (back-projection and voxel means),
``raster`` (the z-buffer of synthetic depth images), ``render`` (depth images of a
mixture), ``spatial`` (the hash grid of a map's components) and ``crc`` (CRC-32 of a
map's state, patched as rows change). The kernels know nothing about estimators and
import no scikit-learn.

Why the hot kernels look the way they do: reference counts
----------------------------------------------------------
numba keeps a reference count on every array. Each call of a kernel that is not
inlined, and each view taken (``covs[k]``, ``X[i]``, a slice, ``a.view(...)``),
costs two **atomic** reference-count updates per array involved (one increment, one
decrement), which is tens of nanoseconds each on a busy two-core machine. In loops
that run per EM iteration, per point or per cell, that is most of the time. So,
throughout this package:

- kernels take stacked arrays plus an index (``covs, k``) and read or write them
  element by element rather than taking a view ``covs[k]``;
- small helpers called per row or per cell take scalars, not arrays;
- scratch arrays (and views such as ``bits.view(np.float64)``) are made once by the
  caller and passed in;
- the innermost loops call only kernels that call nothing themselves.

Splitting a long kernel into named steps is fine when a step runs once per frame or
per node (a handful of calls): ``euclidean_labels`` and ``fit_hierarchy`` are split
that way. Not per point or per pair of cells: ``inline="always"`` does not help there,
as numba's inlining still increments and decrements the reference counts of the
inlined function's array arguments (measured: the segmentation of a TUM frame took
4.5 times as long, 0.14 instead of 0.03 ms, when the test of each neighbouring pair of
cells was an inlined helper taking the arrays). Measure with
``benchmarks/bench_profile.py``. Comments in the modules refer to this note as
"(refcounts: see _kernels)".

What the first run compiles: flags and levels
---------------------------------------------
Every kernel is decorated with ``_jit.njit``, one set of compile flags for all
(``cache``, ``nogil``, ``no_cfunc_wrapper``; a kernel adds only its ``fastmath``,
``error_model`` or ``inline``): numba compiles its own helpers (``np.empty`` and the
like) once per set of flags, so each of them is compiled once. And
numba links a callee's code into every caller's library and optimises and compiles
it there again, so each level of calls costs the whole tree below it once more: the
3-D path of the hierarchy calls ``em_3d_from_labels`` directly rather than through
the any-dimension ``em_from_labels``, and ``split_labels`` and ``labelled_moments``
(once per node) are inlined, so that their dispatch on ``general`` costs no level. Measure with
``benchmarks/bench_cold_start.py --by-module``.
"""
