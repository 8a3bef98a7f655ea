"""Headless Chromium (Debian's, driven by Playwright) for the viewer's browser tests.

No browser is downloaded: :func:`chromium` launches ``/usr/bin/chromium`` (or
``$IHGMM_CHROMIUM``) with software WebGL (SwiftShader) and no background networking
(a machine without network makes Chromium wait on refused connections otherwise).
"""

import io
import os
import shutil
import time
from pathlib import Path

import numpy as np

WIDTH, HEIGHT = 640, 480
ARGS = [
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
#: viser's own notices (software WebGL, ...) sit over the canvas's top-left corner.
HIDE_NOTICES = ".mantine-Notifications-root, .mantine-Notification-root {display: none !important}"


def chromium_path():
    """The Chromium executable, or None."""
    path = os.environ.get("IHGMM_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
    return path if Path(path).is_file() else None


def why_no_browser():
    """None when the browser tests can run, else the reason they skip."""
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        return "needs Playwright for Python (pip install playwright; the test extra has it)"
    if chromium_path() is None:
        return "needs Chromium (apt-get install chromium; or set IHGMM_CHROMIUM)"
    return None


def camera_query(position, look_at, up=(0.0, 0.0, 1.0)):
    """viser's URL parameters of a fixed initial camera."""

    def vec(v):
        return ",".join(f"{float(x):g}" for x in v)

    return (
        f"?initialCameraPosition={vec(position)}&initialCameraLookAt={vec(look_at)}"
        f"&initialCameraUp={vec(up)}"
    )


def screenshot(page):
    """The page as an RGB uint8 array (H, W, 3)."""
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"))


def settle(page, timeout=120.0, interval=0.5, stable_for=0.0):
    """The picture once screenshots agree for ``stable_for`` seconds (at least two in a row)."""
    deadline = time.monotonic() + timeout
    previous, since = screenshot(page), time.monotonic()
    while time.monotonic() < deadline:
        time.sleep(interval)
        current = screenshot(page)
        if not np.array_equal(current, previous):
            previous, since = current, time.monotonic()
        elif time.monotonic() - since >= stable_for:
            return current
    raise TimeoutError(f"the page did not settle within {timeout} s")


def open_viewer(browser, url, *, on_request=None):
    """A 640x480 page of the viewer at ``url``, drawn and settled: (page, picture).

    viser 1.1 in headless Chromium draws splats reliably only once the camera has been
    moved by the pointer: a drag of two pixels and back (a turn of a fraction of a
    degree) does it. ``on_request`` is called with the URL of every request the page
    makes.
    """
    page = browser.new_page(viewport={"width": WIDTH, "height": HEIGHT})
    page.set_default_timeout(120_000)  # software WebGL on a busy machine
    if on_request is not None:
        page.on("request", lambda request: on_request(request.url))
    page.goto(url)
    page.add_style_tag(content=HIDE_NOTICES)
    page.wait_for_function("() => document.querySelectorAll('canvas').length >= 2")
    settle(page)
    nudge(page)
    return page, settle(page, stable_for=2.0)


def nudge(page):
    """Drag the camera two pixels and back."""
    page.mouse.move(WIDTH / 2, HEIGHT / 2)
    page.mouse.down()
    page.mouse.move(WIDTH / 2 + 2, HEIGHT / 2, steps=2)
    page.mouse.move(WIDTH / 2, HEIGHT / 2, steps=2)
    page.mouse.up()


def colour_mask(rgb, colour, tol=60):
    """Pixels within ``tol`` (per channel) of an RGB colour."""
    return np.all(np.abs(rgb.astype(int) - np.asarray(colour)) <= tol, axis=-1)
