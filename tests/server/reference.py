"""Independent reference runs: the sensorimotor loop composed by hand from sim and controller,
without the service, to compare the service's records against."""

from __future__ import annotations

import numpy as np

from controller.baselines import SineController, SineParams
from controller.noise import ColouredUniformNoise, NoiseParams, NoisyController
from controller.tipi import TipiController, TipiParams
from exploration.loop import Exploration, SensorScaling, StepRecord
from sim.body import BodyParams, SimBody


def tipi_run(robot: str, seed: int, steps: int, control_interval_s: float) -> list[StepRecord]:
    """`steps` steps of TiPI with the documented default parameters (docs/api.md): eps_c 10,
    eps_a 0.2, noise 0.1 (τ 0.1), scales 0.05 g and 0.15, and the initial C that feeds each
    cell's strain to its own motor (+1) and in a ring to the next (+1) and previous (−1) one."""
    body = SimBody(robot, BodyParams(control_interval_s=control_interval_s))
    n_sensors, n_motors = len(body.sensor_channels), len(body.motor_channels)
    initial_c = np.zeros((n_motors, n_sensors))
    for cell in range(n_motors):
        strain = n_sensors - n_motors + cell
        initial_c[cell, strain] += 1.0
        initial_c[(cell + 1) % n_motors, strain] += 1.0
        initial_c[(cell - 1) % n_motors, strain] -= 1.0
    controller = NoisyController(
        TipiController(
            n_sensors, n_motors, TipiParams(eps_c=10.0, eps_a=0.2, tau=2), initial_C=initial_c
        ),
        ColouredUniformNoise(n_sensors, NoiseParams(strength=0.1, tau=0.1), seed=seed),
    )
    exploration = Exploration(body, controller, SensorScaling(0.05, 0.15))
    exploration.reset(seed)
    return [exploration.step() for _ in range(steps)]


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
