"""Saving, restoring, resetting and changing a TiPI controller while it runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

from controller.errors import ParameterError, StateError
from controller.protocol import Controller
from controller.tipi import TipiController, TipiParams


def _sensors(steps: int, n: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-0.3, 0.3, (steps, n))


def _plain(state: dict) -> dict:
    return {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in state.items()}


def test_the_controller_satisfies_the_shared_interface():
    ctrl = TipiController(6, 3)
    assert isinstance(ctrl, Controller)
    assert (ctrl.n_sensors, ctrl.n_motors) == (6, 3)
    motors = ctrl.step(np.zeros(6))
    assert motors.dtype == np.float64 and motors.shape == (3,)
    assert all(isinstance(value, float) for value in ctrl.stats.values())
    assert {"tipi", "prediction_error", "c_norm", "l_max_singular"} <= set(ctrl.stats)


def test_state_dict_resumes_bit_for_bit_through_json():
    params = TipiParams(tau=4, sensor_smoothing=2, extended_model=True, causeaware=0.05)
    sensors = _sensors(400, 4)
    straight = TipiController(4, 3, params, init_feedback_strength=0.5)
    interrupted = TipiController(4, 3, params, init_feedback_strength=0.5)
    for x in sensors[:150]:
        straight.step(x)
        interrupted.step(x)
    saved = json.loads(json.dumps(_plain(interrupted.state_dict())))
    resumed = TipiController(4, 3)
    resumed.load_state_dict(saved)
    assert resumed.params == params and resumed.calls == 150
    for x in sensors[150:]:
        np.testing.assert_array_equal(resumed.step(x), straight.step(x))
    for key, value in straight.state_dict().items():
        np.testing.assert_array_equal(resumed.state_dict()[key], value, err_msg=key)
    resumed.reset()
    np.testing.assert_array_equal(resumed.C, 0.5 * np.eye(3, 4))  # init strength was restored


def test_loading_a_state_of_other_dimensions_says_what_to_build():
    saved = TipiController(6, 3).state_dict()
    with pytest.raises(StateError, match="6 sensors and 3 motors"):
        TipiController(3, 6).load_state_dict(saved)


def test_loading_an_incomplete_or_corrupt_state_fails_and_keeps_the_state():
    ctrl = TipiController(2, 2)
    for x in _sensors(30, 2):
        ctrl.step(x)
    before = ctrl.state_dict()
    incomplete = dict(before)
    del incomplete["Sigma"]
    with pytest.raises(StateError, match="Sigma"):
        ctrl.load_state_dict(incomplete)
    corrupt = dict(before, A=np.full((2, 2), np.nan))
    with pytest.raises(StateError, match="A"):
        ctrl.load_state_dict(corrupt)
    with pytest.raises(StateError, match="calls"):
        ctrl.load_state_dict(dict(before, calls=-3))
    for key, value in before.items():
        np.testing.assert_array_equal(ctrl.state_dict()[key], value)


def test_reset_starts_over_exactly():
    sensors = _sensors(60, 3)
    ctrl = TipiController(3, 2)
    first = [ctrl.step(x) for x in sensors]
    ctrl.reset()
    assert ctrl.calls == 0
    np.testing.assert_array_equal([ctrl.step(x) for x in sensors], first)


def test_setting_c_and_a_by_hand_keeps_the_damping_targets():
    ctrl = TipiController(2, 2, TipiParams(damping=1e-3))
    ctrl.C = 0.5 * np.eye(2)
    ctrl.A = 2.0 * np.eye(2)
    state = ctrl.state_dict()
    np.testing.assert_array_equal(state["C_native"], 1.2 * np.eye(2))
    np.testing.assert_array_equal(state["A_native"], np.eye(2))
    for _ in range(21):
        ctrl.step(np.zeros(2))
    # Zero input: only the cubic pulls act at call 20, towards the unchanged targets.
    np.testing.assert_allclose(np.diag(ctrl.C), 0.5 + 1e-3 * 0.7**3, rtol=1e-14)
    np.testing.assert_allclose(np.diag(ctrl.A), 2.0 - 1e-3 * 1.0**3, rtol=1e-14)


def test_matrices_are_returned_as_copies():
    ctrl = TipiController(2, 2)
    ctrl.C[0, 0] = 99.0
    ctrl.A[0, 0] = 99.0
    assert ctrl.C[0, 0] == 1.0 and ctrl.A[0, 0] == 1.0


def test_parameters_changed_between_steps_act_from_the_next_step():
    # Linear scaling of the first TiPI update (tipi.md §8.4), with the rate changed live.
    sensors = _sensors(22, 2, seed=5) / 15
    base = TipiParams(eps_c=0.01, damping=0.0)
    steady, switched = TipiController(2, 2, base), TipiController(2, 2, base)
    for x in sensors[:21]:
        steady.step(x)
        switched.step(x)
    switched.params = switched.params.replace(eps_c=0.03)
    steady.step(sensors[21])
    switched.step(sensors[21])
    np.testing.assert_allclose(switched.C - np.eye(2), 3 * (steady.C - np.eye(2)), rtol=1e-9)
    with pytest.raises(ParameterError):
        switched.params = switched.params.replace(tau=0)
    assert switched.params.eps_c == 0.03


def test_an_initial_c_is_the_start_of_every_reset():
    initial = np.arange(6.0).reshape(2, 3) / 10
    ctrl = TipiController(3, 2, initial_C=initial)
    np.testing.assert_array_equal(ctrl.C, initial)
    for _ in range(30):
        ctrl.step(np.array([0.3, -0.2, 0.1]))
    assert not np.array_equal(ctrl.C, initial)  # it learned
    ctrl.reset()
    np.testing.assert_array_equal(ctrl.C, initial)
    with pytest.raises(ParameterError, match="shape"):
        TipiController(3, 2, initial_C=np.zeros((3, 2)))
