"""The pose recording of `voxplore explore`'s run directory: every step's frames at the body's
frame rate, their last the step's end state (checked through the centre of mass)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from experiment.explore import ExploreSettings, run_exploration
from experiment.runs import POSES_FILE, RunDirError, read_pose_frames, read_run, write_run
from exploration.recording import position_error_bound_m
from sim.model import build_model
from sim.robots import load_robot

SETTINGS = ExploreSettings(
    robot="inchworm", steps=3, control_interval_s=0.5, seed=4, sensor_scaling="fixed"
)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, object]:
    record = run_exploration(SETTINGS)
    directory = tmp_path_factory.mktemp("run")
    write_run(directory, record)
    return directory, record


def test_a_run_directory_holds_the_rest_pose_and_every_steps_frames(run_dir) -> None:
    directory, record = run_dir
    frames = read_pose_frames(directory)
    assert frames is not None
    assert frames.step.tolist() == [0] + [1] * 10 + [2] * 10 + [3] * 10  # 20 Hz, 0.5 s steps
    assert frames.time_s[0] == 0.0
    assert np.all(np.diff(frames.time_s) > 0)
    last = np.flatnonzero(np.diff(np.append(frames.step, -1)))  # the last frame of each step
    np.testing.assert_allclose(frames.time_s[last[1:]], record.time_s, atol=1e-12)


def test_the_last_frame_of_each_step_is_where_the_run_says_the_robot_was(run_dir) -> None:
    """Independent of the recording: the run's centre of mass of each step (computed by the
    body from its state) is the mass-weighted mean of the step's last recorded frame."""
    directory, record = run_dir
    frames = read_pose_frames(directory)
    assert frames is not None
    masses = build_model(load_robot("inchworm")).voxel_mass
    last = np.flatnonzero(np.diff(np.append(frames.step, -1)))
    com = np.einsum("v,fvc->fc", masses, frames.voxel_position_m[last]) / masses.sum()
    bound = position_error_bound_m(frames)[last]
    assert np.all(np.abs(com[1:] - record.com_position_m).max(axis=1) <= bound[1:] * (1 + 1e-9))
    assert np.abs(com[0] - record.start_com_position_m).max() <= bound[0] * (1 + 1e-9)


def test_a_step_range_and_the_run_record_read_back(run_dir) -> None:
    directory, record = run_dir
    two = read_pose_frames(directory, from_step=2, to_step=2)
    assert two is not None and set(two.step.tolist()) == {2}
    assert read_pose_frames(directory, from_step=9) is None
    assert read_run(directory).poses == record.poses


def test_a_run_without_poses_and_a_missing_directory(tmp_path: Path, run_dir) -> None:
    from dataclasses import replace

    _, record = run_dir
    write_run(tmp_path / "run", record)
    write_run(tmp_path / "run", replace(record, poses=None))  # replaced: the old poses go
    assert not (tmp_path / "run" / POSES_FILE).exists()
    assert read_pose_frames(tmp_path / "run") is None
    with pytest.raises(RunDirError, match="no run directory"):
        read_pose_frames(tmp_path / "nowhere")
