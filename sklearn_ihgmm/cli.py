"""The ``ihgmm`` command (also ``python -m sklearn_ihgmm``).

Exit codes: 0 success, 1 a file or its data could not be used (the message
says which and why), 2 wrong command-line usage, 3 done but ``--skip-bad`` skipped
frames (each named on stderr with its reason), 130 interrupted (Ctrl-C, SIGINT;
``ihgmm compress`` keeps the frames finished so far, see ``--resume``). Errors are one line on
stderr (``ihgmm: error: ...``), never a traceback; output files are written
to a temporary name and renamed, so a failure never leaves half a file.
"""

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from . import _atomic
from ._atomic import remove_stale_temps

EXIT_OK, EXIT_DATA, EXIT_USAGE = 0, 1, 2
EXIT_SKIPPED = 3  # done, but --skip-bad skipped frames (each named on stderr)
EXIT_INTERRUPTED = 130  # 128 + SIGINT, the shell's convention


class CommandError(Exception):
    """A problem with the user's files or data, reported without a traceback."""


# ------------------------------------------------------------------ inputs
def positive_int(text):
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def nonnegative_int(text):
    value = int(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {value}")
    return value


def positive_float(text):
    value = float(text)
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number above 0, got {text!r}")
    return value


def n_jobs(text):
    value = int(text)
    if value == 0:
        raise argparse.ArgumentTypeError(
            "must be a number of frames at once (1, 2, ...) or -1 for all cores "
            "(-2: all but one), got 0"
        )
    return value


def nonnegative_float(text):
    value = float(text)
    if not (np.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number, 0 or more, got {text!r}")
    return value


def hellinger_threshold(text):
    value = float(text)
    if not 0 <= value < 1:
        raise argparse.ArgumentTypeError(f"must be a Hellinger distance in [0, 1), got {text!r}")
    return value


def add_camera_arguments(parser, title="camera"):
    group = parser.add_argument_group(title)
    group.add_argument(
        "--intrinsics",
        metavar="PRESET",
        help="named intrinsics: tum_fr1, tum_fr2, tum_fr3, kinect, icl_nuim, redwood",
    )
    for name in ("fx", "fy", "cx", "cy"):
        group.add_argument(f"--{name}", type=float, help=f"{name} in pixels")
    group.add_argument(
        "--depth-scale",
        type=float,
        help="stored depth units per metre (TUM 5000, most sensors 1000)",
    )


def add_depth_arguments(parser):
    from .io import MAX_PIXELS

    group = parser.add_argument_group("depth input")
    group.add_argument(
        "--max-pixels",
        type=positive_int,
        default=MAX_PIXELS,
        metavar="N",
        help=f"refuse images with more pixels, from the file header before "
        f"decoding (default {MAX_PIXELS}: 8K, 7680x4320)",
    )
    group.add_argument(
        "--voxel-size",
        type=positive_float,
        default=0.1,
        metavar="M",
        help="voxel filter cell, metres (default 0.1)",
    )
    group.add_argument(
        "--min-depth",
        type=nonnegative_float,
        default=0.0,
        metavar="M",
        help="drop pixels at or nearer than this depth, metres (default 0)",
    )
    group.add_argument(
        "--max-depth",
        type=positive_float,
        default=None,
        metavar="M",
        help="drop pixels farther than this depth, metres (default: none)",
    )


def check_depth_range(args):
    if args.max_depth is not None and args.max_depth <= args.min_depth:
        raise CommandError(
            f"--max-depth {args.max_depth:g} must be greater than --min-depth {args.min_depth:g}."
        )


def camera_from_args(args, default=None):
    """Intrinsics from a preset, explicit values, or a preset with overrides.

    ``default`` (e.g. the camera stored in a mixture file, or a ROS bag's
    CameraInfo) stands in for the preset when none is given.
    """
    from .camera import Intrinsics

    values = {k: getattr(args, k) for k in ("fx", "fy", "cx", "cy", "depth_scale")}
    try:
        base = Intrinsics.preset(args.intrinsics) if args.intrinsics else default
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


def is_bag(path):
    from ._rosbag import is_rosbag

    return path is not None and is_rosbag(path)


def camera_of(args, frames):
    """The camera for ``frames``: the command line's, else the input's own (a bag's)."""
    return camera_from_args(args, default=frames[0].camera if frames else None)


def read_frames(path, max_frames=None, topic=None, max_pixels=None, on_error=None):
    """Depth frames from a 16-bit PNG, a TUM-style folder or a ROS bag, as DepthFrames.

    ``on_error(path, exc)``: called for each unreadable image of a folder, which is
    then skipped (``--skip-bad``); None stops at the first.
    """
    from .io import MAX_PIXELS, DepthFrame, read_depth_png, read_rosbag, read_tum_folder

    max_pixels = MAX_PIXELS if max_pixels is None else max_pixels

    path = Path(path)
    try:
        if is_bag(path):
            return read_rosbag(path, topic, max_frames=max_frames)
        if topic is not None:
            raise CommandError(f"{path}: --topic is for ROS bags; this is not one.")
        if path.is_dir():
            return read_tum_folder(
                path, max_frames=max_frames, max_pixels=max_pixels, on_error=on_error
            )
        if not path.exists():
            raise CommandError(f"{path}: no such file or folder.")
        return [DepthFrame(0.0, read_depth_png(path, max_pixels=max_pixels), None, str(path))]
    except CommandError:
        raise
    except ImportError as exc:  # rosbags missing
        raise CommandError(str(exc)) from exc
    except (OSError, ValueError) as exc:
        raise CommandError(f"{path}: {exc}") from exc


def synthetic_frames(n_frames, seed):
    """The built-in scene (trimesh, no download), as frames and intrinsics."""
    from .camera import Intrinsics
    from .datasets import make_depth_sequence
    from .io import DepthFrame

    seq = make_depth_sequence(n_frames, seed=seed)
    camera = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    frames = [
        DepthFrame(float(t), d, p, f"synthetic:{i}")
        for i, (t, d, p) in enumerate(zip(seq.timestamps, seq.depth, seq.poses))
    ]
    return frames, camera


# -------------------------------------------------------------------- demo
def depth_options(args):
    """The depth-filter keywords of the transformer from --voxel-size/--min-depth/--max-depth."""
    check_depth_range(args)
    return dict(voxel_size=args.voxel_size, min_depth=args.min_depth, max_depth=args.max_depth)


def fit_demo_frame(depth, camera, criterion="E", **depth_kw):
    """Depth image -> (filtered points, fitted model, seconds end to end), for ``demo``.

    One frame, timed; many frames are :func:`sklearn_ihgmm.sequence.compress_frames`.
    """
    from ._estimator import IHGaussianMixture
    from .depth import DepthMapTransformer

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
    from .metrics import compression_rate, coverage_rate, reconstruction_accuracy

    depth_kw = depth_options(args)
    if args.input is None:
        compile_if_cold(args)  # before the scene is rendered: its kernels are a part's too
        frames, camera = synthetic_frames(args.frames, args.seed)
        source = f"built-in synthetic room (seed {args.seed})"
    else:
        camera = None if is_bag(args.input) else camera_from_args(args)
        frames = read_frames(
            args.input, max_frames=args.frames, topic=args.topic, max_pixels=args.max_pixels
        )
        camera = camera or camera_of(args, frames)
        source = str(args.input)
        compile_if_cold(args)
    print(f"IH-GMM demo: {len(frames)} frame(s) from {source}, criterion {args.criterion}")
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
        from .plotting import plot_depth_and_model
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


# ---------------------------------------------------------------- exchange
def write_atomic(path, data):
    """:func:`sklearn_ihgmm._atomic.write_atomic`, its refusals as :class:`CommandError`."""
    try:
        _atomic.write_atomic(path, data)
    except _atomic.WriteError as exc:
        raise CommandError(str(exc)) from exc


def read_model(path, return_header=False):
    """A fitted IHGaussianMixture from a file written by ``ihgmm compress``.

    With ``return_header``, also the file's header (camera, precision, version).
    """
    from ._estimator import IHGaussianMixture
    from ._mixture import fitted_from_params
    from ._wire import from_bytes

    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError as exc:
        raise CommandError(f"{path}: no such file.") from exc
    except OSError as exc:
        raise CommandError(f"{path}: cannot read ({exc.strerror or exc}).") from exc
    try:
        *params, header = from_bytes(data, return_header=True)
        model = fitted_from_params(IHGaussianMixture, *params)
    except ValueError as exc:
        raise CommandError(f"{path}: not a valid mixture file: {exc}") from exc
    return (model, header) if return_header else model


def _decodes(path):
    """Whether ``path`` holds a valid mixture file (what ``--resume`` keeps)."""
    from ._estimator import IHGaussianMixture

    try:
        IHGaussianMixture.from_bytes(Path(path).read_bytes())
    except (OSError, ValueError):
        return False
    return True


def _scheduler(args):
    """The Dask scheduler address of ``--scheduler`` (None: run here); a clear error
    when dask.distributed is missing."""
    if not getattr(args, "scheduler", None):
        return None
    try:
        import dask.distributed  # noqa: F401
    except ImportError:
        raise CommandError(
            "--scheduler needs dask.distributed: pip install 'sklearn-ihgmm[dask]'."
        ) from None
    return args.scheduler


def run_compress(args):
    from ._estimator import IHGaussianMixture
    from .camera import CameraInfo
    from .sequence import FrameError, compress_frames

    camera = None if is_bag(args.input) else camera_from_args(args)
    depth_kw = depth_options(args)
    skipped = []  # (path, reason) of the frames --skip-bad left out

    def skip(path, reason):
        skipped.append(path)
        print(f"ihgmm: skipped {path}: {reason}", file=sys.stderr, flush=True)

    frames = read_frames(
        args.input,
        topic=args.topic,
        max_pixels=args.max_pixels,
        on_error=(lambda p, exc: skip(p, exc)) if args.skip_bad else None,
    )
    if not frames:
        raise CommandError(f"{args.input}: no frame could be read ({len(skipped)} skipped).")
    camera = camera or camera_of(args, frames)
    many = len(frames) > 1 or Path(args.input).is_dir()
    out = Path(args.output)
    if many:
        if not str(args.output).strip():  # Path("") is ".": files would land in the cwd
            raise CommandError("'': the output must be a folder name (one file per frame).")
        try:
            out.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise CommandError(
                f"{out}: cannot create the output folder ({exc.strerror or exc})."
            ) from exc
    targets = [out / f"{Path(frame.path).stem}.ihgm" if many else out for frame in frames]
    remove_stale_temps(out if many else out.parent, {t.name for t in targets})
    # --resume: a frame whose output exists and decodes is done (its settings are not checked)
    todo = [i for i, t in enumerate(targets) if not (args.resume and _decodes(t))]
    total_in = sum(frame.depth.nbytes for frame in frames)
    total_out = sum(targets[i].stat().st_size for i in set(range(len(frames))) - set(todo))
    written = 0
    where = f"{out}/" if many else str(out)

    def so_far():
        return (
            f"{written + len(frames) - len(todo)} of {len(frames)} frame(s) done in "
            f"{where}; the same command with --resume finishes the rest"
        )

    pending = list(todo)
    n_read = len(skipped)
    if todo:
        compile_if_cold(args)
    try:
        while pending:  # once, unless --skip-bad resumes after a frame that failed
            try:
                results = compress_frames(
                    [frames[i] for i in pending],
                    camera,
                    estimator=IHGaussianMixture(args.criterion),
                    n_jobs=args.jobs,
                    pixel_stride=args.pixel_stride,
                    return_as="generator",
                    scheduler=_scheduler(args),
                    **depth_kw,
                )
            except ValueError as exc:  # an unreachable --scheduler
                raise CommandError(str(exc)) from exc
            try:
                # not zip(todo, results): zip stops before the generator ends, so the
                # progress bar never got its last update (29/30, the summary on its line)
                for result in results:  # each frame saved as soon as it is done
                    i = pending[result.index]
                    height, width = frames[i].depth.shape
                    stored = None if args.no_camera else CameraInfo(camera, width, height, "camera")
                    blob = result.model.to_bytes(args.precision, camera=stored)
                    write_atomic(targets[i], blob)
                    written += 1
                    total_out += len(blob)
                    if not many:
                        print(
                            f"{frames[i].path}: {result.n_points} points -> "
                            f"{result.model.n_components_} components, {len(blob)} bytes "
                            f"-> {targets[i]}"
                        )
                pending = []
            except FrameError as exc:  # e.g. a frame with no valid pixel
                if not (args.skip_bad and many):
                    done = f" ({so_far()})" if many else ""
                    raise CommandError(f"{exc.path or exc}: {exc.reason}{done}") from exc
                i = pending[exc.index]
                skip(frames[i].path, exc.reason)
                total_in -= frames[i].depth.nbytes
                pending = pending[exc.index + 1 :]
            finally:
                results.close()
    except KeyboardInterrupt:
        print(f"ihgmm: interrupted: {so_far()}.", file=sys.stderr)
        return EXIT_INTERRUPTED
    if many:
        kept = len(frames) - len(todo)
        resumed = f"{kept} done before, {written} now; " if args.resume else ""
        n_done = kept + written
        print(
            f"{n_done} frames -> {out}/ ({resumed}{total_out} bytes, "
            f"{100 * total_out / max(total_in, 1):.2f} % of the depth images' {total_in} "
            "bytes)"
        )
    elif not todo:
        print(f"{out}: already done (--resume), {total_out} bytes")
    if skipped:
        print(
            f"ihgmm: {len(skipped)} frame(s) skipped ({n_read} unreadable, "
            f"{len(skipped) - n_read} not compressible), named above; exit status "
            f"{EXIT_SKIPPED}",
            file=sys.stderr,
        )
        return EXIT_SKIPPED
    return EXIT_OK


def run_info_bag(path):
    from .io import rosbag_topics

    try:
        topics = rosbag_topics(path)
    except ImportError as exc:
        raise CommandError(str(exc)) from exc
    except (OSError, ValueError) as exc:
        raise CommandError(f"{path}: {exc}") from exc
    print(f"ROS bag    {path}")
    if not topics:
        print("no sensor_msgs/Image or CameraInfo topics")
    width = max((len(t) for t in topics), default=0)
    for topic, (msgtype, count) in topics.items():
        print(f"  {topic:<{width}}  {msgtype}  {count} messages")
    print("(compress or fuse a depth topic with --topic NAME; 16UC1 = millimetres, 32FC1 = metres)")
    return EXIT_OK


def describe_camera(camera):
    """The lines of ``ihgmm info`` about a stored camera."""
    c = camera.intrinsics
    return [
        (
            f"camera      fx {c.fx:g}  fy {c.fy:g}  cx {c.cx:g}  cy {c.cy:g}  "
            f"depth scale {c.depth_scale:g} units/m"
        ),
        f"image       {camera.width}x{camera.height} pixels",
        f"frame       {camera.frame}"
        + ("  (model in the camera's frame)" if camera.frame == "camera" else ""),
    ]


def run_info(args):
    if is_bag(args.model):
        return run_info_bag(args.model)
    model, header = read_model(args.model, return_header=True)
    lo = (model.means_ - 3 * np.sqrt(np.einsum("kii->ki", model.covariances_))).min(0)
    hi = (model.means_ + 3 * np.sqrt(np.einsum("kii->ki", model.covariances_))).max(0)
    size = Path(args.model).stat().st_size
    print(f"file        {args.model} ({size} bytes)")
    print(f"format      version {header.version}, {header.precision}")
    print(f"components  {model.n_components_}")
    print(f"dimension   {model.n_features_in_}")
    print(f"weights     min {model.weights_.min():.4g}  max {model.weights_.max():.4g}")
    print(
        "extent      "
        + "  ".join(f"[{a:.3f}, {b:.3f}]" for a, b in zip(lo, hi))
        + "  (3-sigma boxes)"
    )
    for line in (
        describe_camera(header.camera)
        if header.camera
        else ["camera      not stored (render needs --intrinsics or --fx --fy --cx --cy)"]
    ):
        print(line)
    return EXIT_OK


def run_render(args):
    from PIL import Image

    from .render import render_depth

    model, header = read_model(args.model, return_header=True)
    saved = header.camera  # the file's camera is the default; options override it
    try:
        camera = camera_from_args(args, saved.intrinsics if saved else None)
    except CommandError as exc:
        if saved:
            raise
        raise CommandError(f"{args.model} stores no camera, so {exc}") from exc
    width = args.width or (saved.width if saved else 640)
    height = args.height or (saved.height if saved else 480)
    if saved and saved.frame == "world":
        print(f"note: {args.model} is in a world frame; rendered from the world origin")
    depth = render_depth(
        model, camera.fx, camera.fy, camera.cx, camera.cy, width, height, n_sigma=args.n_sigma
    )
    stored = np.clip(np.rint(depth * camera.depth_scale), 0, 65535).astype(np.uint16)
    import io

    buffer = io.BytesIO()
    Image.fromarray(stored).save(buffer, format="PNG")
    preview = preview_path(args)
    if preview is not None and preview.resolve() == Path(args.output).resolve():
        raise CommandError(
            f"{preview}: the preview would overwrite the depth image; pass another --preview name."
        )
    write_atomic(args.output, buffer.getvalue())
    filled = np.count_nonzero(stored)
    print(
        f"rendered {width}x{height} depth ({filled} pixels filled, "
        f"{camera.depth_scale:g} units per metre) -> {args.output}"
    )
    if preview is not None:
        from .render import depth_preview

        buffer = io.BytesIO()
        Image.fromarray(depth_preview(depth)).save(buffer, format="PNG")
        write_atomic(preview, buffer.getvalue())
        print(f"colour preview (near red, far blue, empty black) -> {preview}")
    return EXIT_OK


def preview_path(args):
    """Where ``render`` writes its colour preview: --preview, else NAME_preview.png."""
    if args.preview is None:
        out = Path(args.output)
        return out.with_name(f"{out.stem}_preview.png") if out.name else None
    return Path(args.preview) if args.preview else None


def run_mesh(args):
    from .mesh import to_trimesh

    model = read_model(args.model)
    suffix = Path(args.output).suffix.lower().lstrip(".")
    if suffix not in ("ply", "glb", "obj", "stl"):
        raise CommandError(f"{args.output}: the output must end in .ply, .glb, .obj or .stl.")
    try:
        mesh = to_trimesh(model, n_sigma=args.n_sigma)
    except ValueError as exc:
        raise CommandError(str(exc)) from exc
    largest = float(np.abs(mesh.vertices).max())
    if suffix != "obj" and largest > float(np.finfo(np.float32).max):
        raise CommandError(
            f"{args.output}: a vertex at {largest:.3g} exceeds the float32 range of "
            f"{suffix.upper()} files; use a smaller --n-sigma."
        )
    write_atomic(args.output, mesh.export(file_type=suffix))
    print(f"{model.n_components_} ellipsoids ({len(mesh.faces)} faces) -> {args.output}")
    return EXIT_OK


def run_fuse(args):
    from .maps import GaussianMixtureMap
    from .sequence import progress

    camera = None if is_bag(args.input) else camera_from_args(args)
    depth_kw = depth_options(args)
    frames = read_frames(
        args.input, max_frames=args.frames, topic=args.topic, max_pixels=args.max_pixels
    )
    camera = camera or camera_of(args, frames)
    if any(f.pose is None for f in frames):
        raise CommandError(
            f"{args.input}: fusing needs a pose for every frame "
            "(groundtruth.txt in a TUM-style folder, /tf in a ROS bag)."
        )
    compile_if_cold(args)
    fused = GaussianMixtureMap(args.threshold, intrinsics=camera, **depth_kw)
    n_components = 0
    for frame in progress(frames, "fuse"):
        fused.add(frame.depth, pose=frame.pose)
        n_components = fused.n_components_
    blob = fused.to_bytes(args.precision)
    write_atomic(args.output, blob)
    print(
        f"{len(frames)} frames fused into {n_components} components, {len(blob)} bytes "
        f"-> {args.output}"
    )
    return EXIT_OK


def format_pose(pose):
    return "\n".join("  " + " ".join(f"{v:12.8f}" for v in row) for row in pose)


def run_register(args):
    import warnings

    from .registration import RegistrationWarning, register

    source, target = read_model(args.source), read_model(args.target)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RegistrationWarning)
        result = register(source, target, method=args.method, global_search=args.global_search)
    for w in caught:
        print(f"ihgmm: warning: {w.message}", file=sys.stderr)
    print(f"pose ({args.source} -> {args.target} coordinates):")
    print(format_pose(result.pose))
    print(
        f"fitness {result.fitness:.4f}  converged {'yes' if result.converged else 'no'}  "
        f"iterations {result.n_iter}  {1e3 * result.time:.1f} ms"
    )
    if args.output:
        lines = [" ".join(f"{v:.12g}" for v in row) for row in result.pose]
        write_atomic(args.output, ("\n".join(lines) + "\n").encode())
        print(f"pose -> {args.output}")
    return EXIT_OK


def frame_models(frames, camera, criterion="E"):
    """One fitted mixture per depth frame (camera coordinates)."""
    from ._estimator import IHGaussianMixture
    from .sequence import FrameError, compress_frames

    try:
        return [
            r.model for r in compress_frames(frames, camera, estimator=IHGaussianMixture(criterion))
        ]
    except FrameError as exc:
        raise CommandError(f"{exc.path or exc}: {exc.reason}") from exc


def tum_trajectory(frames, poses):
    """Lines ``timestamp tx ty tz qx qy qz qw`` (TUM RGB-D trajectory format)."""
    from scipy.spatial.transform import Rotation

    lines = ["# timestamp tx ty tz qx qy qz qw (camera-to-world, ihgmm track)"]
    for frame, pose in zip(frames, poses):
        q = Rotation.from_matrix(pose[:3, :3]).as_quat()
        lines.append(f"{frame.timestamp:.6f} " + " ".join(f"{v:.9f}" for v in (*pose[:3, 3], *q)))
    return "\n".join(lines) + "\n"


def track_poses(frames, camera, to="map", report=None):
    """Camera-to-world poses of depth frames by registration (the first is the identity).

    Registrations that did not converge are listed on stderr (they keep their best pose).
    """
    import warnings

    from .maps import GaussianMixtureMap
    from .registration import RegistrationWarning, track

    models = frame_models(frames, camera)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", RegistrationWarning)
        poses, results = track(
            models, map=GaussianMixtureMap() if to == "map" else None, return_results=True
        )
    lost = [i + 1 for i, r in enumerate(results) if not r.converged]
    if lost:
        why = f": {caught[0].message}" if caught else " (max_iter reached)"
        print(
            f"ihgmm: warning: {len(lost)} registration(s) did not converge (frames "
            f"{', '.join(map(str, lost[:10]))}{' ...' if len(lost) > 10 else ''}){why}",
            file=sys.stderr,
        )
    return poses


def run_track(args):
    camera = camera_from_args(args)
    frames = read_frames(args.input, max_frames=args.frames)
    compile_if_cold(args)
    start = time.perf_counter()
    poses = track_poses(frames, camera, args.to)
    seconds = time.perf_counter() - start
    write_atomic(args.output, tum_trajectory(frames, poses).encode())
    print(f"{len(frames)} frames tracked ({args.to}) in {seconds:.2f} s -> {args.output}")
    if all(f.pose is not None for f in frames):
        truth = np.linalg.inv(frames[0].pose) @ np.stack([f.pose for f in frames])
        ate = np.sqrt(np.mean(np.sum((poses[:, :3, 3] - truth[:, :3, 3]) ** 2, axis=1)))
        print(
            f"against the folder's ground truth: ATE {100 * ate:.2f} cm (RMSE, first pose aligned)"
        )
    return EXIT_OK


def run_map(args):
    from ._estimator import IHGaussianMixture
    from .depth import DepthMapTransformer, voxel_filter
    from .io import DepthFrame
    from .maps import GaussianMixtureMap
    from .metrics import reconstruction_accuracy
    from .sequence import progress

    camera = None if is_bag(args.input) else camera_from_args(args)
    depth_kw = depth_options(args)
    frames = read_frames(
        args.input, max_frames=args.frames, topic=args.topic, max_pixels=args.max_pixels
    )
    camera = camera or camera_of(args, frames)
    missing = [i for i, f in enumerate(frames) if f.pose is None]
    if missing and len(missing) < len(frames):
        raise CommandError(
            f"{args.input}: {len(missing)} of {len(frames)} frames have no pose (the first "
            f"is frame {missing[0]}); ihgmm map needs a camera-to-world pose for every "
            "frame (a groundtruth.txt: timestamp tx ty tz qx qy qz qw), or for none, "
            "when it finds them by registration (odometry)."
        )
    compile_if_cold(args)
    if missing:  # no poses at all: track the camera, each frame against the map so far
        poses = track_poses(frames, camera)
        print(
            f"no poses in {args.input}: {len(frames)} camera poses found by registration "
            "(ihgmm track)"
        )
        frames = [DepthFrame(f.timestamp, f.depth, pose, f.path) for f, pose in zip(frames, poses)]
    gmap = GaussianMixtureMap(args.threshold, merge=args.merge)
    world, n_world, keep_world = [], 0, not args.no_refit
    start = time.perf_counter()
    for frame in progress(frames, "map"):
        try:
            points = DepthMapTransformer.from_intrinsics(camera, **depth_kw).fit_transform(
                frame.depth
            )
            model = IHGaussianMixture().fit(points)
        except ValueError as exc:
            raise CommandError(f"{frame.path}: {exc}") from exc
        gmap.add(model.apply_pose(frame.pose))
        if keep_world:  # the frame's points in the world frame, for the refit's R
            posed = DepthMapTransformer.from_intrinsics(camera, pose=frame.pose, **depth_kw)
            world.append(posed.fit_transform(frame.depth))
            n_world += world[-1].shape[0]
            if n_world > args.max_refit_points:
                keep_world, world = False, []
    seconds = time.perf_counter() - start
    blob = gmap.to_bytes(args.precision)
    write_atomic(args.output, blob)
    print(
        f"{len(frames)} frames -> {gmap.n_components_} components, {len(blob)} bytes "
        f"({args.precision}) in {seconds:.1f} s -> {args.output}"
    )
    if world:
        X = voxel_filter(np.vstack(world), 0.1)
        refit = IHGaussianMixture().fit(X)
        print(
            f"R on the sequence's {len(X)} world points (0.1 m voxels): map "
            f"{reconstruction_accuracy(X, gmap.model_):.3f}, one refit on all of them "
            f"{reconstruction_accuracy(X, refit):.3f} ({refit.n_components_} components)"
        )
    elif not args.no_refit:
        print(
            f"R not measured: the sequence has more than {args.max_refit_points} "
            "filtered points (--max-refit-points)"
        )
    picture = (
        args.picture if args.picture is not None else str(Path(args.output).with_suffix(".png"))
    )
    if picture:
        import io

        import matplotlib

        matplotlib.use("Agg")
        from .plotting import plot_map_from_above

        fig = plot_map_from_above(gmap, np.array([f.pose for f in frames]))
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=110)
        import matplotlib.pyplot as plt

        plt.close(fig)
        write_atomic(picture, buffer.getvalue())
        print(f"picture of the map from above: {picture}")
    return EXIT_OK


# ------------------------------------------------------------------ parser
def build_parser():
    parser = argparse.ArgumentParser(
        prog="ihgmm",
        description="Compress depth maps into Gaussian mixture models (IH-GMM).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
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
        help="a 16-bit depth PNG, a TUM-style folder or a ROS bag instead of the built-in scene",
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

    compress = sub.add_parser(
        "compress",
        help="depth PNG or TUM-style folder to mixture file(s)",
        description="Compress a 16-bit depth PNG into one mixture file, or every frame of "
        "a TUM-style folder into one file per frame in the output folder.",
    )
    compress.add_argument("input", help="a 16-bit depth PNG, a TUM-style folder or a ROS bag")
    compress.add_argument(
        "--topic",
        metavar="NAME",
        help="the depth image topic of a ROS bag (16UC1 or 32FC1; `ihgmm info BAG` lists them)",
    )
    compress.add_argument(
        "-o", "--output", required=True, help="output file (PNG input) or folder (folder input)"
    )
    compress.add_argument("--criterion", choices=["E", "aic", "bic"], default="E")
    compress.add_argument(
        "--precision",
        choices=["float32", "float16", "float64", "quantized"],
        default="float32",
        help="float32 (40 bytes a component), float16 (20) or quantized "
        "(16, plus 52 per file); default float32",
    )
    compress.add_argument(
        "--no-camera",
        action="store_true",
        help="do not store the camera in the files (they are then format "
        "version 1, which older readers read, unless quantized)",
    )
    compress.add_argument(
        "--jobs", type=n_jobs, default=None, help="frames compressed at once (-1: all cores)"
    )
    compress.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="run the frames on the workers of a Dask cluster, e.g. "
        "tcp://10.0.0.1:8786 (every worker thread takes frames; "
        "--jobs is then not used; needs the dask extra)",
    )
    compress.add_argument(
        "--pixel-stride",
        type=positive_int,
        default=1,
        metavar="N",
        help="read every N-th pixel of every N-th row (default 1: all; "
        "2: about 1.6 times faster end to end, R 0.004 lower on TUM frames)",
    )
    compress.add_argument(
        "--skip-bad",
        action="store_true",
        help="skip frames that cannot be read or compressed, naming each "
        f"with its reason on stderr; exit status {EXIT_SKIPPED} if any "
        "was skipped (default: stop at the first)",
    )
    compress.add_argument(
        "--resume",
        action="store_true",
        help="skip frames whose output file exists and is a valid mixture "
        "(e.g. after an interrupted run; the settings they were made "
        "with are not checked)",
    )
    add_camera_arguments(compress)
    add_depth_arguments(compress)
    compress.set_defaults(run=run_compress)

    info = sub.add_parser(
        "info",
        help="describe a mixture file (or list a ROS bag's topics)",
        description="Print the size, format, components, extent and stored "
        "camera of a mixture file, or the image topics of a "
        "ROS bag.",
    )
    info.add_argument("model", help="a file written by ihgmm compress or ihgmm fuse, or a ROS bag")
    info.set_defaults(run=run_info)

    render = sub.add_parser(
        "render",
        help="a mixture file back to a 16-bit depth PNG",
        description="Render the most likely depth along each pixel's ray (camera frame of "
        "the model) into a 16-bit PNG. The camera and image size default to "
        "those stored in the file (ihgmm compress stores them); options "
        "override them one by one.",
    )
    render.add_argument("model", help="a mixture file")
    render.add_argument("-o", "--output", required=True, help="output PNG")
    render.add_argument(
        "--width",
        type=positive_int,
        default=None,
        help="image width (default: the file's camera, else 640)",
    )
    render.add_argument(
        "--height",
        type=positive_int,
        default=None,
        help="image height (default: the file's camera, else 480)",
    )
    render.add_argument(
        "--n-sigma",
        type=positive_float,
        default=3.0,
        help="ellipsoid bound of each component (default 3)",
    )
    render.add_argument(
        "--preview",
        metavar="PNG",
        default=None,
        help="colour-mapped picture of the depth for an image viewer "
        "(default: OUTPUT_preview.png beside the output; '' for none)",
    )
    add_camera_arguments(render)
    render.set_defaults(run=run_render)

    mesh = sub.add_parser(
        "mesh",
        help="a mixture file to ellipsoid meshes (PLY, GLB...)",
        description="Export each component's n-sigma ellipsoid as a mesh.",
    )
    mesh.add_argument("model", help="a mixture file")
    mesh.add_argument("-o", "--output", required=True, help="output .ply, .glb, .obj or .stl")
    mesh.add_argument("--n-sigma", type=positive_float, default=3.0)
    mesh.set_defaults(run=run_mesh)

    fuse = sub.add_parser(
        "fuse",
        help="a TUM-style folder with poses to one global mixture",
        description="Compress every frame of a TUM-style folder with ground-truth poses and "
        "fuse them into one world-frame mixture, merging components that "
        "describe the same surface.",
    )
    fuse.add_argument(
        "input", help="a TUM-style folder with groundtruth.txt, or a ROS bag with /tf"
    )
    fuse.add_argument("--topic", metavar="NAME", help="the depth image topic of a ROS bag")
    fuse.add_argument("-o", "--output", required=True, help="output mixture file")
    fuse.add_argument(
        "--frames", type=positive_int, default=None, help="use only the first N frames"
    )
    fuse.add_argument(
        "--threshold",
        type=hellinger_threshold,
        default=None,
        help="merge gate (Hellinger, default 0.999; see ihgmm map)",
    )
    fuse.add_argument(
        "--precision", choices=["float32", "float16", "float64", "quantized"], default="float32"
    )
    add_camera_arguments(fuse)
    add_depth_arguments(fuse)
    fuse.set_defaults(run=run_fuse)

    reg = sub.add_parser(
        "register",
        help="the rigid pose between two mixture files",
        description="Find the rigid motion that carries the SOURCE mixture onto the TARGET "
        "mixture (e.g. two frames, or two robots' maps) and print it with its "
        "fitness (normalised overlap in [0, 1]).",
    )
    reg.add_argument("source", help="a mixture file (ihgmm compress / fuse)")
    reg.add_argument("target", help="a mixture file")
    reg.add_argument(
        "--global",
        dest="global_search",
        action="store_true",
        help="no initial guess: search over all rotations first (two maps)",
    )
    reg.add_argument("--method", choices=["l2", "likelihood"], default="l2")
    reg.add_argument("-o", "--output", help="also write the 4x4 pose as text")
    reg.set_defaults(run=run_register)

    trk = sub.add_parser(
        "track",
        help="camera poses of a folder without poses (odometry)",
        description="Compress every frame of a TUM-style folder and register each to the map "
        "of the frames before it (or to the previous frame); write the camera-"
        "to-world trajectory in the TUM format.",
    )
    trk.add_argument("input", help="a TUM-style folder")
    trk.add_argument("-o", "--output", required=True, help="output trajectory (.txt)")
    trk.add_argument(
        "--frames", type=positive_int, default=None, help="use only the first N frames"
    )
    trk.add_argument(
        "--to",
        choices=["map", "previous"],
        default="map",
        help="register each frame to the map so far (default) or the previous frame",
    )
    add_camera_arguments(trk)
    trk.set_defaults(run=run_track)
    gmap = sub.add_parser(
        "map",
        help="a TUM-style folder to one global map, with a picture",
        description="Compress every frame of a TUM-style folder in its camera frame, move "
        "it by its pose (ground truth, or found by registration when the folder "
        "has no poses, as ihgmm track) and add it to one "
        "GaussianMixtureMap; print frames, components, bytes and R against "
        "one refit on all the sequence's points; draw the map from above with "
        "the camera path.",
    )
    gmap.add_argument(
        "input", help="a TUM-style folder (poses from groundtruth.txt, else tracked), or a ROS bag"
    )
    gmap.add_argument("--topic", metavar="NAME", help="the depth image topic of a ROS bag")
    gmap.add_argument("-o", "--output", required=True, help="output map file (.ihgm)")
    gmap.add_argument(
        "--frames", type=positive_int, default=None, help="use only the first N frames"
    )
    gmap.add_argument(
        "--merge",
        choices=["criterion", "nearest"],
        default="criterion",
        help="merge rule (default criterion; nearest is GMMap's)",
    )
    gmap.add_argument(
        "--threshold",
        type=hellinger_threshold,
        default=None,
        help="merge gate (Hellinger; default 0.999 for criterion, 0.9 for nearest)",
    )
    gmap.add_argument(
        "--precision", choices=["float32", "float16", "float64", "quantized"], default="float32"
    )
    gmap.add_argument(
        "--picture",
        default=None,
        metavar="PNG",
        help="where to draw the map from above (default: the output with .png; '' for none)",
    )
    gmap.add_argument(
        "--no-refit",
        action="store_true",
        help="do not refit all points to measure R (saves time and memory)",
    )
    gmap.add_argument(
        "--max-refit-points",
        type=positive_int,
        default=2_000_000,
        help="skip the refit beyond this many filtered points (default 2e6)",
    )
    add_camera_arguments(gmap)
    add_depth_arguments(gmap)
    gmap.set_defaults(run=run_map)

    warm = sub.add_parser(
        "warmup",
        help="compile the kernels ahead of time (e.g. in a Dockerfile)",
        description="Compile every numba kernel the commands use and cache it on disk, so "
        "that the first real run starts at full speed (the first run after an "
        "install otherwise compiles them, one at a time). The kernels are compiled in "
        "parallel processes, one per core.",
    )
    warm.add_argument(
        "--jobs", type=n_jobs, default=-1, help="processes that compile at once (-1: all cores)"
    )
    warm.set_defaults(run=run_warmup)
    return parser


#: First-run compile time of the kernels a command needs on 2 idle cores: the first demo
#: on an empty numba cache took 21 s on the Xeon VM of docs/performance.rst (52 s before
#: issue 14; benchmarks/bench_cold_start.py); slower CPUs take longer, hence "about".
COMPILE_SECONDS = 25


def run_warmup(args):
    from .warmup import cache_dir, warmup

    seconds = warmup(n_jobs=args.jobs)
    print(
        f"kernels ready in {seconds:.1f} s (cached in {cache_dir()}); later runs start "
        "without compiling"
    )
    return EXIT_OK


def _compile_notice():
    return (
        f"ihgmm: compiling kernels, first run only, about {COMPILE_SECONDS} s "
        "(`ihgmm warmup` does it ahead of time)"
    )


def compile_if_cold(args):
    """On a cold cache, compile the depth-to-model kernels on every core (a speed-up only).

    The commands that turn depth images into models call it once their input is
    read and checked, just before the first kernel runs, so that a wrong path or
    option fails at once.
    """
    from .warmup import warm_up_if_cold

    listener = getattr(args, "compile_listener", None)
    if listener is not None:
        announce = listener.say  # once, with the listener's own notice
    else:

        def announce():
            print(_compile_notice(), file=sys.stderr, flush=True)

    try:
        warm_up_if_cold(announce=announce)
    except Exception:  # noqa: BLE001 - a speed-up only: the kernels compile on first use
        pass


def _announce_compilation():
    """Say once on stderr when numba starts compiling a kernel of this package.

    Returns the listener (to unregister), or None when numba's event API is missing.
    """
    from ._compat import numba_event_module

    event = numba_event_module()
    if event is None:
        return None

    class Once(event.Listener):
        said = False

        def say(self):
            if not self.said:
                self.said = True
                print(_compile_notice(), file=sys.stderr, flush=True)

        def on_start(self, ev):
            func = getattr(ev.data.get("dispatcher"), "py_func", None)
            if getattr(func, "__module__", "").startswith("sklearn_ihgmm"):
                self.say()

        def on_end(self, ev):
            pass

    listener = Once()
    event.register("numba:compile", listener)
    return listener


def _one_line_warning(message, category, filename, lineno, line=None):
    """Python warnings as ``ihgmm: warning: ...`` (no source file, no code line)."""
    return "ihgmm: warning: " + " ".join(str(message).split()) + "\n"


def main(argv=None):
    """Entry point of the ``ihgmm`` console script."""
    args = build_parser().parse_args(argv)
    import warnings

    # formatwarning, not showwarning: warnings that are recorded (pytest.warns,
    # catch_warnings(record=True)) are still recorded, only their display changes
    formatwarning, warnings.formatwarning = warnings.formatwarning, _one_line_warning
    listener = _announce_compilation()
    try:
        args.compile_listener = listener  # for compile_if_cold's notice
        return _run(args)
    finally:
        warnings.formatwarning = formatwarning
        if listener is not None:
            from ._compat import numba_event_module

            numba_event_module().unregister("numba:compile", listener)


def console_main():
    """The ``ihgmm`` console script (and ``python -m sklearn_ihgmm``): :func:`main`, then
    a quick exit.

    Once a command is done, the interpreter's teardown would free numba's and LLVM's
    objects one by one, about half a second in which nothing is left to do. So, when no
    other thread runs, the exit handlers run (they stop worker pools and remove temporary
    files), the output is flushed and the process ends at once, with main's exit status.
    Every file the commands write is complete and closed before ``main`` returns.
    """
    import atexit
    import os
    import threading

    try:
        code = main()
    except SystemExit as exc:  # argparse: --help, or a usage error already printed
        if not (exc.code is None or isinstance(exc.code, int)):
            raise
        code = exc.code or 0
    run_exit_handlers = getattr(atexit, "_run_exitfuncs", None)  # CPython's own
    if run_exit_handlers is None or threading.active_count() > 1:
        return code
    run_exit_handlers()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can be said
            pass
    os._exit(code or 0)


def _run(args):
    try:
        return args.run(args)
    except CommandError as exc:
        print(f"ihgmm: error: {exc}", file=sys.stderr)
        return EXIT_DATA
    except KeyboardInterrupt:
        print("ihgmm: interrupted.", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ValueError, OSError, MemoryError) as exc:  # a safety net: never a traceback
        print(f"ihgmm: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_DATA
