"""Random, mutated and crafted bytes for the wire format, and round trips.

Every case either returns a valid result (finite, weights summing to one,
positive-definite covariances, documented shapes) or raises the documented error
with a message naming the problem -- never a raw numba, IndexError,
ZeroDivisionError or LinAlgError, and never NaN reaching the user (issue #7).

A bounded number of examples runs in the suite; for a soak, set ``IHGMM_SOAK_EXAMPLES``
(e.g. 20000) and run ``python -m pytest tests/test_wire_inputs.py``.
"""

import struct

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from sklearn_ihgmm import _wire  # noqa: E402

from .model_strategies import (  # noqa: E402
    PRECISIONS,
    SETTINGS,
    decodes_or_value_error,
    from_params,
    mixtures,
    recrc,
    valid_blobs,
)


@SETTINGS
@given(st.binary(max_size=200))
def test_random_bytes_decode_or_raise_value_error(data):
    decodes_or_value_error(data)
    decodes_or_value_error(b"IHGM\x01" + data)
    decodes_or_value_error(
        recrc(b"IHGM\x01\x02\x03\x00\x01\x00\x00\x00" + bytes(4) + data[:40].ljust(40, b"\0"))
    )


@SETTINGS
@given(valid_blobs(), st.data())
def test_mutated_blobs_decode_or_raise_value_error(blob, data):
    assert decodes_or_value_error(blob)
    mutated = bytearray(blob)
    kind = data.draw(st.sampled_from(["flip", "byte", "truncate", "extend", "header", "value"]))
    if kind == "flip":
        for _ in range(data.draw(st.integers(1, 4))):
            i = data.draw(st.integers(0, len(mutated) * 8 - 1))
            mutated[i // 8] ^= 1 << (i % 8)
    elif kind == "byte":
        mutated[data.draw(st.integers(0, len(mutated) - 1))] = data.draw(st.integers(0, 255))
    elif kind == "truncate":
        mutated = mutated[: data.draw(st.integers(0, len(mutated) - 1))]
    elif kind == "extend":
        mutated += data.draw(st.binary(min_size=1, max_size=40))
    elif kind == "header":  # any header field, then the payload resized to match
        field = data.draw(st.sampled_from([4, 5, 6, 7, 8]))
        if field == 8:
            mutated[8:12] = struct.pack("<I", data.draw(st.integers(0, 2**32 - 1)))
        else:
            mutated[field] = data.draw(st.integers(0, 255))
        if data.draw(st.booleans()):
            code, d, k = mutated[5], mutated[6], struct.unpack("<I", mutated[8:12])[0]
            if code in (1, 2, 3) and d and 0 < k < 64:
                size = {1: 2, 2: 4, 3: 8}[code] * k * (1 + d + d * (d + 1) // 2)
                body = bytes(mutated[16:])
                mutated = mutated[:16] + (body * (size // max(len(body), 1) + 1))[:size]
    elif kind == "value":  # one stored value set to something special
        code, d = blob[5], blob[6]
        dtype = _wire._DTYPES[code]
        values = np.frombuffer(bytes(mutated[16:]), dtype=dtype).copy()
        special = data.draw(
            st.sampled_from(
                [np.nan, np.inf, -np.inf, 0.0, -0.0, -1.0, 1e-45, 5e-324, 6e4, 1e38, 1e300, -1e300]
            )
        )
        with np.errstate(all="ignore"):
            values[data.draw(st.integers(0, values.size - 1))] = special
        mutated = mutated[:16] + values.tobytes()
    if data.draw(st.booleans()) and len(mutated) >= 16:
        mutated = recrc(mutated)  # get past the CRC to the checks of the body
    decodes_or_value_error(bytes(mutated))


@SETTINGS
@given(st.sampled_from([1, 2, 3]), st.integers(1, 6), st.integers(1, 3), st.data())
def test_crafted_bodies_with_valid_crc_decode_or_raise_value_error(code, d, k, data):
    size = k * (1 + d + d * (d + 1) // 2) * {1: 2, 2: 4, 3: 8}[code]
    body = data.draw(st.binary(min_size=size, max_size=size))
    head = struct.pack("<4sBBBBI", b"IHGM", 1, code, d, 0, k)
    decodes_or_value_error(recrc(head + bytes(4) + body))


@SETTINGS
@given(mixtures(d=3), st.sampled_from(PRECISIONS + ["float8", "", None, ["float32"], 32]))
def test_to_bytes_round_trips_or_raises_value_error(mix, precision):
    gmm = from_params(*mix)
    try:
        blob = gmm.to_bytes(precision)
    except ValueError as exc:
        assert (
            "precision must be one of" in str(exc)
            or "exceeds the range" in str(exc)
            or "too ill-conditioned" in str(exc)
        )
        return
    assert len(blob) == _wire.nbytes(gmm.n_components_, 3, precision)
    assert decodes_or_value_error(blob)


def test_precision_of_the_wrong_type_is_a_value_error():
    gmm = from_params([1.0], [[0.0, 0.0, 1.0]], [np.eye(3)])
    with pytest.raises(ValueError, match="precision must be one of"):
        gmm.to_bytes(["float32"])  # was TypeError: unhashable type: 'list'
