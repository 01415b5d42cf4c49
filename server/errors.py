"""The service's domain errors. `app.py` maps them (and the input errors of the layers below:
exploration, controllers, analysis, simulator) to HTTP statuses in one handler; each message says
what to do next.
"""

from __future__ import annotations


class ServiceError(Exception):
    """Base class of the service's errors.

    Attributes:
        status_code: the HTTP status this error is answered with.
        message: what went wrong and what to do.
    """

    status_code = 400

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message


class NotFound(ServiceError):
    """A session, robot or pattern that does not exist (404)."""

    status_code = 404


class WrongState(ServiceError):
    """An action the session's current state does not allow (409)."""

    status_code = 409


class InvalidInput(ServiceError):
    """A request that is well-formed but cannot be used (422).

    Attributes:
        location: where in the request, as FastAPI's validation errors say it, e.g.
            ("body", "robot").
    """

    status_code = 422

    def __init__(self, message: str, location: tuple[str | int, ...] = ("body",)) -> None:
        super().__init__(message)
        self.location = location
