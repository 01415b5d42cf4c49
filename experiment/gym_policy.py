"""TiPI as a policy of a Gymnasium environment, seeing what it sees in an exploration.

    env = gymnasium.make("experiment.gym_env:voxplore/Inchworm-v0")
    tipi = TipiPolicy(env, seed=1)          # builds TiPI, runs the sensor calibration phase
    obs, info = env.reset(seed=1)
    tipi.start(obs)                         # the rest reference of the scaled sensors
    obs, reward, terminated, truncated, info = env.step(tipi(obs))

The controller is the exploration's (`exploration.builder.make_controller`: TiPI behind its
coloured sensor noise, the start and learning rates of `ExplorationParameters`), and it sees the
observations exactly as the exploration loop scales the body's sensors
(`exploration.loop.scaled_sensors`): shifted by the reading at rest and divided by the
calibrated scales (`calibrate_scales`, run through the environment with the same seeded random
commands) or the fixed ones (`SensorScaling`). So a policy and an exploration of the same seed
and parameters send the same motor commands, bit for bit (`tests/experiment/test_gym_env.py`).
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np

from experiment.gym_env import VoxelRobotEnv
from exploration.body import Channel
from exploration.builder import make_controller
from exploration.loop import SensorScaling, calibrate_scales, scaled_sensors
from exploration.parameters import ExplorationParameters


class EnvBody:
    """A Gymnasium environment of this package seen through the body contract (its
    observations as sensors; rewards and episode ends are not a body's business)."""

    def __init__(self, env: gymnasium.Env) -> None:
        robot = env.unwrapped
        if not isinstance(robot, VoxelRobotEnv):
            raise TypeError(f"expected a voxplore environment, got {robot!r}")
        self.env = env
        self.sensor_channels: tuple[Channel, ...] = robot.body.sensor_channels
        self.motor_channels: tuple[Channel, ...] = robot.body.motor_channels

    def reset(self, seed: int | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """The environment reset with `seed`."""
        return self.env.reset(seed=seed)

    def step(self, motors: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """One environment step."""
        observation, _, _, _, info = self.env.step(motors)
        return observation, info

    def close(self) -> None:
        """Close the environment."""
        self.env.close()


class TipiPolicy:
    """The TiPI controller of an exploration as a policy: observation → action.

    Args:
        env: a voxplore environment (wrapped or not).
        seed: the controller's noise seed and the calibration's, as in an exploration.
        parameters: TiPI's settings, the start and the sensor scaling; default the
            environment's (`ExplorationParameters` defaults for everything but the body).

    With calibrated scaling (the default) the constructor runs the calibration phase through
    `env` (`calibration_steps` random steps); reset the environment afterwards.
    """

    def __init__(
        self,
        env: gymnasium.Env,
        seed: int,
        parameters: ExplorationParameters | None = None,
    ) -> None:
        body = EnvBody(env)
        self.parameters = parameters or body.env.unwrapped.parameters  # type: ignore[attr-defined]
        n_sensors, n_motors = len(body.sensor_channels), len(body.motor_channels)
        self.controller, _ = make_controller("tipi", n_sensors, n_motors, self.parameters, seed)
        if self.parameters.sensor_scaling == "calibrated":
            steps = self.parameters.calibration_steps
            self.sensor_scale = calibrate_scales(body, seed, steps)
        else:
            self.sensor_scale = SensorScaling.of(self.parameters).scales(body.sensor_channels)
        self.rest_sensors = np.zeros(n_sensors)

    def start(self, observation: np.ndarray) -> None:
        """Begin an episode: `observation` (the reset's) is the rest reference; TiPI restarts."""
        self.rest_sensors = np.array(observation, dtype=np.float64)
        self.controller.reset()

    def __call__(self, observation: np.ndarray) -> np.ndarray:
        """The motor commands for `observation`; TiPI learns from it."""
        observed = np.asarray(observation, dtype=np.float64)
        seen = scaled_sensors(observed, self.rest_sensors, self.sensor_scale)
        return np.clip(self.controller.step(seen), -1.0, 1.0)
