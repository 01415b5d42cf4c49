"""The one pattern-row builder and the one travel definition, against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.information import gaussian_mi_bias
from analysis.summary import IN_RUN_MI_ESTIMATOR, pattern_summaries
from analysis.travel import cycle_displacement_m, horizontal_distance_m

CYCLE = np.array([[1.0, -1.0], [-1.0, 1.0], [1.0, 1.0]])
"""Three distinct motor states: a period-3 pattern."""


def test_a_repeated_cycle_is_one_pattern_with_its_travel_per_cycle() -> None:
    motors = np.tile(CYCLE, (4, 1))  # period 3, 4 cycles
    com_x = 0.01 * np.arange(12)  # 1 cm per step, from -1 cm at the start
    com = np.column_stack([com_x, np.zeros(12), np.full(12, 0.01)])
    sensors = np.random.default_rng(0).normal(size=(12, 4))
    (row,) = pattern_summaries(motors, sensors, com, start_com_m=np.array([-0.01, 0.0, 0.01]))
    assert row.period == 3 and row.total_cycles == 4
    # From the start (-1 cm) to the end of the 12th step (11 cm): 12 cm over 4 cycles.
    assert row.travel_per_cycle_m == pytest.approx(0.03)
    np.testing.assert_allclose(row.displacement_per_cycle_m, [0.03, 0.0, 0.0], atol=1e-15)
    assert row.motor_prototype.shape == (3, 2) and len(row.key.split("-")) == 3


def test_travel_is_horizontal_so_a_sideways_walk_travels() -> None:
    com = np.column_stack([np.zeros(6), 0.002 * np.arange(1, 7), np.zeros(6)])
    displacement = cycle_displacement_m(com, np.zeros(3), start_row=0, cycles=2, period=3)
    np.testing.assert_allclose(displacement, [0.0, 0.006, 0.0])
    assert horizontal_distance_m(np.array([0.003, 0.004, 1.0])) == pytest.approx(0.005)


def test_an_occurrence_after_the_first_step_starts_at_the_previous_cycle_boundary() -> None:
    com = np.column_stack([np.arange(10.0), np.zeros(10), np.zeros(10)])
    # Rows 4..9 hold two cycles of 3: from the end of row 3 (x = 3) to the end of row 9 (x = 9).
    displacement = cycle_displacement_m(com, np.full(3, np.nan), start_row=4, cycles=2, period=3)
    assert displacement[0] == pytest.approx(3.0)


def test_an_unknown_start_leaves_the_first_occurrences_travel_unknown() -> None:
    motors = np.tile(CYCLE, (3, 1))
    com = np.zeros((9, 3))
    sensors = np.random.default_rng(1).normal(size=(9, 3))
    (row,) = pattern_summaries(motors, sensors, com, start_com_m=None)
    assert row.travel_per_cycle_m is None
    assert np.all(np.isnan(row.displacement_per_cycle_m))


def test_in_run_mi_is_the_bias_corrected_gaussian_mi_in_bits() -> None:
    rng = np.random.default_rng(2)
    n = 60
    motors = np.tile(CYCLE, (n // 3, 1))
    sensors = motors + 0.5 * rng.normal(size=motors.shape)
    (row,) = pattern_summaries(motors, sensors, np.zeros((n, 3)), np.zeros(3))
    # I = 1/2 ln(det S_m det S_s / det S), less the small-sample bias, over ln 2.
    joint = np.cov(np.hstack([motors, sensors]), rowvar=False)
    nats = 0.5 * (
        np.log(np.linalg.det(joint[:2, :2]))
        + np.log(np.linalg.det(joint[2:, 2:]))
        - np.log(np.linalg.det(joint))
    ) - gaussian_mi_bias(n, 2, 2)
    assert IN_RUN_MI_ESTIMATOR == "gaussian"
    assert row.mi_bits == pytest.approx(nats / math.log(2), rel=1e-9)
