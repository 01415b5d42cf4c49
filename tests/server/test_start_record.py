"""What a session records of its start: the calibrated sensor scales, and for sessions stored
before the neutral default, the start they really ran."""

from __future__ import annotations

import io
import json
import sqlite3

import numpy as np
import pyarrow.parquet as pq

from sim.body import BodyParams, SimBody
from tests.server.conftest import create, wait_state
from tests.server.reference import calibrated_scales


def test_a_started_session_shows_and_exports_its_calibrated_scales(client):
    session = create(client, robot="inchworm", seed=7, parameters={"steps": 3})
    assert session["sensor_scale"] is None  # not calibrated before it starts
    client.post(f"/sessions/{session['id']}/start")
    done = wait_state(client, session["id"], "finished")

    by_hand = calibrated_scales(SimBody("inchworm", BodyParams(control_interval_s=0.1)), 7)
    np.testing.assert_array_equal(done["sensor_scale"], by_hand)
    exported = client.get(f"/sessions/{session['id']}/steps.parquet").content
    table = pq.read_table(io.BytesIO(exported))
    metadata = json.loads(table.schema.metadata[b"voxplore.run"])
    np.testing.assert_array_equal(metadata["parameters"]["sensor_scale"], by_hand)
    assert metadata["parameters"]["start"] == "neutral"


def test_a_database_from_before_the_neutral_default_opens_and_states_the_seeded_wave(
    make_client, tmp_path
):
    client = make_client()
    session = create(client, robot="inchworm", seed=1, parameters={"steps": 3})
    client.close()
    database = tmp_path / "data" / "voxplore.sqlite3"
    # As an older version stored it: no sensor_scale column, parameters without `start`.
    with sqlite3.connect(database) as connection:
        (stored,) = connection.execute(
            "SELECT parameters FROM sessions WHERE id = ?", (session["id"],)
        ).fetchone()
        old = {
            k: v
            for k, v in json.loads(stored).items()
            if k not in ("start", "sensor_scaling", "calibration_steps")
        }
        connection.execute(
            "UPDATE sessions SET parameters = ? WHERE id = ?", (json.dumps(old), session["id"])
        )
        connection.execute("ALTER TABLE sessions DROP COLUMN sensor_scale")

    reopened = make_client().get(f"/sessions/{session['id']}").json()

    assert reopened["parameters"]["start"] == "seeded_wave"
    assert reopened["parameters"]["sensor_scaling"] == "fixed"
    assert reopened["sensor_scale"] is None


class _HeldBody:
    """A real body whose steps wait for `go` (so a test can look at the calibration phase)."""

    def __init__(self, body, go):
        self._body, self._go = body, go

    def __getattr__(self, name):
        return getattr(self._body, name)

    def step(self, motors):
        assert self._go.wait(timeout=60.0), "the test never let the body step"
        return self._body.step(motors)


def test_the_session_says_it_is_calibrating_until_its_scales_are_recorded(client, monkeypatch):
    import threading

    from exploration import builder

    go = threading.Event()
    real_sim_body = builder.sim_body

    def held_sim_body(*args):
        body, update = real_sim_body(*args)
        return _HeldBody(body, go), update

    monkeypatch.setattr(builder, "sim_body", held_sim_body)
    session = create(client, robot="inchworm", seed=3, parameters={"steps": 2})
    client.post(f"/sessions/{session['id']}/start")
    # The worker is held in the calibration's first step: the session says so.
    shown = client.get(f"/sessions/{session['id']}").json()
    assert shown["state"] == "running" and shown["steps_done"] == 0
    assert "calibrating the sensors: 10 steps of random commands before step 1" in shown["message"]

    go.set()
    done = wait_state(client, session["id"], "finished")
    assert "calibrating" not in done["message"] and done["sensor_scale"] is not None
