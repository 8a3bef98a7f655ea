"""The viewer as a person sees it: pages drawn by headless Chromium (software WebGL).

Each test opens a page at 640x480 with a fixed camera (viser's ``initialCamera*`` URL
parameters), waits until two screenshots in a row agree, then asserts what the
picture means. They skip, saying why, without Playwright or Chromium (``.ci/run``
installs both). ``IHGMM_VIEWER_SCREENSHOT=docs/_static/viewer.png`` makes the TUM
test save its picture there: the documentation's screenshot.
"""

import os
from pathlib import Path

import numpy as np
import pytest

from .browser import (
    ARGS,
    HEIGHT,
    WIDTH,
    camera_query,
    chromium_path,
    colour_mask,
    open_viewer,
    settle,
    why_no_browser,
)
from .conftest import shared_data_dir

pytest.importorskip("viser", reason='needs the viewer extra: pip install ".[viewer]"')
if why_no_browser():
    pytest.skip(why_no_browser(), allow_module_level=True)

from sklearn_ihgmm import IHGaussianMixture
from sklearn_ihgmm._mixture import fitted_from_params
from sklearn_ihgmm.viewer import export_html, show

pytestmark = pytest.mark.slow  # a page takes seconds to draw in software WebGL

RED, BLUE = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)
#: Looking at the origin from -y, z up: world x goes to the right of the picture.
FRONT = camera_query((0.0, -5.0, 0.0), (0.0, 0.0, 0.0))
#: From the same place, looking the other way: nothing of the scene in view.
AWAY = camera_query((0.0, -5.0, 0.0), (0.0, -10.0, 0.0))


@pytest.fixture(scope="module")
def browser():
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(), args=ARGS)
        yield browser
        browser.close()


def red_and_blue(xs=(-1.0, 1.0)):
    """Two round Gaussians on the x axis, the first red, the second blue."""
    means = np.c_[xs, np.zeros(2), np.zeros(2)]
    model = fitted_from_params(IHGaussianMixture, [0.5, 0.5], means, [0.04 * np.eye(3)] * 2)
    return model, np.array([RED, BLUE])


def centroid_x(mask):
    return float(np.nonzero(mask)[1].mean())


@pytest.fixture(scope="module")
def red_blue_page(tmp_path_factory):
    model, colours = red_and_blue()
    return export_html(model, tmp_path_factory.mktemp("page") / "rb.html", color=colours)


def test_red_gaussian_left_of_blue_one_and_no_request_leaves_the_file(browser, red_blue_page):
    requests = []
    page, picture = open_viewer(browser, red_blue_page.as_uri() + FRONT, on_request=requests.append)
    text = page.inner_text("body")
    page.close()
    assert "WebGL unavailable" not in text
    red, blue = colour_mask(picture, (255, 0, 0)), colour_mask(picture, (0, 0, 255))
    assert red.sum() > 200 and blue.sum() > 200, (red.sum(), blue.sum())
    assert centroid_x(red) < WIDTH / 2 < centroid_x(blue)
    # the page loads nothing from a network: its own file and in-memory data only
    assert {url.split(":", 1)[0] for url in requests} <= {"file", "data", "blob"}, requests


def test_scene_out_of_view_shows_no_gaussian_colour(browser, red_blue_page):
    page, picture = open_viewer(browser, red_blue_page.as_uri() + AWAY)
    page.close()
    assert colour_mask(picture, (255, 0, 0)).sum() == 0
    assert colour_mask(picture, (0, 0, 255)).sum() == 0


def test_live_viewer_layer_switched_off_changes_the_picture(browser):
    model, colours = red_and_blue()
    with show(model, color=colours, port=0) as viewer:
        page, before = open_viewer(browser, viewer.url + FRONT)
        viewer.controls["Gaussians"].value = False
        after = settle(page, stable_for=2.0)
        page.close()
    scene = np.s_[100:400, 100:540]  # the live page's axes gizmo (red, green, blue) is outside
    assert colour_mask(before[scene], (255, 0, 0)).sum() > 200
    assert colour_mask(after[scene], (255, 0, 0)).sum() == 0
    assert colour_mask(after[scene], (0, 0, 255)).sum() == 0


def tum_view(pose):
    """Behind and above the first camera, looking where it looks (its image's up as up)."""
    R, t = pose[:3, :3], pose[:3, 3]
    return camera_query(t - 0.5 * R[:, 2] - 0.5 * R[:, 1], t + 1.5 * R[:, 2], -R[:, 1])


TUM = None if shared_data_dir() is None else shared_data_dir() / "tum_fr1_xyz"


@pytest.mark.skipif(TUM is None or not TUM.is_dir(), reason="needs ../shared/data/tum_fr1_xyz")
def test_tum_map_covers_a_sensible_share_of_the_canvas(browser, tmp_path):
    from sklearn_ihgmm import DepthMapTransformer, GaussianMixtureMap
    from sklearn_ihgmm.camera import Intrinsics
    from sklearn_ihgmm.io import read_tum_folder

    frames = read_tum_folder(TUM, max_frames=30)[::6]
    camera = Intrinsics.preset("tum_fr1")
    gmap = GaussianMixtureMap()
    for f in frames:
        points = DepthMapTransformer.from_intrinsics(camera).fit_transform(f.depth)
        gmap.add(IHGaussianMixture().fit(points).apply_pose(f.pose))
    poses = np.array([f.pose for f in frames])
    path = export_html(
        gmap, tmp_path / "tum.html", poses=poses, depth=frames[-1].depth, intrinsics=camera
    )
    query = tum_view(poses[0])
    page, picture = open_viewer(browser, path.as_uri() + query)
    page.close()
    background = np.all(picture >= 250, axis=-1)  # the page's white
    share = 1.0 - background.mean()
    assert 0.15 < share < 0.95, share  # the map fills a good part of the view, not all of it
    target = os.environ.get("IHGMM_VIEWER_SCREENSHOT")
    if target:
        from PIL import Image

        Image.fromarray(picture).save(Path(target))
    assert picture.shape == (HEIGHT, WIDTH, 3)


def test_map_of_100000_components_draws_its_level_of_detail(browser, tmp_path, rng):
    # 10^5 small Gaussians on a wall facing the camera, red left of x = 0, blue right:
    # the page draws 1,000 merged ones (a dotted wall, one dot a cell), and the picture
    # keeps the wall and its two colours in place
    n = 100_000
    means = np.c_[rng.uniform(-1.5, 1.5, n), np.zeros(n), rng.uniform(-1, 1, n)]
    model = fitted_from_params(
        IHGaussianMixture, np.full(n, 1 / n), means, np.tile(1e-5 * np.eye(3), (n, 1, 1))
    )
    colours = np.where(means[:, [0]] < 0, [RED], [BLUE])
    path = export_html(model, tmp_path / "big.html", color=colours)
    page, picture = open_viewer(browser, path.as_uri() + FRONT)
    text = page.inner_text("body")
    page.close()
    assert "WebGL unavailable" not in text
    red, blue = colour_mask(picture, (255, 0, 0)), colour_mask(picture, (0, 0, 255))
    assert red.sum() > 1000 and blue.sum() > 1000, (red.sum(), blue.sum())
    assert centroid_x(red) < WIDTH / 2 < centroid_x(blue)
