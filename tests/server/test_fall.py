"""A session whose robot falls over says so: its REST status and message, its live stream and
its analysis all give the step of the fall (`analysis.posture`, the one detector)."""

from __future__ import annotations

from typing import Any

import numpy as np
from fastapi.testclient import TestClient

from sim.description import PASSIVE, Environment, RobotDescription
from sim.robots.designs import ACTIVE_ID, MATERIALS, PASSIVE_ID, VOXEL_SIZE_M
from sim.voxcad import dump_vxa
from tests.server.conftest import FAST, create, wait_state
from tests.server.test_robots import upload
from tests.server.test_stream import read_until_closed


def toppling_robot() -> RobotDescription:
    """A 7-voxel post with a 2×2 active block on its top, all on the +x side: the centre of
    mass is 6/11 voxel along +x from the post's centre, beyond its base's half width (1/2
    voxel), so it tips over as soon as gravity acts (in the reset's settling). It comes to rest
    on its base and the block's far edge, the post at atan(2/7) ≈ 16° from the floor: its up
    axis ≈ 74° from vertical, past the 60° of a fall, from step 1 on."""
    grid = np.zeros((3, 1, 7), dtype=np.int64)
    cells = np.full(grid.shape, PASSIVE, dtype=np.int64)
    grid[0, 0, :] = PASSIVE_ID
    grid[1:3, 0, 5:7] = ACTIVE_ID
    cells[1:3, 0, 5:7] = 0
    return RobotDescription(
        name="topple",
        voxel_size_m=VOXEL_SIZE_M,
        materials=MATERIALS,
        material_grid=grid,
        cell_grid=cells,
        environment=Environment(gravity_g=1.0, floor_enabled=True),
        cell_names=("block",),
    )


def toppling_session(client: TestClient) -> dict[str, Any]:
    response = upload(client, dump_vxa(toppling_robot()).encode(), filename="topple.vxa")
    assert response.status_code == 201, response.text
    return create(client, robot=response.json()["name"], controller="sine")


def test_a_fallen_robot_is_said_in_the_sessions_status_message_and_analysis(client) -> None:
    session = toppling_session(client)
    assert session["fell_over_step"] is None and "fell over" not in session["message"]
    client.post(f"/sessions/{session['id']}/start")
    done = wait_state(client, session["id"], "finished")
    # Tilted from step 1 on: the third tilted step (3) reveals the fall that began at step 1.
    assert done["fell_over_step"] == 1
    assert done["message"].startswith(f"all {FAST['steps']} steps done")
    assert "⚠ fell over at step 1" in done["message"]
    listed = client.get("/sessions").json()["data"]
    assert [s["fell_over_step"] for s in listed if s["id"] == session["id"]] == [1]
    analysis = client.get(f"/sessions/{session['id']}/analysis").json()
    assert analysis["fell_over_step"] == 1


def test_the_stream_marks_the_fall_from_the_step_that_reveals_it(client) -> None:
    session = toppling_session(client)
    with client.websocket_connect(f"/sessions/{session['id']}/stream") as stream:
        client.post(f"/sessions/{session['id']}/start")
        frames, _ = read_until_closed(stream)
    marks = {frame["step"]: frame["fell_over_step"] for frame in frames}
    assert marks and all(marks[step] is None for step in marks if step < 3)
    assert all(marks[step] == 1 for step in marks if step >= 3)


def test_a_robot_that_stands_has_no_fall(client) -> None:
    session = create(client, robot="inchworm", controller="sine")
    client.post(f"/sessions/{session['id']}/start")
    done = wait_state(client, session["id"], "finished")
    assert done["fell_over_step"] is None and "fell over" not in done["message"]
