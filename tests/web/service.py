"""A live service for browser tests and tools: the FastAPI app on uvicorn in a thread, with the
viewer, on free loopback ports and a data folder of its own.

    with LiveService(tmp_path) as service:
        service.api.post("/sessions", json={...})     # httpx client on the service
        service.viewer.url                             # the viewer's page
"""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path
from types import TracebackType

import httpx
import uvicorn

from server.app import create_app
from server.settings import Settings
from web.viewer import Viewer
from web.wiring import start_viewer

STARTUP_TIMEOUT_S = 30.0


def free_port() -> int:
    """A TCP port free on loopback now."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


class LiveService:
    """The service and its viewer, running until the `with` block ends."""

    def __init__(self, data_dir: Path, **settings: object) -> None:
        if "viewer_port" in Settings.model_fields:
            settings.setdefault("viewer_port", 0)  # a lifespan-started viewer: any free port
        self.settings = Settings(data_dir=data_dir, port=free_port(), **settings)
        self.app = create_app(self.settings, viewer=start_viewer)
        config = uvicorn.Config(
            self.app, host="127.0.0.1", port=self.settings.port, log_level="warning"
        )
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(target=self._server.run, name="uvicorn", daemon=True)
        self._own_viewer: Viewer | None = None
        self.api = httpx.Client(base_url=f"http://127.0.0.1:{self.settings.port}", timeout=30.0)

    @property
    def viewer(self) -> Viewer:
        """The app's viewer (the lifespan's, or one started here while it has none)."""
        viewer = getattr(self.app.state, "viewer", None) or self._own_viewer
        if viewer is None:
            raise RuntimeError("the service is not running: use it inside `with`")
        return viewer

    def __enter__(self) -> LiveService:
        self._thread.start()
        deadline = time.monotonic() + STARTUP_TIMEOUT_S
        while not self._server.started:
            if time.monotonic() > deadline or not self._thread.is_alive():
                raise RuntimeError("the service did not start")
            time.sleep(0.02)
        if getattr(self.app.state, "viewer", None) is None:
            manager = self.app.state.manager
            self._own_viewer = Viewer(manager, manager.bus, port=0).start()
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self.api.close()
        if self._own_viewer is not None:
            self._own_viewer.stop()
        self._server.should_exit = True
        self._thread.join(timeout=30.0)
