"""The binary map-exchange format: layout, round trips, flat components, bad bytes."""

import struct
import zlib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm._params import fitted_from_params
from sklearn_ihgmm._wire import HEADER_SIZE, PRECISIONS, from_bytes, nbytes, to_bytes


def random_mixture(rng, k=5, d=3):
    w = rng.uniform(0.1, 1.0, k)
    w /= w.sum()
    m = rng.normal(0, 2.0, (k, d))
    A = rng.normal(0, 0.3, (k, d, d))
    c = np.einsum("kij,klj->kil", A, A) + 1e-4 * np.eye(d)
    return w, m, c


def flat_covariance(rng, eig=(0.3, 0.1, 1e-6)):
    """A wall: two large axes and a millimetre-thin normal, arbitrarily rotated."""
    R = Rotation.random(random_state=int(rng.integers(1 << 31))).as_matrix()
    return R @ np.diag(eig) @ R.T


def recrc(blob):
    """The blob with its CRC recomputed (to reach the checks behind the CRC)."""
    blob = bytes(blob)
    crc = zlib.crc32(blob[HEADER_SIZE:], zlib.crc32(blob[:12])) & 0xFFFFFFFF
    return blob[:12] + struct.pack("<I", crc) + blob[HEADER_SIZE:]


def raw_blob(records, d=3, code=2, k=None, version=1, magic=b"IHGM", reserved=0):
    dtype = {1: "<f2", 2: "<f4", 3: "<f8"}[code]
    records = np.asarray(records, dtype=dtype)
    k = records.shape[0] if k is None else k
    head = struct.pack("<4sBBBBI", magic, version, code, d, reserved, k)
    return recrc(head + b"\0\0\0\0" + records.tobytes())


# ------------------------------------------------------------------ layout
def test_header_layout_and_sizes(rng):
    w, m, c = random_mixture(rng, k=7)
    for precision, itemsize in (("float16", 2), ("float32", 4), ("float64", 8)):
        blob = to_bytes(w, m, c, precision=precision)
        assert len(blob) == HEADER_SIZE + 7 * 10 * itemsize == nbytes(7, 3, precision)
        magic, version, code, d, reserved, k = struct.unpack_from("<4sBBBBI", blob)
        assert (magic, version, code, d, reserved, k) == (
            b"IHGM",
            1,
            PRECISIONS[precision],
            3,
            0,
            7,
        )
    assert len(to_bytes(w, m, c)) == 16 + 7 * 40  # float32 default: 40 bytes per component


def test_records_hold_weight_mean_and_cholesky_upper_triangle(rng):
    w, m, c = random_mixture(rng, k=2)
    blob = to_bytes(w, m, c, precision="float64")
    rec = np.frombuffer(blob[16:], dtype="<f8").reshape(2, 10)
    np.testing.assert_array_equal(rec[:, 0], w)
    np.testing.assert_array_equal(rec[:, 1:4], m)
    iu = np.triu_indices(3)
    for j in range(2):
        U = np.zeros((3, 3))
        U[iu] = rec[j, 4:]
        np.testing.assert_allclose(U.T @ U, c[j], rtol=1e-12, atol=1e-14)
        assert np.all(np.diag(U) > 0)


@pytest.mark.parametrize("d", [1, 2, 3, 5])
def test_round_trip_float64_is_exact_to_rounding(rng, d):
    w, m, c = random_mixture(rng, k=4, d=d)
    w2, m2, c2 = from_bytes(to_bytes(w, m, c, precision="float64"))
    np.testing.assert_allclose(w2, w, rtol=1e-15)
    np.testing.assert_array_equal(m2, m)
    np.testing.assert_allclose(c2, c, rtol=1e-12, atol=1e-15)


def test_round_trip_float32_and_float16(rng):
    w, m, c = random_mixture(rng, k=6)
    w2, m2, c2 = from_bytes(to_bytes(w, m, c))
    np.testing.assert_allclose(m2, m, rtol=1e-6, atol=1e-6)
    np.testing.assert_allclose(c2, c, rtol=1e-5, atol=1e-6)
    w3, m3, c3 = from_bytes(to_bytes(w, m, c, precision="float16"))
    np.testing.assert_allclose(m3, m, rtol=1e-3, atol=1e-3)
    np.testing.assert_allclose(c3, c, rtol=5e-3, atol=1e-4)
    np.testing.assert_allclose(w3, w, rtol=2e-3)


def test_weights_are_renormalised_on_decode(rng):
    w, m, c = random_mixture(rng, k=30)
    w16, _, _ = from_bytes(to_bytes(w, m, c, precision="float16"))
    assert w16.sum() == pytest.approx(1.0, abs=1e-15)
    # a blob whose weights sum to 4 decodes to the same shares
    blob = to_bytes(w, m, c, precision="float64")
    rec = np.frombuffer(blob[16:], dtype="<f8").reshape(30, 10).copy()
    rec[:, 0] *= 4.0
    w4, _, _ = from_bytes(recrc(blob[:16] + rec.tobytes()))
    np.testing.assert_allclose(w4, w, rtol=1e-14)


def test_tiny_positive_weight_survives_float16(rng):
    w = np.array([1 - 1e-9, 1e-9])
    _, m, c = random_mixture(rng, k=2)
    w2, _, _ = from_bytes(to_bytes(w, m, c, precision="float16"))
    assert w2[1] > 0


def test_estimator_round_trip_scores_agree(rng):
    X = np.vstack([rng.normal(cen, 0.05, (300, 3)) for cen in ((0, 0, 1), (1, 0, 2))])
    gmm = IHGaussianMixture().fit(X)
    back = fitted_from_params(
        IHGaussianMixture, *from_bytes(to_bytes(gmm.weights_, gmm.means_, gmm.covariances_))
    )
    np.testing.assert_allclose(back.score_samples(X), gmm.score_samples(X), atol=1e-4)


# ----------------------------------------------------------- flat components
def test_very_flat_component_stays_positive_definite(rng):
    """Rounding a wall's covariance entries breaks PD; rounding its factor cannot."""
    covs = np.stack([flat_covariance(rng) for _ in range(200)])
    naive = covs.astype(np.float16).astype(np.float64)
    assert np.sum(np.linalg.eigvalsh(naive)[:, 0] <= 0) > 0  # the problem is real
    k = covs.shape[0]
    w = np.full(k, 1.0 / k)
    m = rng.uniform(-4, 4, (k, 3))
    for precision in ("float16", "float32"):
        _, _, c2 = from_bytes(to_bytes(w, m, covs, precision=precision))
        eig = np.linalg.eigvalsh(c2)
        assert np.all(eig[:, 0] > 0)
        # the thin axis keeps its order of magnitude
        assert np.all((eig[:, 0] > 1e-7) & (eig[:, 0] < 1e-5)), eig[:, 0].min()
        np.linalg.cholesky(c2)


def test_flat_component_likelihood_survives_float16(rng):
    c = flat_covariance(rng)
    mean = np.array([0.3, -0.2, 0.1])
    gm = fitted_from_params(IHGaussianMixture, [1.0], [mean], [c])
    X = rng.multivariate_normal(mean, c, 2000)
    back = fitted_from_params(
        IHGaussianMixture, *from_bytes(to_bytes([1.0], [mean], [c], precision="float16"))
    )
    assert abs(back.score(X) - gm.score(X)) < 0.5  # of ~5 nats: the wall is still there


def test_degenerate_factor_is_floored_so_blob_decodes():
    c = np.diag([1.0, 1.0, 1e-30])  # PD in float64, singular after float32 rounding
    for precision in ("float16", "float32", "float64"):
        _, _, c2 = from_bytes(to_bytes([1.0], [[0.0, 0.0, 0.0]], [c], precision=precision))
        assert np.linalg.eigvalsh(c2[0])[0] > 0


# ----------------------------------------------------------------- encoding errors
def test_encoder_rejects_bad_input(rng):
    w, m, c = random_mixture(rng, k=2)
    with pytest.raises(ValueError, match="precision must be one of"):
        to_bytes(w, m, c, precision="float8")
    with pytest.raises(ValueError, match="exceeds the range of float16"):
        to_bytes(w, m + 1e5, c, precision="float16")
    with pytest.raises(ValueError, match="not positive definite"):
        to_bytes(w, m, -c)
    with pytest.raises(ValueError, match="weights must be non-negative"):
        to_bytes([1.5, -0.5], m, c)


# ----------------------------------------------------------------- bad bytes
@pytest.fixture
def blob(rng):
    return to_bytes(*random_mixture(rng, k=3))


def test_truncated_header():
    with pytest.raises(ValueError, match="Truncated GMM blob: 0 bytes"):
        from_bytes(b"")
    with pytest.raises(ValueError, match="shorter than the 16-byte header"):
        from_bytes(b"IHGM\x01\x02\x03")


def test_wrong_magic(blob):
    with pytest.raises(ValueError, match="Not a GMM blob: magic b'PNG"):
        from_bytes(b"PNG!" + blob[4:])


def test_newer_and_unknown_version(blob):
    with pytest.raises(ValueError, match="format version 3 is newer than this reader.*upgrade"):
        from_bytes(blob[:4] + b"\x03" + blob[5:])
    with pytest.raises(ValueError, match="Unknown GMM blob format version 0"):
        from_bytes(blob[:4] + b"\x00" + blob[5:])


def test_unknown_precision_code(blob):
    with pytest.raises(ValueError, match="Unknown precision code 9"):
        from_bytes(blob[:5] + b"\x09" + blob[6:])


def test_reserved_dimension_and_zero_count(blob):
    with pytest.raises(ValueError, match="reserved header byte is 1"):
        from_bytes(blob[:7] + b"\x01" + blob[8:])
    with pytest.raises(ValueError, match="dimension 0"):
        from_bytes(blob[:6] + b"\x00" + blob[7:])
    with pytest.raises(ValueError, match="component count 0"):
        from_bytes(blob[:8] + struct.pack("<I", 0) + blob[12:])


def test_count_does_not_match_length(blob):
    with pytest.raises(
        ValueError, match=r"length 116 does not match its header \(truncated\).*need 136"
    ):
        from_bytes(blob[:-20])
    with pytest.raises(ValueError, match=r"\(trailing bytes\)"):
        from_bytes(blob + b"\0" * 40)
    with pytest.raises(ValueError, match="4294967295 components"):
        from_bytes(blob[:8] + struct.pack("<I", 0xFFFFFFFF) + blob[12:])


def test_crc_mismatch(blob):
    bad = bytearray(blob)
    bad[30] ^= 0x01
    with pytest.raises(ValueError, match="CRC-32 mismatch"):
        from_bytes(bytes(bad))


def test_non_finite_values():
    rec = [[1.0, np.nan, 0, 0, 1, 0, 0, 1, 0, 1]]
    with pytest.raises(ValueError, match="non-finite"):
        from_bytes(raw_blob(rec))
    rec = [[1.0, 0, 0, 0, np.inf, 0, 0, 1, 0, 1]]
    with pytest.raises(ValueError, match="non-finite"):
        from_bytes(raw_blob(rec, code=1))


def test_negative_and_zero_weights():
    ok = [0, 0, 0, 1, 0, 0, 1, 0, 1]
    with pytest.raises(ValueError, match="negative weight"):
        from_bytes(raw_blob([[1.0] + ok, [-0.5] + ok]))
    with pytest.raises(ValueError, match="weights sum to zero"):
        from_bytes(raw_blob([[0.0] + ok]))


def test_non_positive_definite_covariance():
    with pytest.raises(ValueError, match=r"covariance 1 is not positive definite"):
        from_bytes(raw_blob([[0.5, 0, 0, 0, 1, 0, 0, 1, 0, 1], [0.5, 0, 0, 0, 1, 0, 0, 1, 0, -1]]))
    with pytest.raises(ValueError, match="not positive definite"):
        from_bytes(raw_blob([[1.0, 0, 0, 0, 1, 0, 0, 0, 0, 1]]))
    # a positive but vanishing diagonal: U^T U is singular in float64
    with pytest.raises(ValueError, match="not positive definite"):
        from_bytes(raw_blob([[1.0, 0, 0, 1, 1, 1e-300]], d=2, code=3))


def test_not_bytes():
    with pytest.raises(TypeError, match="bytes-like"):
        from_bytes(12)


def test_bytearray_and_memoryview_accepted(blob):
    for data in (bytearray(blob), memoryview(blob)):
        assert from_bytes(data)[0].shape == (3,)


def _decodes_or_value_error(data):
    try:
        w, m, c = from_bytes(data)
    except ValueError:
        return False
    assert np.all(np.isfinite(w)) and np.all(w >= 0) and w.sum() == pytest.approx(1.0)
    assert np.all(np.isfinite(m)) and np.all(np.isfinite(c))
    np.linalg.cholesky(c)  # positive definite
    return True


@pytest.mark.parametrize("precision", ["float16", "float32", "float64"])
def test_random_mutations_give_a_valid_model_or_value_error(rng, precision):
    valid = to_bytes(*random_mixture(rng, k=4), precision=precision)
    n_ok = 0
    for trial in range(400):
        data = bytearray(valid)
        for _ in range(int(rng.integers(1, 4))):
            data[int(rng.integers(len(data)))] = int(rng.integers(256))
        if trial % 2:  # get past the CRC, to the checks of the values
            data = bytearray(recrc(data))
        if trial % 5 == 0:
            data = data[: int(rng.integers(len(data) + 1))]
        n_ok += _decodes_or_value_error(bytes(data))
    assert n_ok > 0  # some mutated values still make a valid mixture
    for cut in range(len(valid)):
        assert not _decodes_or_value_error(valid[:cut])
