"""TiPI's matrices per step: stored with each step, equal to the loop's, served over REST."""

from __future__ import annotations

import sqlite3

import numpy as np

from server import storage as storage_module
from server.storage import Storage
from tests.server.conftest import create, wait_state
from tests.server.reference import tipi_exploration

STEPS = 26
"""More than TiPI's 20-call warm-up, so that C and A have learnt something."""


def test_stored_matrices_are_the_controllers_of_a_replay_bit_for_bit(client):
    session = create(client, robot="inchworm", seed=5, parameters={"steps": STEPS})
    client.post(f"/sessions/{session['id']}/start")
    wait_state(client, session["id"], "finished")

    body = client.get(f"/sessions/{session['id']}/controller", params={"first": 1}).json()

    exploration, tipi = tipi_exploration("inchworm", seed=5, control_interval_s=0.1)
    expected = []
    for _ in range(STEPS):
        exploration.step()
        expected.append((tipi.C, tipi.A, tipi.h, tipi.b))
    assert body["count"] == STEPS and (body["first_step"], body["last_step"]) == (1, STEPS)
    assert [row["step"] for row in body["data"]] == list(range(1, STEPS + 1))
    for row, (c, a, h, b) in zip(body["data"], expected, strict=True):
        assert np.array_equal(row["C"], c) and np.array_equal(row["A"], a)
        assert np.array_equal(row["h"], h) and np.array_equal(row["b"], b)
        assert row["c_norm"] == np.sqrt(np.sum(np.square(c)))
    assert not np.array_equal(expected[-1][0], expected[0][0])  # C learnt: a real comparison
    assert body["sensor_names"] == [c["name"] for c in session["sensor_channels"]]
    assert np.shape(body["data"][0]["C"]) == (3, 6) and np.shape(body["data"][0]["A"]) == (6, 3)

    latest = client.get(f"/sessions/{session['id']}/controller").json()
    assert latest["count"] == 1 and latest["data"][0] == body["data"][-1]
    one = client.get(f"/sessions/{session['id']}/controller", params={"step": 3}).json()
    assert one["data"] == [body["data"][2]]
    missing = client.get(f"/sessions/{session['id']}/controller", params={"step": STEPS + 1})
    assert missing.status_code == 404 and f"steps 1–{STEPS}" in missing.json()["detail"]

    client.delete(f"/sessions/{session['id']}")
    storage = client.app.state.manager.storage
    assert storage.controller_step_range(session["id"]) is None


def test_controller_errors_say_what_to_ask_instead(client):
    assert client.get("/sessions/nope/controller").status_code == 404
    sine = create(client, robot="inchworm", controller="sine", parameters={"steps": 2})
    client.post(f"/sessions/{sine['id']}/start")
    wait_state(client, sine["id"], "finished")
    refused = client.get(f"/sessions/{sine['id']}/controller")
    assert refused.status_code == 404 and "only TiPI sessions" in refused.json()["detail"]
    url = f"/sessions/{sine['id']}/controller"
    for params, field in (
        ({"step": 0}, "step"),
        ({"step": "x"}, "step"),
        ({"first": 5, "last": 2}, "first"),
        ({"step": 1, "first": 1}, "step"),
        ({"first": 1, "last": 1001}, "last"),
    ):
        answer = client.get(url, params=params)
        assert answer.status_code == 422, params
        assert answer.json()["detail"][0]["loc"] == ["query", field]


def test_a_database_made_before_the_matrices_gets_their_table_on_open(tmp_path):
    path = tmp_path / "old.sqlite"
    with sqlite3.connect(path) as old:
        old.executescript(storage_module.SCHEMA)
    storage = Storage(path)
    assert storage.controller_step_range("any") is None
    storage.close()
    with sqlite3.connect(path) as reopened:
        tables = {row[0] for row in reopened.execute("SELECT name FROM sqlite_master")}
    assert "controller_steps" in tables
