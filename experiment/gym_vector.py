"""N simulated robots as one Gymnasium vector environment, stepped by one batch call.

    import gymnasium
    import experiment.gym_env   # registers the ids, with this class as their vector entry point
    envs = gymnasium.make_vec("voxplore/Inchworm-v0", num_envs=64)
    obs, info = envs.reset(seed=1)                      # env i seeded 1 + i
    obs, rewards, terminated, truncated, info = envs.step(envs.action_space.sample())

`VoxelRobotVectorEnv` holds `num_envs` `experiment.gym_env.VoxelRobotEnv`s (same robot, same
settings) and steps all their bodies with one `sim.body_batch.BodyBatch` call, on all numba
threads (`parallel=True`, one body per task): the observations, rewards, terminations,
truncations and infos are those of `gymnasium.vector.SyncVectorEnv` over the same single envs
(`gymnasium.make(id, max_episode_steps=...)`), bit for bit, on the same seeds and actions
(tests/experiment/test_gym_vector.py). Autoreset is Gymnasium's default, next-step: the step
after an env ended resets it (reward 0) instead of stepping it; resets run one env at a time
(each settles its body 1 s alone). Truncation is `max_episode_steps` (the registered 200).

A body that diverges raises `sim.batch.BatchDiverged` naming its env index, as the single env
raises `SimulationDiverged`; the other envs have completed their step.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from experiment.gym_env import MAX_EPISODE_STEPS, RobotSpec, VoxelRobotEnv, resolve_robot
from exploration.errors import BadParameters
from sim.body_batch import BodyBatch


class VoxelRobotVectorEnv(VectorEnv[np.ndarray, np.ndarray, np.ndarray]):
    """`num_envs` copies of one `VoxelRobotEnv`, stepped together (see the module docstring).

    Args:
        num_envs: number of robots, at least 1.
        robot, robot_file: the robot, as `VoxelRobotEnv` takes it.
        max_episode_steps: steps after which an episode is truncated (None: never).
        parallel: step the bodies on all numba threads (False: one thread).
        **env_settings: the other settings of `VoxelRobotEnv` (control_interval_s,
            actuation_amplitude, sensor_reduction, initial_jitter_m, direction, render_mode,
            render_size_px), the same for every env.
    """

    def __init__(
        self,
        num_envs: int,
        robot: RobotSpec | None = None,
        *,
        robot_file: str | None = None,
        max_episode_steps: int | None = MAX_EPISODE_STEPS,
        parallel: bool = True,
        **env_settings: Any,
    ) -> None:
        if not (isinstance(num_envs, int) and num_envs >= 1):
            raise BadParameters(f"num_envs must be a whole number >= 1, got {num_envs!r}")
        if max_episode_steps is not None and not (
            isinstance(max_episode_steps, int) and max_episode_steps >= 1
        ):
            raise BadParameters(
                f"max_episode_steps must be None or a whole number >= 1, got {max_episode_steps!r}"
            )
        description = resolve_robot(robot, robot_file)
        self.envs = [VoxelRobotEnv(description, **env_settings) for _ in range(num_envs)]
        first = self.envs[0]
        self.num_envs = num_envs
        self.max_episode_steps = max_episode_steps
        self.metadata = {**first.metadata, "autoreset_mode": AutoresetMode.NEXT_STEP}
        self.render_mode = first.render_mode
        self.single_observation_space = first.observation_space
        self.single_action_space = first.action_space
        self.observation_space = batch_space(first.observation_space, num_envs)
        self.action_space = batch_space(first.action_space, num_envs)
        self._bodies = BodyBatch([env.body for env in self.envs], parallel=parallel)
        self._elapsed_steps = np.zeros(num_envs, dtype=np.int64)
        self._autoreset = np.zeros(num_envs, dtype=np.bool_)

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """Reset every env (`seed`: None, an int s giving env i the seed s + i, or one seed
        per env), as `SyncVectorEnv.reset` does; `options` go to every env."""
        super().reset(seed=seed if isinstance(seed, int) else None)
        if seed is None:
            seeds: list[int | None] = [None] * self.num_envs
        elif isinstance(seed, int):
            seeds = [seed + i for i in range(self.num_envs)]
        else:
            seeds = list(seed)
        if len(seeds) != self.num_envs:
            raise BadParameters(
                f"reset needs one seed per env ({self.num_envs}), got {len(seeds)}", "seed"
            )
        observations = []
        infos: dict[str, Any] = {}
        for i, (env, env_seed) in enumerate(zip(self.envs, seeds, strict=True)):
            observation, info = env.reset(seed=env_seed, options=options)
            observations.append(observation)
            infos = self._add_info(infos, info, i)
        self._elapsed_steps[:] = 0
        self._autoreset[:] = False
        return np.stack(observations), infos

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """One control step of every env with its row of `actions` (num_envs, cells), clipped
        to [−1, 1]; an env that ended at the previous step is reset instead."""
        rows = np.asarray(actions, dtype=np.float64)
        shape = self.action_space.shape
        if rows.shape != shape:
            raise BadParameters(f"actions must have shape {shape}, got {rows.shape}", "actions")
        stepping = [i for i in range(self.num_envs) if not self._autoreset[i]]
        results: dict[int, tuple[np.ndarray, float, bool, bool, dict[str, Any]]] = {}
        for i in range(self.num_envs):
            if self._autoreset[i]:
                observation, info = self.envs[i].reset()
                self._elapsed_steps[i] = 0
                results[i] = (observation, 0.0, False, False, info)
        if stepping:
            motors = [self.envs[i].clipped_motors(rows[i]) for i in stepping]
            which = None if len(stepping) == self.num_envs else stepping
            stepped = self._bodies.step(motors, which)
            for i, (sensors, body_info) in zip(stepping, stepped, strict=True):
                observation, reward, terminated, info = self.envs[i].finish_step(sensors, body_info)
                self._elapsed_steps[i] += 1
                truncated = (
                    self.max_episode_steps is not None
                    and self._elapsed_steps[i] >= self.max_episode_steps
                )
                results[i] = (observation, reward, terminated, truncated, info)
        infos: dict[str, Any] = {}
        for i in range(self.num_envs):
            infos = self._add_info(infos, results[i][4], i)
        terminations = np.array([results[i][2] for i in range(self.num_envs)], dtype=np.bool_)
        truncations = np.array([results[i][3] for i in range(self.num_envs)], dtype=np.bool_)
        self._autoreset = terminations | truncations
        return (
            np.stack([results[i][0] for i in range(self.num_envs)]),
            np.array([results[i][1] for i in range(self.num_envs)], dtype=np.float64),
            terminations,
            truncations,
            infos,
        )

    def render(self) -> tuple[np.ndarray, ...] | None:
        """Each env's image (`render_mode="rgb_array"`), or None."""
        if self.render_mode != "rgb_array":
            return None
        images = [env.render() for env in self.envs]
        return tuple(image for image in images if image is not None)

    def close_extras(self, **kwargs: Any) -> None:
        """Release the bodies."""
        for env in self.envs:
            env.close()
