"""What the commands share: exit codes, errors, option types and groups, cameras, frames, files."""

import argparse
import warnings
from pathlib import Path

import numpy as np

from .. import _atomic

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
    from ..io import MAX_PIXELS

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


def depth_options(args):
    """The depth-filter keywords of the transformer from --voxel-size/--min-depth/--max-depth."""
    check_depth_range(args)
    return dict(voxel_size=args.voxel_size, min_depth=args.min_depth, max_depth=args.max_depth)


def camera_from_args(args, default=None, depth_scale=None):
    """Intrinsics from a preset, explicit values, or a preset with overrides.

    ``default`` (e.g. the camera stored in a mixture file, a ROS bag's CameraInfo or a
    folder's camera file) stands in for the preset when none is given; ``depth_scale``
    (a folder layout's) for ``--depth-scale`` when neither says it (else 1000).
    """
    from ..camera import Intrinsics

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
        values["depth_scale"] = 1000.0 if depth_scale is None else depth_scale
    try:
        return Intrinsics(**values)
    except (TypeError, ValueError) as exc:
        raise CommandError(f"invalid camera intrinsics: {exc}") from exc


def is_bag(path):
    from .._rosbag import is_rosbag

    return path is not None and is_rosbag(path)


def read_input(args, max_frames=None, on_error=None):
    """(frames, camera, what was read) of ``args.input``, checked against each other once.

    The camera is the command line's (``--intrinsics``, ``--fx`` ... ``--depth-scale``) over
    the input's own: a folder's camera file or its data set's published camera, a ROS
    bag's CameraInfo; a PNG has none, so its camera is checked before the file is read.
    What was read is a line for the command's summary ("read: 7-Scenes folder, ...;
    poses from ..., camera from ..."), "" for a PNG or a bag. Each implausible setting
    is warned once, naming its frames, before the long work starts, not again per frame.
    """
    from .._plausible import PRESET_SENSORS, ImplausibleSettingWarning, warn_implausible_settings
    from ..camera import Intrinsics

    path = Path(args.input)
    if args.intrinsics:  # a wrong preset name fails before any file is read
        try:
            Intrinsics.preset(args.intrinsics)
        except ValueError as exc:
            raise CommandError(str(exc)) from exc
    own = is_bag(path) or path.is_dir()  # a folder or a bag may say its camera
    camera = None if own else camera_from_args(args)
    frames, folder = read_frames(
        path, max_frames, getattr(args, "topic", None), getattr(args, "max_pixels", None), on_error
    )
    read = "" if folder is None else f"read: {folder.summary}{camera_options(args)}"
    if not frames:
        return frames, camera, read
    if camera is None:
        try:
            camera = camera_from_args(
                args, frames[0].camera, depth_scale=folder.depth_scale if folder else None
            )
        except CommandError as exc:
            if folder is None:
                raise
            raise CommandError(f"{path}: the {folder.layout} folder has no camera; {exc}") from None
    if args.intrinsics:
        sensor = PRESET_SENSORS.get(args.intrinsics.strip().lower())
    else:
        sensor = folder.sensor if folder is not None else None
    warn_implausible_settings(frames, camera, sensor)
    warnings.simplefilter("ignore", ImplausibleSettingWarning)  # said: not again per frame
    return frames, camera, read


def camera_options(args):
    """What the command line changes of a folder's camera, for its summary line."""
    given = [f"--{k.replace('_', '-')}" for k in CAMERA_FIELDS if getattr(args, k) is not None]
    if args.intrinsics:
        given.insert(0, f"--intrinsics {args.intrinsics}")
    return f"; camera from the command line: {', '.join(given)}" if given else ""


CAMERA_FIELDS = ("fx", "fy", "cx", "cy", "depth_scale")


def read_frames(path, max_frames=None, topic=None, max_pixels=None, on_error=None):
    """Depth frames from a 16-bit PNG, an RGB-D folder or a ROS bag: (DepthFrames, folder).

    ``folder`` is the :class:`~sklearn_ihgmm.io.RGBDFolder` of a folder (its layout,
    camera, sensor and what was read), else None. ``on_error(path, exc)``: called for
    each frame of a folder that cannot be used, which is then skipped (``--skip-bad``);
    None stops at the first.
    """
    from ..io import MAX_PIXELS, DepthFrame, read_depth_png, read_rgbd_folder, read_rosbag

    max_pixels = MAX_PIXELS if max_pixels is None else max_pixels

    path = Path(path)
    try:
        if is_bag(path):
            return read_rosbag(path, topic, max_frames=max_frames), None
        if topic is not None:
            raise CommandError(f"{path}: --topic is for ROS bags; this is not one.")
        if path.is_dir():
            folder = read_rgbd_folder(
                path, max_frames=max_frames, max_pixels=max_pixels, on_error=on_error
            )
            return folder.frames, folder
        if not path.exists():
            raise CommandError(f"{path}: no such file or folder.")
        depth = read_depth_png(path, max_pixels=max_pixels)
        return [DepthFrame(0.0, depth, None, str(path))], None
    except CommandError:
        raise
    except ImportError as exc:  # rosbags missing
        raise CommandError(str(exc)) from exc
    except (OSError, ValueError) as exc:
        raise CommandError(f"{path}: {exc}") from exc


def synthetic_frames(n_frames, seed):
    """The built-in scene (trimesh, no download), as frames and intrinsics."""
    from ..camera import Intrinsics
    from ..datasets import make_depth_sequence
    from ..io import DepthFrame

    seq = make_depth_sequence(n_frames, seed=seed)
    camera = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    frames = [
        DepthFrame(float(t), d, p, f"synthetic:{i}")
        for i, (t, d, p) in enumerate(zip(seq.timestamps, seq.depth, seq.poses))
    ]
    return frames, camera


# ------------------------------------------------------------------ files
def write_atomic(path, data):
    """:func:`sklearn_ihgmm._atomic.write_atomic`, its refusals as :class:`CommandError`."""
    try:
        _atomic.write_atomic(path, data)
    except _atomic.WriteError as exc:
        raise CommandError(str(exc)) from exc


def read_model(path, return_header=False, free_space_map=False):
    """A fitted IHGaussianMixture from a file written by ``ihgmm compress``.

    With ``return_header``, also the file's header (camera, precision, version, and
    ``free``: which records are free space, or None). A map file with free space
    (``ihgmm map --free-space``) reads as the mixture of its surfaces, or with
    ``free_space_map`` as a :class:`~sklearn_ihgmm.maps.GaussianMixtureMap` with its
    free space (which answers occupancy).
    """
    from .._estimator import IHGaussianMixture
    from .._mixture import fitted_from_params
    from .._wire import from_bytes
    from ..maps import GaussianMixtureMap

    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError as exc:
        raise CommandError(f"{path}: no such file.") from exc
    except OSError as exc:
        raise CommandError(f"{path}: cannot read ({exc.strerror or exc}).") from exc
    try:
        *params, header = from_bytes(data, return_header=True)
        if free_space_map and header.free is not None:
            model = GaussianMixtureMap.from_bytes(data)
        else:
            model = fitted_from_params(IHGaussianMixture, *params)
    except ValueError as exc:
        raise CommandError(f"{path}: not a valid mixture file: {exc}") from exc
    return (model, header) if return_header else model


# ------------------------------------------------------------------ 3-D pages
def add_html_argument(parser, what):
    parser.add_argument(
        "--html",
        metavar="PAGE",
        default=None,
        help=f"also write {what} as one self-contained 3-D HTML page (opens from disk "
        'with no network; needs the viewer extra: pip install "sklearn-ihgmm[viewer]")',
    )


def write_page(path, obj, **kwargs):
    """:func:`sklearn_ihgmm.viewer.export_html`, its refusals as :class:`CommandError`."""
    from ..viewer import export_html

    try:
        export_html(obj, path, **kwargs)
    except ImportError as exc:  # viser missing: the message names the extra
        raise CommandError(str(exc)) from exc
    except _atomic.WriteError as exc:
        raise CommandError(str(exc)) from exc
    print(f"3-D page: {path} ({Path(path).stat().st_size} bytes; open it in a browser)")
