"""The batched vector env: what Gymnasium's `SyncVectorEnv` over the single envs gives (the
oracle: the single env, itself checked by Gymnasium's checker), bit for bit, through
truncations, terminations and autoresets; `make_vec` builds it; bad input is refused."""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import data_equivalence
from gymnasium.wrappers.vector import RecordEpisodeStatistics

import experiment.gym_env  # noqa: F401 (registers the ids)
from experiment.gym_vector import VoxelRobotVectorEnv
from exploration.errors import BadParameters
from sim.batch import BatchDiverged
from tests.experiment.test_gym_env import FAST, toppling_robot


def sync_env(env_id: str, num_envs: int, max_episode_steps: int, **settings: Any):
    """The oracle: Gymnasium's own vector env over `gymnasium.make` single envs."""

    def make() -> gymnasium.Env:
        return gymnasium.make(env_id, max_episode_steps=max_episode_steps, **settings)

    return gymnasium.vector.SyncVectorEnv([make] * num_envs)


def assert_same_runs(batched, oracle, seed, actions) -> list[tuple]:
    """Reset both with `seed` and step both with each row of `actions`; every output equal
    (bits for the arrays). Returns the batched env's step results."""
    mine, theirs = batched.reset(seed=seed), oracle.reset(seed=seed)
    assert mine[0].tobytes() == theirs[0].tobytes()
    assert data_equivalence(mine[1], theirs[1])
    steps = []
    for row in actions:
        mine, theirs = batched.step(row), oracle.step(row)
        for got, want in zip(mine[:4], theirs[:4], strict=True):
            assert got.dtype == want.dtype and got.tobytes() == want.tobytes()
        assert data_equivalence(mine[4], theirs[4])
        assert batched.observation_space.contains(mine[0])
        steps.append(mine)
    return steps


@pytest.mark.parametrize("parallel", [False, True])
def test_steps_truncations_and_autoresets_are_the_sync_vector_envs(parallel: bool) -> None:
    settings = FAST | {"initial_jitter_m": 1e-4}  # seeds move the voxels at reset
    batched = VoxelRobotVectorEnv(3, "inchworm", max_episode_steps=2, parallel=parallel, **settings)
    oracle = sync_env("voxplore/Inchworm-v0", 3, 2, **settings)
    batched.action_space.seed(4)
    actions = [batched.action_space.sample() * 1.5 for _ in range(5)]  # some beyond ±1: clipped
    try:
        steps = assert_same_runs(batched, oracle, 11, actions)
    finally:
        batched.close()
        oracle.close()
    truncated = [step[3].tolist() for step in steps]
    assert truncated == [[False] * 3, [True] * 3, [False] * 3, [False] * 3, [True] * 3]
    rewards = [step[1] for step in steps]
    assert np.all(rewards[2] == 0.0)  # the autoreset step
    assert np.all(rewards[0] != 0.0) and len({float(r) for r in rewards[0]}) == 3


def test_a_falling_robot_terminates_and_is_reset_as_the_sync_vector_env_does() -> None:
    robot = toppling_robot()
    batched = VoxelRobotVectorEnv(2, robot, max_episode_steps=200, **FAST)
    oracle = sync_env("voxplore/VoxelRobot-v0", 2, 200, robot=robot, **FAST)
    actions = [np.full((2, 1), value) for value in (0.0, 0.5, -0.5, 1.0, 0.0)]
    try:
        steps = assert_same_runs(batched, oracle, [3, 5], actions)
    finally:
        batched.close()
        oracle.close()
    # The fall rule needs 3 tilted steps; the 4th step resets, the 5th steps again.
    assert [step[2].tolist() for step in steps] == [[False] * 2] * 2 + [[True] * 2] + [
        [False] * 2
    ] * 2
    assert steps[2][4]["fell_over_step"].tolist() == [1, 1]


def test_make_vec_builds_the_batched_env_which_gymnasiums_wrappers_accept() -> None:
    envs = gymnasium.make_vec("voxplore/Inchworm-v0", num_envs=2, **FAST)
    assert isinstance(envs.unwrapped, VoxelRobotVectorEnv)
    assert envs.unwrapped.max_episode_steps == 200  # the registered limit
    assert envs.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    assert envs.single_action_space.shape == (3,)
    assert envs.action_space.shape == (2, 3)
    recorded = RecordEpisodeStatistics(envs)
    try:
        observations, _ = recorded.reset(seed=0)
        assert recorded.observation_space.contains(observations)
        observations, rewards, *_ = recorded.step(np.zeros((2, 3)))
        assert observations.shape == (2, 6) and rewards.shape == (2,)
    finally:
        recorded.close()


def test_a_diverging_body_is_named_by_its_env_index() -> None:
    envs = VoxelRobotVectorEnv(3, "inchworm", **FAST)
    try:
        envs.reset(seed=0)
        live = envs.envs[1].body.plan_step(np.zeros(3)).state  # the body's own state
        live.voxel_linear_momentum[4, 2] = np.nan
        with pytest.raises(BatchDiverged) as caught:
            envs.step(np.zeros((3, 3)))
        assert set(caught.value.bodies) == {1}
        assert "body 1" in str(caught.value)
        # The healthy envs completed their step: the clock is the reset's 1 s of settling and
        # the step's 0.2 s, each run as the whole number of time steps nearest to it.
        for index in (0, 2):
            body = envs.envs[index].body
            dt = body.model.dt_s
            assert body.params.settle_s == 1.0 and body.params.control_interval_s == 0.2
            substeps = round(1.0 / dt) + round(0.2 / dt)
            assert body.state.time == pytest.approx(substeps * dt, rel=1e-12, abs=0.0)
            assert abs(body.state.time - 1.2) <= dt  # half a step off at most, per interval
    finally:
        envs.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"num_envs": 0}, "num_envs"),
        ({"num_envs": 2, "max_episode_steps": 0}, "max_episode_steps"),
        ({"num_envs": 2, "control_interval_s": -1.0}, "control_interval_s"),
    ],
)
def test_bad_settings_are_refused_with_a_message(kwargs: dict, message: str) -> None:
    with pytest.raises(BadParameters, match=message):
        VoxelRobotVectorEnv(robot="inchworm", **kwargs)


def test_bad_actions_and_seeds_are_refused_with_a_message() -> None:
    envs = VoxelRobotVectorEnv(2, "inchworm", **FAST)
    try:
        with pytest.raises(BadParameters, match="one seed per env"):
            envs.reset(seed=[1, 2, 3])
        envs.reset(seed=0)
        with pytest.raises(BadParameters, match=r"actions must have shape \(2, 3\)"):
            envs.step(np.zeros((3, 3)))
    finally:
        envs.close()


def test_rgb_array_renders_each_env_as_its_single_env_draws_it() -> None:
    settings = FAST | {"render_mode": "rgb_array", "render_size_px": (64, 48)}
    envs = VoxelRobotVectorEnv(2, "inchworm", **settings)
    single = gymnasium.make("voxplore/Inchworm-v0", **settings)
    try:
        envs.reset(seed=[4, 9])
        single.reset(seed=9)
        actions = np.array([[1.0, 0.0, -1.0], [-1.0, 0.5, 1.0]])
        envs.step(actions)
        single.step(actions[1])
        images = envs.render()
        assert images is not None and len(images) == 2
        assert images[1].shape == (48, 64, 3) and images[1].tobytes() == single.render().tobytes()
        assert images[0].tobytes() != images[1].tobytes()
    finally:
        envs.close()
        single.close()
