"""A server killed with SIGKILL mid-run loses nothing committed and resumes exactly."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import httpx
import numpy as np
import pytest

from tests.conftest import REPO_ROOT
from tests.server.reference import as_shown, tipi_run

STARTUP_DEADLINE_S = 90.0
RUN_DEADLINE_S = 120.0
STEPS = 40


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]


@contextmanager
def server(data_dir: Path, log: Path) -> Iterator[tuple[httpx.Client, subprocess.Popen]]:
    """`voxplore serve` in its own process, and a client once it answers."""
    port = free_port()
    env = {
        **os.environ,
        "VOXPLORE_DATA_DIR": str(data_dir),
        "VOXPLORE_PORT": str(port),
        "VOXPLORE_VIEWER_PORT": "0",
    }
    with log.open("ab") as output:
        process = subprocess.Popen(
            [sys.executable, "-m", "server.cli", "serve"],
            cwd=REPO_ROOT,
            env=env,
            stdout=output,
            stderr=subprocess.STDOUT,
        )
    client = httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10.0)
    try:
        give_up = time.monotonic() + STARTUP_DEADLINE_S
        while True:
            try:
                if client.get("/health").status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if process.poll() is not None or time.monotonic() > give_up:
                pytest.fail(f"the server did not start:\n{log.read_text()}")
            time.sleep(0.1)
        yield client, process
    finally:
        client.close()
        if process.poll() is None:
            process.terminate()
            process.wait(30)


def poll(client: httpx.Client, session_id: str, done) -> dict:
    give_up = time.monotonic() + RUN_DEADLINE_S
    while True:
        session = client.get(f"/sessions/{session_id}").json()
        if done(session):
            return session
        if time.monotonic() > give_up:
            pytest.fail(f"session stuck: {session}")
        time.sleep(0.01)


def steps_of(client: httpx.Client, session_id: str) -> list[dict]:
    return client.get(f"/sessions/{session_id}/steps", params={"limit": 10_000}).json()["data"]


@pytest.mark.slow
def test_a_killed_server_shows_the_run_interrupted_and_resumes_it_exactly(tmp_path):
    log = tmp_path / "server.log"
    with server(tmp_path / "data", log) as (client, process):
        created = client.post(
            "/sessions",
            json={
                "robot": "inchworm",
                "seed": 11,
                "parameters": {"control_interval_s": 0.1, "steps": STEPS},
            },
        ).json()
        session_id = created["id"]
        client.post(f"/sessions/{session_id}/start")
        poll(client, session_id, lambda s: s["steps_done"] >= 8)
        seen = steps_of(client, session_id)
        os.kill(process.pid, signal.SIGKILL)
        process.wait(30)
    assert len(seen) < STEPS, "the run ended before the kill; the test needs a longer one"

    with server(tmp_path / "data", log) as (client, _):
        interrupted = client.get(f"/sessions/{session_id}").json()
        kept = steps_of(client, session_id)
        assert interrupted["state"] == "interrupted"
        assert "resume" in interrupted["message"] and "{id}" not in interrupted["message"]
        assert len(kept) == interrupted["steps_done"] >= len(seen)
        assert [s["step"] for s in kept] == list(range(1, len(kept) + 1))
        assert kept[: len(seen)] == seen

        assert client.post(f"/sessions/{session_id}/resume").json()["state"] == "running"
        poll(client, session_id, lambda s: s["state"] not in ("running", "queued"))
        finished = client.get(f"/sessions/{session_id}").json()
        resumed = steps_of(client, session_id)

    assert finished["state"] == "finished", finished["message"]
    uninterrupted = tipi_run("inchworm", seed=11, steps=STEPS, control_interval_s=0.1)
    assert len(resumed) == STEPS
    for stored, expected in zip(resumed, uninterrupted, strict=True):
        assert np.array_equal(stored["motors"], expected.motors)
        assert np.array_equal(stored["sensors"], expected.sensors)
        assert stored["stats"] == as_shown(expected.stats)
