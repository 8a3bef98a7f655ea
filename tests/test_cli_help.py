"""Every command's ``--help`` and options, against the record in ``data/cli_help.json``.

The record was taken from the command line as it stood before it was split into the
``sklearn_ihgmm.cli`` package (one module per command), so that the split changed no
option, default, help text or message. Regenerate it only when a command changes on
purpose: ``python tests/test_cli_help.py``.
"""

import json
import os
import sys
from pathlib import Path

import pytest

RECORD = Path(__file__).resolve().parent / "data" / "cli_help.json"
COLUMNS = "100"  # argparse wraps help to the terminal's width


def _subparsers(parser):
    import argparse

    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices
    return {}


def _action(action):
    kind = getattr(action.type, "__name__", None) if action.type is not None else None
    return {
        "class": type(action).__name__,
        "option_strings": list(action.option_strings),
        "dest": action.dest,
        "nargs": action.nargs,
        "const": repr(action.const),
        "default": repr(action.default),
        "type": kind,
        "choices": None if action.choices is None else sorted(map(str, action.choices)),
        "required": action.required,
        "help": action.help,
        "metavar": action.metavar,
    }


def describe():
    """The top-level parser and each command's: help text, options, defaults."""
    from sklearn_ihgmm import cli

    os.environ["COLUMNS"] = COLUMNS
    parser = cli.build_parser()
    parsers = {"": parser, **_subparsers(parser)}
    commands = {}
    for name, p in parsers.items():
        commands[name] = {
            "help": p.format_help(),
            "description": p.description,
            "actions": [_action(a) for a in p._actions if name or a.dest != "command"],
            "run": getattr(p._defaults.get("run"), "__name__", None),
        }
    exits = {k: getattr(cli, k) for k in sorted(dir(cli)) if k.startswith("EXIT_")}
    return {"python": list(sys.version_info[:2]), "exit_codes": exits, "commands": commands}


@pytest.fixture(scope="module")
def record_and_now():
    old = os.environ.get("COLUMNS")
    try:
        now = describe()
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old
    return json.loads(RECORD.read_text(encoding="utf-8")), now


def test_same_commands_options_and_exit_codes(record_and_now):
    record, now = record_and_now
    assert sorted(now["commands"]) == sorted(record["commands"])
    assert now["exit_codes"] == record["exit_codes"]
    for name, before in record["commands"].items():
        after = now["commands"][name]
        assert after["actions"] == before["actions"], name
        assert after["description"] == before["description"], name
        assert after["run"] == before["run"], name


def test_same_help_text(record_and_now):
    record, now = record_and_now
    if now["python"] != record["python"]:  # argparse's layout differs between versions
        pytest.skip(f"help texts recorded with Python {record['python']}")
    for name, before in record["commands"].items():
        assert now["commands"][name]["help"] == before["help"], name or "ihgmm"


if __name__ == "__main__":
    RECORD.write_text(json.dumps(describe(), indent=1, sort_keys=True) + "\n", encoding="utf-8")
    print(f"wrote {RECORD}")
