"""The legged robot stands through a default exploration (TiPI learning, neutral start,
calibrated sensors, the default actuation amplitude): it never tips over."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.posture import fell_over_step
from exploration.builder import simulated_exploration
from exploration.parameters import ExplorationParameters
from sim.robots import load_robot

STEPS = 60
LOWEST_COM_M = 0.008
"""The centre of mass may sink, but not below this (voxel-centre coordinates: the floor is at
−5 mm). At rest it is at 13.0 mm (`tests/sim/test_standing.py`); all four legs shrunk by the
amplitude (20 % of their 2 cm) lower the body by 4 mm, to ≈ 9 mm: 8 mm is lower than any
standing posture."""


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2])
def test_a_default_exploration_of_the_legged_robot_does_not_fall(seed: int) -> None:
    parameters = ExplorationParameters(steps=STEPS)
    exploration = simulated_exploration(load_robot("legged"), "tipi", parameters, seed)
    exploration.reset(seed=seed)
    try:
        records = [exploration.step() for _ in range(STEPS)]
    finally:
        exploration.body.close()
    accelerometer = np.array([record.sensors[:3] for record in records])
    assert [name for name, *_ in exploration.body.sensor_channels[:3]] == [
        "acceleration x",
        "acceleration y",
        "acceleration z",
    ]
    assert fell_over_step(accelerometer) is None
    com_height_m = np.array([record.com_position_m[2] for record in records])
    assert com_height_m.min() > LOWEST_COM_M
    # It did move: the exploration was not at a standstill (the legs swelled and shrank).
    assert np.ptp(np.array([record.motors for record in records]), axis=0).max() > 0.5
