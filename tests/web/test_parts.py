"""The viewer's pieces without a browser: colours, the robot's look, the patterns table, the
landing page."""

from __future__ import annotations

import numpy as np
import pytest
from fastapi import FastAPI
from fastapi.testclient import TestClient

from server.catalog import RobotCatalog
from server.routers.landing import landing_html, router
from server.storage import Storage
from sim.robots import ROBOT_NAMES
from web.scene import ACTUATION_TINT, SWELL_RGB, robot_look, voxel_colours


@pytest.fixture(scope="module")
def catalog(tmp_path_factory: pytest.TempPathFactory) -> RobotCatalog:
    return RobotCatalog(Storage(tmp_path_factory.mktemp("catalog") / "voxplore.sqlite"))


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_the_look_of_each_robot_has_one_colour_per_voxel_from_its_materials(
    name: str, catalog: RobotCatalog
) -> None:
    robot = catalog.get(name)
    description = robot.description
    look = robot_look(robot)
    palette = {tuple(np.round(m.colour_rgba[:3], 6)) for m in description.materials}
    assert look.voxel_rgb.shape == (look.voxel_count, 3)
    assert {tuple(np.round(rgb, 6)) for rgb in look.voxel_rgb} <= palette
    assert look.floor_height_m == pytest.approx(-0.005)
    assert set(np.unique(look.voxel_cell)) == {-1, *range(description.cell_count)}


def test_colours_show_material_at_rest_and_tint_driven_cells(catalog: RobotCatalog) -> None:
    look = robot_look(catalog.get("inchworm"))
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
