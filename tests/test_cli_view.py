"""``ihgmm view`` and the ``--html`` pages of ``ihgmm map`` and ``ihgmm compress``."""

import re
import sys

import numpy as np
import pytest

from .conftest import run_cli, write_tum_folder

pytest.importorskip("viser", reason='needs the viewer extra: pip install ".[viewer]"')

from .test_viewer import embedded_payload


@pytest.fixture(scope="module")
def folder(tmp_path_factory):
    from sklearn_ihgmm.datasets import make_depth_sequence

    seq = make_depth_sequence(3, width=160, height=120, seed=4)
    root = tmp_path_factory.mktemp("tum_like")
    return root, write_tum_folder(root, seq)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    from sklearn_ihgmm._estimator import IHGaussianMixture
    from sklearn_ihgmm._mixture import fitted_from_params

    root = tmp_path_factory.mktemp("files")
    paths = []
    for i in range(2):
        model = fitted_from_params(IHGaussianMixture, [1.0], [[i, 0.0, 0.0]], [0.01 * np.eye(3)])
        paths.append(root / f"m{i}.ihgm")
        paths[-1].write_bytes(model.to_bytes())
    return paths


def test_view_files_writes_one_page_with_a_node_per_map(capsys, tmp_path, files):
    page = tmp_path / "view.html"
    code, out, err = run_cli(capsys, "view", *map(str, files), "--html", str(page))
    assert code == 0, err
    assert re.search(rf"3-D page: {re.escape(str(page))} \({page.stat().st_size} bytes", out)
    payload = embedded_payload(page.read_text())
    assert b"/gaussians/map0" in payload and b"/gaussians/map1" in payload


def test_view_a_folder_draws_its_map_and_camera_path(capsys, tmp_path, folder):
    root, camera = folder
    page = tmp_path / "folder.html"
    code, out, err = run_cli(capsys, "view", str(root), "--html", str(page), *camera)
    assert code == 0, err
    payload = embedded_payload(page.read_text())
    assert b"/cameras/path" in payload and b"/points" in payload


def test_view_passes_the_level_of_detail(capsys, monkeypatch, tmp_path, files):
    import sklearn_ihgmm.viewer as viewer

    calls = []

    def export_html(obj, path, **kwargs):
        calls.append(kwargs)
        open(path, "wb").close()  # the command prints the page's size

    monkeypatch.setattr(viewer, "export_html", export_html)
    args = ("view", str(files[0]), "--html", str(tmp_path / "p.html"))
    run_cli(capsys, *args)
    run_cli(capsys, *args, "--max-components", "5", "--level-of-detail", "heaviest")
    assert [(kw["max_components"], kw["level_of_detail"]) for kw in calls] == [
        (1000, "merge"),
        (5, "heaviest"),
    ]


def test_view_serves_and_prints_the_url(capsys, monkeypatch, files):
    from sklearn_ihgmm.viewer import ViewerHandle

    served = []
    monkeypatch.setattr(ViewerHandle, "wait", lambda self: (served.append(self.url), self.stop()))
    code, out, err = run_cli(capsys, "view", str(files[0]))
    assert code == 0, err
    assert out.strip() == f"viewer at {served[0]} (Ctrl-C stops it)"
    assert served[0].startswith("http://127.0.0.1:")


def test_map_and_compress_write_pages(capsys, tmp_path, folder):
    root, camera = folder
    page = tmp_path / "map.html"
    args = ["map", str(root), "-o", str(tmp_path / "m.ihgm"), "--picture", "", "--no-refit"]
    code, out, err = run_cli(capsys, *args, "--html", str(page), *camera)
    assert code == 0, err
    assert b"/cameras/frame2" in embedded_payload(page.read_text())
    png = sorted((root / "depth").glob("*.png"))[0]
    page = tmp_path / "frame.html"
    out_file = tmp_path / "f.ihgm"
    code, out, err = run_cli(
        capsys, "compress", str(png), "-o", str(out_file), "--html", str(page), *camera
    )
    assert code == 0, err
    assert b"/points" in embedded_payload(page.read_text()) and out_file.is_file()


def test_view_errors_name_the_fix(capsys, monkeypatch, tmp_path, files, folder):
    code, out, err = run_cli(capsys, "view", str(folder[0]), str(files[0]), "--html", "x.html")
    assert code == 1 and "a folder or bag is viewed alone" in err
    code, out, err = run_cli(capsys, "view", str(tmp_path / "none.ihgm"))
    assert code == 1 and "no such file" in err
    monkeypatch.setitem(sys.modules, "viser", None)
    page = tmp_path / "p.html"
    code, out, err = run_cli(capsys, "view", str(files[0]), "--html", str(page))
    assert code == 1 and 'pip install "sklearn-ihgmm[viewer]"' in err and not page.exists()
