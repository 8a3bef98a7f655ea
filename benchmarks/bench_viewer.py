"""The viewer's cost: HTML bytes per component and frame time in headless Chromium.

For maps of ``--sizes`` synthetic components (spread over a 6 x 5 x 3 m room), each
drawn as splats and as ellipsoids, it writes the static page (:func:`export_html`),
opens it in Debian's Chromium with software WebGL (SwiftShader, no GPU) at 640x480,
moves the camera with a scroll event every animation frame for ``--seconds`` and
reports the median time between frames (what a person turning the map waits for)
and the file's size. SwiftShader renders on the CPU: a GPU is far faster, so these
are upper bounds. Needs the viewer extra, Playwright and ``apt-get install chromium``.

    python benchmarks/bench_viewer.py --sizes 1000 10000 100000
"""

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path

import _common  # noqa: F401  (one thread)
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from browser import ARGS, HIDE_NOTICES, camera_query, chromium_path, settle  # noqa: E402

from sklearn_ihgmm import IHGaussianMixture  # noqa: E402
from sklearn_ihgmm._mixture import fitted_from_params  # noqa: E402
from sklearn_ihgmm.viewer import export_html  # noqa: E402

MOVE = """async (ms) => {
  const canvas = document.querySelectorAll('canvas')[1];
  const times = [];
  const end = performance.now() + ms;
  let sign = 1;
  while (performance.now() < end) {
    canvas.dispatchEvent(new WheelEvent('wheel', {deltaY: 2 * sign, clientX: 320, clientY: 240,
                                                  bubbles: true, cancelable: true}));
    sign = -sign;
    await new Promise((r) => requestAnimationFrame(r));
    times.push(performance.now());
  }
  return times;
}"""


def room_map(n, seed=0):
    rng = np.random.default_rng(seed)
    means = rng.uniform([0, 0, 0], [6, 5, 3], size=(n, 3))
    A = rng.normal(scale=0.03 * (1000 / n) ** (1 / 3), size=(n, 3, 3))
    covs = A @ A.transpose(0, 2, 1) + 1e-6 * np.eye(3)
    return fitted_from_params(IHGaussianMixture, np.full(n, 1 / n), means, covs)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10_000, 100_000])
    parser.add_argument("--styles", nargs="+", default=["splats", "ellipsoids"])
    parser.add_argument("--seconds", type=float, default=4.0)
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    print(f"CPU: {_common.cpu_model()}; load average {os.getloadavg()}")
    tmp = Path(tempfile.mkdtemp())
    empty = tmp / "empty.html"
    start = time.perf_counter()
    export_html(room_map(1), empty)
    base = empty.stat().st_size
    print(f"one component: {base} bytes ({time.perf_counter() - start:.1f} s to export)")
    print(f"{'style':<11} {'components':>10} {'bytes':>10} {'bytes/comp':>10} {'export s':>8} "
          f"{'load s':>7} {'frame ms':>9} {'frames':>6}")  # fmt: skip
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(), args=ARGS)
        for style in args.styles:
            for n in args.sizes:
                path = tmp / f"{style}-{n}.html"
                start = time.perf_counter()
                export_html(room_map(n), path, style=style, n_sigma=2.0)
                seconds = time.perf_counter() - start
                size = path.stat().st_size
                page = browser.new_page(viewport={"width": 640, "height": 480})
                page.set_default_timeout(600_000)  # a software renderer, 10^5 Gaussians
                start = time.perf_counter()
                page.goto(path.as_uri() + camera_query((-3, -4, 5), (3, 2.5, 1.5)))
                page.add_style_tag(content=HIDE_NOTICES)
                page.wait_for_function("() => document.querySelectorAll('canvas').length >= 2")
                settle(page, timeout=300)
                load = time.perf_counter() - start
                times = np.array(page.evaluate(MOVE, 1000 * args.seconds))
                frame = float(np.median(np.diff(times))) if len(times) > 2 else float("nan")
                page.close()
                per = (size - base) / max(n - 1, 1)
                print(
                    f"{style:<11} {n:>10} {size:>10} {per:>10.1f} {seconds:>8.1f} {load:>7.1f} "
                    f"{frame:>9.1f} {len(times):>6}",
                    flush=True,
                )
        browser.close()
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
