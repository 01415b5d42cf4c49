"""The FastAPI application: `create_app(settings)`.

    app = create_app(Settings(data_dir=Path("data")))
    uvicorn.run(app, host="127.0.0.1", port=8000)

The lifespan opens the storage, creates the rig manager (it connects on `POST /rig/connect`),
starts the session manager (marking sessions a previous server left live as `interrupted`) and
the browser viewer (`settings.viewer_enabled`), and
on shutdown stops the workers after their step in flight, then vents and disconnects the rig
whatever happened before. The domain errors of the service, the simulator and the controllers
are answered in one handler.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse

from controller.errors import ControllerError
from server.errors import InvalidInput, ServiceError
from server.frames import FrameBus
from server.rig import RigManager
from server.routers import rig, robots, sessions
from server.sessions import SessionManager
from server.settings import Settings
from server.storage import Storage
from sim.errors import DescriptionError, RobotFileError
from web import landing

VERSION = "0.1.0"


def create_app(settings: Settings | None = None) -> FastAPI:
    """A new application with its own storage and session manager (nothing global)."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        storage = Storage(settings.database_path)
        rig_manager = RigManager(settings)
        manager = SessionManager(storage, FrameBus(), settings, rig_manager)
        app.state.rig = rig_manager
        try:
            manager.start()
            app.state.manager = manager
            if settings.viewer_enabled:
                from server.viewer_wiring import start_viewer

                app.state.viewer = start_viewer(manager, settings)
            yield
        finally:
            if getattr(app.state, "viewer", None) is not None:
                from server.viewer_wiring import stop_viewer

                stop_viewer(app.state.viewer)  # first: it reads the bus the workers publish to
            try:
                await run_in_threadpool(manager.close)
            finally:
                await run_in_threadpool(rig_manager.close)  # never leave the rig inflating
                storage.close()

    app = FastAPI(
        title="voxplore",
        version=VERSION,
        summary="Exploration sessions of soft voxel robots driven by TiPI.",
        lifespan=lifespan,
    )
    app.state.settings = settings
    if settings.cors_origins:
        app.add_middleware(
            CORSMiddleware,
            allow_origins=settings.cors_origins,
            allow_methods=["*"],
            allow_headers=["*"],
        )
    app.include_router(robots.router)
    app.include_router(sessions.router)
    app.include_router(rig.router)
    app.include_router(landing.router)
    app.get("/health", tags=["service"])(health)
    for error_type in (ServiceError, ControllerError, DescriptionError, RobotFileError):
        app.add_exception_handler(error_type, domain_error)
    return app


def health() -> dict[str, str]:
    """Liveness: answers once the service is up."""
    return {"status": "ok", "version": VERSION}


async def domain_error(request: Request, error: Exception) -> JSONResponse:
    """The one place where domain exceptions become HTTP answers.

    422 answers have FastAPI's validation shape (`detail` a list of {loc, msg, type}), so every
    422 of the API reads the same; the others carry `detail` as one message.
    """
    if isinstance(error, ServiceError) and not isinstance(error, InvalidInput):
        return JSONResponse({"detail": error.message}, status_code=error.status_code)
    location = error.location if isinstance(error, InvalidInput) else ("body",)
    message = error.message if isinstance(error, ServiceError) else str(error)
    return JSONResponse(
        {"detail": [{"loc": list(location), "msg": message, "type": "value_error"}]},
        status_code=422,
    )
