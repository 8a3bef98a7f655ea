"""The ``ihgmm`` command (also ``python -m sklearn_ihgmm``).

Exit codes: 0 success, 1 a file or its data could not be used (the message
says which and why), 2 wrong command-line usage.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

EXIT_OK, EXIT_DATA, EXIT_USAGE = 0, 1, 2


class CommandError(Exception):
    """A problem with the user's files or data, reported without a traceback."""


# ------------------------------------------------------------------ inputs
def positive_int(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def add_camera_arguments(parser):
    group = parser.add_argument_group("camera (needed with --input)")
    group.add_argument("--intrinsics", metavar="PRESET",
                       help="named intrinsics: tum_fr1, tum_fr2, tum_fr3, kinect, icl_nuim, "
                            "redwood")
    for name in ("fx", "fy", "cx", "cy"):
        group.add_argument(f"--{name}", type=float, help=f"{name} in pixels")
    group.add_argument("--depth-scale", type=float,
                       help="stored depth units per metre (TUM 5000, most sensors 1000)")


def camera_from_args(args):
    """Intrinsics from a preset, explicit values, or a preset with overrides."""
    from .camera import Intrinsics

    values = {k: getattr(args, k) for k in ("fx", "fy", "cx", "cy", "depth_scale")}
    try:
        base = Intrinsics.preset(args.intrinsics) if args.intrinsics else None
    except ValueError as exc:
        raise CommandError(str(exc)) from exc
    if base is not None:
        values = {k: (v if v is not None else getattr(base, k)) for k, v in values.items()}
    missing = [k for k in ("fx", "fy", "cx", "cy") if values[k] is None]
    if missing:
        raise CommandError(
            "the camera intrinsics are missing (" + ", ".join(missing) + "): pass "
            "--intrinsics PRESET (e.g. tum_fr1) or --fx --fy --cx --cy [--depth-scale]."
        )
    if values["depth_scale"] is None:
        values["depth_scale"] = 1000.0
    try:
        return Intrinsics(**values)
    except (TypeError, ValueError) as exc:
        raise CommandError(f"invalid camera intrinsics: {exc}") from exc


def read_frames(path, max_frames=None):
    """Depth frames from a 16-bit PNG or a TUM-style folder, as DepthFrame objects."""
    from .io import DepthFrame, read_depth_png, read_tum_folder

    path = Path(path)
    try:
        if path.is_dir():
            return read_tum_folder(path, max_frames=max_frames)
        if not path.exists():
            raise CommandError(f"{path}: no such file or folder.")
        return [DepthFrame(0.0, read_depth_png(path), None, str(path))]
    except CommandError:
        raise
    except (OSError, ValueError) as exc:
        raise CommandError(f"{path}: {exc}") from exc


def synthetic_frames(n_frames, seed):
    """The built-in scene (trimesh, no download), as frames and intrinsics."""
    from .camera import Intrinsics
    from .datasets import make_depth_sequence
    from .io import DepthFrame

    seq = make_depth_sequence(n_frames, seed=seed)
    camera = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    frames = [DepthFrame(float(t), d, p, f"synthetic:{i}")
              for i, (t, d, p) in enumerate(zip(seq.timestamps, seq.depth, seq.poses))]
    return frames, camera


# -------------------------------------------------------------------- demo
def compress_frame(depth, camera, criterion="E"):
    """Depth image -> (filtered points, fitted model, seconds end to end)."""
    from ._estimator import IHGaussianMixture
    from .depth import DepthMapTransformer

    start = time.perf_counter()
    try:
        points = DepthMapTransformer.from_intrinsics(camera).fit_transform(depth)
    except ValueError as exc:  # e.g. no valid pixel, wrong image shape
        raise CommandError(str(exc)) from exc
    if points.shape[0] < 2:
        raise CommandError("the frame has fewer than two valid 3-D points after filtering.")
    model = IHGaussianMixture(criterion).fit(points)
    return points, model, time.perf_counter() - start


def run_demo(args):
    from .metrics import compression_rate, coverage_rate, reconstruction_accuracy

    if args.input is None:
        frames, camera = synthetic_frames(args.frames, args.seed)
        source = f"built-in synthetic room (seed {args.seed})"
    else:
        camera = camera_from_args(args)
        frames = read_frames(args.input, max_frames=args.frames)
        source = str(args.input)
    print(f"IH-GMM demo: {len(frames)} frame(s) from {source}, criterion {args.criterion}")
    compress_frame(frames[0].depth, camera, args.criterion)  # warm-up: numba cache load
    header = (f"{'frame':>5} {'valid px':>9} {'points':>7} {'comps':>6} {'R':>6} "
              f"{'cover':>6} {'bytes %':>8} {'ms':>7}")
    print(header)
    last = None
    for i, frame in enumerate(frames):
        valid = int(np.count_nonzero(frame.depth))
        points, model, seconds = compress_frame(frame.depth, camera, args.criterion)
        r = reconstruction_accuracy(points, model)
        c = coverage_rate(points, model)
        rate = compression_rate(points, model)
        print(f"{i:>5} {valid:>9} {len(points):>7} {model.n_components_:>6} {r:>6.3f} "
              f"{c:>6.3f} {100 * rate:>8.1f} {1e3 * seconds:>7.1f}")
        last = (frame.depth, model)
    print("(ms: depth image to fitted mixture, after one warm-up frame)")
    if args.picture:
        write_picture(args.picture, *last, camera)
    return EXIT_OK


def write_picture(path, depth, model, camera):
    try:
        import matplotlib

        matplotlib.use("Agg")
        from .plotting import plot_depth_and_model
    except ImportError:
        print("picture skipped: matplotlib is not installed "
              "(pip install 'sklearn-ihgmm[plot]')")
        return
    fig = plot_depth_and_model(depth, model, camera)
    fig.savefig(path, dpi=100)
    print(f"picture of the last frame: {Path(path).resolve()}")


# ------------------------------------------------------------------ parser
def build_parser():
    parser = argparse.ArgumentParser(
        prog="ihgmm",
        description="Compress depth maps into Gaussian mixture models (IH-GMM).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    demo = sub.add_parser(
        "demo", help="compress frames and print what it costs and how accurate it is",
        description="Compress depth frames (by default a built-in synthetic room, no data "
                    "needed) and print, per frame, valid pixels, filtered points, "
                    "components, R, coverage, compression rate and time.",
    )
    demo.add_argument("--input", metavar="PATH",
                      help="a 16-bit depth PNG or a TUM-style folder instead of the "
                           "built-in scene")
    demo.add_argument("--frames", type=positive_int, default=5, help="number of frames (default 5)")
    demo.add_argument("--seed", type=int, default=0, help="seed of the built-in scene")
    demo.add_argument("--criterion", choices=["E", "aic", "bic"], default="E")
    demo.add_argument("--picture", metavar="PNG", default="ihgmm_demo.png",
                      help="where to write the picture of the last frame "
                           "(default ihgmm_demo.png; '' for none)")
    add_camera_arguments(demo)
    demo.set_defaults(run=run_demo)
    return parser


def main(argv=None):
    """Entry point of the ``ihgmm`` console script."""
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except CommandError as exc:
        print(f"ihgmm: error: {exc}", file=sys.stderr)
        return EXIT_DATA
