"""The viewer in a real headless Chromium: the page loads, the voxels appear and move, the noise
slider changes the running session's parameter as REST reads it back, and pause pauses.

One service (FastAPI on uvicorn in a thread, with the viewer, tmp data folder) and one browser
serve every test of this module; waits have deadlines, never bare sleeps for work to happen.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from tests.web import browser
from tests.web.service import LiveService

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        browser.chromium_missing() is not None, reason=str(browser.chromium_missing())
    ),
]

PAGE_TIMEOUT_S = 60.0
WORK_TIMEOUT_S = 30.0
FIRST_STEPS_TIMEOUT_S = 90.0
"""The first steps may wait for numba to load (or compile) the kernels."""
SESSION = {
    "robot": "inchworm",
    "controller": "tipi",
    "seed": 7,
    "parameters": {"control_interval_s": 0.25, "steps": 20_000, "noise": 0.2},
}


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveService]:
    with LiveService(Path(tmp_path_factory.mktemp("service"))) as live:
        yield live


@pytest.fixture(scope="module")
def session(service: LiveService) -> dict[str, Any]:
    created = service.api.post("/sessions", json=SESSION)
    assert created.status_code == 201, created.text
    session_id = created.json()["id"]
    started = service.api.post(f"/sessions/{session_id}/start")
    assert started.status_code == 200, started.text
    return started.json()


@pytest.fixture(scope="module")
def page(service: LiveService, session: dict[str, Any]) -> Iterator[Any]:
    driver = browser.open_chromium()
    try:
        driver.get(service.viewer.url)
        browser.wait_for(
            lambda: driver.find_elements("xpath", "//*[text()='noise']"),
            PAGE_TIMEOUT_S,
            "the viewer's GUI (the noise slider)",
        )
        browser.wait_for(
            lambda: service.viewer.session_id == session["id"], WORK_TIMEOUT_S, "the session view"
        )
        yield driver
    finally:
        browser.close_chromium(driver)


def state_of(service: LiveService, session_id: str) -> dict[str, Any]:
    answer = service.api.get(f"/sessions/{session_id}")
    assert answer.status_code == 200, answer.text
    return answer.json()


def test_the_page_shows_the_voxels_and_they_move(
    service: LiveService, session: dict[str, Any], page: Any
) -> None:
    browser.wait_for(
        lambda: state_of(service, session["id"])["steps_done"] >= 3, FIRST_STEPS_TIMEOUT_S, "steps"
    )
    browser.dismiss_notifications(page)

    def coloured_view() -> np.ndarray | None:
        image = browser.canvas_region(browser.screenshot(page))
        return image if browser.coloured_fraction(image) > 0.002 else None

    first = browser.wait_for(coloured_view, WORK_TIMEOUT_S, "coloured voxels on the canvas")
    first_positions = np.array(service.viewer._view.scene.voxels.batched_positions)

    def moved() -> bool:
        image = browser.canvas_region(browser.screenshot(page))
        changed = np.abs(image.astype(np.int16) - first).max(axis=2) > 40
        return bool(changed.sum() > 50)

    browser.wait_for(moved, WORK_TIMEOUT_S, "the rendered voxels to change", poll_s=0.5)
    # What the browser was sent moved too (the scene state behind the pixels).
    positions = np.array(service.viewer._view.scene.voxels.batched_positions)
    assert positions.shape == (72, 3)
    assert np.abs(positions - first_positions).max() > 1e-5


def test_the_noise_slider_changes_the_running_session(
    service: LiveService, session: dict[str, Any], page: Any
) -> None:
    from selenium.webdriver.common.keys import Keys

    box = page.find_element(
        "xpath",
        "//*[text()='noise']/ancestor::*[.//input][1]//input[contains(@class,'NumberInput-input')]",
    )
    box.send_keys(Keys.CONTROL, "a")
    box.send_keys("0.35", Keys.TAB)
    browser.wait_for(
        lambda: state_of(service, session["id"])["parameters"]["noise"] == pytest.approx(0.35),
        WORK_TIMEOUT_S,
        "noise = 0.35 over REST",
    )
    # And the other way round: a REST PATCH moves the slider (the same code path).
    patched = service.api.patch(f"/sessions/{session['id']}/parameters", json={"noise": 0.15})
    assert patched.status_code == 200, patched.text
    browser.wait_for(lambda: box.get_attribute("value") == "0.15", WORK_TIMEOUT_S, "slider 0.15")


def test_the_pause_button_pauses_the_session(
    service: LiveService, session: dict[str, Any], page: Any
) -> None:
    button = page.find_element("xpath", "//button[.//*[normalize-space()='pause']]")
    browser.wait_for(lambda: button.is_enabled(), WORK_TIMEOUT_S, "an enabled pause button")
    page.execute_script("arguments[0].click();", button)  # a toast may cover it: JS click
    browser.wait_for(
        lambda: state_of(service, session["id"])["state"] == "paused",
        WORK_TIMEOUT_S,
        "the session to pause",
    )
    paused_at = state_of(service, session["id"])["steps_done"]
    # At most the step in flight completes after a pause.
    browser.wait_for(
        lambda: service.viewer._view.playback.latest is not None, WORK_TIMEOUT_S, "frames"
    )
    assert state_of(service, session["id"])["steps_done"] <= paused_at + 1


def test_a_second_browser_tab_is_served_too(service: LiveService, page: Any) -> None:
    first_tab = page.current_window_handle
    page.switch_to.new_window("tab")
    try:
        page.get(service.viewer.url)
        browser.wait_for(
            lambda: service.viewer.client_count() >= 2, PAGE_TIMEOUT_S, "two connected browsers"
        )
        browser.wait_for(
            lambda: page.find_elements("xpath", "//*[text()='noise']"), PAGE_TIMEOUT_S, "its GUI"
        )
    finally:
        page.close()
        page.switch_to.window(first_tab)
