"""The API against its own OpenAPI schema (schemathesis): no 5xx, every response as documented.

Two runs: one on an open server, and one on a server with an API token, sending the token so
that the calls that change things get past the front door, with extreme numbers (NaN, ±inf,
±1e308, integers past 64 bits, the smallest subnormal) mixed into the JSON bodies and the query
strings. Schemathesis itself only generates finite numbers (its `GenerationConfig` has no
option for others, 4.32), so the test swaps them in, in every phase's cases (examples, coverage,
fuzzing); JSON bodies go out as the bytes Python's `json.dumps` writes (`NaN`, `Infinity`),
which Starlette's JSON reader accepts.
"""

from __future__ import annotations

import json
import math
import random
import shutil
import tempfile
from pathlib import Path
from typing import Any

import pytest
import schemathesis
from fastapi.testclient import TestClient
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error
from schemathesis.core import NotSet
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

TOKEN = "s3cret"
TOKEN_DATA_DIR = Path(tempfile.mkdtemp(prefix="voxplore-schema-token-"))
TOKEN_APP = create_app(
    Settings(
        data_dir=TOKEN_DATA_DIR,
        api_token=TOKEN,
        max_running_sessions=1,
        max_steps=50,
        shutdown_timeout_s=1.0,
        viewer_enabled=False,
        allowed_hosts=["testserver"],
    )
)
token_schema = schemathesis.openapi.from_asgi("/openapi.json", TOKEN_APP)
token_schema.config.generation.update(allow_x00=True, codec="utf-8")  # NUL bytes in strings

EXTREME_NUMBERS: list[Any] = [
    math.nan,
    math.inf,
    -math.inf,
    1e308,
    -1e308,
    5e-324,
    2**64,
    -(2**63) - 1,
    10**100,
]
EXTREME_QUERY_TEXT = ["NaN", "inf", "-Infinity", "1e999", str(10**30), "-0", "1e-400"]


def with_extremes(value: Any, rng: random.Random) -> Any:
    """`value` with each of its numbers (not booleans) replaced, one time in two, by an extreme
    one."""
    if isinstance(value, bool) or value is None or isinstance(value, str | bytes):
        return value
    if isinstance(value, int | float):
        return rng.choice(EXTREME_NUMBERS) if rng.random() < 0.5 else value
    if isinstance(value, list):
        return [with_extremes(item, rng) for item in value]
    if isinstance(value, dict):
        return {key: with_extremes(item, rng) for key, item in value.items()}
    return value


def add_extremes(case: Any) -> None:
    """Put extreme numbers into a case's JSON body and numeric query values, the same ones for
    the same case (a random generator seeded by the case)."""
    rng = random.Random(repr((case.path, case.body, case.query)))
    json_body = (case.media_type or "").endswith("json")
    if json_body and not isinstance(case.body, bytes | NotSet) and case.body is not None:
        case.body = json.dumps(with_extremes(case.body, rng)).encode()  # NaN as Python writes it
    if isinstance(case.query, dict):
        case.query = {
            key: rng.choice(EXTREME_QUERY_TEXT) if numeric(value) and rng.random() < 0.5 else value
            for key, value in case.query.items()
        }


def numeric(value: Any) -> bool:
    """A number, or a query string's text of one."""
    if isinstance(value, bool):
        return False
    if isinstance(value, int | float):
        return True
    try:
        float(value)
    except (TypeError, ValueError):
        return False
    return True


@pytest.fixture(scope="module", autouse=True)
def live_app():
    """Run the apps' lifespans around the tests, each with one session holding steps."""
    auth = {"Authorization": f"Bearer {TOKEN}"}
    with TestClient(APP) as client, TestClient(TOKEN_APP, headers=auth) as token_client:
        for each in (client, token_client):
            session = each.post(
                "/sessions",
                json={"controller": "sine", "parameters": {"control_interval_s": 0.1, "steps": 8}},
            ).json()
            each.post(f"/sessions/{session['id']}/start")
        yield
    shutil.rmtree(DATA_DIR, ignore_errors=True)
    shutil.rmtree(TOKEN_DATA_DIR, ignore_errors=True)


@pytest.mark.slow
@schema.parametrize()
@settings(max_examples=25, deadline=None, suppress_health_check=list(HealthCheck))
def test_every_operation_answers_as_its_schema_says(case):
    case.call_and_validate(checks=CHECKS)


@pytest.mark.slow
@token_schema.parametrize()
@settings(max_examples=15, deadline=None, suppress_health_check=list(HealthCheck))
def test_every_operation_with_the_token_and_extreme_numbers_answers_as_documented(case):
    add_extremes(case)
    case.call_and_validate(headers={"Authorization": f"Bearer {TOKEN}"}, checks=CHECKS)
