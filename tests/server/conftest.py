"""Fixtures of the service tests: an app per test on its own data folder, and waiting helpers.

Sessions in these tests use a 0.1 s control interval and a few steps, so each runs in about a
second; every wait polls with a deadline.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from fastapi.testclient import TestClient

from server.app import create_app
from server.settings import Settings

FAST = {"control_interval_s": 0.1, "steps": 10}
"""Parameters of a quick session."""

DEADLINE_S = 60.0

TEST_HOST = "testserver"
"""The host name Starlette's test client sends; the service answers it only when told to."""


@pytest.fixture(autouse=True)
def no_voxplore_environment(monkeypatch: pytest.MonkeyPatch) -> None:
    """Settings come from each test alone, never from the caller's VOXPLORE_* variables."""
    for name in [name for name in os.environ if name.startswith("VOXPLORE_")]:
        monkeypatch.delenv(name)


@pytest.fixture
def make_client(tmp_path: Path) -> Iterator[Callable[..., TestClient]]:
    """Build (and later close) clients of apps on `tmp_path`, with settings overrides."""
    clients: list[TestClient] = []

    def make(**overrides: Any) -> TestClient:
        overrides.setdefault("viewer_enabled", False)  # the API's tests; tests/web has the viewer's
        overrides.setdefault("allowed_hosts", [TEST_HOST])
        settings = Settings(data_dir=tmp_path / "data", **overrides)
        client = TestClient(create_app(settings))
        client.__enter__()
        clients.append(client)
        return client

    yield make
    for client in reversed(clients):
        client.__exit__(None, None, None)  # a second exit (after a test's own) does nothing


@pytest.fixture
def client(make_client: Callable[..., TestClient]) -> TestClient:
    """A client of a fresh app with default settings and no token."""
    return make_client()


def create(client: TestClient, **fields: Any) -> dict[str, Any]:
    """Create a session (fast parameters unless overridden) and return it."""
    parameters = {**FAST, **fields.pop("parameters", {})}
    response = client.post("/sessions", json={"parameters": parameters, **fields})
    assert response.status_code == 201, response.text
    return response.json()


def wait_until(
    client: TestClient,
    session_id: str,
    done: Callable[[dict[str, Any]], bool],
    deadline_s: float = DEADLINE_S,
) -> dict[str, Any]:
    """Poll a session until `done(session)`; fail after the deadline."""
    give_up = time.monotonic() + deadline_s
    while True:
        session = client.get(f"/sessions/{session_id}").json()
        if done(session):
            return session
        if time.monotonic() > give_up:
            pytest.fail(f"session never reached the expected condition: {session}")
        time.sleep(0.02)


def wait_state(client: TestClient, session_id: str, *states: str) -> dict[str, Any]:
    """Poll a session until it is in one of `states`."""
    return wait_until(client, session_id, lambda s: s["state"] in states)


def all_steps(client: TestClient, session_id: str) -> list[dict[str, Any]]:
    """Every recorded step of a session, through the paged endpoint."""
    steps: list[dict[str, Any]] = []
    while True:
        page = client.get(f"/sessions/{session_id}/steps", params={"offset": len(steps)}).json()
        steps += page["data"]
        if len(steps) >= page["count"] or not page["data"]:
            return steps
