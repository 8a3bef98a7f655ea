"""``ihgmm map``: a folder or bag to one global map, with a picture."""

import time
from pathlib import Path

import numpy as np

from ._common import (
    EXIT_OK,
    CommandError,
    add_camera_arguments,
    add_depth_arguments,
    add_html_argument,
    depth_options,
    hellinger_threshold,
    positive_float,
    positive_int,
    read_input,
    write_atomic,
    write_page,
)
from ._compile import compile_if_cold
from ._track import track_poses


def add_parser(sub):
    gmap = sub.add_parser(
        "map",
        help="an RGB-D folder to one global map, with a picture",
        description="Compress every frame of an RGB-D folder in its camera frame, move "
        "it by its pose (ground truth, or found by registration when the folder "
        "has no poses, as ihgmm track) and add it to one "
        "GaussianMixtureMap; print frames, components, bytes and R against "
        "one refit on all the sequence's points; draw the map from above with "
        "the camera path.",
    )
    gmap.add_argument(
        "input",
        help="an RGB-D folder (poses from its files, else tracked), or a ROS bag",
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
        help="where to draw the map from above, beside its occupancy slice with "
        "--free-space (default: the output with .png; '' for none)",
    )
    gmap.add_argument(
        "--free-space",
        action="store_true",
        help="also fuse each frame's free space (free_space_gaussians, its defaults) into "
        "the map: the map file then holds free-space components, and the picture a "
        "horizontal slice of occupancy beside the ellipses",
    )
    gmap.add_argument(
        "--no-return-depth",
        type=positive_float,
        default=None,
        metavar="M",
        help="with --free-space: pixels with no return (or beyond --max-depth) carve free "
        "space up to this depth, metres (default: none, no return is not free)",
    )
    gmap.add_argument(
        "--slice-height",
        type=float,
        default=None,
        metavar="Z",
        help="with --free-space: height (world z, metres) of the picture's occupancy "
        "slice (default: the median height of the free space, by mass)",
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
    add_html_argument(gmap, "the map with its camera path and the last frame")
    add_camera_arguments(gmap)
    add_depth_arguments(gmap)
    gmap.set_defaults(run=run_map)


def posed_frames(args):
    """The frames of ``args.input`` with a camera-to-world pose each, the camera, and
    what was read (the folder reader's summary line, or None).

    The folder's ground truth, else poses found by registration (``ihgmm track``).
    """
    from ..io import DepthFrame

    frames, camera, read = read_input(args, max_frames=args.frames)
    missing = [i for i, f in enumerate(frames) if f.pose is None]
    if missing and len(missing) < len(frames):
        raise CommandError(
            f"{args.input}: {len(missing)} of {len(frames)} frames have no pose (the first "
            f"is frame {missing[0]}); ihgmm map needs a camera-to-world pose for every "
            "frame (the folder's pose files, e.g. groundtruth.txt, frame-*.pose.txt or "
            "trajectory.log; see the Data sets page of the docs), or for none, "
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
    return frames, camera, read


def fuse_frames(
    frames, camera, depth_kw, threshold=None, merge="criterion", max_world=0, free_space=None
):
    """Each frame compressed in its camera frame, posed and added to one map.

    ``free_space``: None, or options of
    :func:`~sklearn_ihgmm.maps.free_space.free_space_gaussians` (its depth range is
    ``depth_kw``'s, as ``add(depth, free_space=...)`` takes the map's): each frame's
    free space is fused into the map too.

    Returns the map and the frames' world points (for the refit's R), kept while they
    are at most ``max_world`` points (else, and with 0, an empty list).
    """
    from .._estimator import IHGaussianMixture
    from ..depth import DepthMapTransformer
    from ..maps import GaussianMixtureMap
    from ..maps.free_space import free_space_gaussians
    from ..sequence import progress

    gmap = GaussianMixtureMap(threshold, merge=merge)
    world, n_world, keep_world = [], 0, max_world > 0
    depth_range = {k: depth_kw[k] for k in ("min_depth", "max_depth")}
    for frame in progress(frames, "map"):
        free = None
        try:
            points = DepthMapTransformer.from_intrinsics(camera, **depth_kw).fit_transform(
                frame.depth
            )
            model = IHGaussianMixture().fit(points)
            if free_space is not None:
                free = free_space_gaussians(
                    frame.depth, camera, pose=frame.pose, **depth_range, **free_space
                )
        except ValueError as exc:
            raise CommandError(f"{frame.path}: {exc}") from exc
        gmap.add(model.apply_pose(frame.pose), free_space=free)
        if keep_world:  # the frame's points in the world frame, for the refit's R
            posed = DepthMapTransformer.from_intrinsics(camera, pose=frame.pose, **depth_kw)
            world.append(posed.fit_transform(frame.depth))
            n_world += world[-1].shape[0]
            if n_world > max_world:
                keep_world, world = False, []
    return gmap, world


def run_map(args):
    from .._estimator import IHGaussianMixture
    from ..depth import voxel_filter
    from ..metrics import reconstruction_accuracy

    depth_kw = depth_options(args)
    free_space = free_space_options(args)
    frames, camera, read = posed_frames(args)
    start = time.perf_counter()
    gmap, world = fuse_frames(
        frames,
        camera,
        depth_kw,
        args.threshold,
        args.merge,
        max_world=0 if args.no_refit else args.max_refit_points,
        free_space=free_space,
    )
    seconds = time.perf_counter() - start
    try:
        blob = gmap.to_bytes(args.precision)
    except ValueError as exc:  # float16 cannot hold a large map's masses
        raise CommandError(f"--precision {args.precision}: {exc}") from exc
    write_atomic(args.output, blob)
    free = f" and {gmap.n_free_components_} free-space components" if free_space is not None else ""
    print(
        f"{len(frames)} frames -> {gmap.n_components_} components{free}, {len(blob)} bytes "
        f"({args.precision}) in {seconds:.1f} s -> {args.output}"
    )
    if read:
        print(read)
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
        poses = np.array([f.pose for f in frames])
        z = None
        if free_space is not None:
            z = free_space_height(gmap, poses) if args.slice_height is None else args.slice_height
        write_atomic(picture, draw_picture(gmap, poses, z))
        what = "" if z is None else f" and its occupancy at z = {z:.2f} m"
        print(f"picture of the map from above{what}: {picture}")
    if args.html:
        write_page(
            args.html,
            gmap,
            poses=np.array([f.pose for f in frames]),
            depth=frames[-1].depth,
            intrinsics=camera,
        )
    return EXIT_OK


def free_space_options(args):
    """The ``free_space_gaussians`` options of ``--free-space``, or None without it."""
    if not args.free_space:
        given = [
            name
            for name, value in (
                ("--no-return-depth", args.no_return_depth),
                ("--slice-height", args.slice_height),
            )
            if value is not None
        ]
        if given:
            raise CommandError(
                f"{' and '.join(given)} only apply to the free space: add --free-space."
            )
        return None
    if args.slice_height is not None and not np.isfinite(args.slice_height):
        raise CommandError(f"--slice-height must be a finite height; got {args.slice_height}.")
    return {} if args.no_return_depth is None else {"no_return_depth": args.no_return_depth}


def free_space_height(gmap, poses):
    """The median height of the map's free space, each component weighted by its mass:
    the slice where the camera saw through the most (the median camera height when
    the map has no free space)."""
    if not gmap.n_free_components_:
        return float(np.median(poses[:, 2, 3]))
    order = np.argsort(gmap.free_means_[:, 2], kind="stable")
    cumulative = np.cumsum(gmap.free_masses_[order])
    return float(gmap.free_means_[order[np.searchsorted(cumulative, cumulative[-1] / 2)], 2])


def draw_picture(gmap, poses, z=None):
    """The PNG bytes of the map from above, and beside it its occupancy at height ``z``
    (None: the map alone), over the same x-y extent."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from ..plotting import OCCUPANCY_COLOURS, plot_map_from_above, plot_occupancy_slice

    if z is None:
        fig = plot_map_from_above(gmap, poses)
    else:
        fig, (above, across) = plt.subplots(1, 2, figsize=(14, 6), layout="constrained")
        plot_map_from_above(gmap, poses, ax=above)
        lower = np.array([above.get_xlim()[0], above.get_ylim()[0]])
        upper = np.array([above.get_xlim()[1], above.get_ylim()[1]])
        # about 300 cells across, so a building's slice costs what a room's does
        resolution = max(float(np.max(upper - lower)) / 300, 0.01)
        plot_occupancy_slice(gmap, z, lower, upper, resolution, ax=across)
        t = poses[:, :3, 3]
        (path,) = across.plot(t[:, 0], t[:, 1], "r.-", lw=1, ms=3, label="camera path")
        names = ("unknown", "free", "occupied")
        kinds = [Patch(fc=c, ec="k", lw=0.5, label=n) for c, n in zip(OCCUPANCY_COLOURS, names)]
        across.legend(handles=[*kinds, path], loc="upper right", fontsize="small")
        across.set_title(f"occupancy at z = {z:.2f} m ({resolution * 100:.2g} cm cells)")
        across.set_xlim(above.get_xlim())
        across.set_ylim(above.get_ylim())
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=110)
    plt.close(fig)
    return buffer.getvalue()
