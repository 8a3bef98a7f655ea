"""Where numba keeps the compiled kernels of this package, and what if it cannot.

The kernels are ``@njit(cache=True)``: numba stores their machine code in a
``__pycache__`` folder next to each source file, else in a user-wide folder
(``~/.cache/numba``). When neither is writable (a package installed
read-only, as in a system site-packages or a container image, run by a user
without a writable home) numba 0.68 refuses to *import* the package
("cannot cache function ...: no locator available"). And a cache file that
is present but unreadable (a truncated write, a full disk) makes the next
call raise instead of recompiling (numba issue #10434).

:func:`configure_numba_cache` deals with both. It must run before the first
``@njit(cache=True)`` decorator of the package runs, because numba picks the
cache folder of a function when it is decorated: it is called at the very
top of ``sklearn_ihgmm/__init__.py``. It does not import numba unless numba
is imported already, except to install the corrupt-file guard (numba is
imported by the package right after anyway).
"""

import functools
import hashlib
import os
import pickle
import tempfile
import warnings

from ._compat import numba_cache_file_class, reload_numba_config

__all__ = ["configure_numba_cache"]

PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
_GUARD_FLAG = "_sklearn_ihgmm_guarded"


def _writable_dir(path):
    """Whether ``path`` can be created and written: numba's own test, which
    works for read-only file systems and for root, where ``os.access`` lies."""
    try:
        os.makedirs(path, exist_ok=True)
        tempfile.TemporaryFile(dir=path).close()
    except OSError:
        return False
    return True


def _source_dirs(package_dir):
    """The package folder and its subpackages: every folder with ``.py`` files."""
    dirs = []
    for root, subdirs, files in os.walk(package_dir):
        subdirs[:] = [d for d in subdirs if d != "__pycache__" and not d.startswith(".")]
        if any(f.endswith(".py") for f in files):
            dirs.append(root)
    return dirs


def _owned_private_dir(path):
    """Create ``path`` (mode 0o700) and check nobody else controls it.

    Cache files are unpickled into code, so a shared temp folder planted by
    another user must not be used.
    """
    if not _writable_dir(path):
        return False
    if not hasattr(os, "getuid"):  # Windows: temp folders are per user already
        return True
    try:
        st = os.stat(path)
    except OSError:
        return False
    return st.st_uid == os.getuid() and not st.st_mode & 0o022


def _candidate_cache_dirs(environ):
    """Per-user folders for the compiled kernels, best first."""
    out = []
    xdg = environ.get("XDG_CACHE_HOME")
    if xdg:
        out.append(os.path.join(xdg, "sklearn-ihgmm", "numba"))
    home = os.path.expanduser("~")
    if home != "~":
        out.append(os.path.join(home, ".cache", "sklearn-ihgmm", "numba"))
    user = str(os.getuid()) if hasattr(os, "getuid") else environ.get("USERNAME", "user")
    out.append(os.path.join(tempfile.gettempdir(), f"sklearn-ihgmm-{user}", "numba"))
    return out


def configure_numba_cache(package_dir=None, environ=None):
    """Point ``NUMBA_CACHE_DIR`` at a writable folder if the package's is not.

    Does nothing when ``NUMBA_CACHE_DIR`` is set already (the user's choice
    wins) or when every source folder of the package can hold its
    ``__pycache__``. Otherwise sets it to the first usable folder among
    ``$XDG_CACHE_HOME/sklearn-ihgmm/numba``, ``~/.cache/sklearn-ihgmm/numba``
    and ``<tempdir>/sklearn-ihgmm-<uid>/numba``, and, when numba is imported
    already, makes numba re-read its configuration. In every case it also
    makes numba treat an unreadable cache file of this package as a cache
    miss (recompile and overwrite, with a warning) instead of an error.

    Parameters
    ----------
    package_dir : str, default=None
        Folder of the package; this package's by default.
    environ : mapping, default=None
        Environment to read and update; ``os.environ`` by default.

    Returns
    -------
    cache_dir : str or None
        The folder set in ``NUMBA_CACHE_DIR``, or None when nothing was set.
    """
    package_dir = PACKAGE_DIR if package_dir is None else os.path.abspath(package_dir)
    environ = os.environ if environ is None else environ
    chosen = None
    if not environ.get("NUMBA_CACHE_DIR"):
        sources = _source_dirs(package_dir)
        if not all(_writable_dir(os.path.join(d, "__pycache__")) for d in sources):
            chosen = next(
                (d for d in _candidate_cache_dirs(environ) if _owned_private_dir(d)), None
            )
            if chosen is not None:
                environ["NUMBA_CACHE_DIR"] = chosen
                if environ is os.environ:
                    reload_numba_config()
    _guard_corrupt_cache_files(package_dir)
    return chosen


# ---------------------------------------------------------- corrupt cache files
def _is_package_cache(cache_path, package_dir):
    """Whether a numba cache folder holds kernels of the package at ``package_dir``.

    numba's locators use ``<source dir>/__pycache__`` (in tree), or
    ``<root>/<dir name>_<sha1 of dir>`` (NUMBA_CACHE_DIR and user-wide).
    """
    names = _package_cache_names(package_dir)
    cache_path = os.path.abspath(cache_path)
    return cache_path in names[0] or os.path.basename(cache_path) in names[1]


@functools.cache
def _package_cache_names(package_dir):
    dirs = _source_dirs(package_dir)
    in_tree = frozenset(os.path.join(d, "__pycache__") for d in dirs)
    hashed = frozenset(
        "_".join([os.path.basename(d), hashlib.sha1(d.encode()).hexdigest()]) for d in dirs
    )
    return in_tree, hashed


def _warn_corrupt(path, exc):
    from numba import NumbaWarning

    warnings.warn(
        f"sklearn-ihgmm: ignoring the unreadable numba cache file {path!r} "
        f"({type(exc).__name__}: {exc}); the kernel is recompiled and the file rewritten.",
        NumbaWarning,
        stacklevel=2,
    )


# what unpickling garbage or a truncated file raises
_CORRUPT = (
    EOFError,
    ValueError,
    TypeError,
    AttributeError,
    IndexError,
    KeyError,
    ImportError,
    OSError,
    pickle.UnpicklingError,
)


def _guard_corrupt_cache_files(package_dir):
    """Wrap numba's index and data loaders so this package's corrupt files are misses.

    The wrappers act only on cache folders of this package; any other numba
    user sees numba's behaviour unchanged. A missing or renamed internal (a
    future numba) leaves numba alone.
    """
    IndexDataCacheFile = numba_cache_file_class()
    if IndexDataCacheFile is None:
        return
    load_index = getattr(IndexDataCacheFile, "_load_index", None)
    load_data = getattr(IndexDataCacheFile, "_load_data", None)
    if load_index is None or load_data is None:
        return
    dirs = getattr(IndexDataCacheFile, _GUARD_FLAG, None)
    if dirs is not None:  # wrapped already (re-import, or another copy of the package)
        dirs.add(package_dir)
        return
    dirs = {package_dir}

    def ours(self):
        path = getattr(self, "_cache_path", "")
        return any(_is_package_cache(path, d) for d in dirs)

    @functools.wraps(load_index)
    def _load_index(self):
        try:
            return load_index(self)
        except _CORRUPT as exc:
            if not ours(self) or isinstance(exc, FileNotFoundError):
                raise
            _warn_corrupt(self._index_path, exc)
            try:  # the next save then writes a fresh index, without a second warning
                os.unlink(self._index_path)
            except OSError:
                pass
            return {}

    @functools.wraps(load_data)
    def _load_data(self, name):
        try:
            return load_data(self, name)
        except _CORRUPT as exc:
            if not ours(self) or isinstance(exc, FileNotFoundError):
                raise
            _warn_corrupt(self._data_path(name), exc)
            return None  # a miss: compile, then save overwrites the file

    IndexDataCacheFile._load_index = _load_index
    IndexDataCacheFile._load_data = _load_data
    setattr(IndexDataCacheFile, _GUARD_FLAG, dirs)
