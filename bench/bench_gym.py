"""Gymnasium's `check_env` time and env steps per second of each voxplore environment (prints
figures).

    uv run python bench/bench_gym.py [--steps 10]

An env step is one 2 s control interval (the registered default) of the body behind
`VoxelRobotEnv.step`: the same `SimBody.step` a session runs, plus the reward, the fall rule and
the observation. `check_env` (Gymnasium's checker, on the unwrapped env) resets the robot
several times (each reset settles it 1 s under gravity) and steps it a few times. Compilation is
excluded (one reset and step first). The last column is a bare `SimBody` of the same robot
stepped in the same run (alternating with the env's steps), the baseline of what the env adds.
"""

from __future__ import annotations

import argparse
import time

import gymnasium
import numpy as np
from gymnasium.utils.env_checker import check_env

from experiment.gym_env import ENV_IDS
from sim.body import SimBody

ROBOT_IDS = [env_id for env_id, kwargs in ENV_IDS.items() if "robot" in kwargs]


def measure(env_id: str, steps: int) -> tuple[float, float, float, float]:
    """(check_env s, env steps per wall s, simulated s per wall s, bare body steps per wall s)
    of one environment. Env steps and bare-body steps alternate, so a change of the machine's
    load during the run hits both alike."""
    env = gymnasium.make(env_id)
    env.reset(seed=0)
    env.step(env.action_space.sample())  # warm-up (compiles on a cold cache)
    started = time.perf_counter()
    check_env(env.unwrapped, skip_render_check=True)
    checked = time.perf_counter() - started
    robot = env.unwrapped
    body = SimBody(robot.description, robot.body.params)  # type: ignore[attr-defined]
    body.reset(seed=0)
    env.reset(seed=0)
    env.action_space.seed(0)
    rng = np.random.default_rng(0)
    env_s = bare_s = 0.0
    for _ in range(steps):
        started = time.perf_counter()
        env.step(env.action_space.sample())
        env_s += time.perf_counter() - started
        started = time.perf_counter()
        body.step(rng.uniform(-1, 1, body.n_motors))
        bare_s += time.perf_counter() - started
    interval_s = robot.parameters.control_interval_s  # type: ignore[attr-defined]
    env.close()
    return checked, steps / env_s, steps * interval_s / env_s, steps / bare_s


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10, help="env steps per robot")
    args = parser.parse_args()
    header = ("env id", "check_env s", "steps / s", "sim s / wall s", "bare body steps / s")
    print(f"{header[0]:>28} {header[1]:>11} {header[2]:>10} {header[3]:>15} {header[4]:>20}")
    for env_id in ROBOT_IDS:
        checked, rate, simulated, bare = measure(env_id, args.steps)
        print(f"{env_id:>28} {checked:>11.2f} {rate:>10.2f} {simulated:>15.2f} {bare:>20.2f}")


if __name__ == "__main__":
    main()
