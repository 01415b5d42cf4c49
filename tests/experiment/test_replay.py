"""Travel distance by open-loop replay, against independent measurements of the same body."""

from __future__ import annotations

import math

import numpy as np
import pytest

from analysis.travel import body_axis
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


def test_a_travelling_wave_crawls_steadily_along_the_body_axis(forward):
    per_cycle_x = forward.cycle_displacements_m[:, 0]
    # Every measured cycle moves the same way by a clear amount (the crawl is ~0.5 mm/cycle).
    assert np.all(np.sign(per_cycle_x) == np.sign(per_cycle_x[0]))
    assert abs(forward.distance_per_cycle_m) > 0.2 * MM
    assert np.ptp(per_cycle_x) < 0.2 * abs(forward.distance_per_cycle_m)
    # The body stays aligned with x, so axis distance = x travel measured directly on a body.
    direct = direct_x_travel_per_cycle(WAVE, QUICK_REPLAY.replace(initial_jitter_m=0.0))
    assert forward.distance_per_cycle_m == pytest.approx(direct, rel=0.05)
    assert abs(forward.lateral_per_cycle_m) < 0.1 * abs(forward.distance_per_cycle_m)
    assert forward.distance_per_second_m_s == pytest.approx(
        forward.distance_per_cycle_m / (3 * QUICK_REPLAY.control_interval_s)
    )


def test_reversing_the_wave_reverses_the_direction(forward):
    backward = replay_pattern("inchworm", WAVE[::-1], QUICK_REPLAY, seed=0)
    assert np.sign(backward.distance_per_cycle_m) == -np.sign(forward.distance_per_cycle_m)
    assert abs(backward.distance_per_cycle_m) > 0.2 * MM


def test_a_constant_command_does_not_travel():
    held = replay_pattern("inchworm", np.tile([[1.0, -1.0, 1.0]], (3, 1)), QUICK_REPLAY, seed=1)
    assert abs(held.distance_per_cycle_m) < 0.01 * MM


def test_the_crawl_is_quasi_static_over_the_control_interval(forward):
    slow = replay_pattern("inchworm", WAVE, QUICK_REPLAY.replace(control_interval_s=2.0), seed=0)
    assert slow.distance_per_cycle_m == pytest.approx(forward.distance_per_cycle_m, rel=0.05)


def test_the_body_axis_follows_a_rotated_body():
    rng = np.random.default_rng(2)
    built = np.column_stack([rng.uniform(0, 0.12, 72), rng.uniform(0, 0.03, 72), np.zeros(72)])
    angle = math.radians(150.0)
    rotation = np.array(
        [[math.cos(angle), -math.sin(angle), 0], [math.sin(angle), math.cos(angle), 0], [0, 0, 1]]
    )
    axis = body_axis(built @ rotation.T, built[:, 0])
    assert axis == pytest.approx([math.cos(angle), math.sin(angle), 0.0], abs=0.02)


def fake_replay(symbol_motors: np.ndarray, sensors: np.ndarray) -> Replay:
    return Replay(0.0, 0.0, np.zeros((1, 3)), np.array([1.0, 0, 0]), 1.0, symbol_motors, sensors)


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
