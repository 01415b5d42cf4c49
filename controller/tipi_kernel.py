"""The compiled TiPI step: the state's array layout and the numba kernel that advances it.

The kernel transcribes ``shared/specs/tipi.md`` §3 loop by loop; ``tests/controller/
test_tipi_kernel.py`` holds a plain NumPy transcription that it is compared with. Beside the
rule, it records the samples of the online TiPI estimate (the unclipped δx_t and ξ_t, in
buffers of their own that learning never reads, learning on or off; §6, correction). The Python
shell (:mod:`controller.tipi`) validates input and owns two states: the kernel copies the current
one into the spare, advances the spare and reports whether everything stayed finite, so a failed
step never touches the current state.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

BUFFER_SIZE = 20
"""Slots of the ring buffers; learning starts once they are full (call 20). Limits tau to 19."""
GAIN_OFFSET = 1.05
"""Regularised derivative of tanh: g'(z) = 1.05 − tanh(z)², never below 0.05 (pitfall P1)."""
DELTA_X_CLIP = 0.1
"""Clamp of the propagated error δx_t (only d[0] is clipped, P3)."""
SIGMA_RIDGE = 1e-4
"""Added to Σ before inverting it."""
PINV_RIDGE = 1e-8
"""Added to the Gram matrix of A only when its plain inverse fails or is not finite."""
C_STEP_CLIP = 0.015
"""Clamp of each per-window-lag C update."""
H_STEP_CLIP = 0.05
"""Clamp of each per-window-lag h update."""
C_DAMPING_CLIP = 0.05
"""Clamp of the cubic pull of C towards its native value."""
MODEL_STEP_CLIP = 0.1
"""Clamp of each A, S and b update."""
C_RATE_DIVISOR = 100.0
"""The effective controller rate is eps_c / (100 (tau − 1))."""
S_DECAY_FACTOR = 10.0
"""S decays at 10·damping in the extended model."""
INITIAL_SIGMA = 0.01
INITIAL_S = 0.05
NATIVE_C_GAIN = 1.2
ESTIMATE_WINDOW_STEPS = 50
"""Samples (one per call) in the sliding window behind the online TiPI estimate, at least;
:func:`estimate_window` widens it to 4·n for n sensors. A sliding window, not a running mean
from the start: the untrained model's large ξ of the first learning calls leaves the estimate
after W calls (50: within the first third of a 200-step inchworm run), while 50 samples still
resolve the 1-D noise-floor TiPI of tipi.md §8.5 (about 0.1 nats of spread per window)."""
ESTIMATE_STEPS_PER_SENSOR = 4
"""Samples per sensor channel the estimate needs: its window is at least 4·n long, and
``stats["tipi"]`` is NaN (no estimate) until it holds 4·n samples, so that the n×n sample
covariances are well determined."""


class KernelParams(NamedTuple):
    """The learning parameters as the kernel reads them (see ``controller.tipi.TipiParams``)."""

    eps_c: float
    eps_a: float
    sense: float
    damping: float
    causeaware: float
    tau: int
    metric: bool
    use_sigma: bool
    eps_sigma: float
    factor_h: float
    sensor_smoothing: int
    extended_model: bool
    exact_gradient: bool


class TipiState(NamedTuple):
    """Everything a TiPI controller remembers (n sensors, m motors, B = 20 buffer slots).

    Attributes:
        C: (m, n) controller matrix.  h: (m,) controller bias.
        A: (n, m) model of the motor effect.  S: (n, n) model of the sensor self-effect.
        b: (n,) model bias.  Sigma: (n, n) running covariance of δx.
        C_native, A_native: targets of the damping pull (1.2·eye(m, n) and eye(n, m)).
        smoothed_sensors: (n,) sensor vector after smoothing, as last seen.
        sensor_buffer: (B, n) smoothed sensors by call index mod B.
        motor_buffer: (B, m) motors returned.  gain_buffer: (B, m) g' vectors (start at 1).
        error_buffer: (B, n) prediction errors ξ.  jacobian_buffer: (B, n, n) loop Jacobians L.
        calls: (1,) number of steps taken (a float64 holding an integer).
        delta_x, prediction_error, jacobian: δx_t (clipped), ξ_t and L of the last learning
            call (zeros before the first).

    The online TiPI estimate keeps its own record, apart from the learning rule's buffers and
    never read by learning: ξ and L at every call from call 20 on, learning on or off, and one
    sample per call from call 20 + tau − 1 on (once δx_t has all the errors of its window);
    W = :func:`estimate_window` (n):

        estimate_error_buffer: (B, n) ξ by call index mod B.
        estimate_jacobian_buffer: (B, n, n) L by call index mod B (slot k − 1 at call k, as in
            ``jacobian_buffer``).
        estimate_delta_x, estimate_error: (n,) the last sample: the **unclipped** δx_t
            propagated through the window and the ξ_t of the same call (zeros before the first).
        estimate_delta_x_window, estimate_error_window: (W, n) the samples by sample index
            mod W.
        estimate_samples: (1,) number of samples taken (a float64 holding an integer).
    """

    C: np.ndarray
    h: np.ndarray
    A: np.ndarray
    S: np.ndarray
    b: np.ndarray
    Sigma: np.ndarray
    C_native: np.ndarray
    A_native: np.ndarray
    smoothed_sensors: np.ndarray
    sensor_buffer: np.ndarray
    motor_buffer: np.ndarray
    gain_buffer: np.ndarray
    error_buffer: np.ndarray
    jacobian_buffer: np.ndarray
    calls: np.ndarray
    delta_x: np.ndarray
    prediction_error: np.ndarray
    jacobian: np.ndarray
    estimate_error_buffer: np.ndarray
    estimate_jacobian_buffer: np.ndarray
    estimate_delta_x: np.ndarray
    estimate_error: np.ndarray
    estimate_delta_x_window: np.ndarray
    estimate_error_window: np.ndarray
    estimate_samples: np.ndarray


@njit(cache=True, nogil=True)
def estimate_window(n_sensors: int) -> int:
    """W, the samples behind the online TiPI estimate: max(50, 4·n) for n sensors."""
    return max(ESTIMATE_WINDOW_STEPS, ESTIMATE_STEPS_PER_SENSOR * n_sensors)


def state_size(n_sensors: int, n_motors: int) -> int:
    """Length of the flat float64 array that holds a whole :class:`TipiState`."""
    n, m, B, W = n_sensors, n_motors, BUFFER_SIZE, estimate_window(n_sensors)
    matrices = 4 * m * n + 4 * n * n
    vectors = m + 5 * n
    buffers = B * (3 * n + 2 * m + 2 * n * n)
    return matrices + vectors + buffers + 2 * W * n + 2


@njit(cache=True, nogil=True)
def state_views(flat: np.ndarray, n: int, m: int) -> TipiState:
    """The fields of a state as views into one flat array (one array crosses into the kernel).

    The order of the fields here is the layout of the flat array.
    """
    B = BUFFER_SIZE
    C, at = _view(flat, 0, m, n)
    h, at = _view(flat, at, m, 1)
    A, at = _view(flat, at, n, m)
    S, at = _view(flat, at, n, n)
    b, at = _view(flat, at, n, 1)
    Sigma, at = _view(flat, at, n, n)
    C_native, at = _view(flat, at, m, n)
    A_native, at = _view(flat, at, n, m)
    smoothed_sensors, at = _view(flat, at, n, 1)
    sensor_buffer, at = _view(flat, at, B, n)
    motor_buffer, at = _view(flat, at, B, m)
    gain_buffer, at = _view(flat, at, B, m)
    error_buffer, at = _view(flat, at, B, n)
    jacobian_buffer = flat[at : at + B * n * n].reshape((B, n, n))
    at += B * n * n
    calls, at = _view(flat, at, 1, 1)
    delta_x, at = _view(flat, at, n, 1)
    prediction_error, at = _view(flat, at, n, 1)
    jacobian, at = _view(flat, at, n, n)
    estimate_error_buffer, at = _view(flat, at, B, n)
    estimate_jacobian_buffer = flat[at : at + B * n * n].reshape((B, n, n))
    at += B * n * n
    estimate_delta_x, at = _view(flat, at, n, 1)
    estimate_error, at = _view(flat, at, n, 1)
    W = estimate_window(n)
    estimate_delta_x_window, at = _view(flat, at, W, n)
    estimate_error_window, at = _view(flat, at, W, n)
    estimate_samples, at = _view(flat, at, 1, 1)
    return TipiState(
        C,
        h[:, 0],
        A,
        S,
        b[:, 0],
        Sigma,
        C_native,
        A_native,
        smoothed_sensors[:, 0],
        sensor_buffer,
        motor_buffer,
        gain_buffer,
        error_buffer,
        jacobian_buffer,
        calls[:, 0],
        delta_x[:, 0],
        prediction_error[:, 0],
        jacobian,
        estimate_error_buffer,
        estimate_jacobian_buffer,
        estimate_delta_x[:, 0],
        estimate_error[:, 0],
        estimate_delta_x_window,
        estimate_error_window,
        estimate_samples[:, 0],
    )


@njit(cache=True, nogil=True)
def _view(flat: np.ndarray, start: int, rows: int, cols: int) -> tuple[np.ndarray, int]:
    end = start + rows * cols
    return flat[start:end].reshape((rows, cols)), end


def initial_state(n_sensors: int, n_motors: int, init_feedback_strength: float) -> np.ndarray:
    """The flat state of a fresh controller (tipi.md §2); see :func:`state_views`."""
    n, m = n_sensors, n_motors
    flat = np.zeros(state_size(n, m))
    state = state_views(flat, n, m)
    state.C[:] = init_feedback_strength * np.eye(m, n)
    state.A[:] = np.eye(n, m)
    state.S[:] = INITIAL_S * np.eye(n)
    state.Sigma[:] = INITIAL_SIGMA * np.eye(n)
    state.C_native[:] = NATIVE_C_GAIN * np.eye(m, n)
    state.A_native[:] = np.eye(n, m)
    state.gain_buffer[:] = 1.0
    return flat


@njit(cache=True, nogil=True)
def tipi_step(
    params: np.ndarray,
    state: np.ndarray,
    following: np.ndarray,
    sensors: np.ndarray,
    motors: np.ndarray,
) -> bool:
    """One controller call (smooth, act, learn) from the flat ``state`` into ``following``.

    ``params`` is :func:`params_vector` output; ``state`` is only read. ``motors`` receives the
    action, computed before learning (P9). Returns whether every value written is finite and
    the TiPI estimate's sums over its window stay finite.
    """
    _copy(state, following)
    views = state_views(following, sensors.shape[0], motors.shape[0])
    _step(_unpacked(params), views, sensors, motors)
    # Every field is a view into the flat array, so one pass checks the whole new state.
    return _all_finite(following) and _all_finite(motors) and _estimate_bounded(views)


@njit(cache=True, nogil=True)
def _step(params: KernelParams, s: TipiState, sensors: np.ndarray, motors: np.ndarray) -> None:
    k = int(s.calls[0])
    slot = k % BUFFER_SIZE
    if params.sensor_smoothing == 1:
        _copy(sensors, s.smoothed_sensors)
    else:
        for i in range(sensors.shape[0]):
            previous = s.smoothed_sensors[i]
            s.smoothed_sensors[i] = previous + (sensors[i] - previous) / params.sensor_smoothing
    _copy(s.smoothed_sensors, s.sensor_buffer[slot])
    drive = _matvec(s.C, s.smoothed_sensors)
    for i in range(motors.shape[0]):
        motors[i] = math.tanh(drive[i] + s.h[i])
    _copy(motors, s.motor_buffer[slot])
    if k >= BUFFER_SIZE:
        if params.eps_c != 0 or params.eps_a != 0:
            _learn(params, s, k)
            _sample_estimate(params.tau, s, k, s.prediction_error, s.jacobian)
        else:
            # Learning off: the reference does nothing here; the estimate still observes ξ and
            # L, computed as learning would, without touching the learning rule's buffers.
            _, gain = _recomputed_action(s, k)
            jacobian = _loop_jacobian(s.A, gain, s.C, s.S)
            _sample_estimate(params.tau, s, k, _prediction_error(s, k), jacobian)
    s.calls[0] = k + 1


def params_vector(params: KernelParams) -> np.ndarray:
    """The parameters as the float64 vector :func:`tipi_step` takes (flags as 0 or 1)."""
    return np.array([float(value) for value in params])


@njit(cache=True, nogil=True)
def _unpacked(vector: np.ndarray) -> KernelParams:
    return KernelParams(
        eps_c=vector[0],
        eps_a=vector[1],
        sense=vector[2],
        damping=vector[3],
        causeaware=vector[4],
        tau=int(vector[5]),
        metric=vector[6] != 0,
        use_sigma=vector[7] != 0,
        eps_sigma=vector[8],
        factor_h=vector[9],
        sensor_smoothing=int(vector[10]),
        extended_model=vector[11] != 0,
        exact_gradient=vector[12] != 0,
    )


@njit(cache=True, nogil=True)
def _learn(params: KernelParams, s: TipiState, k: int) -> None:
    """Learning of call k from the transition (x̃_{k−1}, y_{k−1}) → x̃_k."""
    previous, current = (k - 1) % BUFFER_SIZE, k % BUFFER_SIZE
    x_previous = s.sensor_buffer[previous]
    # ξ uses the stored action; the gains and the model update use the action recomputed with
    # the current C and h (pitfall P2).
    error = _prediction_error(s, k)
    _copy(error, s.error_buffer[current])
    y_recomputed, gain = _recomputed_action(s, k)
    _copy(gain, s.gain_buffer[previous])
    jacobian = _loop_jacobian(s.A, gain, s.C, s.S)
    _copy_matrix(jacobian, s.jacobian_buffer[previous])

    window = params.tau
    deltas = _propagated_errors(s, k, window)
    if params.use_sigma:
        _update_covariance(s.Sigma, deltas[0], params.eps_sigma)
    gradients = _information_gradients(params, s, k, window, deltas[0])
    if params.eps_c > 0:
        _learn_controller(params, s, k, window, deltas, gradients)
    if params.eps_a > 0:
        _learn_model(params, s, error, y_recomputed, x_previous)

    _copy(deltas[0], s.delta_x)
    _copy(error, s.prediction_error)
    _copy_matrix(jacobian, s.jacobian)


@njit(cache=True, nogil=True)
def _prediction_error(s: TipiState, k: int) -> np.ndarray:
    """ξ_k = x̃_k − (A y_{k−1} + b + S x̃_{k−1}) with the stored action y_{k−1}."""
    previous, current = (k - 1) % BUFFER_SIZE, k % BUFFER_SIZE
    x_previous = s.sensor_buffer[previous]
    x_current = s.sensor_buffer[current]
    motor_effect = _matvec(s.A, s.motor_buffer[previous])
    sensor_effect = _matvec(s.S, x_previous)
    error = np.empty(x_current.shape[0])
    for i in range(error.shape[0]):
        error[i] = x_current[i] - ((motor_effect[i] + s.b[i]) + sensor_effect[i])
    return error


@njit(cache=True, nogil=True)
def _recomputed_action(s: TipiState, k: int) -> tuple[np.ndarray, np.ndarray]:
    """tanh(C x̃_{k−1} + h) with the current C and h, and its regularised g' (P1, P2)."""
    drive = _matvec(s.C, s.sensor_buffer[(k - 1) % BUFFER_SIZE])
    m = drive.shape[0]
    y_recomputed = np.empty(m)
    gain = np.empty(m)
    for i in range(m):
        y_recomputed[i] = math.tanh(drive[i] + s.h[i])
        gain[i] = GAIN_OFFSET - y_recomputed[i] * y_recomputed[i]
    return y_recomputed, gain


@njit(cache=True, nogil=True)
def _sample_estimate(
    tau: int, s: TipiState, k: int, error: np.ndarray, jacobian: np.ndarray
) -> None:
    """Record call k's ξ_k and L_{k−1} for the TiPI estimate and, once ``tau`` errors are
    recorded, its sample: the unclipped δx_k of the tau-step window and ξ_k.

    The same recursion as :func:`_propagated_errors`, on the estimate's own buffers and
    without the clip, which belongs to learning only (tipi.md §6, correction).
    """
    n = error.shape[0]
    _copy(error, s.estimate_error_buffer[k % BUFFER_SIZE])
    _copy_matrix(jacobian, s.estimate_jacobian_buffer[(k - 1) % BUFFER_SIZE])
    if k - BUFFER_SIZE + 1 < tau:
        return  # δx_k would miss errors from before the first call that records them
    delta_x = np.zeros(n)
    for lag in range(tau - 1, -1, -1):
        propagated = _matvec(s.estimate_jacobian_buffer[(k - lag - 1) % BUFFER_SIZE], delta_x)
        errors = s.estimate_error_buffer[(k - lag) % BUFFER_SIZE]
        for i in range(n):
            delta_x[i] = propagated[i] + errors[i]
    taken = int(s.estimate_samples[0])
    row = taken % s.estimate_delta_x_window.shape[0]
    _copy(delta_x, s.estimate_delta_x_window[row])
    _copy(error, s.estimate_error_window[row])
    _copy(delta_x, s.estimate_delta_x)
    _copy(error, s.estimate_error)
    s.estimate_samples[0] = taken + 1


@njit(cache=True, nogil=True)
def _loop_jacobian(A: np.ndarray, gain: np.ndarray, C: np.ndarray, S: np.ndarray) -> np.ndarray:
    """L = A·diag(g')·C + S."""
    n, m = A.shape
    scaled = np.empty_like(C)
    for i in range(m):
        for j in range(n):
            scaled[i, j] = gain[i] * C[i, j]
    jacobian = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            total = 0.0
            for q in range(m):
                total += A[i, q] * scaled[q, j]
            jacobian[i, j] = total + S[i, j]
    return jacobian


@njit(cache=True, nogil=True)
def _propagated_errors(s: TipiState, k: int, window: int) -> np.ndarray:
    """Rows l = 0..window: δx_{t−l}, propagated from δx_{t−window} = 0; only δx_t is clipped."""
    n = s.b.shape[0]
    deltas = np.zeros((window + 1, n))
    for lag in range(window - 1, -1, -1):
        propagated = _matvec(s.jacobian_buffer[(k - lag - 1) % BUFFER_SIZE], deltas[lag + 1])
        errors = s.error_buffer[(k - lag) % BUFFER_SIZE]
        for i in range(n):
            deltas[lag, i] = propagated[i] + errors[i]
    for i in range(n):
        deltas[0, i] = min(max(deltas[0, i], -DELTA_X_CLIP), DELTA_X_CLIP)
    return deltas


@njit(cache=True, nogil=True)
def _information_gradients(
    params: KernelParams, s: TipiState, k: int, window: int, delta_x: np.ndarray
) -> np.ndarray:
    """Rows l = 1..window−1: Σ⁻¹δx_t carried back through the transposed Jacobians."""
    n = delta_x.shape[0]
    gradients = np.zeros((window + 1, n))
    if params.use_sigma:
        regularised = s.Sigma.copy()
        for i in range(n):
            regularised[i, i] += SIGMA_RIDGE
        inverse, _ = _inverse(regularised)
        _copy(_matvec(inverse, delta_x), gradients[1])
    else:
        _copy(delta_x, gradients[1])
    # The reference uses L_{t−l} here; the exact chain rule needs L_{t−l+1} (pitfall P6).
    shift = 1 if params.exact_gradient else 0
    for lag in range(2, window):
        jacobian = s.jacobian_buffer[(k - lag + shift) % BUFFER_SIZE]
        _copy(_matvec_transposed(jacobian, gradients[lag - 1]), gradients[lag])
    return gradients


@njit(cache=True, nogil=True)
def _learn_controller(
    params: KernelParams,
    s: TipiState,
    k: int,
    window: int,
    deltas: np.ndarray,
    gradients: np.ndarray,
) -> None:
    """Gradient step on C and h, one clipped step per window lag, then the damping pull."""
    m, n = s.C.shape
    rate = params.eps_c / (C_RATE_DIVISOR * (window - 1))
    mu = np.empty(m)
    gamma = np.empty(m)
    weight = np.ones(m)
    for lag in range(1, window):
        slot = (k - lag) % BUFFER_SIZE
        y_lag, x_lag, gain_lag = s.motor_buffer[slot], s.sensor_buffer[slot], s.gain_buffer[slot]
        model_gradient = _matvec_transposed(s.A, gradients[lag])
        # C is updated in place within the loop, so later lags see the new C (pitfall P4).
        response = _matvec(s.C, deltas[lag])
        for i in range(m):
            mu[i] = gain_lag[i] * model_gradient[i]
            gamma[i] = 2.0 * params.sense * mu[i] * response[i]
            if params.metric:
                weight[i] = (1.0 / gain_lag[i]) ** 2
        for i in range(m):
            for j in range(n):
                hebbian = mu[i] * deltas[lag, j] - (gamma[i] * y_lag[i]) * x_lag[j]
                s.C[i, j] += _clipped(rate * (weight[i] * hebbian), C_STEP_CLIP)
            h_step = -rate * params.factor_h * ((weight[i] * gamma[i]) * y_lag[i])
            s.h[i] += _clipped(h_step, H_STEP_CLIP)
    if params.damping != 0:
        for i in range(m):
            for j in range(n):
                pull = params.damping * (s.C_native[i, j] - s.C[i, j]) ** 3
                s.C[i, j] += _clipped(pull, C_DAMPING_CLIP)


@njit(cache=True, nogil=True)
def _learn_model(
    params: KernelParams,
    s: TipiState,
    error: np.ndarray,
    y_recomputed: np.ndarray,
    x_previous: np.ndarray,
) -> None:
    """Error-times-input step on A (and S), the damping pull of A, and the b step with decay."""
    n, m = s.A.shape
    action = y_recomputed.copy()
    if params.causeaware != 0:
        # The reference computes A⁺ξ even for causeaware = 0, where it can only turn a singular
        # A into NaN (P10); skipping it there leaves every finite result unchanged.
        cause = _matvec(_pseudo_inverse(s.A), error)
        for i in range(m):
            action[i] = y_recomputed[i] + params.causeaware * cause[i]
    for i in range(n):
        for j in range(m):
            s.A[i, j] += _clipped(params.eps_a * (error[i] * action[j]), MODEL_STEP_CLIP)
    if params.damping != 0:
        for i in range(n):
            for j in range(m):
                pull = params.damping * (s.A_native[i, j] - s.A[i, j]) ** 3
                s.A[i, j] += _clipped(pull, MODEL_STEP_CLIP)
    if params.extended_model:
        decay_rate = S_DECAY_FACTOR * params.damping
        for i in range(n):
            for j in range(n):
                step = params.eps_a * (error[i] * x_previous[j]) - decay_rate * s.S[i, j]
                s.S[i, j] += _clipped(step, MODEL_STEP_CLIP)
    for i in range(n):
        s.b[i] += _clipped(params.eps_a * error[i] - params.damping * s.b[i], MODEL_STEP_CLIP)


@njit(cache=True, nogil=True)
def pseudo_inverse(matrix: np.ndarray) -> np.ndarray:
    """Moore–Penrose inverse of a full-rank (r, c) matrix through its smaller Gram matrix.

    ``inv(MᵀM) Mᵀ`` for r > c, else ``Mᵀ inv(MMᵀ)``; a ridge of 1e-8 is added to the Gram
    matrix only when its plain inverse fails or is not finite, as the reference does.
    """
    return _pseudo_inverse(matrix)


@njit(cache=True, nogil=True)
def _pseudo_inverse(matrix: np.ndarray) -> np.ndarray:
    rows, cols = matrix.shape
    transposed = np.ascontiguousarray(matrix.T)
    if rows > cols:
        return _matmul(_robust_inverse(_matmul(transposed, matrix)), transposed)
    return _matmul(transposed, _robust_inverse(_matmul(matrix, transposed)))


@njit(cache=True, nogil=True)
def _robust_inverse(square: np.ndarray) -> np.ndarray:
    inverse, ok = _inverse(square)
    if ok:
        return inverse
    ridged = square.copy()
    for i in range(square.shape[0]):
        ridged[i, i] += PINV_RIDGE
    inverse, _ = _inverse(ridged)
    return inverse


@njit(cache=True, nogil=True)
def _inverse(square: np.ndarray) -> tuple[np.ndarray, bool]:
    """Gauss–Jordan inverse with partial pivoting; ok is False if singular or not finite."""
    size = square.shape[0]
    work = square.copy()
    inverse = np.eye(size)
    for column in range(size):
        pivot = column
        for row in range(column + 1, size):
            if abs(work[row, column]) > abs(work[pivot, column]):
                pivot = row
        if work[pivot, column] == 0.0 or not math.isfinite(work[pivot, column]):
            return inverse, False
        if pivot != column:
            for j in range(size):
                work[column, j], work[pivot, j] = work[pivot, j], work[column, j]
                inverse[column, j], inverse[pivot, j] = inverse[pivot, j], inverse[column, j]
        scale = 1.0 / work[column, column]
        for j in range(size):
            work[column, j] *= scale
            inverse[column, j] *= scale
        for row in range(size):
            if row != column and work[row, column] != 0.0:
                factor = work[row, column]
                for j in range(size):
                    work[row, j] -= factor * work[column, j]
                    inverse[row, j] -= factor * inverse[column, j]
    return inverse, bool(np.all(np.isfinite(inverse)))


@njit(cache=True, nogil=True)
def _matvec(matrix: np.ndarray, vector: np.ndarray) -> np.ndarray:
    rows, cols = matrix.shape
    result = np.empty(rows)
    for i in range(rows):
        total = 0.0
        for j in range(cols):
            total += matrix[i, j] * vector[j]
        result[i] = total
    return result


@njit(cache=True, nogil=True)
def _matvec_transposed(matrix: np.ndarray, vector: np.ndarray) -> np.ndarray:
    rows, cols = matrix.shape
    result = np.zeros(cols)
    for j in range(cols):
        total = 0.0
        for i in range(rows):
            total += matrix[i, j] * vector[i]
        result[j] = total
    return result


@njit(cache=True, nogil=True)
def _matmul(left: np.ndarray, right: np.ndarray) -> np.ndarray:
    rows, inner = left.shape
    cols = right.shape[1]
    result = np.empty((rows, cols))
    for i in range(rows):
        for j in range(cols):
            total = 0.0
            for q in range(inner):
                total += left[i, q] * right[q, j]
            result[i, j] = total
    return result


@njit(cache=True, nogil=True)
def _update_covariance(covariance: np.ndarray, sample: np.ndarray, rate: float) -> None:
    """In place: covariance ← covariance + rate (sample sampleᵀ − covariance)."""
    size = sample.shape[0]
    for i in range(size):
        for j in range(size):
            covariance[i, j] += rate * (sample[i] * sample[j] - covariance[i, j])


@njit(cache=True, nogil=True)
def _clipped(value: float, bound: float) -> float:
    return min(max(value, -bound), bound)


@njit(cache=True, nogil=True)
def _copy(source: np.ndarray, target: np.ndarray) -> None:
    # Element loops instead of slice assignment, whose shape checks cost seconds of compiling.
    for i in range(source.shape[0]):
        target[i] = source[i]


@njit(cache=True, nogil=True)
def _copy_matrix(source: np.ndarray, target: np.ndarray) -> None:
    for i in range(source.shape[0]):
        _copy(source[i], target[i])


@njit(cache=True, nogil=True)
def _estimate_bounded(s: TipiState) -> bool:
    """Whether W·(‖δx‖² + ‖ξ‖²) of the newest TiPI sample is finite, which keeps every entry
    of the window's second-moment sums finite."""
    total = 0.0
    for i in range(s.estimate_delta_x.shape[0]):
        total += s.estimate_delta_x[i] ** 2 + s.estimate_error[i] ** 2
    return math.isfinite(total * s.estimate_delta_x_window.shape[0])


@njit(cache=True, nogil=True)
def _all_finite(values: np.ndarray) -> bool:
    for value in values:  # noqa: SIM110 (a generator is slower under numba)
        if not math.isfinite(value):
            return False
    return True
