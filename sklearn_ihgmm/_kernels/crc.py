"""CRC-32 (zlib's) of a long message kept up to date as parts of it change.

The map's digest is the CRC-32 of its whole state (``_delta.state_digest``). CRC-32 is
affine over GF(2): for two messages of one length, ``crc(A) ^ crc(B)`` is the CRC with
zero initial and final values of ``A ^ B``, and a block followed by ``s`` zero bytes
has that CRC multiplied by ``x^(8 s)`` modulo the polynomial. So overwriting a block of
a message at ``s`` bytes before its end changes the CRC by
``(crc(old block) ^ crc(new block)) * x^(8 s)``, and the CRC of a concatenation
follows from the parts' CRCs (zlib's ``crc32_combine``): the digest of the state after
an ``add`` costs the bytes that changed and a few products, not the whole map.
``multmodp`` and ``x2nmodp`` are zlib's (``crc32.c``). Values are int64 holding 32
bits.
"""

import numpy as np

from ._jit import njit

_POLY = 0xEDB88320  # reflected CRC-32 polynomial


def _byte_table():
    table = np.empty(256, dtype=np.int64)
    for n in range(256):
        c = n
        for _ in range(8):
            c = (c >> 1) ^ _POLY if c & 1 else c >> 1
        table[n] = c
    return table


def _x2n_table():
    table = np.empty(32, dtype=np.int64)
    p = 1 << 30  # x^1
    table[0] = p
    for n in range(1, 32):
        p = multmodp.py_func(p, p)  # at import, without compiling the kernel
        table[n] = p
    return table


BYTE_TABLE = _byte_table()


@njit
def crc32(data, start, stop, crc):
    """zlib.crc32 of the bytes ``data[start:stop]`` (uint8), continuing ``crc``."""
    c = crc ^ 0xFFFFFFFF
    for q in range(start, stop):
        c = BYTE_TABLE[(c ^ data[q]) & 0xFF] ^ (c >> 8)
    return c ^ 0xFFFFFFFF


@njit
def multmodp(a, b):
    """a * b modulo the CRC polynomial (reflected, 32 bits)."""
    m = 1 << 31
    p = 0
    while True:
        if a & m:
            p ^= b
            if (a & (m - 1)) == 0:
                break
        m >>= 1
        b = (b >> 1) ^ _POLY if b & 1 else b >> 1
    return p


X2N_TABLE = _x2n_table()  # x^(2^n) modulo the polynomial


@njit
def x2nmodp(n, k):
    """x^(n * 2^k) modulo the polynomial."""
    p = 1 << 31  # x^0
    while n:
        if n & 1:
            p = multmodp(X2N_TABLE[k & 31], p)
        n >>= 1
        k += 1
    return p


@njit
def combine(crc1, crc2, len2):
    """The CRC of A + B from crc(A), crc(B) and len(B) (zlib's crc32_combine)."""
    return multmodp(x2nmodp(len2, 3), crc1) ^ crc2


@njit
def patch_rows(crc, old, data, rows, row_bytes):
    """The CRC of the message ``data`` (uint8, rows of ``row_bytes`` from its start)
    from its CRC ``crc`` before its rows ``rows`` held ``old`` (their bytes one
    after the other, in the order of ``rows``)."""
    total = data.shape[0]
    for r in range(rows.shape[0]):
        a = crc32(old, r * row_bytes, (r + 1) * row_bytes, 0)
        b = crc32(data, rows[r] * row_bytes, (rows[r] + 1) * row_bytes, 0)
        if a != b:
            after = total - (rows[r] + 1) * row_bytes
            crc ^= multmodp(x2nmodp(after, 3), a ^ b)
    return crc
