"""``ihgmm demo``: compress frames and print what it costs and how accurate it is."""

import time
from pathlib import Path

import numpy as np

from ._common import (
    EXIT_OK,
    CommandError,
    add_camera_arguments,
    add_depth_arguments,
    depth_options,
    nonnegative_int,
    positive_int,
    read_input,
    synthetic_frames,
    write_atomic,
)
from ._compile import compile_if_cold


def add_parser(sub):
    demo = sub.add_parser(
        "demo",
        help="compress frames and print what it costs and how accurate it is",
        description="Compress depth frames (by default a built-in synthetic room, no data "
        "needed) and print, per frame, valid pixels, filtered points, "
        "components, R, coverage, compression rate and time.",
    )
    demo.add_argument(
        "--input",
        metavar="PATH",
        help="a 16-bit depth PNG, an RGB-D folder or a ROS bag instead of the built-in scene",
    )
    demo.add_argument("--topic", metavar="NAME", help="the depth image topic of a ROS bag")
    demo.add_argument("--frames", type=positive_int, default=5, help="number of frames (default 5)")
    demo.add_argument("--seed", type=nonnegative_int, default=0, help="seed of the built-in scene")
    demo.add_argument("--criterion", choices=["E", "aic", "bic"], default="E")
    demo.add_argument(
        "--picture",
        metavar="PNG",
        default="ihgmm_demo.png",
        help="where to write the picture of the last frame (default ihgmm_demo.png; '' for none)",
    )
    add_camera_arguments(demo, "camera (needed with --input)")
    add_depth_arguments(demo)
    demo.set_defaults(run=run_demo)


def fit_demo_frame(depth, camera, criterion="E", **depth_kw):
    """Depth image -> (filtered points, fitted model, seconds end to end), for ``demo``.

    One frame, timed; many frames are :func:`sklearn_ihgmm.sequence.compress_frames`.
    """
    from .._estimator import IHGaussianMixture
    from ..depth import DepthMapTransformer

    start = time.perf_counter()
    try:
        points = DepthMapTransformer.from_intrinsics(camera, **depth_kw).fit_transform(depth)
    except ValueError as exc:  # e.g. no valid pixel, wrong image shape
        raise CommandError(str(exc)) from exc
    if points.shape[0] < 2:
        raise CommandError("the frame has fewer than two valid 3-D points after filtering.")
    model = IHGaussianMixture(criterion).fit(points)
    return points, model, time.perf_counter() - start


compress_frame = fit_demo_frame  # its former name, read like sequence.compress_frames


def run_demo(args):
    from ..metrics import compression_rate, coverage_rate, reconstruction_accuracy

    depth_kw = depth_options(args)
    if args.input is None:
        compile_if_cold(args)  # before the scene is rendered: its kernels are a part's too
        frames, camera = synthetic_frames(args.frames, args.seed)
        source = f"built-in synthetic room (seed {args.seed})"
    else:
        frames, camera, read = read_input(args, max_frames=args.frames)
        source = str(args.input)
        compile_if_cold(args)
    print(f"IH-GMM demo: {len(frames)} frame(s) from {source}, criterion {args.criterion}")
    if args.input is not None and read:
        print(read)
    fit_demo_frame(frames[0].depth, camera, args.criterion, **depth_kw)  # warm-up: numba
    header = (
        f"{'frame':>5} {'valid px':>9} {'points':>7} {'comps':>6} {'R':>6} "
        f"{'cover':>6} {'bytes %':>8} {'ms':>7}"
    )
    print(header)
    last = None
    for i, frame in enumerate(frames):
        valid = int(np.count_nonzero(frame.depth))
        points, model, seconds = fit_demo_frame(frame.depth, camera, args.criterion, **depth_kw)
        r = reconstruction_accuracy(points, model)
        c = coverage_rate(points, model)
        rate = compression_rate(points, model)
        print(
            f"{i:>5} {valid:>9} {len(points):>7} {model.n_components_:>6} {r:>6.3f} "
            f"{c:>6.3f} {100 * rate:>8.1f} {1e3 * seconds:>7.1f}"
        )
        last = (frame.depth, model)
    print("(ms: depth image to fitted mixture, after one warm-up frame)")
    if args.picture:
        write_picture(args.picture, *last, camera)
    return EXIT_OK


def write_picture(path, depth, model, camera):
    try:
        import matplotlib

        matplotlib.use("Agg")
        from ..plotting import plot_depth_and_model
    except ImportError:
        print("picture skipped: matplotlib is not installed (pip install 'sklearn-ihgmm[plot]')")
        return
    import io

    path = Path(path)
    fig = plot_depth_and_model(depth, model, camera)
    buffer = io.BytesIO()
    try:
        fig.savefig(buffer, dpi=100, format=path.suffix.lstrip(".").lower() or "png")
    except ValueError as exc:  # an unknown format
        raise CommandError(f"{path}: cannot write the picture ({exc}).") from exc
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)
    write_atomic(path, buffer.getvalue())
    print(f"picture of the last frame: {path.resolve()}")
