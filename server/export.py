"""Recorded steps as a table, one column per channel named from the channel tables.

Columns: `step`, `time_s`, `com_x_m`, `com_y_m`, `com_z_m`, then `motor <name>`,
`sensor <name> [unit]`, `input <name>` (the scaled value the controller saw) and `stat <name>`.
"""

from __future__ import annotations

import csv
import io
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from server.records import SessionRecord, StepArrays


def step_columns(session: SessionRecord, steps: StepArrays) -> dict[str, np.ndarray]:
    """Named columns of every recorded step, in export order."""
    columns: dict[str, np.ndarray] = {
        "step": steps.step,
        "time_s": steps.time_s,
        "com_x_m": steps.com_position_m[:, 0],
        "com_y_m": steps.com_position_m[:, 1],
        "com_z_m": steps.com_position_m[:, 2],
    }
    count = len(steps.step)

    def channels(prefix: str, table: list[list[Any]], values: np.ndarray, unit: bool) -> None:
        for index, (name, channel_unit, *_) in enumerate(table):
            label = f"{prefix} {name} [{channel_unit}]" if unit else f"{prefix} {name}"
            columns[label] = values[:, index] if count else np.zeros(0)

    channels("motor", session.motor_channels, steps.motors, unit=False)
    channels("sensor", session.sensor_channels, steps.sensors, unit=True)
    channels("input", session.sensor_channels, steps.controller_input, unit=False)
    names = sorted({name for stats in steps.stats for name in stats})
    for name in names:
        columns[f"stat {name}"] = np.array([s.get(name, np.nan) for s in steps.stats], dtype=float)
    return columns


def to_csv(columns: dict[str, np.ndarray]) -> str:
    """CSV text with a header row; floats at full (round-trip) precision."""
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(columns)
    for row in zip(*(column.tolist() for column in columns.values()), strict=True):
        writer.writerow(row)
    return buffer.getvalue()


def to_parquet(columns: dict[str, np.ndarray]) -> bytes:
    """A Parquet file's bytes."""
    table = pa.table({name: pa.array(values) for name, values in columns.items()})
    buffer = io.BytesIO()
    pq.write_table(table, buffer)
    return buffer.getvalue()
