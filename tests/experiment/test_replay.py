"""Travel by open-loop replay, against independent measurements of the same body and against
constructed centre-of-mass tracks whose displacement in the plane is known."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.travel import body_axis, body_frame, heading_deg
from experiment.replay import (
    Replay,
    ReplaySettings,
    replay_information,
    replay_pattern,
)
from sim.body import BodyParams, SimBody
from tests.experiment.conftest import QUICK_REPLAY, WAVE

MM = 1e-3


def direct_x_travel_per_cycle(cycle: np.ndarray, settings: ReplaySettings) -> float:
    """The same protocol written out by hand on a SimBody, reading COM x only (m/cycle)."""
    body = SimBody("inchworm", BodyParams(control_interval_s=settings.control_interval_s))
    _, info = body.reset(seed=0)
    for _ in range(settings.rest_steps):
        _, info = body.step(np.zeros(3))
    for _ in range(settings.warmup_cycles):
        for motors in cycle:
            _, info = body.step(motors)
    start = info["com_position_m"][0]
    cycles = settings.cycles_measured(len(cycle))
    for _ in range(cycles):
        for motors in cycle:
            _, info = body.step(motors)
    body.close()
    return (info["com_position_m"][0] - start) / cycles


@pytest.fixture(scope="module")
def forward() -> Replay:
    return replay_pattern("inchworm", WAVE, QUICK_REPLAY, seed=0)


def angle_between_deg(a: float, b: float) -> float:
    """Smallest angle between two headings (degrees)."""
    return abs((a - b + 180.0) % 360.0 - 180.0)


def test_a_travelling_wave_crawls_steadily_along_the_body_axis(forward):
    per_cycle_x = forward.cycle_displacements_m[:, 0]
    # Every measured cycle moves the same way by a clear amount (the crawl is ~0.5 mm/cycle).
    assert np.all(np.sign(per_cycle_x) == np.sign(per_cycle_x[0]))
    assert abs(forward.along_axis_per_cycle_m) > 0.2 * MM
    assert np.ptp(per_cycle_x) < 0.2 * abs(forward.along_axis_per_cycle_m)
    # The body stays aligned with x, so axis distance = x travel measured directly on a body.
    direct = direct_x_travel_per_cycle(WAVE, QUICK_REPLAY.replace(initial_jitter_m=0.0))
    assert forward.along_axis_per_cycle_m == pytest.approx(direct, rel=0.05)
    assert abs(forward.lateral_per_cycle_m) < 0.1 * abs(forward.along_axis_per_cycle_m)
    assert forward.distance_per_second_m_s == pytest.approx(
        forward.distance_per_cycle_m / (3 * QUICK_REPLAY.control_interval_s)
    )


def test_the_wave_moves_the_inchworm_backwards_half_a_millimetre_per_cycle(forward):
    # The known crawl: rear, middle, front cell in turn moves the inchworm along −x, i.e.
    # heading 180° from its built +x axis, by about 0.5 mm per cycle.
    assert angle_between_deg(forward.heading_deg, 180.0) < 5.0
    assert forward.distance_per_cycle_m == pytest.approx(0.5 * MM, rel=0.1)
    moved = forward.cycle_displacements_m.mean(axis=0)
    assert forward.distance_per_cycle_m == pytest.approx(np.hypot(moved[0], moved[1]))


def quasi_static_crawl_per_cycle(cycle: np.ndarray) -> float:
    """Displacement per cycle of a uniform bar of three segments, in bar lengths per unit of
    command, by quasi-static Coulomb friction alone: at each step every segment's length
    changes in proportion to its command's change, everything slides, and the bar's velocity
    field v(s) = v_rear + ∫₀ˢ strain rate is the one whose friction forces balance (as much mass
    sliding forward as backward: v_rear makes the mass median of v zero). The COM moves by the
    mass mean of v. Independent of the engine: no bending, no stick, no inertia."""
    position = (np.arange(3000) + 0.5) / 3000
    segment = (3 * position).astype(int)
    total = 0.0
    for step in range(len(cycle)):
        change = cycle[(step + 1) % len(cycle)] - cycle[step]
        along = np.cumsum(change[segment]) / len(position)
        total += float(np.mean(along - np.median(along)))
    return total


def test_the_wave_moves_the_inchworm_the_way_friction_alone_says(forward):
    """Swelling lengthens a cell's segment. A wave of swelling from the rear to the front
    (`WAVE`) pushes, at each step, the segment behind the shrinking one back against the
    larger anchored remainder: the friction model gives −1/6 bar length per unit command per
    cycle, i.e. a crawl towards −x, against the wave (as an earthworm's retrograde wave moves
    it forwards). The engine must agree in sign, here and measured by hand on a SimBody."""
    predicted = quasi_static_crawl_per_cycle(WAVE)
    assert predicted == pytest.approx(-1 / 6, rel=1e-3)
    assert quasi_static_crawl_per_cycle(WAVE[::-1]) == pytest.approx(+1 / 6, rel=1e-3)
    direct = direct_x_travel_per_cycle(WAVE, QUICK_REPLAY.replace(initial_jitter_m=0.0))
    assert np.sign(direct) == np.sign(predicted)
    assert np.sign(forward.along_axis_per_cycle_m) == np.sign(predicted)
    # Only the sign is the model's (stick and bending change the size), and it is a real crawl.
    assert abs(direct) > 0.2 * MM


def test_reversing_the_wave_reverses_the_direction(forward):
    backward = replay_pattern("inchworm", WAVE[::-1], QUICK_REPLAY, seed=0)
    assert np.sign(backward.along_axis_per_cycle_m) == -np.sign(forward.along_axis_per_cycle_m)
    assert abs(backward.along_axis_per_cycle_m) > 0.2 * MM
    assert angle_between_deg(backward.heading_deg, 0.0) < 5.0


def test_the_non_bio_inspired_robot_walks_sideways_and_that_is_travel():
    # Its base is nearly square; the 3-cell wave moves it across its built x axis (the issue's
    # 0.3-0.75 mm per cycle sideways, once reported as no travel).
    replay = replay_pattern("non-bio-inspired", WAVE, QUICK_REPLAY, seed=0)
    assert abs(replay.lateral_per_cycle_m) > 2 * abs(replay.along_axis_per_cycle_m)
    assert 60.0 < abs(replay.heading_deg) < 120.0
    assert 0.3 * MM < replay.distance_per_cycle_m < 0.75 * MM
    moved = replay.cycle_displacements_m.mean(axis=0)  # world frame: the length is the same
    assert replay.distance_per_cycle_m == pytest.approx(np.hypot(moved[0], moved[1]))


def test_a_constant_command_does_not_travel():
    held = replay_pattern("inchworm", np.tile([[1.0, -1.0, 1.0]], (3, 1)), QUICK_REPLAY, seed=1)
    assert held.distance_per_cycle_m < 0.01 * MM


def test_the_crawl_is_quasi_static_over_the_control_interval(forward):
    slow = replay_pattern("inchworm", WAVE, QUICK_REPLAY.replace(control_interval_s=2.0), seed=0)
    assert slow.along_axis_per_cycle_m == pytest.approx(forward.along_axis_per_cycle_m, rel=0.05)


def rotation_deg(angle: float) -> np.ndarray:
    a = math.radians(angle)
    return np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])


def test_the_body_axis_follows_a_rotated_body():
    rng = np.random.default_rng(2)
    built = np.column_stack([rng.uniform(0, 0.12, 72), rng.uniform(0, 0.03, 72), np.zeros(72)])
    axis = body_axis(built @ rotation_deg(150.0).T + [0.3, -0.1, 0.0], built)
    assert axis == pytest.approx([math.cos(math.radians(150)), math.sin(math.radians(150)), 0.0])


def test_the_body_axis_of_a_square_base_is_its_built_x_turned_with_it():
    # A square base has no principal axis; the built +x axis turned by the body still is one.
    grid = np.array([[x, y, z] for x in range(4) for y in range(4) for z in range(2)], float)
    built = 0.01 * grid
    axis = body_axis(built @ rotation_deg(-35.0).T, built)
    assert axis == pytest.approx([math.cos(math.radians(-35)), math.sin(math.radians(-35)), 0.0])
    assert body_axis(built, built) == pytest.approx([1.0, 0.0, 0.0])


def sideways_replay(axis_deg: float, heading: float, distance_m: float, cycles: int = 5) -> Replay:
    """A replay whose COM moves `distance_m` per cycle at `heading` from a body axis at
    `axis_deg` (both degrees, world frame)."""
    world = math.radians(axis_deg + heading)
    step = distance_m * np.array([math.cos(world), math.sin(world), 0.0])
    axis = rotation_deg(axis_deg) @ np.array([1.0, 0.0, 0.0])
    return Replay(np.tile(step, (cycles, 1)), axis, 6.0, np.ones((1, 3)), np.ones((1, 1, 1)))


def test_a_body_along_x_moving_sideways_travels_at_ninety_degrees():
    # COM track: +0.3 mm in y at every cycle boundary, nothing in x.
    boundaries = np.column_stack([np.zeros(6), 0.3 * MM * np.arange(6), np.zeros(6)])
    replay = Replay(
        np.diff(boundaries, axis=0), np.array([1.0, 0, 0]), 6.0, np.ones((1, 3)), np.ones((1, 1, 1))
    )
    assert replay.distance_per_cycle_m == pytest.approx(0.3 * MM)
    assert replay.heading_deg == pytest.approx(90.0)
    assert replay.along_axis_per_cycle_m == pytest.approx(0.0, abs=1e-15)
    assert replay.lateral_per_cycle_m == pytest.approx(0.3 * MM)
    assert replay.distance_per_second_m_s == pytest.approx(0.3 * MM / 6.0)


@pytest.mark.parametrize(("axis_deg", "heading"), [(150.0, 90.0), (-60.0, -120.0), (30.0, 180.0)])
def test_the_heading_is_relative_to_a_rotated_body(axis_deg: float, heading: float):
    replay = sideways_replay(axis_deg, heading, 0.4 * MM)
    assert replay.distance_per_cycle_m == pytest.approx(0.4 * MM)
    assert angle_between_deg(replay.heading_deg, heading) < 1e-9
    radians = math.radians(heading)
    assert replay.along_axis_per_cycle_m == pytest.approx(0.4 * MM * math.cos(radians))
    assert replay.lateral_per_cycle_m == pytest.approx(0.4 * MM * math.sin(radians))


def test_headings_are_counter_clockwise_from_the_body_axis_within_a_half_turn():
    axis = np.array([0.0, 1.0, 0.0])  # body turned to face +y
    assert heading_deg(body_frame(np.array([-1.0, 0.0, 0.0]), axis)) == pytest.approx(90.0)
    assert heading_deg(body_frame(np.array([1.0, 0.0, 0.0]), axis)) == pytest.approx(-90.0)
    assert heading_deg(body_frame(np.array([0.0, -1.0, 0.0]), axis)) == 180.0
    assert math.isnan(heading_deg(np.zeros(2)))


def fake_replay(symbol_motors: np.ndarray, sensors: np.ndarray) -> Replay:
    return Replay(np.zeros((1, 3)), np.array([1.0, 0, 0]), 1.0, symbol_motors, sensors)


def test_replay_mi_reaches_the_motor_entropy_when_sensors_tell_the_symbol():
    # Three symbols, each step's sensors clustered far apart by symbol: I = H(M) = log2 3 bits.
    rng = np.random.default_rng(3)
    cycle = np.tile(WAVE, (8, 1))
    symbol = np.argmax(cycle, axis=1)
    sensors = 10.0 * symbol[:, None, None] + rng.normal(0, 1, (len(cycle), 10, 2))
    settings = QUICK_REPLAY.replace(mi_steps=24, mi_surrogates=50)
    info = replay_information([fake_replay(cycle, sensors)], settings, rng)
    assert info.motor_entropy_bits == pytest.approx(math.log2(3), abs=0.05)
    assert info.mi_bits == pytest.approx(math.log2(3), abs=0.15)
    assert info.p_value < 0.05


def test_replay_mi_is_near_zero_when_sensors_ignore_the_motors():
    rng = np.random.default_rng(4)
    cycle = np.tile(WAVE, (8, 1))
    sensors = rng.normal(0, 1, (len(cycle), 10, 2))
    info = replay_information(
        [fake_replay(cycle, sensors)], QUICK_REPLAY.replace(mi_steps=24, mi_surrogates=50), rng
    )
    assert abs(info.mi_bits - info.null_mean_bits) < 3 * info.null_sd_bits + 0.05


def test_a_constant_command_carries_no_information():
    rng = np.random.default_rng(5)
    held = np.ones((6, 3))
    info = replay_information([fake_replay(held, rng.normal(size=(6, 10, 2)))], QUICK_REPLAY, rng)
    assert info.mi_bits == 0.0 and info.motor_entropy_bits == pytest.approx(0.0)


def test_bad_replay_settings_are_refused():
    with pytest.raises(ValueError, match="replays"):
        ReplaySettings(replays=0)
    with pytest.raises(ValueError, match="control_interval_s"):
        ReplaySettings(control_interval_s=-1.0)
