"""The viewer's cost: page bytes per component, time to write it, frame time in headless Chromium.

For maps of ``--sizes`` synthetic components (``--scene room``: random blobs filling a
6 x 5 x 3 m room; ``walls``: flat ones on its floor, ceiling and walls, as a map of
depth frames is), each
drawn as ``--styles`` with each ``--lods`` (``none``: every component; ``merge`` and
``heaviest``: :func:`export_html`'s ``level_of_detail`` at each ``--max-components``), it
writes the static page (:func:`export_html`, timed), opens it in Debian's Chromium with
software WebGL (SwiftShader, no GPU) at 640x480 and reports the median time between
animation frames in two states:

- ``orbit``: a pointer drags the camera round the map (a move every animation frame,
  back and forth) for ``--seconds`` (at least 4 frames): what a person turning the map
  waits for;
- ``still``: no input: viser renders on demand (and once a second when idle), so a
  cheap page shows the display's 16.7 ms, and a page whose frame takes over a second
  is never idle.

The configurations are interleaved over ``--repeats`` rounds (one page open at a time;
the machine is shared, so each figure is the median over rounds of each round's
median). Pages drawing more than ``--max-drawn-in-browser`` Gaussians are written and
measured for bytes only. SwiftShader renders on the CPU: a GPU is far faster, so the
frame times are upper bounds. Needs the viewer extra, Playwright and
``apt-get install chromium``.

    python benchmarks/bench_viewer.py --sizes 1000 10000 100000 --lods none merge heaviest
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
from sklearn_ihgmm.viewer import MAX_COMPONENTS, export_html  # noqa: E402

WIDTH, HEIGHT = 640, 480
#: Frame times (ms) of ``ms`` milliseconds (and at least ``min`` frames) of a pointer
#: dragging the camera round the map, one move an animation frame, back and forth.
ORBIT = """async ([ms, min]) => {
  const canvas = document.querySelectorAll('canvas')[1];
  const at = (x, buttons) => ({pointerId: 1, pointerType: 'mouse', isPrimary: true, button: 0,
                               buttons, clientX: x, clientY: 260, bubbles: true, cancelable: true});
  let x = 320, step = 6;
  canvas.dispatchEvent(new PointerEvent('pointerdown', at(x, 1)));
  const times = [performance.now()];
  const end = performance.now() + ms;
  while (performance.now() < end || times.length <= min) {
    x += step;
    if (Math.abs(x - 320) >= 120) step = -step;
    canvas.dispatchEvent(new PointerEvent('pointermove', at(x, 1)));
    await new Promise((r) => requestAnimationFrame(r));
    times.push(performance.now());
  }
  canvas.dispatchEvent(new PointerEvent('pointerup', at(x, 0)));
  return times;
}"""
#: The same with no input: viser renders on demand (and once a second when idle).
STILL = """async ([ms, min]) => {
  const times = [performance.now()];
  const end = performance.now() + ms;
  while (performance.now() < end || times.length <= min) {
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


def walls_map(n, seed=0):
    """``n`` flat Gaussians on the floor, ceiling and four walls of the same room (as a
    depth camera's map is): the surfaces a real map draws, not a volume of blobs."""
    rng = np.random.default_rng(seed)
    size = np.array([6.0, 5.0, 3.0])
    areas = np.array([size[1] * size[2], size[0] * size[2], size[0] * size[1]])
    axis = rng.choice(3, size=n, p=areas / areas.sum())  # the wall's normal
    means = rng.uniform(0, 1, size=(n, 3)) * size
    means[np.arange(n), axis] = rng.integers(0, 2, n) * size[axis]
    spread = 0.25 * np.sqrt(2 * areas.sum() / n)  # neighbours touch
    scales = np.full((n, 3), spread)
    scales[np.arange(n), axis] = 0.01  # 1 cm thick
    variances = (scales * rng.uniform(0.7, 1.3, (n, 3))) ** 2  # each its own size
    covs = variances[:, :, None] * np.eye(3)
    return fitted_from_params(IHGaussianMixture, np.full(n, 1 / n), means, covs)


SCENES = {"room": room_map, "walls": walls_map}


def frame_ms(page, seconds, orbit, min_frames=4):
    """Median time between animation frames while the pointer orbits (or not)."""
    times = np.array(page.evaluate(ORBIT if orbit else STILL, [1000 * seconds, min_frames]))
    return float(np.median(np.diff(times)))


def open_page(browser, path):
    page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
    page.set_default_timeout(900_000)  # a software renderer, 10^5 Gaussians
    start = time.perf_counter()
    page.goto(path.as_uri() + camera_query((-3, -4, 5), (3, 2.5, 1.5)))
    page.add_style_tag(content=HIDE_NOTICES)
    page.wait_for_function("() => document.querySelectorAll('canvas').length >= 2")
    settle(page, timeout=600)
    return page, time.perf_counter() - start


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[1000, 10_000, 100_000])
    parser.add_argument("--styles", nargs="+", default=["splats"])
    parser.add_argument("--scene", choices=sorted(SCENES), default="room")
    parser.add_argument("--lods", nargs="+", default=["none", "merge"],
                        choices=["none", "merge", "heaviest"])  # fmt: skip
    parser.add_argument("--max-components", type=int, nargs="+", default=[MAX_COMPONENTS])
    parser.add_argument("--seconds", type=float, default=4.0)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--max-drawn-in-browser", type=int, default=100_000)
    args = parser.parse_args()
    from playwright.sync_api import sync_playwright

    print(f"CPU: {_common.cpu_model()}; load average {os.getloadavg()}")
    tmp = Path(tempfile.mkdtemp())
    empty = tmp / "empty.html"
    export_html(room_map(1), empty)
    base = empty.stat().st_size
    print(f"one component: {base} bytes (viser's page)")
    pages = {}
    for style in args.styles:
        for n in args.sizes:
            for lod in args.lods:
                for budget in [None] if lod == "none" else args.max_components:
                    if budget is not None and n <= budget:
                        continue  # the same page as "none"
                    path = tmp / f"{style}-{n}-{lod}-{budget}.html"
                    gmm = SCENES[args.scene](n)
                    start = time.perf_counter()
                    export_html(gmm, path, style=style, n_sigma=2.0, max_components=budget,
                                level_of_detail="merge" if lod == "none" else lod)  # fmt: skip
                    seconds = time.perf_counter() - start
                    size = path.stat().st_size
                    pages[style, n, lod, budget or n] = dict(
                        path=path, export=seconds, size=size, load=[], orbit=[], still=[]
                    )
                    print(f"wrote {path.name}: {seconds:.1f} s, load {os.getloadavg()}",
                          flush=True)  # fmt: skip
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium_path(), args=ARGS)
        for _ in range(args.repeats):
            for key, rec in pages.items():
                if key[3] > args.max_drawn_in_browser:
                    continue
                page, load = open_page(browser, rec["path"])
                rec["load"].append(load)
                rec["orbit"].append(frame_ms(page, args.seconds, orbit=True))
                rec["still"].append(frame_ms(page, args.seconds, orbit=False))
                page.close()
                print(f"{key}: load {load:.1f} s, orbit {rec['orbit'][-1]:.1f} ms, "
                      f"still {rec['still'][-1]:.1f} ms; load average {os.getloadavg()}",
                      flush=True)  # fmt: skip
        browser.close()
    print(f"\n{'style':<11} {'components':>10} {'lod':>9} {'drawn':>7} {'bytes':>10} "
          f"{'B/comp':>7} {'write s':>7} {'load s':>7} {'orbit ms':>9} "
          f"{'still ms':>9}")  # fmt: skip
    for (style, n, lod, drawn), rec in pages.items():

        def med(values):
            return float(np.median(values)) if values else float("nan")

        per = (rec["size"] - base) / max(n - 1, 1)
        print(
            f"{style:<11} {n:>10} {lod:>9} {drawn:>7} {rec['size']:>10} {per:>7.1f} "
            f"{rec['export']:>7.1f} {med(rec['load']):>7.1f} {med(rec['orbit']):>9.1f} "
            f"{med(rec['still']):>9.1f}"
        )
    print(f"load average after: {os.getloadavg()}")


if __name__ == "__main__":
    main()
