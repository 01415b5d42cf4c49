"""The simulated robots as Gymnasium environments, on the same body code as the service.

    import gymnasium
    env = gymnasium.make("experiment.gym_env:voxplore/Inchworm-v0")   # imports this module
    obs, info = env.reset(seed=1)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())

Ids: `voxplore/Inchworm-v0`, `voxplore/Legged-v0`, `voxplore/NonBioInspired-v0` (the paper's
robots) and `voxplore/VoxelRobot-v0` (any VoxCAD file: `robot_file="my.vxa"`, or a morphology
generator: `robot={"generator": "inchworm", "length_voxels": 16}`, see `sim.morphology`).
Gymnasium 1.x has no plugin entry points (removed in 1.0), so an id is found once this module
is imported: name it before the id as above, or `import experiment.gym_env` first.

- Observation: the body's sensor vector (`sim.body.SimBody`'s channel table: accelerometer
  x, y, z in g within ±4 g, then one strain per cell within ±0.5), float64; a reading beyond
  its channel's range is clipped to it, as a sensor saturates (the raw one is `info["sensors"]`).
- Action: one command in [−1, 1] per cell (rest size 1 + amplitude·command); values beyond are
  clipped, as the exploration loop clips its controller's output.
- One step: one control interval of the body (`control_interval_s`, default 2 s).
- Reward: the horizontal centre-of-mass travel during the step along `direction` (m), a
  horizontal unit vector in the world frame, default (1, 0): the body's built +x axis, which
  points from the inchworm's rear cell to its front one and from the legged robot's tail to its
  head. Rewards sum to the net travel along `direction` since reset (`info["travel_m"]`).
- terminated: the robot has fallen over, by the one fall rule (`analysis.posture.FallWatch`:
  tilted past 60° for 3 steps in a row; `info["fell_over_step"]` is its first step).
- truncated: by `gymnasium.wrappers.TimeLimit` at `max_episode_steps` (registered: 200, the
  paper's run length; `gymnasium.make(..., max_episode_steps=N)` changes it).
- Seeding: `reset(seed=s)` resets the body with seed s (its `initial_jitter_m` draw), exactly as
  an exploration of seed s does; a later `reset()` draws the body's seed from the env's
  generator, so one seed fixes every episode after it.

The body is `exploration.builder.sim_body`, the one the service's sessions and `voxplore
explore` run: there is no second physics path. This module is on the experiment floor: it needs
the body contract and the builder (exploration), the fall rule (analysis) and the morphology
generators (sim), and an environment is a way to run experiments on a body, beside `explore`;
the floor also lets it use the pipeline's headless renderer.
- Rendering: `render_mode="rgb_array"` makes `render()` return the pose at the end of the last
  step (or reset) as an (H, W, 3) uint8 image (`render_size_px`, default 640×480), drawn by
  `experiment.render.PoseRenderer` as `voxplore render` draws a run: the viewer's colours, cells
  tinted by their command, the camera looking at the voxels' centre, a caption with the time
  and step. No display or GPU is needed.
"""

from __future__ import annotations

from collections.abc import Mapping
from os import PathLike
from typing import Any, Literal

import gymnasium
import numpy as np
from gymnasium import spaces
from pydantic import ValidationError

from analysis.posture import FallWatch, tilt_deg
from experiment.render import PoseRenderer, RenderSettings
from exploration.builder import sim_body
from exploration.errors import BadParameters, UnknownRobot, validation_message
from exploration.look import robot_look_of, voxel_colours
from exploration.parameters import ExplorationParameters
from exploration.robots import load_robot
from sim.description import RobotDescription
from sim.morphology import generate

ENV_IDS: dict[str, dict[str, Any]] = {
    "voxplore/Inchworm-v0": {"robot": "inchworm"},
    "voxplore/Legged-v0": {"robot": "legged"},
    "voxplore/NonBioInspired-v0": {"robot": "non-bio-inspired"},
    "voxplore/VoxelRobot-v0": {},
}
"""Each registered id and the keyword arguments it gives `VoxelRobotEnv`."""

MAX_EPISODE_STEPS = 200
"""The registered step limit: the paper's runs are 200 control steps."""

RobotSpec = str | RobotDescription | Mapping[str, Any]
"""A robot: a built-in name or a VoxCAD path, a description, or a morphology generator's
name with its parameters ({"generator": "inchworm", "length_voxels": 16})."""


def resolve_robot(
    robot: RobotSpec | None, robot_file: str | PathLike[str] | None
) -> RobotDescription:
    """The description of a robot given as `VoxelRobotEnv` accepts it."""
    if (robot is None) == (robot_file is None):
        raise UnknownRobot(
            "give the robot either by robot= (a built-in name, a description or "
            '{"generator": ..., parameters}) or by robot_file= (a VoxCAD .vxa/.vxc file)'
        )
    if robot_file is not None:
        return load_robot(str(robot_file))
    if isinstance(robot, RobotDescription):
        return robot
    if isinstance(robot, str):
        return load_robot(robot)
    if isinstance(robot, Mapping) and isinstance(robot.get("generator"), str):
        parameters = {key: value for key, value in robot.items() if key != "generator"}
        return generate(robot["generator"], **parameters)
    raise UnknownRobot(f"cannot make a robot of {robot!r}")


def unit_direction(direction: tuple[float, float] | np.ndarray) -> np.ndarray:
    """`direction` as a horizontal unit vector (x, y), or `BadParameters`."""
    vector = np.asarray(direction, dtype=np.float64)
    length = float(np.linalg.norm(vector)) if vector.shape == (2,) else 0.0
    if not (np.isfinite(length) and length > 0):
        raise BadParameters(
            f"direction must be a non-zero horizontal vector (x, y), got {direction!r}", "direction"
        )
    return vector / length


class VoxelRobotEnv(gymnasium.Env[np.ndarray, np.ndarray]):
    """A simulated voxel robot as a Gymnasium environment (see the module's docstring).

    Args:
        robot: the robot (`RobotSpec`), or None with `robot_file`.
        robot_file: a VoxCAD .vxa/.vxc file to load instead.
        control_interval_s: body time per step (s), 0.01–10.
        actuation_amplitude: cell rest-size change at |command| = 1, [0, 1).
        sensor_reduction: a step's sensor vector: the "mean" or the "last" of its samples.
        initial_jitter_m: s.d. of the seeded voxel displacement at reset (m), 0–0.01.
        direction: the horizontal direction the reward measures travel along.
        render_mode: None, or "rgb_array" for `render()` images.
        render_size_px: (width, height) of a rendered image, even numbers, 16–3840 px.
    """

    # Gymnasium's own class attribute; render_fps: one image per 2 s control step, shown at
    # 4× robot time (as `voxplore render` plays a run).
    metadata: dict[str, Any] = {"render_modes": ["rgb_array"], "render_fps": 2}  # noqa: RUF012

    def __init__(
        self,
        robot: RobotSpec | None = None,
        *,
        robot_file: str | PathLike[str] | None = None,
        control_interval_s: float = 2.0,
        actuation_amplitude: float = 0.2,
        sensor_reduction: Literal["mean", "last"] = "mean",
        initial_jitter_m: float = 0.0,
        direction: tuple[float, float] = (1.0, 0.0),
        render_mode: str | None = None,
        render_size_px: tuple[int, int] = (640, 480),
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise BadParameters(
                f"render_mode {render_mode!r} is not available: use None or 'rgb_array'",
                "render_mode",
            )
        try:
            self.parameters = ExplorationParameters(
                control_interval_s=float(control_interval_s),
                actuation_amplitude=float(actuation_amplitude),
                sensor_reduction=sensor_reduction,
                initial_jitter_m=float(initial_jitter_m),
            )
        except (ValidationError, TypeError) as error:
            message = validation_message(error) if isinstance(error, ValidationError) else error
            raise BadParameters(f"invalid environment setting: {message}") from None
        self.direction = unit_direction(direction)
        self.description = resolve_robot(robot, robot_file)
        self.body, _ = sim_body(self.description, self.parameters)
        self._low, self._high = (np.array(bounds) for bounds in zip(*self._ranges(), strict=True))
        self.observation_space = spaces.Box(self._low, self._high, dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, (self.body.n_motors,), dtype=np.float64)
        self.render_mode = render_mode
        self._render_settings = render_settings(render_size_px)
        self._renderer: PoseRenderer | None = None
        self._body_info: dict[str, Any] = {}
        self._fall_watch = FallWatch()
        self._steps = 0
        self._start_com_m = np.zeros(3)
        self._com_m = np.zeros(3)

    def _ranges(self) -> list[tuple[float, float]]:
        return [(low, high) for _, _, low, high in self.body.sensor_channels]

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        """The robot at rest on the floor after settling; its first observation."""
        super().reset(seed=seed)
        body_seed = seed if seed is not None else int(self.np_random.integers(2**63))
        sensors, info = self.body.reset(body_seed)
        self._fall_watch = FallWatch()
        self._steps = 0
        self._start_com_m = self._com_m = np.array(info["com_position_m"], dtype=np.float64)
        self._body_info = info
        return self._observation(sensors), self._info(sensors, info)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control interval with `action` (clipped to [−1, 1]); truncation is TimeLimit's."""
        sensors, info = self.body.step(self.clipped_motors(action))
        observation, reward, fallen, env_info = self.finish_step(sensors, info)
        return observation, reward, fallen, False, env_info

    def clipped_motors(self, action: np.ndarray) -> np.ndarray:
        """The body's motor vector for `action`: clipped to [−1, 1]."""
        return np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)

    def finish_step(
        self, sensors: np.ndarray, info: dict[str, Any]
    ) -> tuple[np.ndarray, float, bool, dict[str, Any]]:
        """(observation, reward, terminated, info) of a step whose body step gave `sensors` and
        `info` (`step` steps the body itself; `experiment.gym_vector` steps many at once)."""
        self._steps += 1
        com_m = np.array(info["com_position_m"], dtype=np.float64)
        reward = float(np.dot(com_m[:2] - self._com_m[:2], self.direction))
        self._com_m = com_m
        self._body_info = info
        fallen = self._fall_watch.add(self._steps, sensors[:3]) is not None
        return self._observation(sensors), reward, fallen, self._info(sensors, info)

    def render(self) -> np.ndarray | None:
        """The pose at the end of the last step or reset, as an (H, W, 3) uint8 image, with
        `render_mode="rgb_array"`; None otherwise."""
        if self.render_mode != "rgb_array":
            return None
        if not self._body_info:
            raise RuntimeError("call reset() before render()")
        if self._renderer is None:
            look = robot_look_of(self.description, self.body.model)
            self._renderer = PoseRenderer(look, self._render_settings)
        look = self._renderer.look
        position_m = self._body_info["voxel_position_m"]
        colours = voxel_colours(look, self._body_info["motors"])
        caption = (
            f"{self.description.name}  t = {self._body_info['time_s']:.2f} s  step {self._steps}"
        )
        return self._renderer.draw(
            position_m,
            self._body_info["voxel_orientation"],
            colours,
            position_m.mean(axis=0),
            caption,
        )

    def close(self) -> None:
        """Release the body."""
        self.body.close()

    def _observation(self, sensors: np.ndarray) -> np.ndarray:
        return np.clip(sensors, self._low, self._high)

    def _info(self, sensors: np.ndarray, body_info: dict[str, Any]) -> dict[str, Any]:
        info = {
            "time_s": float(body_info["time_s"]),
            "com_position_m": self._com_m.copy(),
            "travel_m": float(np.dot(self._com_m[:2] - self._start_com_m[:2], self.direction)),
            "tilt_deg": float(tilt_deg(sensors[np.newaxis, :3])[0]),
            "sensors": sensors.copy(),
        }
        if self._fall_watch.fell_over_step is not None:
            info["fell_over_step"] = self._fall_watch.fell_over_step
        return info


def render_settings(size_px: tuple[int, int]) -> RenderSettings:
    """The renderer's settings for an image of `size_px` (width, height), or `BadParameters`."""
    try:
        width, height = (int(side) for side in size_px)
        return RenderSettings(width_px=width, height_px=height)
    except (TypeError, ValueError) as error:
        raise BadParameters(f"render_size_px: {error}", "render_size_px") from None


def register_envs() -> None:
    """Register the `ENV_IDS` with Gymnasium (once; importing this module does it)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point=f"{__name__}:VoxelRobotEnv",
                max_episode_steps=MAX_EPISODE_STEPS,
                kwargs=kwargs,
                # `gymnasium.make_vec(id, num_envs=N)`: N bodies stepped by one batch call.
                vector_entry_point="experiment.gym_vector:VoxelRobotVectorEnv",
            )


register_envs()
