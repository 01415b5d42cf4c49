"""Videos and snapshots of sessions: `GET /sessions/{id}/video`, `/snapshot.png`, and
`voxplore render` of a session (by --data-dir and by --service). Frame counts are checked by
decoding with PyAV against fps × recorded duration / speed + 1."""

from __future__ import annotations

import io
import time
from collections.abc import Iterator
from pathlib import Path

import av
import httpx
import numpy as np
import pytest
from fastapi.testclient import TestClient

from server import media
from server.cli import main
from tests.server.conftest import DEADLINE_S, create, wait_state
from tests.server.live import LiveService

STEPS = 6
INTERVAL_S = 0.1
SMALL = {"width": 96, "height": 64}


def decoded_frames(data: bytes) -> list[np.ndarray]:
    with av.open(io.BytesIO(data)) as container:
        return [frame.to_ndarray(format="rgb24") for frame in container.decode(video=0)]


@pytest.fixture
def finished(client: TestClient) -> str:
    """A session that ran STEPS steps of INTERVAL_S (its recording: the rest pose, then the
    frames of each step)."""
    session = create(client, parameters={"steps": STEPS, "control_interval_s": INTERVAL_S})
    client.post(f"/sessions/{session['id']}/start")
    wait_state(client, session["id"], "finished")
    return session["id"]


@pytest.mark.parametrize("video_format", ["mp4", "gif"])
def test_a_session_video_decodes_with_the_frames_of_its_duration(client, finished, video_format):
    fps, speed = 20.0, 0.1
    answer = client.get(
        f"/sessions/{finished}/video",
        params={"format": video_format, "fps": fps, "speed": speed, **SMALL},
    )
    assert answer.status_code == 200, answer.text
    assert answer.headers["content-type"] == {"mp4": "video/mp4", "gif": "image/gif"}[video_format]
    frames = decoded_frames(answer.content)
    duration_s = STEPS * INTERVAL_S  # from the rest pose at 0 to the end of the last step
    assert len(frames) == round(duration_s * fps / speed) + 1
    assert frames[0].shape == (SMALL["height"], SMALL["width"], 3)


def test_a_snapshot_is_a_png_of_its_size(client, finished):
    answer = client.get(f"/sessions/{finished}/snapshot.png", params={"step": 3, **SMALL})
    assert answer.status_code == 200 and answer.headers["content-type"] == "image/png"
    assert answer.content[:8] == b"\x89PNG\r\n\x1a\n"
    (image,) = decoded_frames(answer.content)
    assert image.shape == (SMALL["height"], SMALL["width"], 3)


def test_a_snapshot_at_a_steps_recorded_time_is_the_snapshot_of_that_step(client, finished):
    end_of_step_2 = client.get(f"/sessions/{finished}/steps").json()["data"][1]["time_s"]
    url = f"/sessions/{finished}/snapshot.png"
    by_step = decoded_frames(client.get(url, params={"step": 2, **SMALL}).content)[0]
    by_time = decoded_frames(client.get(url, params={"time_s": end_of_step_2, **SMALL}).content)
    step_1 = decoded_frames(client.get(url, params={"step": 1, **SMALL}).content)[0]
    same = np.abs(by_time[0].astype(int) - by_step).mean()
    assert same < 0.5
    assert same < np.abs(by_time[0].astype(int) - step_1).mean()  # not just any pose


def test_video_errors(client, finished, monkeypatch):
    def detail(answer) -> str:
        body = answer.json()["detail"]
        return body if isinstance(body, str) else body[0]["msg"]

    unknown = client.get("/sessions/nope/video")
    assert unknown.status_code == 404 and "no session 'nope'" in detail(unknown)
    past = client.get(f"/sessions/{finished}/video", params={"from_step": 50})
    assert past.status_code == 422 and f"steps 0..{STEPS}, none in 50..the last" in detail(past)
    assert client.get(f"/sessions/{finished}/video", params={"format": "avi"}).status_code == 422
    odd = client.get(f"/sessions/{finished}/video", params={"width": 101})
    assert odd.status_code == 422 and "even number" in detail(odd)
    monkeypatch.setattr(media, "MAX_VIDEO_FRAMES", 10)
    long = client.get(f"/sessions/{finished}/video", params={"fps": 20, "speed": 0.1})
    assert long.status_code == 422
    assert "121 frames" in detail(long) and "over the limit of 10" in detail(long)
    big = client.get(f"/sessions/{finished}/snapshot.png", params={"width": 2000, "height": 1000})
    assert big.status_code == 422 and "over the limit" in detail(big)


def test_a_session_without_poses_says_so(client):
    created = create(client)  # never started: no rest pose stored yet
    answer = client.get(f"/sessions/{created['id']}/video")
    assert answer.status_code == 422
    assert "has no recorded poses" in answer.json()["detail"][0]["msg"]


@pytest.fixture
def service(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[LiveService]:
    monkeypatch.delenv("VOXPLORE_API_TOKEN", raising=False)
    with LiveService(tmp_path / "live") as live:
        yield live


def finished_over_http(url: str) -> str:
    """A session of the live service at `url` that ran STEPS steps (polled with a deadline)."""
    with httpx.Client(base_url=url, timeout=30.0) as http:
        body = {"parameters": {"steps": STEPS, "control_interval_s": INTERVAL_S}}
        session_id = http.post("/sessions", json=body).json()["id"]
        http.post(f"/sessions/{session_id}/start")
        give_up = time.monotonic() + DEADLINE_S
        while http.get(f"/sessions/{session_id}").json()["state"] != "finished":
            if time.monotonic() > give_up:
                pytest.fail("the session did not finish")
            time.sleep(0.02)
    return str(session_id)


def test_render_a_session_from_its_data_folder_and_from_the_service(service, tmp_path, capsys):
    session_id = finished_over_http(service.url)
    size = ["--size", "96x64", "--fps", "20", "--speed", "0.1"]
    expected = round(STEPS * INTERVAL_S * 20 / 0.1) + 1
    local = tmp_path / "local.mp4"
    data_dir = str(service.settings.data_dir)
    assert main(["render", session_id, "--data-dir", data_dir, "--out", str(local), *size]) == 0
    assert len(decoded_frames(local.read_bytes())) == expected
    remote = tmp_path / "remote.gif"
    assert main(["render", session_id, "--service", service.url, "--out", str(remote), *size]) == 0
    assert len(decoded_frames(remote.read_bytes())) == expected
    capsys.readouterr()
    missing = ["render", "nope", "--service", service.url, "--out", str(tmp_path / "x.mp4")]
    assert main(missing) == 1
    assert "answered 404: no session 'nope'" in capsys.readouterr().err
    assert main(["render", "nope", "--data-dir", data_dir, "--out", str(local)]) == 1
    assert "no session 'nope'" in capsys.readouterr().err
