"""``ihgmm mesh``: a mixture file to ellipsoid meshes (PLY, GLB, OBJ, STL)."""

from pathlib import Path

import numpy as np

from ._common import EXIT_OK, CommandError, positive_float, read_model, write_atomic


def add_parser(sub):
    mesh = sub.add_parser(
        "mesh",
        help="a mixture file to ellipsoid meshes (PLY, GLB...)",
        description="Export each component's n-sigma ellipsoid as a mesh.",
    )
    mesh.add_argument("model", help="a mixture file")
    mesh.add_argument("-o", "--output", required=True, help="output .ply, .glb, .obj or .stl")
    mesh.add_argument("--n-sigma", type=positive_float, default=3.0)
    mesh.set_defaults(run=run_mesh)


def run_mesh(args):
    from ..mesh import to_trimesh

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
