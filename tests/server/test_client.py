"""`server.client` against a real service on 127.0.0.1 with a token: every resource, the typed
errors with the service's messages, and the stream across a dropped connection.

The dropped connection goes through a small TCP relay of the test's own, whose connections the
test cuts mid-stream: the client must reconnect and go on after the last step it gave.
"""

from __future__ import annotations

import asyncio
import contextlib
import io
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from exploration.recording import decode_frames
from server.client import (
    AsyncVoxploreClient,
    Conflict,
    Invalid,
    NotFound,
    ServiceUnreachable,
    Unauthorized,
    VoxploreClient,
)
from server.schemas import ParametersUpdate, SessionCreate
from sim.robots import load_robot, robot_file
from sim.voxcad import dump_vxa
from tests.server.live import LiveService, free_port

TOKEN = "s3cret"
QUICK = {"steps": 4, "control_interval_s": 0.1, "calibration_steps": 1}
DEADLINE_S = 60.0


@pytest.fixture
def service(tmp_path: Path) -> Iterator[LiveService]:
    with LiveService(tmp_path / "data", api_token=TOKEN) as live:
        yield live


@pytest.fixture
def client(service: LiveService) -> Iterator[VoxploreClient]:
    with VoxploreClient(service.url, token=TOKEN, timeout_s=30.0) as made:
        yield made


def quick_session(client: VoxploreClient, **parameters: float) -> str:
    request = SessionCreate.model_validate({"parameters": {**QUICK, **parameters}, "seed": 1})
    return client.create(request).id


def wait_state(client: VoxploreClient, session_id: str, *states: str) -> str:
    give_up = time.monotonic() + DEADLINE_S
    while (state := client.session(session_id).state.value) not in states:
        if time.monotonic() > give_up:
            pytest.fail(f"session {session_id} stayed {state}")
        time.sleep(0.02)
    return state


def test_a_session_from_create_to_exports_through_the_client(client: VoxploreClient):
    session_id = quick_session(client)
    assert client.session(session_id).state.value == "created"
    assert session_id in [record.id for record in client.sessions().data]
    changed = client.update_parameters(session_id, ParametersUpdate(noise=0.05))
    assert changed.parameters.noise == 0.05
    assert client.start(session_id).state.value in ("running", "queued")
    frames = list(client.stream(session_id))  # ends when the session does
    assert [frame.step for frame in frames] == sorted({frame.step for frame in frames})
    assert wait_state(client, session_id, "finished") == "finished"
    steps = client.steps(session_id)
    assert steps.count == QUICK["steps"] and [s.step for s in steps.data] == [1, 2, 3, 4]
    assert not frames or frames[-1].step <= 4
    assert client.patterns(session_id).count == len(client.patterns(session_id).data)
    assert client.analysis(session_id).steps == 4
    table = pq.read_table(io.BytesIO(client.export(session_id, "parquet")))
    assert table.num_rows == 4 and b"voxplore.run" in table.schema.metadata
    assert client.export(session_id, "csv").decode().splitlines()[0].startswith("step,")
    recording = client.recording(session_id, from_step=4)
    assert recording.frame_count > 0 and set(recording.step) == {4}
    poses = decode_frames(client.recording_npz(session_id, 4, 4))
    np.testing.assert_allclose(poses.voxel_position_m, recording.voxel_position_m, atol=1e-15)


def test_pause_resume_and_stop(client: VoxploreClient):
    session_id = quick_session(client, steps=200)
    client.start(session_id)
    wait_state(client, session_id, "running")
    assert client.pause(session_id).state.value in ("running", "paused")
    wait_state(client, session_id, "paused")
    assert client.resume(session_id).state.value == "running"
    assert client.stop(session_id).state.value == "stopped"


def test_errors_are_typed_and_carry_the_services_message(
    client: VoxploreClient, service: LiveService
):
    with pytest.raises(NotFound, match="no session") as missing:
        client.session("nope")
    assert missing.value.status == 404
    session_id = quick_session(client)
    with VoxploreClient(service.url) as anonymous, pytest.raises(Unauthorized) as no_token:
        anonymous.start(session_id)
    assert no_token.value.status == 401 and "token" in no_token.value.message.lower()
    with VoxploreClient(service.url, token="wrong") as stranger, pytest.raises(Unauthorized) as bad:
        stranger.start(session_id)
    assert bad.value.status == 403
    assert client.session(session_id).state.value == "created"  # nothing changed
    client.stop(session_id)
    with pytest.raises(Conflict, match="stopped") as conflict:
        client.start(session_id)
    assert conflict.value.status == 409
    with pytest.raises(Invalid, match="VOXPLORE_MAX_STEPS") as invalid:  # the service's limit
        quick_session(client, steps=100_001)
    assert invalid.value.status == 422
    with pytest.raises(NotFound):
        list(client.stream("nope"))
    with (
        VoxploreClient(f"http://127.0.0.1:{free_port()}", timeout_s=2.0) as nowhere,
        pytest.raises(ServiceUnreachable, match="did not answer"),
    ):
        nowhere.sessions()


def test_robots_upload_list_download(client: VoxploreClient, tmp_path: Path):
    data = dump_vxa(load_robot("inchworm")).encode()
    file = tmp_path / "worm.vxa"
    file.write_bytes(data)
    robot = client.upload_robot(file, name="worm")
    assert robot.name.startswith("worm-") and robot.status == "ok"
    assert robot.name in [entry.name for entry in client.robots().data]
    assert client.robot(robot.name).cell_count == 3
    assert client.download_robot(robot.name) == data
    assert robot.requested_name == "worm" and robot.warnings == []
    assert client.download_robot("inchworm") == robot_file("inchworm").encode("iso-8859-1")
    with pytest.raises(NotFound, match="unknown robot 'octopus'"):
        client.download_robot("octopus")


def test_the_async_client_runs_a_session_and_streams_it(service: LiveService):
    async def run() -> tuple[list[int], str]:
        async with AsyncVoxploreClient(service.url, token=TOKEN, timeout_s=30.0) as client:
            request = SessionCreate.model_validate({"parameters": QUICK, "seed": 2})
            session_id = (await client.create(request)).id
            await client.start(session_id)
            steps = [frame.step async for frame in client.stream(session_id)]
            while (await client.session(session_id)).state.value != "finished":
                await asyncio.sleep(0.02)
            csv = (await client.export(session_id, "csv")).decode()
            assert len(csv.splitlines()) == 1 + 4 and (await client.analysis(session_id)).steps == 4
            assert "inchworm" in [robot.name for robot in (await client.robots()).data]
            with pytest.raises(NotFound, match="no session"):
                await client.patterns("nope")
            return steps, (await client.rig()).state

    steps, rig_state = asyncio.run(run())
    assert steps == sorted(set(steps)) and all(1 <= step <= 4 for step in steps)
    assert rig_state == "disconnected"


class Relay:
    """A TCP relay on loopback to the service, whose connections the test can cut."""

    def __init__(self, target_port: int) -> None:
        self._target = ("127.0.0.1", target_port)
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.port = self._listener.getsockname()[1]
        self._open: list[socket.socket] = []
        self._lock = threading.Lock()
        threading.Thread(target=self._accept, daemon=True).start()

    def _accept(self) -> None:
        while True:
            try:
                inbound, _ = self._listener.accept()
            except OSError:
                return
            outbound = socket.create_connection(self._target)
            with self._lock:
                self._open += [inbound, outbound]
            for source, sink in ((inbound, outbound), (outbound, inbound)):
                threading.Thread(target=self._pump, args=(source, sink), daemon=True).start()

    @staticmethod
    def _pump(source: socket.socket, sink: socket.socket) -> None:
        try:
            while data := source.recv(65536):
                sink.sendall(data)
        except OSError:
            pass
        for end in (source, sink):
            with contextlib.suppress(OSError):
                end.shutdown(socket.SHUT_RDWR)

    def cut(self) -> None:
        """Drop every connection now (as a network loss would)."""
        with self._lock:
            dropped, self._open = self._open, []
        for connection in dropped:
            with contextlib.suppress(OSError):
                connection.shutdown(socket.SHUT_RDWR)
            connection.close()

    def close(self) -> None:
        self._listener.close()
        self.cut()


def test_the_stream_reconnects_after_a_dropped_connection_and_goes_on(
    client: VoxploreClient, service: LiveService
):
    session_id = quick_session(client, steps=40)
    relay = Relay(service.settings.port)
    try:
        relayed = VoxploreClient(f"http://127.0.0.1:{relay.port}", token=TOKEN, timeout_s=30.0)
        client.start(session_id)
        steps: list[int] = []
        for frame in relayed.stream(session_id):
            steps.append(frame.step)
            if len(steps) == 2:
                relay.cut()  # the client must come back by itself
        relayed.close()
    finally:
        relay.close()
    assert len(steps) > 2, steps  # frames after the cut came through a new connection
    assert steps == sorted(set(steps))  # none twice, none back in time
    assert wait_state(client, session_id, "finished") == "finished"
