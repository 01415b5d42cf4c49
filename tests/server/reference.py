"""Independent reference runs: the sensorimotor loop composed by hand from sim and controller,
without the service, to compare the service's records against."""

from __future__ import annotations

import numpy as np

from controller.baselines import SineController, SineParams
from controller.noise import ColouredUniformNoise, NoiseParams, NoisyController
from controller.tipi import TipiController, TipiParams
from exploration.loop import Exploration, StepRecord
from exploration.parameters import ExplorationParameters
from sim.body import BodyParams, SimBody


def calibrated_scales(body: SimBody, seed: int, steps: int = 10) -> np.ndarray:
    """The documented calibration rule (`ExplorationParameters.sensor_scaling`), by hand:
    rms deviation from rest of each channel over `steps` uniform random commands in [-1, 1]
    drawn from numpy's generator seeded [seed, 0xCA1]."""
    rest, _ = body.reset(seed)
    rng = np.random.default_rng([seed, 0xCA1])
    deviations = [body.step(rng.uniform(-1, 1, 3))[0] - rest for _ in range(steps)]
    return np.sqrt(np.mean(np.square(deviations), axis=0))


def tipi_run(robot: str, seed: int, steps: int, control_interval_s: float) -> list[StepRecord]:
    """`steps` steps of TiPI with the documented default parameters (docs/api.md): eps_c 5,
    eps_a 0.2, noise 0.1 (τ 0.1), the neutral start C = I (sensor i drives motor i) and each
    channel scaled by its rms over a 10-step calibration of random commands."""
    exploration, _ = tipi_exploration(robot, seed, control_interval_s)
    return [exploration.step() for _ in range(steps)]


def tipi_exploration(
    robot: str, seed: int, control_interval_s: float
) -> tuple[Exploration, TipiController]:
    """The reset loop of `tipi_run`, and its TiPI controller (to read C, A, h, b)."""
    body = SimBody(robot, BodyParams(control_interval_s=control_interval_s))
    n_sensors, n_motors = len(body.sensor_channels), len(body.motor_channels)
    tipi = TipiController(
        n_sensors,
        n_motors,
        TipiParams(eps_c=5.0, eps_a=0.2, tau=2),
        initial_C=np.eye(n_motors, n_sensors),
    )
    controller = NoisyController(
        tipi,
        ColouredUniformNoise(n_sensors, NoiseParams(strength=0.1, tau=0.1), seed=seed),
    )
    exploration = Exploration(body, controller, parameters=ExplorationParameters())
    exploration.reset(seed)
    np.testing.assert_array_equal(exploration.sensor_scale, calibrated_scales(body, seed))
    exploration.reset(seed)
    return exploration, tipi


def sine_motors(n_motors: int, steps: int, amplitude: float, period: float, lag: float):
    """The motor commands of the sine baseline, from its formula."""
    t = np.arange(steps)[:, None]
    return amplitude * np.sin(2 * np.pi * (t / period - lag * np.arange(n_motors)[None, :]))


def sine_controller(n_sensors: int, n_motors: int) -> SineController:
    """A sine baseline with default parameters (for shape checks)."""
    return SineController(n_sensors, n_motors, SineParams())


def as_shown(stats: dict[str, float]) -> dict[str, float | None]:
    """A step's statistics as the API shows them: a value not yet estimated (NaN) is null."""
    return {name: value if np.isfinite(value) else None for name, value in stats.items()}
