"""Take the documentation's screenshot of the time slider on a finished session.

    uv run python -m tests.web.screenshot_timeline [--steps 40] [--out docs]

Starts the service with its viewer on free ports (a temporary data folder), runs a TiPI
exploration of the inchworm (seed 3, 2 s steps) to its end, opens the viewer in headless
Chromium, sets the time slider back to the middle of the run and saves `viewer-timeline.png`.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from tests.web import browser
from tests.web.screenshot import SETTLE_S
from tests.web.service import LiveService

SLIDER_BOX = (
    "//*[text()='time (s)']/ancestor::*[.//input][1]//input[contains(@class,'NumberInput-input')]"
)


def main() -> None:
    """Take the screenshot."""
    from selenium.webdriver.common.keys import Keys

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=40, help="steps of the run")
    parser.add_argument("--out", type=Path, default=Path("docs"), help="folder to write to")
    args = parser.parse_args()
    problem = browser.chromium_missing()
    if problem:
        raise SystemExit(problem)
    with tempfile.TemporaryDirectory() as data_dir, LiveService(Path(data_dir)) as service:
        created = service.api.post(
            "/sessions",
            json={"robot": "inchworm", "seed": 3, "parameters": {"steps": args.steps}},
        )
        created.raise_for_status()
        session_id = created.json()["id"]
        service.api.post(f"/sessions/{session_id}/start").raise_for_status()
        browser.wait_for(
            lambda: service.api.get(f"/sessions/{session_id}").json()["state"] == "finished",
            60 + 3 * args.steps,
            "the run to finish",
            poll_s=0.5,
        )
        driver = browser.open_chromium(window=(1280, 1150))
        try:
            driver.get(service.viewer.url)
            box = browser.wait_for(
                lambda: driver.find_elements("xpath", SLIDER_BOX), 60, "the time slider"
            )[0]
            browser.dismiss_notifications(driver)
            middle = service.api.get(f"/sessions/{session_id}/steps").json()["data"]
            end_s = middle[len(middle) // 2]["time_s"]
            box.send_keys(Keys.CONTROL, "a")
            box.send_keys(f"{end_s:.2f}", Keys.TAB)
            browser.wait_for(
                lambda: not service.viewer._dashboard.timeline.live, 30, "the slider set"
            )
            time.sleep(SETTLE_S)  # let SwiftShader draw the pose
            args.out.mkdir(parents=True, exist_ok=True)
            driver.save_screenshot(str(args.out / "viewer-timeline.png"))
        finally:
            browser.close_chromium(driver)
    print(f"wrote {args.out / 'viewer-timeline.png'}")


if __name__ == "__main__":
    main()
