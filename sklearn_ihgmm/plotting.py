"""Pictures of depth images and their mixtures (needs matplotlib).

Install the optional dependency with ``pip install sklearn-ihgmm[plot]``. Both
functions return the matplotlib figure; with ``ax=None`` they create it with
:func:`matplotlib.pyplot.subplots`.

Examples
--------
>>> import pytest
>>> matplotlib = pytest.importorskip("matplotlib")  # the optional dependency
>>> matplotlib.use("Agg")
>>> import numpy as np
>>> from sklearn_ihgmm import IHGaussianMixture
>>> from sklearn_ihgmm.camera import Intrinsics
>>> from sklearn_ihgmm.depth import DepthMapTransformer
>>> from sklearn_ihgmm.plotting import plot_depth_and_model, plot_depth_comparison
>>> from sklearn_ihgmm.render import render_depth
>>> cam = Intrinsics(60.0, 60.0, 31.5, 23.5, depth_scale=1000)
>>> depth = np.full((48, 64), 2000, dtype=np.uint16)
>>> depth[:, 40:] = 3000  # a step
>>> gmm = IHGaussianMixture().fit(DepthMapTransformer.from_intrinsics(cam).fit_transform(depth))
>>> fig = plot_depth_and_model(depth, gmm, cam)
>>> len(fig.axes) >= 2
True
>>> fig = plot_depth_comparison(depth, render_depth(gmm, intrinsics=cam, width=64, height=48),
...                             depth_scale=1000)
>>> [a.get_title().split()[0] for a in fig.axes[:2]], fig.axes[2].get_title()[:10]
(['original', 'rendered'], 'error: MAE')
>>> import matplotlib.pyplot as plt
>>> plt.close("all")
"""

import numpy as np

from ._checks import mixture_arrays
from ._mixture import to_camera_frame

__all__ = [
    "plot_depth_and_model",
    "plot_depth_comparison",
    "plot_map_from_above",
    "occupancy_slice",
    "plot_occupancy_slice",
    "projected_ellipses",
]


def _pyplot():
    try:
        import matplotlib.pyplot as plt
    except ImportError as exc:
        raise ImportError(
            "Plotting needs matplotlib: pip install sklearn-ihgmm[plot] "
            "(or pip install matplotlib)."
        ) from exc
    return plt


def _intrinsics(intrinsics):
    from .camera import Intrinsics

    return Intrinsics.coerce(intrinsics)


def _metres(depth, scale, name):
    z = np.asarray(depth, dtype=float)
    if z.ndim != 2:
        raise ValueError(f"{name} must be one depth image (H, W); got shape {z.shape}.")
    z = z / float(scale)
    return np.ma.masked_where(~(np.isfinite(z) & (z > 0)), z)


def projected_ellipses(model, intrinsics, pose=None, n_sigma=3.0, near=1e-3):
    """Image ellipses of the components: the projected covariances.

    The projection ``(fx x / z + cx, fy y / z + cy)`` is linearised at each
    component's mean (Jacobian ``J``), giving the 2-D covariance ``J Sigma J^T``
    in pixels.

    Parameters
    ----------
    model : fitted 3-D mixture
    intrinsics : Intrinsics or str
    pose : array-like of shape (4, 4) or None, default=None
        Camera-to-world pose; None: the model is in the camera frame.
    n_sigma : float, default=3.0
    near : float, default=1e-3
        Components whose mean is not in front of this depth are left out.

    Returns
    -------
    centres : ndarray of shape (m, 2)
        Pixel ``(u, v)`` of each drawn component's mean.
    widths, heights : ndarray of shape (m,)
        Full axes of the ``n_sigma`` ellipses, pixels.
    angles : ndarray of shape (m,)
        Angle of the ``widths`` axis from the u axis toward the v axis, degrees.
    index : ndarray of shape (m,)
        The components drawn (in front of the camera).
    depths : ndarray of shape (m,)
        Camera-frame depth of each drawn mean.

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm import IHGaussianMixture
    >>> from sklearn_ihgmm._mixture import fitted_from_params
    >>> from sklearn_ihgmm.camera import Intrinsics
    >>> from sklearn_ihgmm.plotting import projected_ellipses
    >>> gmm = fitted_from_params(IHGaussianMixture, [1.0], [[0.0, 0.0, 2.0]],
    ...                          [np.diag([0.04, 0.01, 0.01])])
    >>> c, w, h, a, i, z = projected_ellipses(gmm, Intrinsics(100, 100, 50, 40), n_sigma=1)
    >>> c.tolist(), round(float(w[0]), 6), round(float(h[0]), 6), float(a[0]) % 180
    ([[50.0, 40.0]], 20.0, 10.0, 0.0)
    """
    intr = _intrinsics(intrinsics)
    weights, means, covs = mixture_arrays(model)
    if means.shape[1] != 3:
        raise ValueError(f"The model must be 3-D; it has {means.shape[1]} features.")
    if pose is not None:
        weights, means, covs = to_camera_frame(weights, means, covs, pose)
    index = np.nonzero(means[:, 2] > near)[0]
    x, y, z = means[index].T
    J = np.zeros((index.shape[0], 2, 3))
    J[:, 0, 0] = intr.fx / z
    J[:, 0, 2] = -intr.fx * x / z**2
    J[:, 1, 1] = intr.fy / z
    J[:, 1, 2] = -intr.fy * y / z**2
    cov2 = np.einsum("kij,kjl,kml->kim", J, covs[index], J)
    lam, V = np.linalg.eigh(cov2)  # ascending
    widths = 2.0 * n_sigma * np.sqrt(np.maximum(lam[:, 1], 0.0))
    heights = 2.0 * n_sigma * np.sqrt(np.maximum(lam[:, 0], 0.0))
    angles = np.degrees(np.arctan2(V[:, 1, 1], V[:, 0, 1]))
    centres = np.c_[intr.fx * x / z + intr.cx, intr.fy * y / z + intr.cy]
    return centres, widths, heights, angles, index, z


def _axes(ax, n, figsize):
    plt = _pyplot()
    if ax is None:
        fig, axes = plt.subplots(1, n, figsize=figsize, constrained_layout=True)
        return fig, list(np.atleast_1d(axes))
    axes = list(ax) if isinstance(ax, (list, tuple, np.ndarray)) else [ax]
    return axes[0].figure, axes


def plot_depth_and_model(
    depth, model, intrinsics, ax=None, *, pose=None, n_sigma=3.0, cmap="viridis"
):
    """Draw a depth image beside its mixture's ellipses projected into the image.

    Parameters
    ----------
    depth : array-like of shape (H, W)
        Stored depth values (divided by ``intrinsics.depth_scale`` for metres);
        0 and NaN are "no measurement" and left blank.
    model : fitted 3-D mixture
        In the camera frame, or in the world frame with ``pose``.
    intrinsics : Intrinsics or str
        The camera (or a preset name).
    ax : matplotlib Axes, pair of Axes, or None, default=None
        None: a new figure with two panels, the depth image and the ellipses
        over a faint copy of it. Two Axes: those panels there. One Axes: the
        ellipses over the depth image on it.
    pose : array-like of shape (4, 4) or None, default=None
        Camera-to-world pose of the image, for a world-frame model.
    n_sigma : float, default=3.0
        Size of the ellipses (the projected ``n_sigma`` ellipses).
    cmap : str, default="viridis"
        Colour map of the depth, also used to colour each ellipse by the depth
        of its component's mean.

    Returns
    -------
    fig : matplotlib Figure
    """
    from matplotlib.collections import EllipseCollection
    from matplotlib.colors import Normalize

    intr = _intrinsics(intrinsics)
    z = _metres(depth, intr.depth_scale, "depth")
    fig, axes = _axes(ax, 2, (11, 4.2))
    centres, widths, heights, angles, index, zc = projected_ellipses(
        model, intr, pose=pose, n_sigma=n_sigma
    )
    valid = z.compressed()
    lo, hi = (valid.min(), valid.max()) if valid.size else (0.0, 1.0)
    norm = Normalize(vmin=lo, vmax=hi if hi > lo else lo + 1.0)
    H, W = z.shape
    if len(axes) >= 2:
        im = axes[0].imshow(z, cmap=cmap, norm=norm, interpolation="nearest")
        axes[0].set_title("depth image")
        fig.colorbar(im, ax=axes[0], label="depth (m)", shrink=0.85)
        target = axes[1]
        target.imshow(z, cmap="gray", norm=norm, alpha=0.35, interpolation="nearest")
    else:
        target = axes[0]
        target.imshow(z, cmap=cmap, norm=norm, interpolation="nearest")
    ellipses = EllipseCollection(
        widths,
        heights,
        angles,
        units="xy",
        offsets=centres,
        offset_transform=target.transData,
        cmap=cmap,
        norm=norm,
        facecolors="none",
        linewidths=1.2,
    )
    ellipses.set_array(zc)
    ellipses.set_facecolor("none")
    target.add_collection(ellipses)
    ellipses.set_edgecolor(ellipses.to_rgba(zc))
    target.set_xlim(-0.5, W - 0.5)
    target.set_ylim(H - 0.5, -0.5)
    target.set_title(f"{len(index)} components, {n_sigma:g}-sigma ellipses")
    for a in axes[:2]:
        a.set_xlabel("u (pixels)")
        a.set_ylabel("v (pixels)")
    return fig


def plot_depth_comparison(
    original, rendered, *, depth_scale=1.0, ax=None, max_error=None, cmap="viridis"
):
    """Draw an original depth image, a rendered one and their difference.

    Parameters
    ----------
    original : array-like of shape (H, W)
        The sensor's depth image in stored units (divided by ``depth_scale``).
    rendered : array-like of shape (H, W)
        Depth in metres, e.g. from :func:`~sklearn_ihgmm.render.render_depth`.
    depth_scale : float, default=1.0
        Stored units per metre of ``original`` (5000 for TUM PNGs, 1 for metres).
    ax : sequence of three Axes or None, default=None
        Where to draw; None makes a new figure.
    max_error : float or None, default=None
        Limit of the error colour scale, metres; None uses the 99th percentile
        of the absolute error.
    cmap : str, default="viridis"
        Colour map of the two depth images (the error uses ``"RdBu_r"``,
        rendered minus original: red where the render is farther).

    Returns
    -------
    fig : matplotlib Figure
        The error panel's title gives the mean absolute error and the RMSE over
        the pixels valid in both images.
    """
    a = _metres(original, depth_scale, "original")
    b = _metres(rendered, 1.0, "rendered")
    if a.shape != b.shape:
        raise ValueError(f"original {a.shape} and rendered {b.shape} differ in shape.")
    fig, axes = _axes(ax, 3, (15, 4.2))
    if len(axes) < 3:
        raise ValueError("ax must be three Axes (original, rendered, error) or None.")
    both = ~(np.ma.getmaskarray(a) | np.ma.getmaskarray(b))
    err = np.full(a.shape, np.nan)
    err[both] = b.data[both] - a.data[both]
    vals = np.concatenate([a.compressed(), b.compressed()])
    lo, hi = (vals.min(), vals.max()) if vals.size else (0.0, 1.0)
    for axis, img, title in ((axes[0], a, "original"), (axes[1], b, "rendered")):
        im = axis.imshow(img, cmap=cmap, vmin=lo, vmax=hi, interpolation="nearest")
        axis.set_title(f"{title} ({int(img.count())} valid pixels)")
    fig.colorbar(im, ax=axes[:2], label="depth (m)", shrink=0.85)
    e = err[both]
    if max_error is None:
        max_error = float(np.percentile(np.abs(e), 99)) if e.size else 1.0
    max_error = max_error if max_error > 0 else 1.0
    im = axes[2].imshow(
        np.ma.masked_invalid(err),
        cmap="RdBu_r",
        vmin=-max_error,
        vmax=max_error,
        interpolation="nearest",
    )
    if e.size:
        title = f"error: MAE {np.mean(np.abs(e)):.3f} m, RMSE {np.sqrt(np.mean(e**2)):.3f} m"
    else:
        title = "error: no pixel valid in both"
    axes[2].set_title(title)
    fig.colorbar(im, ax=axes[2], label="rendered - original (m)", shrink=0.85)
    for axis in axes[:3]:
        axis.set_xlabel("u (pixels)")
        axis.set_ylabel("v (pixels)")
    return fig


def plot_map_from_above(model, poses=None, ax=None, *, n_sigma=2.0, points=None):
    """A 3-D mixture seen from above (world z up): ellipses and the camera path.

    Parameters
    ----------
    model : fitted mixture
        An :class:`~sklearn_ihgmm.GaussianMixtureMap`, an
        :class:`~sklearn_ihgmm.IHGaussianMixture` or any 3-D mixture with
        ``weights_``, ``means_`` and ``covariances_``, in the world frame.
    poses : array-like of shape (n_frames, 4, 4) or None, default=None
        Camera-to-world poses; their positions are drawn as the camera path.
    ax : matplotlib Axes or None, default=None
    n_sigma : float, default=2.0
        Each component is drawn as the ``n_sigma`` ellipse of its x-y marginal,
        shaded by its height (mean z).
    points : array-like of shape (n, 3) or None, default=None
        Points to draw underneath (e.g. the world points), in grey.

    Returns
    -------
    fig : matplotlib Figure
    """
    from matplotlib.collections import EllipseCollection

    weights, means, covs = mixture_arrays(model)
    if means.shape[1] != 3:
        raise ValueError(
            f"plot_map_from_above needs a 3-D model; this one has {means.shape[1]} features."
        )
    fig, (ax,) = _axes(ax, 1, (7, 6))
    if points is not None:
        P = np.asarray(points, dtype=float)
        ax.scatter(P[:, 0], P[:, 1], s=1, c="0.8", zorder=0)
    vals, vecs = np.linalg.eigh(covs[:, :2, :2])
    widths = 2 * n_sigma * np.sqrt(np.maximum(vals[:, 1], 0.0))
    heights = 2 * n_sigma * np.sqrt(np.maximum(vals[:, 0], 0.0))
    angles = np.degrees(np.arctan2(vecs[:, 1, 1], vecs[:, 0, 1]))
    ellipses = EllipseCollection(
        widths,
        heights,
        angles,
        units="xy",
        offsets=means[:, :2],
        offset_transform=ax.transData,
        cmap="viridis",
        alpha=0.45,
        edgecolors="k",
        linewidths=0.3,
    )
    ellipses.set_array(means[:, 2])
    ax.add_collection(ellipses)
    fig.colorbar(ellipses, ax=ax, label="component height z (m)", shrink=0.8)
    reach = np.c_[widths, heights].max(axis=1) / 2
    lo, hi = (means[:, :2] - reach[:, None]).min(0), (means[:, :2] + reach[:, None]).max(0)
    if poses is not None:
        t = np.asarray(poses, dtype=float)[:, :3, 3]
        ax.plot(t[:, 0], t[:, 1], "r.-", lw=1, ms=3, label="camera path")
        ax.plot(t[:1, 0], t[:1, 1], "ro", ms=6, mfc="none", label="first frame")
        lo, hi = np.minimum(lo, t[:, :2].min(0)), np.maximum(hi, t[:, :2].max(0))
        ax.legend(loc="upper right", fontsize="small")
    pad = 0.05 * float(np.max(hi - lo)) + 1e-3
    ax.set_xlim(lo[0] - pad, hi[0] + pad)
    ax.set_ylim(lo[1] - pad, hi[1] + pad)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{means.shape[0]} components from above ({n_sigma:g}-sigma ellipses)")
    return fig


#: Colours of unknown, free and occupied in :func:`plot_occupancy_slice` (RGB).
OCCUPANCY_COLOURS = ((0.55, 0.55, 0.55), (1.0, 1.0, 1.0), (0.1, 0.1, 0.1))


def occupancy_slice(occupancy, z, lower, upper, resolution=0.05, **thresholds):
    """Labels of a horizontal slice: -1 unknown, 0 free, 1 occupied, one per cell.

    Parameters
    ----------
    occupancy : GaussianOccupancy
        Anything with ``classify(X, free_below, occupied_above)``.
    z : float
        Height of the slice (world z), metres.
    lower, upper : array-like of shape (2,)
        Corners (x, y) of the slice, metres.
    resolution : float, default=0.05
        Cell side, metres; each cell is classified at its centre.
    **thresholds
        ``free_below`` and ``occupied_above`` for ``classify``.

    Returns
    -------
    labels : ndarray of shape (n_y, n_x), dtype int64
        Row ``i``, column ``j``: the cell centred on ``lower + (j + 0.5, i + 0.5) *
        resolution``.
    """
    lower, upper = np.asarray(lower, dtype=float), np.asarray(upper, dtype=float)
    if lower.shape != (2,) or upper.shape != (2,) or not np.all(upper > lower):
        raise ValueError("lower and upper must be (x, y) corners with upper > lower.")
    n = np.ceil((upper - lower) / resolution).astype(int)
    x = lower[0] + (np.arange(n[0]) + 0.5) * resolution
    y = lower[1] + (np.arange(n[1]) + 0.5) * resolution
    X, Y = np.meshgrid(x, y)
    centres = np.c_[X.ravel(), Y.ravel(), np.full(X.size, float(z))]
    return occupancy.classify(centres, **thresholds).reshape(n[1], n[0])


def plot_occupancy_slice(occupancy, z, lower, upper, resolution=0.05, ax=None, **thresholds):
    """A horizontal slice of occupancy: free white, occupied black, unknown grey.

    Parameters are those of :func:`occupancy_slice`, and ``ax`` (matplotlib Axes or
    None). Returns the matplotlib Figure.
    """
    from matplotlib.colors import ListedColormap

    labels = occupancy_slice(occupancy, z, lower, upper, resolution, **thresholds)
    fig, (ax,) = _axes(ax, 1, (7, 6))
    extent = (lower[0], lower[0] + labels.shape[1] * resolution,
              lower[1], lower[1] + labels.shape[0] * resolution)  # fmt: skip
    ax.imshow(labels + 1, origin="lower", extent=extent, cmap=ListedColormap(OCCUPANCY_COLOURS),
              vmin=0, vmax=2, interpolation="nearest")  # fmt: skip
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"occupancy at z = {z:g} m: free white, occupied black, unknown grey")
    return fig
