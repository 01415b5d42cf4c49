"""Run directories: what is written is read back exactly; broken ones are refused clearly."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from experiment.explore import ExploreSettings
from experiment.runs import PARAMS_FILE, STEPS_FILE, RunDirError, read_run, write_run
from tests.experiment.conftest import motor_run


def test_a_run_directory_round_trips(tmp_path):
    rng = np.random.default_rng(1)
    record = motor_run(rng.uniform(-1, 1, (17, 3)), seed=9)
    record.sensors[:] = rng.normal(size=record.sensors.shape)
    record.controller_input[:] = rng.normal(size=record.sensors.shape)
    record.start_com_position_m[:] = [0.01, -0.02, 0.005]

    write_run(tmp_path / "run", record)
    back = read_run(tmp_path / "run")

    assert back.params | {"start_com_position_m": None} == record.params | {
        "start_com_position_m": None
    }
    for name in ("step", "time_s", "motors", "sensors", "controller_input", "com_position_m"):
        np.testing.assert_array_equal(getattr(back, name), getattr(record, name))
    np.testing.assert_array_equal(back.tipi, record.tipi)
    np.testing.assert_array_equal(back.start_com_position_m, record.start_com_position_m)


def test_explore_settings_round_trip_through_their_dict():
    settings = ExploreSettings(robot="legged", steps=7, seed=3, eps_c=2.5, noise=0.2)
    assert ExploreSettings.from_dict(settings.as_dict() | {"wall_time_s": 1.0}) == settings


def test_a_missing_run_directory_says_what_to_do(tmp_path):
    with pytest.raises(RunDirError, match="voxplore explore"):
        read_run(tmp_path / "nothing-here")


def test_an_incomplete_run_directory_names_the_missing_file(tmp_path):
    write_run(tmp_path / "run", motor_run(np.ones((4, 3))))
    (tmp_path / "run" / STEPS_FILE).unlink()
    with pytest.raises(RunDirError, match=STEPS_FILE):
        read_run(tmp_path / "run")


def test_a_corrupt_steps_file_is_refused(tmp_path):
    write_run(tmp_path / "run", motor_run(np.ones((4, 3))))
    (tmp_path / "run" / STEPS_FILE).write_bytes(b"not parquet")
    with pytest.raises(RunDirError, match="cannot read"):
        read_run(tmp_path / "run")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"robot": "blob"}, "unknown robot"),
        ({"steps": 0}, "steps"),
        ({"eps_c": -1.0}, "eps_c"),
        ({"noise": float("nan")}, "noise"),
        ({"strain_scale": 0.0}, "strain_scale"),
        ({"actuation_amplitude": 1.5}, "actuation_amplitude"),
    ],
)
def test_bad_explore_settings_are_refused_before_running(change, message):
    with pytest.raises(ValueError, match=message):
        ExploreSettings(**change)


def test_the_neutral_start_wires_sensor_i_to_motor_i_the_accelerometer_to_the_cells():
    from experiment.explore import build_exploration

    exploration = build_exploration(ExploreSettings(steps=1, initial_feedback=1.5))
    body = exploration.body
    matrix = exploration.controller.controller.C  # the TiPI controller behind the noise
    assert matrix.shape == (3, 6)
    for motor in range(3):
        (column,) = np.flatnonzero(matrix[motor])
        assert body.sensor_channels[column][0].startswith("acceleration")
        assert column == motor and matrix[motor, column] == 1.5


def test_the_seeded_wave_start_feeds_each_cells_strain_to_that_cell():
    from experiment.explore import build_exploration
    from exploration.loop import initial_controller_matrix

    body = build_exploration(ExploreSettings(steps=1)).body
    n_sensors, n_motors = len(body.sensor_channels), len(body.motor_channels)
    matrix = initial_controller_matrix(n_sensors, n_motors, 1.5, start="seeded_wave")
    for motor, (motor_name, *_) in enumerate(body.motor_channels):
        (column,) = np.flatnonzero(matrix[motor])
        assert body.sensor_channels[column][0] == f"strain {motor_name}"
        assert matrix[motor, column] == 1.5


def test_the_ring_coupling_excites_the_next_cell_and_inhibits_the_previous():
    from exploration.loop import initial_controller_matrix

    ring = initial_controller_matrix(6, 3, 0.0, 1.0, start="seeded_wave")[:, 3:]  # motor x strain
    np.testing.assert_array_equal(ring, [[0, -1, 1], [1, 0, -1], [-1, 1, 0]])
    eigenvalues = np.linalg.eigvals(ring)
    np.testing.assert_allclose(np.sort(np.abs(eigenvalues.imag)), [0, np.sqrt(3), np.sqrt(3)])
    np.testing.assert_allclose(eigenvalues.real, 0, atol=1e-12)


def test_tipi_from_the_ring_start_crawls_and_from_the_strain_identity_start_holds():
    """The seeded-wave control of docs/reproduce.md, at 0.5 s steps (the crawl is
    quasi-static), with the fixed scales it was found with."""
    from experiment.explore import run_exploration

    def travel_mm(rotation):
        settings = ExploreSettings(
            steps=60,
            seed=1,
            control_interval_s=0.5,
            start="seeded_wave",
            sensor_scaling="fixed",
            initial_rotation=rotation,
        )
        record = run_exploration(settings)
        return 1000 * (record.com_position_m[-1, 0] - record.start_com_position_m[0])

    assert abs(travel_mm(1.0)) > 5.0  # ten travelling-wave cycles' worth: ~0.5 mm per cycle
    assert abs(travel_mm(0.0)) < 1.5


def test_a_run_directory_holds_one_self_describing_steps_file(tmp_path):
    record = motor_run(np.ones((4, 3)), seed=6)
    write_run(tmp_path / "run", record)

    exported = tmp_path / "session.parquet"
    exported.write_bytes((tmp_path / "run" / STEPS_FILE).read_bytes())  # as if downloaded

    back = read_run(exported)
    np.testing.assert_array_equal(back.motors, record.motors)
    assert back.params == record.params
    params = json.loads((tmp_path / "run" / PARAMS_FILE).read_text())
    assert params["robot"] == "inchworm" and params["seed"] == 6
    assert params["parameters"] == {"steps": 4, "control_interval_s": 2.0}


def test_the_metadata_reads_back_into_explore_settings(tmp_path):
    settings = ExploreSettings(robot="legged", steps=4, seed=3, eps_c=2.5, noise=0.2)
    record = motor_run(np.ones((4, 3)))
    write_run(tmp_path / "run", replace(record, params=settings.as_dict() | {"wall_time_s": 2.0}))
    assert ExploreSettings.from_dict(read_run(tmp_path / "run").params) == settings


def test_a_file_that_is_not_a_parquet_export_is_refused(tmp_path):
    (tmp_path / "steps.csv").write_text("step,time_s\n1,0.5\n")
    with pytest.raises(RunDirError, match=r"neither a run directory nor an exported \.parquet"):
        read_run(tmp_path / "steps.csv")


def test_settings_recorded_before_the_neutral_default_read_back_as_the_seeded_wave():
    old = {"robot": "inchworm", "seed": 2, "eps_c": 10.0, "initial_rotation": 1.0}
    settings = ExploreSettings.from_dict(old)
    assert (settings.start, settings.sensor_scaling) == ("seeded_wave", "fixed")
    assert ExploreSettings.from_dict(old | {"start": "neutral"}).sensor_scaling == "calibrated"
