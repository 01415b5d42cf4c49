"""`voxplore remote URL ...` against a real service on 127.0.0.1 with a token."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from server.cli import main as voxplore
from server.client import VoxploreClient
from server.schemas import SessionCreate
from tests.server.live import LiveService, free_port

TOKEN = "s3cret"
QUICK = {"steps": 4, "control_interval_s": 0.1, "calibration_steps": 1}


@pytest.fixture
def service(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[LiveService]:
    with LiveService(tmp_path / "data", api_token=TOKEN) as live:
        monkeypatch.setenv("VOXPLORE_API_TOKEN", TOKEN)
        yield live


def created(service: LiveService) -> str:
    with VoxploreClient(service.url, token=TOKEN) as client:
        return client.create(SessionCreate.model_validate({"parameters": QUICK})).id


def test_start_watch_and_status(service: LiveService, capsys: pytest.CaptureFixture[str]):
    session_id = created(service)
    assert voxplore(["remote", service.url, "start", session_id]) == 0
    assert f"session {session_id}" in capsys.readouterr().out
    assert voxplore(["remote", service.url, "watch", session_id]) == 0  # until it ends
    lines = capsys.readouterr().out.splitlines()
    assert lines[-1].startswith(f"session {session_id}") and "finished, 4/4 steps" in lines[-1]
    progress = [line for line in lines if " step " in line and "TiPI" in line]
    assert progress and all("distance" in line and "mm" in line for line in progress)
    assert voxplore(["remote", service.url, "status"]) == 0
    out = capsys.readouterr().out
    assert "0 live" in out and "rig: disconnected" in out


def test_stop_and_estop(service: LiveService, capsys: pytest.CaptureFixture[str]):
    session_id = created(service)
    assert voxplore(["remote", service.url, "stop", session_id]) == 0
    assert "stopped" in capsys.readouterr().out
    assert voxplore(["remote", service.url, "estop"]) == 0  # allowed in every rig state
    assert "latched" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("arguments", "token", "expected"),
    [
        (["start", "nope"], TOKEN, "404: no session 'nope'"),
        (["start", "{id}"], "wrong", "403"),
        (["start", "{id}"], "", "401"),
        (["watch", "nope"], TOKEN, "404"),
    ],
)
def test_errors_are_one_line_and_a_failure_status(
    service: LiveService,
    capsys: pytest.CaptureFixture[str],
    monkeypatch: pytest.MonkeyPatch,
    arguments: list[str],
    token: str,
    expected: str,
):
    session_id = created(service)
    monkeypatch.setenv("VOXPLORE_API_TOKEN", token)
    code = voxplore(["remote", service.url, *(a.format(id=session_id) for a in arguments)])
    err = capsys.readouterr().err
    assert code == 1 and err.startswith("voxplore remote: ") and expected in err
    assert err.count("\n") == 1


def test_a_bad_or_dead_url_is_one_line(capsys: pytest.CaptureFixture[str]):
    assert voxplore(["remote", "lab-rig:8000", "status"]) == 1
    assert "is not a service URL" in capsys.readouterr().err
    url = f"http://127.0.0.1:{free_port()}"
    assert voxplore(["remote", "--timeout", "2", url, "status"]) == 1
    err = capsys.readouterr().err
    assert "did not answer" in err and err.count("\n") == 1
