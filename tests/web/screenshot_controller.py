"""Take the documentation's screenshot of the viewer's controller tab (heatmaps of C and A, the
channel plot and the legend) with an inchworm TiPI run.

    uv run python -m tests.web.screenshot_controller [--steps 120] [--out docs]

Starts the service with its viewer on free ports (a temporary data folder), runs a TiPI
exploration of the inchworm (seed 3, 0.25 s control interval) for `--steps` steps, opens the
viewer in headless Chromium on the Controller tab with the channel plot on ‖C‖, and saves
`viewer-controller.png`.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from tests.web import browser
from tests.web.screenshot import SETTLE_S, tab
from tests.web.service import LiveService

WINDOW = (1280, 1700)


def main() -> None:
    """Take the screenshot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=120, help="steps of the run")
    parser.add_argument("--channel", default="‖C‖ (Frobenius)", help="the channel plotted")
    parser.add_argument("--out", type=Path, default=Path("docs"), help="folder to write to")
    args = parser.parse_args()
    problem = browser.chromium_missing()
    if problem:
        raise SystemExit(problem)
    session = {
        "robot": "inchworm",
        "seed": 3,
        "parameters": {"control_interval_s": 0.25, "steps": args.steps},
    }
    with tempfile.TemporaryDirectory() as data_dir, LiveService(Path(data_dir)) as service:
        session_id = service.api.post("/sessions", json=session).json()["id"]
        service.api.post(f"/sessions/{session_id}/start").raise_for_status()
        browser.wait_for(
            lambda: service.api.get(f"/sessions/{session_id}").json()["state"] == "finished",
            60 + 3 * args.steps,
            "the run to finish",
            poll_s=0.5,
        )
        panel = service.viewer._dashboard.controller_panel  # type: ignore[union-attr]
        driver = browser.open_chromium(WINDOW)
        try:
            driver.get(service.viewer.url)
            browser.wait_for(
                lambda: driver.find_elements("xpath", "//*[@role='tab']"), 60, "the GUI"
            )
            browser.dismiss_notifications(driver)
            tab("Controller", driver).click()
            panel.channel.value = args.channel
            panel.window.value = "all"
            panel._replot()
            browser.wait_for(
                lambda: driver.find_elements("xpath", "//td[@data-row]"), 60, "the heatmaps"
            )
            time.sleep(SETTLE_S)
            args.out.mkdir(parents=True, exist_ok=True)
            driver.save_screenshot(str(args.out / "viewer-controller.png"))
        finally:
            browser.close_chromium(driver)
    print(f"wrote {args.out / 'viewer-controller.png'}")


if __name__ == "__main__":
    main()
