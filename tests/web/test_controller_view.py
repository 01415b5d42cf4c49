"""The controller views without a browser: the heatmap colours a cell by its value under the
stated colour map, the step slider shows the stored matrices of any step, the channel plot shows
the chosen channel's recorded values over the chosen window, and a baseline has no model."""

from __future__ import annotations

import re
from types import SimpleNamespace

import numpy as np
import pytest

from server.controller_matrices import ControllerMatrices
from server.frames import Frame
from server.schemas import SessionCreate
from server.sessions import SessionManager
from server.storage import StoredStep
from tests.web.browser import wait_for
from web.controller_view import heatmap_html
from web.viewer import Viewer

TIMEOUT_S = 15.0
STEPS = 150


def cell_colour(page: str, row: int, column: int) -> str:
    """The background of heatmap cell (row, column) in the HTML."""
    cell = re.search(rf'data-row="{row}" data-col="{column}"[^>]*background:(rgb\([^)]*\))', page)
    assert cell is not None, (row, column)
    return cell.group(1)


def known_matrix(step: int) -> np.ndarray:
    """A (3, 6) C with entries of known colour: −1 (the range's end), 0.25, 0, and a ramp."""
    matrix = np.full((3, 6), 0.01 * step / STEPS)
    matrix[0, 0], matrix[1, 4], matrix[2, 5] = -1.0, 0.25, 0.0
    return matrix


def test_a_cell_has_the_colour_of_its_value_under_the_stated_map() -> None:
    matrix = known_matrix(1)
    page = heatmap_html("C", matrix, ["a", "b", "<c>"], [f"s{j}" for j in range(6)], 1.0)
    # RdBu anchors: −1 → #2166ac, 0 → #f7f7f7, +1 → #b2182b; 0.25 is a quarter of the way
    # from #f7f7f7 to #b2182b: 247 − 0.25·69, 247 − 0.25·223, 247 − 0.25·204.
    assert cell_colour(page, 0, 0) == "rgb(33, 102, 172)"
    assert cell_colour(page, 2, 5) == "rgb(247, 247, 247)"
    assert cell_colour(page, 1, 4) == "rgb(230, 191, 196)"
    assert "&lt;c&gt;" in page and "<c>" not in page  # names from robot files are escaped
    assert "−1" in page and "+1" in page  # the colour bar states the range


def record_run(manager: SessionManager, session_id: str) -> list[StoredStep]:
    steps = []
    rng = np.random.default_rng(7)
    for step in range(1, STEPS + 1):
        stored = StoredStep(
            step=step,
            time_s=0.1 * step,
            motors=rng.uniform(-1, 1, 3),
            sensors=rng.normal(size=6),
            controller_input=np.zeros(6),
            stats={"tipi": 0.01 * step},
            com_position_m=np.zeros(3),
        )
        c = known_matrix(step)
        matrices = ControllerMatrices.of(c, c.T * 2.0, np.zeros(3), np.zeros(6))
        manager.storage.append_step(session_id, stored, {}, matrices=matrices)
        steps.append(stored)
    return steps


def test_the_slider_shows_any_step_and_the_picker_the_chosen_channel(
    manager: SessionManager,
) -> None:
    session = manager.create(SessionCreate(robot="inchworm", seed=1))
    steps = record_run(manager, session.id)
    manager.stop(session.id)
    viewer = Viewer(manager, manager.bus, port=0).start()
    browser = SimpleNamespace(client=object())  # an event from a browser
    try:
        panel = viewer._dashboard.controller_panel
        wait_for(lambda: f"step **{STEPS}**" in panel.status.content, TIMEOUT_S, "the last step")
        # auto range: max |C| = 1 → ±1; A = 2 Cᵀ → max |A| = 2 → ±2, so A[4, 1] = 0.5 is again
        # a quarter of the way to red.
        assert cell_colour(panel.c_map.content, 1, 4) == "rgb(230, 191, 196)"
        assert cell_colour(panel.a_map.content, 4, 1) == "rgb(230, 191, 196)"
        assert "±1" in panel.c_map.content and "±2" in panel.a_map.content

        panel.step_slider.value = 3
        panel._slid(browser)
        wait_for(lambda: "step **3**" in panel.status.content, TIMEOUT_S, "step 3")
        assert panel.latest.value is False
        assert "0.00" in panel.c_map.content  # 0.01·3/150 rounds to 0.00 in the cells

        panel.channel.value = "sensor: strain middle"
        panel.window.value = "100"
        panel._replot()
        x, y = panel.plot.data
        recorded = [s.sensors[4] for s in steps[-100:]]
        assert x.tolist() == list(range(STEPS - 99, STEPS + 1)) and y.tolist() == recorded
        panel.channel.value = "‖A‖ (Frobenius)"
        panel.window.value = "all"
        panel._replot()
        x, y = panel.plot.data
        assert x.size == STEPS
        assert y[-1] == pytest.approx(2.0 * np.linalg.norm(known_matrix(STEPS)), rel=1e-12)
    finally:
        viewer.stop()


def test_a_baseline_session_says_it_has_no_model(manager: SessionManager) -> None:
    sine = manager.create(SessionCreate(robot="inchworm", controller="sine", seed=1))
    viewer = Viewer(manager, manager.bus, port=0).start()
    try:
        panel = viewer._dashboard.controller_panel
        wait_for(lambda: "No model to show" in panel.status.content, TIMEOUT_S, "the notice")
        assert "sine" in panel.status.content and panel.c_map.content == ""
        assert sine.id == viewer._dashboard._session_id
    finally:
        viewer.stop()


def test_latest_step_follows_the_frames_of_a_running_session(manager: SessionManager) -> None:
    session = manager.create(SessionCreate(robot="inchworm", seed=1))
    steps = record_run(manager, session.id)
    viewer = Viewer(manager, manager.bus, port=0).start()
    try:
        panel = viewer._dashboard.controller_panel
        wait_for(lambda: f"step **{STEPS}**" in panel.status.content, TIMEOUT_S, "the last step")
        c = np.full((3, 6), -0.5)  # a new step, as a worker stores and then publishes it
        stored = StoredStep(
            STEPS + 1, 99.0, steps[-1].motors, steps[-1].sensors, np.zeros(6), {}, np.zeros(3)
        )
        manager.storage.append_step(
            session.id, stored, {}, matrices=ControllerMatrices.of(c, c.T, np.zeros(3), np.zeros(6))
        )
        manager.bus.publish(
            Frame.of(
                session.id,
                STEPS + 1,
                99.0,
                sensors=stored.sensors,
                motors=stored.motors,
                com_position_m=np.zeros(3),
                voxel_position_m=np.zeros((0, 3)),
                voxel_orientation=np.zeros((0, 4)),
            )
        )
        wait_for(lambda: f"step **{STEPS + 1}**" in panel.status.content, TIMEOUT_S, "the new step")
        # −0.5 on the auto range ±0.5 is the blue end of the map.
        assert cell_colour(panel.c_map.content, 2, 3) == "rgb(33, 102, 172)"
    finally:
        viewer.stop()
