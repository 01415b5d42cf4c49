"""`voxplore serve` starts or refuses at once, and SIGTERM always ends it.

Each test runs `voxplore serve` in its own process (`python -m server.cli serve`) and polls it
with a deadline. Traffic goes to loopback addresses only: the foreign address (192.0.2.1,
TEST-NET-1) and the wildcard are only ever given to `bind`, which refuses the first and is
never reached for the second.
"""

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
import pytest

from hardware.device_model import RigPhysics
from hardware.emulator import EmulatedRig
from hardware.protocol import Action
from server.origins import OriginPolicy
from server.serve import BAD_START_EXIT_CODE, is_loopback
from server.settings import Settings
from tests.conftest import REPO_ROOT
from tests.server.live import Lines

DEADLINE_S = 60.0
"""The longest a start or a shutdown may take here, imports included, on a loaded machine."""
SIGTERM_EXIT = 128 + signal.SIGTERM


def free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def serve_process(tmp_path: Path, *args: str, **env: str) -> subprocess.Popen[str]:
    clean = {name: value for name, value in os.environ.items() if not name.startswith("VOXPLORE_")}
    return subprocess.Popen(
        [sys.executable, "-m", "server.cli", "serve", "--data-dir", str(tmp_path / "data"), *args],
        cwd=REPO_ROOT,
        env={**clean, "VOXPLORE_VIEWER_PORT": "0", "VOXPLORE_LOG_LEVEL": "info", **env},
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def ended(process: subprocess.Popen[str]) -> tuple[int, str, str]:
    """Wait (with the deadline) for the process to end; its status, stdout and stderr."""
    try:
        out, err = process.communicate(timeout=DEADLINE_S)
    except subprocess.TimeoutExpired:
        process.kill()
        out, err = process.communicate()
        pytest.fail(f"`voxplore serve` still ran after {DEADLINE_S} s:\n{out}\n{err}")
    return process.returncode, out, err


@contextmanager
def listening(port: int) -> Iterator[socket.socket]:
    with socket.create_server(("127.0.0.1", port)) as taken:
        yield taken


def test_a_port_in_use_ends_the_start_at_once_with_one_line(tmp_path: Path):
    port = free_port()
    with listening(port):
        code, out, err = ended(serve_process(tmp_path, "--port", str(port)))
    assert code == BAD_START_EXIT_CODE
    assert err.strip().count("\n") == 0, err
    assert f"127.0.0.1:{port}" in err and "already in use" in err
    assert "Waiting for application startup" not in out + err  # nothing was built


def test_an_address_this_machine_lacks_ends_the_start_at_once(tmp_path: Path):
    code, _, err = ended(
        serve_process(tmp_path, "--host", "192.0.2.1", VOXPLORE_API_TOKEN="s3cret")
    )
    assert code == BAD_START_EXIT_CODE
    assert err.strip().count("\n") == 0, err
    assert "192.0.2.1:8000" in err and "not an address of this machine" in err


def test_serving_beyond_loopback_without_a_token_is_refused_before_anything_listens(
    tmp_path: Path,
):
    code, out, err = ended(serve_process(tmp_path, "--host", "0.0.0.0"))
    assert code == BAD_START_EXIT_CODE
    assert "0.0.0.0" in err and "VOXPLORE_API_TOKEN" in err and "export" in err
    assert out == ""  # not even the data folder: nothing was opened, bound or started
    assert not (tmp_path / "data").exists()


def test_a_tls_pair_that_does_not_load_ends_the_start(tmp_path: Path):
    (tmp_path / "cert.pem").write_text("not a certificate")
    code, _, err = ended(
        serve_process(
            tmp_path,
            VOXPLORE_TLS_CERTFILE=str(tmp_path / "cert.pem"),
            VOXPLORE_TLS_KEYFILE=str(tmp_path / "key.pem"),
        )
    )
    assert code == BAD_START_EXIT_CODE and "cert.pem" in err and "VOXPLORE_TLS_KEYFILE" in err


def test_sigterm_shuts_a_started_service_down(tmp_path: Path):
    port = free_port()
    process = serve_process(tmp_path, "--port", str(port))
    give_up = time.monotonic() + DEADLINE_S
    with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=5.0) as client:
        while True:
            try:
                if client.get("/health").status_code == 200:
                    break
            except httpx.TransportError:
                pass
            if process.poll() is not None or time.monotonic() > give_up:
                process.kill()
                pytest.fail(f"the service did not start: {process.communicate()}")
            time.sleep(0.05)
    process.send_signal(signal.SIGTERM)
    code, out, err = ended(process)
    assert code == SIGTERM_EXIT
    assert "Application shutdown complete" in err and "voxplore stopped" in out


def test_sigterm_during_start_up_ends_it(tmp_path: Path):
    process = serve_process(tmp_path, "--port", str(free_port()))
    assert process.stderr is not None
    try:  # SIGTERM once the lifespan is under way
        Lines(process.stderr).wait_for(
            lambda lines: any("Waiting for application startup" in line for line in lines),
            DEADLINE_S,
        )
    except AssertionError:
        process.kill()
        raise
    process.send_signal(signal.SIGTERM)
    code, out, err = ended(process)
    assert code == SIGTERM_EXIT, err
    assert "Traceback" not in err and "voxplore stopped" in out


@pytest.mark.parametrize(
    ("host", "loopback"),
    [
        ("127.0.0.1", True),
        ("127.0.0.2", True),
        ("localhost", True),
        ("::1", True),
        ("[::1]", True),
        ("0.0.0.0", False),
        ("::", False),
        ("192.0.2.1", False),
        ("lab-rig.example", False),
    ],
)
def test_which_addresses_count_as_loopback(host: str, loopback: bool):
    assert is_loopback(host) is loopback


def test_public_origins_are_answered_and_may_change_things(tmp_path: Path):
    settings = Settings(data_dir=tmp_path, public_origins=["https://lab-rig.example"])
    policy: OriginPolicy = settings.origin_policy(8080)
    assert policy.host_allowed("lab-rig.example")
    assert policy.origin_allowed("https://lab-rig.example")
    assert not policy.origin_allowed("https://other.example")


def test_settings_refuse_half_a_tls_pair_and_origins_that_are_not_origins(tmp_path: Path):
    with pytest.raises(ValueError, match="both VOXPLORE_TLS_CERTFILE"):
        Settings(data_dir=tmp_path, tls_certfile=tmp_path / "cert.pem")
    with pytest.raises(ValueError, match="scheme://host"):
        Settings(data_dir=tmp_path, public_origins=["lab-rig.example"])


def test_sigterm_during_a_rig_session_vents_the_rig_and_ends_the_service(tmp_path: Path):
    """SIGTERM goes through the lifespan's shutdown: the rig session's step ends, the rig is
    vented and disconnected (the emulator's snapshot), the process ends."""
    port = free_port()
    with EmulatedRig(physics=RigPhysics().noiseless(), seed=3) as rig:
        process = serve_process(
            tmp_path,
            "--port",
            str(port),
            VOXPLORE_VIEWER_ENABLED="false",
            VOXPLORE_RIG_SETTLE_S="0.1",
            VOXPLORE_RIG_COMMAND_MARGIN_S="0.2",
        )
        give_up = time.monotonic() + DEADLINE_S
        with httpx.Client(base_url=f"http://127.0.0.1:{port}", timeout=10.0) as client:
            while True:
                try:
                    if client.get("/health").status_code == 200:
                        break
                except httpx.TransportError:
                    pass
                if process.poll() is not None or time.monotonic() > give_up:
                    process.kill()
                    pytest.fail(f"the service did not start: {process.communicate()}")
                time.sleep(0.05)
            assert client.post("/rig/connect", json={"port": rig.port}).status_code == 200
            session = client.post(
                "/sessions",
                json={
                    "backend": "rig",
                    "controller": "sine",
                    "parameters": {"steps": 500, "control_interval_s": 0.1},
                },
            ).json()
            assert client.post(f"/sessions/{session['id']}/start").status_code == 200
            assert rig.wait_for(lambda s: Action.INFLATE in s.actions, DEADLINE_S)
        process.send_signal(signal.SIGTERM)
        code, _, err = ended(process)
        assert code == SIGTERM_EXIT, err
        assert "Application shutdown complete" in err
        assert rig.wait_for(lambda s: all(a is Action.DEFLATE for a in s.actions), DEADLINE_S)
