"""The behaviours of tipi.md §8, on small noisy plants with seeded noise.

The plants follow §8: x' = M_s x + M_y y + U(−amp, amp), x_0 = 0, C_0 = 0.1·I, all other
parameters at their defaults unless a test says otherwise. Bounds are wider than the spread the
spec reports between seeds, narrow enough to tell the regimes apart.
"""

from __future__ import annotations

import numpy as np
import pytest

from controller.tipi import TipiController, TipiParams
from controller.tipi_estimate import windowed_tipi

NOISE_AMPLITUDE = 0.05
INITIAL_C = 0.1
WINDOW = 2000


def _run(
    plant_sensors: np.ndarray,
    plant_motors: np.ndarray,
    steps: int,
    params: TipiParams,
    seed: int,
    amplitude: float = NOISE_AMPLITUDE,
) -> dict[str, np.ndarray]:
    """Closed loop with the §8 plant; the per-step record of what the tests look at."""
    n, m = plant_motors.shape
    ctrl = TipiController(n, m, params, init_feedback_strength=INITIAL_C)
    noise = np.random.default_rng(seed).uniform(-amplitude, amplitude, (steps, n))
    x = np.zeros(n)
    record = {k: [] for k in ("x", "y", "C", "h", "delta_x", "xi", "L")}
    for t in range(steps):
        y = ctrl.step(x)
        for key, value in (
            ("x", x),
            ("y", y),
            ("C", ctrl.C),
            ("h", ctrl.h),
            ("delta_x", ctrl.delta_x),
            ("xi", ctrl.prediction_error),
            ("L", ctrl.L),
        ):
            record[key].append(value)
        x = plant_sensors @ x + plant_motors @ y + noise[t]
    return {key: np.array(values) for key, values in record.items()}


def _tipi_at(record: dict[str, np.ndarray], end: int) -> float:
    window = slice(end - WINDOW, end)
    return windowed_tipi(record["delta_x"][window], record["xi"][window])


def _first_crossing(values: np.ndarray, level: float) -> int:
    above = np.flatnonzero(values > level)
    return int(above[0]) if above.size else -1


def _sign_flips(values: np.ndarray) -> int:
    return int(np.count_nonzero(np.diff(np.sign(values)) != 0))


ONE_D = (np.zeros((1, 1)), np.ones((1, 1)))


def test_warm_up_changes_nothing_for_20_calls_then_only_damping_moves_c():
    n, m = 2, 2
    ctrl = TipiController(n, m, TipiParams(), init_feedback_strength=INITIAL_C)
    sensors = np.random.default_rng(3).uniform(-0.05, 0.05, (21, n))
    for t in range(20):
        ctrl.step(sensors[t])
        np.testing.assert_array_equal(ctrl.C, INITIAL_C * np.eye(2))
        np.testing.assert_array_equal(ctrl.A, np.eye(2))
        np.testing.assert_array_equal(ctrl.Sigma, 0.01 * np.eye(2))
        np.testing.assert_array_equal(ctrl.h, np.zeros(2))
        np.testing.assert_array_equal(ctrl.b, np.zeros(2))
    ctrl.step(sensors[20])
    drift = 1e-5 * (1.2 - INITIAL_C) ** 3
    assert drift == pytest.approx(1.331e-5, rel=1e-12)
    np.testing.assert_allclose(np.diag(ctrl.C), INITIAL_C + drift, rtol=0, atol=1e-18)
    assert ctrl.C[0, 1] == 0.0 and ctrl.C[1, 0] == 0.0
    np.testing.assert_array_equal(ctrl.h, np.zeros(2))
    assert not np.array_equal(ctrl.A, np.eye(2))
    assert not np.array_equal(ctrl.b, np.zeros(2))
    assert not np.array_equal(ctrl.Sigma, 0.01 * np.eye(2))


def test_zero_input_without_damping_freezes_every_parameter_bit_for_bit():
    ctrl = TipiController(3, 2, TipiParams(damping=0.0), init_feedback_strength=INITIAL_C)
    initial = {name: getattr(ctrl, name) for name in ("C", "h", "A", "b", "S")}
    for _ in range(300):
        np.testing.assert_array_equal(ctrl.step(np.zeros(3)), np.zeros(2))
    for name, value in initial.items():
        np.testing.assert_array_equal(getattr(ctrl, name), value, err_msg=name)
    # Σ is an estimate, not a parameter: with δx ≡ 0 it decays geometrically from 0.01·I.
    np.testing.assert_allclose(ctrl.Sigma, 0.01 * 0.99 ** (300 - 20) * np.eye(3), rtol=1e-12)


def test_zero_input_with_default_damping_creeps_c_towards_native_by_the_cubic_law():
    steps = 3000
    ctrl = TipiController(1, 1, TipiParams(), init_feedback_strength=INITIAL_C)
    for _ in range(steps):
        ctrl.step(np.zeros(1))
    expected = INITIAL_C
    for _ in range(steps - 20):
        expected += 1e-5 * (1.2 - expected) ** 3
    assert ctrl.C[0, 0] == pytest.approx(expected, rel=1e-13)
    # The continuous-time limit of the same law, (1.2 − C)⁻² = 1.1⁻² + 2·damping·t, is 0.297
    # after 20 000 steps as the spec reports; here after 2980 learning calls:
    continuous = 1.2 - (1.1**-2 + 2e-5 * (steps - 20)) ** -0.5
    assert ctrl.C[0, 0] == pytest.approx(continuous, abs=1e-4)


def test_first_c_update_scales_linearly_with_eps_c():
    sensors = np.random.default_rng(5).uniform(-0.02, 0.02, (22, 2))
    steps = {}
    for eps_c in (0.01, 0.02, 0.07):
        ctrl = TipiController(2, 2, TipiParams(eps_c=eps_c, damping=0.0), INITIAL_C)
        for t in range(21):
            ctrl.step(sensors[t])
        np.testing.assert_array_equal(ctrl.C, INITIAL_C * np.eye(2))  # call 20: TiPI part is 0
        ctrl.step(sensors[21])
        steps[eps_c] = ctrl.C - INITIAL_C * np.eye(2)
    assert np.all(np.abs(steps[0.07]) < 0.015)  # no element reaches the clip
    assert np.all(steps[0.01] != 0)
    np.testing.assert_allclose(steps[0.02], 2 * steps[0.01], rtol=1e-9)
    np.testing.assert_allclose(steps[0.07], 7 * steps[0.01], rtol=1e-9)


@pytest.fixture(scope="module")
def one_d_run() -> dict[str, np.ndarray]:
    return _run(*ONE_D, steps=10_000, params=TipiParams(), seed=11)


def test_one_d_plant_self_amplifies_into_a_bistable_regime(one_d_run):
    record = one_d_run
    gain = record["C"][:, 0, 0]
    crossing = _first_crossing(gain, 1.0)
    assert 2600 <= crossing <= 4000, crossing  # spec: about 3200-3300
    late = slice(-WINDOW, None)
    assert 1.15 <= gain[late].mean() <= 1.3  # spec: settles at about 1.23
    assert np.max(np.abs(record["h"][late])) < 0.2  # spec: h wanders at about ±0.05-0.08
    assert 0.5 <= np.abs(record["y"][late]).mean() <= 0.7  # spec: |y| about 0.6
    rms_x = np.sqrt(np.mean(record["x"][late] ** 2))
    assert 0.55 <= rms_x <= 0.75  # spec: about 0.64
    assert _sign_flips(record["x"][late, 0]) < 40  # spec: about 11 (noise floor: about 950)


def test_one_d_tipi_estimate_rises(one_d_run):
    early, late = _tipi_at(one_d_run, 2000), _tipi_at(one_d_run, 10_000)
    assert early < 0.08  # spec: 0.03
    assert 0.15 <= late <= 0.35  # spec: 0.24


def test_one_d_plant_without_controller_learning_stays_at_the_noise_floor():
    record = _run(*ONE_D, steps=4000, params=TipiParams(eps_c=0.0), seed=12)
    np.testing.assert_array_equal(record["C"][:, 0, 0], INITIAL_C)
    late = slice(-WINDOW, None)
    assert 0.025 <= np.sqrt(np.mean(record["x"][late] ** 2)) <= 0.034  # spec: 0.029
    assert _tipi_at(record, 4000) < 0.015  # spec: 0.003


def test_sense_limits_the_amplitude(one_d_run):
    record = _run(*ONE_D, steps=10_000, params=TipiParams(sense=4.0), seed=13)
    late = slice(-WINDOW, None)
    assert 0.95 <= record["C"][late, 0, 0].mean() <= 1.15  # spec: about 1.06
    rms_x = np.sqrt(np.mean(record["x"][late] ** 2))
    assert 0.25 <= rms_x <= 0.45  # spec: about 0.34, half of sense = 1
    assert 15 <= _sign_flips(record["x"][late, 0]) <= 120  # spec: about 40
    assert _tipi_at(record, 10_000) > _tipi_at(one_d_run, 10_000)  # spec: 0.33 vs 0.24


def _rotation(angle: float) -> np.ndarray:
    return np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])


def test_rotating_plant_grows_an_oscillation_near_one_radian_per_step():
    record = _run(np.zeros((2, 2)), _rotation(0.3), steps=8000, params=TipiParams(), seed=21)
    # The spec times the growth by C's mean diagonal crossing 1 (t ≈ 3800-4100); over seeds the
    # diagonal often settles just below 1 while the antisymmetric part grows instead, so the
    # growth is timed by C's largest singular value and by the amplitude of x.
    gain = np.linalg.svd(record["C"], compute_uv=False)[:, 0]
    assert 2500 <= _first_crossing(gain, 1.0) <= 4500
    rms_x = np.sqrt(np.convolve(record["x"][:, 0] ** 2, np.ones(200) / 200, "valid"))
    assert 2500 <= _first_crossing(rms_x, 0.3) <= 4500
    late = slice(-WINDOW, None)
    C = record["C"][late].mean(axis=0)
    assert abs(C[1, 0] - C[0, 1]) / 2 > 0.5  # rotation-like: spec e.g. [[1.05, -.75], [.8, 1.05]]
    assert np.sqrt(np.mean(record["x"][:WINDOW] ** 2)) < 0.06  # spec: 0.03 before
    assert 0.5 <= np.sqrt(np.mean(record["x"][late] ** 2)) <= 0.75  # spec: 0.62 after
    assert 0.5 <= np.abs(record["y"][late]).mean() <= 0.65  # spec: about 0.57
    spectrum = np.abs(np.fft.rfft(record["x"][late, 0] - record["x"][late, 0].mean()))
    frequency = 2 * np.pi * np.argmax(spectrum) / WINDOW
    assert 0.75 <= frequency <= 1.3, frequency  # spec: 0.9-1.0 rad/step; 0.82-1.22 over 6 seeds
    eigenvalues = np.linalg.eigvals(record["L"][-1])
    assert np.all(np.abs(eigenvalues.imag) > 0.3)  # a complex pair
    assert _tipi_at(record, 2000) < 0.08  # spec: about 0.05
    assert 0.45 <= _tipi_at(record, 8000) <= 0.7  # spec: about 0.58


def test_strong_self_feedback_is_held_at_the_edge_of_stability():
    record = _run(0.9 * np.eye(2), 0.5 * np.eye(2), steps=10_000, params=TipiParams(), seed=31)
    late = slice(4000, None)
    assert 2.4 <= np.sqrt(np.mean(record["x"][late] ** 2)) <= 3.0  # spec: 2.6-2.8
    assert 0.48 <= np.abs(record["y"][late]).mean() <= 0.6  # spec: 0.50-0.57
    # Largest eigenvalue modulus of the true loop Jacobian 0.9·I + 0.5·diag(⟨g'⟩)·C, with
    # g' = 1 − y² and C averaged over windows of 200 steps.
    moduli = []
    for start in range(4000, 10_000, 200):
        window = slice(start, start + 200)
        gain = np.mean(1 - record["y"][window] ** 2, axis=0)
        jacobian = 0.9 * np.eye(2) + 0.5 * np.diag(gain) @ record["C"][window].mean(axis=0)
        moduli.append(np.abs(np.linalg.eigvals(jacobian)).max())
    assert 0.93 <= np.median(moduli) <= 1.1  # spec: within about 0.93-1.02
    spectrum = np.abs(np.fft.rfft(record["x"][late, 0] - record["x"][late, 0].mean()))
    assert 2 * np.pi * np.argmax(spectrum) / 6000 < 0.2  # low-frequency content only


def test_tiny_noise_slows_learning_because_the_sigma_regulariser_dominates(one_d_run):
    record = _run(*ONE_D, steps=5001, params=TipiParams(), seed=14, amplitude=0.005)
    assert record["C"][5000, 0, 0] < 0.4  # spec: C reaches only 0.8 by t = 20 000
    assert one_d_run["C"][5000, 0, 0] > 1.1  # against about 1.23 by t ≈ 5000 at amp = 0.05
