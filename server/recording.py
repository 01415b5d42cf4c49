"""The pose recording of a session as the API hands it out: step ranges checked, rig sessions
told apart (they record sensors and motors per step, no voxel poses)."""

from __future__ import annotations

from exploration.recording import PoseFrames
from server.errors import InvalidInput, NotFound
from server.records import SessionRecord
from server.storage import Storage


def no_poses_message(record: SessionRecord) -> str:
    """What a rig session answers when asked for its poses."""
    return (
        f"session {record.id} runs on the lab rig, which has no voxel poses to record; its "
        f"sensors and motors per step are at GET /sessions/{record.id}/steps"
    )


def checked_range(record: SessionRecord, from_step: int, to_step: int | None) -> None:
    """`InvalidInput` unless 0 ≤ from_step ≤ to_step and from_step ≤ the last recorded step."""
    where = ("query", "from_step")
    if from_step < 0:
        raise InvalidInput(f"from_step must be >= 0 (0 is the rest pose), got {from_step}", where)
    if to_step is not None and to_step < from_step:
        raise InvalidInput(
            f"to_step ({to_step}) must be >= from_step ({from_step})", ("query", "to_step")
        )
    if from_step > record.steps_done:
        raise InvalidInput(
            f"from_step {from_step} is past the last recorded step of session {record.id} "
            f"(steps 0..{record.steps_done} are recorded)",
            where,
        )


def session_pose_frames(
    storage: Storage, record: SessionRecord, from_step: int, to_step: int | None
) -> PoseFrames | None:
    """The stored frames of steps `from_step`..`to_step` (None for a range with none yet);
    `NotFound` for a rig session, `InvalidInput` for a bad range."""
    if record.backend == "rig":
        raise NotFound(no_poses_message(record))
    checked_range(record, from_step, to_step)
    return storage.pose_frames(record.id, from_step, to_step)


def session_pose_blob(
    storage: Storage, record: SessionRecord, from_step: int, to_step: int | None
) -> bytes | None:
    """`session_pose_frames` as the stored blob (`exploration.recording`'s npz)."""
    if record.backend == "rig":
        raise NotFound(no_poses_message(record))
    checked_range(record, from_step, to_step)
    return storage.pose_blob(record.id, from_step, to_step)
