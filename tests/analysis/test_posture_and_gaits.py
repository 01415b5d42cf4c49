"""The fallen-over detector and the gait kinds, against hand-built readings and cycles."""

from __future__ import annotations

import numpy as np
import pytest

from analysis.gaits import gait_kind, onset_spread_steps, swell_onsets
from analysis.posture import FallWatch, fell_over_step, tilt_deg


def test_tilt_is_the_angle_of_gravity_from_the_body_up_axis() -> None:
    readings = np.array([[0, 0, 1], [1, 0, 1], [1, 0, 0], [0, 0, -1], [0, 0.5, 0.5]], float)
    np.testing.assert_allclose(tilt_deg(readings), [0, 45, 90, 180, 45], atol=1e-12)


def test_a_robot_that_lies_on_its_side_fell_at_the_first_of_three_tilted_steps() -> None:
    upright = np.tile([0.02, 0.0, 1.0], (6, 1))
    rocking = np.array([[0.9, 0.0, 0.3]])  # one steep step: not a fall
    side = np.tile([0.0, 1.0, 0.05], (4, 1))
    readings = np.vstack([upright, rocking, upright[:2], side])
    assert fell_over_step(readings) == 10  # rows 9..12 are steps 10..13
    assert fell_over_step(np.vstack([upright, rocking, upright])) is None


def test_a_watch_fed_step_by_step_marks_the_fall_once_three_tilted_steps_have_come() -> None:
    upright, rocking, side = [0.02, 0.0, 1.0], [0.9, 0.0, 0.3], [0.0, 1.0, 0.05]
    readings = [upright] * 3 + [rocking] + [upright] + [side] * 4 + [upright] * 2
    watch = FallWatch()
    seen = [watch.add(step, np.array(reading)) for step, reading in enumerate(readings, start=21)]
    # Steps 21..31: the side readings are steps 26..29, so the third of them (28) reveals the
    # fall, which began at 26; standing up again later does not undo it.
    assert seen == [None] * 7 + [26] * 4
    assert watch.fell_over_step == 26


def test_gaits_by_the_spread_of_swelling_onsets() -> None:
    together = np.array([[1, 1, 1], [1, 1, 1], [-1, -1, -1], [-1, -1, -1], [-1, -1, -1]])
    wave = np.array(  # period 6: the cells swell at steps 0, 2 and 4
        [[1, -1, -1], [1, -1, -1], [-1, 1, -1], [-1, 1, -1], [-1, -1, 1], [-1, -1, 1]]
    )
    lone = np.array([[1, -1, -1], [-1, -1, -1], [-1, -1, -1]])
    assert swell_onsets(wave) == [0, 2, 4] and onset_spread_steps([0, 2, 4], 6) == 4
    assert gait_kind(together) == "synchronous"
    assert gait_kind(wave) == "wave"
    assert gait_kind(lone) == "one-cell"


@pytest.mark.parametrize(("onsets", "period", "spread"), [([0, 5], 6, 1), ([1, 2, 6], 8, 4)])
def test_the_spread_is_the_smallest_arc_around_the_cycle(onsets, period, spread) -> None:
    assert onset_spread_steps(onsets, period) == spread
