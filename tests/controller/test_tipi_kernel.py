"""The compiled TiPI kernel against a plain NumPy transcription of tipi.md §3.

The reference below is written with whole-array NumPy operations in the order of the spec's
pseudo-code; the kernel must agree with it to rounding for every option and shape.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from controller.tipi import TipiController, TipiParams, pseudo_inverse
from controller.tipi_kernel import (
    BUFFER_SIZE,
    C_DAMPING_CLIP,
    C_RATE_DIVISOR,
    C_STEP_CLIP,
    DELTA_X_CLIP,
    GAIN_OFFSET,
    H_STEP_CLIP,
    MODEL_STEP_CLIP,
    PINV_RIDGE,
    S_DECAY_FACTOR,
    SIGMA_RIDGE,
)

TOLERANCE = 1e-12


def _updated_covariance(covariance: np.ndarray, sample: np.ndarray, rate: float) -> np.ndarray:
    return covariance + rate * (np.outer(sample, sample) - covariance)


def _reference_state(ctrl: TipiController) -> SimpleNamespace:
    saved = ctrl.state_dict()
    fields = {k: v for k, v in saved.items() if isinstance(v, np.ndarray)}
    return SimpleNamespace(
        **fields, calls=saved["calls"], estimate_samples=saved["estimate_samples"]
    )


def reference_advance(
    params: TipiParams, state: SimpleNamespace, sensors: np.ndarray
) -> np.ndarray:
    """One controller call (tipi.md §3): smooth, act, learn; updates ``state`` in place.

    ``sensors`` must already be a validated float64 vector. Returns the motor vector, computed
    before learning (pitfall P9).
    """
    k = state.calls
    slot = k % BUFFER_SIZE
    smoothing = params.sensor_smoothing
    if smoothing == 1:
        state.smoothed_sensors = sensors.copy()
    else:
        previous = state.smoothed_sensors
        state.smoothed_sensors = previous + (sensors - previous) / smoothing
    state.sensor_buffer[slot] = state.smoothed_sensors
    motors = np.tanh(state.C @ state.smoothed_sensors + state.h)
    state.motor_buffer[slot] = motors
    if k >= BUFFER_SIZE:
        if params.eps_c != 0 or params.eps_a != 0:
            _learn(params, state, k)
            _sample_estimate(params, state, k, state.prediction_error, state.jacobian)
        else:
            # Learning off: the learning state stays as it is; the estimate still samples.
            previous = (k - 1) % BUFFER_SIZE
            x_previous = state.sensor_buffer[previous]
            error = state.sensor_buffer[slot] - (
                state.A @ state.motor_buffer[previous] + state.b + state.S @ x_previous
            )
            gain = GAIN_OFFSET - np.tanh(state.C @ x_previous + state.h) ** 2
            jacobian = state.A @ (gain[:, None] * state.C) + state.S
            _sample_estimate(params, state, k, error, jacobian)
    state.calls = k + 1
    return motors


def _sample_estimate(
    params: TipiParams,
    state: SimpleNamespace,
    k: int,
    error: np.ndarray,
    jacobian: np.ndarray,
) -> None:
    """The TiPI estimate's record of call k: ξ_k and L_{k−1} in its own buffers, then the
    sample (unclipped δx_k, ξ_k) once tau errors are recorded, by the product form
    δx_k = Σ_{j<τ} (L_{k−1} ⋯ L_{k−j}) ξ_{k−j}."""
    state.estimate_error_buffer[k % BUFFER_SIZE] = error
    state.estimate_jacobian_buffer[(k - 1) % BUFFER_SIZE] = jacobian
    if k - BUFFER_SIZE + 1 < params.tau:
        return
    delta_x, product = np.zeros_like(error), np.eye(len(error))
    for lag in range(params.tau):
        delta_x = delta_x + product @ state.estimate_error_buffer[(k - lag) % BUFFER_SIZE]
        product = product @ state.estimate_jacobian_buffer[(k - lag - 1) % BUFFER_SIZE]
    row = state.estimate_samples % len(state.estimate_delta_x_window)
    state.estimate_delta_x_window[row] = delta_x
    state.estimate_error_window[row] = error
    state.estimate_delta_x = delta_x
    state.estimate_error = error.copy()
    state.estimate_samples += 1


def _learn(params: TipiParams, state: SimpleNamespace, k: int) -> None:
    """Learning of call k from the transition (x̃_{k−1}, y_{k−1}) → x̃_k."""
    previous, current = (k - 1) % BUFFER_SIZE, k % BUFFER_SIZE
    x_previous = state.sensor_buffer[previous]
    y_previous = state.motor_buffer[previous]
    x_current = state.sensor_buffer[current]
    # ξ uses the stored action; the gains and the model update use the action recomputed with
    # the current C and h (pitfall P2).
    error = x_current - (state.A @ y_previous + state.b + state.S @ x_previous)
    state.error_buffer[current] = error
    y_recomputed = np.tanh(state.C @ x_previous + state.h)
    gain = GAIN_OFFSET - y_recomputed**2
    state.gain_buffer[previous] = gain
    jacobian = state.A @ (gain[:, None] * state.C) + state.S
    state.jacobian_buffer[previous] = jacobian

    window = params.tau
    deltas = _propagated_errors(state, k, window)
    if params.use_sigma:
        state.Sigma = _updated_covariance(state.Sigma, deltas[0], params.eps_sigma)
    gradients = _information_gradients(params, state, k, window, deltas[0])
    if params.eps_c > 0:
        _learn_controller(params, state, k, window, deltas, gradients)
    if params.eps_a > 0:
        _learn_model(params, state, error, y_recomputed, x_previous)

    state.delta_x = deltas[0]
    state.prediction_error = error
    state.jacobian = jacobian


def _propagated_errors(state: SimpleNamespace, k: int, window: int) -> list[np.ndarray]:
    """δx_{t−l} for l = 0..window, propagated from δx_{t−window} = 0; only δx_t is clipped."""
    deltas = [np.zeros(state.b.shape[0]) for _ in range(window + 1)]
    for lag in range(window - 1, -1, -1):
        deltas[lag] = (
            state.jacobian_buffer[(k - lag - 1) % BUFFER_SIZE] @ deltas[lag + 1]
            + state.error_buffer[(k - lag) % BUFFER_SIZE]
        )
    deltas[0] = np.clip(deltas[0], -DELTA_X_CLIP, DELTA_X_CLIP)
    return deltas


def _information_gradients(
    params: TipiParams, state: SimpleNamespace, k: int, window: int, delta_x: np.ndarray
) -> list[np.ndarray | None]:
    """u[l] for l = 1..window−1: Σ⁻¹δx_t carried back through the transposed Jacobians."""
    gradients: list[np.ndarray | None] = [None] * (window + 1)
    if params.use_sigma:
        regularised = state.Sigma + SIGMA_RIDGE * np.eye(state.Sigma.shape[0])
        gradients[1] = np.linalg.inv(regularised) @ delta_x
    else:
        gradients[1] = delta_x
    # The reference uses L_{t−l} here; the exact chain rule needs L_{t−l+1} (pitfall P6).
    shift = 1 if params.exact_gradient else 0
    for lag in range(2, window):
        jacobian = state.jacobian_buffer[(k - lag + shift) % BUFFER_SIZE]
        gradients[lag] = jacobian.T @ gradients[lag - 1]
    return gradients


def _learn_controller(
    params: TipiParams,
    state: SimpleNamespace,
    k: int,
    window: int,
    deltas: list[np.ndarray],
    gradients: list[np.ndarray | None],
) -> None:
    """Gradient step on C and h, one clipped step per window lag, then the damping pull."""
    rate = params.eps_c / (C_RATE_DIVISOR * (window - 1))
    for lag in range(1, window):
        slot = (k - lag) % BUFFER_SIZE
        y_lag, x_lag, gain_lag = (
            state.motor_buffer[slot],
            state.sensor_buffer[slot],
            state.gain_buffer[slot],
        )
        mu = gain_lag * (state.A.T @ gradients[lag])
        # C is updated in place within the loop, so later lags see the new C (pitfall P4).
        gamma = 2.0 * params.sense * mu * (state.C @ deltas[lag])
        weight = (1.0 / gain_lag) ** 2 if params.metric else np.ones_like(gain_lag)
        hebbian = np.outer(mu, deltas[lag]) - np.outer(gamma * y_lag, x_lag)
        state.C = state.C + _clipped(rate * (weight[:, None] * hebbian), C_STEP_CLIP)
        state.h = state.h + _clipped(
            -rate * params.factor_h * (weight * gamma * y_lag), H_STEP_CLIP
        )
    if params.damping != 0:
        pull = params.damping * (state.C_native - state.C) ** 3
        state.C = state.C + _clipped(pull, C_DAMPING_CLIP)


def _learn_model(
    params: TipiParams,
    state: SimpleNamespace,
    error: np.ndarray,
    y_recomputed: np.ndarray,
    x_previous: np.ndarray,
) -> None:
    """Error-times-input step on A (and S), the damping pull of A, and the b step with decay."""
    action = y_recomputed
    if params.causeaware != 0:
        # The reference computes A⁺ξ even for causeaware = 0, where it can only turn a singular
        # A into NaN (P10); skipping it there leaves every finite result unchanged.
        action = y_recomputed + params.causeaware * (reference_pseudo_inverse(state.A) @ error)
    state.A = state.A + _clipped(params.eps_a * np.outer(error, action), MODEL_STEP_CLIP)
    if params.damping != 0:
        pull = params.damping * (state.A_native - state.A) ** 3
        state.A = state.A + _clipped(pull, MODEL_STEP_CLIP)
    if params.extended_model:
        decay = S_DECAY_FACTOR * params.damping * state.S
        step = params.eps_a * np.outer(error, x_previous) - decay
        state.S = state.S + _clipped(step, MODEL_STEP_CLIP)
    state.b = state.b + _clipped(params.eps_a * error - params.damping * state.b, MODEL_STEP_CLIP)


def reference_pseudo_inverse(matrix: np.ndarray) -> np.ndarray:
    """Moore–Penrose inverse of a full-rank (r, c) matrix through its smaller Gram matrix.

    ``inv(MᵀM) Mᵀ`` for r > c, else ``Mᵀ inv(MMᵀ)``; a ridge of 1e-8 is added to the Gram
    matrix only when its plain inverse fails or is not finite, as the reference does.
    """
    rows, cols = matrix.shape
    if rows > cols:
        return _robust_inverse(matrix.T @ matrix) @ matrix.T
    return matrix.T @ _robust_inverse(matrix @ matrix.T)


def _robust_inverse(square: np.ndarray) -> np.ndarray:
    try:
        inverse = np.linalg.inv(square)
        if np.all(np.isfinite(inverse)):
            return inverse
    except np.linalg.LinAlgError:
        pass
    return np.linalg.inv(square + PINV_RIDGE * np.eye(square.shape[0]))


def _clipped(values: np.ndarray, bound: float) -> np.ndarray:
    return np.clip(values, -bound, bound)


OPTIONS = [
    {},
    {"tau": 3},
    {"tau": 7, "exact_gradient": True},
    {"metric": False, "use_sigma": False, "eps_c": 1.0},
    {"sensor_smoothing": 3, "factor_h": 2.0, "sense": 4.0},
    {"extended_model": True, "causeaware": 0.05, "damping": 1e-3},
    {"eps_c": 0.0},
    {"eps_a": 0.0, "eps_sigma": 0.2},
    {"eps_c": 0.0, "eps_a": 0.0},
]


@pytest.mark.parametrize("options", OPTIONS, ids=lambda options: str(options) or "defaults")
@pytest.mark.parametrize(("n", "m"), [(1, 1), (2, 3), (6, 3), (4, 1)])
def test_kernel_matches_the_numpy_reference(options, n, m):
    params = TipiParams(eps_c=0.5, **options) if "eps_c" not in options else TipiParams(**options)
    ctrl = TipiController(n, m, params, init_feedback_strength=0.8)
    reference = _reference_state(ctrl)
    rng = np.random.default_rng(n * 7 + m)
    plant = rng.normal(0, 1.0, (n, m))
    x = np.zeros(n)
    for call in range(90):
        motors = ctrl.step(x)
        expected = reference_advance(params, reference, x)
        np.testing.assert_allclose(motors, expected, rtol=0, atol=TOLERANCE)
        if call % 10 == 9:
            for name, value in ctrl.state_dict().items():
                if isinstance(value, np.ndarray):
                    np.testing.assert_allclose(
                        value, getattr(reference, name), rtol=0, atol=TOLERANCE, err_msg=name
                    )
            assert ctrl.estimate_samples == reference.estimate_samples
        x = np.tanh(plant @ motors) + rng.uniform(-0.05, 0.05, n)


@pytest.mark.parametrize("shape", [(5, 2), (2, 5), (3, 3), (1, 1)])
def test_pseudo_inverse_matches_the_reference(shape):
    matrix = np.random.default_rng(sum(shape)).normal(size=shape)
    np.testing.assert_allclose(pseudo_inverse(matrix), reference_pseudo_inverse(matrix), atol=1e-12)
