"""``ihgmm warmup``: compile the kernels ahead of time."""

from ._common import EXIT_OK, n_jobs


def add_parser(sub):
    warm = sub.add_parser(
        "warmup",
        help="compile the kernels ahead of time (e.g. in a Dockerfile)",
        description="Compile every numba kernel the commands use and cache it on disk, so "
        "that the first real run starts at full speed (the first run after an "
        "install otherwise compiles them, one at a time). The kernels are compiled in "
        "parallel processes, one per core.",
    )
    warm.add_argument(
        "--jobs", type=n_jobs, default=-1, help="processes that compile at once (-1: all cores)"
    )
    warm.set_defaults(run=run_warmup)


def run_warmup(args):
    from ..warmup import cache_dir, warmup

    seconds = warmup(n_jobs=args.jobs)
    print(
        f"kernels ready in {seconds:.1f} s (cached in {cache_dir()}); later runs start "
        "without compiling"
    )
    return EXIT_OK
