"""A random policy and the TiPI controller through the same Gymnasium environment."""

import gymnasium

from experiment.gym_policy import TipiPolicy


def main() -> None:
    env = gymnasium.make("experiment.gym_env:voxplore/Inchworm-v0", max_episode_steps=30)
    tipi = TipiPolicy(env, seed=1)  # the exploration's TiPI, sensor calibration included
    for name in ("random", "tipi"):
        observation, info = env.reset(seed=1)
        env.action_space.seed(1)  # the random policy's draws
        tipi.start(observation)  # TiPI sees the sensors relative to this reading at rest
        travel_m, done = 0.0, False
        while not done:
            action = env.action_space.sample() if name == "random" else tipi(observation)
            observation, reward, terminated, truncated, info = env.step(action)
            travel_m, done = travel_m + reward, terminated or truncated
        print(f"{name}: {1e3 * travel_m:+.1f} mm along +x in {info['time_s']:.0f} s")


if __name__ == "__main__":
    main()
