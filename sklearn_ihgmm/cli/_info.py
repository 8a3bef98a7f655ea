"""``ihgmm info``: describe a mixture file, or list a ROS bag's topics."""

from pathlib import Path

import numpy as np

from ._common import EXIT_OK, CommandError, is_bag, read_model


def add_parser(sub):
    info = sub.add_parser(
        "info",
        help="describe a mixture file (or list a ROS bag's topics)",
        description="Print the size, format, components (and a map's free-space "
        "components), extent and stored camera of a mixture file, or the image topics "
        "of a ROS bag.",
    )
    info.add_argument("model", help="a file written by ihgmm compress or ihgmm fuse, or a ROS bag")
    info.set_defaults(run=run_info)


def run_info_bag(path):
    from ..io import rosbag_topics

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
    if header.free is not None:  # a map's record (ihgmm map --free-space)
        print(
            f"free space  {int(header.free.sum())} components (a map's record: "
            "GaussianMixtureMap.from_bytes reads them, ihgmm view draws the occupancy)"
        )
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
