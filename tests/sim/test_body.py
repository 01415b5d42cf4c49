"""The simulated body: the shared conformance suite and the paper's robot behaviours."""

from __future__ import annotations

import numpy as np
import pytest

from sim.body import BodyParams, SimBody
from sim.robots import ROBOT_NAMES, load_robot
from tests.conformance import check_body_conformance

FAST = BodyParams(control_interval_s=0.5, settle_s=0.5)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_simulated_body_passes_the_conformance_suite(name):
    check_body_conformance(
        lambda: SimBody(name, FAST.replace(initial_jitter_m=1e-5)), deterministic=True
    )


@pytest.mark.parametrize(
    ("name", "voxels"), [("inchworm", 72), ("legged", 73), ("non-bio-inspired", 62)]
)
def test_the_papers_robots_have_their_voxel_counts(name, voxels):
    robot = load_robot(name)
    assert robot.voxel_count == voxels
    assert robot.cell_count >= 3


def test_inchworm_has_three_top_cells_over_a_passive_layer():
    robot = load_robot("inchworm")
    assert robot.material_grid.shape == (12, 3, 2)
    assert np.all(robot.cells[:, :, 0] == -1)
    np.testing.assert_array_equal(robot.cells[:, 0, 1], np.repeat([0, 1, 2], 4))


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_robot_at_rest_reads_one_g_up_and_no_strain(name):
    body = SimBody(name, FAST)
    sensors, _ = body.reset(seed=0)
    np.testing.assert_allclose(sensors[:3], [0.0, 0.0, 1.0], atol=2e-3)
    np.testing.assert_allclose(sensors[3:], 0.0, atol=0.01)  # only the sag under gravity


@pytest.mark.parametrize("cell", range(3))
def test_inflating_a_cell_gives_its_strain_the_right_sign(cell):
    body = SimBody("inchworm", FAST)
    rest, _ = body.reset()
    motors = np.zeros(3)
    motors[cell] = 1.0
    inflated, _ = body.step(motors)
    assert inflated[3 + cell] > rest[3 + cell] + 0.05  # amplitude 0.2: the cell swells ~10 %+
    motors[cell] = -1.0
    deflated, _ = body.step(motors)
    assert deflated[3 + cell] < rest[3 + cell] - 0.05


def cycle_displacements(sequence, cycles=4):
    body = SimBody("inchworm", FAST)
    _, info = body.reset()
    x = [info["com_position_m"][0]]
    for _ in range(cycles):
        for motors in sequence:
            _, info = body.step(np.array(motors, dtype=float))
        x.append(info["com_position_m"][0])
    return np.diff(x)


def test_inchworm_crawls_consistently_under_a_travelling_wave():
    """One inflated cell moving front to back, then back to front: opposite, steady crawls."""
    wave = [[1, -1, -1], [-1, 1, -1], [-1, -1, 1]]
    forward = cycle_displacements(wave)[1:]  # the first cycle includes the start-up transient
    backward = cycle_displacements(wave[::-1])[1:]
    assert np.all(forward < -1e-4) or np.all(forward > 1e-4)
    assert np.all(np.sign(backward) == -np.sign(forward))
    assert np.all(np.abs(backward) > 1e-4)


def test_same_seed_same_run_and_jitter_depends_on_seed():
    params = FAST.replace(initial_jitter_m=1e-4)
    runs = []
    for seed in (5, 5, 6):
        body = SimBody("legged", params)
        body.reset(seed=seed)
        sensors, _ = body.step(np.array([1.0, -1.0, 0.5, 0.0]))
        runs.append(sensors)
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.array_equal(runs[0], runs[2])


def test_actuation_amplitude_can_change_between_steps():
    body = SimBody("inchworm", FAST)
    body.reset()
    _, info = body.step(np.ones(3))
    np.testing.assert_allclose(info["cell_rest_scale"], 1.2)
    body.params = body.params.replace(actuation_amplitude=0.1)
    _, info = body.step(np.ones(3))
    np.testing.assert_allclose(info["cell_rest_scale"], 1.1)


def test_info_carries_samples_at_the_sample_rate():
    body = SimBody("inchworm", FAST.replace(sample_rate_hz=50.0))
    body.reset()
    sensors, info = body.step(np.zeros(3))
    assert info["sensor_samples"].shape == (25, 6)
    np.testing.assert_allclose(sensors, info["sensor_samples"].mean(axis=0))
    assert info["time_s"] == pytest.approx(0.5, rel=1e-3)
    assert info["voxel_position_m"].shape == (72, 3)


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"control_interval_s": 0.0}, "control_interval_s"),
        ({"actuation_amplitude": 1.5}, "actuation_amplitude"),
        ({"reduction": "median"}, "reduction"),
        ({"sample_rate_hz": float("nan")}, "sample_rate_hz"),
    ],
)
def test_bad_body_params_are_value_errors(changes, message):
    with pytest.raises(ValueError, match=message):
        FAST.replace(**changes)


def test_unknown_robot_is_a_clear_error():
    with pytest.raises(ValueError, match="built-in robots are inchworm"):
        SimBody("octopus")


@pytest.mark.slow
def test_papers_protocol_of_200_steps_on_the_inchworm_completes():
    """200 control steps of 2 s (400 simulated s) under random motors, without divergence."""
    body = SimBody("inchworm")
    body.reset(seed=1)
    rng = np.random.default_rng(1)
    for _ in range(200):
        sensors, info = body.step(rng.uniform(-1, 1, 3))
    assert np.all(np.isfinite(sensors))
    assert info["time_s"] == pytest.approx(400.0, rel=1e-4)


@pytest.mark.parametrize("name", ROBOT_NAMES)
def test_packaged_robot_files_are_the_designs(name):
    """The VoxCAD files in the package hold exactly the designs (rewrite them if this fails:
    `python -m sim.robots.designs`)."""
    from sim.robots.designs import DESIGNS

    loaded, designed = load_robot(name), DESIGNS[name]()
    np.testing.assert_array_equal(loaded.material_grid, designed.material_grid)
    np.testing.assert_array_equal(loaded.cells, designed.cells)
    assert loaded.materials == designed.materials
    assert loaded.environment == designed.environment
    assert loaded.cell_names == designed.cell_names
