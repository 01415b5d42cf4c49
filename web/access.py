"""Who may use the viewer, and for what: the origin rule at viser's door, the token for control.

* Every request to the viewer's port (its page and its websocket) passes the service's origin rule
  (`server.origins.OriginPolicy`): a foreign `Host` (DNS rebinding) or a websocket from a foreign
  `Origin` (a hostile page in the operator's browser) is answered 403 before the handshake.
* With an API token configured, every browser starts **view-only**: it sees the robots move, and
  no control of it (buttons, sliders, session picker, replays) reaches a session or the rig
  until that browser unlocks the panel with the token. Unlocking is per browser tab (viser
  client); a reload starts locked again.

    access = ViewerAccess(policy, token="...")
    guard_handshakes(viser_server, access.admits)      # once, right after viser starts
    access.unlock(client_id, typed_token) -> bool
    access.may_act(client_id) -> bool
"""

from __future__ import annotations

import gc
import secrets
import threading
from collections.abc import Callable, Mapping
from typing import Any

import viser
from websockets.asyncio.server import Server, ServerConnection
from websockets.http11 import Request

from server.origins import OriginPolicy

Headers = Mapping[str, str]


class ViewerAccess:
    """The viewer's access state: the origin rule and which browsers are unlocked."""

    def __init__(self, policy: OriginPolicy, token: str | None) -> None:
        self._policy = policy
        self._token = token
        self._unlocked: set[int] = set()
        self._lock = threading.Lock()

    @property
    def locked_by_default(self) -> bool:
        """Whether a browser must unlock the panel before it may act (a token is configured)."""
        return self._token is not None

    def admits(self, headers: Headers, websocket: bool) -> bool:
        """Whether a request with these headers may reach the viewer at all."""
        if not self._policy.host_allowed(headers.get("Host")):
            return False
        return not websocket or self._policy.origin_allowed(headers.get("Origin"))

    def unlock(self, client_id: int, attempt: str) -> bool:
        """Unlock one browser with the API token; False (and still locked) if it is wrong."""
        if self._token is None:
            return True
        if not secrets.compare_digest(attempt.strip().encode(), self._token.encode()):
            return False
        with self._lock:
            self._unlocked.add(client_id)
        return True

    def may_act(self, client_id: int | None) -> bool:
        """Whether this browser's controls may reach sessions and the rig."""
        if self._token is None:
            return True
        with self._lock:
            return client_id is not None and client_id in self._unlocked

    def forget(self, client_id: int) -> None:
        """A browser left: its unlock goes with it."""
        with self._lock:
            self._unlocked.discard(client_id)


def guard_handshakes(server: viser.ViserServer, admits: Callable[[Headers, bool], bool]) -> None:
    """Put `admits` in front of every HTTP request and websocket handshake of viser's port.

    viser 1.1.1 (pinned) keeps its `websockets` server inside a closure, so it is found by its
    listening port; its own request hook (which serves the client page) is wrapped, so a refused
    request is answered 403 and never reaches viser. Connections already open that the rule
    refuses are closed.
    """
    port = server.get_port()
    websockets_server = _websockets_server_on(port)
    serve_page = websockets_server.process_request

    def checked(connection: ServerConnection, request: Request) -> Any:
        websocket = request.headers.get("Upgrade", "").lower() == "websocket"
        if not admits(request.headers, websocket):
            return connection.respond(403, "voxplore viewer: this host or origin is not allowed\n")
        return serve_page(connection, request) if serve_page is not None else None

    websockets_server.process_request = checked
    for connection in list(websockets_server.connections):
        request = connection.request
        if request is not None and not admits(request.headers, True):
            connection.transport.abort()


def _websockets_server_on(port: int) -> Server:
    for candidate in gc.get_objects():
        try:
            is_server = isinstance(candidate, Server)
        except ReferenceError:  # a weak proxy whose object died (numba's compiler makes them)
            continue
        if is_server and any(sock.getsockname()[1] == port for sock in _sockets(candidate)):
            return candidate
    raise RuntimeError(f"no websockets server listens on the viewer's port {port}")


def _sockets(server: Server) -> list[Any]:
    try:
        return list(server.sockets)
    except (AttributeError, RuntimeError):  # not yet listening, or closed
        return []
