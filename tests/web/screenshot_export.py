"""Take the documentation's screenshot of the viewer's export folder after a video export.

    uv run python -m tests.web.screenshot_export [--steps 40] [--out docs]

Starts the service with its viewer (a temporary data folder), runs an inchworm TiPI exploration
of `--steps` steps (seed 3) to its end, opens the viewer in headless Chromium, opens the export
folder, asks for a GIF of steps 10..20, waits until the browser has the file, and saves
`viewer-export.png`.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from tests.web import browser
from tests.web.service import LiveService

SETTLE_S = 3.0
"""Let SwiftShader draw a few frames before the screenshot."""


def main() -> None:
    """Take the screenshot."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=40, help="steps of the run")
    parser.add_argument("--out", type=Path, default=Path("docs"), help="folder to write to")
    args = parser.parse_args()
    problem = browser.chromium_missing()
    if problem:
        raise SystemExit(problem)
    with tempfile.TemporaryDirectory() as data_dir, LiveService(Path(data_dir)) as service:
        created = service.api.post(
            "/sessions", json={"robot": "inchworm", "seed": 3, "parameters": {"steps": args.steps}}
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
        downloads = Path(data_dir) / "downloads"
        downloads.mkdir()
        driver = browser.open_chromium(window=(1280, 1150))
        try:
            driver.execute_cdp_cmd(
                "Page.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(downloads)}
            )
            driver.get(service.viewer.url)
            folder = browser.wait_for(
                lambda: driver.find_elements("xpath", "//*[normalize-space(text())='export']"),
                60,
                "the export folder",
            )[0]
            browser.dismiss_notifications(driver)
            folder.click()
            panel = service.viewer._dashboard.export
            panel.from_step.value = 10
            panel.to_step.value = 20
            panel.format.value = "gif"
            button = driver.find_element("xpath", "//button[normalize-space()='export video']")
            driver.execute_script("arguments[0].scrollIntoView({block: 'center'});", button)
            time.sleep(SETTLE_S)  # the values above reach the browser
            button.click()
            browser.wait_for(lambda: list(downloads.glob("*.gif")), 120, "the GIF", poll_s=0.5)
            note = browser.wait_for(
                lambda: driver.find_elements(
                    "xpath", "//*[starts-with(normalize-space(), 'sent ')]"
                ),
                30,
                "the note",
            )[-1]
            driver.execute_script("arguments[0].scrollIntoView({block: 'center'});", note)
            time.sleep(SETTLE_S)
            args.out.mkdir(parents=True, exist_ok=True)
            driver.save_screenshot(str(args.out / "viewer-export.png"))
        finally:
            browser.close_chromium(driver)
    print(f"wrote {args.out / 'viewer-export.png'}")


if __name__ == "__main__":
    main()
