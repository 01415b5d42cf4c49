"""A stored session as a recorded run (`exploration.records`), for the CSV and Parquet exports.

The exports are the one recorded-run format of the batch pipeline's run directories: columns
`step`, `time_s`, `com_x_m`, `com_y_m`, `com_z_m`, then `motor <name>`, `sensor <name> [unit]`,
`input <name>` (the scaled value the controller saw) and `stat <name>`, named from the session's
channel tables. The Parquet file also carries the session's metadata (robot, seed, controller,
parameters, channel tables, COM at reset, session id, backend), so `voxplore analyse` reads it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from exploration.body import Channel
from exploration.records import RunRecord, to_csv, to_parquet
from server.records import SessionRecord, StepArrays

__all__ = ["run_record", "to_csv", "to_parquet"]


def run_record(session: SessionRecord, steps: StepArrays) -> RunRecord:
    """The session and its recorded steps as one `RunRecord`."""
    n_steps = len(steps.step)
    n_sensors, n_motors = len(session.sensor_channels), len(session.motor_channels)
    names = sorted({name for stats in steps.stats for name in stats})
    start = session.start_com_m if session.start_com_m is not None else [math.nan] * 3
    return RunRecord(
        params={
            "robot": session.robot,
            "seed": session.seed,
            "controller": session.controller,
            **session.parameters,
            "sensor_scale": session.sensor_scale,
            "session_id": session.id,
            "backend": session.backend,
        },
        step=steps.step,
        time_s=steps.time_s,
        motors=steps.motors.reshape(n_steps, n_motors),
        sensors=steps.sensors.reshape(n_steps, n_sensors),
        controller_input=steps.controller_input.reshape(n_steps, n_sensors),
        com_position_m=steps.com_position_m.reshape(n_steps, 3),
        stats={
            name: np.array([s.get(name, np.nan) for s in steps.stats], dtype=np.float64)
            for name in names
        },
        start_com_position_m=np.asarray(start, dtype=np.float64),
        sensor_channels=_channels(session.sensor_channels),
        motor_channels=_channels(session.motor_channels),
    )


def _channels(rows: list[list[Any]]) -> tuple[Channel, ...]:
    """Stored channel rows (lists, from JSON) as the (name, unit, low, high) tuples of a table."""
    return tuple((str(name), str(unit), float(low), float(high)) for name, unit, low, high in rows)
