"""The ``ihgmm`` parser, built from the command modules."""

import argparse

from . import (
    _compress,
    _demo,
    _fuse,
    _info,
    _map,
    _mesh,
    _register,
    _render,
    _track,
    _view,
    _warmup,
)

#: The command modules, in the order ``ihgmm --help`` lists their commands. Each has
#: ``add_parser(sub)``, which adds its subparser (options, help, and ``run``, the
#: function that does the command and returns the exit status). A new command is a
#: new module of this package with an ``add_parser``, named here.
COMMANDS = (
    _demo, _compress, _info, _render, _mesh, _fuse, _register, _track, _map, _view, _warmup,
)  # fmt: skip


def build_parser():
    parser = argparse.ArgumentParser(
        prog="ihgmm",
        description="Compress depth maps into Gaussian mixture models (IH-GMM).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser
