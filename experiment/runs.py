"""Run directories: one recorded exploration on disk, written by `explore`, read by `analyse`.

Layout::

    RUN_DIR/
        steps.parquet    the recorded run in the one format of `exploration.records`: one row
                         per control step (step, time_s, com_*_m, motor <name>,
                         sensor <name> [unit], input <name>, stat <name>) and the run's metadata
                         (robot, seed, controller, parameters, channel tables, COM at reset,
                         wall time) in the file's key-value metadata
        params.json      a human-readable copy of that metadata (not read back)
        poses.npz        the voxel pose frames of the run (`exploration.recording`: the rest
                         pose as step 0, then ≥ 10 frames per simulated second of every
                         step), absent for a run that recorded none; `read_pose_frames`

`read_run` also reads a `.parquet` file exported by the service
(`GET /sessions/{id}/steps.parquet`): it is the same format.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from exploration.recording import PoseFrames, decode_frames
from exploration.records import RecordError, RunRecord, metadata_json, read_parquet, to_parquet

__all__ = [
    "PARAMS_FILE",
    "POSES_FILE",
    "STEPS_FILE",
    "RunDirError",
    "RunRecord",
    "read_pose_frames",
    "read_run",
    "write_run",
]

PARAMS_FILE = "params.json"
STEPS_FILE = "steps.parquet"
POSES_FILE = "poses.npz"
PARQUET_SUFFIX = ".parquet"


class RunDirError(ValueError):
    """A run directory or run file is missing, incomplete or unreadable."""


def write_run(directory: Path, record: RunRecord) -> None:
    """Write `record` into `directory` (created if needed; existing files are replaced)."""
    try:
        steps = to_parquet(record)
        params = metadata_json(record, indent=2)
    except RecordError as error:
        raise RunDirError(f"cannot write the run into {directory}: {error}") from None
    directory.mkdir(parents=True, exist_ok=True)
    (directory / STEPS_FILE).write_bytes(steps)
    (directory / PARAMS_FILE).write_text(params + "\n")
    poses = directory / POSES_FILE
    if record.poses is not None:
        poses.write_bytes(record.poses)
    else:
        poses.unlink(missing_ok=True)  # a replaced run must not keep another run's poses


def read_run(path: Path) -> RunRecord:
    """Read a run directory written by `write_run`, or a `.parquet` file exported by the
    service; `RunDirError` says what is missing or wrong."""
    if path.is_dir():
        steps = path / STEPS_FILE
        if not steps.is_file():
            raise RunDirError(f"{path} has no {STEPS_FILE}; is it a run written by `explore`?")
    elif path.is_file():
        if path.suffix.lower() != PARQUET_SUFFIX:
            raise RunDirError(
                f"{path} is neither a run directory nor an exported .parquet file (a CSV export "
                "cannot be analysed: export GET /sessions/{id}/steps.parquet instead)"
            )
        steps = path
    else:
        raise RunDirError(
            f"no run directory or exported .parquet file at {path}; run `voxplore explore` first"
        )
    try:
        record = read_parquet(steps)
    except RecordError as error:
        raise RunDirError(f"cannot read the run in {path}: {error}") from None
    poses = path / POSES_FILE if path.is_dir() else None
    if poses is not None and poses.is_file():
        record = replace(record, poses=poses.read_bytes())
    return record


def read_pose_frames(
    run_dir: Path, from_step: int = 0, to_step: int | None = None
) -> PoseFrames | None:
    """The voxel pose frames of a run directory written by `write_run`, of steps `from_step`
    .. `to_step` (inclusive; None: to the last; 0 is the rest pose), in time order; None when
    the run recorded none or none lie in the range. `RunDirError` for a missing directory or
    an unreadable file."""
    if not run_dir.is_dir():
        raise RunDirError(f"no run directory at {run_dir}; run `voxplore explore` first")
    path = run_dir / POSES_FILE
    if not path.is_file():
        return None
    try:
        frames = decode_frames(path.read_bytes())
    except (OSError, ValueError, KeyError) as error:
        raise RunDirError(f"cannot read the poses in {path}: {error}") from None
    wanted = frames.step >= from_step
    if to_step is not None:
        wanted &= frames.step <= to_step
    return frames.select(wanted) if wanted.any() else None
