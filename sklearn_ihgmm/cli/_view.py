"""``ihgmm view``: mixture and map files, or a folder's map, in a 3-D viewer in the browser."""

from pathlib import Path

import numpy as np

from ._common import (
    EXIT_OK,
    CommandError,
    add_camera_arguments,
    add_depth_arguments,
    depth_options,
    is_bag,
    positive_float,
    positive_int,
    read_model,
    write_page,
)


def add_parser(sub):
    view = sub.add_parser(
        "view",
        help="mixture or map files, or a folder's map, in a 3-D viewer (browser)",
        description="Start a 3-D viewer of mixture or map files (several: one colour each) "
        "on localhost and print its URL (Ctrl-C stops it), or write it as one "
        "self-contained HTML page with --html. A TUM-style folder or ROS bag is first "
        "made into its map (as ihgmm map), drawn with its camera path and last frame. "
        'Needs the viewer extra: pip install "sklearn-ihgmm[viewer]".',
    )
    view.add_argument("inputs", nargs="+", metavar="FILE", help="mixture/map files, or one folder")
    view.add_argument("--html", metavar="PAGE", default=None, help="write the page, do not serve")
    view.add_argument("--host", default="127.0.0.1", help="interface (default localhost only)")
    view.add_argument("--port", type=int, default=0, help="port (default 0: any free port)")
    view.add_argument("--style", choices=["splats", "ellipsoids"], default="splats")
    view.add_argument(
        "--color", choices=["height", "weight", "component", "map"], default=None,
        help="colour the Gaussians by (default height; map for several files)",
    )  # fmt: skip
    view.add_argument("--n-sigma", type=positive_float, default=2.0, help="ellipsoid size")
    view.add_argument(
        "--max-components", type=positive_int, default=1_000,
        help="draw at most this many Gaussians (default 1000, fluid in software "
        "WebGL; more for a machine with a GPU)",
    )  # fmt: skip
    view.add_argument(
        "--level-of-detail", choices=["merge", "heaviest"], default="merge",
        help="above --max-components: neighbours merged (default) or only the heaviest drawn",
    )  # fmt: skip
    view.add_argument("--frames", type=positive_int, default=None, help="a folder's first N frames")
    view.add_argument("--topic", metavar="NAME", help="the depth image topic of a ROS bag")
    add_camera_arguments(view)
    add_depth_arguments(view)
    view.set_defaults(run=run_view)


def _scene(args):
    """What to draw: (objects, keyword arguments of the viewer)."""
    folders = [p for p in args.inputs if Path(p).is_dir() or is_bag(p)]
    if not folders:
        return [read_model(p, free_space_map=True) for p in args.inputs], {}
    if len(args.inputs) > 1:
        raise CommandError(
            f"{folders[0]}: a folder or bag is viewed alone (its map); "
            "give mixture files, or one folder."
        )
    from ._map import fuse_frames, posed_frames

    args.input = folders[0]
    frames, camera, _ = posed_frames(args)
    gmap, _ = fuse_frames(frames, camera, depth_options(args))
    poses = np.array([f.pose for f in frames])
    return [gmap], dict(poses=poses, depth=frames[-1].depth, intrinsics=camera)


def run_view(args):
    objects, extra = _scene(args)
    obj = objects[0] if len(objects) == 1 else objects
    options = dict(
        style=args.style,
        color=args.color,
        n_sigma=args.n_sigma,
        max_components=args.max_components,
        level_of_detail=args.level_of_detail,
        **extra,
    )
    if args.html:
        write_page(args.html, obj, **options)
        return EXIT_OK
    from ..viewer import show

    try:
        viewer = show(obj, host=args.host, port=args.port, **options)
    except ImportError as exc:
        raise CommandError(str(exc)) from exc
    except (OSError, ValueError) as exc:  # a port in use, a bad --port
        raise CommandError(f"cannot start the viewer: {exc}") from exc
    print(f"viewer at {viewer.url} (Ctrl-C stops it)", flush=True)
    viewer.wait()
    return EXIT_OK
