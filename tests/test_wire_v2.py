"""Wire format version 2: framing, record kinds, camera block, quantized records."""

import struct
import zlib

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation
from scipy.special import logsumexp
from scipy.stats import multivariate_normal

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm._quantized import BLOCK_SIZE
from sklearn_ihgmm._wire import (
    CAMERA_SIZE,
    HEADER_SIZE_V2,
    decode_components,
    encode_components,
    from_bytes,
    nbytes,
    pack_record,
    read_header,
    to_bytes,
    unpack_record,
)
from sklearn_ihgmm.camera import CameraInfo, Intrinsics

CAM = CameraInfo(Intrinsics(517.3, 516.5, 318.6, 255.3, 5000), 640, 480)


def mixture(rng, k=6):
    w = rng.uniform(0.1, 1.0, k)
    m = rng.uniform(-2, 2, (k, 3)) + [0, 0, 3]
    R = Rotation.random(k, random_state=int(rng.integers(1 << 31))).as_matrix()
    lam = np.exp(rng.uniform(np.log(1e-6), np.log(0.2), (k, 3)))
    return w / w.sum(), m, np.einsum("kij,kj,klj->kil", R, lam, R)


def recrc_v2(blob):
    blob = bytes(blob)
    crc = zlib.crc32(blob[HEADER_SIZE_V2:], zlib.crc32(blob[:20])) & 0xFFFFFFFF
    return blob[:20] + struct.pack("<I", crc) + blob[HEADER_SIZE_V2:]


# ------------------------------------------------------------------ versions
def test_writer_keeps_version_1_when_it_holds_the_record(rng):
    w, m, c = mixture(rng)
    assert to_bytes(w, m, c)[4] == 1
    assert to_bytes(w, m, c, camera=CAM)[4] == 2
    assert to_bytes(w, m, c, precision="quantized")[4] == 2


#: Written by the released version-1 writer (commit e58b77d, float16) from
#: weights (0.25, 0.75), means (0.5, -0.25, 2), (1, 0, 3), covariances
#: diag(0.04, 0.01, 1e-4) and [[0.02, 0.005, 0], [0.005, 0.02, 0], [0, 0, 0.001]].
V1_BLOB = bytes.fromhex(
    "4948474d0101030002000000583c8c3a0034003800b40040663200000000662e00001f21003a003c"
    "00000042873087280000623000000c28"
)


def test_version_1_blobs_are_still_read():
    w, m, c, header = from_bytes(V1_BLOB, return_header=True)
    assert header == (1, "mixture", "float16", 3, 2, None, len(V1_BLOB))
    np.testing.assert_allclose(w, [0.25, 0.75], rtol=1e-3)
    np.testing.assert_allclose(m, [[0.5, -0.25, 2.0], [1.0, 0.0, 3.0]], rtol=1e-3)
    np.testing.assert_allclose(c[0], np.diag([0.04, 0.01, 1e-4]), rtol=2e-3, atol=1e-7)
    np.testing.assert_allclose(
        c[1], [[0.02, 0.005, 0], [0.005, 0.02, 0], [0, 0, 0.001]], rtol=2e-3, atol=1e-6
    )
    assert IHGaussianMixture.from_bytes(V1_BLOB).n_components_ == 2


def v1_reader_header_check(data):
    """The checks the released version-1 reader (``_wire.from_bytes`` before version 2)
    makes before anything else, verbatim: length, magic, version."""
    if len(data) < 16:
        raise ValueError(f"Truncated GMM blob: {len(data)} bytes, shorter than the 16-byte header.")
    magic, version = struct.unpack_from("<4sB", data)
    if magic != b"IHGM":
        raise ValueError(f"Not a GMM blob: magic {magic!r}, expected {b'IHGM'!r}.")
    if version != 1:
        raise ValueError(f"Unknown GMM blob format version {version}; this reader knows version 1.")


def test_version_1_readers_refuse_version_2_with_the_version(rng):
    for blob in (
        to_bytes(*mixture(rng), camera=CAM),
        to_bytes(*mixture(rng), "quantized"),
        pack_record("delta", b"", precision="float32", n_features=3, n_components=0),
    ):
        with pytest.raises(
            ValueError, match="Unknown GMM blob format version 2; this reader knows version 1"
        ):
            v1_reader_header_check(blob)


def test_newer_version_refused_clearly(rng):
    blob = bytearray(to_bytes(*mixture(rng), camera=CAM))
    blob[4] = 3
    with pytest.raises(
        ValueError,
        match="version 3 is newer than this reader, which reads "
        "versions 1 to 2: upgrade sklearn-ihgmm",
    ):
        from_bytes(bytes(blob))


# ------------------------------------------------------------------ round trips
@pytest.mark.parametrize("precision", ["float16", "float32", "float64", "quantized"])
def test_round_trip_with_camera(rng, precision):
    w, m, c = mixture(rng)
    blob = to_bytes(w, m, c, precision=precision, camera=CAM)
    assert len(blob) == nbytes(6, 3, precision, camera=True)
    w2, m2, c2, header = from_bytes(blob, return_header=True)
    assert header.camera == CAM and header.version == 2 and header.precision == precision
    assert header.kind == "mixture" and header.n_components == 6
    np.testing.assert_allclose(m2, m, atol=3e-3, rtol=1e-3)  # float16: 11 bits
    np.testing.assert_allclose(w2, w, rtol=5e-3, atol=2e-3)
    np.linalg.cholesky(c2)


def test_world_frame_camera_and_estimator_api(rng):
    X = np.vstack([rng.normal(cen, 0.05, (300, 3)) for cen in ((0, 0, 1), (1, 0, 2))])
    gmm = IHGaussianMixture().fit(X)
    world = CameraInfo("kinect", 320, 240, frame="world")
    blob = gmm.to_bytes("quantized", camera=world)
    assert len(blob) == HEADER_SIZE_V2 + CAMERA_SIZE + BLOCK_SIZE + 16 * gmm.n_components_
    assert read_header(blob).camera == world
    back = IHGaussianMixture.from_bytes(blob)
    assert abs(back.score(X) - gmm.score(X)) < 0.01
    assert back.camera_ == world
    assert not hasattr(back.apply_pose(np.eye(4)), "camera_")  # a new frame: camera dropped
    assert not hasattr(IHGaussianMixture.from_bytes(gmm.to_bytes()), "camera_")


def test_quantized_record_is_16_bytes_a_component(rng):
    for k in (1, 10, 100):
        w, m, c = mixture(rng, k)
        assert len(to_bytes(w, m, c, "quantized")) == HEADER_SIZE_V2 + BLOCK_SIZE + 16 * k


def test_quantized_accuracy_against_exact_moments(rng):
    """Means within the grid's half step; covariances within 0.3 % of variance and
    1e-4 rad, checked as the KL divergence of each decoded Gaussian to the original."""
    w, m, c = mixture(rng, 50)
    w2, m2, c2 = from_bytes(to_bytes(w, m, c, "quantized"))
    half_step = (m.max(0) - m.min(0)) / 16383 / 2
    assert np.all(np.abs(m2 - m) <= half_step * 1.0001)
    np.testing.assert_allclose(w2, w, atol=w.max() / 1023)
    for k in range(50):  # KL(N(m, c) || N(m2, c2)), closed form
        P = np.linalg.inv(c2[k])
        d = m2[k] - m[k]
        kl = 0.5 * (
            np.trace(P @ c[k])
            + d @ P @ d
            - 3
            + np.linalg.slogdet(c2[k])[1]
            - np.linalg.slogdet(c[k])[1]
        )
        assert kl < 0.02, (k, kl)


def test_quantized_axis_aligned_and_single_components_are_exact():
    c = np.diag([0.04, 0.01, 1e-6])
    _, m2, c2 = from_bytes(to_bytes([1.0], [[0.5, -0.25, 2.0]], [c], "quantized"))
    np.testing.assert_allclose(c2[0], c, rtol=1e-6, atol=1e-15)
    np.testing.assert_allclose(m2[0], [0.5, -0.25, 2.0], rtol=1e-7)


def test_quantized_scores_match_scipy(rng):
    w, m, c = mixture(rng, 4)
    w2, m2, c2 = from_bytes(to_bytes(w, m, c, "quantized"))
    X = rng.normal(size=(50, 3)) + [0, 0, 3]
    gmm = IHGaussianMixture.from_params(w2, m2, c2)
    ref = logsumexp(
        [np.log(w2[k]) + multivariate_normal(m2[k], c2[k]).logpdf(X) for k in range(4)], axis=0
    )
    np.testing.assert_allclose(gmm.score_samples(X), ref, rtol=1e-9)


def test_quantized_refuses_other_dimensions(rng):
    with pytest.raises(ValueError, match="quantized' holds 3-D mixtures only; got 2-D"):
        to_bytes([1.0], [[0.0, 0.0]], [np.eye(2)], "quantized")


def test_quantized_floors_an_extreme_eigenvalue_range():
    c = np.diag([1e4, 1.0, 1e-12])  # 1e16 apart: the thin axis is raised to 1e-12 of 1e4
    _, _, c2 = from_bytes(to_bytes([1.0], [[0.0, 0.0, 0.0]], [c], "quantized"))
    lam = np.linalg.eigvalsh(c2[0])
    assert lam[0] == pytest.approx(1e-8, rel=0.01) and lam[2] == pytest.approx(1e4, rel=1e-3)


# ------------------------------------------------------------------ framing for deltas
def test_pack_record_round_trip_and_kind_check(rng):
    w, m, c = mixture(rng, 3)
    masses = 40 * w  # a delta sends masses, not weights
    body = b"\x07\x00" + encode_components(masses, m, c, "float32")
    blob = pack_record("delta", body, precision="float32", n_features=3, n_components=3)
    header, got = unpack_record(blob, kind="delta")
    assert got == body and header.kind == "delta" and header.n_components == 3
    m2, _, _ = decode_components(got[2:], 3, 3, "float32")
    np.testing.assert_allclose(m2, masses, rtol=1e-6)
    with pytest.raises(ValueError, match="holds a delta record, not a mixture"):
        from_bytes(blob)
    with pytest.raises(ValueError, match="holds a mixture record, not a delta record"):
        unpack_record(to_bytes(w, m, c), kind="delta")
    with pytest.raises(ValueError, match="kind must be one of"):
        pack_record("map", b"", precision="float32", n_features=3, n_components=0)


# ------------------------------------------------------------------ refusals
@pytest.fixture
def v2_blob(rng):
    return to_bytes(*mixture(rng, 3), precision="quantized", camera=CAM)


def test_truncated_and_trailing(v2_blob):
    with pytest.raises(ValueError, match="shorter than the 24-byte header of version 2"):
        from_bytes(v2_blob[:20])
    with pytest.raises(ValueError, match=r"does not match its header \(truncated\)"):
        from_bytes(v2_blob[:-1])
    with pytest.raises(ValueError, match=r"\(trailing bytes\)"):
        from_bytes(v2_blob + b"\0")


def test_crc_mismatch_v2(v2_blob):
    for at in (5, 30, len(v2_blob) - 1):  # header, camera block, record
        bad = bytearray(v2_blob)
        bad[at] ^= 0x10
        with pytest.raises(ValueError, match="CRC-32 mismatch"):
            from_bytes(bytes(bad))


def test_bad_kind_precision_and_flags(v2_blob):
    def patched(at, value):
        bad = bytearray(v2_blob)
        bad[at] = value
        return recrc_v2(bad)

    with pytest.raises(ValueError, match=r"Unknown record kind 9 .*1 \(mixture\), 2 \(delta\)"):
        from_bytes(patched(5, 9))
    with pytest.raises(ValueError, match="Unknown precision code 7"):
        from_bytes(patched(6, 7))
    with pytest.raises(ValueError, match="unknown header flags 0x03"):
        from_bytes(patched(8, 3))
    with pytest.raises(ValueError, match="dimension 0"):
        from_bytes(patched(7, 0))
    with pytest.raises(ValueError, match="quantized record of dimension 2"):
        from_bytes(patched(7, 2))


@pytest.mark.parametrize(
    "field, value, match",
    [
        (0, -1.0, "fx must be positive"),
        (4, 0.0, "depth_scale must be positive"),
        (2, float("nan"), "cx must be finite"),
    ],
)
def test_bad_camera_block(v2_blob, field, value, match):
    bad = bytearray(v2_blob)
    struct.pack_into("<d", bad, HEADER_SIZE_V2 + 8 * field, value)
    with pytest.raises(ValueError, match="camera block: Intrinsics." + match):
        from_bytes(recrc_v2(bad))


def test_bad_camera_size_frame_and_reserved(v2_blob):
    def patched(offset, fmt, value):
        bad = bytearray(v2_blob)
        struct.pack_into(fmt, bad, HEADER_SIZE_V2 + offset, value)
        return recrc_v2(bad)

    with pytest.raises(ValueError, match=r"CameraInfo.width must be in \[1, 65535\]"):
        from_bytes(patched(40, "<H", 0))
    with pytest.raises(ValueError, match="unknown pose frame code 2"):
        from_bytes(patched(44, "<B", 2))
    with pytest.raises(ValueError, match="camera block: reserved bytes are not 0"):
        from_bytes(patched(45, "<B", 1))


def test_bad_quantisation_block(rng):
    blob = to_bytes(*mixture(rng, 3), precision="quantized")

    def patched(index, value):
        bad = bytearray(blob)
        struct.pack_into("<f", bad, HEADER_SIZE_V2 + 4 * index, value)
        return recrc_v2(bad)

    with pytest.raises(ValueError, match="quantisation block holds non-finite"):
        from_bytes(patched(0, float("inf")))
    with pytest.raises(ValueError, match="mean grid has a negative step"):
        from_bytes(patched(3, -1.0))
    with pytest.raises(ValueError, match="wider than log\\(1e12\\)"):
        from_bytes(patched(6, -200.0))
    with pytest.raises(ValueError, match="not ordered"):
        from_bytes(patched(9, -300.0))
    with pytest.raises(ValueError, match="mass step 0 is not in"):
        from_bytes(patched(12, 0.0))


def test_camera_info_checks():
    with pytest.raises(ValueError, match="frame must be one of"):
        CameraInfo(CAM.intrinsics, 640, 480, frame="map")
    with pytest.raises(TypeError, match="width must be an integer"):
        CameraInfo(CAM.intrinsics, 640.0, 480)
    with pytest.raises(TypeError, match="camera must be a CameraInfo"):
        to_bytes([1.0], [[0, 0, 1.0]], [np.eye(3)], camera=CAM.intrinsics)


# ------------------------------------------------------------------ hostile records
def _valid_or_value_error(data):
    try:
        w, m, c = from_bytes(data)
    except ValueError:
        return False
    assert np.all(np.isfinite(w)) and np.all(w >= 0) and w.sum() == pytest.approx(1.0)
    assert np.all(np.isfinite(m)) and np.all(np.isfinite(c))
    np.testing.assert_array_equal(c, np.swapaxes(c, 1, 2))
    lam = np.linalg.eigvalsh(c)
    assert np.all(lam[:, 0] > 0) and np.all(lam[:, 0] >= lam[:, 2] * 1e-12 * 0.99)
    np.linalg.cholesky(c)
    return True


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(records=st.binary(min_size=16, max_size=16 * 8), seed=st.integers(0, 2**31))
def test_any_record_bits_decode_to_a_positive_definite_mixture(records, seed):
    """Random record bits behind a valid quantisation block and CRC always decode."""
    rng = np.random.default_rng(seed)
    k = len(records) // 16
    template = to_bytes(*mixture(rng, k), precision="quantized")
    head = template[: HEADER_SIZE_V2 + BLOCK_SIZE]
    blob = recrc_v2(head + records[: 16 * k])
    if not _valid_or_value_error(blob):  # only an all-zero mass is refused
        assert all(
            (int.from_bytes(records[16 * j : 16 * j + 16], "little") >> 42) & 0x3FF == 0
            for j in range(k)
        )


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.binary(min_size=0, max_size=200))
def test_random_bytes_with_valid_crc_never_give_a_bad_model(data):
    """Hostile headers and blocks as well: any bytes, framed with a valid CRC."""
    head = b"IHGM\x02" + data[:19]
    blob = recrc_v2(head.ljust(HEADER_SIZE_V2, b"\0") + data[19:])
    _valid_or_value_error(blob)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    block=st.lists(st.floats(width=32, allow_nan=False), min_size=13, max_size=13),
    records=st.binary(min_size=32, max_size=32),
)
def test_hostile_quantisation_blocks_refused_or_valid(block, records):
    head = to_bytes([0.5, 0.5], np.zeros((2, 3)), [np.eye(3)] * 2, "quantized")[:HEADER_SIZE_V2]
    blob = recrc_v2(head + struct.pack("<13f", *block) + records)
    _valid_or_value_error(blob)
