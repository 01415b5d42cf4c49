"""The body contract: what the simulated body (`sim.body.SimBody`) and the lab rig
(`hardware.body.RigBody`) both are to an exploration, as Gymnasium's `Env` is to an agent.

    sensors, info = body.reset(seed)        # at rest; its first reading
    sensors, info = body.step(motors)       # one control interval
    body.close()                            # the rig vents

`sensor_channels` and `motor_channels` are tables of `Channel` rows in index order. Sensors are
the accelerometer x, y, z (g), then one strain (bend) per actuated cell in motor order; motors are
one value in [-1, 1] per cell. `tests/conformance.py` checks any body against this contract.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

Channel = tuple[str, str, float, float]
"""One row of a channel table: (name, unit, low, high); unit "g" for accelerations, "1" for
dimensionless values (strain, bend, motor)."""


class Body(Protocol):
    """The body contract (simulated body and lab rig)."""

    sensor_channels: tuple[Channel, ...]
    motor_channels: tuple[Channel, ...]

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Back at rest; the first sensor vector and an info dict."""
        ...

    def step(self, motors: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """Drive the motors for one control interval; the sensors at its end and an info dict."""
        ...

    def close(self) -> None:
        """Release the body (the rig vents its chambers)."""
        ...
