"""The exploration core's errors; the service maps them to HTTP statuses in one place
(`server/app.py`), the command line to a one-line message and exit status 1."""

from __future__ import annotations

from pydantic import ValidationError


class ExplorationError(ValueError):
    """Base class of the exploration core's errors; the message says what to do."""


class UnknownRobot(ExplorationError):
    """A robot name that is neither built in nor a readable VoxCAD file."""


class BadRobotFile(ExplorationError):
    """A VoxCAD file that cannot be read, or a robot no controller can drive."""


class BadParameters(ExplorationError):
    """Parameters that a body or a controller refuses.

    Attributes:
        field: the parameter at fault, where one is.
    """

    def __init__(self, message: str, field: str | None = None) -> None:
        super().__init__(message)
        self.field = field


def validation_message(error: ValidationError) -> str:
    """A refused parameter in one line: which field, why, and (an excerpt of) the value given."""
    parts = []
    for problem in error.errors():
        where = ".".join(str(part) for part in problem["loc"]) or "value"
        message = problem["msg"][:1].lower() + problem["msg"][1:]
        given = repr(problem.get("input"))
        parts.append(f"{where}: {message}, got {given[:40] + '…' if len(given) > 40 else given}")
    return "; ".join(parts)
