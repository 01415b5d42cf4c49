"""`/docs` in a real headless Chromium with the network off (but for loopback): the page lists
the API's operations, every file it needs coming from the service itself."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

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
FETCH_SCRIPT = """
const done = arguments[arguments.length - 1];
fetch(arguments[0], {cache: 'no-store'}).then(r => done('status ' + r.status), e => done('failed'));
"""
"""Fetch a URL from the page; says `status N` or `failed` (no network)."""


@pytest.fixture(scope="module")
def offline_page(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[Any, LiveService]]:
    with LiveService(Path(tmp_path_factory.mktemp("service")), viewer_enabled=False) as service:
        driver = browser.open_chromium(flags=browser.OFFLINE_FLAGS)
        try:
            driver.set_script_timeout(30)
            driver.get(f"http://127.0.0.1:{service.settings.port}/docs")
            yield driver, service
        finally:
            browser.close_chromium(driver)


def test_the_browser_reaches_the_service_and_nothing_else(
    offline_page: tuple[Any, LiveService],
) -> None:
    driver, _ = offline_page
    assert driver.execute_async_script(FETCH_SCRIPT, "/health") == "status 200"
    # FastAPI's own docs page loads its script from here: offline, it would stay blank
    cdn = "https://cdn.jsdelivr.net/npm/swagger-ui-dist@5/swagger-ui-bundle.js"
    assert driver.execute_async_script(FETCH_SCRIPT, cdn) == "failed"


def test_docs_list_the_operations_offline(offline_page: tuple[Any, LiveService]) -> None:
    from selenium.webdriver.common.by import By

    driver, service = offline_page
    selector = '.opblock-get .opblock-summary-path[data-path="/sessions"]'
    found = browser.wait_for(
        lambda: driver.find_elements(By.CSS_SELECTOR, selector),
        PAGE_TIMEOUT_S,
        "the GET /sessions operation in Swagger UI",
    )
    assert found[0].is_displayed()
    shown = {
        (element.get_attribute("data-path") or "")
        for element in driver.find_elements(By.CSS_SELECTOR, ".opblock-summary-path")
    }
    # every path of the service's schema is listed (the docs' own routes are not in it)
    paths = set(service.api.get("/openapi.json").json()["paths"])
    assert paths <= shown, paths - shown
    assert not driver.find_elements(By.CSS_SELECTOR, ".errors-wrapper")  # no "unable to render"
