"""The legged robot stands: at rest under gravity it is upright on its four feet, at the height
its design puts it (checked against values derived here from the design's spec sheet)."""

from __future__ import annotations

import numpy as np

from analysis.posture import tilt_deg
from sim.body import BodyParams, SimBody
from sim.robots.designs import VOXEL_SIZE_M

VOXEL_MM = 1e3 * VOXEL_SIZE_M

# From the spec sheet (`sim.robots.designs.legged`): layer z = 0 holds the 8 lower leg voxels;
# z = 1 the 8 upper leg voxels and the 27 of the body's lower layer; z = 2 the 27 of its upper
# layer and the 3 of the head. The floor is the plane half a voxel below layer 0's centres.
VOXELS_PER_LAYER = (8, 8 + 27, 27 + 3)
REST_COM_HEIGHT_MM = VOXEL_MM * (
    0.5 + sum(layer * count for layer, count in enumerate(VOXELS_PER_LAYER)) / 73
)  # 10 · (0.5 + 95 / 73) = 18.01 mm above the floor
SAG_MM = 1.0
"""What gravity may take off that height: the legs' compression under the robot's weight
(73 g on 8 cm² of 0.1 MPa silicone: strain ≈ 0.9 %, ≈ 0.2 mm over the 2 cm legs), the floor
contact's give (2·E·a per voxel: < 0.1 mm) and the shear of the legs' side joints: a few tenths
of a millimetre, well under this tenth of a voxel."""


def settled_legged_robot() -> tuple[np.ndarray, dict]:
    """The legged robot after its reset's settling and two more seconds of rest (motors 0)."""
    body = SimBody("legged", BodyParams(control_interval_s=1.0, settle_s=1.0))
    body.reset(seed=0)
    for _ in range(2):
        sensors, info = body.step(np.zeros(body.n_motors))
    return sensors, info | {"cells": body.model.voxel_cell, "grid": body.model.voxel_grid_index}


def test_the_legged_robot_at_rest_stands_upright_at_its_design_height() -> None:
    sensors, info = settled_legged_robot()
    assert tilt_deg(sensors[np.newaxis, :3])[0] < 2.0  # gravity along the body's up axis
    com_height_mm = 1e3 * info["com_position_m"][2] + VOXEL_MM / 2
    assert REST_COM_HEIGHT_MM - SAG_MM < com_height_mm <= REST_COM_HEIGHT_MM + 0.05
    # In plan: body and legs centred on x = 4, y = 2 voxels; the head (3 voxels at x = 9)
    # draws x forward by 3 · 5 / 73 voxels.
    expected_mm = VOXEL_MM * np.array([4.0 + 3 * 5 / 73, 2.0])
    np.testing.assert_allclose(1e3 * info["com_position_m"][:2], expected_mm, atol=0.2)


def test_it_rests_on_its_feet_with_its_belly_off_the_floor_and_its_back_level() -> None:
    _, info = settled_legged_robot()
    height_mm = 1e3 * info["voxel_position_m"][:, 2] + VOXEL_MM / 2  # voxel centres above floor
    layer, cells = info["grid"][:, 2], info["cells"]
    feet, belly, back = (layer == 0), (layer == 1) & (cells < 0), (layer == 2)
    assert feet.sum() == 8 and np.all(cells[feet] >= 0)  # only leg voxels touch the floor
    np.testing.assert_allclose(height_mm[feet], VOXEL_MM / 2, atol=0.3)
    np.testing.assert_allclose(height_mm[belly], 1.5 * VOXEL_MM, atol=SAG_MM)
    # A level back: its voxels within a few tenths of a millimetre of one height.
    assert np.ptp(height_mm[back]) < 0.5
