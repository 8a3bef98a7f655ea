"""Fusion accuracy, map size, growth, add time and map deltas; JSON out.

For every data set (the shared TUM fr1/xyz 30 frames, ICL-NUIM 5 and Redwood 5 frames
with their poses, and a 100-frame sequence of the synthetic room: one lap of its camera
path, then the same poses again with new sensor noise), each frame is fitted with
``IHGaussianMixture()`` on its 0.1 m voxel-filtered camera-frame points, moved with its
camera-to-world pose and added to a :class:`~sklearn_ihgmm.GaussianMixtureMap`
(models only, never points). The yardstick: all frames' world points together, voxel
filtered at 0.1 m, scored with ``reconstruction_accuracy`` and the mean log-likelihood
(``score``), and one ``IHGaussianMixture()`` refitted on them.

Beside the maps: control and reference rows (the same refit on a shifted voxel grid, on
the raw points of half of the frames, on every point the frames' models were fitted
on; each frame's model on its own points: what a map built from models alone can be
expected to reach), the re-compression from pseudo voxel means that was tried and
dropped, and a held-out comparison (models of the even frames scored on the odd frames'
world points and the other way round, so that no model was fitted on what it is
scored on).

Run from the repository root::

    PYTHONPATH=$PWD python benchmarks/bench_fusion.py [--quick] [-o benchmarks/results/fusion.json]
"""

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import _common  # noqa: F401  (one thread everywhere; before numpy)
import numpy as np

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm.camera import Intrinsics
from sklearn_ihgmm.depth import DepthMapTransformer
from sklearn_ihgmm.io import quaternion_to_matrix, read_depth_png
from sklearn_ihgmm.metrics import reconstruction_accuracy

ROOT = Path(__file__).resolve().parent
_FLIP_Y = np.diag([1.0, -1.0, 1.0])  # ICL-NUIM's poses are for fy = -480


#: Voxel grids shifted by these offsets (metres, all three axes) for the control rows.
GRID_SHIFTS = (0.03, 0.05)
_SURFACE = {}  # id(world points) -> (cells seen by the first half of the frames, all)
_SHIFTED = {}  # id(world points) -> {offset: the same raw points voxel filtered shifted}
_PER_FRAME = {}  # id(world points) -> (each frame's world cell sums, its fitted points)


def _cell_sums(P, offset, size=0.1):
    """(cell keys, coordinate sums, counts) of points in cells ``floor((p + offset) / size)``."""
    c = np.floor((P + offset) / size).astype(np.int64) + (1 << 20)  # rooms: |p| < 1e5 m
    keys = (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]
    keys, inverse = np.unique(keys, return_inverse=True)
    sums = np.stack(
        [np.bincount(inverse, weights=P[:, j], minlength=keys.shape[0]) for j in range(3)], axis=1
    )
    return keys, sums, np.bincount(inverse, minlength=keys.shape[0])


def _combine(parts):
    """Voxel means of all points of the parts (exact: sums and counts per cell)."""
    cells, inverse = np.unique(np.concatenate([k for k, _, _ in parts]), return_inverse=True)
    sums = np.vstack([s for _, s, _ in parts])
    total = np.stack(
        [np.bincount(inverse, weights=sums[:, j], minlength=cells.shape[0]) for j in range(3)],
        axis=1,
    )
    counts = np.bincount(inverse, weights=np.concatenate([c for _, _, c in parts]))
    return total / counts[:, None]


def _frames(depths, poses, intr, flip_y=False):
    """(camera-frame fitted models, poses, world points of all frames voxel filtered)."""
    models, world, fitted = [], [], []
    shifted = {off: [] for off in GRID_SHIFTS}
    for depth, pose in zip(depths, poses):
        cam = DepthMapTransformer.from_intrinsics(intr).fit_transform(depth)
        if flip_y:
            cam = cam @ _FLIP_Y
        models.append(IHGaussianMixture().fit(cam))
        fitted.append(cam)
        raw = DepthMapTransformer.from_intrinsics(intr, voxel_size=None).fit_transform(depth)
        if flip_y:
            raw = raw @ _FLIP_Y
        posed = raw @ pose[:3, :3].T + pose[:3, 3]
        world.append(_cell_sums(posed, 0.0))
        for off in GRID_SHIFTS:
            shifted[off].append(_cell_sums(posed, off))
    points = _combine(world)
    _SHIFTED[id(points)] = {off: _combine(parts) for off, parts in shifted.items()}
    _PER_FRAME[id(points)] = (world, fitted)
    half = len(world) // 2  # cells seen by the first half of the frames, and by all
    _SURFACE[id(points)] = (
        np.unique(np.concatenate([k for k, _, _ in world[:half]])).shape[0],
        points.shape[0],
    )
    return models, np.asarray(poses), points


def load_tum(data):
    import warnings

    from sklearn_ihgmm.io import read_tum_folder

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the shared copy lists absent images
        frames = read_tum_folder(data / "tum_fr1_xyz")
    return _frames(
        [f.depth for f in frames], [f.pose for f in frames], Intrinsics.preset("tum_fr1")
    )


def load_icl(data):
    root = data / "synthetic_iclnuim_slambook2"
    rows = np.loadtxt(root / "pose.txt")
    poses = [quaternion_to_matrix(r[:3], r[3:]) for r in rows]
    depths = [read_depth_png(root / "depth" / f"{i + 1}.png") for i in range(len(rows))]
    return _frames(depths, poses, Intrinsics.preset("icl_nuim"), flip_y=True)


def read_redwood_log(path):
    lines = [ln.split() for ln in Path(path).read_text().splitlines() if ln.strip()]
    return [np.array(lines[i + 1 : i + 5], dtype=float) for i in range(0, len(lines), 5)]


def load_redwood(data):
    root = data / "synthetic_redwood_livingroom1_open3d"
    poses = read_redwood_log(root / "trajectory.log")
    depths = [read_depth_png(p) for p in sorted((root / "depth").glob("*.png"))]
    return _frames(depths, poses[: len(depths)], Intrinsics.preset("redwood"))


def synthetic_room(n_frames=100, seed=0):
    """The synthetic room: one lap of its camera path in ``n_frames / 2`` frames, then
    the same poses again with new sensor noise (the second pass sees no new surface)."""
    from sklearn_ihgmm import _scene
    from sklearn_ihgmm.datasets import make_depth_sequence, make_indoor_scene, render_depth_image

    bounds = np.asarray(make_indoor_scene(seed=seed).bounds)
    _, (ea, eb) = _scene._camera_track(bounds)
    lap = 2 * np.pi * max(0.5 * (ea + eb), 0.25) / 0.25  # seconds at 0.25 m/s
    half = n_frames // 2
    seq = make_depth_sequence(half, seed=seed, fps=half / lap)
    intr = dict(fx=seq.fx, fy=seq.fy, cx=seq.cx, cy=seq.cy)
    again = [
        render_depth_image(
            seq.mesh,
            pose,
            width=seq.width,
            height=seq.height,
            depth_scale=seq.depth_scale,
            noise="kinect",
            seed=np.random.default_rng([seed, 2, i]),
            disparity_focal=525.0,
            **intr,
        )
        for i, pose in enumerate(seq.poses)
    ]
    camera = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    return _frames(list(seq.depth) + again, list(seq.poses) * 2, camera)


DATASETS = {
    "tum_fr1_xyz": load_tum,
    "icl_nuim": load_icl,
    "redwood": load_redwood,
    "synthetic_room_100": lambda data: synthetic_room(),
}


def _ll(model, X):
    return float(np.mean(model.score_samples(X)))


def _cells(X, model):
    """The cell counts behind R: where a map loses it."""
    from sklearn_ihgmm.metrics import voxel_counts

    v = voxel_counts(X, model)
    return dict(overlap=v.overlap, point_only=v.point_only, model_only=float(v.model_only))


#: (label, GaussianMixtureMap keyword arguments) of the candidates; merge_threshold 0
#: merges only identical Gaussians, i.e. all frames' components side by side.
CANDIDATES = [
    ("side by side (nearest, 0)", dict(merge="nearest", merge_threshold=0.0)),
    ("nearest, Hellinger 0.5", dict(merge="nearest", merge_threshold=0.5)),
    ("nearest, Hellinger 0.9 (GMMap rule)", dict(merge="nearest", merge_threshold=0.9)),
    ("nearest, Hellinger 0.99", dict(merge="nearest", merge_threshold=0.99)),
    ("criterion, gate 0.99", dict(merge="criterion", merge_threshold=0.99)),
    ("criterion, gate 0.999 (default)", dict(merge="criterion")),
    ("criterion, absorb=3.0", dict(merge="criterion", absorb=3.0)),
    ("criterion, weights='surface'", dict(merge="criterion", weights="surface")),
]


def fuse(models, poses, **kwargs):
    """The map of the posed models, its size after each frame, and seconds per add."""
    from sklearn_ihgmm.fusion import GaussianMixtureMap

    posed = [m.apply_pose(p) for m, p in zip(models, poses)]
    gmap, sizes, start = GaussianMixtureMap(**kwargs), [], time.perf_counter()
    for model in posed:
        sizes.append(gmap.add(model).n_components_)
    return gmap, sizes, (time.perf_counter() - start) / len(posed)


def accuracy(name, models, poses, world, order_seed=None):
    refit = IHGaussianMixture().fit(world)
    rows = [
        dict(
            method="one IHGaussianMixture() refit on all world points",
            components=refit.n_components_,
            R=reconstruction_accuracy(world, refit),
            cells=_cells(world, refit),
            ll=_ll(refit, world),
            refit=True,
        )
    ]
    # control: the same refit on the same raw points, voxel filtered on a shifted grid,
    # scored on the unshifted points (what a model that did not see them can reach)
    for off, X in _SHIFTED.get(id(world), {}).items():
        other = IHGaussianMixture().fit(X)
        rows.append(
            dict(
                method=f"control: refit, voxel grid shifted {100 * off:.0f} cm",
                components=other.n_components_,
                R=reconstruction_accuracy(world, other),
                ll=_ll(other, world),
                control=True,
            )
        )
    if id(world) in _PER_FRAME:
        rows += reach_rows(models, poses, world, *_PER_FRAME[id(world)])
        rows += pseudo_voxel_rows(models, poses, world)
    for label, kwargs in CANDIDATES:
        gmap, sizes, seconds = fuse(models, poses, **kwargs)
        half = len(sizes) // 2
        row = dict(
            method=label,
            kwargs=kwargs,
            components=gmap.n_components_,
            bytes=gmap.nbytes_,
            R=reconstruction_accuracy(world, gmap.model_),
            cells=_cells(world, gmap.model_),
            ll=_ll(gmap.model_, world),
            sizes=sizes,
            second_half_growth=sizes[-1] / sizes[half - 1] - 1.0,
            ms_per_add=1e3 * seconds,
        )
        if order_seed is not None:  # the same frames added in a shuffled order
            perm = np.random.default_rng(order_seed).permutation(len(models))
            other, _, _ = fuse([models[i] for i in perm], [poses[i] for i in perm], **kwargs)
            row["R_shuffled"] = reconstruction_accuracy(world, other.model_)
        rows.append(row)
        if kwargs == dict(merge="criterion"):  # tried: weights by surface, not by mass
            rows.append(
                _scored(
                    "tried: the default map, weights by surface (one E-step on its pseudo "
                    "voxel means)",
                    surface_weighted(gmap),
                    world,
                    tried=True,
                )
            )
        print(
            f"  {name:<20} {label:<36} {row['components']:>5} R {row['R']:.3f} "
            f"LL {row['ll']:+.2f} growth {row['second_half_growth']:+.1%} "
            f"{row['ms_per_add']:.1f} ms/add",
            file=sys.stderr,
            flush=True,
        )
    first, every = _SURFACE.get(id(world), (None, None))
    out = dict(
        n_frames=len(models),
        n_points=int(world.shape[0]),
        rows=rows,
        surface_growth=None if first is None else every / first - 1.0,
    )
    if id(world) in _PER_FRAME:
        out["held_out"] = held_out(models, poses, *_PER_FRAME[id(world)])
    return out


def held_out(models, poses, cells, fitted):
    """Models of the even frames scored on the odd frames' world points, and the other
    way round: a yardstick that no model was fitted on."""
    n = len(models)
    splits = {"even -> odd": (slice(0, n, 2), slice(1, n, 2))}
    splits["odd -> even"] = splits["even -> odd"][::-1]
    out = {}
    for split, (train, test) in splits.items():
        X = _combine(cells[test])
        idx = list(range(n))[train]
        posed = np.vstack([fitted[i] @ poses[i][:3, :3].T + poses[i][:3, 3] for i in idx])
        candidates = [
            ("refit on the scored points (in-sample)", IHGaussianMixture().fit(X)),
            (
                "refit on the raw points of the other frames",
                IHGaussianMixture().fit(_combine(cells[train])),
            ),
            (
                "refit on the other frames' fitted points, voxel filtered in the world",
                IHGaussianMixture().fit(_combine([_cell_sums(posed, 0.0)])),
            ),
        ]
        for label, kwargs in (
            ("merge='criterion'", {}),
            ("merge='criterion', weights='surface'", dict(weights="surface")),
            ("merge='nearest'", dict(merge="nearest")),
        ):
            gmap, _, _ = fuse([models[i] for i in idx], [poses[i] for i in idx], **kwargs)
            candidates.append((f"GaussianMixtureMap({label}) of the other frames", gmap))
        rows = []
        for label, model in candidates:
            model = getattr(model, "model_", model)
            rows.append(
                dict(
                    method=label,
                    components=model.n_components_,
                    R=reconstruction_accuracy(X, model),
                    ll=_ll(model, X),
                )
            )
            print(
                f"  held out {split}: {label:<70} {model.n_components_:>5} "
                f"R {rows[-1]['R']:.3f} LL {rows[-1]['ll']:+.2f}",
                file=sys.stderr,
                flush=True,
            )
        out[split] = dict(n_points=int(X.shape[0]), rows=rows)
    return out


def _scored(method, model, world, **flags):
    row = dict(
        method=method,
        components=model.n_components_,
        R=reconstruction_accuracy(world, model),
        ll=_ll(model, world),
        **flags,
    )
    print(
        f"  {method:<72} {row['components']:>5} R {row['R']:.3f} LL {row['ll']:+.2f}",
        file=sys.stderr,
        flush=True,
    )
    return row


def reach_rows(models, poses, world, cells, fitted):
    """What a map built from the frames' models alone can be expected to reach.

    Refits on the raw points of half of the frames (real points, but not all the ones
    scored); refits on every point the frames' models were fitted on (their
    camera-grid voxel means, posed: all a map's inputs summarise, and more); and the
    frames' own models on their own points.
    """
    n = len(models)
    rows = []
    for label, part in (
        ("even frames", slice(0, n, 2)),
        ("odd frames", slice(1, n, 2)),
        ("first half of the frames", slice(0, n // 2)),
        ("second half of the frames", slice(n // 2, n)),
    ):
        rows.append(
            _scored(
                f"reference: refit on the raw points of the {label}",
                IHGaussianMixture().fit(_combine(cells[part])),
                world,
                reference=True,
            )
        )
    posed = np.vstack([x @ p[:3, :3].T + p[:3, 3] for x, p in zip(fitted, poses)])
    rows.append(
        _scored(
            "reference: refit on the frames' fitted points, voxel filtered in the world",
            IHGaussianMixture().fit(_combine([_cell_sums(posed, 0.0)])),
            world,
            reference=True,
        )
    )
    rows.append(
        _scored(
            "reference: refit on the frames' fitted points, all together",
            IHGaussianMixture().fit(posed),
            world,
            reference=True,
        )
    )
    for label, scored_on in (
        ("its own fitted points", lambda i: (fitted[i], models[i])),
        (
            "its own raw points voxel filtered in the world",
            lambda i: (_combine([cells[i]]), models[i].apply_pose(poses[i])),
        ),
    ):
        scores = np.array(
            [
                (
                    reconstruction_accuracy(X, m),
                    _ll(m, X),
                    m.n_components_,
                )
                for X, m in (scored_on(i) for i in range(n))
            ]
        )
        rows.append(
            dict(
                method=f"reference: each frame's model on {label} (mean over frames)",
                components=float(scores[:, 2].mean()),
                R=float(scores[:, 0].mean()),
                ll=float(scores[:, 1].mean()),
                reference=True,
                per_frame=True,
            )
        )
    return rows


#: Re-compression from pseudo voxel means (tried, dropped): samples per component, and
#: (sample kind, least mass of a cell) settings.
PSEUDO_SAMPLES = 256
PSEUDO_SETTINGS = [
    (kind, tau) for kind in ("within 2 sigma", "uniform") for tau in (0.25, 0.5, 1.0)
]


def _pseudo_pattern(kind, n=PSEUDO_SAMPLES):
    """A fixed quasi-random unit pattern: Gaussian within 2 sigma, or uniform in the
    ellipsoid of the same covariance (radius sqrt 5)."""
    from scipy.stats import norm, qmc

    u = np.clip(qmc.Sobol(3, scramble=True, seed=0).random(n), 1e-9, 1 - 1e-9)
    z = norm.ppf(u)
    if kind == "within 2 sigma":
        return z[np.linalg.norm(z, axis=1) <= 2.0]
    radius = qmc.Sobol(1, scramble=True, seed=1).random(n)[:, 0] ** (1.0 / 3.0)
    return z / np.linalg.norm(z, axis=1)[:, None] * radius[:, None] * np.sqrt(5.0)


def pseudo_voxel_means(masses, means, covs, pattern, size=0.1):
    """(cell keys, masses, means) of the Gaussians' samples in the world's 0.1 m cells:
    each component's pattern scaled by its Cholesky factor, a sample weighing its
    mass over the pattern's size."""
    S = (means[:, None, :] + np.einsum("kij,nj->kni", np.linalg.cholesky(covs), pattern)).reshape(
        -1, 3
    )
    w = np.repeat(masses / pattern.shape[0], pattern.shape[0])
    keys, inverse = np.unique(_cell_keys(S, size), return_inverse=True)
    mass = np.bincount(inverse, weights=w)
    first = np.stack([np.bincount(inverse, weights=w * S[:, j]) for j in range(3)], axis=1)
    return keys, mass, first / mass[:, None]


def _cell_keys(P, size=0.1):
    c = np.floor(P / size).astype(np.int64) + (1 << 20)
    return (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]


def pseudo_voxel_rows(models, poses, world):
    """Tried and dropped: ``IHGaussianMixture()`` refitted on pseudo voxel means, the
    frames' Gaussians' mass and first moment in each world cell (no point seen)."""
    posed = [m.apply_pose(p) for m, p in zip(models, poses)]
    masses = np.concatenate([np.asarray(m.leaf_sizes_, float) for m in models])
    means = np.vstack([m.means_ for m in posed])
    covs = np.concatenate([m.covariances_ for m in posed])
    rows = []
    for kind, tau in PSEUDO_SETTINGS:
        keys, mass, cell_means = pseudo_voxel_means(masses, means, covs, _pseudo_pattern(kind))
        keep = mass >= tau
        # how close they are to the real voxel means, in the cells both have
        _, real, pseudo = np.intersect1d(
            _cell_keys(world), keys[keep], assume_unique=True, return_indices=True
        )
        error = 1e3 * np.linalg.norm(world[real] - cell_means[keep][pseudo], axis=1)
        rows.append(
            _scored(
                f"tried: refit on pseudo voxel means ({kind}, cells of mass >= {tau:g})",
                IHGaussianMixture().fit(cell_means[keep]),
                world,
                tried=True,
                pseudo_points=int(keep.sum()),
                cells_found=real.shape[0] / world.shape[0],
                cells_real=real.shape[0] / int(keep.sum()),
                median_error_mm=float(np.median(error)),
                p90_error_mm=float(np.percentile(error, 90)),
            )
        )
    return rows


def surface_weighted(gmap, tau=0.5):
    """The map with its weights re-estimated by one E-step on the pseudo voxel means of
    its own components (cells of mass >= ``tau``): each world cell counts once, however
    many frames saw it (the masses count observations). Tried, not adopted: R is
    unchanged (weights do not enter it), the log-likelihood rises."""
    from scipy.special import logsumexp
    from scipy.stats import multivariate_normal

    _, mass, X = pseudo_voxel_means(
        gmap.masses_, gmap.means_, gmap.covariances_, _pseudo_pattern("within 2 sigma")
    )
    X = X[mass >= tau]
    log_p = np.log(gmap.weights_)[None] + np.stack(
        [multivariate_normal(m, c).logpdf(X) for m, c in zip(gmap.means_, gmap.covariances_)],
        axis=1,
    ).reshape(X.shape[0], -1)
    w = np.exp(log_p - logsumexp(log_p, axis=1, keepdims=True)).mean(axis=0) + 1e-12
    return IHGaussianMixture.from_params(w / w.sum(), gmap.means_, gmap.covariances_)


def add_time(models, poses, repeats):
    """Best time of one add to a map of a few hundred components, per merge rule."""
    import copy

    from sklearn_ihgmm.fusion import GaussianMixtureMap

    posed = [m.apply_pose(p) for m, p in zip(models, poses)]
    out = {}
    for label, kwargs in (
        ("nearest", dict(merge="nearest")),
        ("criterion", dict(merge="criterion")),
    ):
        base = GaussianMixtureMap(**kwargs)
        for model in posed[:-1]:
            base.add(model)
        times = []
        for _ in range(repeats):  # interleaved with the other rule by the caller's loop
            gmap = copy.deepcopy(base)
            start = time.perf_counter()
            gmap.add(posed[-1])
            times.append(time.perf_counter() - start)
        out[label] = dict(
            map_components=base.n_components_,
            frame_components=posed[-1].n_components_,
            best_ms=1e3 * min(times),
            median_ms=1e3 * float(np.median(times)),
        )
    out["criterion_over_nearest"] = out["criterion"]["best_ms"] / out["nearest"]["best_ms"]
    out["loadavg"] = list(os.getloadavg())  # the machine may be shared
    return out


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--quick", action="store_true", help="TUM only, 10 frames; no shuffled order"
    )
    parser.add_argument("-o", "--output", default=str(ROOT / "results" / "fusion.json"))
    parser.add_argument("--repeats", type=int, default=20, help="add timings (best of)")
    args = parser.parse_args(argv)
    data = _common.shared_data()
    names = ["tum_fr1_xyz"] if args.quick else list(DATASETS)
    result = dict(
        cpu=_common.cpu_model(),
        python=platform.python_version(),
        quick=args.quick,
        datasets={},
        command=" ".join(
            ["python", "benchmarks/bench_fusion.py"] + (argv if argv is not None else sys.argv[1:])
        ),
    )
    loaded = {}
    for name in names:
        if data is None and name != "synthetic_room_100":
            print(f"{name}: shared data not found, skipped", file=sys.stderr)
            continue
        start = time.perf_counter()
        models, poses, world = DATASETS[name](data)
        if args.quick:
            models, poses = models[:10], poses[:10]
        loaded[name] = models, poses
        print(
            f"{name}: {len(models)} frames, {len(world)} world points "
            f"({time.perf_counter() - start:.0f} s to load and fit)",
            file=sys.stderr,
        )
        result["datasets"][name] = accuracy(
            name, models, poses, world, order_seed=None if args.quick else 1
        )
    big = "synthetic_room_100" if "synthetic_room_100" in loaded else names[0]
    if big in loaded:
        result["add_time"] = dict(dataset=big, **add_time(*loaded[big], args.repeats))
    for part, fn in EXTRA_PARTS:
        if "tum_fr1_xyz" in loaded:
            result[part] = fn(*loaded["tum_fr1_xyz"], data)
    out = Path(args.output)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_text(json.dumps(result, indent=1, default=float))
    tmp.replace(out)
    print(f"-> {out}", file=sys.stderr)


def delta_bytes(models, poses, data):
    """Bytes a robot sends per frame of TUM: the full map, a delta, the frame's model."""
    from sklearn_ihgmm.fusion import GaussianMixtureMap

    out = {}
    for merge in ("criterion", "nearest"):
        gmap, receiver, full, deltas = GaussianMixtureMap(merge=merge), GaussianMixtureMap(), [], []
        for model, pose in zip(models, poses):
            since = gmap.version_ if hasattr(gmap, "_version") else 0
            gmap.add(model.apply_pose(pose))
            full.append(len(gmap.to_bytes("float32")))
            deltas.append(len(gmap.delta(since)))
            receiver.apply_delta(gmap.delta(since))
        assert receiver.to_bytes("float64") == gmap.to_bytes("float64")
        out[merge] = dict(
            full_map_float32=float(np.mean(full)),
            full_map_float32_last=full[-1],
            delta=float(np.mean(deltas)),
            delta_first=deltas[0],
            delta_rest=float(np.mean(deltas[1:])),
            components=gmap.n_components_,
        )
    out["frame_model_float32"] = float(np.mean([len(m.to_bytes()) for m in models]))
    out["frame_model_float16"] = float(
        np.mean([len(m.to_bytes(precision="float16")) for m in models])
    )
    out["n_frames"] = len(models)
    return out


def render_errors(models, poses, data):
    """MAE and RMSE of the map rendered at each TUM frame's pose, against its depth."""
    import warnings

    from sklearn_ihgmm.io import read_tum_folder
    from sklearn_ihgmm.render import render_depth

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        depths = [f.depth / 5000.0 for f in read_tum_folder(data / "tum_fr1_xyz")]
    depths = depths[: len(models)]
    maps = {merge: fuse(models, poses, merge=merge)[0] for merge in ("criterion", "nearest")}
    cam = Intrinsics.preset("tum_fr1")

    def errors(rendered, depth):
        both = (rendered > 0) & (depth > 0)
        e = rendered[both] - depth[both]
        return (
            float(np.mean(np.abs(e))),
            float(np.sqrt(np.mean(e * e))),
            float(np.mean(rendered[depth > 0] == 0)),
            float(np.mean(depth[rendered > 0] == 0)),
        )

    renders = [("frame's own model", lambda i: render_depth(models[i], intrinsics=cam))]
    renders += [
        (
            f"map ({merge}) at the frame's pose",
            (lambda g: lambda i: render_depth(g, intrinsics=cam, pose=poses[i]))(g),
        )
        for merge, g in maps.items()
    ]
    rows = {}
    for label, render in renders:
        e = np.array([errors(render(i), depths[i]) for i in range(len(models))])
        rows[label] = dict(zip(("mae_m", "rmse_m", "empty", "overfilled"), e.mean(axis=0)))
        print(
            f"  render {label:<36} MAE {rows[label]['mae_m']:.4f} m "
            f"RMSE {rows[label]['rmse_m']:.4f} m",
            file=sys.stderr,
            flush=True,
        )
    return dict(n_frames=len(models), rows=rows)


EXTRA_PARTS = [("deltas", delta_bytes), ("render", render_errors)]

if __name__ == "__main__":
    main()
