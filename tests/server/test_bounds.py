"""The work of a step is bounded: too much is refused up front, and a stop reaches a step in flight.

A valid robot file can ask for 10¹⁰ substeps a control step (a tiny DtFrac, Lattice_Dim or
density). Such sessions are refused with a 422 that names the cause and the limit; on a server
whose limits let one through anyway, `POST /stop` and shutdown still end its thread within a
chunk of substeps, and the step in flight is dropped (the recorded ones stay).
"""

from __future__ import annotations

import dataclasses
import importlib
import re
import threading
import time
from collections.abc import Callable

import pytest
from fastapi.testclient import TestClient

from sim.model import recommended_time_step
from sim.robots import ROBOT_NAMES, load_robot
from sim.voxcad import dump_vxa
from tests.server.conftest import all_steps, create, wait_until

ADVANCE_MODULE = importlib.import_module("sim.advance")  # `sim.advance` names the function
STOP_DEADLINE_S = 20.0
"""How long a stop may take to end the worker's thread (it takes a fraction of a second; the
margin is for a busy 2-core machine, where the worker runs niced)."""
TINY_DT_FRACTION = 1e-3
"""A valid file (its time step, 1.1e-7 s, passes the upload limit of 1e-7 s) whose 2 s steps
take 1.8e7 substeps each."""
UNBOUNDED = {"max_substeps_per_step": 10**15, "max_voxel_substeps_per_step": 10**18}


def message(response) -> str:
    return response.json()["detail"][0]["msg"]


def tiny_step_inchworm() -> tuple[bytes, float]:
    """The inchworm with DtFrac `TINY_DT_FRACTION` (a valid file), and its time step (s)."""
    robot = load_robot("inchworm")
    tiny = robot.replace(
        environment=dataclasses.replace(robot.environment, dt_fraction=TINY_DT_FRACTION)
    )
    return dump_vxa(tiny).encode(), TINY_DT_FRACTION * recommended_time_step(robot)


def upload(client: TestClient, data: bytes, filename: str = "tiny-step.vxa") -> str:
    response = client.post("/robots", files={"file": (filename, data, "text/xml")})
    assert response.status_code == 201, response.text
    return response.json()["name"]


def poll(condition: Callable[[], bool], what: str, deadline_s: float = 60.0) -> float:
    """Poll until `condition()`; return the seconds it took; fail after the deadline."""
    start = time.monotonic()
    while not condition():
        if time.monotonic() - start > deadline_s:
            pytest.fail(f"{what} did not happen within {deadline_s} s")
        time.sleep(0.01)
    return time.monotonic() - start


def worker_thread(session_id: str) -> threading.Thread:
    """The worker thread of a session, once it has started."""
    found: list[threading.Thread] = []

    def started() -> bool:
        found[:] = [t for t in threading.enumerate() if t.name == f"session-{session_id}"]
        return bool(found)

    poll(started, f"the worker thread of session {session_id} starting")
    return found[0]


def cpu_seconds(thread: threading.Thread) -> float:
    """CPU time the thread has used (0 once it has ended)."""
    try:
        assert thread.ident is not None
        return time.clock_gettime(time.pthread_getcpuclockid(thread.ident))
    except (OSError, ProcessLookupError):
        return 0.0


def wait_computing(thread: threading.Thread, seconds: float = 0.3) -> None:
    """Wait until the thread has spent `seconds` of CPU (it is inside the physics)."""
    poll(lambda: cpu_seconds(thread) >= seconds, "the worker computing")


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


# --- a stop reaches the step in flight -----------------------------------------------------


def test_stop_ends_a_step_of_hours_within_a_chunk_and_its_thread_ends(make_client):
    client = make_client(**UNBOUNDED)
    data, _ = tiny_step_inchworm()
    robot = upload(client, data)
    session = create(client, robot=robot, controller="sine", parameters={"steps": 2})
    client.post(f"/sessions/{session['id']}/start")
    worker = worker_thread(session["id"])
    wait_computing(worker)  # its reset's 1 s settle: 10¹⁰ substeps, hours of one core

    asked = time.monotonic()
    stopped = client.post(f"/sessions/{session['id']}/stop").json()
    latency = poll(lambda: not worker.is_alive(), "the worker thread ending", STOP_DEADLINE_S)

    assert stopped["state"] == "stopped"
    assert time.monotonic() - asked < STOP_DEADLINE_S
    assert f"session-{session['id']}" not in [t.name for t in threading.enumerate()]
    print(f"stop latency (thread ended after POST /stop answered): {latency:.3f} s")
    ended = client.get(f"/sessions/{session['id']}").json()
    assert ended["state"] == "stopped" and ended["steps_done"] == 0


def test_shutdown_ends_a_step_of_hours_and_the_session_is_interrupted(make_client):
    first = make_client(shutdown_timeout_s=120.0, **UNBOUNDED)
    data, _ = tiny_step_inchworm()
    robot = upload(first, data)
    session = create(first, robot=robot, controller="sine", parameters={"steps": 2})
    first.post(f"/sessions/{session['id']}/start")
    worker = worker_thread(session["id"])
    wait_computing(worker)

    asked = time.monotonic()
    first.__exit__(None, None, None)
    took = time.monotonic() - asked

    assert took < STOP_DEADLINE_S, f"shutdown waited {took:.1f} s for the step in flight"
    assert not worker.is_alive()
    second = make_client(**UNBOUNDED)
    assert second.get(f"/sessions/{session['id']}").json()["state"] == "interrupted"


def test_a_stopped_step_is_dropped_and_the_recorded_steps_stay(client, monkeypatch):
    real_count = ADVANCE_MODULE.substep_count
    huge_step = threading.Event()

    def count(model, duration_s: float) -> int:  # a 10 s step of the physics takes 10⁸ substeps
        if duration_s > 5.0:
            huge_step.set()
            return 10**8
        return real_count(model, duration_s)

    # only `advance` sees it: the admission check keeps its own reference to the real count
    monkeypatch.setattr(ADVANCE_MODULE, "substep_count", count)
    session = create(client, controller="sine", parameters={"steps": 1000})
    client.post(f"/sessions/{session['id']}/start")
    wait_until(client, session["id"], lambda s: s["steps_done"] >= 2)
    patched = client.patch(
        f"/sessions/{session['id']}/parameters", json={"control_interval_s": 10.0}
    )
    assert patched.status_code == 200, patched.text
    poll(huge_step.is_set, "the long step starting")
    worker = worker_thread(session["id"])
    recorded = all_steps(client, session["id"])  # committed before the long step began

    client.post(f"/sessions/{session['id']}/stop")
    poll(lambda: not worker.is_alive(), "the worker thread ending", STOP_DEADLINE_S)

    assert len(recorded) >= 2
    assert all_steps(client, session["id"]) == recorded
    assert client.get(f"/sessions/{session['id']}").json()["steps_done"] == len(recorded)
