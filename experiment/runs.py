"""Run directories: one recorded exploration on disk, written by `explore`, read by `analyse`.

Layout::

    RUN_DIR/
        params.json      settings of the run (robot, body, controller, noise, scaling), channel
                         names, seed, wall time: everything needed to read or repeat it
        steps.parquet    one row per control step: step, time_s, motor_*, sensor_*, input_*,
                         com_x_m, com_y_m, com_z_m, and the controller's statistics (stat_*)

Physical units throughout (sensors as the body reports them, COM in m); `input_*` are the scaled
values the controller saw.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

PARAMS_FILE = "params.json"
STEPS_FILE = "steps.parquet"


class RunDirError(ValueError):
    """A run directory is missing, incomplete or unreadable."""


@dataclass(frozen=True, eq=False)
class RunRecord:
    """One exploration: its settings and its per-step series.

    Attributes:
        params: JSON-able settings of the run (see `experiment.explore.ExploreSettings.as_dict`),
            plus what the run learnt about itself (wall time, channel names).
        step: (n_steps,) 1-based step numbers.
        time_s: (n_steps,) body time at the end of each step (s).
        motors: (n_steps, n_motors) motor command of each step, in [−1, 1].
        sensors: (n_steps, n_sensors) sensor vector at the end of each step (physical units).
        controller_input: (n_steps, n_sensors) scaled sensors the controller saw before acting.
        com_position_m: (n_steps, 3) centre of mass at the end of each step (m).
        stats: controller statistics per step, name -> (n_steps,) array.
        start_com_position_m: (3,) centre of mass at reset, before the first step (m).
    """

    params: dict[str, Any]
    step: np.ndarray
    time_s: np.ndarray
    motors: np.ndarray
    sensors: np.ndarray
    controller_input: np.ndarray
    com_position_m: np.ndarray
    stats: dict[str, np.ndarray] = field(default_factory=dict)
    start_com_position_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def n_steps(self) -> int:
        """Number of recorded steps."""
        return len(self.step)

    @property
    def tipi(self) -> np.ndarray:
        """(n_steps,) online TiPI estimate (nats); NaN where the controller reports none."""
        return self.stats.get("tipi", np.full(self.n_steps, np.nan))

    def displacement_m(self) -> np.ndarray:
        """(n_steps, 3) centre of mass at the end of each step minus its position at reset (m)."""
        return self.com_position_m - self.start_com_position_m


def write_run(directory: Path, record: RunRecord) -> None:
    """Write `record` into `directory` (created if needed; existing files are replaced)."""
    directory.mkdir(parents=True, exist_ok=True)
    params = dict(record.params)
    params["start_com_position_m"] = record.start_com_position_m.tolist()
    (directory / PARAMS_FILE).write_text(json.dumps(params, indent=2) + "\n")
    columns: dict[str, np.ndarray] = {"step": record.step, "time_s": record.time_s}
    columns |= _matrix_columns("motor", record.motors)
    columns |= _matrix_columns("sensor", record.sensors)
    columns |= _matrix_columns("input", record.controller_input)
    columns |= {f"com_{axis}_m": record.com_position_m[:, i] for i, axis in enumerate("xyz")}
    columns |= {f"stat_{name}": values for name, values in record.stats.items()}
    pq.write_table(pa.table(columns), directory / STEPS_FILE)


def read_run(directory: Path) -> RunRecord:
    """Read the run written by `write_run`; `RunDirError` says what is missing."""
    if not directory.is_dir():
        raise RunDirError(f"no run directory at {directory}; run `voxplore explore` first")
    for name in (PARAMS_FILE, STEPS_FILE):
        if not (directory / name).is_file():
            raise RunDirError(f"{directory} has no {name}; is it a run written by `explore`?")
    try:
        params = json.loads((directory / PARAMS_FILE).read_text())
        table = pq.read_table(directory / STEPS_FILE).to_pydict()
    except (OSError, ValueError, pa.ArrowException) as error:
        raise RunDirError(f"cannot read the run in {directory}: {error}") from None
    columns = {name: np.asarray(values, dtype=np.float64) for name, values in table.items()}
    try:
        return RunRecord(
            params=params,
            step=columns["step"].astype(np.int64),
            time_s=columns["time_s"],
            motors=_matrix("motor", columns),
            sensors=_matrix("sensor", columns),
            controller_input=_matrix("input", columns),
            com_position_m=np.column_stack([columns[f"com_{axis}_m"] for axis in "xyz"]),
            stats={
                name.removeprefix("stat_"): values
                for name, values in columns.items()
                if name.startswith("stat_")
            },
            start_com_position_m=np.asarray(
                params.get("start_com_position_m", np.zeros(3)), dtype=np.float64
            ),
        )
    except KeyError as error:
        raise RunDirError(f"{directory / STEPS_FILE} lacks the column {error}") from None


def _matrix_columns(prefix: str, values: np.ndarray) -> dict[str, np.ndarray]:
    return {f"{prefix}_{i}": values[:, i] for i in range(values.shape[1])}


def _matrix(prefix: str, columns: dict[str, np.ndarray]) -> np.ndarray:
    names = sorted(
        (name for name in columns if name.startswith(f"{prefix}_")),
        key=lambda name: int(name.rsplit("_", 1)[1]),
    )
    if not names:
        raise RunDirError(f"the steps table has no {prefix}_* columns")
    return np.column_stack([columns[name] for name in names])
