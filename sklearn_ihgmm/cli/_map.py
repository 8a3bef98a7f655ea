"""``ihgmm map``: a folder or bag to one global map, with a picture."""

import time
from pathlib import Path

import numpy as np

from ._common import (
    EXIT_OK,
    CommandError,
    add_camera_arguments,
    add_depth_arguments,
    camera_from_args,
    camera_of,
    depth_options,
    hellinger_threshold,
    is_bag,
    positive_int,
    read_frames,
    write_atomic,
)
from ._compile import compile_if_cold
from ._track import track_poses


def add_parser(sub):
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


def run_map(args):
    from .._estimator import IHGaussianMixture
    from ..depth import DepthMapTransformer, voxel_filter
    from ..io import DepthFrame
    from ..maps import GaussianMixtureMap
    from ..metrics import reconstruction_accuracy
    from ..sequence import progress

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
        from ..plotting import plot_map_from_above

        fig = plot_map_from_above(gmap, np.array([f.pose for f in frames]))
        buffer = io.BytesIO()
        fig.savefig(buffer, format="png", dpi=110)
        import matplotlib.pyplot as plt

        plt.close(fig)
        write_atomic(picture, buffer.getvalue())
        print(f"picture of the map from above: {picture}")
    return EXIT_OK
