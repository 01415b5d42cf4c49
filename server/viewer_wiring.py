"""Glue between the service and the browser viewer (`web/`): start it in the lifespan, and
`voxplore serve` with an inchworm exploration ready to start.

In `create_app`'s lifespan, after `manager.start()`:

    app.state.viewer = start_viewer(manager, settings)      # prints the viewer's URL
    ...
    finally:
        stop_viewer(app.state.viewer)                       # before manager.close()

and `app.include_router(web.landing.router)` for the landing page (`GET /`). In `voxplore
serve`, `run_service(app, settings)` replaces `uvicorn.run(...)`.
"""

from __future__ import annotations

import threading
import time

from fastapi import FastAPI

from server.schemas import SessionCreate
from server.sessions import LIVE, SessionManager
from server.settings import Settings
from server.storage import SessionRecord
from web.viewer import Viewer

DEFAULT_VIEWER_PORT = 8080
READY_ROBOT = "inchworm"
STARTUP_TIMEOUT_S = 120.0


def viewer_port(settings: Settings) -> int:
    """The port to ask viser for: `settings.viewer_port` where the settings have one."""
    return int(getattr(settings, "viewer_port", DEFAULT_VIEWER_PORT))


def start_viewer(manager: SessionManager, settings: Settings, announce: bool = True) -> Viewer:
    """Start the viewer on the service's interface; print where it is."""
    viewer = Viewer(manager, manager.bus, host=settings.host, port=viewer_port(settings)).start()
    if announce:
        print(f"voxplore viewer on {viewer.url}", flush=True)
    return viewer


def stop_viewer(viewer: Viewer | None) -> None:
    """Stop the viewer (first on shutdown: it reads the bus the workers publish to)."""
    if viewer is not None:
        viewer.stop()


def ready_session(manager: SessionManager, robot: str = READY_ROBOT) -> SessionRecord:
    """A session to press start on: a live or just-created one if there is one, else a new
    TiPI exploration of `robot` with the default parameters."""
    sessions, _ = manager.list_sessions(0, 20)
    for record in sessions:
        if record.state in ("created", *LIVE):
            return record
    return manager.create(SessionCreate(robot=robot, controller="tipi"))


def run_service(app: FastAPI, settings: Settings) -> None:
    """Run the app on uvicorn until Ctrl-C; once it is up, get an inchworm exploration ready
    and print the service's, the API docs' and the viewer's URLs."""
    import uvicorn

    config = uvicorn.Config(
        app, host=settings.host, port=settings.port, log_level=settings.log_level
    )
    server = uvicorn.Server(config)
    announcer = threading.Thread(
        target=_announce, args=(server, app, settings), name="announce", daemon=True
    )
    announcer.start()
    server.run()


def _announce(server: object, app: FastAPI, settings: Settings) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while not getattr(server, "started", False):
        if time.monotonic() > deadline:
            return
        time.sleep(0.05)
    record = ready_session(app.state.manager)
    url = f"http://{settings.host}:{settings.port}"
    lines = [f"voxplore service on {url}/  (API docs: {url}/docs)"]
    viewer = getattr(app.state, "viewer", None)
    if viewer is not None:
        lines.append(f"voxplore viewer  on {viewer.url}")
    lines.append(
        f"{record.robot} exploration {record.id} is {record.state}: press start in the viewer "
        f"(or POST {url}/sessions/{record.id}/start)"
    )
    print("\n".join(lines), flush=True)
