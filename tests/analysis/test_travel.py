"""When a pattern travels: the rule of `analysis.travel.planar_travel` on constructed replays
whose displacements per cycle are known, in every direction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.travel import (
    TRAVEL_THRESHOLD_M_PER_CYCLE,
    body_axis,
    body_frame,
    cycle_displacement_m,
    heading_deg,
    net_travel_m,
    path_length_m,
    planar_travel,
)

MM = 1e-3


def at(heading: float, distance_m: float) -> list[float]:
    """A displacement in the body's frame: `distance_m` at `heading` degrees from +x."""
    return [
        distance_m * math.cos(math.radians(heading)),
        distance_m * math.sin(math.radians(heading)),
    ]


def test_a_sideways_pattern_travels_though_it_has_no_along_axis_component():
    replays = np.array([at(90.0, 0.30 * MM), at(85.0, 0.32 * MM), at(95.0, 0.28 * MM)])
    travel = planar_travel(replays)
    assert travel.travels and travel.direction_consistent
    assert travel.heading_deg == pytest.approx(90.0, abs=0.5)
    # The mean vector: (Σ cos, Σ sin)/3 of the three, computed here by hand.
    along = (0.0 + 0.32 * math.cos(math.radians(85)) + 0.28 * math.cos(math.radians(95))) / 3
    across = (0.30 + 0.32 * math.sin(math.radians(85)) + 0.28 * math.sin(math.radians(95))) / 3
    assert travel.distance_m == pytest.approx(MM * math.hypot(along, across))
    assert abs(travel.mean_m[0]) < 0.01 * MM


def test_the_spread_is_that_of_the_projections_on_the_mean_direction():
    # Along −x (heading 180°): projections 0.4, 0.5, 0.6 mm → s.d. 0.1 mm; lateral parts cancel.
    replays = np.array([[-0.4 * MM, 0.1 * MM], [-0.5 * MM, 0.0], [-0.6 * MM, -0.1 * MM]])
    travel = planar_travel(replays)
    assert travel.heading_deg == pytest.approx(180.0)
    assert travel.distance_m == pytest.approx(0.5 * MM)
    assert travel.spread_m == pytest.approx(0.1 * MM)
    assert travel.travels


def test_too_short_a_displacement_does_not_travel():
    short = 0.9 * TRAVEL_THRESHOLD_M_PER_CYCLE
    travel = planar_travel(np.array([at(30.0, short)] * 3))
    assert travel.direction_consistent and not travel.travels
    assert planar_travel(np.array([at(30.0, 1.1 * TRAVEL_THRESHOLD_M_PER_CYCLE)] * 3)).travels


def test_replays_spread_wider_than_half_their_mean_do_not_travel():
    # Projections 0.1, 0.5, 0.9 mm on +y: mean 0.5 mm, s.d. 0.4 mm > mean / 2.
    travel = planar_travel(np.array([at(90.0, 0.1 * MM), at(90.0, 0.5 * MM), at(90.0, 0.9 * MM)]))
    assert travel.spread_m == pytest.approx(0.4 * MM)
    assert travel.direction_consistent and not travel.travels


def test_a_replay_more_than_ninety_degrees_off_the_mean_direction_stops_it_travelling():
    # Two replays at +x, one at 120°: the mean points at ~+30°, the third is 90+° away from it.
    replays = np.array([at(0.0, 1.0 * MM), at(0.0, 1.0 * MM), at(130.0, 1.0 * MM)])
    travel = planar_travel(replays)
    mean_direction = travel.mean_m / travel.distance_m
    assert replays[2] @ mean_direction < 0  # the independent check of "more than 90°"
    assert not travel.direction_consistent and not travel.travels
    # Within 90°, however far apart: 0° and 80° both lie within 90° of their mean at 40°.
    assert planar_travel(np.array([at(0.0, 1.0 * MM), at(80.0, 1.0 * MM)])).direction_consistent


def test_no_displacement_has_no_heading_and_does_not_travel():
    travel = planar_travel(np.zeros((3, 2)))
    assert travel.distance_m == 0.0 and math.isnan(travel.heading_deg) and not travel.travels


def test_one_replay_is_judged_on_its_length_alone():
    travel = planar_travel(np.array([at(-45.0, 0.2 * MM)]))
    assert travel.spread_m == 0.0 and travel.travels
    assert travel.heading_deg == pytest.approx(-45.0)


@pytest.mark.parametrize(
    ("turn_deg", "world_xy", "along", "across"),
    [
        (0.0, (1.0, 0.0), 1.0, 0.0),
        (90.0, (1.0, 0.0), 0.0, -1.0),  # body turned to face +y: world +x is to its right
        (90.0, (0.0, 2.0), 2.0, 0.0),
        (-90.0, (1.0, 0.0), 0.0, 1.0),  # facing −y: world +x is to its left
        (180.0, (0.0, 1.0), 0.0, -1.0),  # facing −x: world +y is to its right
        (45.0, (1.0, 1.0), math.sqrt(2.0), 0.0),
    ],
)
def test_body_frame_splits_a_move_into_ahead_and_to_the_left(turn_deg, world_xy, along, across):
    """A body turned by φ (counter-clockwise from above) has its front along (cos φ, sin φ) and
    its left along (−sin φ, cos φ): a world move d splits into d·front and d·left."""
    phi = math.radians(turn_deg)
    axis = np.array([math.cos(phi), math.sin(phi), 0.0])
    np.testing.assert_allclose(body_frame(np.array(world_xy), axis), [along, across], atol=1e-12)
    # The same turn found from voxel positions: a square of voxels turned by φ.
    built = np.array([[0, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]], dtype=float)
    rotation = [[math.cos(phi), math.sin(phi), 0], [-math.sin(phi), math.cos(phi), 0], [0, 0, 1]]
    turned = built @ np.array(rotation)
    np.testing.assert_allclose(body_axis(turned + 0.3, built), axis, atol=1e-12)
    expected_heading = math.degrees(math.atan2(across, along))
    assert heading_deg(np.array([along, across])) == pytest.approx(
        180.0 if expected_heading == -180.0 else expected_heading
    )


def test_straight_back_is_heading_plus_180_never_minus_180():
    """Headings lie in (−180, 180]: straight back is +180 even from below the axis (−0.0)."""
    assert heading_deg(np.array([-1.0, -0.0])) == 180.0
    assert heading_deg(np.array([-1.0, 0.0])) == 180.0
    assert heading_deg(np.array([-1.0, -1e-9])) == pytest.approx(-180.0, abs=1e-6)


def straight_track(n_steps: int, per_step_m: float) -> np.ndarray:
    """COM at the end of steps 1..n of a body moving `per_step_m` along x each step from 0."""
    return np.column_stack([per_step_m * np.arange(1, n_steps + 1), np.zeros((n_steps, 2))])


def test_cycle_displacement_runs_from_the_end_of_the_step_before_to_the_last_whole_cycle():
    track = straight_track(20, 1e-3)  # row r: 1 mm·(r + 1)
    # From row 4 (steps 5..): before = row 3 (4 mm), after = row 4 + 3·4 − 1 = 15 (16 mm).
    moved = cycle_displacement_m(track, np.zeros(3), start_row=4, cycles=3, period=4)
    np.testing.assert_allclose(moved, [4e-3, 0, 0], rtol=1e-12)
    # From the first step: before is the start of the run (0 mm), after row 5 (6 mm).
    first = cycle_displacement_m(track, np.array([0.0, 0, 0]), start_row=0, cycles=2, period=3)
    np.testing.assert_allclose(first, [3e-3, 0, 0], rtol=1e-12)


def test_net_travel_and_path_length_of_a_there_and_back_walk():
    """3 mm out along +y and 1 mm back: nets 2 mm, walks 4 mm (from a start at (1, 1) mm)."""
    start = np.array([1e-3, 1e-3, 0.0])
    ys = np.array([2, 3, 4, 3]) * 1e-3
    track = np.column_stack([np.full(4, 1e-3), ys, np.full(4, 5e-3)])  # z is not travel
    assert net_travel_m(track, start) == pytest.approx(2e-3, rel=1e-12)
    assert path_length_m(track, start) == pytest.approx(4e-3, rel=1e-12)
    assert math.isnan(net_travel_m(np.zeros((0, 3)), start))
