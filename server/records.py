"""What the service records: a session and its steps, as the session manager hands them out.

Plain, immutable values; `server.storage` writes and reads them, and every other part of the
service (routers, viewer) sees only these.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from analysis.posture import FALLEN_TILT_DEG, SUSTAINED_STEPS
from exploration.parameters import describe_start
from server.states import SessionState


@dataclass(frozen=True)
class SessionRecord:
    """A stored session (JSON columns decoded).

    Attributes:
        message: why the session is in its state (set at each transition).
        fell_over_step: the step at which its robot fell over (`analysis.posture`, marked by
            the worker as it runs), or None while it has not.
    """

    id: str
    robot: str
    backend: str
    controller: str
    state: SessionState
    message: str
    parameters: dict[str, Any]
    seed: int
    steps_done: int
    created_at: str
    updated_at: str
    replay_of: dict[str, str] | None
    pattern: list[list[float]] | None
    sensor_channels: list[list[Any]]
    motor_channels: list[list[Any]]
    start_com_m: list[float] | None = None
    sensor_scale: list[float] | None = None
    fell_over_step: int | None = None

    @property
    def status_message(self) -> str:
        """What the API and the viewer show: the message, with the calibration while it runs
        and the fall if the robot fell."""
        parts = [self.message]
        if self.calibrating:
            steps = self.parameters.get("calibration_steps")
            parts.append(
                f"(calibrating the sensors: {steps} steps of random commands before step 1)"
            )
        if self.fell_over_step is not None:
            parts.append(fall_notice(self.fell_over_step))
        return " ".join(parts)

    @property
    def start_text(self) -> str:
        """Which start a TiPI session uses, in words ("" for the other controllers)."""
        if self.controller != "tipi":
            return ""
        return f"start: {describe_start(self.parameters, detailed=False)}"

    @property
    def calibrating(self) -> bool:
        """Whether the session is in its calibration phase: running, calibrated scaling, and
        no scales recorded yet (the worker records them as the calibration ends)."""
        return (
            self.state is SessionState.RUNNING
            and self.steps_done == 0
            and self.sensor_scale is None
            and self.parameters.get("sensor_scaling") == "calibrated"
        )


def fall_notice(step: int) -> str:
    """What a session says once its robot has fallen over at `step`."""
    return (
        f"⚠ fell over at step {step}: the body's up axis stayed more than "
        f"{FALLEN_TILT_DEG:g}° from vertical for {SUSTAINED_STEPS} steps, so the movement "
        "since is not locomotion"
    )


@dataclass(frozen=True, eq=False)
class StoredStep:
    """One recorded control step.

    Attributes:
        body_params: the body's settings during the step (replayed on resume).
    """

    step: int
    time_s: float
    motors: np.ndarray
    sensors: np.ndarray
    controller_input: np.ndarray
    stats: dict[str, float]
    com_position_m: np.ndarray
    body_params: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class StepArrays:
    """A session's recorded steps as arrays, one row per step."""

    step: np.ndarray
    time_s: np.ndarray
    motors: np.ndarray
    sensors: np.ndarray
    controller_input: np.ndarray
    com_position_m: np.ndarray
    stats: list[dict[str, float]]
