"""The recorded-run format: one exploration's settings and per-step series, one schema for the
batch pipeline's run directories and the service's exports.

    record = RunRecord(params={...}, step=..., motors=..., sensor_channels=body.sensor_channels,
                       motor_channels=body.motor_channels, ...)
    data = to_parquet(record)            # self-describing: the metadata rides in the file
    assert read_parquet(data).params == record.params
    text = to_csv(record)                # the same columns, no metadata

The steps table has one row per control step and these columns, in this order:

    step                        1-based step number (int64)
    time_s                      body time at the end of the step (s)
    com_x_m, com_y_m, com_z_m   centre of mass at the end of the step (m)
    motor <name>                motor command, in [−1, 1], one per motor channel
    sensor <name> [<unit>]      sensor reading in physical units, one per sensor channel
    input <name>                the scaled value of that sensor the controller saw
    stat <name>                 a controller statistic (NaN where it reported none)

Every value but `step` is float64. A Parquet file also carries the run's metadata as JSON under
the key `voxplore.run` of its key-value metadata (`run_metadata` says which keys), so an exported
`.parquet` file can be analysed without anything else.
"""

from __future__ import annotations

import csv
import io
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from exploration.body import Channel

FORMAT_NAME = "voxplore.run"
"""The `format` of the metadata, and its key in a Parquet file's key-value metadata."""

FORMAT_VERSION = 1
"""Version of this schema; a reader refuses files of a later one."""

METADATA_KEYS: tuple[str, ...] = (
    "robot",
    "seed",
    "controller",
    "wall_time_s",
    "session_id",
    "backend",
)
"""Settings of `RunRecord.params` that the metadata holds at its top level (null when absent);
every other setting goes into its `parameters`."""

COM_COLUMNS: tuple[str, ...] = ("com_x_m", "com_y_m", "com_z_m")
STAT_PREFIX = "stat "


class RecordError(ValueError):
    """A recorded run that cannot be written or read; the message says what is wrong."""


@dataclass(frozen=True, eq=False)
class RunRecord:
    """One exploration: its settings, its channel tables and its per-step series.

    Attributes:
        params: JSON-able settings of the run, flat: `robot` (a built-in name, a VoxCAD path or
            the service's name of an uploaded robot), `seed`, `controller`, every
            `ExplorationParameters` field, what the run learnt about itself (`wall_time_s`) and,
            for a service session, `session_id` and `backend`. A partial set is fine.
        step: (n_steps,) 1-based step numbers.
        time_s: (n_steps,) body time at the end of each step (s).
        motors: (n_steps, n_motors) motor command of each step, in [−1, 1].
        sensors: (n_steps, n_sensors) sensor vector at the end of each step (physical units).
        controller_input: (n_steps, n_sensors) scaled sensors the controller saw before acting.
        com_position_m: (n_steps, 3) centre of mass at the end of each step (m).
        stats: controller statistics per step, name -> (n_steps,) array.
        start_com_position_m: (3,) centre of mass at reset, before the first step (m); NaN when
            not known.
        sensor_channels: (name, unit, low, high) of each sensor column; left empty, channels
            named by their index ("0", "1", ...) with no unit and NaN bounds.
        motor_channels: (name, unit, low, high) of each motor column; the same default.
        poses: the run's voxel pose frames as one `exploration.recording` blob (the rest pose
            as step 0, then every step's frames), None when the run recorded none (a rig run,
            or a service export, which has them under `GET /sessions/{id}/recording`).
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
    sensor_channels: tuple[Channel, ...] = ()
    motor_channels: tuple[Channel, ...] = ()
    poses: bytes | None = None

    def __post_init__(self) -> None:
        for name in ("motors", "sensors", "controller_input", "com_position_m"):
            if np.ndim(getattr(self, name)) != 2:
                raise RecordError(f"{name} must be a (n_steps, n) array")
        if not self.sensor_channels:
            object.__setattr__(self, "sensor_channels", unnamed_channels(self.sensors.shape[1]))
        if not self.motor_channels:
            object.__setattr__(self, "motor_channels", unnamed_channels(self.motors.shape[1]))
        object.__setattr__(self, "sensor_channels", _channel_table(self.sensor_channels))
        object.__setattr__(self, "motor_channels", _channel_table(self.motor_channels))
        n_steps = len(self.step)
        shapes = {
            "time_s": (np.shape(self.time_s), (n_steps,)),
            "motors": (self.motors.shape, (n_steps, len(self.motor_channels))),
            "sensors": (self.sensors.shape, (n_steps, len(self.sensor_channels))),
            "controller_input": (self.controller_input.shape, (n_steps, len(self.sensor_channels))),
            "com_position_m": (self.com_position_m.shape, (n_steps, 3)),
            "start_com_position_m": (np.shape(self.start_com_position_m), (3,)),
        } | {f"stats[{name!r}]": (np.shape(v), (n_steps,)) for name, v in self.stats.items()}
        for name, (shape, expected) in shapes.items():
            if tuple(shape) != expected:
                raise RecordError(
                    f"{name} has shape {tuple(shape)}, expected {expected} "
                    "(one row per step, one column per channel)"
                )
        for kind, table in (("sensor", self.sensor_channels), ("motor", self.motor_channels)):
            names = [name for name, *_ in table]
            if len(set(names)) != len(names):
                raise RecordError(f"the {kind} channel names repeat: {names}")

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


def unnamed_channels(count: int) -> tuple[Channel, ...]:
    """A channel table for `count` channels nobody named: "0", "1", ..., no unit, NaN bounds."""
    return tuple((str(index), "", math.nan, math.nan) for index in range(count))


# --- column names -------------------------------------------------------------------------------


def motor_column(name: str) -> str:
    """The column of a motor channel: `motor <name>`."""
    return f"motor {name}"


def sensor_column(name: str, unit: str) -> str:
    """The column of a sensor channel: `sensor <name> [<unit>]` (no brackets without a unit)."""
    return f"sensor {name} [{unit}]" if unit else f"sensor {name}"


def input_column(name: str) -> str:
    """The column of the scaled sensor the controller saw: `input <name>`."""
    return f"input {name}"


def stat_column(name: str) -> str:
    """The column of a controller statistic: `stat <name>`."""
    return f"{STAT_PREFIX}{name}"


def step_columns(record: RunRecord) -> dict[str, np.ndarray]:
    """The steps table of `record`: named columns in export order (see the module docstring)."""
    columns: dict[str, np.ndarray] = {
        "step": np.asarray(record.step, dtype=np.int64),
        "time_s": np.asarray(record.time_s, dtype=np.float64),
    }
    for axis, name in enumerate(COM_COLUMNS):
        columns[name] = _floats(record.com_position_m[:, axis])
    for index, (name, *_) in enumerate(record.motor_channels):
        columns[motor_column(name)] = _floats(record.motors[:, index])
    for index, (name, unit, *_) in enumerate(record.sensor_channels):
        columns[sensor_column(name, unit)] = _floats(record.sensors[:, index])
    for index, (name, *_) in enumerate(record.sensor_channels):
        columns[input_column(name)] = _floats(record.controller_input[:, index])
    for name in sorted(record.stats):
        columns[stat_column(name)] = _floats(record.stats[name])
    return columns


# --- metadata -----------------------------------------------------------------------------------


def run_metadata(record: RunRecord) -> dict[str, Any]:
    """The run's metadata as JSON-able values (what a Parquet file and `params.json` hold).

    Keys: `format` ("voxplore.run"), `version`, `robot`, `seed`, `controller`, `wall_time_s`,
    `session_id`, `backend` (each null when the run did not say), `parameters` (every other
    setting of `params`, e.g. the `ExplorationParameters` fields), `sensor_channels` and
    `motor_channels` (rows `[name, unit, low, high]`, null bounds where not known),
    `start_com_position_m` ([x, y, z] in m, null where not known) and `stat_names`.
    """
    params = dict(record.params)
    metadata: dict[str, Any] = {"format": FORMAT_NAME, "version": FORMAT_VERSION}
    metadata |= {key: params.pop(key, None) for key in METADATA_KEYS}
    metadata["parameters"] = params
    metadata["sensor_channels"] = [_channel_json(row) for row in record.sensor_channels]
    metadata["motor_channels"] = [_channel_json(row) for row in record.motor_channels]
    metadata["start_com_position_m"] = [_json_float(v) for v in record.start_com_position_m]
    metadata["stat_names"] = sorted(record.stats)
    return metadata


def metadata_json(record: RunRecord, indent: int | None = None) -> str:
    """`run_metadata` as strict JSON text; `RecordError` if a setting is not JSON-able."""
    try:
        return json.dumps(run_metadata(record), indent=indent, allow_nan=False)
    except (TypeError, ValueError) as error:
        raise RecordError(f"the run's settings cannot be written as JSON: {error}") from None


def params_from_metadata(metadata: dict[str, Any]) -> dict[str, Any]:
    """The flat `RunRecord.params` of a metadata dict (top-level keys that are null dropped)."""
    parameters = metadata.get("parameters") or {}
    if not isinstance(parameters, dict):
        raise RecordError("the run's metadata has a `parameters` that is not an object")
    top = {key: metadata[key] for key in METADATA_KEYS if metadata.get(key) is not None}
    return dict(parameters) | top


# --- Parquet and CSV ----------------------------------------------------------------------------


def to_parquet(record: RunRecord) -> bytes:
    """A Parquet file's bytes: the steps table, with the metadata under `voxplore.run`."""
    table = pa.table({name: pa.array(values) for name, values in step_columns(record).items()})
    table = table.replace_schema_metadata({FORMAT_NAME: metadata_json(record)})
    buffer = io.BytesIO()
    pq.write_table(table, buffer)
    return buffer.getvalue()


def to_csv(record: RunRecord) -> str:
    """The steps table as CSV text with a header row, floats at full (round-trip) precision.
    It carries no metadata (`read_parquet` reads Parquet only)."""
    columns = step_columns(record)
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(columns)
    for row in zip(*(column.tolist() for column in columns.values()), strict=True):
        writer.writerow(row)
    return buffer.getvalue()


def read_parquet(source: Path | bytes) -> RunRecord:
    """The run of a Parquet file written by `to_parquet` (a path or the file's bytes).

    Raises `RecordError` when it cannot be read, has no voxplore metadata, or lacks a column.
    """
    where = str(source) if isinstance(source, Path) else "the Parquet data"
    try:
        table = pq.read_table(source if isinstance(source, Path) else io.BytesIO(source))
    except (OSError, ValueError, pa.ArrowException) as error:
        raise RecordError(f"cannot read {where} as Parquet: {error}") from None
    raw = (table.schema.metadata or {}).get(FORMAT_NAME.encode())
    if raw is None:
        raise RecordError(
            f"cannot read {where}: it has no `{FORMAT_NAME}` metadata, so it is not a run "
            "written by `voxplore explore` or exported by the service (GET .../steps.parquet); "
            "a run directory of an older voxplore (columns motor_0, ...) must be explored again"
        )
    try:
        metadata = json.loads(raw)
    except ValueError as error:
        raise RecordError(f"cannot read the metadata of {where}: {error}") from None
    if not isinstance(metadata, dict) or metadata.get("format") != FORMAT_NAME:
        raise RecordError(f"cannot read {where}: its metadata is not a {FORMAT_NAME} object")
    version = metadata.get("version")
    if not isinstance(version, int) or version > FORMAT_VERSION:
        raise RecordError(
            f"cannot read {where}: format version {version!r}; this voxplore reads up to "
            f"{FORMAT_VERSION} (update voxplore)"
        )
    columns = {name: table.column(name).to_numpy() for name in table.column_names}
    try:
        return _record(metadata, columns)
    except KeyError as error:
        raise RecordError(f"{where} lacks the column {error}") from None
    except (TypeError, ValueError) as error:
        raise RecordError(f"cannot read {where}: {error}") from None


def _record(metadata: dict[str, Any], columns: dict[str, np.ndarray]) -> RunRecord:
    sensor_channels = _channel_table(metadata.get("sensor_channels") or ())
    motor_channels = _channel_table(metadata.get("motor_channels") or ())
    n_rows = len(columns["step"])

    def floats(name: str) -> np.ndarray:
        return np.asarray(columns[name], dtype=np.float64).reshape(n_rows)

    def matrix(names: list[str]) -> np.ndarray:
        return np.column_stack([floats(n) for n in names]) if names else np.zeros((n_rows, 0))

    start = [math.nan if v is None else v for v in metadata.get("start_com_position_m") or []]
    return RunRecord(
        params=params_from_metadata(metadata),
        step=np.asarray(columns["step"], dtype=np.int64).reshape(n_rows),
        time_s=floats("time_s"),
        motors=matrix([motor_column(name) for name, *_ in motor_channels]),
        sensors=matrix([sensor_column(name, unit) for name, unit, *_ in sensor_channels]),
        controller_input=matrix([input_column(name) for name, *_ in sensor_channels]),
        com_position_m=matrix(list(COM_COLUMNS)),
        stats={
            name.removeprefix(STAT_PREFIX): floats(name)
            for name in columns
            if name.startswith(STAT_PREFIX)
        },
        start_com_position_m=np.asarray(start or [math.nan] * 3, dtype=np.float64),
        sensor_channels=sensor_channels,
        motor_channels=motor_channels,
    )


# --- helpers ------------------------------------------------------------------------------------


def _floats(values: Any) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64)


def _channel_table(rows: Any) -> tuple[Channel, ...]:
    """Channel rows as (name, unit, low, high) tuples (from tuples, lists or JSON rows)."""
    table = []
    for row in rows:
        if not isinstance(row, list | tuple) or len(row) != 4:
            raise RecordError(f"a channel row must be [name, unit, low, high], got {row!r}")
        name, unit, low, high = row
        if not isinstance(name, str) or not isinstance(unit, str):
            raise RecordError(f"a channel's name and unit must be text, got {row!r}")
        table.append((name, unit, _float_or_nan(low), _float_or_nan(high)))
    return tuple(table)


def _float_or_nan(value: Any) -> float:
    return math.nan if value is None else float(value)


def _json_float(value: Any) -> float | None:
    value = float(value)
    return value if math.isfinite(value) else None


def _channel_json(row: Channel) -> list[Any]:
    name, unit, low, high = row
    return [name, unit, _json_float(low), _json_float(high)]
