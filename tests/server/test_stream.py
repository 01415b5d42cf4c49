"""The live stream under many clients: one encoding per frame, no polling per client, and
clients that never read slow nothing down.

Nothing here is timed: each test counts (encodings, the event loop's callbacks) or waits for an
outcome with a deadline, so it holds on a busy machine.
"""

from __future__ import annotations

import asyncio
import base64
import contextlib
import json
import os
import socket
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
import uvicorn
from fastapi.testclient import TestClient
from starlette.websockets import WebSocketDisconnect
from websockets.exceptions import ConnectionClosedOK
from websockets.sync.client import connect

from server.app import create_app
from server.frames import Frame
from server.settings import Settings
from tests.server.conftest import DEADLINE_S, create, wait_state

CLIENTS = 50
QUIET_DEADLINE_S = 10.0


def read_until_closed(socket_: Any) -> tuple[list[dict[str, Any]], int]:
    """Every message of a TestClient websocket until the server closes it, and the close code."""
    messages = []
    try:
        while True:
            messages.append(socket_.receive_json())
    except WebSocketDisconnect as closed:
        return messages, closed.code


def test_a_frame_is_encoded_once_however_many_clients_watch_it(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
):
    encodings: list[tuple[int, bool]] = []
    to_json = Frame.to_json

    def counted(frame: Frame, voxels: bool = False) -> dict[str, Any]:
        encodings.append((frame.step, voxels))
        return to_json(frame, voxels)

    monkeypatch.setattr(Frame, "to_json", counted)
    session = create(client, controller="sine", parameters={"steps": 20})
    with contextlib.ExitStack() as sockets:
        streams = [
            sockets.enter_context(
                client.websocket_connect(f"/sessions/{session['id']}/stream?voxels={i % 2 == 0}")
            )
            for i in range(10)
        ]
        client.post(f"/sessions/{session['id']}/start")
        received = [read_until_closed(stream) for stream in streams]

    assert wait_state(client, session["id"], "finished")["steps_done"] == 20
    for messages, code in received:
        steps = [m["step"] for m in messages]
        assert code == 1000 and steps[-1] == 20 and steps == sorted(set(steps))
    sent = sum(len(messages) for messages, _ in received)
    assert sent > 2 * 20  # the clients together took more messages than there were frames...
    assert len(encodings) <= 2 * 20  # ...but each frame was encoded at most once per kind
    assert len(set(encodings)) == len(encodings)
    assert set(received[0][0][-1]) >= {"step", "voxel_position_m", "voxel_orientation"}
    assert "voxel_position_m" not in received[1][0][-1]


def count_loop_callbacks(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Count every callback any asyncio loop of this process runs (a task step, a timer, a
    thread's call_soon_threadsafe): what the event loop wakes up for."""
    count = [0]
    run = asyncio.events.Handle._run

    def counted(handle: asyncio.events.Handle) -> None:
        count[0] += 1
        run(handle)

    monkeypatch.setattr(asyncio.events.Handle, "_run", counted)
    return count


def test_idle_stream_clients_cost_the_event_loop_nothing(
    client: TestClient, monkeypatch: pytest.MonkeyPatch
):
    session = create(client)  # created, never started: its streams stay open and get nothing
    callbacks = count_loop_callbacks(monkeypatch)
    with contextlib.ExitStack() as sockets:
        for _ in range(CLIENTS):
            sockets.enter_context(client.websocket_connect(f"/sessions/{session['id']}/stream"))
        # Connecting costs callbacks; then a quiet half second must come, with fewer callbacks
        # than clients (a client polling the bus would cost dozens each).
        windows = []
        give_up = time.monotonic() + QUIET_DEADLINE_S
        while time.monotonic() < give_up:
            before = callbacks[0]
            time.sleep(0.5)
            windows.append(callbacks[0] - before)
            if windows[-1] < CLIENTS:
                break
        assert windows[-1] < CLIENTS, f"loop callbacks per half second: {windows}"
        assert client.get("/health").status_code == 200


# --- a real server: clients that never read fill their TCP buffers -----------------------


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.fixture
def live_server(tmp_path: Path) -> Iterator[str]:
    """The app on uvicorn in a thread; yields its host:port."""
    settings = Settings(data_dir=tmp_path / "data", viewer_enabled=False, port=free_port())
    app = create_app(settings)
    server = uvicorn.Server(
        uvicorn.Config(app, host="127.0.0.1", port=settings.port, log_level="error")
    )
    thread = threading.Thread(target=server.run, name="uvicorn", daemon=True)
    thread.start()
    give_up = time.monotonic() + DEADLINE_S
    while not server.started:
        assert thread.is_alive() and time.monotonic() < give_up, "the server did not start"
        time.sleep(0.02)
    try:
        yield f"127.0.0.1:{settings.port}"
    finally:
        server.should_exit = True
        thread.join(DEADLINE_S)


def never_reading_client(address: str, path: str) -> socket.socket:
    """A websocket client that completes the handshake and then reads nothing, ever."""
    host, port = address.split(":")
    sock = socket.create_connection((host, int(port)), timeout=DEADLINE_S)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        f"GET {path} HTTP/1.1\r\nHost: {address}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
        f"Sec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n\r\n".encode()
    )
    answer = b""
    while b"\r\n\r\n" not in answer:
        answer += sock.recv(1)  # byte by byte: no frame is read past the handshake
    assert answer.startswith(b"HTTP/1.1 101"), answer
    return sock


def test_clients_that_never_read_do_not_stop_a_session_and_a_reader_gets_the_newest_frame(
    live_server: str,
):
    steps = 60
    with httpx.Client(base_url=f"http://{live_server}", timeout=DEADLINE_S) as api:
        body = {"controller": "sine", "parameters": {"steps": steps, "control_interval_s": 0.1}}
        session = api.post("/sessions", json=body).json()
        path = f"/sessions/{session['id']}/stream?voxels=true"
        stalled = [never_reading_client(live_server, path) for _ in range(CLIENTS)]
        try:
            with connect(f"ws://{live_server}{path}", open_timeout=DEADLINE_S) as reader:
                api.post(f"/sessions/{session['id']}/start")
                received: list[int] = []
                with contextlib.suppress(ConnectionClosedOK):
                    while True:
                        message = reader.recv(timeout=DEADLINE_S)
                        received.append(json.loads(message)["step"])
                close_code = reader.close_code
            state = wait_for(lambda: api.get(f"/sessions/{session['id']}").json(), finished)
        finally:
            for sock in stalled:
                sock.close()

    assert state["state"] == "finished" and state["steps_done"] == steps
    assert received == sorted(set(received)) and received[-1] == steps  # newest frame last
    assert close_code == 1000


def finished(session: dict[str, Any]) -> bool:
    return session["state"] in {"finished", "failed", "diverged", "stopped"}


def wait_for(read: Callable[[], dict[str, Any]], done: Callable[[dict[str, Any]], bool]) -> Any:
    give_up = time.monotonic() + DEADLINE_S
    while not done(value := read()):
        assert time.monotonic() < give_up, f"never reached: {value}"
        time.sleep(0.05)
    return value
