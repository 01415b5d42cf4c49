"""`/sessions`: create, list, control, tune, read, analyse and replay exploration sessions."""

from __future__ import annotations

import asyncio
import math
from typing import Annotated

from fastapi import APIRouter, Query, Response, WebSocket, WebSocketDisconnect, status
from fastapi.concurrency import run_in_threadpool

from exploration.parameters import ExplorationParameters
from server import session_analysis as analysis
from server.dependencies import CHANGES, WITH_BODY, Authorised, Manager, errors
from server.export import run_record, to_csv, to_parquet
from server.records import SessionRecord, StoredStep
from server.routers.robots import channels_public
from server.schemas import (
    AnalysisPublic,
    ParametersUpdate,
    PatternsPublic,
    ReplayCreate,
    ReplaySource,
    SessionCreate,
    SessionPublic,
    SessionsPublic,
    StepPublic,
    StepsPublic,
)
from server.sessions import SessionManager
from server.states import LIVE, SessionState
from server.streams import Watch

router = APIRouter(prefix="/sessions", tags=["sessions"])

Offset = Annotated[int, Query(ge=0, le=2**62, description="items to skip")]
Limit = Annotated[int, Query(ge=1, le=10_000, description="items to return")]
STREAMED = {SessionState.CREATED, *LIVE}
"""The states in which a session's stream stays open for new frames."""
STREAM_SEND_TIMEOUT_S = 30.0
"""A stream client that takes no frame for this long (its buffers full) is dropped."""


def session_public(record: SessionRecord) -> SessionPublic:
    """A stored session as the API shows it."""
    return SessionPublic(
        id=record.id,
        robot=record.robot,
        backend=record.backend,  # type: ignore[arg-type]
        controller=record.controller,  # type: ignore[arg-type]
        state=record.state,
        message=record.status_message,
        parameters=ExplorationParameters.model_validate(record.parameters),
        seed=record.seed,
        steps_done=record.steps_done,
        fell_over_step=record.fell_over_step,
        created_at=record.created_at,
        updated_at=record.updated_at,
        replay_of=ReplaySource(**record.replay_of) if record.replay_of else None,
        sensor_channels=channels_public(record.sensor_channels),
        motor_channels=channels_public(record.motor_channels),
        sensor_scale=record.sensor_scale,
    )


def step_public(step: StoredStep) -> StepPublic:
    """A recorded step as the API shows it (non-finite statistics as null)."""
    return StepPublic(
        step=step.step,
        time_s=step.time_s,
        motors=step.motors.tolist(),
        sensors=step.sensors.tolist(),
        controller_input=step.controller_input.tolist(),
        stats={name: _finite(value) for name, value in step.stats.items()},
        com_position_m=[_finite(value) for value in step.com_position_m.tolist()],
    )


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


@router.post(
    "",
    status_code=status.HTTP_201_CREATED,
    dependencies=Authorised,
    responses={**CHANGES, **WITH_BODY},
)
def create_session(request: SessionCreate, manager: Manager) -> SessionPublic:
    """Create a session (state `created`); start it with `POST /sessions/{id}/start`."""
    return session_public(manager.create(request))


@router.get("")
def list_sessions(manager: Manager, offset: Offset = 0, limit: Limit = 100) -> SessionsPublic:
    """Sessions, newest first."""
    records, count = manager.list_sessions(offset, limit)
    return SessionsPublic(data=[session_public(r) for r in records], count=count)


@router.get("/{session_id}", responses=errors(404))
def get_session(session_id: str, manager: Manager) -> SessionPublic:
    """One session: state, message, parameters, progress."""
    return session_public(manager.get(session_id))


@router.delete(
    "/{session_id}",
    status_code=status.HTTP_204_NO_CONTENT,
    dependencies=Authorised,
    responses={**CHANGES, **errors(404, 409)},
)
def delete_session(session_id: str, manager: Manager) -> Response:
    """Delete a session that is not live, with its recorded steps."""
    manager.delete(session_id)
    return Response(status_code=status.HTTP_204_NO_CONTENT)


TRANSITION_ERRORS = {**CHANGES, **errors(404, 409)}


@router.post("/{session_id}/start", dependencies=Authorised, responses=TRANSITION_ERRORS)
def start_session(session_id: str, manager: Manager) -> SessionPublic:
    """created → running (or queued until a running slot frees)."""
    return session_public(manager.start_session(session_id))


@router.post("/{session_id}/pause", dependencies=Authorised, responses=TRANSITION_ERRORS)
def pause_session(session_id: str, manager: Manager) -> SessionPublic:
    """running / queued → paused, after the step in flight."""
    return session_public(manager.pause(session_id))


@router.post("/{session_id}/resume", dependencies=Authorised, responses=TRANSITION_ERRORS)
def resume_session(session_id: str, manager: Manager) -> SessionPublic:
    """paused / interrupted → running; an interrupted one continues from its last step."""
    return session_public(manager.resume(session_id))


@router.post("/{session_id}/stop", dependencies=Authorised, responses=TRANSITION_ERRORS)
def stop_session(session_id: str, manager: Manager) -> SessionPublic:
    """End a session for good, after the step in flight; its steps are kept."""
    return session_public(manager.stop(session_id))


@router.patch(
    "/{session_id}/parameters",
    dependencies=Authorised,
    responses={**CHANGES, **WITH_BODY, **errors(404, 409)},
)
def update_parameters(
    session_id: str, changes: ParametersUpdate, manager: Manager
) -> SessionPublic:
    """Change parameters; a running session uses them from its next control step."""
    return session_public(manager.update_parameters(session_id, changes.changes()))


@router.get("/{session_id}/steps", responses=errors(404))
def list_steps(
    session_id: str, manager: Manager, offset: Offset = 0, limit: Limit = 100
) -> StepsPublic:
    """Recorded steps in order, a page at a time."""
    manager.get(session_id)
    steps = manager.storage.steps(session_id, offset, limit)
    count = manager.storage.step_count(session_id)
    return StepsPublic(data=[step_public(s) for s in steps], count=count)


@router.get(
    "/{session_id}/steps.csv",
    response_class=Response,
    responses={200: {"content": {"text/csv": {}}}, **errors(404)},
)
def export_csv(session_id: str, manager: Manager) -> Response:
    """Every recorded step as CSV, one column per channel."""
    record = run_record(manager.get(session_id), manager.storage.step_arrays(session_id))
    return Response(
        to_csv(record),
        media_type="text/csv",
        headers={"Content-Disposition": f'attachment; filename="{session_id}.csv"'},
    )


@router.get(
    "/{session_id}/steps.parquet",
    response_class=Response,
    responses={200: {"content": {"application/vnd.apache.parquet": {}}}, **errors(404)},
)
def export_parquet(session_id: str, manager: Manager) -> Response:
    """Every recorded step as Parquet, one column per channel, with the session's metadata
    (robot, seed, controller, parameters, channel tables) in the file: `voxplore analyse` reads
    it."""
    record = run_record(manager.get(session_id), manager.storage.step_arrays(session_id))
    return Response(
        to_parquet(record),
        media_type="application/vnd.apache.parquet",
        headers={"Content-Disposition": f'attachment; filename="{session_id}.parquet"'},
    )


@router.get("/{session_id}/patterns", responses=errors(404))
def list_patterns(session_id: str, manager: Manager) -> PatternsPublic:
    """The periodic motor patterns found so far (cycles of 3–11 steps repeated twice or more)."""
    found = manager.patterns(session_id)
    return PatternsPublic(data=found, count=len(found))


@router.get("/{session_id}/analysis", responses=errors(404))
def analyse_session(session_id: str, manager: Manager) -> AnalysisPublic:
    """TiPI over time, travel distance, sensor-motor MI and the patterns of the session."""
    record = manager.get(session_id)
    units = [row[1] for row in record.sensor_channels]
    return analysis.analyse(manager.storage.step_arrays(session_id), record.start_com_m, units)


@router.post(
    "/{session_id}/patterns/{key}/replay",
    status_code=status.HTTP_201_CREATED,
    dependencies=Authorised,
    responses={**CHANGES, **WITH_BODY, **errors(404)},
)
def replay_pattern(
    session_id: str, key: str, manager: Manager, request: ReplayCreate | None = None
) -> SessionPublic:
    """A new session (state `created`) that plays the pattern's motor prototype open-loop on a
    fresh body of the same robot; start it to measure the pattern's travel."""
    request = request or ReplayCreate()
    manager.get(session_id)
    pattern = analysis.find_pattern(manager.storage.step_arrays(session_id), key)
    record = manager.create_replay(
        session_id, key, pattern.motor_prototype.tolist(), request.cycles, request.seed
    )
    return session_public(record)


@router.websocket("/{session_id}/stream")
async def stream(websocket: WebSocket, session_id: str, voxels: bool = False) -> None:
    """Live frames as JSON, newest first-come: a slow client skips frames, never slows the run.

    Each message: session_id, step, time_s, sensors, motors, stats, com_position_m (and
    voxel_position_m, voxel_orientation with `?voxels=true`). Closes when the session ends.
    """
    manager = websocket.app.state.manager
    record = await run_in_threadpool(manager.storage.session, session_id)
    if record is None:
        await websocket.accept()  # a close before accept reaches the client as a bare 403
        await websocket.close(code=4404, reason=f"no session {session_id!r}")
        return
    await websocket.accept()
    try:
        if record.state not in STREAMED:  # over already: its last frame, if the bus has it
            frame = manager.bus.latest(session_id)
            if frame is not None:
                await websocket.send_text(frame.json_text(voxels))
        else:
            async with websocket.app.state.streams.watch(session_id) as watch:
                if not await _send_until_ended(websocket, watch, voxels):
                    return  # the client left, or took no frame in STREAM_SEND_TIMEOUT_S
        await websocket.close(code=1000, reason="the session is not running")
    except WebSocketDisconnect:
        return


def streamed(manager: SessionManager, session_id: str) -> bool:
    """Whether a session's stream stays open (blocking: reads the storage)."""
    record = manager.storage.session(session_id)
    return record is not None and record.state in STREAMED


async def _send_until_ended(websocket: WebSocket, watch: Watch, voxels: bool) -> bool:
    """Send the watch's frames, one at a time, until it ends (True) or the client leaves or
    stalls (False). Frames that come while a send is in flight replace each other."""
    listener = asyncio.create_task(_until_disconnect(websocket, watch))
    try:
        while (frame := await watch.next()) is not None:
            text = frame.json_text(voxels)  # encoded once per frame, whoever sends it
            try:
                await asyncio.wait_for(websocket.send_text(text), STREAM_SEND_TIMEOUT_S)
            except TimeoutError:
                return False
        return not listener.done()
    finally:
        listener.cancel()


async def _until_disconnect(websocket: WebSocket, watch: Watch) -> None:
    """Read (and drop) what the client sends until it leaves; then cancel its watch."""
    try:
        while (await websocket.receive())["type"] != "websocket.disconnect":
            pass
    except (WebSocketDisconnect, RuntimeError):
        pass
    watch.cancel()
