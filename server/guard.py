"""The service's front door (an ASGI middleware): checks that need no body, made before any is read.

For every request, in this order:

1. `Host` must name us (`server.origins`), else 421 (DNS rebinding).
2. A websocket must come from one of our origins, else it is refused (403) before the handshake.
3. A state-changing request (POST, PUT, PATCH, DELETE) must come from one of our origins, else
   403 (cross-site form posts and fetches), token or not.
4. With an API token configured, a state-changing request must carry it, else 401 (none) or 403
   (another one), before its body is read.
5. Its body may not exceed the limit (`max_json_bytes` for JSON, `max_body_bytes` otherwise), else
   413, counted as it arrives whatever `Content-Length` claims.

Answers are JSON `{"detail": message}`, as every error of the API.
"""

from __future__ import annotations

import json
import secrets
from collections.abc import Awaitable, Callable, MutableMapping
from typing import Any

from server.origins import OriginPolicy

Scope = MutableMapping[str, Any]
Message = MutableMapping[str, Any]
Receive = Callable[[], Awaitable[Message]]
Send = Callable[[Message], Awaitable[None]]
ASGIApp = Callable[[Scope, Receive, Send], Awaitable[None]]

CHANGING_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})


class BodyTooLarge(Exception):
    """A request body went past its limit while it was read."""


class RequestGuard:
    """ASGI middleware applying the checks of the module docstring."""

    def __init__(
        self,
        app: ASGIApp,
        policy: OriginPolicy,
        token: str | None,
        max_json_bytes: int,
        max_body_bytes: int,
    ) -> None:
        self.app = app
        self.policy = policy
        self.token = token.encode() if token is not None else None
        self.max_json_bytes = max_json_bytes
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = _headers(scope)
        refusal = self._refusal(scope, headers)
        if refusal is not None:
            status, message, extra = refusal
            if scope["type"] == "websocket":
                await send({"type": "websocket.close", "code": 1008, "reason": message[:120]})
            else:
                await _answer(send, status, message, extra)
            return
        if scope["type"] == "http" and scope["method"] in CHANGING_METHODS:
            limit = self._body_limit(headers)
            declared = headers.get("content-length", "")
            if declared.isdigit() and int(declared) > limit:
                await _answer(send, 413, _too_large(limit), {})
                return
            await self._limited(scope, receive, send, limit)
            return
        await self.app(scope, receive, send)

    def _refusal(self, scope: Scope, headers: dict[str, str]) -> tuple[int, str, dict] | None:
        if not self.policy.host_allowed(headers.get("host")):
            return (
                421,
                "this service does not answer that host name; use the address it prints "
                "(or add the name to VOXPLORE_ALLOWED_HOSTS)",
                {},
            )
        changing = scope["type"] == "websocket" or scope.get("method") in CHANGING_METHODS
        if changing and not self.policy.origin_allowed(headers.get("origin")):
            return (
                403,
                "requests that change anything are refused from a page of another origin "
                "(add it to VOXPLORE_CORS_ORIGINS if you trust it)",
                {},
            )
        if scope["type"] == "http" and changing and self.token is not None:
            return self._token_refusal(headers.get("authorization"))
        return None

    def _token_refusal(self, authorization: str | None) -> tuple[int, str, dict] | None:
        scheme, _, given = (authorization or "").partition(" ")
        if scheme.lower() != "bearer" or not given.strip():
            return (
                401,
                "this call changes the server's state and needs the API token: send "
                "'Authorization: Bearer <VOXPLORE_API_TOKEN>'",
                {"www-authenticate": "Bearer"},
            )
        # Header bytes arrive as latin-1 text: compare their bytes, whatever they hold.
        if not secrets.compare_digest(given.strip().encode("latin-1"), self.token or b""):
            return 403, "the API token is wrong; use the server's VOXPLORE_API_TOKEN", {}
        return None

    def _body_limit(self, headers: dict[str, str]) -> int:
        json_body = headers.get("content-type", "").split(";")[0].strip() == "application/json"
        return self.max_json_bytes if json_body else self.max_body_bytes

    async def _limited(self, scope: Scope, receive: Receive, send: Send, limit: int) -> None:
        """Run the app with a body reader that stops at `limit` bytes; past it, whatever the
        app makes of the broken read (FastAPI answers 400), the client gets 413."""
        received = 0
        too_large = answered = False

        async def limited_receive() -> Message:
            nonlocal received, too_large
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    too_large = True
                    raise BodyTooLarge
            return message

        async def guarded_send(message: Message) -> None:
            nonlocal answered
            if not too_large:
                await send(message)
            elif not answered and message["type"] == "http.response.start":
                answered = True
                await _answer(send, 413, _too_large(limit), {})

        try:
            await self.app(scope, limited_receive, guarded_send)
        except BodyTooLarge:
            if not answered:
                await _answer(send, 413, _too_large(limit), {})


def _headers(scope: Scope) -> dict[str, str]:
    return {
        name.decode("latin-1").lower(): value.decode("latin-1")
        for name, value in scope.get("headers", [])
    }


def _too_large(limit: int) -> str:
    return f"the request body is over {limit} bytes; send a smaller one"


async def _answer(send: Send, status: int, message: str, extra: dict[str, str]) -> None:
    body = json.dumps({"detail": message}).encode()
    headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
    headers += [(name.encode(), value.encode()) for name, value in extra.items()]
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body})
