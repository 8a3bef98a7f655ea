"""Random and hostile input to the readers: quaternion poses, depth PNGs, TUM folders.

Each case either returns a valid result (finite float64 arrays of the documented shapes,
checked against independent numpy references) or raises the documented error type
with a message that names the problem; the targeted regression tests pin the leaks
these property tests found (issue #7).

A bounded number of examples runs in the suite; for a soak, set ``IHGMM_SOAK_EXAMPLES``
(e.g. 20000) and run ``python -m pytest tests/test_io_inputs.py``.
"""

import os
import warnings

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis")
from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from hypothesis.extra.numpy import arrays  # noqa: E402
from scipy.spatial.transform import Rotation  # noqa: E402

from sklearn_ihgmm import _depth_png as ihio  # noqa: E402  (the PNG reader's module)
from sklearn_ihgmm.io import quaternion_to_matrix, read_depth_png, read_tum_folder  # noqa: E402

from .depth_strategies import (  # noqa: E402
    EXAMPLES,
    SETTINGS,
    _write_folder,
    check_message,
    png_bytes,
    png_files,
    tum_folders,
    tum_outcome,
    vector_entries,
)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(
    st.one_of(
        arrays(np.float64, 3, elements=vector_entries),
        st.sampled_from([np.zeros(2), np.zeros(4), 1.0, "xyz", [1, 2, [3]], None]),
    ),
    st.one_of(
        arrays(np.float64, 4, elements=vector_entries),
        arrays(np.float64, 4, elements=st.floats(-1e-3, 1e-3)).map(lambda q: q * 1e-310),
        st.sampled_from([np.zeros(3), np.zeros((2, 4)), 1.0, "abcd", None]),
    ),
)
def test_quaternion_to_matrix_is_a_rigid_transform_or_a_clear_error(t, q):
    try:
        m = quaternion_to_matrix(t, q)
    except ValueError as exc:
        check_message(exc, "translation", "quaternion")
        return
    assert m.shape == (4, 4) and m.dtype == np.float64 and np.all(np.isfinite(m))
    R = m[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0)
    np.testing.assert_array_equal(m[3], [0, 0, 0, 1])
    np.testing.assert_array_equal(m[:3, 3], np.asarray(t, dtype=float))
    qf = np.asarray(q, dtype=float)
    expected = Rotation.from_quat(qf / np.max(np.abs(qf))).as_matrix()
    np.testing.assert_allclose(R, expected, atol=1e-12)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(png_files())
def test_read_depth_png_returns_the_stored_values_or_a_clear_error(tmp_path_factory, case):
    data, original = case
    path = tmp_path_factory.mktemp("png") / "d.png"
    path.write_bytes(data)
    try:
        out = read_depth_png(path)
    except ValueError as exc:
        assert not isinstance(original, np.ndarray)
        assert str(path) in str(exc)
        check_message(exc, "16-bit", "damaged", "not an image")
        return
    if original is None:  # noise that Pillow reads as some 16-bit image: still valid output
        assert out.dtype == np.uint16 and out.ndim == 2
        return
    if isinstance(original, tuple):  # cut after the pixel data (e.g. IEND): all values there
        original = original[1]
    assert out.dtype == np.uint16 and out.dtype.isnative and out.ndim == 2
    np.testing.assert_array_equal(out, original)


@settings(max_examples=EXAMPLES, **SETTINGS)
@given(tum_folders())
def test_read_tum_folder_reads_the_listed_frames_or_a_clear_error(tmp_path_factory, case):
    lines, listing, images, gt, max_frames, vanish = case
    root = tmp_path_factory.mktemp("tum")
    expected, _ = _write_folder(root, lines, listing, images, gt)
    outcome = tum_outcome(*case)
    original_open = ihio.Image.open

    def vanishing_open(path, *args, **kwargs):  # the file disappears just before opening
        os.remove(path)
        return original_open(path, *args, **kwargs)

    with pytest.MonkeyPatch.context() as mp, warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # listed-but-absent images
        if vanish:
            mp.setattr(ihio.Image, "open", vanishing_open)
        try:
            frames = read_tum_folder(root, max_frames=max_frames)
        except (FileNotFoundError, ValueError) as exc:
            assert outcome is not None, f"refused a good folder: {exc}"
            assert type(exc) is outcome[0], exc
            check_message(exc, outcome[1])
            return
    assert outcome is None, f"read a bad folder, expected {outcome}"
    if listing == "listing":
        want = expected[:max_frames]
        assert [f.timestamp for f in frames] == [t for t, _, _ in want]
        for frame, (_, array, _) in zip(frames, want):
            np.testing.assert_array_equal(frame.depth, array)
    for frame in frames:
        assert frame.depth.dtype == np.uint16 and np.isfinite(frame.timestamp)
        assert (frame.pose is None) == (gt == "none")
        if frame.pose is not None:
            R = frame.pose[:3, :3]
            assert np.all(np.isfinite(frame.pose))
            np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)


def test_quaternion_and_translation_are_validated():
    with pytest.raises(ValueError, match=r"q \(quaternion qx, qy, qz, qw\) must be 4 real numbers"):
        quaternion_to_matrix([0, 0, 0], [0, 0, 1])
    with pytest.raises(ValueError, match=r"q \(quaternion.*got shape \(\)"):
        quaternion_to_matrix([0, 0, 0], 1.0)
    with pytest.raises(ValueError, match=r"t \(translation tx, ty, tz\) must be 3 real numbers"):
        quaternion_to_matrix(5.0, [0, 0, 0, 1])  # was broadcast to (5, 5, 5)
    with pytest.raises(ValueError, match=r"t \(translation tx, ty, tz\) must be finite"):
        quaternion_to_matrix([np.inf, 0, 0], [0, 0, 0, 1])  # was an inf pose
    # finite quaternions whose squared norm under- or overflows are fine
    expected = quaternion_to_matrix([0, 0, 0], [1, 1, 0, 0])
    np.testing.assert_array_equal(quaternion_to_matrix([0, 0, 0], [1e200, 1e200, 0, 0]), expected)
    np.testing.assert_allclose(
        quaternion_to_matrix([0, 0, 0], [5e-324, 0, 0, 0]),
        quaternion_to_matrix([0, 0, 0], [1, 0, 0, 0]),
    )


def test_truncated_png_is_a_value_error_naming_the_file(tmp_path):
    data = png_bytes(np.arange(600, dtype=np.uint16).reshape(20, 30))
    (tmp_path / "cut.png").write_bytes(data[: len(data) // 2])
    with pytest.raises(ValueError, match=r"cut\.png' is a damaged or truncated image file"):
        read_depth_png(tmp_path / "cut.png")
    (tmp_path / "dir.png").mkdir()
    with pytest.raises(FileNotFoundError, match=r"dir\.png' \(it is a directory\)"):
        read_depth_png(tmp_path / "dir.png")


def test_png_that_vanishes_before_opening_is_file_not_found(tmp_path, monkeypatch):
    path = tmp_path / "d.png"
    path.write_bytes(png_bytes(np.ones((2, 2), np.uint16)))
    original = ihio.Image.open

    def vanishing_open(p, *args, **kwargs):
        os.remove(p)
        return original(p, *args, **kwargs)

    monkeypatch.setattr(ihio.Image, "open", vanishing_open)
    vanished = r"No depth image at .*d\.png' \(the file vanished\)"
    with pytest.raises(FileNotFoundError, match=vanished):
        read_depth_png(path)


def test_tum_listing_and_groundtruth_errors_name_file_and_line(tmp_path):
    (tmp_path / "depth").mkdir()
    (tmp_path / "depth" / "1.0.png").write_bytes(png_bytes(np.ones((2, 2), np.uint16)))
    (tmp_path / "depth.txt").write_bytes(b"1.0 depth/1.0.png\n\xff\xfe\n")
    with pytest.raises(ValueError, match=r"depth.txt: not a UTF-8 text file"):
        read_tum_folder(tmp_path)
    (tmp_path / "depth.txt").write_text("# x\nnan depth/1.0.png\n")
    with pytest.raises(ValueError, match=r"depth.txt:2: the timestamp 'nan' is not a finite"):
        read_tum_folder(tmp_path)
    (tmp_path / "depth.txt").write_text("1.0 depth/1.0.png\n")
    (tmp_path / "groundtruth.txt").write_text("1.0 inf 0 0 0 0 0 1\n")
    with pytest.raises(ValueError, match=r"groundtruth.txt: data row 1 holds NaN or inf"):
        read_tum_folder(tmp_path)
    (tmp_path / "groundtruth.txt").write_text("1.0 0 0 0 0 0 0 0\n")
    with pytest.raises(
        ValueError, match=r"groundtruth.txt: quaternion must be finite and non-zero"
    ):
        read_tum_folder(tmp_path)
    (tmp_path / "groundtruth.txt").write_text("# empty\n")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # numpy's "input contained no data" no longer leaks
        with pytest.raises(ValueError, match=r"groundtruth.txt: expected rows of 8 numbers"):
            read_tum_folder(tmp_path)


def test_png_names_that_are_not_finite_timestamps_or_are_directories(tmp_path):
    (tmp_path / "depth").mkdir()
    (tmp_path / "depth" / "1.0.png").write_bytes(png_bytes(np.ones((2, 2), np.uint16)))
    (tmp_path / "depth" / "2.0.png").mkdir()  # not a file: ignored
    assert [f.timestamp for f in read_tum_folder(tmp_path)] == [1.0]
    (tmp_path / "depth" / "nan.png").write_bytes(png_bytes(np.ones((2, 2), np.uint16)))
    with pytest.raises(ValueError, match=r"nan\.png: the file name is not a timestamp"):
        read_tum_folder(tmp_path)
