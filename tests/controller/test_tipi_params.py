"""Parameter validation and input errors of the TiPI controller: clear errors, state untouched."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.errors import ControllerError, ParameterError, SensorError, StateError
from controller.tipi import TipiController, TipiParams


def test_defaults_are_those_of_the_spec():
    params = TipiParams()
    assert params == TipiParams(
        eps_c=0.1,
        eps_a=0.05,
        sense=1.0,
        damping=1e-5,
        causeaware=0.0,
        tau=2,
        metric=True,
        use_sigma=True,
        eps_sigma=0.01,
        factor_h=1.0,
        sensor_smoothing=1,
        extended_model=False,
    )
    assert params.exact_gradient is False


@pytest.mark.parametrize(
    "changes",
    [
        {"eps_c": -0.1},
        {"eps_a": -1e-9},
        {"sense": -1.0},
        {"damping": -1e-5},
        {"causeaware": -0.01},
        {"factor_h": -1.0},
        {"eps_sigma": -0.01},
        {"eps_sigma": 1.5},
        {"eps_c": math.nan},
        {"eps_a": math.inf},
        {"eps_c": "0.1"},
        {"eps_c": True},
        {"tau": 1},
        {"tau": 20},
        {"tau": 2.5},
        {"tau": "3"},
        {"sensor_smoothing": 0},
        {"sensor_smoothing": 20},
        {"metric": "yes"},
        {"use_sigma": 2},
    ],
)
def test_bad_parameters_raise_a_parameter_error_naming_the_parameter(changes):
    (name,) = changes
    with pytest.raises(ParameterError, match=name):
        TipiParams(**changes)
    with pytest.raises(ParameterError, match=name):
        TipiParams().replace(**changes)


def test_parameter_errors_are_value_errors():
    assert issubclass(ParameterError, ControllerError)
    assert issubclass(ControllerError, ValueError)


def test_replace_rejects_unknown_names_and_lists_the_valid_ones():
    with pytest.raises(ParameterError, match="valid names"):
        TipiParams().replace(epsC=0.3)


def test_replace_returns_a_validated_copy():
    params = TipiParams()
    changed = params.replace(eps_c=0.3, tau=3.0)
    assert changed.eps_c == 0.3 and changed.tau == 3 and isinstance(changed.tau, int)
    assert params.eps_c == 0.1


def test_params_round_trip_through_a_dict():
    params = TipiParams(eps_c=0.02, sense=6.0, damping=0.0, tau=4, metric=False)
    assert TipiParams.from_dict(params.as_dict()) == params


@pytest.mark.parametrize("sizes", [(0, 3), (6, 0), (2.5, 1), (-1, 2)])
def test_bad_dimensions_are_rejected(sizes):
    with pytest.raises(ParameterError):
        TipiController(*sizes)


def test_params_must_be_tipi_params():
    ctrl = TipiController(2, 2)
    with pytest.raises(ParameterError, match="replace"):
        ctrl.params = {"eps_c": 0.3}


@pytest.fixture
def warm_controller() -> TipiController:
    ctrl = TipiController(3, 2)
    for x in np.random.default_rng(0).uniform(-0.1, 0.1, (40, 3)):
        ctrl.step(x)
    return ctrl


def _snapshot(ctrl: TipiController) -> dict:
    return {k: np.copy(v) for k, v in ctrl.state_dict().items()}


def _assert_unchanged(ctrl: TipiController, before: dict) -> None:
    after = ctrl.state_dict()
    for key, value in before.items():
        np.testing.assert_array_equal(after[key], value, err_msg=key)


@pytest.mark.parametrize(
    "sensors", [np.zeros(2), np.zeros(4), np.zeros((3, 1)), np.zeros((1, 3)), [], "abc"]
)
def test_wrong_sensor_vectors_raise_and_leave_the_state_alone(warm_controller, sensors):
    before = _snapshot(warm_controller)
    with pytest.raises(SensorError, match="sensor"):
        warm_controller.step(sensors)
    _assert_unchanged(warm_controller, before)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_sensors_never_corrupt_the_learned_state(warm_controller, bad):
    before = _snapshot(warm_controller)
    with pytest.raises(SensorError, match=r"channels \[1\]"):
        warm_controller.step(np.array([0.0, bad, 0.0]))
    _assert_unchanged(warm_controller, before)
    motors = warm_controller.step(np.zeros(3))  # and it carries on normally
    assert np.all(np.isfinite(motors))


def test_overflowing_sensors_raise_a_state_error_and_leave_the_state_alone(warm_controller):
    before = _snapshot(warm_controller)
    with pytest.raises(StateError, match="unchanged"):
        warm_controller.step(np.full(3, 1e300))
    _assert_unchanged(warm_controller, before)


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("C", np.zeros((3, 2))),
        ("A", np.zeros((2, 3))),
        ("h", np.zeros(3)),
        ("b", np.zeros(2)),
        ("S", np.zeros((3, 2))),
        ("Sigma", np.zeros(3)),
        ("C", np.full((2, 3), np.nan)),
    ],
)
def test_setting_a_matrix_of_the_wrong_shape_or_non_finite_raises(warm_controller, name, value):
    with pytest.raises(StateError, match=name):
        setattr(warm_controller, name, value)
