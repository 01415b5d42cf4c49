"""The whole life of sessions over HTTP: what is recorded is what the loop did."""

from __future__ import annotations

import csv
import io
import math

import numpy as np
import pyarrow.parquet as pq
import pytest

from exploration.builder import simulated_exploration
from exploration.parameters import ExplorationParameters
from sim.robots import load_robot
from tests.server.conftest import all_steps, create, wait_state, wait_until
from tests.server.reference import as_shown, sine_motors, tipi_run


def assert_same_run(steps: list[dict], reference: list) -> None:
    """Recorded steps equal the reference loop's, bit for bit."""
    assert [s["step"] for s in steps] == [r.step for r in reference]
    for stored, expected in zip(steps, reference, strict=True):
        assert np.array_equal(stored["motors"], expected.motors)
        assert np.array_equal(stored["sensors"], expected.sensors)
        assert np.array_equal(stored["controller_input"], expected.controller_input)
        assert np.array_equal(stored["com_position_m"], expected.com_position_m)
        assert stored["time_s"] == expected.time_s
        assert stored["stats"] == as_shown(expected.stats)


def test_lifecycle_records_exactly_what_the_loop_did(client):
    session = create(client, robot="inchworm", seed=5, parameters={"steps": 12})
    assert session["state"] == "created"
    assert client.post(f"/sessions/{session['id']}/start").json()["state"] == "running"

    done = wait_state(client, session["id"], "finished")

    assert done["steps_done"] == 12
    steps = all_steps(client, session["id"])
    assert_same_run(steps, tipi_run("inchworm", seed=5, steps=12, control_interval_s=0.1))
    listed = client.get("/sessions").json()
    assert listed["count"] == 1 and listed["data"][0]["id"] == session["id"]


def test_exports_have_one_column_per_channel_with_the_recorded_values(client):
    session = create(client, robot="inchworm", seed=2, parameters={"steps": 4})
    empty = client.get(f"/sessions/{session['id']}/steps.csv").text.splitlines()
    assert len(empty) == 1 and empty[0].startswith("step,time_s,com_x_m")
    client.post(f"/sessions/{session['id']}/start")
    wait_state(client, session["id"], "finished")
    steps = all_steps(client, session["id"])

    rows = list(
        csv.DictReader(io.StringIO(client.get(f"/sessions/{session['id']}/steps.csv").text))
    )
    table = pq.read_table(
        io.BytesIO(client.get(f"/sessions/{session['id']}/steps.parquet").content)
    )

    assert len(rows) == table.num_rows == 4
    first_cell = session["motor_channels"][0]["name"]
    assert [float(r[f"motor {first_cell}"]) for r in rows] == [s["motors"][0] for s in steps]
    column = table.column("sensor acceleration z [g]").to_pylist()
    assert column == [s["sensors"][2] for s in steps]
    tipi = [None if np.isnan(value) else value for value in table.column("stat tipi").to_pylist()]
    assert tipi == [s["stats"]["tipi"] for s in steps]


def test_pause_then_resume_continues_the_same_run(client):
    session = create(client, robot="inchworm", seed=9, parameters={"steps": 14})
    client.post(f"/sessions/{session['id']}/start")
    wait_until(client, session["id"], lambda s: s["steps_done"] >= 3)

    paused = client.post(f"/sessions/{session['id']}/pause").json()
    assert paused["state"] == "paused"
    # After the step in flight (at most one more frame), nothing moves while paused.
    subscription = client.app.state.manager.bus.subscribe(session["id"])
    subscription.wait(0)
    subscription.wait(2.0)
    assert subscription.wait(1.0) == []
    held = client.get(f"/sessions/{session['id']}").json()["steps_done"]
    assert held < 14

    assert client.post(f"/sessions/{session['id']}/resume").json()["state"] == "running"
    wait_state(client, session["id"], "finished")

    reference = tipi_run("inchworm", seed=9, steps=14, control_interval_s=0.1)
    assert_same_run(all_steps(client, session["id"]), reference)


def test_a_parameter_change_takes_effect_at_the_next_step(client):
    session = create(client, controller="sine", parameters={"steps": 40})
    client.post(f"/sessions/{session['id']}/start")
    wait_until(client, session["id"], lambda s: s["steps_done"] >= 3)

    patched = client.patch(f"/sessions/{session['id']}/parameters", json={"sine_amplitude": 0.0})
    at_patch = patched.json()["steps_done"]
    assert patched.json()["parameters"]["sine_amplitude"] == 0.0
    wait_state(client, session["id"], "finished")

    motors = np.array([s["motors"] for s in all_steps(client, session["id"])])
    silent = np.flatnonzero(np.all(motors == 0.0, axis=1))
    first_silent = silent[0]
    assert at_patch <= first_silent <= at_patch + 1  # 0-based index = step number − 1
    assert np.all(silent == np.arange(first_silent, 40))
    expected = sine_motors(motors.shape[1], first_silent, 1.0, 8.0, 0.25)
    assert np.allclose(motors[:first_silent], expected, atol=1e-12, rtol=0)


def test_sessions_beyond_the_limit_queue_and_run_in_turn(make_client):
    client = make_client(max_running_sessions=1)
    first = create(client, controller="sine", parameters={"steps": 6})
    second = create(client, controller="sine", parameters={"steps": 6})

    assert client.post(f"/sessions/{first['id']}/start").json()["state"] == "running"
    assert client.post(f"/sessions/{second['id']}/start").json()["state"] == "queued"
    assert client.get(f"/sessions/{second['id']}").json()["steps_done"] == 0

    wait_state(client, first["id"], "finished")
    assert wait_state(client, second["id"], "finished")["steps_done"] == 6


def test_stop_ends_a_session_and_keeps_its_steps(client):
    session = create(client, controller="sine", parameters={"steps": 1000})
    client.post(f"/sessions/{session['id']}/start")
    wait_until(client, session["id"], lambda s: s["steps_done"] >= 2)

    stopped = client.post(f"/sessions/{session['id']}/stop").json()

    assert stopped["state"] == "stopped"
    # The step in flight may still land; then nothing more.
    subscription = client.app.state.manager.bus.subscribe(session["id"])
    subscription.wait(0)
    subscription.wait(2.0)
    count = client.get(f"/sessions/{session['id']}/steps").json()["count"]
    assert 2 <= count < 1000
    assert client.get(f"/sessions/{session['id']}").json()["steps_done"] == count
    assert client.delete(f"/sessions/{session['id']}").status_code == 204
    assert client.get(f"/sessions/{session['id']}").status_code == 404


def test_replay_plays_a_found_pattern_open_loop(client):
    source = create(client, controller="sine", parameters={"steps": 16, "sine_period_steps": 4.0})
    client.post(f"/sessions/{source['id']}/start")
    wait_state(client, source["id"], "finished")
    source_motors = np.array([s["motors"] for s in all_steps(client, source["id"])])

    patterns = client.get(f"/sessions/{source['id']}/patterns").json()
    assert patterns["count"] == 1
    pattern = patterns["data"][0]
    assert pattern["period"] == 4 and pattern["total_cycles"] >= 3

    response = client.post(
        f"/sessions/{source['id']}/patterns/{pattern['key']}/replay", json={"cycles": 3}
    )
    assert response.status_code == 201
    replay = response.json()
    assert replay["controller"] == "pattern" and replay["parameters"]["steps"] == 12
    assert replay["replay_of"] == {"session_id": source["id"], "pattern_key": pattern["key"]}
    client.post(f"/sessions/{replay['id']}/start")
    wait_state(client, replay["id"], "finished")

    played = np.array([s["motors"] for s in all_steps(client, replay["id"])])
    # The replay is the source's cycle, from some phase, three times over.
    shifts = [k for k in range(4) if np.allclose(played, source_motors[k : k + 12], atol=1e-12)]
    assert shifts


def test_analysis_reports_travel_tipi_and_patterns(client):
    session = create(client, robot="inchworm", seed=4, parameters={"steps": 24})
    client.post(f"/sessions/{session['id']}/start")
    wait_state(client, session["id"], "finished")
    steps = all_steps(client, session["id"])

    report = client.get(f"/sessions/{session['id']}/analysis").json()

    assert report["steps"] == 24
    assert report["duration_s"] == steps[-1]["time_s"]
    assert report["tipi_final"] == steps[-1]["stats"]["tipi"]
    assert [point[1] for point in report["tipi_curve"]] == [s["stats"]["tipi"] for s in steps]
    assert report["pattern_count"] == len(report["patterns"])
    # Travel: start-to-end horizontal COM distance. The start is where the body's reset with
    # the session's seed puts it, built here by the exploration layer (not by the service).
    exploration = simulated_exploration(
        load_robot("inchworm"), "tipi", ExplorationParameters(steps=24), 4
    )
    exploration.reset(seed=4)
    start = np.asarray(exploration.start_info["com_position_m"])
    exploration.body.close()
    moved = np.asarray(steps[-1]["com_position_m"]) - start
    np.testing.assert_allclose(report["com_displacement_m"], moved, rtol=0, atol=1e-12)
    assert report["travel_distance_m"] == pytest.approx(math.hypot(moved[0], moved[1]), rel=1e-12)
    assert report["travel_distance_m"] > 1e-6  # 24 steps of TiPI do move the inchworm


def test_the_stream_sends_live_frames(client):
    session = create(client, controller="sine", parameters={"steps": 30})
    client.post(f"/sessions/{session['id']}/start")
    with client.websocket_connect(f"/sessions/{session['id']}/stream?voxels=true") as socket:
        frames = [socket.receive_json() for _ in range(3)]

    steps = [frame["step"] for frame in frames]
    assert steps == sorted(steps) and len(set(steps)) == 3
    assert set(frames[0]) >= {"sensors", "motors", "stats", "com_position_m", "time_s"}
    assert len(frames[0]["voxel_position_m"][0]) == 3
    assert len(frames[0]["motors"]) == len(session["motor_channels"])
    client.post(f"/sessions/{session['id']}/stop")


def test_robots_lists_the_built_in_robots_with_channel_tables(client):
    robots = client.get("/robots").json()

    names = [robot["name"] for robot in robots["data"]]
    assert names[:3] == ["inchworm", "legged", "non-bio-inspired"]
    inchworm = client.get("/robots/inchworm").json()
    assert len(inchworm["sensor_channels"]) == 3 + inchworm["cell_count"]
    assert len(inchworm["motor_channels"]) == inchworm["cell_count"]


def test_a_shutdown_leaves_live_sessions_interrupted_and_resumable(make_client):
    first = make_client()
    running = create(first, robot="inchworm", seed=6, parameters={"steps": 16})
    paused = create(first, controller="sine", parameters={"steps": 50})
    first.post(f"/sessions/{running['id']}/start")
    first.post(f"/sessions/{paused['id']}/start")
    wait_until(first, running["id"], lambda s: s["steps_done"] >= 3)
    first.post(f"/sessions/{paused['id']}/pause")
    first.__exit__(None, None, None)

    second = make_client()
    for session in (running, paused):
        assert second.get(f"/sessions/{session['id']}").json()["state"] == "interrupted"
    assert second.post(f"/sessions/{running['id']}/resume").json()["state"] == "running"
    wait_state(second, running["id"], "finished")

    reference = tipi_run("inchworm", seed=6, steps=16, control_interval_s=0.1)
    assert_same_run(all_steps(second, running["id"]), reference)
