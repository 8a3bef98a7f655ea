"""Map versions and deltas: a receiver's copy follows the sender's map bit for bit."""

import copy
import struct
import zlib

import numpy as np
import pytest

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm.fusion import GaussianMixtureMap
from sklearn_ihgmm.maps import _delta_apply

from .test_fusion import wall_points


def frames(rng, n=4):
    """Fitted frames of walls that overlap from frame to frame."""
    return [
        IHGaussianMixture().fit(
            np.vstack(
                [
                    wall_points(rng, (0.4 * i, 0, 2), n=300),
                    wall_points(rng, (0.4 * i, 1.2, 2.5), n=300),
                ]
            )
        )
        for i in range(n)
    ]


def same_state(a, b):
    for name in ("_ids", "_masses", "_means", "_covs", "_changed"):
        x, y = getattr(a, name), getattr(b, name)
        assert x.dtype == y.dtype and x.tobytes() == y.tobytes(), name
    assert (a._version, a._n_frames, a._n_merged, a._frame_mass_total) == (
        b._version,
        b._n_frames,
        b._n_merged,
        b._frame_mass_total,
    )


@pytest.fixture
def sender_and_deltas(rng):
    sender, deltas = GaussianMixtureMap(merge="nearest"), []
    for frame in frames(rng):
        since = sender.version_ if hasattr(sender, "_version") else 0
        deltas.append(sender.add(frame).delta(since))
    return sender, deltas


def test_deltas_reproduce_the_map_bit_for_bit(sender_and_deltas):
    sender, deltas = sender_and_deltas
    assert sender.version_ == len(deltas) == 4
    receiver = GaussianMixtureMap(merge="nearest")
    for blob in deltas:
        receiver.apply_delta(blob)
    same_state(receiver, sender)
    assert receiver.to_bytes() == sender.to_bytes()
    # one delta from the empty map, and one spanning two versions, give the same map
    same_state(GaussianMixtureMap().apply_delta(sender.delta(0)), sender)
    two = GaussianMixtureMap().apply_delta(deltas[0]).apply_delta(deltas[1])
    same_state(two.apply_delta(sender.delta(2)), sender)
    # a delta holds the changed components only: 64 header bytes + 84 a component
    changed = int(np.sum(sender._changed > 3))
    assert len(deltas[-1]) == 64 + 84 * changed <= len(sender.delta(0))
    # in the wire format's version-2 container, as a record of kind "delta"
    from sklearn_ihgmm._wire import read_header

    header = read_header(deltas[-1])
    assert (header.version, header.kind, header.n_components) == (2, "delta", changed)
    # and the receiver can relay: its own delta from version 2 is the sender's
    assert two.delta(2) == sender.delta(2)


def refused(receiver, blob, match):
    before = copy.deepcopy(receiver)
    with pytest.raises(ValueError, match=match):
        receiver.apply_delta(blob)
    same_state(receiver, before)


def test_bad_deltas_are_refused_and_leave_the_map_unchanged(sender_and_deltas, rng):
    sender, deltas = sender_and_deltas
    receiver = GaussianMixtureMap().apply_delta(deltas[0]).apply_delta(deltas[1])
    blob = deltas[2]
    flipped = bytearray(blob)
    flipped[60] ^= 0x01
    refused(receiver, bytes(flipped), "CRC-32 mismatch")
    refused(receiver, blob[:-3], "does not match its header \\(truncated\\)")
    refused(receiver, blob[:20], "Truncated GMM blob")
    refused(receiver, blob + b"\0", "trailing bytes")
    refused(receiver, b"IHGD" + blob[4:], "Not a GMM blob: magic")
    refused(receiver, blob[:4] + b"\x03" + blob[5:], "version 3 is newer than this reader")
    refused(receiver, sender.to_bytes(), "holds a mixture record, not a delta record")
    refused(
        receiver,
        deltas[1],
        "out of order: .*version 1, this map is at version 2 \\(it was applied already",
    )  # replayed
    refused(receiver, deltas[3], "out of order: .*version 3, .*an earlier delta is missing")
    # another robot's map at the same version: the base digest differs
    other = GaussianMixtureMap(merge="nearest")
    for frame in frames(np.random.default_rng(7), 3):
        other.add(frame)
    refused(receiver, other.delta(2), "for another map")
    # a well-formed delta whose records do not reproduce the declared state
    forged = bytearray(blob)  # the new digest is at 12 in the body, after 24 header bytes
    struct.pack_into("<I", forged, 36, (struct.unpack_from("<I", forged, 36)[0] + 1) % 2**32)
    crc = zlib.crc32(bytes(forged[24:]), zlib.crc32(bytes(forged[:20])))
    struct.pack_into("<I", forged, 20, crc)
    refused(receiver, bytes(forged), "does not reproduce the sender's map")
    receiver.apply_delta(blob).apply_delta(deltas[3])
    same_state(receiver, sender)


def test_delta_arguments(sender_and_deltas):
    sender, _ = sender_and_deltas
    for bad in (-1, 5, 1.0, True):
        with pytest.raises(ValueError, match="since must be a version between 0 and"):
            sender.delta(bad)
    with pytest.raises(ValueError, match="nothing changed"):
        sender.delta(4)
    with pytest.raises(TypeError, match="bytes-like"):
        sender.apply_delta("not bytes")


def test_a_delta_applies_in_place_as_the_whole_state_rebuilt(sender_and_deltas, monkeypatch):
    """A delta that removes nothing and adds ids after the map's is applied in the
    time of its size (rows written, digest patched); the result is the map rebuilt
    from the whole state, its index and its digests, also after the next add."""
    sender, deltas = sender_and_deltas
    calls = []
    in_place = _delta_apply.in_place

    def spy(gmap, f):
        calls.append(in_place(gmap, f))
        return calls[-1]

    monkeypatch.setattr(_delta_apply, "in_place", spy)
    fast = GaussianMixtureMap(merge="nearest").apply_delta(deltas[0])
    fast.components_in_box(np.full(3, -9.0), np.full(3, 9.0))  # the index, kept up to date
    for blob in deltas[1:]:
        fast.apply_delta(blob)
    assert calls == [False, True, True, True]  # the first one starts an empty map
    monkeypatch.setattr(_delta_apply, "in_place", lambda gmap, f: False)
    whole = GaussianMixtureMap(merge="nearest")
    for blob in deltas:
        whole.apply_delta(blob)
    for gmap in (fast, whole):
        same_state(gmap, sender)
        assert gmap._digests == sender._digests
        assert gmap._digest_state.crcs == sender._digest_state.crcs
        np.testing.assert_array_equal(gmap._kinds, sender._kinds)
        assert gmap._n_free == sender._n_free and gmap._next_id == sender._next_id
    lower, upper = sender.means_.min(axis=0), sender.means_.mean(axis=0)
    np.testing.assert_array_equal(
        fast.components_in_box(lower, upper), sender.components_in_box(lower, upper)
    )
    frame = frames(np.random.default_rng(3), 1)[0]
    for gmap in (fast, whole, sender):
        gmap.add(frame)
    assert fast._digests == whole._digests == sender._digests
    same_state(fast, sender)
