"""``ihgmm map --free-space``: the map file with its free space, the occupancy picture,
``ihgmm info`` and ``ihgmm view`` of that file."""

import numpy as np
import pytest

from sklearn_ihgmm.maps import GaussianMixtureMap

from .conftest import run_cli, write_tum_folder

Z = 1.2  # the slice height the tests ask for


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(4, width=160, height=120, seed=4)
    root = tmp_path_factory.mktemp("tum_like")
    return root, write_tum_folder(root, seq), seq


@pytest.fixture(scope="module")
def built(folder, tmp_path_factory):
    """``ihgmm map --free-space`` run once: (output, picture, stdout)."""
    import subprocess
    import sys

    root, camera, _ = folder
    out = tmp_path_factory.mktemp("map") / "map.ihgm"
    args = ["map", str(root), "-o", str(out), "--free-space", "--slice-height", str(Z)]
    run = subprocess.run(
        [sys.executable, "-m", "sklearn_ihgmm", *args, "--no-refit", *camera],
        capture_output=True,
        text=True,
    )
    assert run.returncode == 0, run.stderr
    return out, out.with_suffix(".png"), run.stdout


def test_the_map_file_holds_the_frames_free_space(folder, built):
    from sklearn_ihgmm import IHGaussianMixture
    from sklearn_ihgmm.camera import Intrinsics
    from sklearn_ihgmm.depth import DepthMapTransformer
    from sklearn_ihgmm.maps.free_space import free_space_gaussians

    _, _, seq = folder
    out, _, text = built
    gmap = GaussianMixtureMap.from_bytes(out.read_bytes())
    assert gmap.n_free_components_ > 0
    assert (
        f"4 frames -> {gmap.n_components_} components and {gmap.n_free_components_} "
        f"free-space components, {out.stat().st_size} bytes (float32)"
    ) in text
    # the map of the Python API: camera-frame fits posed, each frame's free space
    cam = Intrinsics(seq.fx, seq.fy, seq.cx, seq.cy, seq.depth_scale)
    ref = GaussianMixtureMap()
    for depth, pose in zip(seq.depth, seq.poses):
        points = DepthMapTransformer.from_intrinsics(cam).fit_transform(depth)
        free = free_space_gaussians(depth, cam, pose=pose)
        ref.add(IHGaussianMixture().fit(points).apply_pose(pose), free_space=free)
    np.testing.assert_array_equal(gmap._kinds, ref._kinds)
    np.testing.assert_allclose(gmap.free_means_, ref.free_means_, atol=1e-5)
    np.testing.assert_allclose(gmap.free_masses_, ref.free_masses_, rtol=1e-6)
    np.testing.assert_allclose(gmap.means_, ref.means_, atol=1e-5)


def _colour_counts(panel):
    """Pixels of the slice's three colours in an RGB array (n, m, 3)."""
    from sklearn_ihgmm.plotting import OCCUPANCY_COLOURS

    rgb = panel[..., :3].astype(int)
    return [
        int(np.all(np.abs(rgb - 255 * np.array(c)) <= 1.5, axis=2).sum()) for c in OCCUPANCY_COLOURS
    ]


def test_the_picture_shows_the_slice_beside_the_ellipses(folder, built):
    from PIL import Image

    from sklearn_ihgmm.plotting import OCCUPANCY_COLOURS, occupancy_slice, plot_map_from_above

    out, picture, text = built
    assert f"picture of the map from above and its occupancy at z = {Z:.2f} m" in text
    with Image.open(picture) as image:
        rgb = np.asarray(image.convert("RGB"))
    right = rgb[:, rgb.shape[1] // 2 :]  # the slice's panel
    # the slice's area: the rows and columns of the unknown and occupied pixels
    dark = np.zeros(right.shape[:2], bool)
    for c in (OCCUPANCY_COLOURS[0], OCCUPANCY_COLOURS[2]):
        dark |= np.all(np.abs(right.astype(int) - 255 * np.array(c)) <= 1.5, axis=2)
    # (not the few grey pixels of the antialiased tick labels around it)
    rows = np.flatnonzero(dark.sum(1) > 0.2 * dark.sum(1).max())
    cols = np.flatnonzero(dark.sum(0) > 0.2 * dark.sum(0).max())
    area = right[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]
    unknown, free, occupied = np.array(_colour_counts(area)) / area.shape[0] / area.shape[1]
    # the map's own labels on the slice, over the extent of its picture from above
    gmap = GaussianMixtureMap.from_bytes(out.read_bytes())
    ax = plot_map_from_above(gmap, folder[2].poses).axes[0]  # the picture's limits
    labels = occupancy_slice(gmap, Z, [ax.get_xlim()[0], ax.get_ylim()[0]],
                             [ax.get_xlim()[1], ax.get_ylim()[1]], 0.02)  # fmt: skip
    shares = [float(np.mean(labels == k)) for k in (-1, 0, 1)]
    assert min(shares) > 0.005  # the slice holds all three
    assert min(unknown, free, occupied) > 0.005
    # the legend (about 4 % of it), the camera path and antialiased edges aside
    np.testing.assert_allclose([unknown, free, occupied], shares, atol=0.06)


def test_info_and_view_see_the_free_space(capsys, built, tmp_path):
    pytest.importorskip("viser", reason='needs the viewer extra: pip install ".[viewer]"')
    from .test_viewer import embedded_payload

    out, _, _ = built
    code, text, err = run_cli(capsys, "info", str(out))
    n_free = GaussianMixtureMap.from_bytes(out.read_bytes()).n_free_components_
    assert code == 0 and f"free space  {n_free} components" in text
    page = tmp_path / "map.html"
    code, _, err = run_cli(capsys, "view", str(out), "--html", str(page))
    assert code == 0, err
    assert b"/occupancy/z=" in embedded_payload(page.read_text())  # the map read back
    # a file without free space: a mixture, no occupancy layer
    code, _, err = run_cli(capsys, "info", str(out))
    plain = tmp_path / "plain.ihgm"
    plain.write_bytes(GaussianMixtureMap.from_bytes(out.read_bytes()).model_.to_bytes())
    code, text, _ = run_cli(capsys, "info", str(plain))
    assert code == 0 and "free space" not in text
    code, _, err = run_cli(capsys, "view", str(plain), "--html", str(page))
    assert code == 0 and b"/occupancy" not in embedded_payload(page.read_text())


def test_free_space_options_without_free_space_are_refused(capsys, folder, tmp_path):
    root, camera, _ = folder
    out = tmp_path / "m.ihgm"
    for option in (["--slice-height", "1.0"], ["--no-return-depth", "2"]):
        code, _, err = run_cli(capsys, "map", str(root), "-o", str(out), *option, *camera)
        assert code == 1 and "only apply to the free space: add --free-space" in err
        assert not out.exists()
    code, _, err = run_cli(capsys, "map", str(root), "-o", str(out), "--free-space",
                           "--slice-height", "nan", *camera)  # fmt: skip
    assert code == 1 and "--slice-height must be a finite height" in err and not out.exists()
    with pytest.raises(SystemExit) as exc:  # a depth of 0 carves nothing: a usage error
        run_cli(capsys, "map", str(root), "-o", str(out), "--free-space",
                "--no-return-depth", "0", *camera)  # fmt: skip
    assert exc.value.code == 2 and "must be a finite number above 0" in capsys.readouterr().err


def test_no_return_depth_carves_beyond_max_depth(capsys, folder, tmp_path):
    root, camera, _ = folder
    maps = []
    for extra in ([], ["--no-return-depth", "1.5"]):
        out = tmp_path / f"m{len(maps)}.ihgm"
        args = ["map", str(root), "-o", str(out), "--free-space", "--max-depth", "2.0"]
        code, _, err = run_cli(capsys, *args, "--picture", "", "--no-refit", *extra, *camera)
        assert code == 0, err
        maps.append(GaussianMixtureMap.from_bytes(out.read_bytes()))
    # pixels beyond 2 m now carve free space up to 1.5 m: more free mass
    assert maps[1].free_masses_.sum() > maps[0].free_masses_.sum()


def test_the_default_slice_is_the_median_height_of_the_free_space(capsys, folder, tmp_path):
    root, camera, _ = folder
    out = tmp_path / "m.ihgm"
    code, text, err = run_cli(capsys, "map", str(root), "-o", str(out), "--free-space",
                              "--no-refit", *camera)  # fmt: skip
    assert code == 0, err
    z = float(text.split("its occupancy at z = ")[1].split(" m")[0])
    gmap = GaussianMixtureMap.from_bytes(out.read_bytes())
    heights, masses = gmap.free_means_[:, 2], gmap.free_masses_
    # a weighted median: at most half the free mass below it, at most half above
    half = masses.sum() / 2
    assert masses[heights < z - 0.005].sum() <= half and masses[heights > z + 0.005].sum() <= half
