"""The controller tab in a real headless Chromium: the heatmaps of a finished TiPI session
render with the stored values of C, typing a step into the step slider shows that step's C, and
the channel picker and its window are there."""

from __future__ import annotations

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

TIMEOUT_S = 90.0
"""The first steps may wait for numba to load (or compile) the kernels."""
SESSION = {
    "robot": "inchworm",
    "seed": 4,
    "parameters": {"control_interval_s": 0.1, "steps": 30},
}


def cell(page: Any, name: str, row: int, column: int) -> Any:
    """Heatmap cell (row, column) of "C" or "A" (C's table comes first)."""
    tables = page.find_elements("xpath", "//table[.//td[@data-row]]")
    table = tables[0 if name == "C" else 1]
    return table.find_element("css selector", f'td[data-row="{row}"][data-col="{column}"]')


def test_the_controller_tab_shows_the_stored_matrices_of_the_step_asked_for(
    tmp_path: Path,
) -> None:
    from selenium.webdriver.common.keys import Keys

    with LiveService(tmp_path) as service:
        session_id = service.api.post("/sessions", json=SESSION).json()["id"]
        service.api.post(f"/sessions/{session_id}/start").raise_for_status()
        browser.wait_for(
            lambda: service.api.get(f"/sessions/{session_id}").json()["state"] == "finished",
            TIMEOUT_S,
            "the session to finish",
            poll_s=0.5,
        )
        stored = service.api.get(f"/sessions/{session_id}/controller", params={"first": 1})
        matrices = {row["step"]: row for row in stored.json()["data"]}
        page = browser.open_chromium((1280, 1400))
        try:
            page.get(service.viewer.url)
            tab = browser.wait_for(
                lambda: page.find_elements(
                    "xpath", "//*[@role='tab'][normalize-space()='Controller']"
                ),
                TIMEOUT_S,
                "the Controller tab",
            )
            browser.dismiss_notifications(page)
            tab[0].click()
            browser.wait_for(
                lambda: page.find_elements("xpath", "//td[@data-row]"), TIMEOUT_S, "the heatmaps"
            )
            last = matrices[30]
            assert float(cell(page, "C", 0, 0).text) == pytest.approx(last["C"][0][0], abs=0.005)
            assert float(cell(page, "A", 5, 2).text) == pytest.approx(last["A"][5][2], abs=0.005)
            background = cell(page, "C", 0, 0).value_of_css_property("background-color")
            assert background.startswith("rgb") and background != "rgba(0, 0, 0, 0)"
            for label in ("channel", "window (steps)", "latest step", "colour range"):
                assert page.find_elements("xpath", f"//*[text()='{label}']"), label
            assert page.find_elements("xpath", "//*[contains(text(), 'Pattern key')]")

            box = page.find_element(
                "xpath",
                "//*[text()='step']/ancestor::*[.//input][1]"
                "//input[contains(@class,'NumberInput-input')]",
            )
            box.send_keys(Keys.CONTROL, "a")
            box.send_keys("22", Keys.TAB)
            browser.wait_for(
                lambda: "step 22" in page.find_element("tag name", "body").text.replace("*", ""),
                TIMEOUT_S,
                "step 22 on view",
            )
            wanted = matrices[22]["C"][1][4]
            assert float(cell(page, "C", 1, 4).text) == pytest.approx(wanted, abs=0.005)
        finally:
            browser.close_chromium(page)
