"""Baseline controllers: sinusoidal pattern generator, random babbling, pattern player."""

from __future__ import annotations

import json

import numpy as np
import pytest

from controller.baselines import (
    BabblingParams,
    PatternParams,
    PatternPlayer,
    RandomBabbling,
    SineController,
    SineParams,
)
from controller.errors import ParameterError, SensorError, StateError
from controller.protocol import Controller

SENSORS = np.zeros(6)


def _plain(state: dict) -> dict:
    return {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in state.items()}


def _baselines() -> list:
    pattern = PatternParams(pattern=np.array([[1.0, 0, -1], [0, 1, 0], [-1, -1, 1]]))
    return [
        SineController(6, 3),
        RandomBabbling(6, 3, BabblingParams(hold_steps=3), seed=1),
        PatternPlayer(6, 3, pattern),
    ]


@pytest.mark.parametrize("ctrl", _baselines(), ids=type)
def test_baselines_share_the_controller_interface(ctrl):
    assert isinstance(ctrl, Controller)
    assert (ctrl.n_sensors, ctrl.n_motors) == (6, 3)
    for _ in range(30):
        motors = ctrl.step(SENSORS)
        assert motors.dtype == np.float64 and motors.shape == (3,)
        assert np.all(np.abs(motors) <= 1.0)
    assert ctrl.stats == {}
    with pytest.raises(SensorError):
        ctrl.step(np.zeros(5))
    with pytest.raises(SensorError):
        ctrl.step(np.full(6, np.nan))


@pytest.mark.parametrize("ctrl", _baselines(), ids=type)
def test_baselines_resume_exactly_and_reset_to_the_start(ctrl):
    first = [ctrl.step(SENSORS) for _ in range(7)]
    saved = json.loads(json.dumps(_plain(ctrl.state_dict())))
    following = [ctrl.step(SENSORS) for _ in range(7)]
    ctrl.load_state_dict(saved)
    np.testing.assert_array_equal([ctrl.step(SENSORS) for _ in range(7)], following)
    ctrl.reset()
    np.testing.assert_array_equal([ctrl.step(SENSORS) for _ in range(7)], first)


def test_sine_values_follow_the_formula():
    params = SineParams(amplitude=0.8, period=6.0, phase_lag=0.25)
    ctrl = SineController(2, 3, params)
    for t in range(20):
        expected = [0.8 * np.sin(2 * np.pi * (t / 6.0 - 0.25 * i)) for i in range(3)]
        np.testing.assert_allclose(ctrl.step(np.zeros(2)), expected, atol=1e-15)


def test_sine_is_periodic_with_its_period():
    ctrl = SineController(1, 2, SineParams(period=5.0))
    motors = np.array([ctrl.step(np.zeros(1)) for _ in range(20)])
    np.testing.assert_allclose(motors[5:], motors[:-5], atol=1e-12)


@pytest.mark.parametrize(
    "changes", [{"amplitude": 1.5}, {"amplitude": -0.1}, {"period": 1.0}, {"phase_lag": np.inf}]
)
def test_bad_sine_parameters_are_rejected(changes):
    with pytest.raises(ParameterError, match=next(iter(changes))):
        SineParams(**changes)


def test_babbling_is_uniform_seeded_and_held():
    params = BabblingParams(amplitude=0.5, hold_steps=4)
    ctrl = RandomBabbling(1, 2, params, seed=3)
    motors = np.array([ctrl.step(np.zeros(1)) for _ in range(4000)])
    held = motors.reshape(1000, 4, 2)
    np.testing.assert_array_equal(held, np.repeat(held[:, :1], 4, axis=1))
    draws = held[:, 0].ravel()
    assert np.abs(draws).max() <= 0.5
    assert draws.mean() == pytest.approx(0.0, abs=0.03)
    assert draws.var() == pytest.approx(0.5**2 / 3, rel=0.1)
    again = RandomBabbling(1, 2, params, seed=3)
    np.testing.assert_array_equal(again.step(np.zeros(1)), motors[0])
    other = RandomBabbling(1, 2, params, seed=4)
    assert not np.array_equal(other.step(np.zeros(1)), motors[0])


@pytest.mark.parametrize("changes", [{"hold_steps": 0}, {"amplitude": 2.0}])
def test_bad_babbling_parameters_are_rejected(changes):
    with pytest.raises(ParameterError, match=next(iter(changes))):
        BabblingParams(**changes)


def test_pattern_player_plays_the_rows_cyclically():
    pattern = np.array([[0.5, -0.5], [1.0, 0.0], [0.0, -1.0]])
    ctrl = PatternPlayer(4, 2, PatternParams(pattern=pattern))
    played = np.array([ctrl.step(np.zeros(4)) for _ in range(7)])
    np.testing.assert_array_equal(played, pattern[[0, 1, 2, 0, 1, 2, 0]])


def test_pattern_is_stored_as_a_read_only_copy():
    pattern = np.array([[0.5, -0.5]])
    params = PatternParams(pattern=pattern)
    pattern[0, 0] = 0.9
    assert params.pattern[0, 0] == 0.5
    with pytest.raises(ValueError):
        params.pattern[0, 0] = 0.1


@pytest.mark.parametrize(
    "pattern", [np.zeros(3), np.zeros((0, 2)), np.array([[1.5, 0.0]]), np.array([[np.nan, 0]])]
)
def test_bad_patterns_are_rejected(pattern):
    with pytest.raises(ParameterError, match="pattern"):
        PatternParams(pattern=pattern)


def test_pattern_with_the_wrong_motor_count_is_rejected():
    with pytest.raises(ParameterError, match=r"\(period, 3\)"):
        PatternPlayer(2, 3, PatternParams(pattern=np.zeros((4, 2))))


def test_baseline_parameters_can_change_live():
    ctrl = SineController(1, 1, SineParams(period=4.0, phase_lag=0.0))
    ctrl.step(np.zeros(1))
    ctrl.params = ctrl.params.replace(amplitude=0.5)
    np.testing.assert_allclose(ctrl.step(np.zeros(1)), [0.5], atol=1e-15)  # t = 1: sin(π/2)
    with pytest.raises(ParameterError, match="SineParams"):
        ctrl.params = BabblingParams()


def test_loading_a_state_of_other_dimensions_fails():
    with pytest.raises(StateError, match="2 sensors and 1 motors"):
        SineController(3, 1).load_state_dict(SineController(2, 1).state_dict())
