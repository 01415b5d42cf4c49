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


class SimulationStopped(SimError, RuntimeError):
    """`advance` was told to stop (its `should_stop`) between two chunks of an interval.

    Attributes:
        time_s: simulated time the state reached.
        substeps_done: substeps of the interval run before the stop.
        substeps: substeps of the whole interval.
    """

    def __init__(self, time_s: float, substeps_done: int, substeps: int) -> None:
        super().__init__(
            f"stopped on request at t = {time_s:.6g} s, after {substeps_done} of the "
            f"interval's {substeps} substeps; the state is part-way through the interval"
        )
        self.time_s = time_s
        self.substeps_done = substeps_done
        self.substeps = substeps
