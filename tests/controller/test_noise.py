"""The coloured uniform sensor noise: its law, its statistics, seeding and saving."""

from __future__ import annotations

import json

import numpy as np
import pytest

from controller.errors import ParameterError, SensorError, StateError
from controller.noise import ColouredUniformNoise, NoiseParams, NoisyController
from controller.protocol import Controller
from controller.tipi import TipiController


def _plain(state: dict) -> dict:
    return {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in state.items()}


def test_each_draw_follows_the_coloured_noise_law():
    tau, strength = 0.1, 0.02
    noise = ColouredUniformNoise(3, NoiseParams(strength=strength, tau=tau), seed=4)
    innovations = np.random.Generator(np.random.PCG64(4))  # the same stream, drawn by hand
    m = np.zeros(3)
    for _ in range(50):
        sensors = np.array([1.0, -2.0, 0.5])
        noisy = noise.apply(sensors)
        m = m + np.sqrt(tau) * innovations.uniform(-1, 1, 3) * strength - tau * m
        np.testing.assert_allclose(noisy, sensors + m, rtol=0, atol=1e-15)


def test_stationary_variance_and_autocorrelation():
    tau, strength, samples = 0.1, 1.0, 60_000
    noise = ColouredUniformNoise(1, NoiseParams(strength=strength, tau=tau), seed=7)
    values = np.array([noise.apply(np.zeros(1))[0] for _ in range(samples)])[1000:]
    assert values.var() == pytest.approx(strength**2 / (3 * (2 - tau)), rel=0.1)
    lag_one = np.corrcoef(values[:-1], values[1:])[0, 1]
    assert lag_one == pytest.approx(1 - tau, abs=0.015)


def test_tau_one_is_white_uniform_noise_of_the_given_strength():
    noise = ColouredUniformNoise(2, NoiseParams(strength=0.3, tau=1.0), seed=1)
    values = np.array([noise.apply(np.zeros(2)) for _ in range(20_000)])
    assert np.abs(values).max() <= 0.3
    assert values.var() == pytest.approx(0.3**2 / 3, rel=0.03)
    assert abs(np.corrcoef(values[:-1, 0], values[1:, 0])[0, 1]) < 0.02


def test_zero_strength_passes_sensors_through():
    noise = ColouredUniformNoise(2, NoiseParams(strength=0.0), seed=0)
    np.testing.assert_array_equal(noise.apply(np.array([0.25, -3.0])), [0.25, -3.0])


def test_same_seed_same_noise_and_reset_replays_it():
    first = ColouredUniformNoise(4, seed=9)
    second = ColouredUniformNoise(4, seed=9)
    draws = [first.apply(np.zeros(4)) for _ in range(20)]
    np.testing.assert_array_equal(draws, [second.apply(np.zeros(4)) for _ in range(20)])
    assert not np.array_equal(draws[0], ColouredUniformNoise(4, seed=10).apply(np.zeros(4)))
    first.reset()
    np.testing.assert_array_equal(draws, [first.apply(np.zeros(4)) for _ in range(20)])


def test_state_dict_resumes_the_stream_exactly_through_json():
    noise = ColouredUniformNoise(3, NoiseParams(strength=0.05), seed=2)
    for _ in range(10):
        noise.apply(np.zeros(3))
    resumed = ColouredUniformNoise(3, seed=123)
    resumed.load_state_dict(json.loads(json.dumps(_plain(noise.state_dict()))))
    assert resumed.params == noise.params
    for _ in range(10):
        np.testing.assert_array_equal(resumed.apply(np.zeros(3)), noise.apply(np.zeros(3)))
    resumed.reset()
    noise.reset()
    np.testing.assert_array_equal(resumed.apply(np.zeros(3)), noise.apply(np.zeros(3)))


def test_loading_a_state_of_other_size_or_a_broken_stream_fails():
    saved = ColouredUniformNoise(3, seed=2).state_dict()
    with pytest.raises(StateError, match="3 channels"):
        ColouredUniformNoise(2, seed=2).load_state_dict(saved)
    broken = {k: v for k, v in saved.items() if k != "rng.inc"}
    with pytest.raises(StateError, match="inc"):
        ColouredUniformNoise(3, seed=2).load_state_dict(broken)


@pytest.mark.parametrize(
    "changes", [{"strength": -0.01}, {"tau": 0.0}, {"tau": 1.5}, {"strength": float("nan")}]
)
def test_bad_noise_parameters_are_rejected(changes):
    with pytest.raises(ParameterError, match=next(iter(changes))):
        NoiseParams(**changes)


@pytest.mark.parametrize("seed", [-1, 1.5, None, "3"])
def test_a_seed_must_be_a_non_negative_integer(seed):
    with pytest.raises(ParameterError, match="seed"):
        ColouredUniformNoise(2, seed=seed)


def test_wrong_sensor_vectors_are_rejected():
    noise = ColouredUniformNoise(2, seed=0)
    with pytest.raises(SensorError):
        noise.apply(np.zeros(3))
    with pytest.raises(SensorError):
        noise.apply(np.array([0.0, np.nan]))


def test_noisy_controller_feeds_the_noisy_sensors_to_the_controller():
    params = NoiseParams(strength=0.1)
    wrapped = NoisyController(TipiController(2, 2), ColouredUniformNoise(2, params, seed=5))
    assert isinstance(wrapped, Controller)
    plain, noise = TipiController(2, 2), ColouredUniformNoise(2, params, seed=5)
    sensors = np.random.default_rng(0).uniform(-0.2, 0.2, (40, 2))
    for x in sensors:
        np.testing.assert_array_equal(wrapped.step(x), plain.step(noise.apply(x)))
    assert wrapped.stats == plain.stats
    saved = wrapped.state_dict()
    copy = NoisyController(TipiController(2, 2), ColouredUniformNoise(2, seed=0))
    copy.load_state_dict(saved)
    np.testing.assert_array_equal(copy.step(sensors[0]), wrapped.step(sensors[0]))
    with pytest.raises(ParameterError, match="n_channels=2"):
        NoisyController(TipiController(2, 2), ColouredUniformNoise(3, seed=0))
