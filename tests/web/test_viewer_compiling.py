"""The viewer's status says the session on view waits for the physics kernels to compile (a real
numba compilation held open, `tests.server.compiling`), and stops saying it once it runs."""

from __future__ import annotations

import threading
from pathlib import Path

from server.frames import FrameBus
from server.kernels import KernelWarmup
from server.schemas import SessionCreate
from server.sessions import SessionManager
from server.settings import Settings
from server.storage import Storage
from sim.compilation import COMPILING_NOTE
from tests.server.compiling import held_compilation
from tests.web.browser import wait_for
from web.viewer import Viewer

TIMEOUT_S = 30.0
FIRST_STEP_TIMEOUT_S = 300.0
"""On a cold cache the first step compiles the kernels itself (the held warm-up compiles none)."""


def test_the_status_says_compiling_until_the_first_step(tmp_path: Path) -> None:
    release, inside = threading.Event(), threading.Event()
    settings = Settings(data_dir=tmp_path)
    storage = Storage(settings.database_path)
    kernels = KernelWarmup(held_compilation(release, inside))
    manager = SessionManager(storage, FrameBus(), settings, kernels=kernels)
    manager.start()
    viewer = Viewer(manager, manager.bus, port=0).start()
    kernels.start()  # as the service's lifespan does after the viewer
    try:
        assert inside.wait(TIMEOUT_S)
        parameters = {"control_interval_s": 0.1, "steps": 5}
        session = manager.create(SessionCreate(robot="inchworm", parameters=parameters))
        manager.start_session(session.id)
        status = viewer._dashboard.status
        wait_for(lambda: COMPILING_NOTE in status.content, TIMEOUT_S, "the compiling note")
        assert "step 0 of 5" in status.content and f"`{session.id}`" in status.content
        release.set()
        wait_for(lambda: "finished" in status.content, FIRST_STEP_TIMEOUT_S, "the finished session")
        assert COMPILING_NOTE not in status.content
    finally:
        release.set()
        viewer.stop()
        manager.close()
        storage.close()
