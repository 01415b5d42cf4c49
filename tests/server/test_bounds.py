"""The work of a step is bounded: too much is refused up front.

A valid robot file can ask for 10¹⁰ substeps a control step (a tiny DtFrac, Lattice_Dim or
density). Such sessions are refused with a 422 that names the cause and the limit.
"""

from __future__ import annotations

import dataclasses
import re

import pytest
from fastapi.testclient import TestClient

from sim.model import recommended_time_step
from sim.robots import ROBOT_NAMES, load_robot
from sim.voxcad import dump_vxa
from tests.server.conftest import create

TINY_DT_FRACTION = 1e-6


def message(response) -> str:
    return response.json()["detail"][0]["msg"]


def tiny_step_inchworm() -> tuple[bytes, float]:
    """The inchworm with DtFrac 1e-6 (a valid file), and its time step (s)."""
    robot = load_robot("inchworm")
    tiny = robot.replace(
        environment=dataclasses.replace(robot.environment, dt_fraction=TINY_DT_FRACTION)
    )
    return dump_vxa(tiny).encode(), TINY_DT_FRACTION * recommended_time_step(robot)


def upload(client: TestClient, data: bytes, filename: str = "tiny-step.vxa") -> str:
    response = client.post("/robots", files={"file": (filename, data, "text/xml")})
    assert response.status_code == 201, response.text
    return response.json()["name"]


# --- refused up front ----------------------------------------------------------------------


def test_a_file_with_a_tiny_time_step_is_refused_at_create_naming_the_cause(client):
    data, dt_s = tiny_step_inchworm()
    robot = upload(client, data)

    response = client.post(
        "/sessions", json={"robot": robot, "parameters": {"control_interval_s": 10.0}}
    )

    assert response.status_code == 422, response.text
    assert response.json()["detail"][0]["loc"] == ["body", "parameters", "control_interval_s"]
    text = message(response)
    substeps = int(re.search(r"= ([\d,]+) substeps per step", text)[1].replace(",", ""))
    assert abs(substeps - 10.0 / dt_s) <= 1  # control interval / the robot's time step
    assert "× 72 voxels" in text and f"{substeps * 72:,} voxel-substeps" in text
    assert "1,000,000 substeps (VOXPLORE_MAX_SUBSTEPS_PER_STEP)" in text
    assert "(VOXPLORE_MAX_VOXEL_SUBSTEPS_PER_STEP)" in text and "DtFrac" in text
    assert client.get("/sessions").json()["count"] == 0


@pytest.mark.parametrize("robot", ROBOT_NAMES)
def test_the_built_in_robots_at_10_s_steps_pass_the_default_limits_comfortably(client, robot):
    model_dt_s = load_robot(robot).environment.dt_fraction * recommended_time_step(
        load_robot(robot)
    )
    settings = client.app.state.manager.settings
    substeps = 10.0 / model_dt_s
    assert settings.max_substeps_per_step >= 5 * substeps
    assert settings.max_voxel_substeps_per_step >= 5 * substeps * load_robot(robot).voxel_count

    response = client.post(
        "/sessions", json={"robot": robot, "parameters": {"control_interval_s": 10.0}}
    )
    assert response.status_code == 201, response.text


def test_a_patch_of_the_control_interval_is_refused_above_the_limit(make_client):
    client = make_client(max_substeps_per_step=50_000)  # the inchworm: 9,873 substeps a second
    session = create(client, robot="inchworm", parameters={"control_interval_s": 2.0})

    refused = client.patch(
        f"/sessions/{session['id']}/parameters", json={"control_interval_s": 10.0}
    )
    allowed = client.patch(
        f"/sessions/{session['id']}/parameters", json={"control_interval_s": 4.0}
    )

    assert refused.status_code == 422, refused.text
    assert refused.json()["detail"][0]["loc"] == ["body", "control_interval_s"]
    assert "control_interval_s 10 s" in message(refused)
    assert "substeps per step" in message(refused) and "50,000 substeps" in message(refused)
    assert "at most 5.06 s" in message(refused)  # 50,000 × the inchworm's 0.101 ms
    assert allowed.status_code == 200
    assert client.get(f"/sessions/{session['id']}").json()["parameters"]["control_interval_s"] == 4


def test_the_voxel_substep_budget_counts_the_voxels(make_client):
    client = make_client(max_voxel_substeps_per_step=2_000_000)  # inchworm 2 s: 1.42 million

    assert client.post("/sessions", json={"parameters": {"control_interval_s": 2.0}}).is_success
    refused = client.post("/sessions", json={"parameters": {"control_interval_s": 4.0}})

    assert refused.status_code == 422
    assert "2,000,000 voxel-substeps" in message(refused) and "× 72 voxels" in message(refused)


def test_the_settle_at_reset_counts_as_a_step(make_client):
    client = make_client(max_substeps_per_step=5_000)  # 0.1 s steps pass; the 1 s settle not

    refused = client.post("/sessions", json={"parameters": {"control_interval_s": 0.1}})

    assert refused.status_code == 422
    assert "1 s settle at reset" in message(refused)


def test_a_session_created_under_higher_limits_is_refused_at_start_under_lower_ones(make_client):
    first = make_client()
    session = create(first, robot="inchworm", parameters={"control_interval_s": 10.0})
    first.__exit__(None, None, None)
    second = make_client(max_substeps_per_step=50_000)

    response = second.post(f"/sessions/{session['id']}/start")

    assert response.status_code == 422
    assert second.get(f"/sessions/{session['id']}").json()["state"] == "created"
