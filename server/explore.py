"""One recorded TiPI exploration on the simulator: settings in, `RunRecord` out.

What `voxplore explore` and `voxplore reproduce` run::

    settings = ExploreSettings(robot="inchworm", steps=200, seed=1)
    record = run_exploration(settings, progress=print_progress)

The defaults are the settings chosen for the paper's experiment in 200 slow (2 s) steps; see
`docs/reproduce.md` for why they differ from the lpzrobots defaults (eps_c 0.1, eps_a 0.05).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields, replace
from typing import Any

import numpy as np

from controller.noise import ColouredUniformNoise, NoiseParams, NoisyController
from controller.tipi import TipiController, TipiParams
from server.exploration import (
    Exploration,
    SensorScaling,
    StepRecord,
    initial_controller_matrix,
)
from server.runs import RunRecord
from sim.body import BodyParams, SimBody
from sim.robots import ROBOT_NAMES

Progress = Callable[[StepRecord, int, np.ndarray], None]
"""Called after each step with the step's record, the number of steps asked for and the centre
of mass at reset (m)."""


@dataclass(frozen=True)
class ExploreSettings:
    """Everything that defines one exploration (all JSON-able).

    Attributes:
        robot: built-in robot name.
        steps: control steps to run.
        seed: seed of the sensor noise and of the body's initial jitter.
        control_interval_s: body time per control step (s).
        actuation_amplitude: cell rest-size change at |motor| = 1.
        eps_c: TiPI controller learning rate (effective step eps_c / 100 at tau = 2).
        eps_a: TiPI forward-model learning rate.
        sense: TiPI factor on the anti-Hebbian term.
        damping: TiPI cubic pull of C to 1.2·I.
        noise: strength of the coloured uniform noise on the scaled sensors.
        noise_tau: colour of that noise (1 = white).
        acceleration_scale_g: what 1 unit of controller input is in g.
        strain_scale: what 1 unit of controller input is in strain.
        initial_jitter_m: s.d. of the seeded voxel displacement at reset (m).
        initial_feedback: initial C: each cell's own strain to its motor with this gain, the
            accelerometer unconnected (TiPI's default C0 = I would wire accelerometer x, y, z
            to the three cells instead; see `initial_controller_matrix`).
        initial_rotation: initial C also couples the cells in a ring: cell i's strain excites
            the next cell's motor and inhibits the previous one's with this gain. 0 leaves TiPI
            in the bistable holds of the identity start; about 1 starts it on a travelling
            wave that it keeps and reshapes (docs/reproduce.md).
    """

    robot: str = "inchworm"
    steps: int = 200
    seed: int = 1
    control_interval_s: float = 2.0
    actuation_amplitude: float = 0.2
    eps_c: float = 10.0
    eps_a: float = 0.2
    sense: float = 1.0
    damping: float = 0.0
    noise: float = 0.1
    noise_tau: float = 0.1
    acceleration_scale_g: float = 0.05
    strain_scale: float = 0.15
    initial_jitter_m: float = 0.0
    initial_feedback: float = 1.0
    initial_rotation: float = 1.0

    def __post_init__(self) -> None:
        if self.robot not in ROBOT_NAMES:
            raise ValueError(
                f"unknown robot {self.robot!r}; the built-in robots are {', '.join(ROBOT_NAMES)}"
            )
        if not (isinstance(self.steps, int) and self.steps > 0):
            raise ValueError(f"steps must be a positive integer, got {self.steps!r}")
        for item in fields(self):
            value = getattr(self, item.name)
            if isinstance(value, float) and not np.isfinite(value):
                raise ValueError(f"{item.name} must be finite, got {value!r}")
        # Build every part once so a bad value is refused before anything runs.
        self.body_params()
        self.tipi_params()
        self.noise_params()
        self.scaling()

    def replace(self, **changes: Any) -> ExploreSettings:
        """A validated copy with some settings changed."""
        return replace(self, **changes)

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain values (what `params.json` holds)."""
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ExploreSettings:
        """Settings from `as_dict` output; unknown keys are ignored."""
        known = {item.name for item in fields(cls)}
        return cls(**{name: value for name, value in values.items() if name in known})

    def body_params(self) -> BodyParams:
        """The simulated body's settings."""
        return BodyParams(
            control_interval_s=self.control_interval_s,
            actuation_amplitude=self.actuation_amplitude,
            initial_jitter_m=self.initial_jitter_m,
        )

    def tipi_params(self) -> TipiParams:
        """The TiPI controller's learning parameters."""
        return TipiParams(
            eps_c=self.eps_c, eps_a=self.eps_a, sense=self.sense, damping=self.damping
        )

    def noise_params(self) -> NoiseParams:
        """The sensor noise in front of the controller."""
        return NoiseParams(strength=self.noise, tau=self.noise_tau)

    def scaling(self) -> SensorScaling:
        """How physical sensor values become controller input."""
        return SensorScaling(
            acceleration_scale_g=self.acceleration_scale_g, strain_scale=self.strain_scale
        )


def build_exploration(settings: ExploreSettings) -> Exploration:
    """A simulated body and a noisy TiPI controller wired together (not yet reset)."""
    body = SimBody(settings.robot, settings.body_params())
    n_sensors, n_motors = len(body.sensor_channels), len(body.motor_channels)
    initial = initial_controller_matrix(
        n_sensors, n_motors, settings.initial_feedback, settings.initial_rotation
    )
    tipi = TipiController(n_sensors, n_motors, settings.tipi_params(), initial_C=initial)
    noise = ColouredUniformNoise(n_sensors, settings.noise_params(), seed=settings.seed)
    return Exploration(body, NoisyController(tipi, noise), settings.scaling())


def reset_exploration(exploration: Exploration, settings: ExploreSettings) -> None:
    """Reset body, noise and controller (to its initial C)."""
    exploration.reset(seed=settings.seed)


def run_exploration(settings: ExploreSettings, progress: Progress | None = None) -> RunRecord:
    """Run one exploration from rest and return everything it recorded."""
    exploration = build_exploration(settings)
    started = time.perf_counter()
    reset_exploration(exploration, settings)
    start_com = np.asarray(exploration.start_info["com_position_m"], dtype=np.float64)
    records = []
    try:
        for _ in range(settings.steps):
            record = exploration.step()
            records.append(record)
            if progress is not None:
                progress(record, settings.steps, start_com)
    finally:
        exploration.body.close()
    params = settings.as_dict() | {
        "wall_time_s": time.perf_counter() - started,
        "sensor_channels": [name for name, *_ in exploration.body.sensor_channels],
        "motor_channels": [name for name, *_ in exploration.body.motor_channels],
    }
    stat_names = sorted(records[0].stats)
    return RunRecord(
        params=params,
        step=np.array([r.step for r in records], dtype=np.int64),
        time_s=np.array([r.time_s for r in records]),
        motors=np.array([r.motors for r in records]),
        sensors=np.array([r.sensors for r in records]),
        controller_input=np.array([r.controller_input for r in records]),
        com_position_m=np.array([r.com_position_m for r in records]),
        stats={name: np.array([r.stats[name] for r in records]) for name in stat_names},
        start_com_position_m=start_com,
    )
