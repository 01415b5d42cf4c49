"""Known-value tests of the information estimators (specs/analysis.md §B.6).

Means over seeded trials are compared with closed-form values within ~3 standard errors.
"""

from __future__ import annotations

import math
from functools import partial

import numpy as np
import pytest
from scipy import integrate, linalg, signal, stats
from scipy.special import digamma

from analysis.errors import AnalysisError
from analysis.information import (
    InformationInputError,
    discrete_conditional_mi,
    discrete_continuous_mi,
    discrete_entropy,
    discrete_mi,
    gaussian_mi,
    gaussian_mi_bias,
    gaussian_predictive_information,
    ksg_mi,
    nats_to_bits,
    surrogate_test,
)

RNG = np.random.default_rng(0)

KSG_BIAS_ALLOWANCE = 0.03
"""KSG is only nearly unbiased: its finite-sample error at N ~ 10³ is of order 0.01 nats."""


def mean_within(values: list[float], truth: float, allowance: float = 0.0, n_se: float = 3.0):
    """Assert that the mean of seeded trials lies within n_se standard errors of `truth`."""
    values = np.asarray(values)
    standard_error = values.std(ddof=1) / math.sqrt(values.size)
    gap = abs(values.mean() - truth)
    assert gap <= n_se * standard_error + allowance, (
        f"mean {values.mean():.4f} vs truth {truth:.4f}: {gap:.4f} > "
        f"{n_se}·SE ({standard_error:.4f}) + {allowance}"
    )


def correlated_pairs(rng: np.random.Generator, n: int, rho: float) -> tuple[np.ndarray, ...]:
    x = rng.standard_normal(n)
    return x, rho * x + math.sqrt(1.0 - rho**2) * rng.standard_normal(n)


def gaussian_truth(covariance: np.ndarray, x_dims: int) -> float:
    logdet = lambda m: np.linalg.slogdet(m)[1]  # noqa: E731
    return 0.5 * (
        logdet(covariance[:x_dims, :x_dims])
        + logdet(covariance[x_dims:, x_dims:])
        - logdet(covariance)
    )


def paired_channels(x_dims: int, y_dims: int, rho: float) -> np.ndarray:
    """Covariance in which channel i of x and channel i of y correlate with ρ, all else 0."""
    covariance = np.eye(x_dims + y_dims)
    for i in range(min(x_dims, y_dims)):
        covariance[i, x_dims + i] = covariance[x_dims + i, i] = rho
    return covariance


def ar1(rng: np.random.Generator, n: int, a: float) -> np.ndarray:
    """A stationary scalar AR(1) series x_t = a·x_{t−1} + N(0, 1)."""
    start = rng.standard_normal() / math.sqrt(1.0 - a * a)
    return signal.lfilter([1.0], [1.0, -a], rng.standard_normal(n), zi=[a * start])[0]


# --- slow references of the neighbour estimators, written from their definitions -------------


def _max_norm_distances(samples: np.ndarray) -> np.ndarray:
    return np.max(np.abs(samples[:, None, :] - samples[None, :, :]), axis=2)


def _standardised(values: np.ndarray) -> np.ndarray:
    values = values.reshape(len(values), -1)
    return (values - values.mean(axis=0)) / values.std(axis=0)


def ksg_reference(x, y, step_of, k):
    x, y = _standardised(x), _standardised(y)
    dx, dy = _max_norm_distances(x), _max_norm_distances(y)
    joint = np.maximum(dx, dy)
    terms = []
    for i in range(len(x)):
        other = step_of != step_of[i]
        epsilon = np.sort(joint[i, other])[k - 1]
        n_x = np.count_nonzero(dx[i, other] < epsilon)
        n_y = np.count_nonzero(dy[i, other] < epsilon)
        terms.append(digamma(k) + digamma(other.sum() + 1) - digamma(n_x + 1) - digamma(n_y + 1))
    return float(np.mean(terms))


def ross_reference(labels, y, step_of, k):
    y = _standardised(y)
    distance = _max_norm_distances(y)
    terms = []
    for i in range(len(y)):
        other = step_of != step_of[i]
        same = other & (labels == labels[i])
        if not same.any():
            continue
        k_i = min(k, same.sum())
        radius = np.sort(distance[i, same])[k_i - 1]
        m = np.count_nonzero(distance[i, other] <= radius)
        terms.append(digamma(other.sum() + 1) - digamma(same.sum() + 1) + digamma(k_i) - digamma(m))
    return float(np.mean(terms))


@pytest.mark.parametrize("samples_per_step", [1, 4])
def test_ksg_matches_its_definition(samples_per_step):
    rng = np.random.default_rng(11)
    n_steps = 30
    x = rng.standard_normal((n_steps, samples_per_step, 2))
    y = 0.5 * x[:, :, :1] + rng.standard_normal((n_steps, samples_per_step, 1))
    step_of = np.repeat(np.arange(n_steps), samples_per_step)
    expected = ksg_reference(x.reshape(-1, 2), y.reshape(-1, 1), step_of, k=3)
    assert ksg_mi(x, y, k=3, noise=0.0) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("samples_per_step", [1, 3])
def test_ross_matches_its_definition(samples_per_step):
    rng = np.random.default_rng(12)
    n_steps = 40
    labels = rng.integers(0, 3, n_steps)
    labels[0] = 7  # a label seen in one step only: left out of the average
    y = labels[:, None, None] + rng.standard_normal((n_steps, samples_per_step, 2))
    step_of = np.repeat(np.arange(n_steps), samples_per_step)
    expected = ross_reference(np.repeat(labels, samples_per_step), y.reshape(-1, 2), step_of, 4)
    assert discrete_continuous_mi(labels, y, k=4, noise=0.0) == pytest.approx(expected, abs=1e-12)


# --- Gaussian known values ----------------------------------------------------------------


@pytest.mark.parametrize("rho", [0.5, 0.9])
def test_bivariate_gaussian(rho):
    rng = np.random.default_rng(21)
    truth = -0.5 * math.log(1.0 - rho**2)
    gaussian = [gaussian_mi(*correlated_pairs(rng, 100, rho)) for _ in range(300)]
    mean_within(gaussian, truth)
    ksg = [ksg_mi(*correlated_pairs(rng, 1000, rho), rng=rng) for _ in range(30)]
    mean_within(ksg, truth, allowance=KSG_BIAS_ALLOWANCE)


def test_multivariate_gaussian():
    rng = np.random.default_rng(22)
    factor = rng.standard_normal((5, 5))
    covariance = factor @ factor.T + 0.5 * np.eye(5)
    truth = gaussian_truth(covariance, 2)
    samples = [rng.multivariate_normal(np.zeros(5), covariance, 80) for _ in range(300)]
    mean_within([gaussian_mi(s[:, :2], s[:, 2:]) for s in samples], truth)


def test_additivity_over_independent_channel_pairs():
    # 3-D "motor" vs 6-D "sensor": three pairs with ρ = 0.6 and three noise channels.
    rng = np.random.default_rng(23)
    covariance = paired_channels(3, 6, 0.6)
    truth = 3 * (-0.5 * math.log(1 - 0.6**2))
    assert truth == pytest.approx(0.669, abs=5e-4)
    samples = [rng.multivariate_normal(np.zeros(9), covariance, 60) for _ in range(300)]
    mean_within([gaussian_mi(s[:, :3], s[:, 3:]) for s in samples], truth)


def test_independence_gives_zero_on_average():
    rng = np.random.default_rng(24)
    gaussian, ksg = [], []
    for _ in range(200):
        x, y = correlated_pairs(rng, 60, 0.8)
        shuffled = rng.permutation(y)
        gaussian.append(gaussian_mi(x, shuffled))
        ksg.append(ksg_mi(x, shuffled, rng=rng))
    mean_within(gaussian, 0.0)
    mean_within(ksg, 0.0)


@pytest.mark.parametrize(
    ("x_dims", "y_dims", "n_samples"), [(1, 6, 12), (3, 3, 15), (2, 2, 8), (1, 1, 15)]
)
@pytest.mark.parametrize("rho", [0.0, 0.7])
def test_gaussian_bias_is_the_wishart_formula(x_dims, y_dims, n_samples, rho):
    rng = np.random.default_rng(25)
    covariance = paired_channels(x_dims, y_dims, rho)
    truth = gaussian_truth(covariance, x_dims)
    errors = []
    for _ in range(2000):
        s = rng.multivariate_normal(np.zeros(x_dims + y_dims), covariance, n_samples)
        errors.append(gaussian_mi(s[:, :x_dims], s[:, x_dims:], bias_correction=False) - truth)
    mean_within(errors, gaussian_mi_bias(n_samples, x_dims, y_dims), n_se=3.5)


def test_wishart_bias_values_and_large_sample_limit():
    # Values quoted in analysis.md §B.2 for 3 × 6 dimensions.
    assert gaussian_mi_bias(15, 3, 6) == pytest.approx(1.045, abs=5e-4)
    assert gaussian_mi_bias(20, 3, 6) == pytest.approx(0.654, abs=5e-4)
    assert gaussian_mi_bias(100, 3, 6) == pytest.approx(0.096, abs=5e-4)
    # For large N it tends to the χ² rule d_x·d_y/(2N), symmetric in x and y.
    assert gaussian_mi_bias(100_000, 3, 6) == pytest.approx(18 / 200_000, rel=1e-3)
    assert gaussian_mi_bias(40, 2, 5) == pytest.approx(gaussian_mi_bias(40, 5, 2), abs=1e-12)


# --- non-Gaussian -------------------------------------------------------------------------


def test_uniform_noise_tells_ksg_from_gaussian():
    # X ~ U(0,1), Y = X + U(0,a), a ≤ 1: I = a/2 − ln a.
    rng = np.random.default_rng(31)
    a = 0.5
    truth = a / 2 - math.log(a)
    ksg, gaussian = [], []
    for _ in range(20):
        x = rng.uniform(size=2000)
        y = x + a * rng.uniform(size=2000)
        ksg.append(ksg_mi(x, y, k=3, rng=rng))
        gaussian.append(gaussian_mi(x, y))
    mean_within(ksg, truth, allowance=KSG_BIAS_ALLOWANCE)
    assert np.mean(gaussian) < truth - 0.1  # the linear estimator misses ~0.14 nats here


def test_ksg_nearly_invariant_under_monotone_maps():
    rng = np.random.default_rng(32)
    truth = -0.5 * math.log(1 - 0.6**2)
    mapped = []
    for _ in range(30):
        x, y = correlated_pairs(rng, 1000, 0.6)
        mapped.append(ksg_mi(np.exp(x), y**3, rng=rng))
    mean_within(mapped, truth, allowance=KSG_BIAS_ALLOWANCE)


def test_discrete_continuous_binary_label():
    # Y | X=±1 ~ N(±μ, 1): I = h(mixture) − h(N(0, 1)), by numerical integration.
    rng = np.random.default_rng(33)

    def truth(mu: float) -> float:
        density = lambda v: 0.5 * (stats.norm.pdf(v, mu) + stats.norm.pdf(v, -mu))  # noqa: E731
        entropy = integrate.quad(lambda v: -density(v) * np.log(density(v)), -mu - 12, mu + 12)
        return entropy[0] - 0.5 * math.log(2 * math.pi * math.e)

    for mu, trials in [(1.0, 30), (4.0, 5)]:
        estimates = []
        for _ in range(trials):
            label = rng.integers(0, 2, 1000)
            y = np.where(label == 1, mu, -mu) + rng.standard_normal(1000)
            estimates.append(discrete_continuous_mi(label, y, rng=rng))
        mean_within(estimates, truth(mu), allowance=0.01)
    assert truth(4.0) == pytest.approx(math.log(2), abs=1e-3)


# --- discrete -----------------------------------------------------------------------------


def test_discrete_identity_channel():
    rng = np.random.default_rng(41)
    symbols = rng.permutation(np.repeat(np.arange(5), 40))  # balanced: plug-in is exact
    assert discrete_mi(symbols, symbols, miller_madow=False) == pytest.approx(math.log(5))
    assert discrete_entropy(symbols, miller_madow=False) == pytest.approx(math.log(5))
    random_symbols = [rng.integers(0, 5, 300) for _ in range(200)]
    mean_within([discrete_mi(s, s) for s in random_symbols], math.log(5))


def test_discrete_symmetric_channel():
    rng = np.random.default_rng(42)
    m, flip = 4, 0.3
    q = 1 - flip + flip / m
    truth = math.log(m) + q * math.log(q) + (1 - q) * math.log((1 - q) / (m - 1))
    estimates = []
    for _ in range(100):
        x = rng.integers(0, m, 2000)
        y = np.where(rng.random(2000) < flip, rng.integers(0, m, 2000), x)
        estimates.append(discrete_mi(x, y))
    mean_within(estimates, truth)


def test_discrete_bias_at_independence():
    # Plug-in bias ≈ (m_x−1)(m_y−1)/(2N); Miller–Madow removes it.
    rng = np.random.default_rng(43)
    n = 2000
    pairs = [(rng.integers(0, 4, n), rng.integers(0, 4, n)) for _ in range(300)]
    mean_within([discrete_mi(x, y, miller_madow=False) for x, y in pairs], 9 / (2 * n))
    mean_within([discrete_mi(x, y) for x, y in pairs], 0.0)


def test_xor_triplet():
    rng = np.random.default_rng(44)
    x, y = rng.integers(0, 2, 5000), rng.integers(0, 2, 5000)
    z = x ^ y
    assert abs(nats_to_bits(discrete_mi(x, z))) < 0.005
    assert abs(nats_to_bits(discrete_mi(y, z))) < 0.005
    assert nats_to_bits(discrete_conditional_mi(x, z, y)) == pytest.approx(1.0, abs=0.005)
    # The joint of two label columns is one symbol: I((X,Y); Z) = H(Z) = 1 bit.
    assert nats_to_bits(discrete_mi(np.stack([x, y], axis=1), z)) == pytest.approx(1, abs=0.005)


# --- invariances --------------------------------------------------------------------------


def test_estimators_symmetric_and_scale_invariant():
    rng = np.random.default_rng(51)
    x, y = correlated_pairs(rng, 300, 0.7)
    rescaled_x = 250.0 * x - 3.0
    for estimator in (gaussian_mi, partial(ksg_mi, noise=0.0)):
        value = estimator(x, y)
        assert estimator(y, x) == pytest.approx(value, abs=1e-10)
        assert estimator(rescaled_x, y) == pytest.approx(value, abs=1e-10)
    labels = (x > 0).astype(int)
    value = discrete_continuous_mi(labels, y, noise=0.0)
    assert discrete_continuous_mi(5 - 2 * labels, 1e3 * y, noise=0.0) == pytest.approx(value)
    symbols, other = rng.integers(0, 4, 300), rng.integers(0, 3, 300)
    value = discrete_mi(symbols, other)
    assert discrete_mi(other, symbols) == pytest.approx(value, abs=1e-12)
    assert discrete_mi(10 * symbols + 7, other) == pytest.approx(value, abs=1e-12)


def test_step_level_variable_pairs_with_sub_sampled_steps():
    rng = np.random.default_rng(52)
    motors = rng.standard_normal((40, 2))
    sensors = motors[:, None, :1] + rng.standard_normal((40, 5, 3))
    repeated = np.repeat(motors[:, None, :], 5, axis=1)
    assert ksg_mi(motors, sensors) == ksg_mi(repeated, sensors)
    assert gaussian_mi(motors, sensors) == pytest.approx(gaussian_mi(repeated, sensors))


def test_nats_to_bits():
    assert nats_to_bits(math.log(8)) == pytest.approx(3.0)
    assert np.allclose(nats_to_bits(np.array([0.0, math.log(2)])), [0.0, 1.0])


# --- predictive information (offline TiPI cross-check) -------------------------------------


def test_predictive_information_of_ar1_processes():
    rng = np.random.default_rng(61)
    series = ar1(rng, 100_000, 0.9)
    truth = -0.5 * math.log(1 - 0.9**2)  # 0.8304
    assert gaussian_predictive_information(series) == pytest.approx(truth, abs=0.03)
    # Vector AR(1): PI = ½ ln det Σ − ½ ln det D with Σ = A Σ Aᵀ + D.
    a = np.array([[0.8, 0.3, 0.0], [-0.2, 0.7, 0.1], [0.0, 0.2, 0.5]])
    noise_covariance = np.diag([1.0, 0.5, 0.2])
    stationary = linalg.solve_discrete_lyapunov(a, noise_covariance)
    truth = 0.5 * (np.linalg.slogdet(stationary)[1] - np.linalg.slogdet(noise_covariance)[1])
    states = np.empty((100_000, 3))
    states[0] = rng.multivariate_normal(np.zeros(3), stationary)
    noise = rng.multivariate_normal(np.zeros(3), noise_covariance, len(states))
    for t in range(1, len(states)):
        states[t] = a @ states[t - 1] + noise[t]
    assert gaussian_predictive_information(states) == pytest.approx(truth, abs=0.03)


# --- step-level surrogates: the sub-sampling trap (analysis.md §B.3) -----------------------


def false_positive_rate(p_values: list[float], level: float) -> float:
    return float(np.mean(np.asarray(p_values) <= level))


def test_step_permutation_keeps_nominal_false_positives():
    # Motor commands drawn independently per step, sensors an autocorrelated process sampled 10
    # times per step and independent of them. Permuting whole steps is an exact test; treating
    # the sub-samples as independent data is not.
    rng = np.random.default_rng(71)
    by_steps, by_samples = [], []
    for _ in range(200):
        motors = rng.standard_normal(30)
        sensors = ar1(rng, 300, 0.9).reshape(30, 10, 1)  # 10 samples of 1 channel
        by_steps.append(surrogate_test(gaussian_mi, motors, sensors, rng=rng, n_surrogates=49))
        by_samples.append(
            surrogate_test(
                gaussian_mi, np.repeat(motors, 10), sensors.reshape(-1), rng=rng, n_surrogates=49
            )
        )
    rate = false_positive_rate([t.p_value for t in by_steps], 0.1)
    assert abs(rate - 0.1) <= 3 * math.sqrt(0.1 * 0.9 / 200)
    assert false_positive_rate([t.p_value for t in by_samples], 0.1) > 0.3


@pytest.mark.slow
def test_ksg_with_step_exclusion_keeps_nominal_false_positives():
    # Two independent signals, each a level drawn per step plus an AR(1) wobble within the
    # step: 10 strongly autocorrelated samples per step, independent steps.
    rng = np.random.default_rng(72)
    trials = 80

    def stepwise_signal() -> np.ndarray:
        wobble = np.stack([ar1(rng, 10, 0.9) for _ in range(20)])
        return (rng.standard_normal((20, 1)) + 0.3 * wobble)[:, :, None]

    by_steps, by_shifts, by_samples = [], [], []
    for _ in range(trials):
        x, y = stepwise_signal(), stepwise_signal()
        test = partial(surrogate_test, ksg_mi, rng=rng, n_surrogates=19)
        by_steps.append(test(x, y).p_value)
        by_shifts.append(test(x, y, method="shift").p_value)
        by_samples.append(test(x.reshape(-1), y.reshape(-1)).p_value)
    bound = 0.1 + 3 * math.sqrt(0.1 * 0.9 / trials)
    assert false_positive_rate(by_steps, 0.1) <= bound
    assert false_positive_rate(by_shifts, 0.1) <= bound
    assert false_positive_rate(by_samples, 0.1) > bound


def test_permuted_gait_labels_give_no_information_beyond_the_null():
    # A 4-step gait (3 valves) drives 6 lagging sensors sampled 20 times per step. Step-mates are
    # each other's nearest neighbours, so only a step-level null is a fair reference.
    rng = np.random.default_rng(73)
    cycle = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 1]])
    valves = np.tile(cycle, (5, 1))
    gain = rng.standard_normal((6, 3))
    sensors = np.empty((20, 20, 6))
    state = np.zeros(6)
    for step in range(20):
        for sample in range(20):
            state += 0.2 * (gain @ valves[step] - state) + 0.05 * rng.standard_normal(6)
            sensors[step, sample] = state
    real = surrogate_test(discrete_continuous_mi, valves, sensors, rng=rng, n_surrogates=39)
    assert real.p_value <= 0.05
    assert real.excess > 0.5 * math.log(4)
    shuffled = valves[rng.permutation(20)]
    null = surrogate_test(discrete_continuous_mi, shuffled, sensors, rng=rng, n_surrogates=39)
    assert null.p_value > 0.05
    assert discrete_entropy(valves, miller_madow=False) == pytest.approx(math.log(4))


def test_surrogate_test_is_reproducible_and_reports_its_null():
    rng = np.random.default_rng(74)
    x, y = correlated_pairs(rng, 40, 0.9)
    first = surrogate_test(gaussian_mi, x, y, rng=np.random.default_rng(5), n_surrogates=50)
    again = surrogate_test(gaussian_mi, x, y, rng=np.random.default_rng(5), n_surrogates=50)
    assert np.array_equal(first.null, again.null)
    assert first.value == gaussian_mi(x, y)
    assert first.p_value == pytest.approx(1 / 51)
    assert first.excess == pytest.approx(first.value - np.mean(first.null))
    assert first.null_sd > 0


# --- bad input ----------------------------------------------------------------------------


LINE = np.arange(9.0)
CURVE = LINE**2


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: gaussian_mi(np.zeros((3, 3, 3, 3)), LINE), "pass \\(n_steps,\\)"),
        (lambda: gaussian_mi(LINE, np.arange(12.0)), "different numbers of steps"),
        (lambda: gaussian_mi(LINE[:2], CURVE[:2]), "needs more than 2"),
        (lambda: gaussian_mi(np.where(LINE == 3, np.nan, LINE), CURVE), "non-finite"),
        (lambda: gaussian_mi(np.ones(9), LINE), "constant"),
        (lambda: gaussian_mi(np.c_[LINE, 2 * LINE], CURVE), "linearly dependent"),
        (lambda: ksg_mi(LINE[:4], CURVE[:4], k=4), "too few"),
        (lambda: ksg_mi(np.ones((5, 2, 1)), np.ones((5, 3, 1))), "samples per step"),
        (lambda: ksg_mi(LINE, CURVE, k=0), "at least 1"),
        (lambda: discrete_continuous_mi(np.arange(9), LINE, k=1), "single step"),
        (lambda: gaussian_predictive_information(LINE, lag=9), "lag 9"),
        (lambda: surrogate_test(gaussian_mi, LINE[:2], CURVE[:2], rng=RNG), "at least 3"),
        (lambda: surrogate_test(gaussian_mi, LINE, CURVE, rng=RNG, n_surrogates=0), "at least 1"),
        (lambda: surrogate_test(gaussian_mi, LINE, CURVE, rng=RNG, method="swap"), "'permute'"),
        (lambda: discrete_mi(np.zeros((0, 1)), np.zeros((0, 1))), "no samples"),
    ],
)
def test_bad_input_raises_a_clear_error(call, message):
    with pytest.raises(InformationInputError, match=message) as caught:
        call()
    assert isinstance(caught.value, AnalysisError)
    assert isinstance(caught.value, ValueError)
