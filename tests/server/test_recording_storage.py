"""The pose recording in the service's storage: one blob per step, written with its step,
read back by step range within the quantisation bound, deleted with its session."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np

from exploration.recording import PoseFrames, position_error_bound_m
from server.records import SessionRecord, StoredStep
from server.storage import SCHEMA, Storage

VOXELS = 9


def session(session_id: str = "s") -> SessionRecord:
    return SessionRecord(
        session_id, "inchworm", "sim", "tipi", "created", "", {}, 1, 0, "t", "t", None, None, [], []
    )


def frames_of(step: int, count: int, rng: np.random.Generator) -> PoseFrames:
    time_s = (step - 1) * 0.5 + 0.5 * np.arange(1, count + 1) / count if step else np.zeros(1)
    position = rng.normal(0.0, 0.01, (len(time_s), VOXELS, 3)) + np.array([0.3 * step, 0.0, 0.005])
    orientation = rng.normal(size=(len(time_s), VOXELS, 4))
    orientation /= np.linalg.norm(orientation, axis=2, keepdims=True)
    return PoseFrames(time_s, np.full(len(time_s), step), position, orientation)


def stored_step(step: int) -> StoredStep:
    return StoredStep(step, 0.5 * step, np.zeros(3), np.zeros(6), np.zeros(6), {}, np.zeros(3))


def recorded(storage: Storage, steps: int = 4) -> list[PoseFrames]:
    """A session with a rest pose and `steps` steps of 5 frames each; the frames written."""
    rng = np.random.default_rng(7)
    storage.add_session(session())
    written = [frames_of(0, 1, rng)]
    storage.put_pose_frames("s", 0, written[0])
    for step in range(1, steps + 1):
        written.append(frames_of(step, 5, rng))
        storage.append_step("s", stored_step(step), {"calls": step}, written[-1])
    return written


def test_pose_frames_come_back_in_order_within_the_bound(tmp_path: Path) -> None:
    storage = Storage(tmp_path / "db.sqlite3")
    written = PoseFrames.concatenate(recorded(storage))
    read = Storage(tmp_path / "db.sqlite3").pose_frames("s")
    assert read is not None and read.frame_count == 1 + 4 * 5
    np.testing.assert_array_equal(read.step, written.step)
    np.testing.assert_array_equal(read.time_s, written.time_s)
    error = np.abs(read.voxel_position_m - written.voxel_position_m).max(axis=(1, 2))
    assert np.all(error <= position_error_bound_m(written) * (1 + 1e-9))


def test_a_step_range_selects_whole_steps(tmp_path: Path) -> None:
    storage = Storage(tmp_path / "db.sqlite3")
    recorded(storage)
    middle = storage.pose_frames("s", from_step=2, to_step=3)
    assert middle is not None and sorted(set(middle.step.tolist())) == [2, 3]
    assert middle.frame_count == 10
    rest = storage.pose_frames("s", 0, 0)
    assert rest is not None and rest.step.tolist() == [0]
    tail = storage.pose_frames("s", from_step=4)
    assert tail is not None and set(tail.step.tolist()) == {4}
    assert storage.pose_frames("s", from_step=5) is None
    assert storage.pose_frames("unknown") is None
    assert storage.pose_steps("s") == [0, 1, 2, 3, 4]


def test_a_step_without_poses_stores_none(tmp_path: Path) -> None:
    """A rig session's steps: sensors and motors, no poses."""
    storage = Storage(tmp_path / "db.sqlite3")
    storage.add_session(session())
    storage.append_step("s", stored_step(1), {})
    assert storage.step_count("s") == 1
    assert storage.pose_frames("s") is None and storage.pose_bytes("s") == 0


def test_poses_are_deleted_with_their_session(tmp_path: Path) -> None:
    storage = Storage(tmp_path / "db.sqlite3")
    recorded(storage)
    storage.delete_session("s")
    assert storage.pose_frames("s") is None
    rows = storage._connection().execute("SELECT COUNT(*) FROM pose_frames").fetchone()[0]
    assert rows == 0


def test_a_failed_step_commit_leaves_no_poses(tmp_path: Path) -> None:
    """The poses share their step's transaction: a step that cannot be stored (here, a
    second commit of step 1) stores no poses either."""
    storage = Storage(tmp_path / "db.sqlite3")
    written = recorded(storage, steps=1)
    other = frames_of(1, 3, np.random.default_rng(9))
    try:
        storage.append_step("s", stored_step(1), {}, other)
    except sqlite3.IntegrityError:
        pass
    else:
        raise AssertionError("a second step 1 was accepted")
    read = storage.pose_frames("s", 1, 1)
    assert read is not None and read.frame_count == written[1].frame_count


def test_a_database_made_before_the_recording_gets_its_table_on_open(tmp_path: Path) -> None:
    path = tmp_path / "db.sqlite3"
    connection = sqlite3.connect(path)
    start = SCHEMA.index("CREATE TABLE IF NOT EXISTS pose_frames")
    end = SCHEMA.index("CREATE TABLE IF NOT EXISTS robots")
    connection.executescript(SCHEMA[:start] + SCHEMA[end:])
    connection.close()
    storage = Storage(path)
    recorded(storage, steps=1)
    assert storage.pose_steps("s") == [0, 1]
