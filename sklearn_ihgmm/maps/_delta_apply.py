"""Applying a decoded delta (:func:`sklearn_ihgmm.maps._delta.decode`) to a map.

The work of :meth:`GaussianMixtureMap.apply_delta
<sklearn_ihgmm.maps.GaussianMixtureMap.apply_delta>` once the delta's base version,
digest and dimension are checked: a delta that removes nothing and whose new ids come
after the map's (every delta of ``add``) is applied in the time of its size
(:func:`in_place`); any other, or one whose checks may refuse it, rebuilds the whole
state through :func:`sklearn_ihgmm.maps._delta.apply` (:func:`whole`), which refuses
it with its message, the map unchanged.
"""

import copy

import numpy as np

from . import _delta
from ._digest import StateDigest
from ._rows import FREE, OCCUPIED, ROWS


def apply(gmap, f):
    """Apply the checked delta ``f`` to ``gmap``, or refuse it, the map unchanged."""
    if not in_place(gmap, f):
        whole(gmap, f)
    gmap._next_id = max(gmap._next_id, int(gmap._ids[-1]) + 1)
    gmap._version = f["new_version"]
    gmap._n_frames, gmap._n_merged = f["n_frames"], f["n_merged"]
    gmap._frame_mass_total = f["mass_total"]
    gmap._digests[gmap._version] = gmap._digest()
    gmap._model = gmap._surface = None


def in_place(gmap, f):
    """Apply a decoded delta in time of its size: it removes nothing and its new
    ids come after the map's (so its new rows append, in order). Its rows are
    written, the digest patched (:class:`StateDigest`, the full hash's bits) and
    compared; True once committed. False, the map unchanged, for any other delta
    or any that the checks of :func:`whole` may refuse: that one then
    applies it or refuses it with its message, as for every delta before."""
    n = gmap._masses.shape[0] if hasattr(gmap, "_masses") else 0
    if not n or f["removed"].shape[0]:
        return False
    ids = f["ids"]
    pos = np.searchsorted(gmap._ids, ids)
    known = (pos < n) & (gmap._ids[np.minimum(pos, n - 1)] == ids)
    rows, fresh = pos[known], np.flatnonzero(~known)
    if fresh.shape[0] and ids[fresh].min() <= gmap._ids[-1]:
        return False
    if np.any((gmap._kinds[rows] == FREE) != f["free"][known]):
        return False
    fresh = fresh[np.argsort(ids[fresh], kind="stable")]
    saved = (gmap._masses[rows], gmap._means[rows], gmap._covs[rows])
    digest = copy.deepcopy(gmap._digest_state)
    gmap._masses[rows] = f["masses"][known]
    gmap._means[rows] = f["means"][known]
    gmap._covs[rows] = f["covariances"][known]
    gmap._append_rows(
        f["masses"][fresh],
        f["means"][fresh],
        f["covariances"][fresh],
        ids[fresh],
        np.full(fresh.shape[0], f["new_version"]),
        np.where(f["free"][fresh], FREE, OCCUPIED).astype(np.uint8),
    )
    digest.update(rows, saved, gmap._ids, *gmap._state())
    if digest.value(f["n_frames"], f["n_merged"], f["mass_total"]) != f["new_digest"]:
        gmap._masses[rows], gmap._means[rows], gmap._covs[rows] = saved
        for name in ROWS:
            setattr(gmap, name, gmap._buffers[name][:n])
        return False
    gmap._changed[rows] = f["new_version"]
    gmap._n_free += int(np.count_nonzero(f["free"][fresh]))
    gmap._digest_state = digest
    if gmap._index is not None:
        gmap._index.move(gmap._means, gmap._covs, rows)
        gmap._index.extend(gmap._means, gmap._covs, gmap._masses.shape[0])
    return True


def whole(gmap, f):
    """Apply a decoded delta by rebuilding the state (removals, any ids), or
    refuse it, the map unchanged."""
    d = f["d"]
    state = (
        (gmap._ids, gmap._masses, gmap._means, gmap._covs, gmap._changed, gmap._kinds)
        if hasattr(gmap, "_masses")
        else (
            np.zeros(0, np.int64),
            np.zeros(0),
            np.zeros((0, d)),
            np.zeros((0, d, d)),
            np.zeros(0, np.int64),
            np.zeros(0, np.uint8),
        )
    )
    ids, masses, means, covs, changed, free, _ = _delta.apply(f, *state)
    # every check passed: commit
    if not hasattr(gmap, "_masses"):
        gmap._reset_state(d)
    n_old, index = gmap._masses.shape[0], gmap._index
    kinds = np.where(free, FREE, OCCUPIED).astype(np.uint8)
    gmap._set_rows(dict(zip(ROWS, (masses, means, covs, ids, changed, kinds))))
    gmap._n_free = int(np.count_nonzero(kinds))
    gmap._digest_state = StateDigest(ids, masses, means, covs)
    gmap._index = None  # rebuilt on first use, unless the rows kept their places:
    if index is not None and not f["removed"].shape[0]:
        index.move(means, covs, np.flatnonzero(changed[:n_old] == f["new_version"]))
        index.extend(means, covs, ids.shape[0])
        gmap._index = index
    for i in f["removed"]:
        gmap._removed[int(i)] = f["new_version"]
