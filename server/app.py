"""The FastAPI application: `create_app(settings)`.

    app = create_app(Settings(data_dir=Path("data")))
    uvicorn.run(app, host="127.0.0.1", port=8000)

The lifespan opens the storage, creates the rig manager (it connects on `POST /rig/connect`),
starts the session manager (marking sessions a previous server left live as `interrupted`) and
the browser viewer (when `create_app` is given one: `voxplore serve` passes
`web.wiring.start_viewer`; the service itself never imports `web`), and on shutdown stops the
workers after their step in flight, then vents and disconnects the rig whatever happened before.
The domain errors of the service and of the layers below are answered in one handler.
"""

from __future__ import annotations

import functools
import logging
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from typing import Any, Protocol

from fastapi import FastAPI, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.exceptions import RequestValidationError
from fastapi.middleware.cors import CORSMiddleware
from fastapi.responses import JSONResponse

from analysis.errors import AnalysisError
from controller.errors import ControllerError
from exploration.errors import BadParameters, BadRobotFile, ExplorationError, UnknownRobot
from server.catalog import RobotCatalog
from server.errors import InvalidInput, ServiceError
from server.frames import FrameBus
from server.guard import RequestGuard
from server.rig import RigManager
from server.routers import (
    controller,
    landing,
    media,
    recording,
    rig,
    robots,
    sessions,
    sweeps,
)
from server.sessions import SessionManager
from server.settings import Settings
from server.storage import Storage
from server.streams import StreamHub
from server.sweeps import SweepManager
from sim.errors import DescriptionError, RobotFileError

VERSION = "0.1.0"

MULTIPART_OVERHEAD_BYTES = 64_000
"""Room for a multipart upload's headers and boundaries beyond the file's own limit."""

EXCERPT_CHARS = 80
"""The most characters of a refused value an error message repeats."""

logger = logging.getLogger(__name__)


class RunningViewer(Protocol):
    """What the lifespan needs of a started viewer."""

    @property
    def port(self) -> int: ...

    def stop(self) -> None: ...


ViewerStarter = Callable[[SessionManager, Settings], RunningViewer]
"""Starts a viewer on a started session manager (e.g. `web.wiring.start_viewer`)."""


def create_app(settings: Settings | None = None, viewer: ViewerStarter | None = None) -> FastAPI:
    """A new application with its own storage and session manager (nothing global); with
    `viewer`, its lifespan also starts (and stops) the browser viewer."""
    settings = settings or Settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        storage = Storage(settings.database_path)
        rig_manager = RigManager(settings)
        catalog = RobotCatalog(storage, settings.max_robot_voxels, settings.max_robot_cells)
        manager = SessionManager(storage, FrameBus(), settings, rig_manager, catalog)
        app.state.rig = rig_manager
        app.state.sweeps = SweepManager(settings)
        streams: StreamHub | None = None
        try:
            manager.start()
            app.state.manager = manager
            streams = StreamHub(manager.bus, functools.partial(sessions.streamed, manager))
            app.state.streams = streams
            if viewer is not None and settings.viewer_enabled:
                app.state.viewer = viewer(manager, settings)
            yield
        finally:
            if streams is not None:
                streams.close()  # every stream ends: its clients are told at once
            if getattr(app.state, "viewer", None) is not None:
                app.state.viewer.stop()  # first: it reads the bus the workers publish to
            await run_in_threadpool(app.state.sweeps.close)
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
    token = settings.api_token.get_secret_value() if settings.api_token else None
    viewer_port = settings.viewer_port if settings.viewer_enabled and settings.viewer_port else None
    app.add_middleware(
        RequestGuard,
        policy=settings.origin_policy(viewer_port),
        token=token,
        max_json_bytes=settings.max_json_bytes,
        max_body_bytes=settings.max_upload_bytes + MULTIPART_OVERHEAD_BYTES,
    )
    app.include_router(robots.router)
    app.include_router(sessions.router)
    app.include_router(media.router)
    app.include_router(recording.router)
    app.include_router(controller.router)
    app.include_router(rig.router)
    app.include_router(sweeps.router)
    app.include_router(landing.router)
    app.get("/health", tags=["service"])(health)
    for error_type in DOMAIN_ERRORS:
        app.add_exception_handler(error_type, domain_error)
    app.add_exception_handler(RequestValidationError, invalid_request)
    app.add_exception_handler(Exception, internal_error)
    schema_of = app.openapi

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            describe_limits(schema_of(), settings)
        return app.openapi_schema or {}

    app.openapi = openapi  # type: ignore[method-assign]
    return app


def describe_limits(schema: dict[str, Any], settings: Settings) -> None:
    """Write this server's settings into its OpenAPI schema where they narrow a field: `steps`
    at most `max_steps` (VOXPLORE_MAX_STEPS). The schema of a stored session's parameters (a
    response too) only says so: a session made under a higher limit keeps its steps."""
    limit = settings.max_steps
    note = f"; this server allows at most {limit} (VOXPLORE_MAX_STEPS), more is a 422"
    components = schema.get("components", {}).get("schemas", {})
    stored = components.get("ExplorationParameters", {}).get("properties", {}).get("steps")
    if stored is not None:
        stored["description"] = stored.get("description", "control steps to run") + note
    change = components.get("ParametersUpdate", {}).get("properties", {}).get("steps")
    if change is not None:
        change["description"] = change.get("description", "control steps to run") + note
        for option in change.get("anyOf", [change]):
            if option.get("type") == "integer":
                option["maximum"] = min(option.get("maximum", limit), limit)


def health() -> dict[str, str]:
    """Liveness: answers once the service is up."""
    return {"status": "ok", "version": VERSION}


DOMAIN_ERRORS: tuple[type[Exception], ...] = (
    ServiceError,
    ExplorationError,
    ControllerError,
    AnalysisError,
    DescriptionError,
    RobotFileError,
)
"""The exceptions of the layers below that carry a message for the caller."""


def error_location(error: Exception) -> tuple[str | int, ...]:
    """Where in the request a 422 error lies, as FastAPI's validation errors say it."""
    if isinstance(error, InvalidInput):
        return error.location
    if isinstance(error, BadParameters):
        return ("body", "parameters", *((error.field,) if error.field else ()))
    if isinstance(error, BadRobotFile | RobotFileError | DescriptionError):
        return ("body", "file")
    return ("body",)


async def domain_error(request: Request, error: Exception) -> JSONResponse:
    """The one place where domain exceptions become HTTP answers.

    422 answers have FastAPI's validation shape (`detail` a list of {loc, msg, type}), so every
    422 of the API reads the same; the others carry `detail` as one message.
    """
    if isinstance(error, ServiceError) and not isinstance(error, InvalidInput):
        return JSONResponse({"detail": error.message}, status_code=error.status_code)
    if isinstance(error, UnknownRobot):
        return JSONResponse({"detail": str(error)}, status_code=404)
    message = error.message if isinstance(error, ServiceError) else str(error)
    return JSONResponse(
        {"detail": [{"loc": list(error_location(error)), "msg": message, "type": "value_error"}]},
        status_code=422,
    )


async def invalid_request(request: Request, error: Exception) -> JSONResponse:
    """422 for a request FastAPI refused: each problem's place and reason, and at most a short
    excerpt of the value (which may be huge, or NaN, which JSON cannot carry)."""
    problems = error.errors() if isinstance(error, RequestValidationError) else []
    detail = [
        {
            "loc": [part if isinstance(part, int | str) else str(part) for part in p["loc"]],
            "msg": str(p.get("msg", "invalid")),
            "type": str(p.get("type", "value_error")),
            "input": _excerpt(p.get("input")),
        }
        for p in problems
    ]
    return JSONResponse({"detail": detail}, status_code=422)


async def internal_error(request: Request, error: Exception) -> JSONResponse:
    """500 as JSON, like every other error; the traceback goes to the log, not the client."""
    logger.exception("internal error on %s %s", request.method, request.url.path)
    return JSONResponse(
        {"detail": f"internal error ({type(error).__name__}); the server's log has the details"},
        status_code=500,
    )


def _excerpt(value: object) -> str | None:
    if value is None:
        return None
    text = value if isinstance(value, str) else repr(value)
    return text if len(text) <= EXCERPT_CHARS else text[:EXCERPT_CHARS] + "…"
