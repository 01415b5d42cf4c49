"""A Python client of the voxplore service, sync and async, typed with the service's own schemas.

    with VoxploreClient("https://lab-rig.example:8000", token=os.environ["VOXPLORE_API_TOKEN"],
                        verify="lab-rig.pem") as client:
        session = client.create(SessionCreate(backend="rig", parameters={"steps": 200}))
        client.start(session.id)
        for frame in client.stream(session.id):      # ends when the session ends
            print(frame.step, frame.stats.get("tipi"))
        client.estop()

    async with AsyncVoxploreClient(url, token=token) as client:
        async for frame in client.stream(session_id): ...

Every answer is parsed into the schema the service answers with (`server.schemas`), and every
error answer raises a `ServiceError` carrying the service's own message (`NotFound`,
`Conflict`, `Unauthorized`, `Invalid`); a service that cannot be reached raises
`ServiceUnreachable`. (These are the client's errors; `server.errors` holds the service's.)
The stream reconnects by itself when the connection drops before the session ends, and goes on
after the last step it gave (frames are the newest step: a step missed while away is in
`steps`). It lives in `server` because it shares the schemas; it imports neither FastAPI nor
the session manager, only `server.schemas`, httpx and websockets.
"""

from __future__ import annotations

import asyncio
import ssl
import time
from collections.abc import AsyncIterator, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Generic, TypeVar
from urllib.parse import urlsplit, urlunsplit

import httpx
import websockets.asyncio.client
import websockets.exceptions
import websockets.sync.client
from pydantic import BaseModel

from server.schemas import (
    AnalysisPublic,
    FramePublic,
    ParametersUpdate,
    PatternsPublic,
    RecordingPublic,
    RigConnect,
    RigPublic,
    RobotPublic,
    RobotsPublic,
    RobotUploaded,
    SessionCreate,
    SessionPublic,
    SessionsPublic,
    StepsPublic,
)

DEFAULT_TIMEOUT_S = 10.0
"""How long one request (or a stream's connect) may take before `ServiceUnreachable`."""
RECONNECT_TIMEOUT_S = 60.0
"""How long a dropped stream keeps trying to reconnect before it gives up."""
RECONNECT_BACKOFF_S = (0.1, 0.25, 0.5, 1.0, 2.0)
"""Waits between reconnection tries (the last one repeats)."""
STREAM_ENDED = 1000
"""The close code the service ends a stream with when its session is over."""
STREAM_UNKNOWN_SESSION = 4404

Verify = bool | str | Path | ssl.SSLContext
"""TLS verification: True (system CAs), False (none: tests only), a CA/certificate PEM file, or a
ready context."""

Model = TypeVar("Model", bound=BaseModel)


class ClientError(Exception):
    """Base of the client's errors; the message says what went wrong and what to do."""


class ServiceUnreachable(ClientError):
    """The service did not answer (wrong URL, down, network lost, TLS refused, timeout)."""


class ServiceError(ClientError):
    """The service answered with an error.

    Attributes:
        status: the HTTP status (or the stream's close code).
        message: the service's message (for a 422: each problem's place and reason).
        detail: the answer's `detail` as it came (a string, or FastAPI's list for a 422).
    """

    def __init__(self, status: int, message: str, detail: Any = None) -> None:
        super().__init__(f"{status}: {message}")
        self.status = status
        self.message = message
        self.detail = detail


class Unauthorized(ServiceError):
    """401 (no token sent) or 403 (another token, or a refused origin)."""


class NotFound(ServiceError):
    """404 (no such session, robot or pattern), or a stream closed with 4404."""


class Conflict(ServiceError):
    """409: the state forbids the call; the message names the call to make instead."""


class Invalid(ServiceError):
    """422: bad input; the message names each field."""


ERRORS: dict[int, type[ServiceError]] = {
    401: Unauthorized,
    403: Unauthorized,
    404: NotFound,
    409: Conflict,
    422: Invalid,
}


def error_of(response: httpx.Response) -> ServiceError:
    """The typed error of an error answer, with the service's message."""
    try:
        detail = response.json().get("detail")
    except (ValueError, AttributeError):
        detail = response.text.strip() or response.reason_phrase
    if isinstance(detail, list):  # FastAPI's 422: [{"loc": [...], "msg": "..."}]
        message = "; ".join(
            f"{'.'.join(str(part) for part in problem.get('loc', []))}: {problem.get('msg')}"
            for problem in detail
            if isinstance(problem, dict)
        )
    else:
        message = str(detail)
    return ERRORS.get(response.status_code, ServiceError)(response.status_code, message, detail)


def _refused(refused: websockets.exceptions.InvalidStatus) -> ServiceError:
    """The typed error of a refused stream handshake."""
    status = refused.response.status_code
    body = refused.response.body.decode("utf-8", "replace").strip()
    return ERRORS.get(status, ServiceError)(status, body or "the stream was refused", body)


def ssl_context(verify: Verify) -> ssl.SSLContext:
    """The TLS context of both the HTTP calls and the stream."""
    if isinstance(verify, ssl.SSLContext):
        return verify
    if verify is False:
        context = ssl.create_default_context()
        context.check_hostname = False
        context.verify_mode = ssl.CERT_NONE
        return context
    if verify is True:
        return ssl.create_default_context()
    return ssl.create_default_context(cafile=str(verify))


@dataclass(frozen=True)
class Call(Generic[Model]):
    """One REST call: what to send and which schema the answer has."""

    method: str
    path: str
    model: type[Model]
    json: Any = None
    params: dict[str, Any] | None = None
    files: dict[str, Any] | None = None
    data: dict[str, Any] | None = None


def _body(model: BaseModel | None) -> Any:
    return None if model is None else model.model_dump(mode="json", exclude_unset=True)


class _Calls:
    """The API's calls, shared by the sync and the async client."""

    @staticmethod
    def create(request: SessionCreate) -> Call[SessionPublic]:
        return Call("POST", "/sessions", SessionPublic, json=_body(request))

    @staticmethod
    def sessions(offset: int, limit: int) -> Call[SessionsPublic]:
        params = {"offset": offset, "limit": limit}
        return Call("GET", "/sessions", SessionsPublic, params=params)

    @staticmethod
    def session(session_id: str, action: str = "") -> Call[SessionPublic]:
        method = "POST" if action else "GET"
        return Call(method, f"/sessions/{session_id}{action}", SessionPublic)

    @staticmethod
    def update(session_id: str, changes: ParametersUpdate) -> Call[SessionPublic]:
        path = f"/sessions/{session_id}/parameters"
        return Call("PATCH", path, SessionPublic, json=_body(changes))

    @staticmethod
    def steps(session_id: str, offset: int, limit: int) -> Call[StepsPublic]:
        params = {"offset": offset, "limit": limit}
        return Call("GET", f"/sessions/{session_id}/steps", StepsPublic, params=params)

    @staticmethod
    def recording(session_id: str, from_step: int, to_step: int | None) -> Call[RecordingPublic]:
        params = {"from_step": from_step} | ({} if to_step is None else {"to_step": to_step})
        path = f"/sessions/{session_id}/recording"
        return Call("GET", path, RecordingPublic, params=params)

    @staticmethod
    def recording_npz_path(session_id: str, from_step: int, to_step: int | None) -> str:
        last = "" if to_step is None else f"&to_step={to_step}"
        return f"/sessions/{session_id}/recording?format=npz&from_step={from_step}{last}"

    @staticmethod
    def rig(action: str = "", request: RigConnect | None = None) -> Call[RigPublic]:
        method = "POST" if action else "GET"
        return Call(method, f"/rig{action}", RigPublic, json=_body(request))

    @staticmethod
    def upload(path: Path, name: str | None) -> Call[RobotUploaded]:
        files = {"file": (path.name, path.read_bytes(), "application/octet-stream")}
        data = {"name": name} if name else None
        return Call("POST", "/robots", RobotUploaded, files=files, data=data)


@dataclass
class _StreamPosition:
    """Where a stream is: the last step given, and since when it has been trying to reconnect."""

    session_id: str
    voxels: bool
    last_step: int = 0
    lost_since: float | None = None
    tries: int = 0

    def fresh(self, frame: FramePublic) -> bool:
        if frame.step <= self.last_step:
            return False  # seen before the reconnection
        self.last_step = frame.step
        self.lost_since, self.tries = None, 0
        return True

    def next_wait_s(self, reconnect_timeout_s: float, problem: str) -> float:
        """How long to wait before the next try; `ServiceUnreachable` once out of time."""
        now = time.monotonic()
        self.lost_since = self.lost_since if self.lost_since is not None else now
        if now - self.lost_since > reconnect_timeout_s:
            raise ServiceUnreachable(
                f"the stream of session {self.session_id} was lost and did not come back in "
                f"{reconnect_timeout_s:.0f} s ({problem}); the session goes on on the service"
            )
        wait_s = RECONNECT_BACKOFF_S[min(self.tries, len(RECONNECT_BACKOFF_S) - 1)]
        self.tries += 1
        return wait_s


def _ended(code: int | None, session_id: str) -> bool:
    """Whether a stream closed with `code` is over for good (True), or may come back (False)."""
    if code == STREAM_ENDED:
        return True
    if code == STREAM_UNKNOWN_SESSION:
        raise NotFound(code, f"no session {session_id!r}", None)
    return False


class _Base:
    def __init__(
        self,
        url: str,
        token: str | None,
        timeout_s: float,
        verify: Verify,
        reconnect_timeout_s: float,
    ) -> None:
        parts = urlsplit(url.rstrip("/"))
        if parts.scheme not in ("http", "https") or not parts.hostname:
            raise ClientError(f"{url!r} is not a service URL: give http(s)://host:port")
        self.url = urlunsplit(parts)
        self.token = token
        self.timeout_s = timeout_s
        self.reconnect_timeout_s = reconnect_timeout_s
        self._ssl = ssl_context(verify) if parts.scheme == "https" else None
        self._headers = {"Authorization": f"Bearer {token}"} if token else {}
        ws_scheme = "wss" if parts.scheme == "https" else "ws"
        self._ws_base = urlunsplit((ws_scheme, parts.netloc, parts.path, "", ""))

    def _stream_url(self, position: _StreamPosition) -> str:
        voxels = "true" if position.voxels else "false"
        return f"{self._ws_base}/sessions/{position.session_id}/stream?voxels={voxels}"

    def _parsed(self, call: Call[Model], response: httpx.Response) -> Model:
        if response.is_error:
            raise error_of(response)
        return call.model.model_validate(response.json())

    def _content(self, response: httpx.Response) -> bytes:
        if response.is_error:
            raise error_of(response)
        return response.content

    def _unreachable(self, error: Exception) -> ServiceUnreachable:
        return ServiceUnreachable(
            f"the service at {self.url} did not answer ({type(error).__name__}: {error}); "
            "check the URL, that `voxplore serve` runs there, and the network"
        )


class VoxploreClient(_Base):
    """The service's API from a script (blocking calls; use from one thread at a time).

    Args:
        url: the service, e.g. "https://lab-rig.example:8000".
        token: the service's `VOXPLORE_API_TOKEN`, sent as `Authorization: Bearer` (needed for
            every change when the service has one).
        timeout_s: the longest one request, or a stream's connect, may take.
        verify: TLS verification (see `Verify`): a self-signed service's certificate file.
        reconnect_timeout_s: how long a dropped stream tries to come back.
    """

    def __init__(
        self,
        url: str,
        token: str | None = None,
        *,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        verify: Verify = True,
        reconnect_timeout_s: float = RECONNECT_TIMEOUT_S,
    ) -> None:
        super().__init__(url, token, timeout_s, verify, reconnect_timeout_s)
        self._http = httpx.Client(
            base_url=self.url,
            headers=self._headers,
            timeout=timeout_s,
            verify=self._ssl if self._ssl is not None else True,
        )

    def __enter__(self) -> VoxploreClient:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the client's connections."""
        self._http.close()

    def _send(self, call: Call[Model]) -> Model:
        return self._parsed(call, self._request(call))

    def _download(self, path: str) -> bytes:
        return self._content(self._request(Call("GET", path, BaseModel)))

    def _request(self, call: Call[Any]) -> httpx.Response:
        try:
            return self._http.request(
                call.method,
                call.path,
                json=call.json,
                params=call.params,
                files=call.files,
                data=call.data,
            )
        except httpx.TransportError as error:
            raise self._unreachable(error) from None

    # --- sessions ---------------------------------------------------------------------------

    def create(self, request: SessionCreate) -> SessionPublic:
        """Create a session (state `created`)."""
        return self._send(_Calls.create(request))

    def sessions(self, offset: int = 0, limit: int = 100) -> SessionsPublic:
        """Sessions, newest first."""
        return self._send(_Calls.sessions(offset, limit))

    def session(self, session_id: str) -> SessionPublic:
        """One session: its state, message, steps done."""
        return self._send(_Calls.session(session_id))

    def start(self, session_id: str) -> SessionPublic:
        """Start a created session (running, or queued while every slot is taken)."""
        return self._send(_Calls.session(session_id, "/start"))

    def pause(self, session_id: str) -> SessionPublic:
        """Pause after the step in flight."""
        return self._send(_Calls.session(session_id, "/pause"))

    def resume(self, session_id: str) -> SessionPublic:
        """Resume a paused (or interrupted simulated) session."""
        return self._send(_Calls.session(session_id, "/resume"))

    def stop(self, session_id: str) -> SessionPublic:
        """End a session for good; its steps are kept."""
        return self._send(_Calls.session(session_id, "/stop"))

    def update_parameters(self, session_id: str, changes: ParametersUpdate) -> SessionPublic:
        """Change parameters live (effective at the next control step)."""
        return self._send(_Calls.update(session_id, changes))

    def steps(self, session_id: str, offset: int = 0, limit: int = 100) -> StepsPublic:
        """Recorded steps, paged."""
        return self._send(_Calls.steps(session_id, offset, limit))

    def patterns(self, session_id: str) -> PatternsPublic:
        """The periodic motor patterns found so far."""
        call = Call("GET", f"/sessions/{session_id}/patterns", PatternsPublic)
        return self._send(call)

    def analysis(self, session_id: str) -> AnalysisPublic:
        """TiPI over time, travel, sensor-motor MI, patterns."""
        call = Call("GET", f"/sessions/{session_id}/analysis", AnalysisPublic)
        return self._send(call)

    def export(self, session_id: str, kind: str = "parquet") -> bytes:
        """Every step as a Parquet (with the run's metadata) or CSV file's bytes."""
        if kind not in ("parquet", "csv"):
            raise ClientError(f"export kind {kind!r}: give 'parquet' or 'csv'")
        return self._download(f"/sessions/{session_id}/steps.{kind}")

    def recording(
        self, session_id: str, from_step: int = 0, to_step: int | None = None
    ) -> RecordingPublic:
        """The voxel poses a simulated session recorded in steps `from_step`..`to_step`."""
        return self._send(_Calls.recording(session_id, from_step, to_step))

    def recording_npz(
        self, session_id: str, from_step: int = 0, to_step: int | None = None
    ) -> bytes:
        """The same poses as the compact npz (`exploration.recording.decode_frames` reads it)."""
        return self._download(_Calls.recording_npz_path(session_id, from_step, to_step))

    def stream(self, session_id: str, *, voxels: bool = False) -> Iterator[FramePublic]:
        """The session's live frames until it ends; reconnects (for `reconnect_timeout_s`) when
        the connection drops, and goes on after the last step given."""
        position = _StreamPosition(session_id, voxels)
        while True:
            try:
                with websockets.sync.client.connect(
                    self._stream_url(position),
                    additional_headers=self._headers,
                    ssl=self._ssl,
                    open_timeout=self.timeout_s,
                    close_timeout=1.0,
                ) as socket_:
                    for message in socket_:
                        frame = FramePublic.model_validate_json(message)
                        if position.fresh(frame):
                            yield frame
                code = socket_.close_code
                problem = f"closed with {code}"
            except websockets.exceptions.ConnectionClosed as closed:
                code = closed.rcvd.code if closed.rcvd is not None else None
                problem = f"connection closed ({code})"
            except websockets.exceptions.InvalidStatus as refused:
                raise error_of(refused.response_as_httpx()) from None  # type: ignore[attr-defined]
            except (OSError, TimeoutError, websockets.exceptions.WebSocketException) as error:
                code, problem = None, f"{type(error).__name__}: {error}"
            if _ended(code, session_id):
                return
            time.sleep(position.next_wait_s(self.reconnect_timeout_s, problem))

    # --- robots -----------------------------------------------------------------------------

    def robots(self) -> RobotsPublic:
        """Built-in and uploaded robots with their channel tables."""
        return self._send(Call("GET", "/robots", RobotsPublic))

    def robot(self, name: str) -> RobotPublic:
        """One robot."""
        return self._send(Call("GET", f"/robots/{name}", RobotPublic))

    def upload_robot(self, path: str | Path, name: str | None = None) -> RobotUploaded:
        """Upload a VoxCAD .vxa/.vxc file; sessions then use the returned `name`."""
        return self._send(_Calls.upload(Path(path), name))

    def download_robot(self, name: str) -> bytes:
        """A robot's VoxCAD file: an uploaded one as uploaded, a built-in one's packaged .vxa."""
        return self._download(f"/robots/{name}/file")

    # --- the rig ----------------------------------------------------------------------------

    def rig(self) -> RigPublic:
        """The rig link's state, sensors, latch and faults."""
        return self._send(_Calls.rig())

    def rig_connect(self, port: str | None = None) -> RigPublic:
        """Open and handshake the rig (the service's VOXPLORE_RIG_PORT when `port` is None)."""
        request = RigConnect(port=port) if port else None
        return self._send(_Calls.rig("/connect", request))

    def rig_disconnect(self) -> RigPublic:
        """Vent and close the rig."""
        return self._send(_Calls.rig("/disconnect"))

    def estop(self) -> RigPublic:
        """Soft e-stop: vent all, fail the rig session, latch (allowed in every state)."""
        return self._send(_Calls.rig("/estop"))

    def estop_clear(self) -> RigPublic:
        """Clear the latch after checking the rig."""
        return self._send(_Calls.rig("/estop/clear"))


class AsyncVoxploreClient(_Base):
    """The service's API for asyncio code; the same calls as `VoxploreClient`, awaited."""

    def __init__(
        self,
        url: str,
        token: str | None = None,
        *,
        timeout_s: float = DEFAULT_TIMEOUT_S,
        verify: Verify = True,
        reconnect_timeout_s: float = RECONNECT_TIMEOUT_S,
    ) -> None:
        super().__init__(url, token, timeout_s, verify, reconnect_timeout_s)
        self._http = httpx.AsyncClient(
            base_url=self.url,
            headers=self._headers,
            timeout=timeout_s,
            verify=self._ssl if self._ssl is not None else True,
        )

    async def __aenter__(self) -> AsyncVoxploreClient:
        return self

    async def __aexit__(self, *exc_info: object) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        """Close the client's connections."""
        await self._http.aclose()

    async def _send(self, call: Call[Model]) -> Model:
        return self._parsed(call, await self._request(call))

    async def _download(self, path: str) -> bytes:
        return self._content(await self._request(Call("GET", path, BaseModel)))

    async def _request(self, call: Call[Any]) -> httpx.Response:
        try:
            return await self._http.request(
                call.method,
                call.path,
                json=call.json,
                params=call.params,
                files=call.files,
                data=call.data,
            )
        except httpx.TransportError as error:
            raise self._unreachable(error) from None

    async def create(self, request: SessionCreate) -> SessionPublic:
        """Create a session (state `created`)."""
        return await self._send(_Calls.create(request))

    async def sessions(self, offset: int = 0, limit: int = 100) -> SessionsPublic:
        """Sessions, newest first."""
        return await self._send(_Calls.sessions(offset, limit))

    async def session(self, session_id: str) -> SessionPublic:
        """One session."""
        return await self._send(_Calls.session(session_id))

    async def start(self, session_id: str) -> SessionPublic:
        """Start a created session."""
        return await self._send(_Calls.session(session_id, "/start"))

    async def pause(self, session_id: str) -> SessionPublic:
        """Pause after the step in flight."""
        return await self._send(_Calls.session(session_id, "/pause"))

    async def resume(self, session_id: str) -> SessionPublic:
        """Resume a paused session."""
        return await self._send(_Calls.session(session_id, "/resume"))

    async def stop(self, session_id: str) -> SessionPublic:
        """End a session for good."""
        return await self._send(_Calls.session(session_id, "/stop"))

    async def update_parameters(self, session_id: str, changes: ParametersUpdate) -> SessionPublic:
        """Change parameters live."""
        return await self._send(_Calls.update(session_id, changes))

    async def steps(self, session_id: str, offset: int = 0, limit: int = 100) -> StepsPublic:
        """Recorded steps, paged."""
        return await self._send(_Calls.steps(session_id, offset, limit))

    async def patterns(self, session_id: str) -> PatternsPublic:
        """The periodic motor patterns found so far."""
        return await self._send(Call("GET", f"/sessions/{session_id}/patterns", PatternsPublic))

    async def analysis(self, session_id: str) -> AnalysisPublic:
        """TiPI over time, travel, sensor-motor MI, patterns."""
        return await self._send(Call("GET", f"/sessions/{session_id}/analysis", AnalysisPublic))

    async def export(self, session_id: str, kind: str = "parquet") -> bytes:
        """Every step as a Parquet or CSV file's bytes."""
        if kind not in ("parquet", "csv"):
            raise ClientError(f"export kind {kind!r}: give 'parquet' or 'csv'")
        return await self._download(f"/sessions/{session_id}/steps.{kind}")

    async def recording(
        self, session_id: str, from_step: int = 0, to_step: int | None = None
    ) -> RecordingPublic:
        """The voxel poses a simulated session recorded in steps `from_step`..`to_step`."""
        return await self._send(_Calls.recording(session_id, from_step, to_step))

    async def recording_npz(
        self, session_id: str, from_step: int = 0, to_step: int | None = None
    ) -> bytes:
        """The same poses as the compact npz (`exploration.recording.decode_frames` reads it)."""
        return await self._download(_Calls.recording_npz_path(session_id, from_step, to_step))

    async def robots(self) -> RobotsPublic:
        """Built-in and uploaded robots."""
        return await self._send(Call("GET", "/robots", RobotsPublic))

    async def robot(self, name: str) -> RobotPublic:
        """One robot."""
        return await self._send(Call("GET", f"/robots/{name}", RobotPublic))

    async def upload_robot(self, path: str | Path, name: str | None = None) -> RobotUploaded:
        """Upload a VoxCAD .vxa/.vxc file."""
        return await self._send(_Calls.upload(Path(path), name))

    async def download_robot(self, name: str) -> bytes:
        """A robot's VoxCAD file: an uploaded one as uploaded, a built-in one's packaged .vxa."""
        return await self._download(f"/robots/{name}/file")

    async def rig_connect(self, port: str | None = None) -> RigPublic:
        """Open and handshake the rig."""
        request = RigConnect(port=port) if port else None
        return await self._send(_Calls.rig("/connect", request))

    async def rig_disconnect(self) -> RigPublic:
        """Vent and close the rig."""
        return await self._send(_Calls.rig("/disconnect"))

    async def rig(self) -> RigPublic:
        """The rig link's state."""
        return await self._send(_Calls.rig())

    async def estop(self) -> RigPublic:
        """Soft e-stop: vent all, fail the rig session, latch."""
        return await self._send(_Calls.rig("/estop"))

    async def estop_clear(self) -> RigPublic:
        """Clear the latch after checking the rig."""
        return await self._send(_Calls.rig("/estop/clear"))

    async def stream(self, session_id: str, *, voxels: bool = False) -> AsyncIterator[FramePublic]:
        """The session's live frames until it ends, reconnecting like `VoxploreClient.stream`."""
        position = _StreamPosition(session_id, voxels)
        while True:
            code: int | None
            try:
                async with websockets.asyncio.client.connect(
                    self._stream_url(position),
                    additional_headers=self._headers,
                    ssl=self._ssl,
                    open_timeout=self.timeout_s,
                    close_timeout=1.0,
                ) as socket_:
                    async for message in socket_:
                        frame = FramePublic.model_validate_json(message)
                        if position.fresh(frame):
                            yield frame
                code = socket_.close_code
                problem = f"closed with {code}"
            except websockets.exceptions.ConnectionClosed as closed:
                code = closed.rcvd.code if closed.rcvd is not None else None
                problem = f"connection closed ({code})"
            except websockets.exceptions.InvalidStatus as refused:
                raise _refused(refused) from None
            except (OSError, TimeoutError, websockets.exceptions.WebSocketException) as error:
                code, problem = None, f"{type(error).__name__}: {error}"
            if _ended(code, session_id):
                return
            await asyncio.sleep(position.next_wait_s(self.reconnect_timeout_s, problem))
