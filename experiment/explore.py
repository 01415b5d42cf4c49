"""One recorded TiPI exploration on the simulator: settings in, `RunRecord` out.

What `voxplore explore` and `voxplore reproduce` run::

    settings = ExploreSettings(robot="inchworm", steps=200, seed=1)
    record = run_exploration(settings, progress=print_progress)

The defaults are `ExplorationParameters`' (the service's too): the settings chosen for the
paper's experiment in 200 slow (2 s) steps.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any

import numpy as np
from pydantic import Field, field_validator, model_validator

from experiment.robot_files import read_run_robot, run_robot_params
from exploration.builder import check_parameters, simulated_exploration
from exploration.loop import Exploration, StepRecord
from exploration.parameters import ExplorationParameters, as_recorded
from exploration.recording import encode_frames, join_encoded
from exploration.records import RunRecord
from exploration.robots import VOXCAD_SUFFIXES
from sim.robots import ROBOT_NAMES

Progress = Callable[[StepRecord, int, np.ndarray], None]
"""Called after each step with the step's record, the number of steps asked for and the centre
of mass at reset (m)."""


class ExploreSettings(ExplorationParameters):
    """Everything that defines one recorded exploration: the robot, the seed and the
    exploration's parameters (`ExplorationParameters`, whose defaults are the service's too).

    Attributes:
        robot: a built-in robot name, or the path of a VoxCAD .vxa/.vxc file.
        seed: seed of the sensor noise and of the body's initial jitter.
    """

    robot: str = "inchworm"
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 1

    @field_validator("robot")
    @classmethod
    def _known_robot(cls, robot: str) -> str:
        if robot not in ROBOT_NAMES and Path(robot).suffix.lower() not in VOXCAD_SUFFIXES:
            raise ValueError(
                f"unknown robot {robot!r}; the built-in robots are {', '.join(ROBOT_NAMES)}, "
                "or give the path of a VoxCAD .vxa/.vxc file"
            )
        return robot

    @model_validator(mode="after")
    def _parts_accept(self) -> ExploreSettings:
        check_parameters(self.parameters)  # refused before anything runs
        return self

    @property
    def parameters(self) -> ExplorationParameters:
        """The exploration's parameters alone."""
        return ExplorationParameters(**self.model_dump(exclude={"robot", "seed"}))

    def replace(self, **changes: Any) -> ExploreSettings:
        """A validated copy with some settings changed."""
        return ExploreSettings(**(self.model_dump() | changes))

    def as_dict(self) -> dict[str, Any]:
        """The settings as plain values (what `params.json` holds)."""
        return self.model_dump()

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> ExploreSettings:
        """Settings from `as_dict` output (of any version: `as_recorded`); unknown keys are
        ignored."""
        known = {name: value for name, value in values.items() if name in cls.model_fields}
        return cls(**as_recorded(known))


def build_exploration(settings: ExploreSettings) -> Exploration:
    """A simulated body and a noisy TiPI controller wired together (not yet reset)."""
    return _built(settings)[0]


def _built(settings: ExploreSettings) -> tuple[Exploration, str | None]:
    """The exploration, and the SHA-256 of the robot file it read (None: a built-in robot)."""
    description, digest = read_run_robot(settings.robot)
    exploration = simulated_exploration(description, "tipi", settings.parameters, settings.seed)
    return exploration, digest


def run_exploration(settings: ExploreSettings, progress: Progress | None = None) -> RunRecord:
    """Run one exploration from rest and return everything it recorded; a robot given as a file
    is recorded with the SHA-256 of the bytes that were read (`robot_sha256`)."""
    exploration, digest = _built(settings)
    started = time.perf_counter()
    exploration.reset(seed=settings.seed)
    start_com = np.asarray(exploration.start_info["com_position_m"], dtype=np.float64)
    records = []
    # Each step's poses are kept encoded (a few kB) and its raw info dropped, so that a long
    # run's memory grows by its recording's size only.
    poses = [] if exploration.rest_poses is None else [encode_frames(exploration.rest_poses)]
    try:
        for _ in range(settings.steps):
            record = exploration.step()
            if progress is not None:
                progress(record, settings.steps, start_com)
            if record.poses is not None:
                poses.append(encode_frames(record.poses))
            records.append(replace(record, info={}, poses=None))
    finally:
        exploration.body.close()
    params = (
        settings.as_dict()
        | run_robot_params(settings.robot, digest)
        | {
            "controller": "tipi",
            "sensor_scale": exploration.sensor_scale.tolist(),
            "wall_time_s": time.perf_counter() - started,
        }
    )
    stat_names = sorted(records[0].stats)
    return RunRecord(
        params=params,
        step=np.array([r.step for r in records], dtype=np.int64),
        time_s=np.array([r.time_s for r in records]),
        motors=np.array([r.motors for r in records]),
        sensors=np.array([r.sensors for r in records]),
        controller_input=np.array([r.controller_input for r in records]),
        com_position_m=np.array([r.com_position_m for r in records]),
        stats={name: np.array([r.stats[name] for r in records]) for name in stat_names},
        start_com_position_m=start_com,
        sensor_channels=exploration.body.sensor_channels,
        motor_channels=exploration.body.motor_channels,
        poses=join_encoded(poses) if poses else None,
    )
