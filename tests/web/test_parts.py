"""The viewer's pieces without a browser: colours, the robot's look, the patterns table, the
landing page."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from server.routers.landing import landing_html, router
from server.storage import StepArrays
from sim.robots import ROBOT_NAMES, load_robot
from web.patterns import pattern_rows
from web.scene import ACTUATION_TINT, SWELL_RGB, robot_look, voxel_colours


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_the_look_of_each_robot_has_one_colour_per_voxel_from_its_materials(name: str) -> None:
    description = load_robot(name)
    look = robot_look(description)
    palette = {tuple(np.round(m.colour_rgba[:3], 6)) for m in description.materials}
    assert look.voxel_rgb.shape == (look.voxel_count, 3)
    assert {tuple(np.round(rgb, 6)) for rgb in look.voxel_rgb} <= palette
    assert look.floor_height_m == pytest.approx(-0.005)
    assert set(np.unique(look.voxel_cell)) == {-1, *range(description.cell_count)}


def test_colours_show_material_at_rest_and_tint_driven_cells() -> None:
    look = robot_look(load_robot("inchworm"))
    at_rest = voxel_colours(look, np.zeros(3))
    np.testing.assert_array_equal(at_rest, np.round(look.voxel_rgb * 255).astype(np.uint8))
    driven = voxel_colours(look, np.array([1.0, 0.0, -1.0]))
    passive = look.voxel_cell < 0
    np.testing.assert_array_equal(driven[passive], at_rest[passive])
    np.testing.assert_array_equal(driven[look.voxel_cell == 1], at_rest[look.voxel_cell == 1])
    swelling = look.voxel_cell == 0
    expected = (1 - ACTUATION_TINT) * look.voxel_rgb[swelling] + ACTUATION_TINT * SWELL_RGB
    np.testing.assert_array_equal(driven[swelling], np.round(expected * 255).astype(np.uint8))
    assert np.all(
        driven[look.voxel_cell == 2].sum(axis=1) < at_rest[look.voxel_cell == 2].sum(axis=1)
    )


def steps_of(motors: np.ndarray, com_x_m: np.ndarray) -> StepArrays:
    n = len(motors)
    com = np.column_stack([com_x_m, np.zeros(n), np.full(n, 0.01)])
    return StepArrays(
        step=np.arange(1, n + 1),
        time_s=2.0 * np.arange(1, n + 1),
        motors=motors,
        sensors=np.random.default_rng(0).normal(size=(n, 4)),
        controller_input=np.zeros((n, 4)),
        com_position_m=com,
        stats=[{} for _ in range(n)],
    )


def test_a_repeated_cycle_is_one_pattern_with_its_travel_per_cycle() -> None:
    cycle = np.array([[1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]])
    motors = np.tile(cycle, (4, 1))  # period 3, 4 cycles
    rows = pattern_rows(steps_of(motors, com_x_m=0.01 * np.arange(12)))  # 1 cm per step
    assert len(rows) == 1
    (row,) = rows
    assert row.period == 3 and row.total_cycles == 4
    assert row.travel_per_cycle_m == pytest.approx(0.03)
    assert len(row.motor_prototype) == 3 and len(row.key.split("-")) == 3


def test_no_patterns_in_too_few_steps() -> None:
    assert pattern_rows(steps_of(np.ones((1, 2)), np.zeros(1))) == []


class _Viewer:
    port = 8765


def test_the_landing_page_links_the_viewer_and_the_api_docs() -> None:
    app = FastAPI()
    app.include_router(router)
    app.state.viewer = _Viewer()
    page = TestClient(app).get("/")
    assert page.status_code == 200
    assert 'href="http://testserver:8765/"' in page.text
    assert 'href="/docs"' in page.text


def test_the_landing_page_without_a_viewer_says_so() -> None:
    assert "not running" in landing_html(None)
