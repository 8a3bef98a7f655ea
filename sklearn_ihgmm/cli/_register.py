"""``ihgmm register``: the rigid pose between two mixture files."""

import sys

from ._common import EXIT_OK, read_model, write_atomic


def add_parser(sub):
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


def format_pose(pose):
    return "\n".join("  " + " ".join(f"{v:12.8f}" for v in row) for row in pose)


def run_register(args):
    import warnings

    from ..registration import RegistrationWarning, register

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
