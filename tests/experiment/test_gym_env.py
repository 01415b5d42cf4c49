"""The Gymnasium environments: Gymnasium's own checker passes, ids resolve in a fresh process,
seeds give bit-identical episodes, a vector env over processes steps as the single envs do, the
reward is the travel along the stated direction, a fall terminates, TimeLimit truncates, TiPI
through the env is the exploration's TiPI, and bad settings are refused with a message."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import experiment.gym_env  # noqa: F401 (registers the ids)
from experiment.gym_env import VoxelRobotEnv
from experiment.gym_policy import TipiPolicy
from exploration.builder import simulated_exploration
from exploration.errors import BadParameters, BadRobotFile, UnknownRobot
from exploration.parameters import ExplorationParameters
from sim.description import PASSIVE, RobotDescription
from sim.errors import SimInputError
from sim.morphology import inchworm_body
from sim.robots import load_robot, robot_file
from sim.robots.designs import ACTIVE_ID, MATERIALS, PASSIVE_ID, VOXEL_SIZE_M

FAST = {"control_interval_s": 0.2}
"""A short control interval: the tests need steps, not long ones."""


def toppling_robot() -> RobotDescription:
    """A 7-voxel post carrying a 2×2 active block on its top, beside it along +x: the centre of
    mass is 6/11 voxel along +x from the post's axis, beyond its base's half width (1/2 voxel),
    so it topples as soon as gravity acts (in the reset's settling) and lies with its up axis
    about 74° from vertical (the post at atan(2/7) ≈ 16° from the floor) from step 1 on."""
    grid = np.zeros((3, 1, 7), dtype=np.int64)
    grid[0, 0, :] = PASSIVE_ID
    grid[1:3, 0, 5:7] = ACTIVE_ID
    cells = np.where(grid == ACTIVE_ID, 0, PASSIVE)
    return RobotDescription(
        name="topple",
        voxel_size_m=VOXEL_SIZE_M,
        materials=MATERIALS,
        material_grid=grid,
        cell_grid=cells,
        cell_names=("block",),
    )


@pytest.mark.parametrize(
    "env_id", ["voxplore/Inchworm-v0", "voxplore/Legged-v0", "voxplore/NonBioInspired-v0"]
)
def test_each_environment_passes_gymnasiums_checker(env_id: str) -> None:
    env = gymnasium.make(env_id, **FAST)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the checker's warnings too
        check_env(env.unwrapped)
    body = env.unwrapped.body  # type: ignore[attr-defined]
    assert env.observation_space.shape == (3 + body.n_motors,)
    assert env.action_space.shape == (body.n_motors,)
    assert env.spec is not None and env.spec.max_episode_steps == 200
    env.close()


def test_an_id_resolves_in_a_fresh_process_by_its_module() -> None:
    code = (
        "import gymnasium\n"
        "env = gymnasium.make('experiment.gym_env:voxplore/Legged-v0', control_interval_s=0.2)\n"
        "obs, info = env.reset(seed=1)\n"
        "print(env.unwrapped.description.name, obs.shape, env.spec.max_episode_steps)\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=300, check=False
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["legged", "(7,)", "200"]


def episode(env: gymnasium.Env, seed: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Observations and rewards of `steps` seeded random actions from `reset(seed)`."""
    observation, _ = env.reset(seed=seed)
    env.action_space.seed(seed)
    observations, rewards = [observation], []
    for _ in range(steps):
        observation, reward, _, _, _ = env.step(env.action_space.sample())
        observations.append(observation)
        rewards.append(reward)
    return np.array(observations), np.array(rewards)


def test_the_same_seed_gives_a_bit_identical_episode_and_another_seed_another() -> None:
    settings = FAST | {"initial_jitter_m": 1e-4}  # the seed moves every voxel at reset
    first = episode(gymnasium.make("voxplore/Inchworm-v0", **settings), seed=7, steps=4)
    again = episode(gymnasium.make("voxplore/Inchworm-v0", **settings), seed=7, steps=4)
    other = episode(gymnasium.make("voxplore/Inchworm-v0", **settings), seed=8, steps=4)
    for mine, same in zip(first, again, strict=True):
        np.testing.assert_array_equal(mine, same)
    assert not np.array_equal(first[0], other[0])


def test_a_vector_env_over_processes_steps_as_the_single_envs_do() -> None:
    def make() -> gymnasium.Env:
        import experiment.gym_env as registers  # (in the worker process)

        del registers
        return gymnasium.make("voxplore/Inchworm-v0", max_episode_steps=2, **FAST)

    actions = np.array([[[1.0, -1.0, 0.5], [0.0, 0.3, -0.7]], [[-1.0, 1.0, 0.0], [0.2, 0.2, 0.2]]])
    vector = gymnasium.vector.AsyncVectorEnv([make, make])
    try:
        observations, _ = vector.reset(seed=[1, 2])
        rows = [observations]
        for step_actions in actions:
            observations, _, _, truncated, _ = vector.step(step_actions)
            rows.append(observations)
        assert list(truncated) == [True, True]  # the TimeLimit of 2 steps, in each worker
    finally:
        vector.close()
    for index, seed in enumerate((1, 2)):
        single = make()
        expected = [single.reset(seed=seed)[0]]
        expected += [single.step(step_actions[index])[0] for step_actions in actions]
        np.testing.assert_array_equal(np.array(rows)[:, index], np.array(expected))


def test_rewards_are_the_travel_along_the_direction_and_sum_to_the_net_travel() -> None:
    forward = gymnasium.make("voxplore/Inchworm-v0", **FAST)
    sideways = gymnasium.make("voxplore/Inchworm-v0", direction=(0.0, -2.0), **FAST)
    start = forward.reset(seed=1)[1]["com_position_m"]
    sideways.reset(seed=1)
    wave = [np.array([1.0, -1.0, 0.0]), np.array([-1.0, 1.0, 1.0]), np.array([0.0, -1.0, 1.0])]
    total = side_total = 0.0
    for motors in wave:
        _, reward, _, _, info = forward.step(motors)
        _, side_reward, _, _, side_info = sideways.step(motors)
        total += reward
        side_total += side_reward
        moved = side_info["com_position_m"] - info["com_position_m"]
        np.testing.assert_array_equal(moved, 0.0)  # the same physics under both rewards
    end = info["com_position_m"]
    assert total == pytest.approx(end[0] - start[0], abs=1e-15)
    assert info["travel_m"] == pytest.approx(end[0] - start[0], abs=1e-15)
    assert side_total == pytest.approx(-(end[1] - start[1]), abs=1e-15)  # along −y
    assert side_info["travel_m"] == pytest.approx(-(end[1] - start[1]), abs=1e-15)


def test_a_robot_that_falls_over_terminates_the_episode_at_the_fall_rule() -> None:
    # Tilted ≈ 74° from the reset on (`toppling_robot`): the fall rule needs 3 tilted steps.
    env = gymnasium.make("voxplore/VoxelRobot-v0", robot=toppling_robot(), **FAST)
    env.reset(seed=0)
    ends = [env.step(np.zeros(1))[2:] for _ in range(3)]
    assert [terminated for terminated, _, _ in ends] == [False, False, True]
    assert ends[-1][2]["fell_over_step"] == 1
    assert ends[-1][2]["tilt_deg"] > 60.0


def test_the_standing_inchworm_is_truncated_by_the_step_limit_not_terminated() -> None:
    env = gymnasium.make("voxplore/Inchworm-v0", max_episode_steps=3, **FAST)
    env.reset(seed=0)
    ends = [env.step(np.zeros(3))[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]


def test_a_voxcad_file_or_a_generator_gives_the_robot(tmp_path) -> None:
    path = tmp_path / "nbi.vxa"
    path.write_text(robot_file("non-bio-inspired"), encoding="iso-8859-1")
    from_file = gymnasium.make("voxplore/VoxelRobot-v0", robot_file=path, **FAST)
    packaged = load_robot("non-bio-inspired")
    np.testing.assert_array_equal(
        from_file.unwrapped.description.material_grid,  # type: ignore[attr-defined]
        packaged.material_grid,
    )
    generated = gymnasium.make(
        "voxplore/VoxelRobot-v0", robot={"generator": "inchworm", "cell_count": 4}, **FAST
    )
    assert generated.action_space.shape == (4,)
    assert generated.unwrapped.description.cell_count == inchworm_body(cell_count=4).cell_count  # type: ignore[attr-defined]


@pytest.mark.parametrize(
    ("kwargs", "error", "message"),
    [
        ({}, UnknownRobot, "give the robot either by robot="),
        ({"robot": "inchworm", "robot_file": "x.vxa"}, UnknownRobot, "either"),
        ({"robot": "hexapod"}, UnknownRobot, "unknown robot 'hexapod'"),
        ({"robot_file": "/no/such.vxa"}, UnknownRobot, "cannot read the robot file"),
        ({"robot": {"generator": "inchworm", "length_voxels": 1}}, SimInputError, "outside"),
        ({"robot": "inchworm", "control_interval_s": 0.0}, BadParameters, "control_interval_s"),
        ({"robot": "inchworm", "actuation_amplitude": 1.5}, BadParameters, "actuation_amp"),
        ({"robot": "inchworm", "direction": (0.0, 0.0)}, BadParameters, "direction"),
        ({"robot": "inchworm", "render_mode": "human"}, BadParameters, "render_mode"),
        ({"robot": "inchworm", "render_size_px": (63, 48)}, BadParameters, "even number"),
    ],
)
def test_bad_settings_are_refused_with_a_message(kwargs: dict, error: type, message: str) -> None:
    with pytest.raises(error, match=message):
        VoxelRobotEnv(**kwargs)


def test_a_file_without_cells_is_refused(tmp_path) -> None:
    from sim.description import block
    from sim.voxcad import save_robot_file

    path = tmp_path / "block.vxa"
    save_robot_file(block((2, 2, 2)), path)
    with pytest.raises(BadRobotFile, match="no actuated cells"):
        VoxelRobotEnv(robot_file=path)


def test_a_non_finite_action_is_refused() -> None:
    env = VoxelRobotEnv("inchworm", **FAST)
    env.reset(seed=0)
    with pytest.raises(SimInputError, match="finite"):
        env.step(np.array([0.0, np.nan, 0.0]))


def test_tipi_through_the_env_sends_the_explorations_commands_bit_for_bit() -> None:
    parameters = ExplorationParameters(control_interval_s=0.2, calibration_steps=3)
    seed, steps = 5, 6
    exploration = simulated_exploration(load_robot("inchworm"), "tipi", parameters, seed)
    exploration.reset(seed=seed)
    expected = [exploration.step().motors for _ in range(steps)]

    env = gymnasium.make("voxplore/Inchworm-v0", control_interval_s=0.2)
    tipi = TipiPolicy(env, seed=seed, parameters=parameters)
    observation, _ = env.reset(seed=seed)
    tipi.start(observation)
    sent = []
    for _ in range(steps):
        sent.append(tipi(observation))
        observation, *_ = env.step(sent[-1])
    np.testing.assert_array_equal(np.array(sent), np.array(expected))
    assert np.ptp(np.array(sent), axis=0).min() > 0  # the commands changed from step to step


def test_rgb_array_renders_the_pose_without_touching_the_physics() -> None:
    drawn = gymnasium.make(
        "voxplore/Inchworm-v0", render_mode="rgb_array", render_size_px=(96, 64), **FAST
    )
    plain = gymnasium.make("voxplore/Inchworm-v0", **FAST)
    drawn_observation, _ = drawn.reset(seed=2)
    plain_observation, _ = plain.reset(seed=2)
    assert plain.render() is None
    images = [drawn.render()]
    for motors in ([1.0, -1.0, 0.0], [-1.0, 1.0, 1.0]):
        drawn_observation, *_ = drawn.step(np.array(motors))
        plain_observation, *_ = plain.step(np.array(motors))
        images.append(drawn.render())
    np.testing.assert_array_equal(drawn_observation, plain_observation)
    for image in images:
        assert image.shape == (64, 96, 3) and image.dtype == np.uint8
    # The robot is drawn: pixels of its materials' blue (passive) appear in every image.
    passive_rgb = np.array(load_robot("inchworm").materials[0].colour_rgba[:3]) * 255
    for image in images:
        blueish = (image[..., 2] > image[..., 0] + 40) & (image[..., 2] > 0.5 * passive_rgb[2])
        assert blueish.sum() > 20
    assert not np.array_equal(images[1], images[2])  # the cells' tints follow the commands
