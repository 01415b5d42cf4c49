"""Edge values of what an exploration is given: sensor scales that keep the controller's input
finite, and the size limits a robot file is read under (`exploration.robots.read_robot_file`)."""

from __future__ import annotations

import numpy as np
import pytest
from pydantic import ValidationError

from exploration.builder import simulated_exploration
from exploration.errors import BadRobotFile, validation_message
from exploration.parameters import ExplorationParameters
from exploration.robots import read_robot_file
from sim.robots import load_robot
from sim.voxcad import dump_vxa

SCALES = ("acceleration_scale_g", "strain_scale")


@pytest.mark.parametrize("name", SCALES)
@pytest.mark.parametrize("value", [1e-320, 5e-324, 1e-7, 0.0])
def test_a_scale_that_would_make_the_controllers_input_infinite_is_refused(name, value):
    # Independent truth: a strain of 0.01 over such a scale is not a finite float (or is 1e5+).
    with pytest.raises(ValidationError) as refused:
        ExplorationParameters.model_validate({name: value})
    message = validation_message(refused.value)
    assert message.startswith(f"{name}: ") and "greater than or equal to 0.000001" in message


@pytest.mark.parametrize("name", SCALES)
def test_the_scales_keep_their_defaults_and_their_upper_bound(name):
    defaults = {"acceleration_scale_g": 0.05, "strain_scale": 0.15}
    assert getattr(ExplorationParameters(), name) == defaults[name]
    assert getattr(ExplorationParameters.model_validate({name: 1000.0}), name) == 1000.0
    with pytest.raises(ValidationError):
        ExplorationParameters.model_validate({name: 1000.1})


def test_the_smallest_scales_keep_every_controller_input_finite():
    parameters = ExplorationParameters(
        control_interval_s=0.1, acceleration_scale_g=1e-6, strain_scale=1e-6
    )
    exploration = simulated_exploration(load_robot("inchworm"), "tipi", parameters, seed=1)
    exploration.reset()
    records = [exploration.step() for _ in range(4)]
    assert all(np.all(np.isfinite(record.controller_input)) for record in records)
    assert all(np.all(np.isfinite(record.motors)) for record in records)


INCHWORM = dump_vxa(load_robot("inchworm")).encode()  # a 12·3·2 grid of 72 voxels, 3 cells


def test_a_file_is_read_within_its_limits():
    robot = read_robot_file(INCHWORM, max_voxels=72, max_cells=3)
    assert (robot.voxel_count, robot.cell_count) == (72, 3)


def test_a_file_declaring_more_positions_than_allowed_is_refused_with_count_and_limit():
    with pytest.raises(BadRobotFile, match=r"12·3·2 = 72 voxel positions, over the limit of 71"):
        read_robot_file(INCHWORM, max_voxels=71)


def test_a_file_of_more_cells_than_allowed_is_refused_with_count_and_limit():
    with pytest.raises(BadRobotFile, match="3 actuated cells, over the limit of 2"):
        read_robot_file(INCHWORM, max_cells=2)


def test_the_calibration_divides_each_channel_by_its_rms_under_random_commands():
    from sim.body import BodyParams, SimBody
    from tests.server.reference import calibrated_scales

    parameters = ExplorationParameters(control_interval_s=0.1, calibration_steps=6)
    exploration = simulated_exploration(load_robot("inchworm"), "tipi", parameters, seed=4)
    exploration.reset(4)
    by_hand = calibrated_scales(SimBody("inchworm", BodyParams(control_interval_s=0.1)), 4, 6)
    np.testing.assert_array_equal(exploration.sensor_scale, by_hand)
    # The run starts from rest after the calibration: what the controller first sees is 0.
    np.testing.assert_array_equal(exploration.scaled(exploration.sensors), np.zeros(6))
    record = exploration.step()
    np.testing.assert_allclose(
        record.controller_input, np.zeros(6), atol=0.0
    )  # the first step's input is the rest reading
    assert exploration.steps_done == 1


def test_fixed_scaling_uses_the_scales_per_unit():
    parameters = ExplorationParameters(
        control_interval_s=0.1, sensor_scaling="fixed", acceleration_scale_g=0.5, strain_scale=0.2
    )
    exploration = simulated_exploration(load_robot("inchworm"), "tipi", parameters, seed=1)
    exploration.reset(1)
    np.testing.assert_array_equal(exploration.sensor_scale, [0.5, 0.5, 0.5, 0.2, 0.2, 0.2])
