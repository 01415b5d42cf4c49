"""What a video of a recorded run is made from, and the video itself.

    source = run_video_source(Path("runs/inchworm-seed1"), from_step=5, to_step=12)
    count = write_video(source.clip(RenderSettings(fps=25, speed=4)), Path("run.mp4"))

A `VideoSource` is a recording's pose frames, the look of its robot (`exploration.look`, the
viewer's colours) and the motors of each step, which tint the cells as the viewer does. Run
directories of `voxplore explore` are read here; the service makes the same source from its
storage (`server.media`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from experiment.render import (
    Clip,
    RenderError,
    RenderSettings,
    select_steps,
    snapshot,
    snapshot_at,
)
from experiment.runs import read_pose_frames, read_run
from exploration.errors import ExplorationError
from exploration.look import RobotLook, robot_look_of
from exploration.recording import PoseFrames
from exploration.robots import load_robot
from sim.model import build_model


@dataclass(frozen=True, eq=False)
class VideoSource:
    """A recording ready to render.

    Attributes:
        frames: the pose frames to show, in time order.
        look: the robot's look (its voxels in the frames' order).
        step_motors: (s, m) motors by control step (row k: step k; row 0, at rest: zeros).
        title: the caption's first words (the robot's name).
    """

    frames: PoseFrames
    look: RobotLook
    step_motors: np.ndarray | None
    title: str

    def clip(self, settings: RenderSettings) -> Clip:
        """The video of the whole source."""
        return Clip(self.frames, self.look, settings, self.step_motors, self.title)

    def snapshot(self, step: int | None, settings: RenderSettings) -> np.ndarray:
        """(H, W, 3) uint8 image of the pose at the end of `step` (None: the last)."""
        return snapshot(self.frames, self.look, step, settings, self.step_motors, self.title)

    def snapshot_at(self, time_s: float, settings: RenderSettings) -> np.ndarray:
        """(H, W, 3) uint8 image of the pose at robot time `time_s` (s since the run began)."""
        return snapshot_at(self.frames, self.look, time_s, settings, self.step_motors, self.title)


def step_motors(step: np.ndarray, motors: np.ndarray) -> np.ndarray:
    """(max step + 1, m) the motors of each recorded step at its step number's row; rows of
    steps not recorded (step 0, the rest pose) are zeros: no tint."""
    table = np.zeros((int(step.max(initial=0)) + 1, motors.shape[1] if motors.ndim == 2 else 0))
    if step.size:
        table[step.astype(np.int64)] = motors
    return table


def robot_look(robot: str) -> RobotLook:
    """The look of a built-in robot or of a VoxCAD file; `RenderError` when it cannot be
    loaded."""
    try:
        description = load_robot(robot)
    except ExplorationError as error:
        raise RenderError(f"cannot load the run's robot {robot!r}: {error}") from None
    return robot_look_of(description, build_model(description))


def run_video_source(run_dir: Path, from_step: int = 0, to_step: int | None = None) -> VideoSource:
    """The recording of a run directory written by `voxplore explore`, of steps `from_step` ..
    `to_step` (both included; None: the last); `RenderError` (or `RunDirError`) says why not."""
    if not run_dir.is_dir():
        raise RenderError(
            f"no run directory at {run_dir}; give a run directory of `voxplore explore`, or a "
            "session id (with --data-dir or --service)"
        )
    run = read_run(run_dir)
    frames = read_pose_frames(run_dir)
    if frames is None:
        raise RenderError(
            f"the run in {run_dir} has no recorded poses (a rig run, or a run recorded before "
            "voxplore recorded poses): run `voxplore explore` again to record them"
        )
    robot = str(run.params.get("robot", "inchworm"))
    return VideoSource(
        frames=select_steps(frames, from_step, to_step),
        look=robot_look(robot),
        step_motors=step_motors(run.step, run.motors),
        title=Path(robot).stem,
    )
