"""Look at a map in 3-D in a web browser, live or as one self-contained HTML file.

Needs viser: ``pip install "sklearn-ihgmm[viewer]"``. :func:`show` starts a viewer on
localhost and returns a :class:`ViewerHandle` with its URL; :func:`export_html` writes
the same scene as one HTML file that opens from disk with no network.

What is drawn, each a layer the page can switch on and off (GUI checkboxes in the
live viewer, the scene tree in the static page):

- the Gaussians, as splats (each drawn as its own density) or as the surfaces of their
  ``n_sigma`` ellipsoids, coloured by height, weight or component (or by map, for a
  list of maps);
- the camera path and frustums of ``poses``, with the depth image on the frustum of
  its frame when ``depth`` is given;
- the points of that frame (and any ``points`` given), to compare with the model;
- a horizontal slice of the map's occupancy, when the object has an ``occupancy``
  method (probabilities in [0, 1], 0.5 unknown): a slider moves it in the live
  viewer; the static page holds a few fixed heights. It starts hidden for a map
  without free space (``n_free_components_ == 0``), whose slice has only occupied and
  unknown to show and would cover the splats; its checkbox (the scene tree in the
  static page) shows it.

Level of detail: maps above ``max_components`` (default 1,000) components are drawn
by coarser Gaussians, their neighbouring components moment-matched per cell of a grid
(:func:`merge_to_budget`), so a map of 10^5 components turns as fast as one of 1,000
even without a GPU (:doc:`/viewer` has the measured frame times).
This module only reads mixtures: nothing in the package imports it.

Examples
--------
>>> import pytest
>>> viser = pytest.importorskip("viser")  # the optional dependency
>>> import numpy as np
>>> from sklearn_ihgmm import IHGaussianMixture
>>> from sklearn_ihgmm._mixture import fitted_from_params
>>> from sklearn_ihgmm.viewer import export_html, show
>>> gmm = fitted_from_params(IHGaussianMixture, [0.5, 0.5], [[-1, 0, 0], [1, 0, 0]],
...                          [np.eye(3) * 0.01] * 2)
>>> with show(gmm) as viewer:
...     viewer.url.startswith("http://127.0.0.1:")
True
>>> import tempfile, pathlib
>>> path = pathlib.Path(tempfile.mkdtemp()) / "map.html"
>>> export_html(gmm, path) == path
True
>>> b"__VISER_EMBED_DATA__" in path.read_bytes()
True
"""

import contextlib
import io
import threading
import time
from numbers import Integral
from pathlib import Path

import numpy as np

from ._atomic import write_atomic
from ._checks import check_real, check_rigid_pose, mixture_arrays
from ._colors import distinct_colors, viridis

__all__ = [
    "ViewerHandle",
    "colors_by",
    "ellipsoid_axes",
    "export_html",
    "merge_to_budget",
    "show",
]

#: Default level of detail: above this many components, neighbours are merged until at
#: most this many are drawn (software WebGL, no GPU, turns 1,000 splats at about 20
#: frames a second on 2 cores, 10^4 at 7; :doc:`/viewer` has the measurements).
MAX_COMPONENTS = 1_000
LEVELS_OF_DETAIL = ("merge", "heaviest")
COLOR_MODES = ("height", "weight", "component", "map")
#: One colour a map in a list (matplotlib's tab10, the first five).
_MAP_COLORS = np.array(
    [[0.122, 0.467, 0.706], [1.0, 0.498, 0.055], [0.173, 0.627, 0.173], [0.839, 0.153, 0.157],
     [0.58, 0.404, 0.741]]
)  # fmt: skip
_PATH_COLOR = (220, 40, 40)
_POINT_COLOR = (90, 90, 90)
#: Camera frustums drawn at most (evenly spaced along the path, and the depth's frame).
_MAX_FRUSTUMS = 40
#: Points of a frame drawn at most (an even subsample).
_MAX_POINTS = 50_000


def _viser():
    try:
        import viser
    except ImportError as exc:
        raise ImportError(
            'The 3-D viewer needs viser: pip install "sklearn-ihgmm[viewer]".'
        ) from exc
    return viser


# ---------------------------------------------------------------- geometry
def ellipsoid_axes(covariances, n_sigma=2.0):
    """Rotations and half-axis lengths of the ``n_sigma`` ellipsoids of covariances.

    The ellipsoid ``(x - mu)^T Sigma^-1 (x - mu) = n_sigma^2`` is the unit sphere
    scaled by ``n_sigma sqrt(lambda)`` along the eigenvectors of ``Sigma``.

    Parameters
    ----------
    covariances : array-like of shape (n, 3, 3)
    n_sigma : float, default=2.0

    Returns
    -------
    rotations : ndarray of shape (n, 3, 3)
        Columns: the axes (eigenvectors), a rotation (determinant +1).
    half_lengths : ndarray of shape (n, 3)
        ``n_sigma sqrt(lambda)`` along each column (negative rounding clipped to 0).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.viewer import ellipsoid_axes
    >>> R, s = ellipsoid_axes([np.diag([4.0, 1.0, 0.25])], n_sigma=1)
    >>> s.round(6).tolist()
    [[0.5, 1.0, 2.0]]
    """
    n_sigma = check_real(n_sigma, "n_sigma", positive=True)
    lam, vecs = np.linalg.eigh(np.asarray(covariances, dtype=np.float64))
    flip = np.linalg.det(vecs) < 0
    vecs[flip, :, 0] *= -1  # a rotation, not a reflection: the same axes
    return vecs, n_sigma * np.sqrt(np.maximum(lam, 0.0))


def _wxyz(rotations):
    from scipy.spatial.transform import Rotation

    xyzw = Rotation.from_matrix(rotations).as_quat()
    return np.roll(xyzw.reshape(-1, 4), 1, axis=1)


def colors_by(mode, means, weights, map_index=None):
    """RGB in [0, 1] of each component: by ``"height"``, ``"weight"``, ``"component"``, ``"map"``.

    ``"height"``: viridis of the mean's z (world z up), lowest purple, highest yellow;
    ``"weight"``: viridis of log10 of the weight; ``"component"``: a distinct hue per
    index (golden-ratio steps); ``"map"``: one colour per map (``map_index``).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.viewer import colors_by
    >>> c = colors_by("height", np.array([[0, 0, 0.0], [0, 0, 2.0]]), np.ones(2) / 2)
    >>> c.round(2).tolist()  # the lowest purple, the highest yellow
    [[0.27, 0.0, 0.33], [0.99, 0.91, 0.14]]
    """
    n = means.shape[0]
    if mode == "height":
        return viridis(means[:, 2])
    if mode == "weight":
        return viridis(np.log10(np.maximum(weights, 1e-300)))
    if mode == "component":
        return distinct_colors(n)
    if mode == "map":
        index = np.zeros(n, dtype=np.intp) if map_index is None else np.asarray(map_index)
        return _MAP_COLORS[index % len(_MAP_COLORS)]
    raise ValueError(
        f"color must be one of {', '.join(map(repr, COLOR_MODES))} or RGB; got {mode!r}."
    )


def _unit_sphere():
    import trimesh

    sphere = trimesh.creation.icosphere(subdivisions=1)
    return np.asarray(sphere.vertices, dtype=np.float32), np.asarray(sphere.faces, dtype=np.uint32)


def _depth_picture(depth):
    """The depth image as RGB uint8 (viridis of the depth, no measurement black)."""
    z = np.asarray(depth, dtype=np.float64)
    valid = np.isfinite(z) & (z > 0)
    rgb = np.zeros(z.shape + (3,))
    if valid.any():
        rgb[valid] = viridis(z[valid])
    return (255 * rgb).astype(np.uint8)


def _occupancy_colors(p):
    """Free blue, unknown (0.5) grey, occupied red: RGB uint8 of probabilities."""
    p = np.clip(np.nan_to_num(np.asarray(p, dtype=np.float64), nan=0.5), 0.0, 1.0)
    free, unknown, occupied = np.array([[59, 76, 192], [221, 221, 221], [180, 4, 38]], float)
    low = unknown + (free - unknown) * (1 - 2 * np.minimum(p, 0.5))[..., None]
    return np.where((p > 0.5)[..., None], unknown + (occupied - unknown) * (2 * p - 1)[..., None],
                    low).astype(np.uint8)  # fmt: skip


# --------------------------------------------------------- level of detail
def merge_to_budget(weights, means, covariances, max_components, groups=None):
    """Merge neighbouring components until at most ``max_components`` are left.

    The components are binned by their means on a cubic grid (one grid a group:
    components of different ``groups`` never merge) whose cell is the smallest
    found, by bisection of its size, that leaves at most ``max_components``
    occupied cells; each cell's components become one Gaussian with their mass,
    mean and covariance (moment matching, :func:`~sklearn_ihgmm.maps.merge_moments`),
    so the coarse mixture has the same first two moments in every cell: the same
    surfaces, drawn with fewer, wider Gaussians. A cell holding one component
    keeps it unchanged.

    Parameters
    ----------
    weights : array-like of shape (n,)
        Non-negative masses (a cell of zero mass merges its components equally).
    means : array-like of shape (n, 3)
    covariances : array-like of shape (n, 3, 3)
    max_components : int
        At least the number of groups.
    groups : array-like of int of shape (n,) or None, default=None
        E.g. the map of each component in a list of maps.

    Returns
    -------
    weights, means, covariances : ndarray
        The merged components, at most ``max_components`` (all of them, unchanged,
        when there are no more than that).
    labels : ndarray of shape (n,)
        The merged component of each input component.
    cell_size : float
        The grid's cell, in the units of the means (0 when nothing was merged).

    Examples
    --------
    >>> import numpy as np
    >>> from sklearn_ihgmm.viewer import merge_to_budget
    >>> means = np.array([[0.0, 0, 0], [0.1, 0, 0], [5.0, 0, 0]])
    >>> w, mu, cov, labels, size = merge_to_budget([1, 1, 2], means, [np.eye(3) * 1e-4] * 3, 2)
    >>> w.tolist(), mu[:, 0].round(3).tolist(), labels.tolist()
    ([2.0, 2.0], [0.05, 5.0], [0, 0, 1])
    """
    from ._mixture import merge_by_label

    w = np.asarray(weights, dtype=np.float64)
    mu = np.asarray(means, dtype=np.float64)
    cov = np.asarray(covariances, dtype=np.float64)
    n = len(w)
    g = np.zeros(n, dtype=np.int64) if groups is None else np.asarray(groups, dtype=np.int64)
    if not isinstance(max_components, Integral) or max_components < 1:
        raise ValueError(f"max_components must be a positive integer; got {max_components!r}.")
    if w.shape != (n,) or mu.shape != (n, 3) or cov.shape != (n, 3, 3) or g.shape != (n,):
        raise ValueError(
            "weights, means, covariances and groups must have shapes (n,), (n, 3), "
            f"(n, 3, 3) and (n,); got {w.shape}, {mu.shape}, {cov.shape} and {g.shape}."
        )
    if n <= max_components:
        return w, mu, cov, np.arange(n), 0.0
    _, g = np.unique(g, return_inverse=True)
    g = g.ravel()
    if max_components < g.max() + 1:
        raise ValueError(
            f"max_components must be at least the number of maps ({g.max() + 1}); "
            f"got {max_components}."
        )
    lo = mu.min(axis=0)
    extent = max(float(np.ptp(mu, axis=0).max()), 1e-9)

    def cells(size):  # one integer a cell: at most 2^16 cells an axis, so no overflow
        ijk = np.minimum(np.floor((mu - lo) / size), 65535).astype(np.int64)
        return ((g << 16 | ijk[:, 0]) << 16 | ijk[:, 1]) << 16 | ijk[:, 2]

    def count(size):
        return len(np.unique(cells(size)))

    coarse, fine = 2.0 * extent, extent / 65535  # one cell a group; the finest grid
    if count(fine) <= max_components:  # means nearly repeated: merge only those
        coarse = fine
    else:
        for _ in range(40):  # bisection of log(size): a few cells' accuracy is enough
            size = np.sqrt(coarse * fine)
            c = count(size)
            if c <= max_components:
                coarse = size
                if c >= 0.95 * max_components:
                    break
            else:
                fine = size
            if coarse / fine < 1.01:
                break
    _, labels = np.unique(cells(coarse), return_inverse=True)
    labels = labels.ravel()
    mass = np.bincount(labels, w)
    w = np.where(mass[labels] > 0, w, 1.0)  # a massless cell: its components equally
    merged_w, merged_mu, merged_cov = merge_by_label(w, mu, cov, labels)
    merged_w[mass <= 0] = 0.0
    return merged_w, merged_mu, merged_cov, labels, float(coarse)


# ------------------------------------------------------------------ inputs
class _Layers:
    """What the scene holds, as plain arrays (checked once, drawn by :func:`_draw`)."""

    def __init__(
        self, obj, poses, depth, intrinsics, frame, points, color, max_components, level_of_detail
    ):
        objs = list(obj) if isinstance(obj, (list, tuple)) else [obj]
        if not objs:
            raise ValueError("obj must be a fitted mixture, a map, or a non-empty list of them.")
        parts = []
        for i, model in enumerate(objs):
            weights, means, covs = mixture_arrays(model)
            if means.shape[1] != 3:
                raise ValueError(
                    f"The viewer draws 3-D mixtures; obj[{i}] has {means.shape[1]} features."
                )
            masses = getattr(model, "masses_", None)
            weights = weights * (1.0 if masses is None else float(np.sum(masses)))
            parts.append((weights, means, covs))
        self.objects = objs
        self.map_index = np.concatenate([np.full(len(w), i) for i, (w, _, _) in enumerate(parts)])
        self.weights = np.concatenate([w for w, _, _ in parts])
        self.means = np.concatenate([m for _, m, _ in parts])
        self.covariances = np.concatenate([c for _, _, c in parts])
        self.n_total = len(self.weights)
        self.color = self._check_color(color, len(objs))
        self.set_level_of_detail(max_components, level_of_detail)
        self.poses = self._check_poses(poses)
        self.frame, self.depth, self.intrinsics = self._check_depth(depth, intrinsics, frame)
        self.points = self._frame_points(points)
        reach = 2 * np.sqrt(np.maximum(np.einsum("kii->ki", self.covariances), 0.0))
        lo = (self.means - reach).min(axis=0)
        hi = (self.means + reach).max(axis=0)
        if self.poses is not None:
            lo, hi = (
                np.minimum(lo, self.poses[:, :3, 3].min(0)),
                np.maximum(hi, self.poses[:, :3, 3].max(0)),
            )
        self.lo, self.hi = lo, hi
        self.size = max(float(np.linalg.norm(hi - lo)), 1e-3)
        self.occupancy = [
            (i, model)
            for i, model in enumerate(objs)
            if callable(getattr(model, "occupancy", None))
        ]
        # a map that knows no free space has only occupied and unknown to show: its
        # slice starts hidden so that it does not cover the splats
        self.slice_shown = any(
            getattr(model, "n_free_components_", 1) > 0 for _, model in self.occupancy
        )

    def set_level_of_detail(self, max_components, level_of_detail):
        """The drawn components (``drawn_*``): all, merged per cell, or the heaviest."""
        if max_components is not None and (
            not isinstance(max_components, Integral) or max_components < 1
        ):
            raise ValueError(
                f"max_components must be a positive integer or None; got {max_components!r}."
            )
        if level_of_detail not in LEVELS_OF_DETAIL:
            raise ValueError(
                f"level_of_detail must be one of {', '.join(map(repr, LEVELS_OF_DETAIL))}; "
                f"got {level_of_detail!r}."
            )
        budget = self.n_total if max_components is None else int(max_components)
        self.max_components, self.level_of_detail = budget, level_of_detail
        self.cell_size = 0.0
        rgb = self.color if isinstance(self.color, np.ndarray) else None
        if self.n_total > budget and level_of_detail == "merge":
            w, mu, cov, labels, self.cell_size = merge_to_budget(
                self.weights, self.means, self.covariances, budget, self.map_index
            )
            first = np.unique(labels, return_index=True)[1]  # each cell's map: its first's
            self.drawn_map_index = self.map_index[first]
            if rgb is not None:  # each cell's colour: its components', mass-weighted
                share = np.where(np.bincount(labels, self.weights)[labels] > 0, self.weights, 1.0)
                rgb = np.stack([np.bincount(labels, share * rgb[:, c]) for c in range(3)], 1)
                rgb = np.clip(rgb / np.bincount(labels, share)[:, None], 0.0, 1.0)
            self.drawn_weights, self.drawn_means, self.drawn_covariances = w, mu, cov
        else:
            drawn = np.arange(self.n_total)
            if self.n_total > budget:  # the heaviest components
                drawn = np.sort(np.argsort(-self.weights, kind="stable")[:budget])
            self.drawn_map_index = self.map_index[drawn]
            rgb = None if rgb is None else rgb[drawn]
            self.drawn_weights = self.weights[drawn]
            self.drawn_means = self.means[drawn]
            self.drawn_covariances = self.covariances[drawn]
        self.drawn_rgb = rgb
        self.n_drawn = len(self.drawn_weights)

    def lod_note(self):
        """What the panel says of the level of detail ("" when every component is drawn)."""
        if self.n_drawn == self.n_total:
            return ""
        if self.level_of_detail == "heaviest":
            return f" ({self.n_drawn} heaviest drawn)"
        return f" ({self.n_drawn} drawn, merged per {self.cell_size:.3g} m cell)"

    def _check_color(self, color, n_objects):
        if color is None:
            return "map" if n_objects > 1 else "height"
        if isinstance(color, str):
            if color not in COLOR_MODES:
                raise ValueError(
                    f"color must be one of {', '.join(map(repr, COLOR_MODES))} or RGB in [0, 1]; "
                    f"got {color!r}."
                )
            return color
        rgb = np.asarray(color, dtype=np.float64)
        if rgb.shape not in ((3,), (self.n_total, 3)) or not np.all((rgb >= 0) & (rgb <= 1)):
            raise ValueError(
                "color as RGB must be in [0, 1], of shape (3,) or (n_components, 3) = "
                f"({self.n_total}, 3); got shape {rgb.shape}."
            )
        return np.broadcast_to(rgb, (self.n_total, 3)).copy()

    def colors(self, mode=None):
        """RGB in [0, 1] of the drawn components."""
        mode = self.color if mode is None else mode
        if isinstance(mode, np.ndarray):
            return self.drawn_rgb
        return colors_by(mode, self.drawn_means, self.drawn_weights, self.drawn_map_index)

    @staticmethod
    def _check_poses(poses):
        if poses is None:
            return None
        P = np.asarray(poses, dtype=np.float64)
        if P.ndim != 3 or P.shape[1:] != (4, 4) or len(P) == 0:
            raise ValueError(f"poses must have shape (n_frames, 4, 4); got {P.shape}.")
        out = np.empty_like(P)
        for i, pose in enumerate(P):
            try:
                R, t = check_rigid_pose(pose)
            except ValueError as exc:
                raise ValueError(f"poses[{i}]: {exc}") from None
            out[i] = np.eye(4)
            out[i, :3, :3], out[i, :3, 3] = R, t
        return out

    def _check_depth(self, depth, intrinsics, frame):
        from .camera import Intrinsics

        cam = None if intrinsics is None else Intrinsics.coerce(intrinsics)
        n = 1 if self.poses is None else len(self.poses)
        if not isinstance(frame, Integral) or not -n <= frame < n:
            raise ValueError(f"frame must be an index into poses (-{n} to {n - 1}); got {frame!r}.")
        if depth is None:
            return int(frame) % n, None, cam
        z = np.asarray(depth)
        if z.ndim != 2:
            raise ValueError(f"depth must be one depth image (H, W); got shape {z.shape}.")
        if cam is None:
            raise ValueError("depth needs intrinsics (an Intrinsics or a preset name).")
        return int(frame) % n, z, cam

    def frame_pose(self):
        return np.eye(4) if self.poses is None else self.poses[self.frame]

    def _frame_points(self, points):
        from .depth import depth_to_points

        found = []
        if points is not None:
            P = np.asarray(points, dtype=np.float64)
            if P.ndim != 2 or P.shape[1] != 3:
                raise ValueError(f"points must have shape (n, 3); got {P.shape}.")
            found.append(P)
        if self.depth is not None:
            c = self.intrinsics
            found.append(
                depth_to_points(
                    self.depth, c.fx, c.fy, c.cx, c.cy, c.depth_scale, pose=self.frame_pose()
                )
            )
        if not found:
            return None
        P = np.concatenate(found)
        return P[:: max(1, -(-len(P) // _MAX_POINTS))]

    def camera_fov(self):
        """Vertical field of view (radians) and aspect of the frustums."""
        c = self.intrinsics
        if self.depth is not None:
            h, w = self.depth.shape
        elif c is not None:
            h, w = 2 * c.cy + 1, 2 * c.cx + 1
        else:
            return np.pi / 3, 4 / 3
        fy = c.fy if c is not None else 525.0 * h / 480
        return 2 * np.arctan2(h / 2, fy), w / h

    def slice_heights(self, n):
        """``n`` heights spread over the components' z range (10 % to 90 %)."""
        lo, hi = self.lo[2], self.hi[2]
        return lo + (hi - lo) * np.linspace(0.1, 0.9, n) if n > 1 else np.array([(lo + hi) / 2])

    def occupancy_slice(self, model, z, cells):
        """Occupancy on a ``cells``-wide grid over the map's x-y extent at height ``z``."""
        lo, hi = self.lo[:2], self.hi[:2]
        step = max(float(np.max(hi - lo)), 1e-3) / cells
        nx, ny = (np.ceil((hi - lo) / step).astype(int) + 1).tolist()
        xs, ys = lo[0] + step * (np.arange(nx) + 0.5), lo[1] + step * (np.arange(ny) + 0.5)
        X, Y = np.meshgrid(xs, ys)  # rows: y
        grid = np.c_[X.ravel(), Y.ravel(), np.full(X.size, z)]
        p = np.asarray(model.occupancy(grid), dtype=np.float64).reshape(X.shape)
        centre = np.array([(xs[0] + xs[-1]) / 2, (ys[0] + ys[-1]) / 2, z])
        # viser lays an image's row 0 at its local -y edge: rows of p go up in y already
        return _occupancy_colors(p), nx * step, ny * step, centre


# ------------------------------------------------------------------ drawing
def _add_gaussians(server, layers, style, n_sigma, color, opacity, visible=True):
    """The drawn components, one node per map under ``/gaussians``."""
    rgb = layers.colors(color)
    handles = []
    for i in range(len(layers.objects)):
        mine = layers.drawn_map_index == i
        if not mine.any():
            continue
        name = "/gaussians" if len(layers.objects) == 1 else f"/gaussians/map{i}"
        means, covs = layers.drawn_means[mine], layers.drawn_covariances[mine]
        if style == "splats":
            handles.append(
                server.scene.add_gaussian_splats(
                    name,
                    centers=means,
                    covariances=covs,
                    rgbs=rgb[mine],
                    opacities=np.full((len(means), 1), opacity),
                    visible=visible,
                )
            )
        else:
            R, s = ellipsoid_axes(covs, n_sigma)
            vertices, faces = _unit_sphere()
            handles.append(
                server.scene.add_batched_meshes_simple(
                    name,
                    vertices,
                    faces,
                    batched_wxyzs=_wxyz(R),
                    batched_positions=means,
                    batched_scales=s,
                    batched_colors=(255 * rgb[mine]).astype(np.uint8),
                    opacity=None if opacity >= 1 else opacity,
                    cast_shadow=False,
                    receive_shadow=False,
                    visible=visible,
                )
            )
    return handles


def _add_cameras(server, layers, visible=True):
    if layers.poses is None:
        return []
    P = layers.poses
    t = P[:, :3, 3]
    handles = []
    if len(P) > 1:
        segments = np.stack([t[:-1], t[1:]], axis=1)
        handles.append(
            server.scene.add_line_segments(
                "/cameras/path", segments, _PATH_COLOR, thickness=2.0, thickness_units="screen",
                visible=visible,
            )
        )  # fmt: skip
    shown = set(np.linspace(0, len(P) - 1, min(len(P), _MAX_FRUSTUMS)).round().astype(int).tolist())
    shown.add(layers.frame)
    fov, aspect = layers.camera_fov()
    wxyz = _wxyz(P[:, :3, :3])
    picture = None if layers.depth is None else _depth_picture(layers.depth)
    for i in sorted(shown):
        with_image = picture is not None and i == layers.frame
        handles.append(
            server.scene.add_camera_frustum(
                f"/cameras/frame{i}",
                fov=fov,
                aspect=aspect,
                scale=0.03 * layers.size,
                thickness=1.5,
                thickness_units="screen",
                color=_PATH_COLOR,
                image=picture if with_image else None,
                wxyz=wxyz[i],
                position=t[i],
                visible=visible,
            )
        )
    return handles


def _add_points(server, layers, visible=True):
    if layers.points is None:
        return []
    return [
        server.scene.add_point_cloud(
            "/points",
            layers.points,
            _POINT_COLOR,
            point_size=0.003 * layers.size,
            precision="float32",
            visible=visible,
        )
    ]


def _add_slice(server, layers, model, z, cells, name, visible=True):
    image, width, height, centre = layers.occupancy_slice(model, z, cells)
    return server.scene.add_image(
        name, image, width, height, format="png", position=centre, visible=visible,
        cast_shadow=False, receive_shadow=False,
    )  # fmt: skip


def _set_camera(server, layers):
    centre = (layers.lo + layers.hi) / 2
    server.initial_camera.look_at = centre
    server.initial_camera.position = centre + layers.size * np.array([-0.6, -0.9, 0.7])
    server.initial_camera.up = (0.0, 0.0, 1.0)


@contextlib.contextmanager
def _quiet():
    """viser prints a banner on start and a line on stop: the caller prints the URL."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def _check_style(style, n_sigma, opacity, cells):
    if style not in ("splats", "ellipsoids"):
        raise ValueError(f"style must be 'splats' or 'ellipsoids'; got {style!r}.")
    check_real(n_sigma, "n_sigma", positive=True)
    if not 0 < check_real(opacity, "opacity") <= 1:
        raise ValueError(f"opacity must be in (0, 1]; got {opacity!r}.")
    if not isinstance(cells, Integral) or not 2 <= cells <= 2048:
        raise ValueError(f"slice_cells must be an integer in [2, 2048]; got {cells!r}.")


class ViewerHandle:
    """A running viewer: its ``url``, the viser ``server`` and ``stop()``.

    ``controls`` maps each GUI control's label to its viser handle (e.g.
    ``viewer.controls["Gaussians"].value = False`` hides that layer for every page).
    A context manager: leaving the ``with`` block stops the viewer.
    """

    def __init__(self, server, url, threads, controls=None):
        self.server = server
        self.url = url
        self.controls = {} if controls is None else controls
        self._threads = threads
        self._stopped = False

    def stop(self):
        """Stop the server: its port is closed and its threads have ended on return."""
        if self._stopped:
            return
        self._stopped = True
        with _quiet():
            self.server.stop()
        executor = getattr(self.server, "_thread_executor", None)
        if executor is not None:
            executor.shutdown(wait=True)
        for thread in self._threads():
            thread.join(timeout=5.0)

    def wait(self):
        """Block until interrupted (Ctrl-C), then stop."""
        try:
            while True:
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
        finally:
            self.stop()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.stop()

    def __repr__(self):
        return f"ViewerHandle(url={self.url!r}{', stopped' if self._stopped else ''})"


def _start(host, port):
    viser = _viser()
    if not isinstance(port, Integral) or not 0 <= port <= 65535:
        raise ValueError(f"port must be an integer in [0, 65535] (0: any free port); got {port!r}.")
    before = set(threading.enumerate())
    with _quiet():
        server = viser.ViserServer(host=host, port=int(port), verbose=False)
    return server, lambda: [t for t in threading.enumerate() if t not in before]


def _draw_static(server, layers, style, n_sigma, opacity, n_slices, cells):
    _add_gaussians(server, layers, style, n_sigma, None, opacity)
    _add_cameras(server, layers)
    _add_points(server, layers)
    heights = layers.slice_heights(n_slices)
    for i, model in layers.occupancy:
        for k, z in enumerate(heights):
            name = f"/occupancy{'' if len(layers.objects) == 1 else f'/map{i}'}/z={z:.2f}"
            _add_slice(
                server, layers, model, z, cells, name,
                visible=layers.slice_shown and k == len(heights) // 2,
            )  # fmt: skip
    _set_camera(server, layers)


def show(
    obj,
    *,
    poses=None,
    depth=None,
    intrinsics=None,
    frame=-1,
    points=None,
    host="127.0.0.1",
    port=0,
    style="splats",
    color=None,
    n_sigma=2.0,
    opacity=1.0,
    max_components=MAX_COMPONENTS,
    level_of_detail="merge",
    slice_cells=128,
):
    """Start a 3-D viewer of a map in the browser; return its handle (URL, ``stop()``).

    Parameters
    ----------
    obj : fitted mixture, GaussianMixtureMap, or list of them
        Any 3-D mixture with ``weights_``, ``means_``, ``covariances_`` (a map's
        ``model_``), in the world frame (z up). A list: several robots' maps, each
        in its own colour.
    poses : array-like of shape (n_frames, 4, 4) or None, default=None
        Camera-to-world poses (OpenCV camera: x right, y down, z forward): the camera
        path and its frustums.
    depth : array-like of shape (H, W) or None, default=None
        The depth image of frame ``frame``: drawn on its frustum, and its points
        (back-projected with ``intrinsics`` and the frame's pose) drawn as a layer.
    intrinsics : Intrinsics, str or None, default=None
        The camera (or a preset name); needed with ``depth``; sets the frustums' shape.
    frame : int, default=-1
        Index into ``poses`` of the frame of ``depth``.
    points : array-like of shape (n, 3) or None, default=None
        World points to draw beside the model (at most 50,000 drawn, evenly subsampled).
    host : str, default="127.0.0.1"
        Interface to listen on: localhost only unless the caller asks
        (``"0.0.0.0"``: every interface).
    port : int, default=0
        0: a free port chosen by the system.
    style : {"splats", "ellipsoids"}, default="splats"
        Each Gaussian as its density (splat) or as its ``n_sigma`` ellipsoid surface.
    color : {"height", "weight", "component", "map"}, RGB or None, default=None
        None: ``"height"`` (``"map"`` for a list). RGB in [0, 1]: of shape (3,) or
        (n_components, 3) (all maps' components in order).
    n_sigma : float, default=2.0
        Size of the ellipsoids.
    opacity : float, default=1.0
        Opacity of the splats (the peak of each) and ellipsoids.
    max_components : int or None, default=1_000
        Level of detail: at most this many Gaussians are drawn (None: every
        component; the live panel's "Drawn at most" menu changes it). Without a GPU
        (software WebGL, 2 cores) a page turns 1,000 splats at about 20 frames a
        second and 10^4 at 7 (3 to 8 and about 1 under heavy load); a larger budget
        is for a machine with a GPU.
    level_of_detail : {"merge", "heaviest"}, default="merge"
        What is drawn above ``max_components``: ``"merge"``, neighbouring components
        moment-matched into one per cell of a grid as fine as the budget allows
        (:func:`merge_to_budget`: the same surfaces, coarser); ``"heaviest"``, the
        ``max_components`` largest weights (the rest left out).
    slice_cells : int, default=128
        Cells across the occupancy slice (its longer side).

    Returns
    -------
    viewer : ViewerHandle
        ``viewer.url`` to open; ``viewer.stop()`` (or a ``with`` block) ends it.

    Raises
    ------
    ImportError
        Without viser: ``pip install "sklearn-ihgmm[viewer]"``.
    """
    _check_style(style, n_sigma, opacity, slice_cells)
    layers = _Layers(
        obj, poses, depth, intrinsics, frame, points, color, max_components, level_of_detail
    )
    server, threads = _start(host, port)
    try:
        controls = _build_live(server, layers, style, n_sigma, opacity, slice_cells)
    except BaseException:
        ViewerHandle(server, "", threads).stop()
        raise
    shown = "localhost" if host in ("0.0.0.0", "::") else host
    return ViewerHandle(server, f"http://{shown}:{server.get_port()}", threads, controls)


def _build_live(server, layers, style, n_sigma, opacity, cells):
    """The scene and its GUI: one checkbox a layer, colour and style, the slice height."""
    state = {"style": style, "color": layers.color, "n_sigma": n_sigma}
    gaussians = _add_gaussians(server, layers, style, n_sigma, None, opacity)
    cameras = _add_cameras(server, layers)
    points = _add_points(server, layers)
    gui = server.gui

    def summary():
        return (
            f"**{layers.n_total} components**"
            + layers.lod_note()
            + (f", {len(layers.objects)} maps" if len(layers.objects) > 1 else "")
        )

    note = gui.add_markdown(summary())
    show_gaussians = gui.add_checkbox("Gaussians", True)
    controls = {"Gaussians": show_gaussians}

    def redraw(_=None):
        for handle in gaussians:
            handle.remove()
        gaussians[:] = _add_gaussians(
            server, layers, state["style"], state["n_sigma"], state["color"], opacity,
            visible=show_gaussians.value,
        )  # fmt: skip

    def toggle(handles, checkbox):
        def on_update(_):
            for handle in handles:
                handle.visible = checkbox.value

        checkbox.on_update(on_update)

    toggle(gaussians, show_gaussians)
    budgets = sorted({1_000, 10_000, 100_000, layers.max_components})
    budgets = [f"{b:,}" for b in budgets if b < layers.n_total]
    if budgets:  # a level of detail to choose (a larger budget wants a GPU)
        current = layers.max_components
        current = f"{current:,}" if current < layers.n_total else "all"
        detail = controls["Drawn at most"] = gui.add_dropdown(
            "Drawn at most", budgets + ["all"], initial_value=current
        )

        @detail.on_update
        def _(_):
            budget = None if detail.value == "all" else int(detail.value.replace(",", ""))
            layers.set_level_of_detail(budget, layers.level_of_detail)
            note.content = summary()
            redraw()

    modes = [m for m in COLOR_MODES if m != "map" or len(layers.objects) > 1]
    if isinstance(layers.color, str):
        color = controls["Colour by"] = gui.add_dropdown(
            "Colour by", modes, initial_value=layers.color
        )

        @color.on_update
        def _(_):
            state["color"] = color.value
            redraw()

    draw_as = controls["Draw as"] = gui.add_dropdown(
        "Draw as", ["splats", "ellipsoids"], initial_value=style
    )
    sigma = controls["Ellipsoid n sigma"] = gui.add_slider(
        "Ellipsoid n sigma", 0.5, 4.0, 0.5, float(n_sigma)
    )

    @draw_as.on_update
    def _(_):
        state["style"] = draw_as.value
        redraw()

    @sigma.on_update
    def _(_):
        state["n_sigma"] = sigma.value
        if state["style"] == "ellipsoids":
            redraw()

    if cameras:
        controls["Camera path"] = gui.add_checkbox("Camera path", True)
        toggle(cameras, controls["Camera path"])
    if points:
        controls["Frame points"] = gui.add_checkbox("Frame points", True)
        toggle(points, controls["Frame points"])
    if layers.occupancy:
        z0 = float(layers.slice_heights(1)[0])
        show_slice = gui.add_checkbox("Occupancy slice", layers.slice_shown)
        controls["Occupancy slice"] = show_slice
        height = controls["Slice height (m)"] = gui.add_slider(
            "Slice height (m)", float(layers.lo[2]), float(max(layers.hi[2], layers.lo[2] + 1e-3)),
            0.01, z0,
        )  # fmt: skip
        slices = []

        def draw_slice(_=None):
            for handle in slices:
                handle.remove()
            slices[:] = [
                _add_slice(server, layers, model, height.value, cells,
                           f"/occupancy{'' if len(layers.objects) == 1 else f'/map{i}'}",
                           visible=show_slice.value)
                for i, model in layers.occupancy
            ]  # fmt: skip

        draw_slice()
        height.on_update(draw_slice)
        toggle(slices, show_slice)
    _set_camera(server, layers)
    return controls


def export_html(
    obj,
    path,
    *,
    poses=None,
    depth=None,
    intrinsics=None,
    frame=-1,
    points=None,
    style="splats",
    color=None,
    n_sigma=2.0,
    opacity=1.0,
    max_components=MAX_COMPONENTS,
    level_of_detail="merge",
    n_slices=5,
    slice_cells=128,
    dark_mode=False,
):
    """Write the viewer's scene as one self-contained HTML file (opens with no network).

    The parameters are those of :func:`show`. The page's scene tree (the button at the
    top right) switches the layers on and off: ``/gaussians`` (one node a map),
    ``/cameras``, ``/points`` and ``/occupancy``, whose ``n_slices`` fixed heights
    (10 % to 90 % of the map's height) start with the middle one shown. The camera
    can be fixed by URL parameters: ``page.html?initialCameraPosition=x,y,z&
    initialCameraLookAt=x,y,z&initialCameraUp=0,0,1``. The file is written atomically.

    Returns
    -------
    path : pathlib.Path
    """
    _check_style(style, n_sigma, opacity, slice_cells)
    if not isinstance(n_slices, Integral) or n_slices < 1:
        raise ValueError(f"n_slices must be a positive integer; got {n_slices!r}.")
    layers = _Layers(
        obj, poses, depth, intrinsics, frame, points, color, max_components, level_of_detail
    )
    server, threads = _start("127.0.0.1", 0)  # the scene lives in a server: localhost, briefly
    handle = ViewerHandle(server, "", threads)
    try:
        _draw_static(server, layers, style, n_sigma, opacity, n_slices, slice_cells)
        html = server.scene.as_html(dark_mode=bool(dark_mode))
    finally:
        handle.stop()
    path = Path(path)
    write_atomic(path, html.encode("utf-8"))
    return path
