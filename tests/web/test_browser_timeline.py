"""The issue's "done when" in a real headless Chromium: a finished session is on view, the time
slider is set (typed into its box) and dragged, and the voxels move to the recorded pose of
that time, compared with the pose stored for it.

What is drawn is read twice: the scene's voxel transforms (what viser sends the browser) must
equal the stored pose, and the canvas's pixels must change when the slider moves.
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
WORK_TIMEOUT_S = 60.0
STEPS = 8
INTERVAL_S = 0.5
SESSION = {
    "robot": "inchworm",
    "controller": "sine",  # large, known motor swings: the poses and tints differ step to step
    "seed": 5,
    "parameters": {"control_interval_s": INTERVAL_S, "steps": STEPS, "sensor_scaling": "fixed"},
}
SLIDER_BOX = (
    "//*[text()='time (s)']/ancestor::*[.//input][1]//input[contains(@class,'NumberInput-input')]"
)


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveService]:
    with LiveService(Path(tmp_path_factory.mktemp("service"))) as live:
        yield live


@pytest.fixture(scope="module")
def finished(service: LiveService) -> str:
    created = service.api.post("/sessions", json=SESSION)
    assert created.status_code == 201, created.text
    session_id = created.json()["id"]
    assert service.api.post(f"/sessions/{session_id}/start").status_code == 200
    browser.wait_for(
        lambda: service.api.get(f"/sessions/{session_id}").json()["state"] == "finished",
        WORK_TIMEOUT_S + 60,  # the first steps may wait for numba to load the kernels
        "the session to finish",
        poll_s=0.2,
    )
    return session_id


@pytest.fixture(scope="module")
def page(service: LiveService, finished: str) -> Iterator[Any]:
    driver = browser.open_chromium()
    try:
        driver.get(service.viewer.url)
        browser.wait_for(
            lambda: driver.find_elements("xpath", SLIDER_BOX), PAGE_TIMEOUT_S, "the time slider"
        )
        browser.wait_for(
            lambda: service.viewer.session_id == finished, WORK_TIMEOUT_S, "the session view"
        )
        browser.dismiss_notifications(driver)
        yield driver
    finally:
        browser.close_chromium(driver)


def recorded(service: LiveService, session_id: str, step: int) -> dict[str, Any]:
    """The stored frames of one step, over REST (the independent record of the pose)."""
    answer = service.api.get(
        f"/sessions/{session_id}/recording", params={"from_step": step, "to_step": step}
    )
    assert answer.status_code == 200, answer.text
    return answer.json()


def drawn(service: LiveService) -> np.ndarray:
    view = service.viewer._view
    assert view is not None
    return np.asarray(view.scene.voxels.batched_positions, dtype=np.float64)


def canvas(page: Any) -> np.ndarray:
    return browser.canvas_region(browser.screenshot(page)).astype(np.int16)


def coloured_canvas(page: Any) -> np.ndarray | None:
    image = canvas(page)
    return image if browser.coloured_fraction(image.astype(np.uint8)) > 0.002 else None


def test_setting_the_slider_to_a_step_moves_the_voxels_to_its_recorded_pose(
    service: LiveService, finished: str, page: Any
) -> None:
    from selenium.webdriver.common.keys import Keys

    last = recorded(service, finished, STEPS)
    browser.wait_for(
        lambda: np.allclose(drawn(service), last["voxel_position_m"][-1], atol=1e-5),
        WORK_TIMEOUT_S,
        "the finished session's last pose",
    )
    before = browser.wait_for(lambda: coloured_canvas(page), WORK_TIMEOUT_S, "the voxels drawn")
    step = 2
    frames = recorded(service, finished, step)
    end_s = frames["time_s"][-1]
    box = page.find_element("xpath", SLIDER_BOX)
    box.send_keys(Keys.CONTROL, "a")
    box.send_keys(f"{end_s:.2f}", Keys.TAB)

    # The scene is sent the stored pose of the end of step 2 (float32 on the wire; the
    # stored pose is itself within its quantisation bound of the simulated one).
    target = np.array(frames["voxel_position_m"][-1])
    browser.wait_for(
        lambda: np.allclose(drawn(service), target, rtol=0, atol=2e-7),
        WORK_TIMEOUT_S,
        "the voxels at the recorded pose of step 2",
    )
    assert not service.viewer._dashboard.timeline.live
    assert np.abs(target - np.array(last["voxel_position_m"][-1])).max() > 1e-5  # it moved

    def repainted() -> bool:
        changed = np.abs(canvas(page) - before).max(axis=2) > 40
        return bool(changed.sum() > 50)

    browser.wait_for(repainted, WORK_TIMEOUT_S, "the canvas to show the other pose", poll_s=0.5)


def test_dragging_the_slider_shows_the_recorded_frame_it_lands_on(
    service: LiveService, finished: str, page: Any
) -> None:
    from selenium.webdriver.common.action_chains import ActionChains

    timeline = service.viewer._dashboard.timeline
    timeline.go_live()
    end_s = recorded(service, finished, STEPS)["time_s"][-1]
    box = page.find_element("xpath", SLIDER_BOX)
    browser.wait_for(
        lambda: abs(float(box.get_attribute("value") or "nan") - end_s) < 0.01,
        WORK_TIMEOUT_S,
        "the browser's slider at the live end",
    )
    thumb = page.find_element(
        "xpath", "//*[text()='time (s)']/ancestor::*[.//input][1]//*[contains(@class,'thumb')]"
    )
    track = thumb.find_element("xpath", "./ancestor::*[contains(@class,'Slider-root')][1]")
    width = track.size["width"]
    # Drag the thumb from the live end (the right) to a third of the track (offsets from the
    # track's centre).
    ActionChains(page).click_and_hold(thumb).move_to_element_with_offset(
        track, -width // 6, 0
    ).release().perform()
    browser.wait_for(lambda: not timeline.live, WORK_TIMEOUT_S, "the drag to leave live mode")
    landed_s = timeline.time_s
    assert 0.0 < landed_s < STEPS * INTERVAL_S * 0.8
    # The frame nearest where the drag landed, from the stored recording of every step.
    everything = service.api.get(f"/sessions/{finished}/recording").json()
    nearest = int(np.argmin(np.abs(np.array(everything["time_s"]) - landed_s)))
    target = np.array(everything["voxel_position_m"][nearest])
    browser.wait_for(
        lambda: np.allclose(drawn(service), target, rtol=0, atol=2e-7),
        WORK_TIMEOUT_S,
        f"the voxels at the recorded frame nearest {landed_s:.2f} s",
    )
    # And the "live" button brings back the newest pose.
    button = page.find_element("xpath", "//button[.//*[normalize-space()='live']]")
    page.execute_script("arguments[0].click();", button)
    browser.wait_for(lambda: timeline.live, WORK_TIMEOUT_S, "live mode again")
