"""Measure how IHGaussianMixture's parameters trade accuracy, size and speed.

The numbers in the "Parameters: accuracy, size and speed" section of the user guide
come from this script::

    python docs/_scripts/measure_parameters.py               # built-in synthetic room
    python docs/_scripts/measure_parameters.py --data tum    # the shared TUM fr1/xyz frames
    python docs/_scripts/measure_parameters.py --rst         # both, as the guide's table

Each setting changes one parameter of ``IHGaussianMixture()`` (the others at their
defaults) and is fitted to every frame's voxel-filtered (0.1 m) camera-frame points.
Columns: mean components and Euclidean segments per frame, mean R and coverage on the 0.1 m grid
(:mod:`sklearn_ihgmm.metrics`, whatever ``grid_size`` the fit used; ``R@grid`` is R on
the fit's own ``grid_size``), mean bytes of the
float32 mixture as a percentage of the filtered points' bytes, and the fit time (best of
three per frame, median over frames, one thread, numba compiled beforehand).
"""

import argparse
import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import time  # noqa: E402
import warnings  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from sklearn_ihgmm import DepthMapTransformer, IHGaussianMixture, Intrinsics  # noqa: E402
from sklearn_ihgmm.metrics import (  # noqa: E402
    compression_rate,
    coverage_rate,
    reconstruction_accuracy,
)

SWEEPS = {
    "lambda_c": [0.0, 50.0, 150.0, 500.0, 1500.0, 5000.0],
    "lambda_r": [0.0, 50.0, 100.0, 200.0, 400.0],
    "split_threshold": [0, 50, 200, 1000, 10**9],
    "grid_size": [0.05, 0.1, 0.2],
    "segment_distance": [0.15, 0.3, 0.6, None],
    "min_samples_leaf": [2, 4, 8, 16],
}
DEFAULTS = IHGaussianMixture().get_params()


def synthetic_frames(n_frames):
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(n_frames, seed=0)
    pre = DepthMapTransformer(seq.fx, seq.fy, seq.cx, seq.cy, depth_scale=seq.depth_scale)
    return [pre.fit_transform(d) for d in seq.depth], (
        f"make_depth_sequence({n_frames}, seed=0), 640x480, Kinect noise"
    )


def tum_frames(n_frames):
    from sklearn_ihgmm.io import read_tum_folder

    default = Path(__file__).resolve().parents[3] / "shared" / "data"  # ../shared/data
    root = Path(os.environ.get("IHGMM_DATA", default))
    with warnings.catch_warnings():  # the shared copy lists more frames than it holds
        warnings.simplefilter("ignore", UserWarning)
        frames = read_tum_folder(root / "tum_fr1_xyz", max_frames=n_frames)
    pre = DepthMapTransformer.from_intrinsics(Intrinsics.preset("tum_fr1"))
    return [pre.fit_transform(f.depth) for f in frames], (
        f"TUM RGB-D fr1/xyz, first {len(frames)} frames, intrinsics tum_fr1"
    )


def measure(clouds, params):
    rows = []
    for X in clouds:
        best = np.inf
        for _ in range(3):
            start = time.perf_counter()
            gmm = IHGaussianMixture(**params).fit(X)
            best = min(best, time.perf_counter() - start)
        rows.append(
            (
                gmm.n_components_,
                gmm.n_segments_,
                reconstruction_accuracy(X, gmm, 0.1),
                reconstruction_accuracy(X, gmm, gmm.grid_size),
                coverage_rate(X, gmm, 0.1),
                compression_rate(X, gmm),
                1e3 * best,
            )
        )
    rows = np.array(rows)
    return rows[:, :6].mean(0).tolist() + [float(np.median(rows[:, 6]))]


# rows of the user guide's table
RST_ROWS = {
    "lambda_c": [0.0, 50.0, 150.0, 500.0, 1500.0, 5000.0],
    "lambda_r": [0.0, 50.0, 100.0, 200.0, 400.0],
    "split_threshold": [0, 50, 200, 1000],
    "grid_size": [0.05, 0.1, 0.2],
    "segment_distance": [0.15, 0.3, 0.6, None],
    "min_samples_leaf": [2, 4, 8, 16],
}


def _shown(value):
    return "None" if value is None else (f"{value:g}" if value != 10**9 else "1e9")


def rst_table(columns):
    """The guide's simple table: ``columns`` maps a title to {(name, value): row}."""
    widths = [34] + [6, 6, 7, 5] * len(columns)

    def line(cells):
        return "  ".join(c.ljust(w) for c, w in zip(cells, widths)).rstrip()

    rule = line(["=" * w for w in widths])
    group = sum(widths[1:5]) + 6
    out = [
        rule,
        "\\".ljust(widths[0]) + "".join("  " + t.ljust(group) for t in columns).rstrip(),
        "  ".join(["-" * widths[0]] + ["-" * group] * len(columns)),
        line(["setting"] + ["K", "R", "bytes %", "ms"] * len(columns)),
        rule,
    ]
    for name, values in RST_ROWS.items():
        for value in values:
            label = f"``{name}={_shown(value)}``"
            if value == DEFAULTS[name]:
                label += " (default)"
            cells = [label]
            for rows in columns.values():
                k, _, r, _, _, rate, ms = rows[(name, value)]
                cells += [f"{k:.1f}", f"{r:.3f}", f"{100 * rate:.1f}", f"{ms:.2f}"]
            out.append(line(cells))
    return "\n".join(out + [rule])


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", choices=["synthetic", "tum"], default="synthetic")
    parser.add_argument(
        "--frames", type=int, default=None, help="frames to use (default: 10 synthetic, 30 TUM)"
    )
    parser.add_argument(
        "--rst",
        action="store_true",
        help="measure both data sets (TUM if present) and print the user guide's table",
    )
    args = parser.parse_args(argv)
    if args.rst:
        columns = {}
        for loader, n, title in (
            (synthetic_frames, 10, "synthetic room (10 frames)"),
            (tum_frames, 30, "TUM fr1/xyz (30 frames)"),
        ):
            try:
                clouds, _ = loader(args.frames or n)
            except FileNotFoundError:
                continue
            IHGaussianMixture().fit(clouds[0])
            columns[title] = {
                (name, v): measure(clouds, {name: v})
                for name, values in RST_ROWS.items()
                for v in values
            }
        print(rst_table(columns))
        return
    n = args.frames or (10 if args.data == "synthetic" else 30)
    clouds, what = (synthetic_frames if args.data == "synthetic" else tum_frames)(n)
    IHGaussianMixture().fit(clouds[0])  # compile (or load) the numba kernels
    print(f"{what}; {np.mean([len(c) for c in clouds]):.0f} filtered points a frame")
    print(
        f"{'parameter':<17} {'value':>10} {'components':>10} {'segments':>8} {'R':>6} "
        f"{'R@grid':>6} {'coverage':>8} {'bytes %':>7} {'fit ms':>7}"
    )
    for name, values in SWEEPS.items():
        for value in values:
            k, segs, r, r_own, cov, rate, ms = measure(clouds, {name: value})
            mark = "*" if value == DEFAULTS[name] else " "
            print(
                f"{name:<17} {_shown(value) + mark:>10} {k:>10.1f} {segs:>8.1f} {r:>6.3f} "
                f"{r_own:>6.3f} {cov:>8.3f} {100 * rate:>7.1f} {ms:>7.2f}"
            )
    print("* default")


if __name__ == "__main__":
    main()
