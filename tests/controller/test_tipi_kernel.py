"""The compiled TiPI kernel against a plain NumPy transcription of tipi.md §3.

The reference below is written with whole-array NumPy operations in the order of the spec's
pseudo-code; the kernel must agree with it to rounding for every option and shape.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from controller.tipi import TipiController, TipiParams, pseudo_inverse

# The constants of the rule, from the spec (shared/specs/tipi.md §1, §3 and the "fixed
# constants" row of §4), never from the module under test: a wrong constant in the kernel must
# make it disagree with this transcription.
BUFFER_SIZE = 20  # ring buffer slots and warm-up calls
GAIN_OFFSET = 1.05  # g'(z) = 1.05 − tanh(z)²
DELTA_X_CLIP = 0.1  # only d[0] = δx_t is clipped
SIGMA_RIDGE = 1e-4  # inv(Σ + 1e-4·I)
PINV_RIDGE = 1e-8  # added to the Gram matrix only when its plain inverse is not finite
C_STEP_CLIP = 0.015  # per window lag l
H_STEP_CLIP = 0.05
C_DAMPING_CLIP = 0.05  # the cubic pull of C
MODEL_STEP_CLIP = 0.1  # A, its pull, S and b
C_RATE_DIVISOR = 100.0  # e = epsC / (100 (T − 1))
S_DECAY_FACTOR = 10.0  # S decays at 10·damping
INITIAL_S = 0.05  # S0 = 0.05·I
INITIAL_SIGMA = 0.01  # Σ0 = 0.01·I
NATIVE_C_GAIN = 1.2  # C_nat = 1.2·eye(m, n)

TOLERANCE = 1e-12


def _updated_covariance(covariance: np.ndarray, sample: np.ndarray, rate: float) -> np.ndarray:
    return covariance + rate * (np.outer(sample, sample) - covariance)


def _reference_state(n: int, m: int, init_feedback_strength: float) -> SimpleNamespace:
    """A fresh controller's state as tipi.md §2 sets it up (not read from the code)."""
    B, W = BUFFER_SIZE, max(50, 4 * n)  # W: the estimate window, max(50, 4n) (§6)
    return SimpleNamespace(
        C=init_feedback_strength * np.eye(m, n),
        h=np.zeros(m),
        A=np.eye(n, m),
        S=INITIAL_S * np.eye(n),
        b=np.zeros(n),
        Sigma=INITIAL_SIGMA * np.eye(n),
        C_native=NATIVE_C_GAIN * np.eye(m, n),
        A_native=np.eye(n, m),
        smoothed_sensors=np.zeros(n),
        sensor_buffer=np.zeros((B, n)),
        motor_buffer=np.zeros((B, m)),
        gain_buffer=np.ones((B, m)),  # G starts at ones, every other buffer at zero
        error_buffer=np.zeros((B, n)),
        jacobian_buffer=np.zeros((B, n, n)),
        delta_x=np.zeros(n),
        prediction_error=np.zeros(n),
        jacobian=np.zeros((n, n)),
        estimate_error_buffer=np.zeros((B, n)),
        estimate_jacobian_buffer=np.zeros((B, n, n)),
        estimate_delta_x=np.zeros(n),
        estimate_error=np.zeros(n),
        estimate_delta_x_window=np.zeros((W, n)),
        estimate_error_window=np.zeros((W, n)),
        calls=0,
        estimate_samples=0,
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
    deltas[0] = _clipped(deltas[0], DELTA_X_CLIP, "delta x")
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
        state.C = state.C + _clipped(rate * (weight[:, None] * hebbian), C_STEP_CLIP, "C step")
        state.h = state.h + _clipped(
            -rate * params.factor_h * (weight * gamma * y_lag), H_STEP_CLIP, "h step"
        )
    if params.damping != 0:
        pull = params.damping * (state.C_native - state.C) ** 3
        state.C = state.C + _clipped(pull, C_DAMPING_CLIP, "C pull")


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
    state.A = state.A + _clipped(params.eps_a * np.outer(error, action), MODEL_STEP_CLIP, "A step")
    if params.damping != 0:
        pull = params.damping * (state.A_native - state.A) ** 3
        state.A = state.A + _clipped(pull, MODEL_STEP_CLIP, "A pull")
    if params.extended_model:
        decay = S_DECAY_FACTOR * params.damping * state.S
        step = params.eps_a * np.outer(error, x_previous) - decay
        state.S = state.S + _clipped(step, MODEL_STEP_CLIP, "S step")
    state.b = state.b + _clipped(
        params.eps_a * error - params.damping * state.b, MODEL_STEP_CLIP, "b step"
    )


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


CLIPS_REACHED: dict[str, int] = {}
"""Entries each clip of the reference actually cut, by clip name, over the tests so far."""


def _clipped(values: np.ndarray, bound: float, name: str) -> np.ndarray:
    CLIPS_REACHED[name] = CLIPS_REACHED.get(name, 0) + int(np.count_nonzero(np.abs(values) > bound))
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


def _run_beside_the_reference(
    params: TipiParams,
    n: int,
    m: int,
    init_feedback_strength: float = 0.8,
    calls: int = 90,
    rtol: float = 0.0,
) -> dict[str, int]:
    """Drive the kernel and the reference with the same sensors through a random plant; they
    must agree to rounding at every call (``rtol`` where large steps amplify the rounding
    differences of the two transcriptions). Returns the entries each clip cut meanwhile."""
    CLIPS_REACHED.clear()
    ctrl = TipiController(n, m, params, init_feedback_strength=init_feedback_strength)
    reference = _reference_state(n, m, init_feedback_strength)
    rng = np.random.default_rng(n * 7 + m)
    plant = rng.normal(0, 1.0, (n, m))
    x = np.zeros(n)
    for call in range(calls):
        motors = ctrl.step(x)
        expected = reference_advance(params, reference, x)
        np.testing.assert_allclose(motors, expected, rtol=rtol, atol=TOLERANCE)
        if call % 10 == 9 or call == 0:
            for name, value in ctrl.state_dict().items():
                if isinstance(value, np.ndarray):
                    np.testing.assert_allclose(
                        value, getattr(reference, name), rtol=rtol, atol=TOLERANCE, err_msg=name
                    )
            assert ctrl.estimate_samples == reference.estimate_samples
        x = np.tanh(plant @ motors) + rng.uniform(-0.05, 0.05, n)
    return dict(CLIPS_REACHED)


@pytest.mark.parametrize("options", OPTIONS, ids=lambda options: str(options) or "defaults")
@pytest.mark.parametrize(("n", "m"), [(1, 1), (2, 3), (6, 3), (4, 1)])
def test_kernel_matches_the_numpy_reference(options, n, m):
    params = TipiParams(eps_c=0.5, **options) if "eps_c" not in options else TipiParams(**options)
    _run_beside_the_reference(params, n, m)


CLIP_SCENARIOS = [
    # (options, initial feedback strength, the clips each must cut at least once)
    ({"eps_c": 300.0, "factor_h": 10.0, "sense": 4.0}, 0.8, {"C step", "h step", "delta x"}),
    ({"eps_a": 5.0, "extended_model": True}, 0.8, {"A step", "S step", "b step"}),
    ({"damping": 8.0, "eps_a": 1.0, "eps_c": 0.5}, 0.0, {"C pull", "A pull"}),
]


@pytest.mark.parametrize(("options", "init", "clips"), CLIP_SCENARIOS, ids=str)
def test_kernel_matches_the_reference_where_every_clip_cuts(options, init, clips):
    """Steps large enough that each clip of tipi.md §3 is the value taken (the reference counts
    the entries it cut), so a wrong clip bound in the kernel shows."""
    cut: set[str] = set()
    for n, m in [(1, 1), (2, 3), (4, 1)]:
        reached = _run_beside_the_reference(TipiParams(**options), n, m, init, calls=50, rtol=1e-9)
        cut |= {name for name, count in reached.items() if count}
    assert cut >= clips, cut


def test_the_c_step_clip_is_exactly_0_015_at_the_first_tipi_update():
    """1-D, C0 = 0, A = 1, no damping or model learning: calls 0-19 see x = 0; call 20 sees
    x = a, call 21 sees x = c. Then (§3, T = 2) δx_{t−1} = ξ_20 = a, y_20 = tanh(0) = 0 (so γ
    = 0), g'_20 = 1.05, L = S = 0.05 and δx_t = clip(0.05·a + (c − 0.05·a)) = clip(c). With Σ_21
    from Σ0 = 0.01 through two EMA steps of rate 0.01, χ = δx_t / (Σ_21 + 1e-4) and
    ΔC = clip(e · (1/g'²) · g'·χ · a, 0.015), e = epsC / 100."""
    a, c = 0.05, 0.05
    for eps_c, expected_step in [(1.0, None), (100.0, 0.015), (-1.0, None)]:
        if eps_c < 0:
            a = -a  # the clip acts symmetrically: a negative step is cut at −0.015
            eps_c, expected_step = 100.0, -0.015
        params = TipiParams(eps_c=eps_c, eps_a=0.0, damping=0.0)
        ctrl = TipiController(1, 1, params, init_feedback_strength=0.0)
        for _ in range(20):
            ctrl.step(np.zeros(1))
        ctrl.step(np.array([a]))
        assert ctrl.C[0, 0] == 0.0  # call 20: δx_{t−1} = 0, no TiPI step
        ctrl.step(np.array([c]))
        delta = min(max(c, -0.1), 0.1)
        sigma = 0.01 + 0.01 * (min(max(a, -0.1), 0.1) ** 2 - 0.01)  # call 20: δx_t = clip(a)
        sigma += 0.01 * (delta**2 - sigma)
        gain = 1.05 - math.tanh(0.0) ** 2
        unclipped = eps_c / 100.0 / gain**2 * gain * (delta / (sigma + 1e-4)) * a
        if expected_step is None:
            expected_step = unclipped
            assert abs(unclipped) < 0.015
        else:
            assert abs(unclipped) > 0.015
        assert ctrl.C[0, 0] == pytest.approx(expected_step, rel=1e-12, abs=0)
        assert ctrl.h[0] == 0.0
        assert ctrl.Sigma[0, 0] == pytest.approx(sigma, rel=1e-12)


def test_the_delta_x_and_b_clips_cut_a_large_first_error():
    """Call 20 after 20 zero inputs with x = 5 (§3): ξ = 5, δx_t = clip(5, 0.1) = 0.1 and,
    with y_19 = 0 (no A step), b = clip(0.05·5, 0.1) = 0.1; Σ = 0.01 + 0.01·(0.1² − 0.01)."""
    ctrl = TipiController(1, 1, TipiParams(damping=0.0), init_feedback_strength=0.5)
    for _ in range(20):
        ctrl.step(np.zeros(1))
    ctrl.step(np.array([5.0]))
    assert ctrl.delta_x[0] == 0.1
    assert ctrl.b[0] == 0.1
    assert ctrl.A[0, 0] == 1.0
    assert ctrl.prediction_error[0] == 5.0
    assert ctrl.Sigma[0, 0] == pytest.approx(0.01 + 0.01 * (0.1**2 - 0.01), rel=1e-12)


@pytest.mark.parametrize("shape", [(5, 2), (2, 5), (3, 3), (1, 1)])
def test_pseudo_inverse_matches_the_reference(shape):
    matrix = np.random.default_rng(sum(shape)).normal(size=shape)
    np.testing.assert_allclose(pseudo_inverse(matrix), reference_pseudo_inverse(matrix), atol=1e-12)


def test_pseudo_inverse_of_a_singular_gram_matrix_is_ridged_by_1e_8():
    """M = diag(1e-4, 0): MMᵀ = diag(1e-8, 0) is singular, so (tipi.md §3) the ridge 1e-8 is
    added: Mᵀ inv(MMᵀ + 1e-8 I) = diag(1e-4 / (1e-8 + 1e-8), 0) = diag(5000, 0)."""
    matrix = np.array([[1e-4, 0.0], [0.0, 0.0]])
    np.testing.assert_allclose(pseudo_inverse(matrix), [[5000.0, 0.0], [0.0, 0.0]], rtol=1e-12)


def test_the_estimate_window_is_four_samples_per_sensor_beyond_twelve_sensors():
    """W = max(50, 4n) (tipi.md §6: W ≥ 4n): 13 sensors keep 52 samples, as the reference."""
    _run_beside_the_reference(TipiParams(eps_c=0.5), 13, 2, calls=30)
    window = TipiController(13, 2, TipiParams()).state_dict()["estimate_delta_x_window"]
    assert window.shape == (52, 13)


@pytest.mark.parametrize("matrix", [[[1.0, 1.0], [1.0, 1.0]], [[0.0]], [[1.0, 2.0, 3.0]] * 2])
def test_pseudo_inverse_of_a_singular_matrix_takes_the_1e_8_ridge(matrix):
    """A rank-deficient A: the plain Gram inverse fails and the ridge of 1e-8 decides the
    (huge) result, e.g. pinv([[0]]) = 0·(0 + 1e-8)⁻¹ = 0 and pinv of [[1, 1], [1, 1]] =
    inv(MᵀM + 1e-8·I)Mᵀ, whose entries are 1 / (4 + 1e-8)·... scaled by the ridge."""
    matrix = np.array(matrix)
    expected = reference_pseudo_inverse(matrix)
    np.testing.assert_allclose(pseudo_inverse(matrix), expected, rtol=1e-6, atol=1e-12)
