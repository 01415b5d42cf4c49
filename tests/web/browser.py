"""Headless Chromium (Debian's `chromium` and `chromedriver`) driven by selenium, set up the way
viser renders under software WebGL (see specs/viewer.md §3.3), and what the tests read off it."""

from __future__ import annotations

import io
import shutil
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, TypeVar

import numpy as np

if TYPE_CHECKING:
    from selenium.webdriver import Chrome as WebDriver

CHROMIUM = Path("/usr/bin/chromium")
CHROMEDRIVER = Path("/usr/bin/chromedriver")
WINDOW = (1280, 800)
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--enable-unsafe-swiftshader",  # software WebGL on purpose (not the deprecated fallback)
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
)
OFFLINE_FLAGS = ("--proxy-server=http://127.0.0.1:9", "--proxy-bypass-list=127.0.0.1;localhost")
"""Network off but for loopback: every other address goes through a proxy that is not there
(port 9, discard, has no listener), so the request fails as it would on a machine offline."""
SATURATION = 60
"""A pixel is "coloured" when its largest and smallest channels differ by more than this."""

T = TypeVar("T")


def chromium_missing() -> str | None:
    """Why the browser tests cannot run here, or None."""
    for path in (CHROMIUM, CHROMEDRIVER):
        if not path.exists():
            return f"{path} is absent: apt-get install -y chromium chromium-driver (.ci/run does)"
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "selenium is not installed (uv sync --group dev)"
    return None


def open_chromium(window: tuple[int, int] = WINDOW, flags: tuple[str, ...] = ()) -> WebDriver:
    """A headless Chromium with a profile folder of its own (removed by `close_chromium`), with
    `flags` besides `CHROMIUM_FLAGS` (e.g. `OFFLINE_FLAGS`)."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = str(CHROMIUM)
    profile = tempfile.mkdtemp(prefix="voxplore-chromium-")
    for flag in (
        *CHROMIUM_FLAGS,
        *flags,
        f"--user-data-dir={profile}",
        f"--window-size={window[0]},{window[1]}",
    ):
        options.add_argument(flag)
    # The driver path is given so that Selenium Manager never tries to download one.
    driver = webdriver.Chrome(options=options, service=Service(str(CHROMEDRIVER)))
    driver.voxplore_profile = profile  # type: ignore[attr-defined]
    return driver


def close_chromium(driver: WebDriver) -> None:
    """Quit the browser and remove its profile."""
    profile = getattr(driver, "voxplore_profile", None)
    driver.quit()
    if profile:
        shutil.rmtree(profile, ignore_errors=True)


def wait_for(
    condition: Callable[[], T | None], timeout_s: float, what: str, poll_s: float = 0.1
) -> T:
    """Poll `condition` until it returns neither None, False nor an empty sequence; fail after
    `timeout_s` with `what`."""
    deadline = time.monotonic() + timeout_s
    while True:
        value = condition()
        if value is not None and value is not False and not _empty(value):
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s:.0f} s waiting for {what}")
        time.sleep(poll_s)


def _empty(value: object) -> bool:
    return isinstance(value, list | tuple) and not value


def dismiss_notifications(driver: WebDriver) -> None:
    """Close viser's toasts (the "software WebGL" one covers the top-left of the canvas)."""
    driver.execute_script(
        "document.querySelectorAll('[class*=\"Notification-closeButton\"]')"
        ".forEach(b => b.click());"
    )


def screenshot(driver: WebDriver) -> np.ndarray:
    """The page as an (h, w, 3) uint8 image."""
    from PIL import Image

    png = driver.get_screenshot_as_png()
    return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))


def coloured_fraction(image: np.ndarray) -> float:
    """Fraction of strongly coloured pixels (the voxels against a grey and white scene)."""
    channels = image.astype(np.int16)
    return float(np.mean(channels.max(axis=2) - channels.min(axis=2) > SATURATION))


def canvas_region(image: np.ndarray, panel_width: int = 420) -> np.ndarray:
    """The 3-D view: the image left of the control panel (docked on the right)."""
    return image[:, : max(1, image.shape[1] - panel_width)]
