"""The export folder in a real headless Chromium: "export video" and "PNG snapshot" render the
session on view on the server and the browser saves the files; the video decodes (PyAV) with
fps × recorded duration / speed + 1 frames, the snapshot with the renderer's size."""

from __future__ import annotations

import io
import tempfile
from pathlib import Path

import av
import pytest

from server.media import DEFAULT_SPEED
from tests.web import browser
from tests.web.service import LiveService

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        browser.chromium_missing() is not None, reason=str(browser.chromium_missing())
    ),
]

STEPS = 8
INTERVAL_S = 0.1
FPS = 25.0
TIMEOUT_S = 90.0


def downloaded(folder: Path, suffix: str) -> list[Path]:
    """Finished downloads of that type (Chromium writes `.crdownload` files until done)."""
    return sorted(folder.glob(f"*{suffix}"))


def decoded_frames(data: bytes) -> list:
    with av.open(io.BytesIO(data)) as container:
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]


def test_export_buttons_download_the_video_and_the_snapshot(tmp_path: Path) -> None:
    with LiveService(tmp_path / "data") as service:
        body = {
            "robot": "inchworm",
            "parameters": {"steps": STEPS, "control_interval_s": INTERVAL_S},
        }
        session_id = service.api.post("/sessions", json=body).json()["id"]
        service.api.post(f"/sessions/{session_id}/start").raise_for_status()
        browser.wait_for(
            lambda: service.api.get(f"/sessions/{session_id}").json()["state"] == "finished",
            TIMEOUT_S,
            "the run to finish",
        )
        downloads = Path(tempfile.mkdtemp(dir=tmp_path))
        driver = browser.open_chromium()
        try:
            driver.execute_cdp_cmd(
                "Page.setDownloadBehavior", {"behavior": "allow", "downloadPath": str(downloads)}
            )
            driver.get(service.viewer.url)
            browser.wait_for(
                lambda: service.viewer.session_id == session_id, TIMEOUT_S, "the session view"
            )
            folder = browser.wait_for(
                lambda: driver.find_elements("xpath", "//*[normalize-space(text())='export']"),
                TIMEOUT_S,
                "the export folder",
            )[0]
            browser.dismiss_notifications(driver)
            folder.click()
            button = browser.wait_for(
                lambda: [
                    b
                    for b in driver.find_elements(
                        "xpath", "//button[normalize-space()='export video']"
                    )
                    if b.is_displayed()
                ],
                TIMEOUT_S,
                "the export video button",
            )[0]
            driver.execute_script("arguments[0].scrollIntoView({block: 'center'});", button)
            button.click()
            (video,) = browser.wait_for(
                lambda: downloaded(downloads, ".mp4"), TIMEOUT_S, "the video"
            )
            frames = decoded_frames(video.read_bytes())
            assert len(frames) == round(STEPS * INTERVAL_S * FPS / DEFAULT_SPEED) + 1
            assert frames[0].shape == (480, 640, 3)
            snapshot = driver.find_element("xpath", "//button[normalize-space()='PNG snapshot']")
            driver.execute_script("arguments[0].scrollIntoView({block: 'center'});", snapshot)
            snapshot.click()
            (still,) = browser.wait_for(lambda: downloaded(downloads, ".png"), TIMEOUT_S, "the PNG")
            assert still.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
            assert decoded_frames(still.read_bytes())[0].shape == (480, 640, 3)
        finally:
            browser.close_chromium(driver)
