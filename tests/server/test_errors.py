"""One test per error path: the status and a message that says what to do."""

from __future__ import annotations

import pytest
from starlette.websockets import WebSocketDisconnect

from exploration import builder
from sim.errors import SimulationDiverged
from sim.robots import load_robot
from tests.server.conftest import all_steps, create, wait_state


def message(response) -> str:
    """The error message, whether `detail` is a message or a list of validation errors."""
    detail = response.json()["detail"]
    return detail if isinstance(detail, str) else " ".join(item["msg"] for item in detail)


def test_unknown_robot_is_refused_with_the_names_to_use(client):
    response = client.post("/sessions", json={"robot": "caterpillar"})

    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"] == ["body", "robot"]
    assert "unknown robot 'caterpillar'" in message(response)
    assert "inchworm" in message(response) and "POST /robots" in message(response)
    assert client.get("/robots/caterpillar").status_code == 404


@pytest.mark.parametrize(
    ("parameters", "field"),
    [
        ({"eps_c": -1.0}, "eps_c"),
        ({"actuation_amplitude": 1.5}, "actuation_amplitude"),
        ({"steps": 0}, "steps"),
        ({"learning_rate": 0.1}, "learning_rate"),
    ],
)
def test_a_bad_parameter_is_refused_and_named(client, parameters, field):
    response = client.post("/sessions", json={"parameters": parameters})

    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"][-1] == field


def test_more_steps_than_the_server_allows_is_refused(make_client):
    client = make_client(max_steps=50)

    response = client.post("/sessions", json={"parameters": {"steps": 51}})

    assert response.status_code == 422
    assert "limit of 50" in message(response) and "VOXPLORE_MAX_STEPS" in message(response)


def test_the_openapi_schema_states_the_servers_steps_limit(make_client):
    client = make_client(max_steps=1234)

    schema = client.get("/openapi.json").json()["components"]["schemas"]

    stored = schema["ExplorationParameters"]["properties"]["steps"]
    assert "at most 1234" in stored["description"] and "VOXPLORE_MAX_STEPS" in stored["description"]
    change = schema["ParametersUpdate"]["properties"]["steps"]
    assert "at most 1234" in change["description"]
    assert [o.get("maximum") for o in change["anyOf"] if o.get("type") == "integer"] == [1234]
    assert "at most 1234" in client.get("/openapi.json").text  # the same schema every time
    session = client.post("/sessions", json={"controller": "sine"}).json()
    refused = client.patch(f"/sessions/{session['id']}/parameters", json={"steps": 1235})
    assert refused.status_code == 422  # as the schema says


def test_a_bad_live_change_is_refused_and_changes_nothing(client):
    session = create(client)

    bad_value = client.patch(f"/sessions/{session['id']}/parameters", json={"noise": -0.1})
    fixed_field = client.patch(f"/sessions/{session['id']}/parameters", json={"seed": 3})

    assert bad_value.status_code == 422 and fixed_field.status_code == 422
    assert fixed_field.json()["detail"][0]["loc"][-1] == "seed"
    kept = client.get(f"/sessions/{session['id']}").json()
    assert kept["parameters"] == session["parameters"]


def test_a_wrong_state_transition_says_what_is_allowed(client):
    session = create(client)

    response = client.post(f"/sessions/{session['id']}/pause")

    assert response.status_code == 409
    assert "it is created" in message(response)
    assert f"POST /sessions/{session['id']}/start" in message(response)


def test_an_ended_session_cannot_start_again_nor_change(client):
    session = create(client, controller="sine", parameters={"steps": 2})
    client.post(f"/sessions/{session['id']}/start")
    wait_state(client, session["id"], "finished")

    restart = client.post(f"/sessions/{session['id']}/start")
    change = client.patch(f"/sessions/{session['id']}/parameters", json={"noise": 0.1})

    assert restart.status_code == 409 and "create a new session" in message(restart)
    assert change.status_code == 409 and "ended" in message(change)


def test_a_live_session_cannot_be_deleted(client):
    session = create(client, controller="sine", parameters={"steps": 1000})
    client.post(f"/sessions/{session['id']}/start")

    response = client.delete(f"/sessions/{session['id']}")

    assert response.status_code == 409
    assert "stop it first" in message(response)
    client.post(f"/sessions/{session['id']}/stop")


def test_an_unknown_session_is_not_found(client):
    for response in (
        client.get("/sessions/nope"),
        client.post("/sessions/nope/start"),
        client.get("/sessions/nope/steps"),
        client.patch("/sessions/nope/parameters", json={}),
    ):
        assert response.status_code == 404
        assert "GET /sessions lists the sessions" in message(response)


def test_an_unknown_pattern_is_not_found(client):
    session = create(client)

    response = client.post(f"/sessions/{session['id']}/patterns/1-2-3/replay")

    assert response.status_code == 404
    assert "/patterns lists the patterns" in message(response)


def test_a_token_protects_every_changing_call(make_client):
    client = make_client(api_token="s3cret")

    missing = client.post("/sessions", json={})
    wrong = client.post("/sessions", json={}, headers={"Authorization": "Bearer guess"})
    right = client.post("/sessions", json=FAST_BODY, headers={"Authorization": "Bearer s3cret"})

    assert missing.status_code == 401 and "VOXPLORE_API_TOKEN" in message(missing)
    assert missing.headers["www-authenticate"] == "Bearer"
    assert wrong.status_code == 403 and "wrong" in message(wrong)
    assert right.status_code == 201
    session_id = right.json()["id"]
    for path in ("start", "pause", "resume", "stop"):
        assert client.post(f"/sessions/{session_id}/{path}").status_code == 401
    assert client.patch(f"/sessions/{session_id}/parameters", json={}).status_code == 401
    assert client.delete(f"/sessions/{session_id}").status_code == 401
    assert client.post("/robots", files={"file": ("a.vxa", b"<VXA/>")}).status_code == 401
    assert client.post(f"/sessions/{session_id}/patterns/1-2-3/replay").status_code == 401
    # Reading stays open.
    assert client.get(f"/sessions/{session_id}").status_code == 200
    assert client.get("/robots").status_code == 200


FAST_BODY = {"parameters": {"control_interval_s": 0.1, "steps": 2}}


def test_a_malformed_upload_is_refused_with_the_reason(client):
    response = client.post(
        "/robots", files={"file": ("broken.vxa", b"<VXA><Simulator>", "text/xml")}
    )

    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"] == ["body", "file"]
    assert message(response).startswith("cannot read the robot file")


def test_an_uploaded_robot_runs_like_a_built_in_one(client):
    voxcad = pytest.importorskip("sim.voxcad")
    content = voxcad.dump_vxa(load_robot("inchworm")).encode()

    uploaded = client.post("/robots", files={"file": ("worm.vxa", content, "text/xml")})

    assert uploaded.status_code == 201, uploaded.text
    robot = uploaded.json()
    assert robot["source"] == "upload" and robot["name"].startswith("worm-")
    assert robot["cell_count"] == load_robot("inchworm").cell_count
    assert robot["name"] in [r["name"] for r in client.get("/robots").json()["data"]]
    session = create(client, robot=robot["name"], controller="sine", parameters={"steps": 3})
    client.post(f"/sessions/{session['id']}/start")
    assert wait_state(client, session["id"], "finished", "failed")["state"] == "finished"


class DivergingBody:
    """A real body whose third step blows up, as a diverging simulation does."""

    def __init__(self, body):
        self._body = body
        self._steps = 0

    def __getattr__(self, name):
        return getattr(self._body, name)

    @property
    def params(self):
        return self._body.params

    @params.setter
    def params(self, value):
        self._body.params = value

    def step(self, motors):
        self._steps += 1
        if self._steps == 3:
            raise SimulationDiverged("voxel speed exploded", 0.3, "reduce the amplitude")
        return self._body.step(motors)


def test_a_diverging_simulation_ends_only_its_own_session(client, monkeypatch):
    real_sim_body = builder.sim_body

    def diverging_sim_body(*args):
        body, update = real_sim_body(*args)
        return DivergingBody(body), update

    healthy = create(client, controller="sine", parameters={"steps": 8})
    monkeypatch.setattr(builder, "sim_body", diverging_sim_body)
    # Fixed scaling: no calibration phase, so the body's third step is the run's third.
    fixed = {"steps": 8, "sensor_scaling": "fixed"}
    doomed = create(client, controller="sine", parameters=fixed)
    in_calibration = create(client, controller="sine", parameters={"steps": 8})
    client.post(f"/sessions/{doomed['id']}/start")
    ended = wait_state(client, doomed["id"], "diverged", "failed")
    client.post(f"/sessions/{in_calibration['id']}/start")
    ended_early = wait_state(client, in_calibration["id"], "diverged", "failed")
    monkeypatch.setattr(builder, "sim_body", real_sim_body)
    client.post(f"/sessions/{healthy['id']}/start")

    assert ended["state"] == "diverged"
    assert "voxel speed exploded" in ended["message"] and "steps are kept" in ended["message"]
    assert len(all_steps(client, doomed["id"])) == 2 == ended["steps_done"]
    # Diverging in the calibration phase (10 steps before the run) ends it before step 1.
    assert ended_early["state"] == "diverged" and ended_early["steps_done"] == 0
    assert "voxel speed exploded" in ended_early["message"]
    assert wait_state(client, healthy["id"], "finished")["steps_done"] == 8
    assert client.get("/health").status_code == 200


def test_cors_is_closed_unless_origins_are_configured(make_client):
    closed = make_client()
    response = closed.get("/health", headers={"Origin": "https://evil.example"})
    assert "access-control-allow-origin" not in response.headers


def test_the_stream_of_an_unknown_session_is_refused(client):
    with (
        pytest.raises(WebSocketDisconnect) as refused,
        client.websocket_connect("/sessions/nope/stream") as socket,
    ):
        socket.receive_json()

    assert refused.value.code == 4404
