"""The interface every controller satisfies, so the service can drive any of them generically.

A controller maps one sensor vector to one motor vector per control step and may learn while
doing so. Its whole state can be saved as a dictionary of plain values and loaded back to resume
exactly where it was.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Controller(Protocol):
    """One sensor vector in, one motor vector in ``[-1, 1]`` out, per control step."""

    @property
    def n_sensors(self) -> int:
        """Number of sensor channels ``step`` expects."""
        ...

    @property
    def n_motors(self) -> int:
        """Number of motor channels ``step`` returns."""
        ...

    @property
    def stats(self) -> dict[str, float]:
        """Statistics of the last step (may be empty)."""
        ...

    def step(self, sensors: np.ndarray) -> np.ndarray:
        """Motor vector (float64, 1-D, values in [-1, 1]) for this step's sensor vector."""
        ...

    def reset(self) -> None:
        """Back to the initial state; parameters are kept."""
        ...

    def state_dict(self) -> dict[str, Any]:
        """The full state: numpy arrays, floats, ints and bools (JSON after ``.tolist()``)."""
        ...

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Resume exactly from a dictionary written by ``state_dict`` (arrays or nested lists)."""
        ...
