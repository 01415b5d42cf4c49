"""The TiPI estimates against closed-form values, and the per-step statistics (the online
estimate included, rebuilt from the recorded rows) against the reference trajectory E."""

from __future__ import annotations

import math

import numpy as np
import pytest

from controller.tipi import TipiController
from controller.tipi_estimate import RELATIVE_RIDGE, gaussian_tipi, windowed_tipi
from controller.tipi_kernel import ESTIMATE_STEPS_PER_SENSOR, ESTIMATE_WINDOW_STEPS


def test_windowed_tipi_of_a_scalar_window_two_process_is_half_log_one_plus_a_squared():
    a, samples = 0.9, 400_000
    xi = np.random.default_rng(0).normal(size=samples + 1)
    delta_x = a * xi[:-1] + xi[1:]
    assert windowed_tipi(delta_x, xi[1:], ridge=0.0) == pytest.approx(
        0.5 * np.log(1 + a**2), abs=0.005
    )  # 0.2967


def test_gaussian_tipi_of_isotropic_noise_sums_over_singular_values():
    # τ = 2, constant L, D = σ²I: Σ = σ²(L Lᵀ + I), TiPI = ½ Σ ln(1 + s_i²).
    L = np.array([[0.5, -1.2, 0.0], [0.3, 0.4, 0.2], [0.0, 0.1, 0.9]])
    variance = 0.01
    sigma = variance * (L @ L.T + np.eye(3))
    singular = np.linalg.svd(L, compute_uv=False)
    expected = 0.5 * np.sum(np.log1p(singular**2))
    assert gaussian_tipi(sigma, variance * np.eye(3), ridge=0.0) == pytest.approx(expected, 1e-12)


def test_step_statistics_follow_the_reference_trajectory(reference_dir):
    path = reference_dir / "tipi" / "run_E.csv"
    header = path.open().readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1)
    row = {name: data[:, i] for i, name in enumerate(header)}
    ctrl = TipiController(1, 1)
    window = max(ESTIMATE_WINDOW_STEPS, ESTIMATE_STEPS_PER_SENSOR)
    samples: list[tuple[float, float]] = []  # (unclipped δx_t, ξ_t) from the recorded rows
    previous_xi = 0.0
    for t, x in enumerate(row["x_00"]):
        ctrl.step(np.array([x]))
        stats = ctrl.stats
        assert stats["c_norm"] == pytest.approx(abs(row["C_00"][t]), abs=1e-12)
        if t < 20:
            assert math.isnan(stats["tipi"]) and stats["learning"] == 0.0
            continue
        # ξ_t = x_t − (A y_{t−1} + b + S x_{t−1}) with the model as it stood after call t−1.
        before = t - 1
        prediction = row["A_00"][before] * row["y_00"][before] + row["b_00"][before]
        xi = x - (prediction + row["S_00"][before] * row["x_00"][before])
        assert stats["prediction_error"] == pytest.approx(abs(xi), abs=1e-12)
        assert stats["l_max_singular"] == pytest.approx(abs(row["L_00"][t]), abs=1e-12)
        assert stats["learning"] == 1.0
        if t > 20:  # from call 21 the window holds ξ_{t−1} and ξ_t
            delta_x = row["L_00"][t] * previous_xi + xi  # recorded L_{t−1}, not clipped
            assert np.clip(delta_x, -0.1, 0.1) == pytest.approx(row["ds0_00"][t], abs=1e-12)
            samples.append((delta_x, xi))
        previous_xi = xi
        recent = np.array(samples[-window:])
        if len(recent) < ESTIMATE_STEPS_PER_SENSOR:
            assert math.isnan(stats["tipi"])
            continue
        delta_variance, error_variance = np.mean(recent**2, axis=0)
        ridge = RELATIVE_RIDGE * max(delta_variance, error_variance)
        expected = 0.5 * np.log((delta_variance + ridge) / (error_variance + ridge))
        assert stats["tipi"] == pytest.approx(expected, abs=1e-9)
