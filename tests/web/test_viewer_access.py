"""The viewer's port under the origin rule and the token: a foreign page cannot open its
websocket, and with a token configured a browser is view-only until it unlocks (a real Chromium
proves a locked viewer cannot start a session)."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from websockets.exceptions import InvalidStatus
from websockets.sync.client import connect

from tests.web import browser
from tests.web.service import LiveService

TOKEN = "lab-token-42"
AUTH = {"Authorization": f"Bearer {TOKEN}"}
VISER_PROTOCOL = "viser-v1.1.1"
PAGE_TIMEOUT_S = 60.0
WORK_TIMEOUT_S = 30.0
FIRST_STEPS_TIMEOUT_S = 90.0


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveService]:
    with LiveService(Path(tmp_path_factory.mktemp("locked")), api_token=TOKEN) as live:
        yield live


def viewer_socket(service: LiveService) -> str:
    return f"ws://127.0.0.1:{service.viewer.port}/"


def test_a_foreign_page_cannot_open_the_viewers_websocket(service: LiveService) -> None:
    with pytest.raises(InvalidStatus) as refused:
        connect(
            viewer_socket(service),
            origin="http://evil.example",  # type: ignore[arg-type]
            subprotocols=[VISER_PROTOCOL],  # type: ignore[list-item]
            open_timeout=WORK_TIMEOUT_S,
        )
    assert refused.value.response.status_code == 403
    own = f"http://127.0.0.1:{service.viewer.port}"
    with connect(
        viewer_socket(service),
        origin=own,  # type: ignore[arg-type]
        subprotocols=[VISER_PROTOCOL],  # type: ignore[list-item]
        open_timeout=WORK_TIMEOUT_S,
    ) as socket:
        assert socket.subprotocol == VISER_PROTOCOL


def test_a_foreign_host_name_gets_no_viewer_page(service: LiveService) -> None:
    url = f"http://127.0.0.1:{service.viewer.port}/"
    assert httpx.get(url, headers={"Host": "evil.example"}).status_code == 403
    assert httpx.get(url).status_code == 200


@pytest.mark.slow
@pytest.mark.skipif(browser.chromium_missing() is not None, reason=str(browser.chromium_missing()))
def test_a_locked_viewer_cannot_start_a_session_until_it_is_unlocked(
    service: LiveService,
) -> None:
    created = service.api.post(
        "/sessions",
        json={"robot": "inchworm", "parameters": {"control_interval_s": 0.25, "steps": 50}},
        headers=AUTH,
    )
    assert created.status_code == 201, created.text
    session_id = created.json()["id"]
    driver = browser.open_chromium()
    try:
        driver.get(service.viewer.url)
        browser.wait_for(
            lambda: driver.find_elements("xpath", "//*[text()='API token']"),
            PAGE_TIMEOUT_S,
            "the unlock field",
        )
        browser.wait_for(
            lambda: service.viewer.session_id == session_id, WORK_TIMEOUT_S, "the session view"
        )
        start = button(driver, "start")
        browser.wait_for(lambda: start.is_enabled(), WORK_TIMEOUT_S, "an enabled start button")
        driver.execute_script("arguments[0].click();", start)
        browser.wait_for(
            lambda: driver.find_elements("xpath", "//*[contains(text(), 'This viewer is locked')]"),
            WORK_TIMEOUT_S,
            "the view-only notice",
        )
        assert state(service, session_id) == "created"

        browser.wait_for(lambda: unlock(driver), WORK_TIMEOUT_S, "the unlocked message")
        driver.execute_script("arguments[0].click();", button(driver, "start"))
        browser.wait_for(
            lambda: state(service, session_id) in ("running", "finished"),
            FIRST_STEPS_TIMEOUT_S,
            "the session to start once unlocked",
        )
    finally:
        browser.close_chromium(driver)


def unlock(driver: Any) -> bool:
    """Type the token and press unlock; True once the panel says it is unlocked. A click that
    reaches the server before the typed text (a busy machine) reads as a wrong token: the field
    is cleared, so the next poll types it again."""
    from selenium.webdriver.common.keys import Keys

    if driver.find_elements("xpath", "//*[contains(text(), 'Unlocked')]"):
        return True
    field = driver.find_element("xpath", "//*[text()='API token']/ancestor::*[.//input][1]//input")
    if not field.get_attribute("value"):
        field.send_keys(TOKEN, Keys.TAB)  # the tab commits the text before the click
        driver.execute_script("arguments[0].click();", button(driver, "unlock"))
    return False


def button(driver: Any, label: str) -> Any:
    return driver.find_element("xpath", f"//button[.//*[normalize-space()='{label}']]")


def state(service: LiveService, session_id: str) -> str:
    return service.api.get(f"/sessions/{session_id}").json()["state"]
