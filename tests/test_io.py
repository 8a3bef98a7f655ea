"""Reading depth PNGs and TUM-style folders."""

import numpy as np
import pytest
from PIL import Image
from scipy.spatial.transform import Rotation

from sklearn_ihgmm.io import DepthFrame, quaternion_to_matrix, read_depth_png, read_tum_folder

from .conftest import shared_data_dir

DATA = shared_data_dir()
needs_data = pytest.mark.skipif(
    DATA is None or not (DATA / "tum_fr1_xyz").is_dir(),
    reason="shared depth frames not found (set IHGMM_DATA)",
)


@pytest.fixture
def rng():
    return np.random.default_rng(7)


def save16(path, array):
    Image.fromarray(np.asarray(array, dtype=np.uint16)).save(path)


def make_folder(root, stamps, rng, *, listing=True, groundtruth=None):
    (root / "depth").mkdir(parents=True)
    images = {}
    lines = ["# depth maps", "# timestamp filename"]
    for t in stamps:
        img = rng.integers(0, 65536, size=(4, 5), dtype=np.uint16)
        save16(root / "depth" / f"{t}.png", img)
        images[float(t)] = img
        lines.append(f"{t} depth/{t}.png")
    if listing:
        (root / "depth.txt").write_text("\n".join(lines) + "\n")
    if groundtruth is not None:
        rows = ["# ground truth trajectory", "# timestamp tx ty tz qx qy qz qw"]
        rows += [" ".join(f"{v:.9f}" for v in row) for row in groundtruth]
        (root / "groundtruth.txt").write_text("\n".join(rows) + "\n")
    return images


def test_read_depth_png_returns_the_stored_values(tmp_path, rng):
    img = rng.integers(0, 65536, size=(6, 7), dtype=np.uint16)
    img[0, 0], img[0, 1] = 0, 65535
    save16(tmp_path / "d.png", img)
    out = read_depth_png(tmp_path / "d.png")
    assert out.dtype == np.uint16 and out.dtype.isnative
    np.testing.assert_array_equal(out, img)
    assert read_depth_png(str(tmp_path / "d.png")).shape == (6, 7)


def test_missing_file_names_the_path(tmp_path):
    path = tmp_path / "nope.png"
    with pytest.raises(FileNotFoundError, match=r"No depth image at .*nope\.png"):
        read_depth_png(path)


@pytest.mark.parametrize(
    "mode, array, what",
    [
        ("RGB", np.zeros((3, 4, 3), np.uint8), r"8-bit RGB colour \(mode 'RGB', 3 channel"),
        ("L", np.zeros((3, 4), np.uint8), r"8-bit greyscale \(mode 'L', 1 channel"),
        ("RGBA", np.zeros((3, 4, 4), np.uint8), r"8-bit RGBA colour \(mode 'RGBA', 4 channel"),
    ],
)
def test_wrong_kind_of_image_says_what_it_is_and_what_is_expected(tmp_path, mode, array, what):
    path = tmp_path / "x.png"
    Image.fromarray(array, mode=mode).save(path)
    with pytest.raises(ValueError, match=r"is not a 16-bit single-channel depth image.*" + what):
        read_depth_png(path)
    with pytest.raises(ValueError, match=r"Expected mode 'I;16'"):
        read_depth_png(path)


def test_a_non_image_file_is_a_value_error(tmp_path):
    path = tmp_path / "notes.png"
    path.write_text("not an image")
    with pytest.raises(ValueError, match=r"not an image file Pillow can read.*16-bit"):
        read_depth_png(path)


def test_quaternion_to_matrix_matches_scipy(rng):
    for _ in range(20):
        q = rng.normal(size=4) * rng.uniform(0.1, 10)  # not normalised on purpose
        t = rng.normal(size=3)
        m = quaternion_to_matrix(t, q)
        np.testing.assert_allclose(m[:3, :3], Rotation.from_quat(q).as_matrix(), atol=1e-12)
        np.testing.assert_array_equal(m[:3, 3], t)
        np.testing.assert_array_equal(m[3], [0, 0, 0, 1])
    with pytest.raises(ValueError, match="quaternion must be finite and non-zero"):
        quaternion_to_matrix([0, 0, 0], [0, 0, 0, 0])


def test_folder_with_listing_and_groundtruth(tmp_path, rng):
    stamps = ["10.000000", "10.500000", "11.000000"]
    # poses at 9.9 (nearest to 10.0), 10.3, 10.45 (nearest to 10.5), 11.4 (nearest to 11.0)
    gt = []
    for t in (11.4, 9.9, 10.3, 10.45):  # unsorted on purpose
        gt.append([t, *rng.normal(size=3), *rng.normal(size=4)])
    images = make_folder(tmp_path, stamps, rng, groundtruth=gt)
    frames = read_tum_folder(tmp_path)
    assert [f.timestamp for f in frames] == [10.0, 10.5, 11.0]
    nearest = {10.0: 9.9, 10.5: 10.45, 11.0: 11.4}
    rows = {row[0]: row for row in np.loadtxt(tmp_path / "groundtruth.txt", ndmin=2)}
    for f in frames:
        assert isinstance(f, DepthFrame)
        np.testing.assert_array_equal(f.depth, images[f.timestamp])
        row = rows[nearest[f.timestamp]]
        assert f.pose.shape == (4, 4) and f.pose.dtype == np.float64
        np.testing.assert_allclose(f.pose[:3, 3], row[1:4])
        rotation = Rotation.from_quat(row[4:]).as_matrix()
        np.testing.assert_allclose(f.pose[:3, :3], rotation, atol=1e-9)
        assert f.path == str(tmp_path / "depth" / f"{f.timestamp:.6f}.png")
    assert "pose=<4x4>" in repr(frames[0]) and "uint16 (4, 5)" in repr(frames[0])
    assert len(read_tum_folder(tmp_path, max_frames=2)) == 2


def test_folder_without_listing_sorts_png_names_as_timestamps(tmp_path, rng):
    make_folder(tmp_path, ["2", "10", "1.5"], rng, listing=False)
    frames = read_tum_folder(tmp_path)
    assert [f.timestamp for f in frames] == [1.5, 2.0, 10.0]
    assert all(f.pose is None for f in frames)


def test_listed_but_absent_images_are_skipped_with_a_warning(tmp_path, rng):
    make_folder(tmp_path, ["1.0", "2.0"], rng)
    with open(tmp_path / "depth.txt", "a") as f:
        f.write("3.0 depth/3.0.png\n")
    with pytest.warns(UserWarning, match=r"1 of the 3 images listed .* are missing"):
        frames = read_tum_folder(tmp_path)
    assert [f.timestamp for f in frames] == [1.0, 2.0]
    (tmp_path / "depth.txt").write_text("5.0 depth/5.0.png\n")
    with pytest.raises(FileNotFoundError, match=r"None of the 1 images listed"):
        read_tum_folder(tmp_path)


def test_folder_errors(tmp_path, rng):
    with pytest.raises(FileNotFoundError, match=r"No TUM folder at .*missing"):
        read_tum_folder(tmp_path / "missing")
    with pytest.raises(FileNotFoundError, match=r"No depth frames in"):
        read_tum_folder(tmp_path)
    make_folder(tmp_path / "a", ["1.0"], rng)
    for bad in (0, -1, 1.5, True):
        with pytest.raises(ValueError, match=r"max_frames must be a positive integer or None"):
            read_tum_folder(tmp_path / "a", max_frames=bad)
    (tmp_path / "a" / "depth.txt").write_text("# ok\n1.0\n")
    with pytest.raises(ValueError, match=r"depth.txt:2: expected 'timestamp filename', got '1.0'"):
        read_tum_folder(tmp_path / "a")
    (tmp_path / "a" / "depth.txt").unlink()
    (tmp_path / "a" / "groundtruth.txt").write_text("1.0 2.0 3.0\n")
    with pytest.raises(ValueError, match=r"groundtruth.txt: expected rows of 8 numbers"):
        read_tum_folder(tmp_path / "a")
    make_folder(tmp_path / "b", ["1.0"], rng, listing=False)
    save16(tmp_path / "b" / "depth" / "frame.png", np.zeros((2, 2)))
    with pytest.raises(ValueError, match=r"frame.png: the file name is not a timestamp"):
        read_tum_folder(tmp_path / "b")


@needs_data
def test_real_tum_folder_poses_match_the_published_nearest_rows():
    folder = DATA / "tum_fr1_xyz"
    with pytest.warns(UserWarning, match="are missing"):  # depth.txt lists the whole sequence
        frames = read_tum_folder(folder)
    assert len(frames) == 30
    assert all(f.depth.shape == (480, 640) and f.depth.dtype == np.uint16 for f in frames)
    published = {}
    for line in (folder / "groundtruth_at_depth_frames.txt").read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        fields = line.split()
        published[float(fields[0])] = np.array(fields[2:9], dtype=float)
    for f in frames:
        row = published[f.timestamp]
        np.testing.assert_allclose(f.pose[:3, 3], row[:3])
        rotation = Rotation.from_quat(row[3:]).as_matrix()
        np.testing.assert_allclose(f.pose[:3, :3], rotation, atol=1e-9)
    np.testing.assert_array_equal(frames[0].depth, np.asarray(Image.open(frames[0].path)))
