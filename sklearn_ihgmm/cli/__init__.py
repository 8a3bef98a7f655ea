"""The ``ihgmm`` command (also ``python -m sklearn_ihgmm``).

Exit codes: 0 success, 1 a file or its data could not be used (the message
says which and why), 2 wrong command-line usage, 3 done but ``--skip-bad`` skipped
frames (each named on stderr with its reason), 130 interrupted (Ctrl-C, SIGINT;
``ihgmm compress`` keeps the frames finished so far, see ``--resume``). Errors are one line on
stderr (``ihgmm: error: ...``), never a traceback; output files are written
to a temporary name and renamed, so a failure never leaves half a file.

Layout: one module per command (``_demo``, ``_compress``, ``_info``, ``_render``,
``_mesh``, ``_fuse``, ``_register``, ``_track``, ``_map``, ``_warmup``), each with
``add_parser(sub)`` and its ``run`` function; ``_parser.COMMANDS`` lists them in the
order of ``ihgmm --help``. What several commands share (exit codes, option types and
groups, cameras, frames, files) is in ``_common``; first-run compilation in
``_compile``. A new command is a new module with an ``add_parser``, added to
``COMMANDS``; a new shared option goes in ``_common``.
"""

import sys
import warnings

from ._common import (
    EXIT_DATA,
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_SKIPPED,
    EXIT_USAGE,
    CommandError,
    write_atomic,
)
from ._compile import _announce_compilation
from ._demo import compress_frame, fit_demo_frame
from ._parser import COMMANDS, build_parser

__all__ = [
    "COMMANDS",
    "EXIT_DATA",
    "EXIT_INTERRUPTED",
    "EXIT_OK",
    "EXIT_SKIPPED",
    "EXIT_USAGE",
    "CommandError",
    "build_parser",
    "compress_frame",
    "console_main",
    "fit_demo_frame",
    "main",
    "write_atomic",
]


def _one_line_warning(message, category, filename, lineno, line=None):
    """Python warnings as ``ihgmm: warning: ...`` (no source file, no code line)."""
    return "ihgmm: warning: " + " ".join(str(message).split()) + "\n"


def main(argv=None):
    """Entry point of the ``ihgmm`` console script."""
    args = build_parser().parse_args(argv)
    # formatwarning, not showwarning: warnings that are recorded (pytest.warns,
    # catch_warnings(record=True)) are still recorded, only their display changes
    formatwarning, warnings.formatwarning = warnings.formatwarning, _one_line_warning
    listener = _announce_compilation()
    try:
        args.compile_listener = listener  # for compile_if_cold's notice
        with warnings.catch_warnings():  # the filters a command sets end with it
            return _run(args)
    finally:
        warnings.formatwarning = formatwarning
        if listener is not None:
            from .._compat import numba_event_module

            numba_event_module().unregister("numba:compile", listener)


def console_main():
    """The ``ihgmm`` console script (and ``python -m sklearn_ihgmm``): :func:`main`, then
    a quick exit.

    Once a command is done, the interpreter's teardown would free numba's and LLVM's
    objects one by one, about half a second in which nothing is left to do. So, when no
    other thread runs, the exit handlers run (they stop worker pools and remove temporary
    files), the output is flushed and the process ends at once, with main's exit status.
    Every file the commands write is complete and closed before ``main`` returns.
    """
    import atexit
    import os
    import threading

    try:
        code = main()
    except SystemExit as exc:  # argparse: --help, or a usage error already printed
        if not (exc.code is None or isinstance(exc.code, int)):
            raise
        code = exc.code or 0
    run_exit_handlers = getattr(atexit, "_run_exitfuncs", None)  # CPython's own
    if run_exit_handlers is None or threading.active_count() > 1:
        return code
    run_exit_handlers()
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):  # a closed pipe: nothing more can be said
            pass
    os._exit(code or 0)


def _run(args):
    try:
        return args.run(args)
    except CommandError as exc:
        print(f"ihgmm: error: {exc}", file=sys.stderr)
        return EXIT_DATA
    except KeyboardInterrupt:
        print("ihgmm: interrupted.", file=sys.stderr)
        return EXIT_INTERRUPTED
    except (ValueError, OSError, MemoryError) as exc:  # a safety net: never a traceback
        print(f"ihgmm: error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_DATA
