"""Atomic file writes: a reader sees the old file or the new one, never half of one.

:func:`write_atomic` writes to a temporary name of its own beside the target, syncs
it to disk, then renames it over the target (``os.replace``, atomic on POSIX and
Windows). A process killed meanwhile leaves only its temporary file, which
:func:`remove_stale_temps` deletes on the next run once its process is gone.
"""

import os
import re
import secrets
from pathlib import Path

__all__ = ["WriteError", "remove_stale_temps", "write_atomic"]


class WriteError(OSError):
    """The output cannot be written there; the message says which file and why."""


def write_atomic(path, data):
    """Write bytes to a temporary name beside ``path``, then rename: never half a file."""
    path = Path(path)
    if not path.name or path.is_dir():
        raise WriteError(f"{str(path) or repr('')}: the output must be a file name, not a folder.")
    if path.parent and not path.parent.is_dir():
        raise WriteError(f"{path.parent}: no such folder for the output.")
    # a name of its own (process id + random), so that processes writing the same output
    # at once never write into each other's temporary file: the last rename wins whole
    tmp = path.with_name(f".{path.name}.{os.getpid()}-{secrets.token_hex(4)}.tmp")
    try:
        with open(tmp, "xb") as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())  # the bytes are on disk before the name points at them
        os.replace(tmp, path)
    except OSError as exc:
        tmp.unlink(missing_ok=True)
        raise WriteError(f"{path}: cannot write ({exc.strerror or exc}).") from exc
    except BaseException:  # KeyboardInterrupt, ...: no temporary file left behind
        tmp.unlink(missing_ok=True)
        raise


_TEMP_NAME = re.compile(r"^\.(?P<name>.+)\.(?P<pid>\d+)-[0-9a-f]{8}\.tmp$")


def _process_alive(pid):
    if os.name != "posix":
        return True  # no safe probe here: keep the file
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except OSError:  # PermissionError: someone else's live process
        return True
    return True


def remove_stale_temps(folder, names):
    """Delete temporary files of :func:`write_atomic` for ``names`` left by dead processes.

    A run killed (SIGKILL, power cut) while writing leaves ``.NAME.PID-XXXXXXXX.tmp``;
    files of processes still running (another ``ihgmm`` writing there now) are kept.
    """
    try:
        entries = list(Path(folder).iterdir())
    except OSError:
        return
    for entry in entries:
        match = _TEMP_NAME.match(entry.name)
        if match and match["name"] in names and not _process_alive(int(match["pid"])):
            try:
                entry.unlink()
            except OSError:
                pass  # gone already, or not ours to delete
