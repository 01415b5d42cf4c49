"""Parts of the TiPI rule the reference trajectories do not reach: any shape, tau ≥ 3,
smoothing, the extended model, cause-awareness and the pseudo-inverse."""

from __future__ import annotations

import numpy as np
import pytest

from controller.tipi import TipiController, TipiParams, pseudo_inverse


def _closed_loop(ctrl: TipiController, steps: int, seed: int) -> list[dict[str, np.ndarray]]:
    """Drive ctrl with a random linear plant; record what each call used and produced."""
    rng = np.random.default_rng(seed)
    n, m = ctrl.n_sensors, ctrl.n_motors
    plant_motor = rng.normal(0, 0.8, (n, m))
    x = np.zeros(n)
    record = []
    for _ in range(steps):
        y = ctrl.step(x)
        assert np.all(np.abs(y) < 1)
        record.append(
            {"x": x, "y": y, "xi": ctrl.prediction_error, "L": ctrl.L, "dx": ctrl.delta_x}
        )
        x = 0.5 * np.tanh(plant_motor @ y) + rng.uniform(-0.05, 0.05, n)
    return record


@pytest.mark.parametrize(("n", "m"), [(6, 3), (3, 6), (1, 4), (20, 10)])
def test_any_number_of_sensors_and_motors(n, m):
    ctrl = TipiController(n, m, TipiParams(eps_c=0.5))
    _closed_loop(ctrl, 120, seed=n * 10 + m)
    shapes = {"C": (m, n), "h": (m,), "A": (n, m), "b": (n,), "S": (n, n), "Sigma": (n, n)}
    for name, shape in shapes.items():
        value = getattr(ctrl, name)
        assert value.shape == shape and np.all(np.isfinite(value)), name
    assert not np.array_equal(ctrl.C, np.eye(m, n))
    assert np.all(np.isfinite(list(ctrl.stats.values())))


@pytest.mark.parametrize("tau", [3, 5, 19])
def test_delta_x_is_the_window_sum_of_propagated_errors(tau):
    # δx_t = Σ_{j<τ} (L_{t−1} ⋯ L_{t−j}) ξ_{t−j}, clipped: the product form of the recursion.
    ctrl = TipiController(3, 2, TipiParams(tau=tau, eps_c=0.5))
    record = _closed_loop(ctrl, 80, seed=tau)
    for call in range(60, 80):
        total, product = np.zeros(3), np.eye(3)
        for lag in range(tau):
            total += product @ record[call - lag]["xi"]
            product = product @ record[call - lag]["L"]
        np.testing.assert_allclose(record[call]["dx"], np.clip(total, -0.1, 0.1), atol=1e-14)


def test_exact_gradient_option_differs_only_for_tau_of_three_or_more():
    def run(tau: int, exact: bool) -> np.ndarray:
        ctrl = TipiController(2, 2, TipiParams(tau=tau, exact_gradient=exact, eps_c=1.0))
        _closed_loop(ctrl, 100, seed=1)
        return ctrl.C

    np.testing.assert_array_equal(run(2, exact=True), run(2, exact=False))
    assert not np.allclose(run(3, exact=True), run(3, exact=False), rtol=0, atol=1e-12)


def test_sensor_smoothing_is_an_exponential_average():
    ctrl = TipiController(1, 1, TipiParams(sensor_smoothing=3))
    for k in range(10):
        y = ctrl.step(np.ones(1))
        smoothed = 1 - (2 / 3) ** (k + 1)
        assert y[0] == pytest.approx(np.tanh(smoothed), rel=1e-14)


def test_s_is_fixed_unless_the_extended_model_is_on():
    fixed = TipiController(2, 2)
    _closed_loop(fixed, 60, seed=2)
    np.testing.assert_array_equal(fixed.S, 0.05 * np.eye(2))
    extended = TipiController(2, 2, TipiParams(extended_model=True))
    record = _closed_loop(extended, 21, seed=2)
    # First learning call: ΔS = clip(ε_A ξ x_{t−1}ᵀ − 10·damping·S, 0.1).
    expected = 0.05 * np.eye(2) + np.clip(
        0.05 * np.outer(record[20]["xi"], record[19]["x"]) - 10 * 1e-5 * 0.05 * np.eye(2),
        -0.1,
        0.1,
    )
    np.testing.assert_allclose(extended.S, expected, rtol=1e-14)


def test_causeaware_adds_the_pseudo_inverse_prediction_error_to_the_model_input():
    causeaware, eps_a = 0.1, 0.05
    ctrl = TipiController(2, 2, TipiParams(causeaware=causeaware, damping=0.0))
    record = _closed_loop(ctrl, 21, seed=3)
    # At call 20, A = I (so A⁺ = I) and C, h have not learned, so ŷ is the stored y_{19}.
    xi = record[20]["xi"]
    action = record[19]["y"] + causeaware * xi
    np.testing.assert_allclose(ctrl.A, np.eye(2) + np.clip(eps_a * np.outer(xi, action), -0.1, 0.1))


@pytest.mark.parametrize("shape", [(5, 2), (2, 5), (3, 3)])
def test_pseudo_inverse_is_moore_penrose_for_full_rank(shape):
    matrix = np.random.default_rng(sum(shape)).normal(size=shape)
    np.testing.assert_allclose(pseudo_inverse(matrix), np.linalg.pinv(matrix), atol=1e-12)


def test_pseudo_inverse_of_a_singular_matrix_is_finite():
    assert np.all(np.isfinite(pseudo_inverse(np.zeros((2, 3)))))
    assert np.all(np.isfinite(pseudo_inverse(np.ones((3, 3)))))
