"""Remote operation of the lab rig, end to end (issue 18's "Done when"): the service on
127.0.0.2 (loopback, not the default address) with a token and TLS from a certificate made
here, the emulated rig, the Python client and `voxplore remote` in a process of its own.

The emulator's snapshot is the independent truth of what the valves did. Every wait polls with
a deadline; the remote CLI's watch is read line by line as it prints.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from hardware.device_model import RigPhysics
from hardware.emulator import EmulatedRig
from hardware.protocol import Action
from server.cli import main as voxplore
from server.client import Unauthorized, VoxploreClient
from server.schemas import SessionCreate, SessionPublic
from tests.conftest import REPO_ROOT
from tests.server.live import Lines, LiveService

HOST = "127.0.0.2"
TOKEN = "lab-token-18"
RIG_SETTINGS = {"rig_settle_s": 0.1, "rig_command_margin_s": 0.2}
DEADLINE_S = 60.0
# Each test ends its session itself (e-stop, stop), so a session is given steps for far longer
# than any wait: on a busy machine (load 6 on 2 cores) `voxplore remote watch` alone takes 20 s
# and more to start (it imports the whole command line), and a 20 s session (200 steps of 0.1 s)
# could end before the watch saw it run.
SESSION_STEPS = 10_000  # 1000 s of 0.1 s steps


@pytest.fixture
def certificate(tmp_path: Path) -> tuple[Path, Path]:
    """A self-signed certificate for 127.0.0.2 and its key (openssl; cryptography is not in
    uv.lock). Skipped only where openssl is missing, never in CI."""
    openssl = shutil.which("openssl")
    if openssl is None:
        if os.environ.get("CI") == "true":
            pytest.fail("openssl is needed to make the test's TLS certificate, and CI has none")
        pytest.skip("openssl is not installed: no TLS certificate can be made for this test")
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run(
        [openssl, "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-days", "1",
         "-keyout", str(key), "-out", str(cert), "-subj", f"/CN={HOST}",
         "-addext", f"subjectAltName=IP:{HOST}"],
        check=True,
        capture_output=True,
        timeout=DEADLINE_S,
    )  # fmt: skip
    return cert, key


@pytest.fixture
def rig() -> Iterator[EmulatedRig]:
    with EmulatedRig(physics=RigPhysics().noiseless(), seed=3) as emulated:
        yield emulated


@pytest.fixture
def service(tmp_path: Path, certificate: tuple[Path, Path]) -> Iterator[LiveService]:
    cert, key = certificate
    with LiveService(
        tmp_path / "data",
        host=HOST,
        api_token=TOKEN,
        tls_certfile=cert,
        tls_keyfile=key,
        **RIG_SETTINGS,
    ) as live:
        yield live


@pytest.fixture
def client(
    service: LiveService, certificate: tuple[Path, Path], monkeypatch: pytest.MonkeyPatch
) -> Iterator[VoxploreClient]:
    monkeypatch.setenv("VOXPLORE_API_TOKEN", TOKEN)  # for `voxplore remote` run in-process
    with VoxploreClient(service.url, token=TOKEN, verify=certificate[0], timeout_s=30.0) as made:
        yield made


def remote(service: LiveService, cert: Path, *arguments: str) -> subprocess.Popen[str]:
    """`voxplore remote` in a process of its own, as a researcher's machine would run it."""
    return subprocess.Popen(
        [sys.executable, "-m", "server.cli", "remote", "--ca-file", str(cert), service.url,
         *arguments],
        cwd=REPO_ROOT,
        env={**os.environ, "VOXPLORE_API_TOKEN": TOKEN},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip


def progress_lines(process: subprocess.Popen[str], count: int) -> Lines:
    """The watch's output, once `count` progress lines came (with the deadline)."""
    assert process.stdout is not None
    output = Lines(process.stdout)
    try:
        output.wait_for(
            lambda lines: len([line for line in lines if " step " in line]) >= count, DEADLINE_S
        )
    except AssertionError:
        process.kill()
        raise
    return output


def rig_session(client: VoxploreClient, steps: int = SESSION_STEPS) -> str:
    request = SessionCreate.model_validate(
        {
            "backend": "rig",
            "controller": "sine",  # swells every chamber in turn
            "parameters": {"steps": steps, "control_interval_s": 0.1, "calibration_steps": 1},
        }
    )
    return client.create(request).id


def wait_session(
    client: VoxploreClient, session_id: str, done: Callable[[SessionPublic], bool]
) -> SessionPublic:
    give_up = time.monotonic() + DEADLINE_S
    while not done(session := client.session(session_id)):
        if time.monotonic() > give_up:
            pytest.fail(f"session never got there: {session}")
        time.sleep(0.02)
    return session


def test_a_rig_session_over_tls_through_the_client_and_the_remote_cli(
    service: LiveService,
    client: VoxploreClient,
    rig: EmulatedRig,
    certificate: tuple[Path, Path],
    capsys: pytest.CaptureFixture[str],
):
    cert = certificate[0]
    assert service.url.startswith(f"https://{HOST}:")
    with VoxploreClient(service.url, verify=cert) as anonymous, pytest.raises(Unauthorized):
        anonymous.rig_connect(rig.port)  # nothing moves the rig without the token
    assert client.rig_connect(rig.port).connected
    session_id = rig_session(client)
    assert voxplore(["remote", "--ca-file", str(cert), service.url, "start", session_id]) == 0
    assert "running" in capsys.readouterr().out

    watch = remote(service, cert, "watch", session_id)
    output = progress_lines(watch, 3)  # three steps watched, live
    assert all("TiPI" in line for line in output.seen if " step " in line)
    assert rig.wait_for(lambda s: Action.INFLATE in s.actions, DEADLINE_S)

    assert voxplore(["remote", "--ca-file", str(cert), service.url, "estop"]) == 0
    assert "latched: True" in capsys.readouterr().out
    assert rig.wait_for(
        lambda s: s.estop_latched and all(a is Action.DEFLATE for a in s.actions), DEADLINE_S
    )  # the emulator vented and latched
    lines = output.to_the_end(DEADLINE_S)  # the watch ends with the session
    assert watch.wait(DEADLINE_S) == 1
    assert lines[-1].startswith(f"session {session_id}") and "failed" in lines[-1]
    assert "e-stop" in client.session(session_id).message
    assert voxplore(["remote", "--ca-file", str(cert), service.url, "status"]) == 0
    assert "E-STOP LATCHED" in capsys.readouterr().out


def test_a_killed_client_leaves_the_rig_session_running_and_a_new_one_controls_it(
    service: LiveService,
    client: VoxploreClient,
    rig: EmulatedRig,
    certificate: tuple[Path, Path],
):
    client.rig_connect(rig.port)
    session_id = rig_session(client)
    client.start(session_id)
    watch = remote(service, certificate[0], "watch", session_id)
    progress_lines(watch, 2)
    watch.kill()  # the researcher's machine goes away mid-session
    watch.wait(DEADLINE_S)
    seen = client.session(session_id).steps_done
    wait_session(client, session_id, lambda s: s.state.value == "running" and s.steps_done > seen)

    with VoxploreClient(service.url, token=TOKEN, verify=certificate[0]) as again:
        frames = again.stream(session_id)
        first = next(frames)
        assert first.step > seen  # the stream comes back where the session is now
        frames.close()
        assert again.pause(session_id).state.value in ("running", "paused")
        wait_session(again, session_id, lambda s: s.state.value == "paused")
        assert again.resume(session_id).state.value == "running"
        assert again.stop(session_id).state.value == "stopped"
    assert rig.wait_for(lambda s: all(a is Action.DEFLATE for a in s.actions), DEADLINE_S)
