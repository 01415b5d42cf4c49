"""The service's front door: host and origin rule, the token before the body, body limits, and
clean JSON errors for hostile input (issue: every control channel under the token)."""

from __future__ import annotations

import json

import pytest
from pydantic import ValidationError
from starlette.websockets import WebSocketDisconnect

from server.settings import Settings
from tests.server.conftest import FAST

TOKEN = "s3cret-token"
OURS = "http://127.0.0.1:8000"
EVIL = "http://evil.example"


def session_body() -> dict:
    return {"robot": "inchworm", "parameters": FAST}


def test_a_foreign_host_name_is_refused_on_every_method(client) -> None:
    for method, path in (("GET", "/sessions"), ("POST", "/sessions"), ("GET", "/")):
        response = client.request(method, path, headers={"Host": "evil.example"})
        assert response.status_code == 421, (method, path)
        assert "VOXPLORE_ALLOWED_HOSTS" in response.json()["detail"]
    assert client.get("/sessions", headers={"Host": "127.0.0.1:8000"}).status_code == 200
    assert client.get("/sessions", headers={"Host": "localhost"}).status_code == 200


def test_a_cross_site_post_is_refused_without_a_token_configured(client) -> None:
    refused = client.post("/sessions", json=session_body(), headers={"Origin": EVIL})
    assert refused.status_code == 403 and "another origin" in refused.json()["detail"]
    assert client.post("/rig/estop", headers={"Origin": EVIL}).status_code == 403
    upload = client.post(
        "/robots", files={"file": ("x.vxa", b"<VXA/>")}, headers={"Origin": "null"}
    )
    assert upload.status_code == 403
    assert client.get("/sessions").json()["count"] == 0  # nothing was created
    ours = client.post("/sessions", json=session_body(), headers={"Origin": OURS})
    assert ours.status_code == 201
    assert client.post("/sessions", json=session_body()).status_code == 201  # a script


def test_configured_origins_pass_the_rule(make_client) -> None:
    client = make_client(cors_origins=["https://lab.example"])
    headers = {"Origin": "https://lab.example"}
    assert client.post("/sessions", json=session_body(), headers=headers).status_code == 201


def test_the_token_is_checked_before_the_body_is_read(make_client) -> None:
    client = make_client(api_token=TOKEN, max_json_bytes=1000)
    huge = json.dumps({"robot": "x" * 5_000_000})
    response = client.post("/sessions", content=huge, headers={"Content-Type": "application/json"})
    assert response.status_code == 401  # not 413, not 422: the body was never looked at
    assert response.headers["www-authenticate"] == "Bearer"


def test_a_non_ascii_token_in_a_header_is_refused_not_a_crash(make_client) -> None:
    client = make_client(api_token=TOKEN)
    for path in ("/sessions", "/rig/estop"):
        response = client.post(
            path, headers=[(b"authorization", b"Bearer caf\xe9")], json=session_body()
        )
        assert response.status_code == 403, path
        assert response.headers["content-type"] == "application/json"


@pytest.mark.parametrize("token", ["", "café", "two words"])
def test_an_unusable_configured_token_stops_the_start(token: str, tmp_path) -> None:
    with pytest.raises(ValidationError, match="VOXPLORE_API_TOKEN"):
        Settings(data_dir=tmp_path, api_token=token)


def test_a_json_body_over_the_limit_is_413(make_client) -> None:
    client = make_client(api_token=TOKEN, max_json_bytes=2000)
    auth = {"Authorization": f"Bearer {TOKEN}", "Content-Type": "application/json"}
    body = json.dumps({"robot": "inchworm", "pad": "x" * 5000})
    response = client.post("/sessions", content=body, headers=auth)
    assert response.status_code == 413 and "2000 bytes" in response.json()["detail"]

    def chunks():  # no Content-Length: the limit is counted as the body arrives
        for _ in range(10):
            yield b" " * 500

    streamed = client.post("/sessions", content=chunks(), headers=auth)
    assert streamed.status_code == 413


@pytest.mark.parametrize("number", ["NaN", "Infinity", "-Infinity", "1e400"])
def test_non_finite_numbers_are_422_naming_the_field(client, number: str) -> None:
    body = '{"robot": "inchworm", "parameters": {"noise": NUMBER}}'.replace("NUMBER", number)
    response = client.post("/sessions", content=body, headers={"Content-Type": "application/json"})
    assert response.status_code == 422
    (problem,) = response.json()["detail"]
    assert problem["loc"][-1] == "noise"


def test_a_422_repeats_only_an_excerpt_of_a_huge_value(client) -> None:
    response = client.post("/sessions", json={"robot": "r" * 200_000})
    assert response.status_code == 422
    assert len(response.content) < 2_000


def test_a_websocket_from_a_foreign_origin_is_refused(client) -> None:
    session = client.post("/sessions", json=session_body()).json()
    with (
        pytest.raises(WebSocketDisconnect),
        client.websocket_connect(
            f"/sessions/{session['id']}/stream", headers={"Origin": EVIL}
        ) as socket,
    ):
        socket.receive_json()


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"robot": "inchworm", "seed": "7"}, "seed"),
        ({"robot": "inchworm", "seed": True}, "seed"),
        ({"robot": "inchworm", "parameters": {"steps": 2.5}}, "steps"),
        ({"robot": "inchworm", "parameters": {"noise": "0.1"}}, "noise"),
        ({"robot": "inchworm", "parameters": {"noise": False}}, "noise"),
    ],
)
def test_numbers_are_numbers_not_strings_or_booleans(client, body: dict, field: str) -> None:
    response = client.post("/sessions", json=body)
    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"][-1] == field


def test_the_close_code_of_an_unknown_sessions_stream_reaches_the_client(client) -> None:
    with (
        pytest.raises(WebSocketDisconnect) as closed,
        client.websocket_connect("/sessions/nope/stream") as socket,
    ):
        socket.receive_json()
    assert closed.value.code == 4404 and "nope" in closed.value.reason


def test_no_stored_message_holds_a_placeholder(client) -> None:
    session = client.post("/sessions", json=session_body()).json()
    assert "{id}" not in session["message"] and session["id"] in session["message"]
