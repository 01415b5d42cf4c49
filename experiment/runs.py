"""Run directories: one recorded exploration on disk, written by `explore`, read by `analyse`.

Layout::

    RUN_DIR/
        steps.parquet    the recorded run in the one format of `exploration.records`: one row
                         per control step (step, time_s, com_*_m, motor <name>,
                         sensor <name> [unit], input <name>, stat <name>) and the run's metadata
                         (robot, seed, controller, parameters, channel tables, COM at reset,
                         wall time) in the file's key-value metadata
        params.json      a human-readable copy of that metadata (not read back)

`read_run` also reads a `.parquet` file exported by the service
(`GET /sessions/{id}/steps.parquet`): it is the same format.
"""

from __future__ import annotations

from pathlib import Path

from exploration.records import RecordError, RunRecord, metadata_json, read_parquet, to_parquet

__all__ = ["PARAMS_FILE", "STEPS_FILE", "RunDirError", "RunRecord", "read_run", "write_run"]

PARAMS_FILE = "params.json"
STEPS_FILE = "steps.parquet"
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
        return read_parquet(steps)
    except RecordError as error:
        raise RunDirError(f"cannot read the run in {path}: {error}") from None
