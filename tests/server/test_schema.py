"""The API against its own OpenAPI schema (schemathesis): no 5xx, every response as documented."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.specs.openapi.checks import (
    content_type_conformance,
    response_schema_conformance,
    status_code_conformance,
)

from server.app import create_app
from server.settings import Settings

CHECKS = [
    not_a_server_error,
    status_code_conformance,
    content_type_conformance,
    response_schema_conformance,
]


DATA_DIR = Path(tempfile.mkdtemp(prefix="voxplore-schema-"))
# Sessions stay small: one runs at a time, for at most 50 steps.
APP = create_app(
    Settings(
        data_dir=DATA_DIR,
        max_running_sessions=1,
        max_steps=50,
        shutdown_timeout_s=1.0,
        viewer_enabled=False,
        allowed_hosts=["testserver"],  # the host name of schemathesis' ASGI client
    )
)
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@pytest.fixture(scope="module", autouse=True)
def live_app():
    """Run the app's lifespan around the tests, with one finished session holding steps."""
    with TestClient(APP) as client:
        session = client.post(
            "/sessions",
            json={"controller": "sine", "parameters": {"control_interval_s": 0.1, "steps": 8}},
        ).json()
        client.post(f"/sessions/{session['id']}/start")
        yield
    shutil.rmtree(DATA_DIR, ignore_errors=True)


@pytest.mark.slow
@schema.parametrize()
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
def test_every_operation_answers_as_its_schema_says(case):
    case.call_and_validate(checks=CHECKS)
