"""The service's parts on their own: frame bus, storage, settings, command line."""

from __future__ import annotations

import json
import sqlite3
import threading
import time

import numpy as np
import pytest

from server import session_analysis as analysis
from server.cli import build_parser
from server.frames import Frame, FrameBus
from server.settings import Settings
from server.storage import SCHEMA, SessionRecord, StepArrays, Storage, StoredStep


def frame(session_id: str, step: int) -> Frame:
    return Frame.of(
        session_id,
        step,
        0.1 * step,
        sensors=np.full(4, float(step)),
        motors=np.zeros(2),
        stats={"tipi": float("nan")},
        com_position_m=np.zeros(3),
        voxel_position_m=np.zeros((5, 3)),
        voxel_orientation=np.zeros((5, 4)),
    )


def test_a_subscriber_gets_the_newest_frame_never_a_backlog():
    bus = FrameBus()
    subscription = bus.subscribe("a")
    for step in range(1, 1001):
        bus.publish(frame("a", step))
    bus.publish(frame("b", 1))

    frames = subscription.wait(0)

    assert [f.step for f in frames] == [1000]
    assert subscription.wait(0) == []
    assert bus.latest("a").step == 1000


def test_a_subscriber_of_all_sessions_gets_one_frame_per_session():
    bus = FrameBus()
    bus.publish(frame("a", 1))
    bus.publish(frame("a", 2))
    bus.publish(frame("b", 7))

    frames = bus.subscribe().wait(0)

    assert sorted((f.session_id, f.step) for f in frames) == [("a", 2), ("b", 7)]


def test_wait_wakes_on_publish_and_times_out_without_one():
    bus = FrameBus()
    subscription = bus.subscribe("a")
    publisher = threading.Timer(0.05, bus.publish, args=(frame("a", 1),))
    publisher.start()

    assert [f.step for f in subscription.wait(10.0)] == [1]
    started = time.monotonic()
    assert subscription.wait(0.05) == []
    assert time.monotonic() - started >= 0.05


def test_frames_are_read_only_copies_and_json_has_no_nan():
    sensors = np.ones(4)
    made = Frame.of(
        "a",
        1,
        0.1,
        sensors=sensors,
        motors=np.zeros(2),
        stats={"tipi": np.nan},
        com_position_m=np.zeros(3),
        voxel_position_m=np.zeros((2, 3)),
        voxel_orientation=np.zeros((2, 4)),
    )
    sensors[0] = 5.0

    assert made.sensors[0] == 1.0
    with pytest.raises(ValueError):
        made.sensors[0] = 2.0
    message = made.to_json(voxels=True)
    assert message["stats"] == {"tipi": None}
    assert message["voxel_position_m"] == [[0.0, 0.0, 0.0]] * 2
    assert "voxel_position_m" not in made.to_json()


def test_a_frames_json_text_is_its_json_encoded_once_with_non_finite_numbers_as_null():
    made = Frame.of(
        "a",
        3,
        0.3,
        sensors=[1.0, np.inf],
        motors=np.zeros(2),
        stats={"tipi": np.nan},
        com_position_m=[0.0, -np.inf, 1.0],
        voxel_position_m=[[np.nan, 1.0, 2.0]],
        voxel_orientation=np.ones((1, 4)),
    )

    plain, voxels = made.json_text(), made.json_text(voxels=True)

    assert json.loads(plain) == made.to_json() and json.loads(voxels) == made.to_json(True)
    assert json.loads(plain)["sensors"] == [1.0, None] and "NaN" not in voxels
    assert json.loads(voxels)["voxel_position_m"] == [[None, 1.0, 2.0]]
    assert made.json_text() is plain and made.json_text(voxels=True) is voxels  # cached


def test_bus_listeners_are_called_after_each_publish_until_stopped():
    bus = FrameBus()
    heard: list[tuple[int, int | None]] = []
    stop = bus.listen(lambda f: heard.append((f.step, bus.latest("a").step)))
    bus.publish(frame("a", 1))
    bus.publish(frame("a", 2))
    stop()
    bus.publish(frame("a", 3))

    assert heard == [(1, 1), (2, 2)]  # the frame is the newest on the bus when it is heard


def test_storage_keeps_steps_exactly_and_in_order(tmp_path):
    storage = Storage(tmp_path / "db.sqlite3")
    storage.add_session(
        SessionRecord(
            "s", "inchworm", "sim", "tipi", "created", "", {}, 1, 0, "t", "t", None, None, [], []
        )
    )
    rng = np.random.default_rng(0)
    written = [
        StoredStep(
            k,
            0.1 * k,
            rng.normal(size=3),
            rng.normal(size=6),
            rng.normal(size=6),
            {"tipi": float(k)},
            rng.normal(size=3),
            {"actuation_amplitude": 0.2},
        )
        for k in range(1, 6)
    ]
    for step in written:
        storage.append_step("s", step, {"calls": step.step})

    read = Storage(tmp_path / "db.sqlite3").steps("s")

    assert [s.step for s in read] == [1, 2, 3, 4, 5]
    for got, expected in zip(read, written, strict=True):
        assert np.array_equal(got.motors, expected.motors)
        assert np.array_equal(got.sensors, expected.sensors)
        assert np.array_equal(got.com_position_m, expected.com_position_m)
        assert got.body_params == expected.body_params
    assert storage.controller_state("s") == {"calls": 5}
    assert storage.session("s").steps_done == 5
    storage.close()


def test_settings_come_from_voxplore_environment_variables(monkeypatch, tmp_path):
    monkeypatch.setenv("VOXPLORE_PORT", "9123")
    monkeypatch.setenv("VOXPLORE_DATA_DIR", str(tmp_path))
    monkeypatch.setenv("VOXPLORE_API_TOKEN", "t")
    monkeypatch.setenv("VOXPLORE_MAX_RUNNING_SESSIONS", "3")

    settings = Settings()

    assert settings.host == "127.0.0.1"
    assert (settings.port, settings.data_dir, settings.max_running_sessions) == (9123, tmp_path, 3)
    assert settings.api_token.get_secret_value() == "t"
    assert settings.cors_origins == []


def test_the_command_line_has_serve_beside_simulate():
    parser = build_parser()

    serve = parser.parse_args(["serve", "--port", "8001", "--data-dir", "runs"])

    assert (serve.port, serve.data_dir, serve.host) == (8001, "runs", None)
    assert parser.parse_args(["simulate"]).command == "simulate"


def test_pattern_travel_is_the_com_distance_per_whole_cycle():
    # A period-4 motor cycle repeated 5 times while the COM moves 1 cm per step along x.
    cycle = np.array([[1, -1], [1, 1], [-1, 1], [-1, -1]], dtype=float) * 0.5
    motors = np.tile(cycle, (5, 1))
    n_steps = len(motors)
    com = np.column_stack([0.01 * np.arange(1, n_steps + 1), np.zeros(n_steps), np.zeros(n_steps)])
    rng = np.random.default_rng(1)
    steps = StepArrays(
        step=np.arange(1, n_steps + 1),
        time_s=0.1 * np.arange(1, n_steps + 1),
        motors=motors,
        sensors=rng.normal(size=(n_steps, 3)),
        controller_input=np.zeros((n_steps, 3)),
        com_position_m=com,
        stats=[{"tipi": 0.5}] * n_steps,
    )

    report = analysis.analyse(steps, start_com_m=[0.0, 0.0, 0.0])

    assert report.travel_distance_m == pytest.approx(0.01 * n_steps)
    assert report.pattern_count == 1
    pattern = report.patterns[0]
    assert pattern.period == 4 and pattern.total_cycles == 5
    assert pattern.occurrences[0].start_step == 1 and pattern.occurrences[0].end_step == 21
    assert pattern.travel_per_cycle_m == pytest.approx(0.04)


def test_the_analysis_says_when_the_robot_fell_over():
    n_steps = 12
    upright, on_side = [0.0, 0.0, 1.0], [0.0, 1.0, 0.1]
    accelerations = np.array([upright] * 7 + [on_side] * 5)
    steps = StepArrays(
        step=np.arange(1, n_steps + 1),
        time_s=2.0 * np.arange(1, n_steps + 1),
        motors=np.zeros((n_steps, 3)),
        sensors=np.hstack([accelerations, np.zeros((n_steps, 3))]),
        controller_input=np.zeros((n_steps, 6)),
        com_position_m=np.zeros((n_steps, 3)),
        stats=[{}] * n_steps,
    )
    units = ["g", "g", "g", "1", "1", "1"]
    assert analysis.analyse(steps, [0.0, 0.0, 0.0], units).fell_over_step == 8
    assert analysis.analyse(steps, [0.0, 0.0, 0.0], ["1"] * 6).fell_over_step is None


def test_a_database_made_before_sessions_had_a_fall_gets_the_column_on_open(tmp_path):
    path = tmp_path / "db.sqlite3"
    connection = sqlite3.connect(path)
    # The sessions table as it was created before `fell_over_step` (one row in it).
    connection.executescript(SCHEMA.replace(",\n    fell_over_step INTEGER", ""))
    columns = [row[1] for row in connection.execute("PRAGMA table_info(sessions)")]
    assert "fell_over_step" not in columns
    connection.execute(
        "INSERT INTO sessions (id, robot, backend, controller, state, message, parameters, "
        "seed, created_at, updated_at, sensor_channels, motor_channels) "
        "VALUES ('old', 'inchworm', 'sim', 'tipi', 'finished', 'done', '{}', 1, 't', 't', "
        "'[]', '[]')"
    )
    connection.commit()
    connection.close()
    storage = Storage(path)
    old = storage.session("old")
    assert old is not None and old.fell_over_step is None and old.status_message == "done"
    storage.update_session("old", fell_over_step=4)
    fallen = storage.session("old")
    assert fallen is not None and fallen.fell_over_step == 4
    assert fallen.status_message.startswith("done ⚠ fell over at step 4")
    storage.close()


def test_a_frame_carries_the_fall_into_its_json():
    def frame(fell_over_step):
        return Frame.of(
            "a",
            5,
            10.0,
            sensors=np.zeros(3),
            motors=np.zeros(1),
            com_position_m=np.zeros(3),
            voxel_position_m=np.zeros((0, 3)),
            voxel_orientation=np.zeros((0, 4)),
            fell_over_step=fell_over_step,
        )

    assert frame(None).to_json()["fell_over_step"] is None
    assert json.loads(frame(3).json_text())["fell_over_step"] == 3
