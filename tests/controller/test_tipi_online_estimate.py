"""The online TiPI estimate ``stats["tipi"]`` (tipi.md §6 with its correction) against
independent truth: a Gaussian estimate computed here from the per-step samples, the closed form
of a fixed linear loop, and the self-amplifying 1-D plant of §8.5.

The estimate is the windowed Gaussian TiPI of the last W = max(50, 4n) samples of the
**unclipped** δx_t and of ξ_t; the learning rule's clip of δx (±0.1) must not reach it.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from controller.tipi import TipiController, TipiParams
from controller.tipi_kernel import DELTA_X_CLIP, GAIN_OFFSET, estimate_window

RIDGE_TOLERANCE = 1e-6
"""nats: what the estimate's relative ridge (1e-6 of the mean variance) may move it by against
the ridge-free value computed here."""
LEARNING_OFF = TipiParams(eps_c=0.0, eps_a=0.0)


def _gaussian_tipi(delta_x: np.ndarray, error: np.ndarray) -> float:
    """½ ln det ⟨δx δxᵀ⟩ − ½ ln det ⟨ξ ξᵀ⟩ of paired T×n samples, no ridge."""
    _, logdet_delta = np.linalg.slogdet(delta_x.T @ delta_x / len(delta_x))
    _, logdet_error = np.linalg.slogdet(error.T @ error / len(error))
    return 0.5 * (logdet_delta - logdet_error)


def _rotation(angle: float) -> np.ndarray:
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


def test_beyond_the_clip_the_estimate_is_the_gaussian_tipi_of_the_unclipped_samples():
    n, m, steps = 3, 2, 400
    ctrl = TipiController(n, m)  # learning on, defaults: the learning step clips δx
    rng = np.random.default_rng(7)
    plant = rng.normal(0.0, 0.8, (n, m))
    x = np.zeros(n)
    delta_x, error, clipped = [], [], []
    previous_error = np.zeros(n)
    checked = 0
    for call in range(steps):
        y = ctrl.step(x)
        if call >= 21:  # from call 21 on, each call samples (δx_t needs ξ_{t−1} and ξ_t)
            assert ctrl.estimate_samples == call - 20
            # δx_t rebuilt here from the learning call's ξ and L (tipi.md §3, tau = 2):
            rebuilt = ctrl.L @ previous_error + ctrl.prediction_error
            np.testing.assert_allclose(ctrl.estimate_delta_x, rebuilt, rtol=0, atol=1e-12)
            np.testing.assert_array_equal(ctrl.estimate_error, ctrl.prediction_error)
            np.testing.assert_allclose(
                ctrl.delta_x, np.clip(rebuilt, -DELTA_X_CLIP, DELTA_X_CLIP), atol=1e-12
            )
            delta_x.append(rebuilt)
            error.append(ctrl.prediction_error)
            clipped.append(ctrl.delta_x)
        previous_error = ctrl.prediction_error
        if len(delta_x) >= 4 * n and call % 25 == 0:
            window = slice(-estimate_window(n), None)
            expected = _gaussian_tipi(np.array(delta_x[window]), np.array(error[window]))
            assert ctrl.stats["tipi"] == pytest.approx(expected, abs=RIDGE_TOLERANCE)
            checked += 1
        x = plant @ y + rng.uniform(-0.5, 0.5, n)
    assert checked >= 14
    samples = np.array(delta_x)
    assert np.mean(np.abs(samples) > DELTA_X_CLIP) > 0.6  # most entries are beyond the clip
    last = slice(-estimate_window(n), None)
    assert ctrl.stats["tipi"] > 0.05
    # The clipped δx next to the unclipped ξ (the former statistic) is far below zero here.
    assert _gaussian_tipi(np.array(clipped[last]), np.array(error[last])) < -1.5
    window_delta_x, window_error = ctrl.estimate_window()
    np.testing.assert_allclose(window_delta_x, samples[last], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(window_error, np.array(error)[last])


@pytest.mark.parametrize(
    "loop_jacobian",
    [0.8 * _rotation(1.0), np.array([[0.155, 0.0], [0.05, 0.155]])],
    ids=["strong loop", "weak loop"],
)
def test_with_learning_off_the_estimate_matches_the_closed_form_of_the_linear_loop(
    loop_jacobian,
):
    # The controller's model is made exact: the plant is x' = A y + S x + noise with the
    # controller's own A, S (b = 0), so ξ_t is the noise. C is small, so tanh(C x) is linear to
    # about 1e-3 and L = A·diag(1.05 − tanh²(C x))·C + S stays at its working point
    # L0 = 1.05·A C + S. τ = 2: Σ = L0 D L0ᵀ + D and TiPI = ½ ln det(I + D⁻¹ L0 D L0ᵀ).
    C, S = 0.1 * np.eye(2), 0.05 * np.eye(2)
    A = (loop_jacobian - S) / (GAIN_OFFSET * 0.1)
    noise_factor = np.linalg.cholesky(np.array([[0.01, 0.004], [0.004, 0.005]]))
    D = noise_factor @ noise_factor.T
    ctrl = TipiController(2, 2, LEARNING_OFF, initial_C=C)
    ctrl.A = A
    working_point = A @ (np.diag(GAIN_OFFSET - np.tanh(ctrl.h) ** 2) @ ctrl.C) + ctrl.S
    np.testing.assert_allclose(working_point, loop_jacobian, atol=1e-12)
    added = working_point @ D @ working_point.T  # L D Lᵀ, added to D at the window's end
    closed_form = 0.5 * np.linalg.slogdet(np.eye(2) + np.linalg.solve(D, added))[1]

    window, windows = estimate_window(2), 50
    rng = np.random.default_rng(3)
    x = np.zeros(2)
    values = []  # the online value at the end of each of 50 disjoint windows
    while len(values) < windows:
        y = ctrl.step(x)
        if ctrl.estimate_samples == window * (len(values) + 1):  # one sample per call
            values.append(ctrl.stats["tipi"])
        x = A @ y + S @ x + noise_factor @ rng.normal(size=2)
    np.testing.assert_array_equal(ctrl.C, C)  # learning is off: nothing moved
    values = np.array(values)
    # Tolerance from the sample size: 5 standard errors of the mean of the 50 window values
    # (each from W = 50 samples; their spread is about 0.11 nats), plus 0.01 for the small-
    # sample bias of the log-determinants that does not cancel between δx and ξ.
    tolerance = 5 * values.std(ddof=1) / np.sqrt(windows) + 0.01
    assert values.mean() == pytest.approx(closed_form, abs=tolerance)
    assert values.mean() >= -tolerance  # a conditional MI: ≥ 0 up to estimation noise
    if closed_form > 0.3:
        assert np.all(values > 0)


def _one_d_estimates(params: TipiParams, steps: int, seed: int) -> np.ndarray:
    """tipi.md §8.5: x' = y + U(±0.05), C0 = 0.1; the online value every 100 steps."""
    ctrl = TipiController(1, 1, params, init_feedback_strength=0.1)
    noise = np.random.default_rng(seed).uniform(-0.05, 0.05, steps)
    x = np.zeros(1)
    values = []
    for t in range(steps):
        y = ctrl.step(x)
        if (t + 1) % 100 == 0:
            values.append(ctrl.stats["tipi"])
        x = y + noise[t]
    return np.array(values)


def test_the_estimate_rises_while_learning_amplifies_and_stays_flat_without_learning():
    learning = _one_d_estimates(TipiParams(), 10_000, seed=11)
    early, late = learning[10:20].mean(), learning[80:].mean()  # steps 1000-2000, 8000-10000
    assert early < 0.08  # spec (window 2000): 0.03 at t = 2000
    assert 0.15 <= late <= 0.35  # spec: 0.24 at t = 10 000, once C ≈ 1.23
    off = _one_d_estimates(LEARNING_OFF, 10_000, seed=11)
    # Learning off: C = 0.1, L ≈ 0.155, ξ ≈ the noise: TiPI ≈ ½ ln(1 + 0.1²) ≈ 0.005.
    assert abs(off[80:].mean() - off[10:20].mean()) < 0.02
    assert -0.01 < off[10:].mean() < 0.03


def _plain(state: dict) -> dict:
    return {k: v.tolist() if isinstance(v, np.ndarray) else v for k, v in state.items()}


def test_the_estimate_resumes_bit_for_bit_and_starts_over_on_reset():
    sensors = np.random.default_rng(2).uniform(-0.5, 0.5, (400, 3))
    straight, interrupted = TipiController(3, 2), TipiController(3, 2)
    for x in sensors[:170]:  # mid-window
        straight.step(x)
        interrupted.step(x)
    resumed = TipiController(3, 2)
    resumed.load_state_dict(json.loads(json.dumps(_plain(interrupted.state_dict()))))
    assert resumed.estimate_samples == straight.estimate_samples == 170 - 21
    for x in sensors[170:]:
        resumed.step(x)
        straight.step(x)
        assert resumed.stats == straight.stats
    resumed.reset()
    assert resumed.estimate_samples == 0 and math.isnan(resumed.stats["tipi"])


def test_a_state_saved_before_the_estimate_had_its_samples_loads_with_a_fresh_estimate():
    sensors = np.random.default_rng(4).uniform(-0.5, 0.5, (300, 3))
    reference = TipiController(3, 2)
    for x in sensors[:150]:
        reference.step(x)
    legacy = {k: v for k, v in reference.state_dict().items() if not k.startswith("estimate_")}
    legacy |= {"params.tipi_estimate_rate": 0.01, "delta_x_covariance": np.eye(3)}
    legacy |= {"error_covariance": np.eye(3)}
    loaded = TipiController(3, 2)
    loaded.load_state_dict(legacy)
    assert loaded.estimate_samples == 0
    for x in sensors[150:]:
        np.testing.assert_array_equal(loaded.step(x), reference.step(x))
    # The estimate's buffers started as the learning rule's, so even its first sample is
    # exact: a full window later both estimates agree.
    assert loaded.estimate_samples == 150 >= estimate_window(3)
    for mine, theirs in zip(loaded.estimate_window(), reference.estimate_window(), strict=True):
        np.testing.assert_array_equal(mine, theirs)
    assert loaded.stats == reference.stats
