"""The viewer's robot upload in a real headless Chromium, with an API token configured: a locked
browser's upload is refused and stores nothing; once unlocked, uploading a `.vxa` in the panel
stores it (its warnings shown), lists it in the robot picker and creates a session on it."""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from sim.robots import robot_file
from tests.web import browser
from tests.web.service import LiveService
from tests.web.test_viewer_access import TOKEN, unlock

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(
        browser.chromium_missing() is not None, reason=str(browser.chromium_missing())
    ),
]

PAGE_TIMEOUT_S = 60.0
WORK_TIMEOUT_S = 30.0
AUTH = {"Authorization": f"Bearer {TOKEN}"}
BUILT_IN = ["inchworm", "legged", "non-bio-inspired"]


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveService]:
    with LiveService(Path(tmp_path_factory.mktemp("upload")), api_token=TOKEN) as live:
        yield live


@pytest.fixture
def walker(tmp_path: Path) -> Path:
    """The legged robot's file with equilibrium mode switched on, which voxplore warns about."""
    text = robot_file("legged").replace(
        "<Collisions>",
        "<EquilibriumMode><EquilibriumModeEnabled>1</EquilibriumModeEnabled></EquilibriumMode>"
        "<Collisions>",
    )
    path = tmp_path / "walker.vxa"
    path.write_text(text, encoding="iso-8859-1")
    return path


def robot_names(service: LiveService) -> list[str]:
    return [robot["name"] for robot in service.api.get("/robots").json()["data"]]


def sessions_on(service: LiveService, robot: str) -> list[dict[str, Any]]:
    listing = service.api.get("/sessions").json()["data"]
    return [session for session in listing if session["robot"] == robot]


def panel_says(driver: Any, text: str) -> bool:
    return bool(driver.find_elements("xpath", f"//*[contains(text(), {text!r})]"))


def test_uploading_a_vxa_in_the_panel_creates_a_session_on_it(
    service: LiveService, walker: Path
) -> None:
    expected = f"walker-{hashlib.sha256(walker.read_bytes()).hexdigest()[:8]}"
    driver = browser.open_chromium()
    try:
        driver.get(service.viewer.url)
        browser.wait_for(
            lambda: driver.find_elements("xpath", "//*[text()='API token']"),
            PAGE_TIMEOUT_S,
            "the unlock field",
        )
        folder = driver.find_element("xpath", "//*[normalize-space(text())='new session']")
        driver.execute_script("arguments[0].click();", folder)
        picker = browser.wait_for(
            lambda: driver.find_elements("css selector", "input[type=file]"),
            WORK_TIMEOUT_S,
            "the upload button's file input",
        )[0]
        assert picker.get_attribute("accept") == ".vxa,.vxc"

        picker.send_keys(str(walker))  # locked: refused before any of it is kept
        browser.wait_for(
            lambda: panel_says(driver, "upload refused: this viewer is locked"),
            WORK_TIMEOUT_S,
            "the refusal in the panel",
        )
        assert robot_names(service) == BUILT_IN

        browser.wait_for(lambda: unlock(driver), WORK_TIMEOUT_S, "the unlocked message")
        driver.execute_script("arguments[0].value = '';", picker)  # as viser's button does
        picker.send_keys(str(walker))
        created = browser.wait_for(
            lambda: sessions_on(service, expected), WORK_TIMEOUT_S, f"a session on {expected}"
        )
        assert len(created) == 1
        browser.wait_for(
            lambda: service.viewer.session_id == created[0]["id"],
            WORK_TIMEOUT_S,
            "the new session on view",
        )
        assert robot_names(service) == [*BUILT_IN, expected]
        robot = service.api.get(f"/robots/{expected}").json()
        assert robot["voxel_count"] == 73 and robot["cell_count"] == 4  # the legged robot
        assert len(robot["warnings"]) == 1 and "equilibrium mode" in robot["warnings"][0]
        browser.wait_for(
            lambda: panel_says(driver, "equilibrium mode") and panel_says(driver, expected),
            WORK_TIMEOUT_S,
            "the stored name and the warning in the panel",
        )
        options = service.viewer._dashboard.robot.options
        assert expected in options and service.viewer._dashboard.robot.value == expected
        # The session is on the uploaded robot, as REST sees it.
        assert re.fullmatch(r"[0-9a-f]+", created[0]["id"])
        assert service.api.get(f"/sessions/{created[0]['id']}").json()["robot"] == expected
    finally:
        browser.close_chromium(driver)
