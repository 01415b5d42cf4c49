"""`voxplore serve`: the service on uvicorn with an exploration ready to start.

run_service(create_app(settings, viewer=start_viewer), settings)   # until Ctrl-C
"""

from __future__ import annotations

import threading
import time

from fastapi import FastAPI

from server.records import SessionRecord
from server.schemas import SessionCreate
from server.sessions import SessionManager
from server.settings import Settings
from server.states import LIVE, SessionState

READY_ROBOT = "inchworm"
STARTUP_TIMEOUT_S = 120.0


def ready_session(manager: SessionManager, robot: str = READY_ROBOT) -> SessionRecord:
    """A session to press start on: a live or just-created one if there is one, else a new
    TiPI exploration of `robot` with the default parameters."""
    sessions, _ = manager.list_sessions(0, 20)
    for record in sessions:
        if record.state in {SessionState.CREATED, *LIVE}:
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
