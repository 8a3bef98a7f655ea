"""``ihgmm render``: a mixture file back to a 16-bit depth PNG."""

from pathlib import Path

import numpy as np

from ._common import (
    EXIT_OK,
    CommandError,
    add_camera_arguments,
    camera_from_args,
    positive_float,
    positive_int,
    read_model,
    write_atomic,
)


def add_parser(sub):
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


def run_render(args):
    from PIL import Image

    from ..render import render_depth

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
        from ..render import depth_preview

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
