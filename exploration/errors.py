"""The exploration core's errors; the service maps them to HTTP statuses in one place
(`server/app.py`), the command line to a one-line message and exit status 1."""

from __future__ import annotations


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
