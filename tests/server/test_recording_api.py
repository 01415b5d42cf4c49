"""`GET /sessions/{id}/recording`: the poses a finished session recorded, in JSON and npz, and
every error path."""

from __future__ import annotations

import io
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from sim.model import build_model
from sim.robots import load_robot
from tests.server.conftest import all_steps, create, wait_state

STEPS = 4


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Any:
    """A client and a finished 4-step inchworm session (0.1 s steps)."""
    from server.app import create_app
    from server.settings import Settings
    from tests.server.conftest import TEST_HOST

    settings = Settings(
        data_dir=tmp_path_factory.mktemp("data"), viewer_enabled=False, allowed_hosts=[TEST_HOST]
    )
    with TestClient(create_app(settings)) as client:
        session = create(client, parameters={"steps": STEPS})
        assert client.post(f"/sessions/{session['id']}/start").status_code == 200
        wait_state(client, session["id"], "finished")
        yield client, session["id"]


def test_the_recording_holds_the_rest_pose_and_every_step(finished) -> None:
    client, session_id = finished
    response = client.get(f"/sessions/{session_id}/recording")
    assert response.status_code == 200, response.text
    body = response.json()
    frames = body["frame_count"]
    steps = np.array(body["step"])
    assert body["voxel_count"] == 72
    assert np.array(body["voxel_position_m"]).shape == (frames, 72, 3)
    assert np.array(body["voxel_orientation"]).shape == (frames, 72, 4)
    assert steps[0] == 0 and set(steps.tolist()) == set(range(STEPS + 1))
    # ≥ 10 frames per simulated second: a 0.1 s step has at least one frame per 0.1 s.
    time_s = np.array(body["time_s"])
    assert np.all(np.diff(time_s) > 0) and np.diff(time_s[1:]).max() <= 0.1 + 1e-3
    assert body["steps_url"] == f"/sessions/{session_id}/steps?offset=0&limit=10000"


def test_each_steps_last_frame_is_where_the_stored_step_says_the_robot_was(finished) -> None:
    """Independent of the recording: each step's centre of mass, stored by the worker from the
    body's state, is the mass-weighted mean of the step's last frame, within the bound."""
    client, session_id = finished
    body = client.get(f"/sessions/{session_id}/recording").json()
    steps = np.array(body["step"])
    last = np.flatnonzero(np.diff(np.append(steps, -1)))[1:]  # skip the rest pose
    position = np.array(body["voxel_position_m"])[last]
    masses = build_model(load_robot("inchworm")).voxel_mass
    com = np.einsum("v,fvc->fc", masses, position) / masses.sum()
    stored = all_steps(client, session_id)
    expected = np.array([s["com_position_m"] for s in stored])
    bound = np.array(body["position_error_m"])[last]
    assert np.all(np.abs(com - expected).max(axis=1) <= bound * (1 + 1e-9))
    np.testing.assert_allclose(np.array(body["time_s"])[last], [s["time_s"] for s in stored])


def test_a_step_range_and_the_npz_form_agree_with_the_json(finished) -> None:
    client, session_id = finished
    body = client.get(
        f"/sessions/{session_id}/recording", params={"from_step": 2, "to_step": 3}
    ).json()
    assert set(body["step"]) == {2, 3}
    assert body["steps_url"] == f"/sessions/{session_id}/steps?offset=1&limit=2"
    response = client.get(
        f"/sessions/{session_id}/recording", params={"from_step": 2, "to_step": 3, "format": "npz"}
    )
    assert response.status_code == 200
    assert response.headers["content-type"] == "application/x-npz"
    with np.load(io.BytesIO(response.content)) as data:  # decoded as docs/api.md says
        position = (
            data["origin_m"][:, None, :]
            + data["position_code"] * data["position_unit_m"][:, None, None]
        )
        np.testing.assert_array_equal(data["step"], body["step"])
    np.testing.assert_allclose(position, body["voxel_position_m"], rtol=0, atol=1e-15)


@pytest.mark.parametrize(
    ("query", "message"),
    [
        ({"from_step": 3, "to_step": 1}, "must be >= from_step"),
        ({"from_step": 99}, "past the last recorded step"),
        ({"from_step": -1}, "must be >= 0"),
        ({"format": "gif"}, "format"),
    ],
)
def test_bad_ranges_are_a_422_that_says_why(finished, query, message) -> None:
    client, session_id = finished
    response = client.get(f"/sessions/{session_id}/recording", params=query)
    assert response.status_code == 422
    assert message in response.text


def test_an_unknown_session_is_a_404(finished) -> None:
    client, _ = finished
    response = client.get("/sessions/nosuch/recording")
    assert response.status_code == 404
    assert "no session 'nosuch'" in response.text


def test_a_created_session_has_an_empty_recording(client: TestClient) -> None:
    session = create(client)
    body = client.get(f"/sessions/{session['id']}/recording").json()
    assert body["frame_count"] == 0 and body["voxel_position_m"] == []


def test_a_rig_session_says_it_has_no_poses_and_where_its_steps_are(client: TestClient) -> None:
    response = client.post("/sessions", json={"backend": "rig", "parameters": {"steps": 3}})
    assert response.status_code == 201, response.text
    session_id = response.json()["id"]
    answer = client.get(f"/sessions/{session_id}/recording")
    assert answer.status_code == 404
    assert "lab rig" in answer.json()["detail"]
    assert f"/sessions/{session_id}/steps" in answer.json()["detail"]
