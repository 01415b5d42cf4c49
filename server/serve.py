"""`voxplore serve`: the service on uvicorn with an exploration ready to start.

    exit_code = run_service(create_app(settings, viewer=start_viewer), settings)

Start-up never hangs and never half-starts:

* before anything is built, `check_exposure` refuses a non-loopback address without a token,
  and `bind_socket` binds the service's address and port itself, so a foreign address, a port
  in use or a bad TLS certificate ends the start at once with one line naming them
  (`ServeError`), before the lifespan (viewer, rig) runs;
* SIGTERM and SIGINT shut the service down at every moment: once it is up, through uvicorn's
  graceful shutdown (workers stop after their step in flight, the rig is vented and closed);
  during start-up, by interrupting whatever start-up is waiting on, whose clean-up runs the
  same way.
"""

from __future__ import annotations

import errno
import ipaddress
import logging
import signal
import socket
import ssl
import threading
import time
from types import FrameType
from typing import Any

import uvicorn
from fastapi import FastAPI

from server.records import SessionRecord
from server.schemas import SessionCreate
from server.sessions import SessionManager
from server.settings import Settings
from server.states import LIVE, SessionState

READY_ROBOT = "inchworm"
STARTUP_TIMEOUT_S = 120.0
GRACEFUL_SHUTDOWN_S = 5
"""How long open connections (streams, the viewer's socket) get to close at shutdown."""
BAD_START_EXIT_CODE = 2
"""Exit status of a start refused before anything listened (bad address, port, token, TLS)."""
FAILED_START_EXIT_CODE = 3
"""Exit status of a start whose lifespan failed (uvicorn's own code)."""
SIGNAL_EXIT_BASE = 128
"""A run ended by signal N exits with 128 + N, as a shell reports it."""

TOKEN_HOWTO = (
    "set one first, e.g. export VOXPLORE_API_TOKEN=$(python3 -c 'import secrets; "
    "print(secrets.token_urlsafe(24))'), and give it to the researchers' clients"
)


class ServeError(Exception):
    """The service cannot start as asked; the message (one line) says why and what to do."""


class Terminated(BaseException):
    """A SIGTERM or SIGINT asked the service to stop (like KeyboardInterrupt, not an error)."""

    def __init__(self, signal_number: int) -> None:
        super().__init__(signal.Signals(signal_number).name)
        self.signal_number = signal_number


def is_loopback(host: str) -> bool:
    """Whether `host` names only this machine (127.0.0.0/8, ::1, localhost)."""
    bare = host.strip().strip("[]").lower()
    if bare == "localhost":
        return True
    try:
        return ipaddress.ip_address(bare).is_loopback
    except ValueError:
        return False  # a host name: it may resolve to a network interface


def check_exposure(settings: Settings) -> None:
    """Refuse to serve beyond loopback without a token (anyone on the network could drive the
    rig); raises `ServeError`."""
    if not is_loopback(settings.host) and settings.api_token is None:
        raise ServeError(
            f"refusing to serve on {settings.host}, which other machines can reach, without "
            f"VOXPLORE_API_TOKEN: {TOKEN_HOWTO}"
        )


def bind_socket(host: str, port: int) -> socket.socket:
    """A TCP socket bound to (host, port), not yet listening; `ServeError` naming both if the
    address is not this machine's, the port is in use, or the name does not resolve."""
    where = f"{host}:{port}" if ":" not in host else f"[{host}]:{port}"
    try:
        family, kind, proto, _, address = socket.getaddrinfo(
            host.strip("[]") or None, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
        )[0]
    except socket.gaierror as error:
        raise ServeError(
            f"cannot serve on {where}: {host!r} does not resolve ({error.strerror}); give an "
            "address of this machine (--host / VOXPLORE_HOST)"
        ) from None
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        if family == socket.AF_INET6:
            sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 1)
        sock.bind(address)
    except OSError as error:
        sock.close()
        raise ServeError(f"cannot serve on {where}: {_bind_problem(error, host, port)}") from None
    return sock


def _bind_problem(error: OSError, host: str, port: int) -> str:
    if error.errno == errno.EADDRINUSE:
        return (
            f"port {port} is already in use (another voxplore serve?); stop it or choose "
            "another port (--port / VOXPLORE_PORT)"
        )
    if error.errno == errno.EADDRNOTAVAIL:
        return (
            f"{host} is not an address of this machine; give one of its own (`ip addr`), "
            "127.0.0.1, or 0.0.0.0 for every interface (--host / VOXPLORE_HOST)"
        )
    if error.errno == errno.EACCES:
        return f"permission denied for port {port} (ports below 1024 need privileges)"
    return error.strerror or str(error)


def check_tls(settings: Settings) -> None:
    """Load the configured certificate and key once, so a bad pair stops the start with one
    line instead of a traceback; raises `ServeError`."""
    if settings.tls_certfile is None or settings.tls_keyfile is None:
        return
    context = ssl.SSLContext(ssl.PROTOCOL_TLS_SERVER)
    try:
        context.load_cert_chain(settings.tls_certfile, settings.tls_keyfile)
    except (OSError, ssl.SSLError) as error:
        raise ServeError(
            f"cannot use the TLS certificate {settings.tls_certfile} with the key "
            f"{settings.tls_keyfile}: {getattr(error, 'strerror', None) or error} "
            "(VOXPLORE_TLS_CERTFILE, VOXPLORE_TLS_KEYFILE: PEM files, the key unencrypted)"
        ) from None


def prepare(settings: Settings) -> socket.socket:
    """Every check that can refuse a start, in order, before anything is built or listens:
    exposure without a token, the TLS pair, then the bound socket (returned)."""
    check_exposure(settings)
    check_tls(settings)
    return bind_socket(settings.host, settings.port)


def ready_session(manager: SessionManager, robot: str = READY_ROBOT) -> SessionRecord:
    """A session to press start on: a live or just-created one if there is one, else a new
    TiPI exploration of `robot` with the default parameters."""
    sessions, _ = manager.list_sessions(0, 20)
    for record in sessions:
        if record.state in {SessionState.CREATED, *LIVE}:
            return record
    return manager.create(SessionCreate(robot=robot, controller="tipi"))


def run_service(app: FastAPI, settings: Settings, sock: socket.socket | None = None) -> int:
    """Run the app on uvicorn until SIGTERM or Ctrl-C; once it is up, get an inchworm
    exploration ready and print the service's, the API docs' and the viewer's URLs.

    `sock` is the socket `prepare(settings)` bound (bound here when absent). Returns the exit
    status: 128 + the signal's number after a signal (130 for Ctrl-C, 143 for SIGTERM), 3 if
    the lifespan failed; raises `ServeError` before anything starts.
    """
    sock = sock if sock is not None else prepare(settings)
    config = uvicorn.Config(
        app,
        log_level=settings.log_level,
        lifespan="on",
        timeout_graceful_shutdown=GRACEFUL_SHUTDOWN_S,
        ssl_certfile=settings.tls_certfile,
        ssl_keyfile=settings.tls_keyfile,
    )
    server = _Server(config)
    announcer = threading.Thread(
        target=_announce, args=(server, app, settings), name="announce", daemon=True
    )
    announcer.start()
    quiet = _QuietInterruption(server)
    logging.getLogger("uvicorn.error").addFilter(quiet)
    previous = signal.signal(signal.SIGTERM, _raise_terminated)
    try:
        server.run(sockets=[sock])
    except Terminated as stop:  # re-raised by uvicorn after its graceful shutdown
        return SIGNAL_EXIT_BASE + stop.signal_number
    except KeyboardInterrupt:
        return SIGNAL_EXIT_BASE + signal.SIGINT
    except SystemExit as exit_:
        if server.interrupted_by is not None:
            return SIGNAL_EXIT_BASE + server.interrupted_by
        return exit_.code if isinstance(exit_.code, int) else FAILED_START_EXIT_CODE
    finally:
        signal.signal(signal.SIGTERM, previous)
        logging.getLogger("uvicorn.error").removeFilter(quiet)
        sock.close()
    if server.interrupted_by is not None:
        return SIGNAL_EXIT_BASE + server.interrupted_by
    return 0


def _raise_terminated(signal_number: int, frame: FrameType | None) -> None:
    raise Terminated(signal_number)


class _Server(uvicorn.Server):
    """uvicorn's server, whose signal handler also ends a start-up in progress."""

    interrupted_by: int | None = None
    """The signal that interrupted the start-up, if one did."""

    def handle_exit(self, sig: int, frame: FrameType | None) -> None:
        super().handle_exit(sig, frame)
        if not self.started and self.interrupted_by is None:
            # Start-up may be waiting in synchronous code (the lifespan runs on the event
            # loop's thread): a flag alone would be read only once it is done.
            self.interrupted_by = sig
            raise Terminated(sig)


class _QuietInterruption(logging.Filter):
    """Drops uvicorn's errors about a start-up that a signal interrupted (not a failure)."""

    def __init__(self, server: _Server) -> None:
        super().__init__()
        self._server = server

    def filter(self, record: logging.LogRecord) -> bool:
        return self._server.interrupted_by is None or record.levelno < logging.ERROR


def _announce(server: Any, app: FastAPI, settings: Settings) -> None:
    deadline = time.monotonic() + STARTUP_TIMEOUT_S
    while not getattr(server, "started", False):
        if time.monotonic() > deadline or getattr(server, "should_exit", False):
            return
        time.sleep(0.05)
    record = ready_session(app.state.manager)
    scheme = "https" if settings.tls_certfile is not None else "http"
    host = "127.0.0.1" if settings.host in ("0.0.0.0", "", "::") else settings.host
    url = f"{scheme}://{host if ':' not in host else f'[{host}]'}:{settings.port}"
    lines = [f"voxplore service on {url}/  (API docs: {url}/docs)"]
    viewer = getattr(app.state, "viewer", None)
    if viewer is not None:
        lines.append(f"voxplore viewer  on {viewer.url}")
    lines.append(
        f"{record.robot} exploration {record.id} is {record.state}: press start in the viewer "
        f"(or POST {url}/sessions/{record.id}/start)"
    )
    print("\n".join(lines), flush=True)
