"""``ihgmm fuse``: a folder or bag with poses to one global mixture."""

from ._common import (
    EXIT_OK,
    CommandError,
    add_camera_arguments,
    add_depth_arguments,
    depth_options,
    hellinger_threshold,
    positive_int,
    read_input,
    write_atomic,
)
from ._compile import compile_if_cold


def add_parser(sub):
    fuse = sub.add_parser(
        "fuse",
        help="an RGB-D folder with poses to one global mixture",
        description="Compress every frame of an RGB-D folder with ground-truth poses and "
        "fuse them into one world-frame mixture, merging components that "
        "describe the same surface.",
    )
    fuse.add_argument(
        "input",
        help="an RGB-D folder with poses (groundtruth.txt, frame-*.pose.txt, "
        "trajectory.log...), or a ROS bag with /tf",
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


def run_fuse(args):
    from ..maps import GaussianMixtureMap
    from ..sequence import progress

    depth_kw = depth_options(args)
    frames, camera, read = read_input(args, max_frames=args.frames)
    if any(f.pose is None for f in frames):
        raise CommandError(
            f"{args.input}: fusing needs a pose for every frame (a folder's pose files, "
            "e.g. groundtruth.txt, frame-*.pose.txt or trajectory.log; /tf in a ROS bag)."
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
    if read:
        print(read)
    return EXIT_OK
