"""Take the documentation's screenshot of the viewer's robot upload.

    uv run python -m tests.web.screenshot_upload [--out docs]

Starts the service with its viewer (a temporary data folder), opens it in headless Chromium,
uploads the legged robot's packaged file with equilibrium mode switched on (which voxplore warns
about) as `walker.vxa` through the panel's *upload robot file* button, waits for the session the
panel creates on it, starts it, and saves `viewer-upload.png` once it has taken a few steps.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from sim.robots import robot_file
from tests.web import browser
from tests.web.service import LiveService

SETTLE_S = 3.0
"""Let SwiftShader draw a few frames before the screenshot."""


def main() -> None:
    """Take the screenshot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs"), help="folder to write to")
    args = parser.parse_args()
    problem = browser.chromium_missing()
    if problem:
        raise SystemExit(problem)
    with tempfile.TemporaryDirectory() as folder, LiveService(Path(folder) / "data") as service:
        walker = Path(folder) / "walker.vxa"
        text = robot_file("legged").replace(
            "<Collisions>",
            "<EquilibriumMode><EquilibriumModeEnabled>1</EquilibriumModeEnabled></EquilibriumMode>"
            "<Collisions>",
        )
        walker.write_text(text, encoding="iso-8859-1")
        driver = browser.open_chromium()
        try:
            driver.get(service.viewer.url)
            browser.wait_for(
                lambda: driver.find_elements("xpath", "//*[text()='noise']"), 60, "GUI"
            )
            folder_title = driver.find_element(
                "xpath", "//*[normalize-space(text())='new session']"
            )
            driver.execute_script("arguments[0].click();", folder_title)
            picker = browser.wait_for(
                lambda: driver.find_elements("css selector", "input[type=file]"), 30, "picker"
            )[0]
            picker.send_keys(str(walker))
            session_id = browser.wait_for(lambda: service.viewer.session_id, 30, "the session")
            service.api.post(f"/sessions/{session_id}/start").raise_for_status()
            browser.wait_for(
                lambda: service.api.get(f"/sessions/{session_id}").json()["steps_done"] >= 3,
                180,
                "three steps",
            )
            browser.dismiss_notifications(driver)
            warning = driver.find_element("xpath", "//*[contains(text(), 'equilibrium mode')]")
            driver.execute_script("arguments[0].scrollIntoView({block: 'end'});", warning)
            time.sleep(SETTLE_S)  # a screenshot script, not a test: let the frames draw
            args.out.mkdir(parents=True, exist_ok=True)
            driver.save_screenshot(str(args.out / "viewer-upload.png"))
            print(args.out / "viewer-upload.png")
        finally:
            browser.close_chromium(driver)


if __name__ == "__main__":
    main()
