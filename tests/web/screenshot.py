"""Take the documentation's screenshots of the viewer with an inchworm mid-exploration.

    uv run python -m tests.web.screenshot [--steps 100] [--noise 0.1] [--out docs]

Starts the service with its viewer on free ports (a temporary data folder), starts a TiPI
exploration of the inchworm with the default parameters (seed 3), opens the viewer in headless
Chromium, waits until the run is `--steps` steps in, and saves `viewer-plots.png` (the live plots
tab) and `viewer.png` (scene and controls).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path
from typing import TYPE_CHECKING

from tests.web import browser
from tests.web.service import LiveService

if TYPE_CHECKING:
    from selenium.webdriver import Chrome as WebDriver
    from selenium.webdriver.remote.webelement import WebElement

SETTLE_S = 3.0
"""Let SwiftShader draw a few frames (and uPlot its lines) before a screenshot."""


def tab(label: str, driver: WebDriver) -> WebElement:
    """A tab of the control panel."""
    return driver.find_element("xpath", f"//*[@role='tab'][normalize-space()='{label}']")


def main() -> None:
    """Take the screenshots."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=100, help="steps into the run")
    parser.add_argument("--noise", type=float, help="the session's sensor noise (default: its own)")
    parser.add_argument("--out", type=Path, default=Path("docs"), help="folder to write to")
    args = parser.parse_args()
    problem = browser.chromium_missing()
    if problem:
        raise SystemExit(problem)
    parameters = {} if args.noise is None else {"noise": args.noise}
    with tempfile.TemporaryDirectory() as data_dir, LiveService(Path(data_dir)) as service:
        created = service.api.post(
            "/sessions", json={"robot": "inchworm", "seed": 3, "parameters": parameters}
        )
        created.raise_for_status()
        session_id = created.json()["id"]
        service.api.post(f"/sessions/{session_id}/start").raise_for_status()
        driver = browser.open_chromium()
        try:
            driver.get(service.viewer.url)
            browser.wait_for(
                lambda: driver.find_elements("xpath", "//*[text()='noise']"), 60, "the GUI"
            )
            browser.dismiss_notifications(driver)
            # The plots tab stays open while the run goes on, so its plots draw as they grow.
            tab("Plots", driver).click()
            browser.wait_for(
                lambda: (
                    service.api.get(f"/sessions/{session_id}").json()["steps_done"] >= args.steps
                ),
                30 + 3 * args.steps,
                f"{args.steps} steps",
                poll_s=0.5,
            )
            args.out.mkdir(parents=True, exist_ok=True)
            driver.save_screenshot(str(args.out / "viewer-plots.png"))
            tab("Session", driver).click()
            time.sleep(SETTLE_S)
            driver.save_screenshot(str(args.out / "viewer.png"))
        finally:
            browser.close_chromium(driver)
    print(f"wrote {args.out / 'viewer.png'} and {args.out / 'viewer-plots.png'}")


if __name__ == "__main__":
    main()
