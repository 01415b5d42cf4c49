"""One exploration: a body and a controller wired into the sensorimotor loop.

This is the composition the session worker and the `voxplore explore` command both run:

    motors  = controller.step(scaled sensors)   # TiPI learns here
    sensors = body.step(motors)                 # one control interval of the robot

The controller does not see physical units: each sensor channel is shifted by its reading at rest
(taken at reset) and divided by a scale, so that what moves the robot reads O(1): by default its
rms deviation over a short calibration phase of random commands (`calibrate_scales`), or fixed
scales per unit (`SensorScaling`). Everything recorded keeps the physical values.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from controller.protocol import Controller
from exploration.body import Body, Channel
from exploration.parameters import ExplorationParameters
from exploration.recording import PoseFrames, pose_frames_of


@dataclass(frozen=True)
class SensorScaling:
    """Per-unit scales of what the controller sees: (reading − reading at rest) / scale.

    Attributes:
        acceleration_scale_g: scale of channels in g.
        strain_scale: scale of dimensionless channels (strain, bend).
    """

    acceleration_scale_g: float
    strain_scale: float

    def __post_init__(self) -> None:
        for name in ("acceleration_scale_g", "strain_scale"):
            value = getattr(self, name)
            if not (isinstance(value, int | float) and np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")

    @classmethod
    def of(cls, parameters: ExplorationParameters) -> SensorScaling:
        """The scaling `parameters` ask for."""
        return cls(parameters.acceleration_scale_g, parameters.strain_scale)

    def scales(self, channels: tuple[Channel, ...]) -> np.ndarray:
        """The scale of each channel, by its unit."""
        by_unit = {"g": self.acceleration_scale_g}
        return np.array([by_unit.get(unit, self.strain_scale) for _, unit, _, _ in channels])


def initial_controller_matrix(
    n_sensors: int,
    n_motors: int,
    feedback: float,
    rotation: float = 0.0,
    *,
    start: Literal["neutral", "seeded_wave"],
) -> np.ndarray:
    """(n_motors, n_sensors) initial C of TiPI for `start`.

    "neutral": TiPI's own default wiring, `feedback` times the identity: sensor i drives
    motor i. Both bodies list the accelerometer's x, y, z first, so on the inchworm the three
    cells start driven by the three accelerometer axes and their strains start unconnected.

    "seeded_wave" (a hand-made control): each cell's strain to its own motor with `feedback`,
    to the next cell's motor with `rotation` and to the previous one's with −`rotation`; the
    accelerometer starts unconnected. Both bodies list one strain (bend) per cell last, in
    motor order. The ring is antisymmetric, so the strain block I + r·R has eigenvalues
    1 ± i·√3·r: the loop itself turns a cell's swelling into its neighbour's, a travelling wave
    of period 6 at r = 1, before TiPI has learnt anything.
    """
    if start == "neutral":
        return feedback * np.eye(n_motors, n_sensors)
    if n_sensors < n_motors:
        raise ValueError(f"need a strain channel per motor: {n_sensors} sensors, {n_motors} motors")
    ring = np.roll(np.eye(n_motors), 1, axis=0) - np.roll(np.eye(n_motors), -1, axis=0)
    matrix = np.zeros((n_motors, n_sensors))
    matrix[:, n_sensors - n_motors :] = feedback * np.eye(n_motors) + rotation * ring
    return matrix


CALIBRATION_STREAM = 0xCA1
"""Second word of the calibration commands' seed ([seed, CALIBRATION_STREAM]), so that they
are drawn apart from the controller's noise of the same seed."""

MIN_SENSOR_SCALE = 1e-6
"""Smallest calibrated scale: a channel that does not move in the calibration keeps it, so
its (zero) deviation stays finite."""


def calibrate_scales(body: Body, seed: int | None, steps: int) -> np.ndarray:
    """Each sensor channel's rms deviation from rest over `steps` control steps of uniform
    random commands in [−1, 1] (seeded by `seed`), from a reset body.

    The calibration rule of `ExplorationParameters.sensor_scaling`; the body is left where the
    calibration ended (reset it before the run).
    """
    rest, _ = body.reset(seed)
    rng = np.random.default_rng(None if seed is None else [seed, CALIBRATION_STREAM])
    squares = np.zeros(len(body.sensor_channels))
    for _ in range(steps):
        sensors, _ = body.step(rng.uniform(-1.0, 1.0, len(body.motor_channels)))
        squares += (sensors - rest) ** 2
    return np.maximum(np.sqrt(squares / steps), MIN_SENSOR_SCALE)


def scaled_sensors(sensors: np.ndarray, rest: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """What a controller sees of a physical sensor vector: (sensors − reading at rest) / scale."""
    return (sensors - rest) / scale


@dataclass(frozen=True)
class StepRecord:
    """What one control step did (physical units).

    Attributes:
        step: 1-based step number.
        time_s: body time at the end of the step (s).
        motors: the motor vector sent during the step.
        sensors: the body's sensor vector at the end of the step.
        controller_input: the scaled sensor vector the controller saw before choosing `motors`.
        stats: the controller's statistics of this step (TiPI estimate, errors, norms).
        com_position_m: centre of mass at the end of the step (m), NaN where unknown (rig).
        info: the body's info dict of the step (samples, voxel positions, ...).
        poses: the voxel pose frames taken during the step (its last frame is the end state),
            None for a body that records none (the rig).
    """

    step: int
    time_s: float
    motors: np.ndarray
    sensors: np.ndarray
    controller_input: np.ndarray
    stats: dict[str, float]
    com_position_m: np.ndarray
    info: dict[str, Any]
    poses: PoseFrames | None = None


class Exploration:
    """A body driven by a controller, one control step at a time.

    Args:
        body: the body (simulated or the rig).
        controller: the controller, sized for the body's channels.
        scaling: what the controller sees of the sensors.
        updaters: each part's updater (`exploration.builder`), called by `apply`.
        parameters: the parameters the parts were built with (`apply` replaces them).
    """

    def __init__(
        self,
        body: Body,
        controller: Controller,
        scaling: SensorScaling | None = None,
        updaters: Sequence[Callable[[ExplorationParameters], None]] = (),
        parameters: ExplorationParameters | None = None,
    ) -> None:
        if controller.n_sensors != len(body.sensor_channels):
            raise ValueError(
                f"controller expects {controller.n_sensors} sensors, "
                f"the body has {len(body.sensor_channels)}"
            )
        if controller.n_motors != len(body.motor_channels):
            raise ValueError(
                f"controller drives {controller.n_motors} motors, "
                f"the body has {len(body.motor_channels)}"
            )
        self.body = body
        self.controller = controller
        self.parameters = parameters or ExplorationParameters()
        self.scaling = scaling or SensorScaling.of(self.parameters)
        self._updaters = tuple(updaters)
        self.steps_done = 0
        self.sensors = np.zeros(len(body.sensor_channels))
        self.rest_sensors = np.zeros(len(body.sensor_channels))
        self.sensor_scale = self._fixed_scales()
        self.start_info: dict[str, Any] = {}
        self.rest_poses: PoseFrames | None = None
        """The pose at rest after the last `reset` (one frame of step 0), None for a body
        that records none."""

    def apply(self, parameters: ExplorationParameters) -> None:
        """Make body, scaling and controller follow `parameters` from the next step on."""
        for update in self._updaters:
            update(parameters)
        self.scaling = SensorScaling.of(parameters)
        self.parameters = parameters
        if parameters.sensor_scaling == "fixed":
            self.sensor_scale = self._fixed_scales()

    def _fixed_scales(self) -> np.ndarray:
        return self.scaling.scales(self.body.sensor_channels)

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Reset body and controller; the body's first reading becomes the rest reference.

        With calibrated sensor scaling the body first makes its calibration phase
        (`calibrate_scales`, seeded by `seed`, so a seed gives the same scales every time) and
        is reset again, so the run itself starts from rest.
        """
        if self.parameters.sensor_scaling == "calibrated":
            self.sensor_scale = calibrate_scales(self.body, seed, self.parameters.calibration_steps)
        else:
            self.sensor_scale = self._fixed_scales()
        self.sensors, self.start_info = self.body.reset(seed)
        self.rest_poses = pose_frames_of(self.start_info, 0)
        self.rest_sensors = self.sensors.copy()
        self.controller.reset()
        self.steps_done = 0
        return self.sensors

    def scaled(self, sensors: np.ndarray) -> np.ndarray:
        """What the controller sees for a physical sensor vector."""
        return scaled_sensors(sensors, self.rest_sensors, self.sensor_scale)

    def replay_step(self, motors: np.ndarray) -> np.ndarray:
        """Move the body with a recorded motor vector, the controller left out.

        Replaying a run's recorded motors after `reset` with the same seed brings a
        deterministic body back to where the run left it (how a session resumes after a
        restart); load the controller's saved state separately.
        """
        self.sensors, _ = self.body.step(np.asarray(motors, dtype=np.float64))
        self.steps_done += 1
        return self.sensors

    def step(self) -> StepRecord:
        """One control step: the controller chooses, the body moves, the result is returned."""
        seen = self.scaled(self.sensors)
        motors = np.clip(self.controller.step(seen), -1.0, 1.0)
        sensors, info = self.body.step(motors)
        self.sensors = sensors
        self.steps_done += 1
        com = np.asarray(info.get("com_position_m", np.full(3, np.nan)), dtype=np.float64)
        return StepRecord(
            step=self.steps_done,
            time_s=float(info.get("time_s", np.nan)),
            motors=motors,
            sensors=sensors,
            controller_input=seen,
            stats=dict(self.controller.stats),
            com_position_m=com,
            info=info,
            poses=pose_frames_of(info, self.steps_done),
        )
