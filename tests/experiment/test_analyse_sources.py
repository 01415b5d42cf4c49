"""`voxplore analyse SOURCE`: a session exported by the service, the run directory written from it
and the session fetched from a running service (`--service`) give the same report; sources that
are none of these end with a clear one-line error."""

from __future__ import annotations

import json
import os
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import pytest

from experiment.remote import TOKEN_VARIABLE, ServiceError, download_session
from experiment.runs import read_run, write_run
from exploration.records import to_parquet
from server.cli import main
from tests.experiment.conftest import WAVE, motor_run
from tests.web.service import LiveService, free_port

TINY_REPLAY_ARGS = [
    "--replays", "1", "--measured-cycles", "2", "--warmup-cycles", "0", "--mi-steps", "8",
    "--mi-surrogates", "5", "--workers", "1",
]  # fmt: skip
SINE_SESSION = {
    "robot": "inchworm",
    "controller": "sine",
    "seed": 3,
    # An odd period and a lag that is no multiple of 1/(2·period): no motor command is a zero
    # of the sine but motor 0's at whole cycles (always ≤ 0), so the motor signs repeat exactly.
    "parameters": {
        "steps": 16,
        "control_interval_s": 0.5,
        "sine_period_steps": 5.0,
        "sine_phase_lag": 0.13,
    },
}
DEADLINE_S = 120.0
WALL_TIME_FIELDS = ("wall_time_s", "exploration_wall_time_s")
INCHWORM_FILE = Path(__file__).resolve().parents[2] / "sim" / "robots" / "inchworm.vxa"


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[LiveService]:
    """The service on uvicorn on a free loopback port, with no token and no VOXPLORE_* setting."""
    with pytest.MonkeyPatch.context() as patch:
        for name in [name for name in os.environ if name.startswith("VOXPLORE_")]:
            patch.delenv(name)
        with LiveService(tmp_path_factory.mktemp("service"), viewer_enabled=False) as live:
            yield live


@pytest.fixture(scope="module")
def finished_session(service: LiveService) -> str:
    """The id of a finished 16-step sine session (period 5 steps) on `service`."""
    created = service.api.post("/sessions", json=SINE_SESSION)
    assert created.status_code == 201, created.text
    session_id = created.json()["id"]
    assert service.api.post(f"/sessions/{session_id}/start").status_code == 200
    give_up = time.monotonic() + DEADLINE_S
    while (state := service.api.get(f"/sessions/{session_id}").json()["state"]) != "finished":
        if time.monotonic() > give_up:
            pytest.fail(f"the session never finished: it is {state}")
        time.sleep(0.05)
    return session_id


def report_without_wall_times(path: Path) -> dict[str, Any]:
    """report.json with its wall-time fields (which differ between any two runs) removed."""

    def strip(value: Any) -> Any:
        if isinstance(value, dict):
            return {k: strip(v) for k, v in value.items() if k not in WALL_TIME_FIELDS}
        if isinstance(value, list):
            return [strip(item) for item in value]
        return value

    return strip(json.loads((path / "report.json").read_text()))


@pytest.mark.slow
def test_a_file_a_run_directory_and_the_service_give_the_same_report(
    service, finished_session, tmp_path, monkeypatch, capsys
):
    monkeypatch.chdir(tmp_path)
    exported = service.api.get(f"/sessions/{finished_session}/steps.parquet")
    assert exported.status_code == 200
    (tmp_path / "session.parquet").write_bytes(exported.content)
    write_run(tmp_path / "run", read_run(tmp_path / "session.parquet"))
    url = str(service.api.base_url)

    assert main(["analyse", "session.parquet", *TINY_REPLAY_ARGS]) == 0
    assert main(["analyse", "run", *TINY_REPLAY_ARGS]) == 0
    assert main(["analyse", finished_session, "--service", url, *TINY_REPLAY_ARGS]) == 0

    from_file = report_without_wall_times(tmp_path / "session-analysis")
    from_run_dir = report_without_wall_times(tmp_path / "run" / "analysis")
    from_service = report_without_wall_times(tmp_path / f"analysis-{finished_session}")
    assert from_file == from_run_dir == from_service
    (run,) = from_file["runs"]
    assert run["seed"] == 3 and run["robot"] == "inchworm" and run["steps"] == 16
    # Three whole cycles of a 5-step sine: one pattern of period 5, replayed.
    assert run["cycle_lengths"] == [5]
    assert run["pattern_table"][0]["distance_per_cycle_replays_mm"]
    assert from_file["exploration"]["sine_period_steps"] == 5.0
    assert "Traceback" not in capsys.readouterr().err


def test_an_unknown_session_is_a_one_line_error(service, capsys):
    url = str(service.api.base_url)
    assert main(["analyse", "no-such-session", "--service", url, *TINY_REPLAY_ARGS]) == 1
    error = capsys.readouterr().err
    assert error.startswith("error: ") and error.count("\n") == 1
    assert f"the service at {url} has no session 'no-such-session'" in error


def test_an_unreachable_service_is_a_one_line_error(capsys):
    url = f"http://127.0.0.1:{free_port()}"  # nothing listens there
    assert main(["analyse", "abc", "--service", url, *TINY_REPLAY_ARGS]) == 1
    error = capsys.readouterr().err
    assert f"error: cannot reach the service at {url}" in error and error.count("\n") == 1


def test_the_download_sends_the_api_token_when_one_is_set(monkeypatch):
    seen: list[httpx.Request] = []

    def answer(request: httpx.Request) -> httpx.Response:
        seen.append(request)
        return httpx.Response(200, content=b"PAR1")

    monkeypatch.setenv(TOKEN_VARIABLE, "s3cret")
    with httpx.Client(transport=httpx.MockTransport(answer)) as client:
        assert download_session("http://service:8000/", "ab12", client) == b"PAR1"
    assert str(seen[0].url) == "http://service:8000/sessions/ab12/steps.parquet"
    assert seen[0].headers["Authorization"] == "Bearer s3cret"


def test_a_refused_download_says_to_set_the_token(monkeypatch):
    monkeypatch.delenv(TOKEN_VARIABLE, raising=False)
    with (
        httpx.Client(transport=httpx.MockTransport(lambda _: httpx.Response(401))) as client,
        pytest.raises(ServiceError, match=TOKEN_VARIABLE),
    ):
        download_session("http://service:8000", "ab12", client)


def test_a_file_that_is_neither_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "steps.csv").write_text("step,time_s\n1,0.5\n")
    assert main(["analyse", str(tmp_path / "steps.csv"), *TINY_REPLAY_ARGS]) == 1
    error = capsys.readouterr().err
    assert "neither a run directory nor an exported .parquet file" in error
    assert error.count("\n") == 1


def test_a_parquet_file_that_is_not_a_run_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "other.parquet").write_bytes(b"not parquet at all")
    assert main(["analyse", str(tmp_path / "other.parquet"), *TINY_REPLAY_ARGS]) == 1
    error = capsys.readouterr().err
    assert "error: cannot read the run in" in error and error.count("\n") == 1


def test_a_robot_that_is_not_built_in_needs_its_file(tmp_path, capsys):
    motors = np.vstack([np.zeros((2, 3)), np.tile(WAVE, (3, 1))])
    record = motor_run(motors)
    uploaded = type(record)(**{**record.__dict__, "params": record.params | {"robot": "worm-2"}})
    (tmp_path / "worm.parquet").write_bytes(to_parquet(uploaded))

    assert main(["analyse", str(tmp_path / "worm.parquet"), *TINY_REPLAY_ARGS]) == 1
    error = capsys.readouterr().err
    assert "the run's robot 'worm-2' is not a built-in robot" in error
    assert "--robot PATH" in error and error.count("\n") == 1

    args = ["analyse", str(tmp_path / "worm.parquet"), "--robot", str(INCHWORM_FILE)]
    assert main([*args, *TINY_REPLAY_ARGS]) == 0
    report = json.loads((tmp_path / "worm-analysis" / "report.json").read_text())
    assert report["robot"] == str(INCHWORM_FILE)
    assert report["runs"][0]["cycle_lengths"] == [3]


def test_a_robot_file_that_cannot_be_read_is_a_one_line_error(tmp_path, capsys):
    (tmp_path / "run.parquet").write_bytes(to_parquet(motor_run(np.ones((4, 3)))))
    args = ["analyse", str(tmp_path / "run.parquet"), "--robot", str(tmp_path / "none.vxa")]
    assert main([*args, *TINY_REPLAY_ARGS]) == 1
    error = capsys.readouterr().err
    assert "cannot read the robot file" in error and error.count("\n") == 1
