"""The simulator's exceptions. Messages say what went wrong and what to try."""

from __future__ import annotations


class SimError(Exception):
    """Base class of the simulator's errors."""


class DescriptionError(SimError, ValueError):
    """A robot description is inconsistent (bad grid, missing material, bad value)."""


class RobotFileError(SimError, ValueError):
    """A robot file (VoxCAD .vxa / .vxc) cannot be read; the message names the element."""


class SimInputError(SimError, ValueError):
    """An argument of `advance` or of a simulated body is invalid (a duration, a control array,
    a motor vector, a body setting); the message names it and the values it accepts."""


class SimulationDiverged(SimError, RuntimeError):
    """The simulated state became non-finite or exploded.

    Attributes:
        time_s: simulated time at which it was detected.
        reason: what blew up.
    """

    def __init__(self, reason: str, time_s: float, hint: str) -> None:
        super().__init__(f"simulation diverged at t = {time_s:.6g} s: {reason}. {hint}")
        self.reason = reason
        self.time_s = time_s
        self.hint = hint
