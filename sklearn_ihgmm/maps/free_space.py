"""Free space of a depth frame as Gaussians: what the camera saw through.

Every measured pixel says that its ray is empty from the camera to the surface it hit.
:func:`free_space_gaussians` sums those rays in closed form into the cells of an image
tile by depth slab grid (GMMap's slabs: Li, Karaman and Sze, T-RO 2024), then fuses
neighbouring cells while one Gaussian still describes them as well as two (the
merged Gaussian's spread, ``sqrt(det Sigma)``, at most ``1 + tolerance`` times the sum
of its parts'), so that a wall seen square on is a handful of Gaussians, not one per
tile and slab.

Near surfaces
-------------
A Gaussian that stands for a long slab of free space thins out towards the slab's ends,
and its tail reaches past them: measured, the free space a few centimetres in front of
a surface was then called unknown. So the last ``near_surface`` metres of each return's
free segment (ending ``margin`` before the surface) go to a layer of their own, summed
per ``near_tile`` image tile and fused the same way: thin Gaussians that follow the
surfaces, dense up to them and short-tailed beyond.

Weighting
---------
``"volume"`` (default): each pixel stands for its frustum, so the free space is
uniform in volume and a component's mass is its volume in voxels (``voxel_size``
cubed): the units of a map's surface masses (points of a voxel-filtered frame).
``"length"``: GMMap's, uniform points on each pixel ray weighted by its length; masses
are metres of ray. The closed forms are in ``sklearn_ihgmm._kernels.free_space``.

Pixels with no return (0) and beyond ``max_depth`` are not evidence of free space: they
carve it only up to ``no_return_depth`` if given (default: not at all).
"""

from functools import lru_cache
from numbers import Integral

import numpy as np

from .._checks import check_real, check_rigid_pose, kernel_array
from .._kernels.free_space import (
    accumulate_free_space,
    cell_gaussians,
    merge_cells,
    sample_depth,
)
from .._mixture import floor_eigenvalues
from ..camera import Intrinsics
from ..depth import _check_depth_image

__all__ = ["free_space_gaussians", "slab_edges"]

_WEIGHTINGS = ("volume", "length")


def slab_edges(depth, *, start=0.5, longest=2.0, slope=0.5):
    """GMMap's depth slabs: ``[0, start, ...]`` growing as ``slope * z``, up to ``depth``.

    Parameters
    ----------
    depth : float
        Deepest depth to cover, metres.
    start : float, default=0.5
        Length of the first slab (and the shortest), metres.
    longest : float, default=2.0
        Longest slab, metres.
    slope : float, default=0.5
        Slab length per metre of depth between the two.

    Returns
    -------
    edges : ndarray of shape (n_slabs + 1,)

    Examples
    --------
    >>> from sklearn_ihgmm.maps.free_space import slab_edges
    >>> slab_edges(4.0).tolist()
    [0.0, 0.5, 1.0, 1.5, 2.25, 3.375, 5.0625]
    """
    edges = [0.0]
    while edges[-1] < depth:
        edges.append(edges[-1] + min(max(slope * edges[-1], start), longest))
    return np.array(edges)


def _check_int(value, name, low):
    if isinstance(value, bool) or not isinstance(value, Integral) or value < low:
        raise ValueError(f"{name} must be an integer >= {low}; got {value!r}.")
    return int(value)


def free_space_gaussians(
    depth,
    intrinsics,
    *,
    pose=None,
    min_depth=0.0,
    max_depth=None,
    no_return_depth=None,
    margin=0.03,
    stride=4,
    tile=80,
    slabs=None,
    weighting="volume",
    tolerance=0.02,
    max_extent=1.0,
    voxel_size=0.1,
    weight=2.5,
    near_surface=0.25,
    near_tile=160,
):
    """Free-space Gaussians of one depth image.

    Parameters
    ----------
    depth : array-like of shape (H, W)
        Stored depth values (0: no return), as read from the file.
    intrinsics : Intrinsics or str
        The camera (or a preset name such as ``"tum_fr1"``).
    pose : array-like of shape (4, 4) or None, default=None
        Camera-to-world pose applied to the Gaussians; None keeps the camera frame.
    min_depth : float, default=0.0
        Returns at or below this depth (metres) are dropped.
    max_depth : float or None, default=None
        Returns beyond this depth (metres) are treated as no return.
    no_return_depth : float or None, default=None
        Depth (metres) up to which pixels with no return (or beyond ``max_depth``)
        carve free space; None: they carve none.
    margin : float, default=0.03
        Free space stops this much (metres of depth) before each measured surface,
        where the depth noise and the surface Gaussians live.
    stride : int, default=4
        One ray (the middle pixel) per ``stride`` by ``stride`` block of pixels.
    tile : int, default=80
        Side of the image tiles, pixels.
    slabs : array-like or None, default=None
        Depth bounds of the slabs, ascending from 0; None: :func:`slab_edges` up to the
        deepest carved depth.
    weighting : {"volume", "length"}, default="volume"
        See the module docstring.
    tolerance : float or None, default=0.02
        How much worse than its parts a merged Gaussian may be (see the module
        docstring); None keeps one Gaussian per non-empty cell (GMMap's slabs, unfused).
    max_extent : float, default=1.0
        Largest standard deviation of a merged Gaussian along x, y or z, metres.
    voxel_size : float, default=0.1
        Masses of ``"volume"`` weighting are volumes in cubes of this side.
    weight : float, default=2.5
        Mass per cube (``"volume"``) or per metre of ray (``"length"``): how much a
        cube of free space counts against a point of surface. The defaults are the
        measured trade-off of the user guide's "Occupancy" page.
    near_surface : float or None, default=0.25
        Length (metres) of the near-surface layer: the last part of each return's
        free segment, summarised per ``near_tile`` tile (see the module docstring);
        None or 0: none, all free space in the slabs.
    near_tile : int, default=160
        Side of the near-surface layer's image tiles, pixels.

    Returns
    -------
    masses : ndarray of shape (n,)
    means : ndarray of shape (n, 3)
    covariances : ndarray of shape (n, 3, 3)

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.maps.free_space import free_space_gaussians
    >>> depth = np.full((480, 640), 10000, dtype=np.uint16)  # a wall 2 m away
    >>> masses, means, covs = free_space_gaussians(depth, "tum_fr1")
    >>> len(masses) < 12, bool(np.all(means[:, 2] < 2.0))
    (True, True)
    """
    cam = Intrinsics.coerce(intrinsics)
    arr = _check_depth_image(depth)
    min_depth = check_real(min_depth, "min_depth (metres)", nonnegative=True)
    max_depth = check_real(max_depth, "max_depth (metres)", positive=True, allow_none=True)
    reach = check_real(no_return_depth, "no_return_depth (metres)", positive=True, allow_none=True)
    margin = check_real(margin, "margin (metres)", nonnegative=True)
    stride = _check_int(stride, "stride", 1)
    tile = _check_int(tile, "tile", 1)
    if tolerance is not None:
        tolerance = check_real(tolerance, "tolerance", nonnegative=True)
    max_extent = check_real(max_extent, "max_extent (metres)", positive=True)
    voxel_size = check_real(voxel_size, "voxel_size (metres)", positive=True)
    weight = check_real(weight, "weight", positive=True)
    near = check_real(near_surface, "near_surface (metres)", nonnegative=True, allow_none=True)
    near_tile = _check_int(near_tile, "near_tile", 1)
    if weighting not in _WEIGHTINGS:
        raise ValueError(f"weighting must be one of {_WEIGHTINGS}; got {weighting!r}.")
    if pose is not None:
        R, t = check_rigid_pose(pose)

    h, w = arr.shape
    # each ray is the middle pixel of its stride x stride block (of the image, if smaller)
    off_v, off_u = min((stride - 1) // 2, h - 1), min((stride - 1) // 2, w - 1)
    z, deepest = sample_depth(
        arr, cam.depth_scale, stride, off_v, off_u, min_depth,
        np.inf if max_depth is None else max_depth,
    )  # fmt: skip
    deepest = max(deepest, reach or 0.0)
    if slabs is None:
        edges = slab_edges(deepest) if deepest > 0 else np.array([0.0, 1.0])
    else:
        edges = kernel_array(slabs)
        if edges.ndim != 1 or edges.size < 2 or edges[0] != 0 or np.any(np.diff(edges) <= 0):
            raise ValueError(
                "slabs must be a 1-D array of increasing depths starting at 0, e.g. "
                f"[0, 0.5, 1, 2]; got {np.asarray(slabs)!r}."
            )
    n_tiles = ((h + tile - 1) // tile) * ((w + tile - 1) // tile)
    n_slabs = edges.size - 1
    near_n_u = (w + near_tile - 1) // near_tile
    n_near = ((h + near_tile - 1) // near_tile) * near_n_u if near else 1
    # the raw moments of every cell, the slabs' then the near layer's
    n_cells = n_tiles * n_slabs
    W, S, J = (np.zeros((n_cells + n_near, *shape)) for shape in ((), (3,), (3, 3)))
    accumulate_free_space(
        z, cam.fx, cam.fy, cam.cx, cam.cy, stride, off_v, off_u, tile,
        (w + tile - 1) // tile, edges, reach or 0.0, margin, weighting == "volume",
        W, S, J, near or 0.0, near_tile, near_n_u, n_cells,
    )  # fmt: skip
    if tolerance is not None:
        pairs = _cell_pairs(h, w, tile, n_slabs)
        merge_cells(W[:n_cells], S[:n_cells], J[:n_cells], pairs, tolerance, max_extent)
        if near:
            pairs = _cell_pairs(h, w, near_tile, 1)
            merge_cells(W[n_cells:], S[n_cells:], J[n_cells:], pairs, tolerance, max_extent)
    masses, means, covs, thin = cell_gaussians(
        W, S, J, weight / voxel_size**3 if weighting == "volume" else weight, _MIN_VARIANCE
    )
    if thin:
        covs = floor_eigenvalues(covs, _MIN_VARIANCE)
    if pose is not None and masses.size:
        means = means @ R.T + t  # the moved Gaussians (as _mixture.transform_params)
        covs = R @ covs @ R.T
        covs = 0.5 * (covs + covs.transpose(0, 2, 1))
    return masses, means, covs


@lru_cache(maxsize=64)
def _cell_pairs(h, w, tile, n_slabs):
    """Neighbouring cells (tile by slab grid, row-major tiles): (p, 2) int64, read-only."""
    n_v, n_u = (h + tile - 1) // tile, (w + tile - 1) // tile
    cell = np.arange(n_v * n_u * n_slabs).reshape(n_v, n_u, n_slabs)
    pairs = [
        np.c_[cell[1:].ravel(), cell[:-1].ravel()],
        np.c_[cell[:, 1:].ravel(), cell[:, :-1].ravel()],
        np.c_[cell[:, :, 1:].ravel(), cell[:, :, :-1].ravel()],
    ]
    out = np.ascontiguousarray(np.vstack(pairs), dtype=np.int64)
    out.flags.writeable = False  # shared between calls
    return out


_MIN_VARIANCE = 1e-6  # (1 mm)^2: a cell of one ray (length weighting) is a line
