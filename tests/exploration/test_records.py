"""The recorded-run format (`exploration.records`): what is written is read back bit for bit,
columns are named from the channel tables, and files that are not runs are refused clearly."""

from __future__ import annotations

import csv
import io
import json

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from exploration.records import (
    FORMAT_NAME,
    RecordError,
    RunRecord,
    read_parquet,
    run_metadata,
    step_columns,
    to_csv,
    to_parquet,
)

SENSORS = (
    ("acceleration x", "g", -4.0, 4.0),
    ("acceleration z", "g", -4.0, 4.0),
    ("strain rear", "1", -0.5, 0.5),
)
MOTORS = (("rear", "1", -1.0, 1.0), ("front", "1", -1.0, 1.0))


def recorded_run(n_steps: int = 13, seed: int = 4) -> RunRecord:
    """A run with random values everywhere, NaNs in one statistic and channel tables."""
    rng = np.random.default_rng(seed)
    prediction_error = rng.normal(size=n_steps)
    prediction_error[::4] = np.nan
    return RunRecord(
        params={
            "robot": "inchworm",
            "seed": seed,
            "controller": "tipi",
            "steps": n_steps,
            "eps_c": 2.5,
            "sensor_reduction": "mean",
            "wall_time_s": 1.25,
        },
        step=np.arange(1, n_steps + 1),
        time_s=0.5 * np.arange(1, n_steps + 1),
        motors=rng.uniform(-1, 1, (n_steps, 2)),
        sensors=rng.normal(size=(n_steps, 3)),
        controller_input=rng.normal(size=(n_steps, 3)),
        com_position_m=rng.normal(scale=1e-2, size=(n_steps, 3)),
        stats={"tipi": rng.normal(size=n_steps), "prediction_error": prediction_error},
        start_com_position_m=np.array([0.055, 0.01, 0.005]),
        sensor_channels=SENSORS,
        motor_channels=MOTORS,
    )


def same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.dtype == b.dtype and a.shape == b.shape and a.tobytes() == b.tobytes()


def test_a_record_round_trips_through_parquet_bit_for_bit():
    record = recorded_run()
    back = read_parquet(to_parquet(record))

    for name in ("step", "time_s", "motors", "sensors", "controller_input", "com_position_m"):
        assert same_bits(getattr(back, name), getattr(record, name)), name
    assert back.stats.keys() == record.stats.keys()
    for name, values in record.stats.items():
        assert same_bits(back.stats[name], values), name
    assert same_bits(back.start_com_position_m, record.start_com_position_m)
    assert back.params == record.params
    assert back.sensor_channels == SENSORS and back.motor_channels == MOTORS
    assert run_metadata(back) == run_metadata(record)


def test_a_parquet_file_round_trips_from_a_path(tmp_path):
    record = recorded_run(n_steps=5)
    (tmp_path / "run.parquet").write_bytes(to_parquet(record))
    back = read_parquet(tmp_path / "run.parquet")
    assert same_bits(back.motors, record.motors) and back.params == record.params


def test_columns_are_named_from_the_channel_tables_in_export_order():
    columns = list(step_columns(recorded_run()))
    assert columns == [
        "step",
        "time_s",
        "com_x_m",
        "com_y_m",
        "com_z_m",
        "motor rear",
        "motor front",
        "sensor acceleration x [g]",
        "sensor acceleration z [g]",
        "sensor strain rear [1]",
        "input acceleration x",
        "input acceleration z",
        "input strain rear",
        "stat prediction_error",
        "stat tipi",
    ]


def test_the_parquet_file_describes_itself_in_its_key_value_metadata():
    record = recorded_run()
    table = pq.read_table(io.BytesIO(to_parquet(record)))
    metadata = json.loads(table.schema.metadata[FORMAT_NAME.encode()])
    assert metadata == {
        "format": "voxplore.run",
        "version": 1,
        "robot": "inchworm",
        "seed": 4,
        "controller": "tipi",
        "wall_time_s": 1.25,
        "session_id": None,
        "backend": None,
        "parameters": {"steps": 13, "eps_c": 2.5, "sensor_reduction": "mean"},
        "sensor_channels": [list(row) for row in SENSORS],
        "motor_channels": [list(row) for row in MOTORS],
        "start_com_position_m": [0.055, 0.01, 0.005],
        "stat_names": ["prediction_error", "tipi"],
    }
    assert table.schema.field("step").type == pa.int64()
    assert table.column("sensor strain rear [1]").to_pylist() == record.sensors[:, 2].tolist()


def test_csv_has_the_same_columns_and_values_as_parquet():
    record = recorded_run(n_steps=6)
    rows = list(csv.reader(io.StringIO(to_csv(record))))
    assert rows[0] == list(step_columns(record))
    assert [float(row[5]) for row in rows[1:]] == record.motors[:, 0].tolist()
    assert [int(row[0]) for row in rows[1:]] == record.step.tolist()


def test_an_empty_run_round_trips_with_its_channels():
    record = RunRecord(
        params={"robot": "legged"},
        step=np.zeros(0, dtype=np.int64),
        time_s=np.zeros(0),
        motors=np.zeros((0, 2)),
        sensors=np.zeros((0, 3)),
        controller_input=np.zeros((0, 3)),
        com_position_m=np.zeros((0, 3)),
        start_com_position_m=np.full(3, np.nan),
        sensor_channels=SENSORS,
        motor_channels=MOTORS,
    )
    back = read_parquet(to_parquet(record))
    assert back.n_steps == 0 and back.motors.shape == (0, 2) and back.sensors.shape == (0, 3)
    assert np.all(np.isnan(back.start_com_position_m))
    assert back.params == {"robot": "legged"}


def test_channels_nobody_named_are_numbered():
    record = RunRecord(
        params={},
        step=np.arange(1, 3),
        time_s=np.ones(2),
        motors=np.ones((2, 2)),
        sensors=np.ones((2, 1)),
        controller_input=np.ones((2, 1)),
        com_position_m=np.zeros((2, 3)),
    )
    assert list(step_columns(record))[5:] == ["motor 0", "motor 1", "sensor 0", "input 0"]
    assert read_parquet(to_parquet(record)).motor_channels[1][0] == "1"


def test_arrays_that_do_not_fit_the_channel_tables_are_refused():
    with pytest.raises(RecordError, match=r"motors has shape \(13, 2\), expected \(13, 3\)"):
        RunRecord(**{**recorded_run().__dict__, "motor_channels": (*MOTORS, ("mid", "1", -1, 1))})


def test_a_parquet_file_without_voxplore_metadata_is_refused():
    buffer = io.BytesIO()
    pq.write_table(pa.table({"step": [1, 2], "motor_0": [0.1, 0.2]}), buffer)
    with pytest.raises(RecordError, match=r"no `voxplore\.run` metadata"):
        read_parquet(buffer.getvalue())


def test_bytes_that_are_not_parquet_are_refused():
    with pytest.raises(RecordError, match="cannot read the Parquet data"):
        read_parquet(b"step,time_s\n1,0.5\n")


def test_a_missing_column_is_named():
    record = recorded_run(n_steps=3)
    table = pq.read_table(io.BytesIO(to_parquet(record)))
    buffer = io.BytesIO()
    pq.write_table(table.drop_columns(["motor front"]), buffer)
    with pytest.raises(RecordError, match="lacks the column 'motor front'"):
        read_parquet(buffer.getvalue())


def test_a_later_format_version_is_refused():
    record = recorded_run(n_steps=3)
    table = pq.read_table(io.BytesIO(to_parquet(record)))
    metadata = json.loads(table.schema.metadata[FORMAT_NAME.encode()]) | {"version": 99}
    buffer = io.BytesIO()
    pq.write_table(table.replace_schema_metadata({FORMAT_NAME: json.dumps(metadata)}), buffer)
    with pytest.raises(RecordError, match="format version 99"):
        read_parquet(buffer.getvalue())
