"""The service's exports are the recorded-run format: a session's Parquet export reads back into
the `RunRecord` of exactly what `GET /sessions/{id}/steps` shows, with the session's metadata."""

from __future__ import annotations

import csv
import io

import numpy as np
import pyarrow.parquet as pq

from experiment.explore import ExploreSettings
from exploration.records import read_parquet
from tests.server.conftest import all_steps, create, wait_state

SINE = {"steps": 16, "control_interval_s": 0.5}


def test_a_parquet_export_reads_back_into_the_sessions_run(client):
    session = create(client, robot="inchworm", controller="sine", seed=11, parameters=SINE)
    client.post(f"/sessions/{session['id']}/start")
    done = wait_state(client, session["id"], "finished")
    steps = all_steps(client, session["id"])

    response = client.get(f"/sessions/{session['id']}/steps.parquet")
    assert response.headers["content-type"] == "application/vnd.apache.parquet"
    run = read_parquet(response.content)

    assert run.n_steps == len(steps) == 16
    assert run.step.tolist() == [s["step"] for s in steps]
    assert run.time_s.tolist() == [s["time_s"] for s in steps]
    assert run.motors.tolist() == [s["motors"] for s in steps]
    assert run.sensors.tolist() == [s["sensors"] for s in steps]
    assert run.controller_input.tolist() == [s["controller_input"] for s in steps]
    assert run.com_position_m.tolist() == [s["com_position_m"] for s in steps]
    for name in steps[0]["stats"]:
        assert run.stats[name].tolist() == [s["stats"][name] for s in steps]

    assert run.params == {
        "robot": "inchworm",
        "seed": 11,
        "controller": "sine",
        "session_id": session["id"],
        "backend": "sim",
        "sensor_scale": done["sensor_scale"],  # what its calibration found, as REST shows it
        **done["parameters"],
    }

    def table(channels: list[dict]) -> tuple:
        return tuple((c["name"], c["unit"], c["low"], c["high"]) for c in channels)

    assert run.sensor_channels == table(session["sensor_channels"])
    assert run.motor_channels == table(session["motor_channels"])
    assert np.all(np.isfinite(run.start_com_position_m))
    settings = ExploreSettings.from_dict(run.params)
    assert settings.robot == "inchworm" and settings.seed == 11
    assert settings.parameters.model_dump() == done["parameters"]


def test_csv_and_parquet_exports_share_their_columns(client):
    session = create(client, controller="sine", parameters={"steps": 3})
    client.post(f"/sessions/{session['id']}/start")
    wait_state(client, session["id"], "finished")

    header = next(csv.reader(io.StringIO(client.get(f"/sessions/{session['id']}/steps.csv").text)))
    table = pq.read_table(
        io.BytesIO(client.get(f"/sessions/{session['id']}/steps.parquet").content)
    )
    assert header == table.column_names
    assert header[:5] == ["step", "time_s", "com_x_m", "com_y_m", "com_z_m"]


def test_a_session_without_steps_exports_an_empty_run_with_its_channels(client):
    session = create(client, robot="legged")
    run = read_parquet(client.get(f"/sessions/{session['id']}/steps.parquet").content)
    assert run.n_steps == 0
    assert run.motors.shape == (0, len(session["motor_channels"]))
    assert run.params["session_id"] == session["id"] and run.params["robot"] == "legged"
