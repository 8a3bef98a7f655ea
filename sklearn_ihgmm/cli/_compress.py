"""``ihgmm compress``: depth PNG, RGB-D folder or ROS bag to mixture file(s)."""

import sys
from pathlib import Path

import numpy as np

from .._atomic import remove_stale_temps
from ._common import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_SKIPPED,
    CommandError,
    add_camera_arguments,
    add_depth_arguments,
    add_html_argument,
    depth_options,
    n_jobs,
    positive_int,
    read_input,
    read_model,
    write_atomic,
    write_page,
)
from ._compile import compile_if_cold


def add_parser(sub):
    compress = sub.add_parser(
        "compress",
        help="depth PNG or RGB-D folder to mixture file(s)",
        description="Compress a 16-bit depth PNG into one mixture file, or every frame of "
        "an RGB-D folder into one file per frame in the output folder.",
    )
    compress.add_argument(
        "input",
        help="a 16-bit depth PNG, an RGB-D folder (TUM, 7-Scenes, Open3D, ICL-NUIM, ScanNet, "
        "Replica: docs, Data sets) or a ROS bag",
    )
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
    add_html_argument(compress, "the first frame's mixture beside its points")
    add_camera_arguments(compress)
    add_depth_arguments(compress)
    compress.set_defaults(run=run_compress)


def _decodes(path):
    """Whether ``path`` holds a valid mixture file (what ``--resume`` keeps)."""
    from .._estimator import IHGaussianMixture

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
    from .._estimator import IHGaussianMixture
    from ..camera import CameraInfo
    from ..sequence import FrameError, compress_frames

    depth_kw = depth_options(args)
    skipped = []  # (path, reason) of the frames --skip-bad left out

    def skip(path, reason):
        skipped.append(path)
        print(f"ihgmm: skipped {path}: {reason}", file=sys.stderr, flush=True)

    frames, camera, read = read_input(
        args, on_error=(lambda p, exc: skip(p, exc)) if args.skip_bad else None
    )
    if not frames:
        raise CommandError(f"{args.input}: no frame could be read ({len(skipped)} skipped).")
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
        if read:
            print(read)
    elif not todo:
        print(f"{out}: already done (--resume), {total_out} bytes")
    if args.html:  # the first frame's file as written, beside the frame's points
        first = next((i for i, t in enumerate(targets) if t.is_file()), None)
        if first is not None:
            write_page(
                args.html,
                read_model(targets[first]),
                poses=np.eye(4)[None],
                depth=frames[first].depth,
                intrinsics=camera,
            )
    if skipped:
        print(
            f"ihgmm: {len(skipped)} frame(s) skipped ({n_read} unreadable, "
            f"{len(skipped) - n_read} not compressible), named above; exit status "
            f"{EXIT_SKIPPED}",
            file=sys.stderr,
        )
        return EXIT_SKIPPED
    return EXIT_OK
