"""The glue the service uses: the viewer started on the service's interface, and the session
`voxplore serve` gets ready."""

from __future__ import annotations

import time
from types import SimpleNamespace

import pytest

from server.schemas import SessionCreate
from server.serve import ready_session
from server.sessions import SessionManager
from web.viewer import START_TIMEOUT_S, Viewer, ViewerError
from web.wiring import start_viewer, stop_viewer


def test_serve_gets_one_inchworm_exploration_ready(manager: SessionManager) -> None:
    ready = ready_session(manager)
    assert (ready.robot, ready.controller, ready.state) == ("inchworm", "tipi", "created")
    assert ready_session(manager).id == ready.id  # a restart does not pile up new ones


def test_serve_reuses_a_live_session(manager: SessionManager) -> None:
    older = manager.create(SessionCreate(robot="legged", seed=1))
    assert ready_session(manager).id == older.id


def test_the_viewer_starts_on_the_services_interface_and_says_where(
    manager: SessionManager, capsys: pytest.CaptureFixture[str]
) -> None:
    settings = SimpleNamespace(host="127.0.0.1", viewer_host="127.0.0.1", viewer_port=0)
    viewer = start_viewer(manager, settings)  # type: ignore[arg-type]
    try:
        assert f"voxplore viewer on http://127.0.0.1:{viewer.port}/" in capsys.readouterr().out
    finally:
        stop_viewer(viewer)
    stop_viewer(None)


def test_a_viewer_on_an_address_this_machine_lacks_fails_at_once(manager: SessionManager) -> None:
    """viser 1.1.1 waits for good when it cannot bind (what hung `voxplore serve --host
    192.0.2.1`); the viewer tries the address first and says so. Nothing is sent anywhere."""
    started = time.monotonic()
    with pytest.raises(ViewerError, match=r"cannot listen on 192\.0\.2\.1"):
        Viewer(manager, manager.bus, host="192.0.2.1", port=0).start()
    assert time.monotonic() - started < START_TIMEOUT_S
