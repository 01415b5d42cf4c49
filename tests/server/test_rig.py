"""`backend: rig` sessions and `/rig` over HTTP, against the emulated rig on a real pty.

The emulator's own snapshot is the independent truth: what the valves do and what the device
latched. Steps are 0.1 s and the rig settles for 0.1 s, so a session of 20 steps takes ~2 s;
every wait polls with a deadline or waits on the emulator's condition.
"""

from __future__ import annotations

import io
import itertools
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

import pytest
from fastapi.testclient import TestClient

from hardware.cli import rig_check
from hardware.device_model import DeviceSnapshot, RigPhysics
from hardware.emulator import EmulatedRig
from hardware.protocol import Action, DeviceFlag
from server.cli import main as voxplore
from tests.conftest import REPO_ROOT
from tests.server.conftest import all_steps, wait_state, wait_until

RIG_SETTINGS = {"rig_settle_s": 0.1, "rig_command_margin_s": 0.2}
RIG_SESSION = {"steps": 20, "control_interval_s": 0.1}
TOKEN = {"Authorization": "Bearer s3cret"}
JSON = {"Content-Type": "application/json"}
DEADLINE_S = 30.0  # the longest a wait may take; each returns as soon as its condition holds


@pytest.fixture
def rig() -> Iterator[EmulatedRig]:
    with EmulatedRig(physics=RigPhysics().noiseless(), seed=3) as emulated:
        yield emulated


@pytest.fixture
def rig_client(make_client: Callable[..., TestClient], rig: EmulatedRig) -> TestClient:
    """A client whose app is connected to the emulated rig."""
    client = make_client(**RIG_SETTINGS)
    response = client.post("/rig/connect", json={"port": rig.port})
    assert response.status_code == 200, response.text
    return client


def create_rig_session(client: TestClient, **fields: Any) -> dict[str, Any]:
    parameters = {**RIG_SESSION, **fields.pop("parameters", {})}
    body = {"backend": "rig", "parameters": parameters, **fields}
    response = client.post("/sessions", json=body, headers=TOKEN)
    assert response.status_code == 201, response.text
    return response.json()


def start(client: TestClient, session_id: str) -> dict[str, Any]:
    response = client.post(f"/sessions/{session_id}/start", headers=TOKEN)
    assert response.status_code == 200, response.text
    return response.json()


def rig_status_when(client: TestClient, done: Callable[[dict[str, Any]], bool]) -> dict[str, Any]:
    """Poll `GET /rig` until `done(status)`; fail after the deadline."""
    give_up_s = time.monotonic() + DEADLINE_S
    while not done(status := client.get("/rig").json()):
        if time.monotonic() > give_up_s:
            pytest.fail(f"the rig never reached the expected state: {status}")
        time.sleep(0.01)
    return status


def vented(snapshot: DeviceSnapshot) -> bool:
    return all(action is Action.DEFLATE for action in snapshot.actions)


def inflating(snapshot: DeviceSnapshot) -> bool:
    return any(action is Action.INFLATE for action in snapshot.actions)


def test_a_tipi_session_runs_20_steps_on_the_rig(rig_client: TestClient, rig: EmulatedRig):
    status = rig_status_when(rig_client, lambda s: s["pressure_kpa"] is not None)
    assert status["connected"] and status["firmware_name"] == "voxplore-rig"
    assert len(status["pressure_kpa"]) == 3 and status["session_id"] is None
    session = create_rig_session(rig_client, controller="tipi", seed=4)
    assert session["backend"] == "rig"
    assert [c["name"] for c in session["motor_channels"]] == ["chamber_1", "chamber_2", "chamber_3"]
    assert start(rig_client, session["id"])["state"] == "running"
    assert rig_client.get("/rig").json()["session_id"] == session["id"]

    done = wait_state(rig_client, session["id"], "finished", "failed")

    assert done["state"] == "finished", done["message"]
    steps = all_steps(rig_client, session["id"])
    assert [s["step"] for s in steps] == list(range(1, 21))
    assert all(len(s["sensors"]) == 6 and len(s["motors"]) == 3 for s in steps)
    times_s = [s["time_s"] for s in steps]
    assert all(b - a >= 0.1 - 1e-9 for a, b in itertools.pairwise(times_s))  # real time
    assert rig.snapshot().commands_applied >= 21  # the reset's vent, then one CMD per step
    assert rig.wait_for(vented, DEADLINE_S)  # closing the body vents it
    assert rig_client.get("/rig").json()["session_id"] is None
    assert rig_client.get(f"/sessions/{session['id']}/analysis").status_code == 200


def test_estop_over_rest_vents_the_rig_and_fails_its_session(
    rig_client: TestClient, rig: EmulatedRig
):
    session = create_rig_session(rig_client, controller="sine", parameters={"steps": 500})
    start(rig_client, session["id"])
    wait_until(rig_client, session["id"], lambda s: s["steps_done"] >= 2)
    assert rig.wait_for(inflating, DEADLINE_S)
    other = create_rig_session(rig_client)
    refused = rig_client.post(f"/sessions/{other['id']}/start", headers=TOKEN)
    assert refused.status_code == 409 and f"in use by session {session['id']}" in refused.text
    refused = rig_client.post("/rig/disconnect", headers=TOKEN)
    assert refused.status_code == 409 and "stop it first" in refused.text

    stopped = rig_client.post("/rig/estop", headers=TOKEN)

    assert stopped.status_code == 200 and stopped.json()["estop_latched"]
    assert rig.wait_for(lambda s: s.estop_latched and vented(s), DEADLINE_S)
    failed = wait_state(rig_client, session["id"], "failed")
    assert "e-stop" in failed["message"]
    assert len(all_steps(rig_client, session["id"])) == failed["steps_done"] >= 2
    status = rig_client.get("/rig").json()
    assert status["session_id"] is None and session["id"] in status["session_fault"]
    latched = rig_client.post(f"/sessions/{other['id']}/start", headers=TOKEN)
    assert latched.status_code == 409 and "POST /rig/estop/clear" in latched.text
    assert rig_client.post("/rig/estop/clear", headers=TOKEN).json()["estop_latched"] is False
    assert not rig.snapshot().estop_latched
    assert start(rig_client, other["id"])["state"] == "running"
    assert wait_state(rig_client, other["id"], "finished", "failed")["state"] == "finished"


def test_unplugging_the_rig_fails_the_session_and_keeps_its_steps(
    rig_client: TestClient, rig: EmulatedRig
):
    session = create_rig_session(rig_client, controller="sine", parameters={"steps": 500})
    start(rig_client, session["id"])
    wait_until(rig_client, session["id"], lambda s: s["steps_done"] >= 3)

    rig.unplug()

    failed = wait_state(rig_client, session["id"], "failed")
    assert "rig fault" in failed["message"] and "LINK_LOST" in failed["message"]
    steps = all_steps(rig_client, session["id"])
    assert len(steps) == failed["steps_done"] >= 3
    assert [s["step"] for s in steps] == list(range(1, len(steps) + 1))
    assert vented(rig.snapshot()) and not rig.snapshot().powered
    status = rig_client.get("/rig").json()
    assert not status["connected"] and "LINK_LOST" in status["last_fault"]
    assert "LINK_LOST" in status["session_fault"] and status["session_id"] is None
    assert any(e["code"] == "LINK_LOST" for e in status["events"])
    assert rig_client.get("/health").status_code == 200
    refused = rig_client.post(f"/sessions/{create_rig_session(rig_client)['id']}/start")
    assert refused.status_code == 409 and "POST /rig/connect first" in refused.text


def device_flag_names(snapshot: DeviceSnapshot) -> set[str]:
    return {flag.name or "" for flag in DeviceFlag if snapshot.flags & flag}


def test_the_rig_flags_follow_the_devices_events_when_no_sample_shows_them(
    rig_client: TestClient, rig: EmulatedRig
):
    session = create_rig_session(rig_client, controller="sine", parameters={"steps": 500})
    start(rig_client, session["id"])
    rig_status_when(rig_client, lambda s: {"ARMED", "PUMP"} <= set(s["device_flags"]))
    rig.set_link_faults(drop_sample_probability=1.0)  # no later sample shows the device's flags

    rig_client.post("/rig/estop", headers=TOKEN)

    status = rig_status_when(
        rig_client,
        lambda s: any(e["code"] == "ESTOP" and e["source"] == "device" for e in s["events"]),
    )
    device = rig.snapshot()
    assert device.estop_latched and not device.armed and vented(device)
    assert set(status["device_flags"]) == device_flag_names(device)
    assert "ESTOP" in status["device_flags"] and not {"ARMED", "PUMP"} & set(status["device_flags"])


def test_the_rig_flags_are_not_the_last_samples_once_the_link_is_lost(
    rig_client: TestClient, rig: EmulatedRig
):
    session = create_rig_session(rig_client, controller="sine", parameters={"steps": 500})
    start(rig_client, session["id"])
    rig_status_when(rig_client, lambda s: {"ARMED", "PUMP"} <= set(s["device_flags"]))

    rig.unplug()

    status = rig_status_when(rig_client, lambda s: not s["connected"])
    assert not rig.snapshot().powered and rig.snapshot().flags == 0  # vented, nothing armed
    assert status["device_flags"] == [] and status["sensors_stale"]
    wait_state(rig_client, session["id"], "failed")  # it lets go of the rig
    disconnected = rig_client.post("/rig/disconnect", headers=TOKEN).json()
    assert disconnected["state"] == "disconnected" and disconnected["device_flags"] == []


@pytest.mark.parametrize(
    "fault",
    [
        pytest.param(lambda rig: rig.reset(boot_delay_s=0.02), id="device-reset"),
        pytest.param(lambda rig: rig.set_link_faults(garble_line_probability=0.3), id="garbled"),
    ],
)
def test_a_rig_fault_fails_the_session_and_the_server_goes_on(
    rig_client: TestClient, rig: EmulatedRig, fault: Callable[[EmulatedRig], None]
):
    session = create_rig_session(rig_client, controller="sine", parameters={"steps": 500})
    start(rig_client, session["id"])
    wait_until(rig_client, session["id"], lambda s: s["steps_done"] >= 3)

    fault(rig)

    failed = wait_state(rig_client, session["id"], "failed")
    rig.set_link_faults(garble_line_probability=0.0)
    assert "rig fault" in failed["message"]
    assert len(all_steps(rig_client, session["id"])) == failed["steps_done"] >= 3
    assert rig.wait_for(vented, DEADLINE_S)
    status = rig_status_when(rig_client, lambda s: s["session_id"] is None)
    assert status["last_fault"] and session["id"] in status["session_fault"]
    assert rig_client.get("/health").status_code == 200


def test_shutdown_vents_and_disconnects_the_rig_and_rig_sessions_do_not_resume(
    make_client: Callable[..., TestClient], rig: EmulatedRig
):
    client = make_client(**RIG_SETTINGS)
    client.post("/rig/connect", json={"port": rig.port})
    session = create_rig_session(client, controller="sine", parameters={"steps": 500})
    start(client, session["id"])
    assert rig.wait_for(inflating, DEADLINE_S)

    client.__exit__(None, None, None)

    assert rig.wait_for(vented, DEADLINE_S)
    restarted = make_client(**RIG_SETTINGS)
    assert restarted.get(f"/sessions/{session['id']}").json()["state"] == "interrupted"
    refused = restarted.post(f"/sessions/{session['id']}/resume")
    assert refused.status_code == 409 and "cannot continue after a restart" in refused.text


def test_a_rig_session_starts_on_a_link_late_for_a_moment(rig_client: TestClient, rig: EmulatedRig):
    """Samples late past `stale_after_s` (a busy host, a slow cable) refuse no start as long
    as the next one comes within that time again."""
    rig.set_link_faults(drop_sample_probability=1.0)
    resume = threading.Timer(0.1, lambda: rig.set_link_faults(drop_sample_probability=0.0))
    try:
        rig_status_when(rig_client, lambda s: s["sensors_stale"])
        session = create_rig_session(rig_client, controller="sine", parameters={"steps": 3})
        resume.start()
        assert start(rig_client, session["id"])["state"] == "running"
    finally:
        resume.cancel()
        rig.set_link_faults(drop_sample_probability=0.0)
    assert wait_state(rig_client, session["id"], "finished", "failed")["state"] == "finished"


def test_a_rig_session_needs_a_connected_rig(client: TestClient):
    session = create_rig_session(client)
    refused = client.post(f"/sessions/{session['id']}/start")
    assert refused.status_code == 409
    assert "the rig is not connected: POST /rig/connect first" in refused.json()["detail"]
    assert client.get(f"/sessions/{session['id']}").json()["state"] == "created"


def test_rig_calls_that_change_state_need_the_token(
    make_client: Callable[..., TestClient], rig: EmulatedRig
):
    client = make_client(api_token="s3cret", **RIG_SETTINGS)
    for path in ("/rig/connect", "/rig/disconnect", "/rig/estop", "/rig/estop/clear"):
        missing = client.post(path, json={"port": rig.port})
        assert missing.status_code == 401 and "needs the API token" in missing.text, path
        wrong = client.post(path, headers={"Authorization": "Bearer nope"})
        assert wrong.status_code == 403, path
    assert "CFG" not in rig.snapshot().received  # nothing reached the rig
    assert client.get("/rig").status_code == 200  # reading stays open
    connected = client.post("/rig/connect", json={"port": rig.port}, headers=TOKEN)
    assert connected.status_code == 200 and connected.json()["connected"]


@pytest.mark.parametrize(
    ("request_body", "location", "message"),
    [
        ({"robot": "legged"}, ["body", "robot"], "the rig is the pneumatic inchworm"),
        (
            {"parameters": {"control_interval_s": 0.05}},
            ["body", "parameters", "control_interval_s"],
            "too short for the rig",
        ),
        ({"backend": "moon"}, ["body", "backend"], "Input should be 'sim' or 'rig'"),
    ],
)
def test_bad_rig_sessions_are_422(client: TestClient, request_body, location, message):
    response = client.post("/sessions", json={"backend": "rig", **request_body})
    assert response.status_code == 422
    (error,) = response.json()["detail"]
    assert error["loc"] == location and message in error["msg"]


def test_a_rig_session_refuses_a_too_short_interval_change(client: TestClient):
    session = create_rig_session(client)
    response = client.patch(
        f"/sessions/{session['id']}/parameters", json={"control_interval_s": 0.02}
    )
    assert response.status_code == 422 and "too short for the rig" in response.text


@pytest.mark.parametrize("body", [b"null", b"{}", b'{"port": null}', b""])
def test_a_connect_without_a_port_uses_the_configured_one(
    make_client: Callable[..., TestClient], rig: EmulatedRig, body: bytes
):
    client = make_client(rig_port=rig.port, api_token="s3cret", **RIG_SETTINGS)
    headers = {**TOKEN, "Content-Type": "application/json"}

    response = client.post("/rig/connect", content=body, headers=headers)

    assert response.status_code == 200, response.text
    assert response.json()["connected"] and response.json()["port"] == rig.port
    assert rig.snapshot().configured  # the emulator was handshaken and configured


def test_a_null_connect_without_any_port_says_which_to_set(client: TestClient):
    response = client.post("/rig/connect", content=b"null", headers=JSON)
    assert response.status_code == 422 and "VOXPLORE_RIG_PORT" in response.text
    assert response.json()["detail"][0]["loc"] == ["body", "port"]


def test_bad_connects_are_answered_with_a_message(client: TestClient):
    no_port = client.post("/rig/connect")
    assert no_port.status_code == 422 and "VOXPLORE_RIG_PORT" in no_port.text
    missing = client.post("/rig/connect", json={"port": "/dev/voxplore-no-such-port"})
    assert missing.status_code == 409 and "cannot open" in missing.json()["detail"]
    assert client.post("/rig/connect", json={"port": 3}).status_code == 422
    assert client.post("/rig/estop/clear").status_code == 409
    assert client.post("/rig/estop").status_code == 200  # always allowed


def test_rig_check_command(rig: EmulatedRig, capsys: pytest.CaptureFixture[str]):
    assert voxplore(["rig", "check", rig.port, "--seconds", "0.3"]) == 0
    assert "connected to voxplore-rig v100" in capsys.readouterr().out
    assert voxplore(["rig", "check", "/dev/voxplore-no-such-port", "--seconds", "0.1"]) == 1
    assert "rig check failed" in capsys.readouterr().out
    with pytest.raises(SystemExit) as refused:
        voxplore(["rig", "check", rig.port, "--seconds", "-1"])
    assert refused.value.code == 2


def test_rig_emulator_command_prints_its_port_until_interrupted():
    started_s = time.monotonic()
    emulator = subprocess.Popen(
        [sys.executable, "-m", "server.cli", "rig", "emulator", "--seed", "1"],
        cwd=REPO_ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert emulator.stdout is not None
        port = emulator.stdout.readline().strip()
        assert port.startswith("/dev/")
        startup_s = time.monotonic() - started_s
        out = io.StringIO()
        assert rig_check(port, 0.2, out=out) == 0, out.getvalue()
        emulator.send_signal(signal.SIGINT)  # Ctrl-C
        # stopping takes a fraction of starting: give it the start's time on this machine now
        _, errors = emulator.communicate(timeout=max(DEADLINE_S, 2 * startup_s))
        assert emulator.returncode == 0 and "emulated rig stopped" in errors, errors
    finally:
        if emulator.poll() is None:
            emulator.kill()
            emulator.wait()
