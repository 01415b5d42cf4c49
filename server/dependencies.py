"""What the routers depend on: the session manager and, for changing calls, the API token."""

from __future__ import annotations

import secrets
from typing import Annotated, Any

from fastapi import Depends, HTTPException, Request, status
from fastapi.security import HTTPAuthorizationCredentials, HTTPBearer

from server.schemas import ErrorMessage
from server.sessions import SessionManager

_bearer = HTTPBearer(auto_error=False, description="the server's VOXPLORE_API_TOKEN, if set")


def get_manager(request: Request) -> SessionManager:
    """The app's session manager (started by the lifespan)."""
    return request.app.state.manager


def require_token(
    request: Request,
    credentials: Annotated[HTTPAuthorizationCredentials | None, Depends(_bearer)],
) -> None:
    """With a token configured, refuse calls without it (401) or with another one (403)."""
    token = request.app.state.settings.api_token
    if token is None:
        return
    if credentials is None:
        raise HTTPException(
            status.HTTP_401_UNAUTHORIZED,
            "this call changes the server's state and needs the API token: send "
            "'Authorization: Bearer <VOXPLORE_API_TOKEN>'",
            headers={"WWW-Authenticate": "Bearer"},
        )
    given = credentials.credentials.encode("latin-1", "replace")  # headers are latin-1 text
    if not secrets.compare_digest(given, token.get_secret_value().encode()):
        raise HTTPException(
            status.HTTP_403_FORBIDDEN,
            "the API token is wrong; use the server's VOXPLORE_API_TOKEN",
        )


Manager = Annotated[SessionManager, Depends(get_manager)]
"""The session manager, as a route parameter."""

Authorised = [Depends(require_token)]
"""Dependencies of every route that changes or moves anything."""


def errors(*codes: int) -> dict[int | str, dict[str, Any]]:
    """OpenAPI `responses` for these error statuses (JSON with a `detail` message)."""
    described = {
        400: "the request body cannot be parsed",
        401: "the API token is missing",
        403: "the API token is wrong",
        404: "no such session, robot or pattern",
        409: "the state of the session (or robot) does not allow this",
    }
    return {code: {"model": ErrorMessage, "description": described[code]} for code in codes}


CHANGES = errors(401, 403)
"""The statuses every token-protected route may answer."""

WITH_BODY = errors(400)
"""The status of a request body that is not JSON."""
