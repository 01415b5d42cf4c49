"""Mutual information between motor commands and sensors, with step-level significance tests.

Four estimators (see `specs/analysis.md` §B):

* `gaussian_mi`: ½ ln(det Σ_X det Σ_Y / det Σ_XY), minus the exact small-sample bias of iid
  Gaussian data (`gaussian_mi_bias`). The primary estimator for step-level data.
* `ksg_mi`: Kraskov–Stögbauer–Grassberger algorithm 1 (max-norm, k neighbours) for non-linear
  dependence between continuous variables.
* `discrete_mi` (and `discrete_entropy`, `discrete_conditional_mi`): plug-in with the
  Miller–Madow correction, for symbols such as valve patterns.
* `discrete_continuous_mi`: Ross (2014), a discrete label against continuous values.

Layout of every input, with a leading axis of **control steps** (the unit of independent data):

* ``(n_steps,)``: one channel, one sample per step;
* ``(n_steps, n_channels)``: one sample per step;
* ``(n_steps, samples_per_step, n_channels)``: several samples per step (sensors sampled within a
  2 s step). A step-level variable paired with a sub-sampled one is repeated over the samples of
  its step, so a motor command ``(n_steps, n_motors)`` pairs with sensors
  ``(n_steps, samples_per_step, n_sensors)``.

Samples of one step are strongly autocorrelated, so the neighbour estimators never count a
sample's own step-mates as neighbours (a Theiler window of one step), and `surrogate_test` builds
its null by permuting or circularly shifting whole steps. Results are in nats; `nats_to_bits`
converts for reports.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree
from scipy.special import digamma

from analysis.errors import AnalysisError

KSG_NEIGHBOURS = 4
"""Default k of `ksg_mi` (JIDT's default; 3–4 is the usual range)."""

ROSS_NEIGHBOURS = 3
"""Default k of `discrete_continuous_mi` (scikit-learn's default)."""

TIE_BREAKING_NOISE = 1e-8
"""Standard deviation of the noise added to standardised data so that no two distances tie."""

SINGULAR_CORRELATION = 1e-12
"""Smallest eigenvalue of the joint correlation matrix below which `gaussian_mi` refuses."""

Estimator = Callable[[NDArray[np.float64], NDArray[np.float64]], float]
"""An MI estimator ``f(x, y) -> nats`` on arrays in the step layout of this module."""


class InformationInputError(AnalysisError):
    """An input of an information estimator has the wrong shape, size or values."""


def nats_to_bits(value_nats: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
    """Convert an information value (or an array of them) from nats to bits."""
    return value_nats / math.log(2.0)


# --- input layout ---------------------------------------------------------------------------


def _as_steps(values: ArrayLike, name: str) -> NDArray[np.float64]:
    """Return `values` as a float array (n_steps, samples_per_step, n_channels)."""
    array = np.asarray(values, dtype=np.float64)
    if array.ndim == 1:
        array = array[:, None, None]
    elif array.ndim == 2:
        array = array[:, None, :]
    elif array.ndim != 3:
        raise InformationInputError(
            f"{name} has shape {array.shape}; pass (n_steps,), (n_steps, n_channels) or "
            "(n_steps, samples_per_step, n_channels)"
        )
    if 0 in array.shape:
        raise InformationInputError(f"{name} has shape {array.shape}; it holds no samples")
    if not np.all(np.isfinite(array)):
        raise InformationInputError(
            f"{name} holds {np.count_nonzero(~np.isfinite(array))} non-finite values; "
            "drop or interpolate those steps first"
        )
    return array


def _paired_steps(*named: tuple[ArrayLike, str]) -> list[NDArray[np.float64]]:
    """Bring several variables to one step layout with equal samples per step."""
    arrays = [_as_steps(values, name) for values, name in named]
    n_steps = {a.shape[0] for a in arrays}
    if len(n_steps) > 1:
        shapes = ", ".join(f"{name} {a.shape}" for a, (_, name) in zip(arrays, named, strict=True))
        raise InformationInputError(f"the inputs cover different numbers of steps: {shapes}")
    samples_per_step = max(a.shape[1] for a in arrays)
    for array, (_, name) in zip(arrays, named, strict=True):
        if array.shape[1] not in (1, samples_per_step):
            raise InformationInputError(
                f"{name} holds {array.shape[1]} samples per step, another input "
                f"{samples_per_step}; pass the same number, or one sample per step"
            )
    return [np.repeat(a, samples_per_step // a.shape[1], axis=1) for a in arrays]


def _flat(steps: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n_steps, samples_per_step, n_channels) -> (n_samples, n_channels), step-major."""
    return steps.reshape(-1, steps.shape[2])


def _checked_spread(spread: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    if np.any(spread == 0.0):
        raise InformationInputError(
            f"channel(s) {np.flatnonzero(spread == 0.0).tolist()} of {name} are constant and "
            "carry no information; drop them"
        )
    return spread


def _standardised(samples: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    spread = _checked_spread(samples.std(axis=0), name)
    return (samples - samples.mean(axis=0)) / spread


def _symbols(steps: NDArray[np.float64]) -> NDArray[np.int64]:
    """One integer symbol 0 … m−1 per sample for the joint value of all channels."""
    code = np.zeros(steps.shape[0] * steps.shape[1], dtype=np.int64)
    for channel in _flat(steps).T:
        values, index = np.unique(channel, return_inverse=True)
        # Renumbering after each channel keeps the code below n_samples (no overflow).
        code = np.unique(code * values.size + index, return_inverse=True)[1]
    return code


# --- Gaussian -------------------------------------------------------------------------------


def gaussian_mi_bias(n_samples: int, x_dims: int, y_dims: int) -> float:
    """Expected plug-in Gaussian MI estimate minus the truth, for iid Gaussian samples (nats).

    From the expected log-determinants of Wishart matrices; it does not depend on the true
    covariance: ``½ Σ_{i=1..d_x} [ψ((N−i)/2) − ψ((N−d_y−i)/2)]``.
    """
    if n_samples <= x_dims + y_dims:
        raise InformationInputError(
            f"{n_samples} samples for {x_dims}+{y_dims} dimensions; the Gaussian estimate needs "
            f"more than {x_dims + y_dims} samples (reduce the dimension or record more steps)"
        )
    i = np.arange(1, x_dims + 1)
    return float(0.5 * np.sum(digamma((n_samples - i) / 2) - digamma((n_samples - y_dims - i) / 2)))


def gaussian_mi(x: ArrayLike, y: ArrayLike, *, bias_correction: bool = True) -> float:
    """Mutual information of jointly Gaussian variables, from the sample covariance (nats).

    ``I = ½ ln(det Σ_X · det Σ_Y / det Σ_XY)``; exact for Gaussian data, blind to non-linear
    dependence. With `bias_correction` the exact small-sample bias of iid samples
    (`gaussian_mi_bias`) is subtracted, so independent data give ≈ 0 on average (single
    estimates may be negative). Step-level data are the intended use: on sub-sampled steps the
    samples are not iid and the correction is too small.
    """
    x_steps, y_steps = _paired_steps((x, "x"), (y, "y"))
    x_samples, y_samples = _flat(x_steps), _flat(y_steps)
    n_samples, x_dims = x_samples.shape
    y_dims = y_samples.shape[1]
    bias = gaussian_mi_bias(n_samples, x_dims, y_dims)
    covariance = np.cov(np.hstack([x_samples, y_samples]), rowvar=False)
    spread = np.sqrt(np.diag(covariance))
    _checked_spread(spread[:x_dims], "x")
    _checked_spread(spread[x_dims:], "y")
    # Correlations rather than covariances: the determinant ratio is the same, better conditioned.
    correlation = covariance / np.outer(spread, spread)
    if np.linalg.eigvalsh(correlation)[0] < SINGULAR_CORRELATION:
        raise InformationInputError(
            "the channels of x and y are (nearly) linearly dependent, so the covariance is "
            "singular; drop redundant channels"
        )

    def logdet(matrix: NDArray[np.float64]) -> float:
        return float(np.linalg.slogdet(matrix)[1])

    raw = 0.5 * (
        logdet(correlation[:x_dims, :x_dims])
        + logdet(correlation[x_dims:, x_dims:])
        - logdet(correlation)
    )
    return raw - bias if bias_correction else raw


def gaussian_predictive_information(
    states: ArrayLike, *, lag: int = 1, bias_correction: bool = True
) -> float:
    """Gaussian MI between a series and itself `lag` steps later, ``I(s_t; s_{t+lag})`` (nats).

    The offline cross-check of the controller's TiPI (full predictive information over a
    window of steps). `states` is (n_steps,) or (n_steps, n_channels).
    """
    series = np.asarray(states, dtype=np.float64)
    if series.ndim not in (1, 2):
        raise InformationInputError(
            f"states has shape {series.shape}; pass (n_steps,) or (n_steps, n_channels)"
        )
    if not 1 <= lag < len(series):
        raise InformationInputError(f"lag {lag} must be at least 1 and below {len(series)} steps")
    return gaussian_mi(series[:-lag], series[lag:], bias_correction=bias_correction)


# --- neighbour estimators -------------------------------------------------------------------


def _noisy_standardised(
    steps: NDArray[np.float64], name: str, noise: float, rng: np.random.Generator
) -> NDArray[np.float64]:
    samples = _standardised(_flat(steps), name)
    return samples + noise * rng.standard_normal(samples.shape)


def _same_step_counts(
    samples: NDArray[np.float64], samples_per_step: int, radius: NDArray[np.float64]
) -> NDArray[np.int64]:
    """For each sample, how many samples of its own step (itself included) lie within `radius`
    (max-norm, inclusive)."""
    steps = samples.reshape(-1, samples_per_step, samples.shape[1])
    distance = np.zeros((steps.shape[0], samples_per_step, samples_per_step))
    for channel in range(steps.shape[2]):
        values = steps[:, :, channel]
        np.maximum(distance, np.abs(values[:, :, None] - values[:, None, :]), out=distance)
    within = distance <= radius.reshape(-1, samples_per_step, 1)
    return within.sum(axis=2).reshape(-1)


def _counts_within(
    samples: NDArray[np.float64], samples_per_step: int, radius: NDArray[np.float64]
) -> NDArray[np.int64]:
    """For each sample, how many samples of other steps lie within `radius` (max-norm,
    inclusive)."""
    everyone = cKDTree(samples).query_ball_point(samples, radius, p=np.inf, return_length=True)
    return everyone - _same_step_counts(samples, samples_per_step, radius)


def _kth_other_step_distance(
    samples: NDArray[np.float64], step_of: NDArray[np.int64], k: NDArray[np.int64], most: int
) -> NDArray[np.float64]:
    """Max-norm distance from each sample to its k-th nearest sample of another step.

    `most` bounds how many samples of one step can be near (self included), so the nearest
    ``max(k) + most`` always hold enough samples of other steps.
    """
    n_query = min(len(samples), int(k.max()) + most)
    found, index = cKDTree(samples).query(samples, k=list(range(1, n_query + 1)), p=np.inf)
    distance = np.asarray(found, dtype=np.float64)  # (n, n_query): a list `k` gives 2-D arrays
    distance[step_of[index] == step_of[:, None]] = np.inf
    distance.sort(axis=1)
    return distance[np.arange(len(samples)), k - 1]


def _checked_neighbours(k: int, n_candidates: int, name: str) -> None:
    if k < 1:
        raise InformationInputError(f"k = {k}; the number of neighbours must be at least 1")
    if n_candidates < k:
        raise InformationInputError(
            f"{name} has {n_candidates} samples outside each step, too few for k = {k} "
            "neighbours; record more steps or lower k"
        )


def ksg_mi(
    x: ArrayLike,
    y: ArrayLike,
    *,
    k: int = KSG_NEIGHBOURS,
    noise: float = TIE_BREAKING_NOISE,
    rng: np.random.Generator | None = None,
) -> float:
    """Kraskov–Stögbauer–Grassberger mutual information, algorithm 1 (nats).

    Each channel is standardised and gets `noise` (in standard deviations) to break ties; ε is
    the max-norm distance to the k-th neighbour in the joint space and n_x, n_y count the
    samples strictly within ε in each marginal:
    ``I = ψ(k) + ψ(N') − ⟨ψ(n_x+1) + ψ(n_y+1)⟩``.
    Samples of a sample's own step are never neighbours nor counted, so N' = N − K + 1 for K
    samples per step (N' = N for step-level data). `rng` draws the noise (default: seed 0).

    Nearly unbiased at independence; biased low for strong dependence in many dimensions at
    small N. Not clipped: estimates may be negative. Cost grows with N·K (and memory with
    n_steps·K²): 200 steps × 20 samples take ~0.4 s, × 100 samples ~6 s, so decimate the
    samples of a step (they are strongly autocorrelated anyway) before a surrogate test.
    """
    x_steps, y_steps = _paired_steps((x, "x"), (y, "y"))
    n_steps, samples_per_step = x_steps.shape[:2]
    n_samples = n_steps * samples_per_step
    _checked_neighbours(k, n_samples - samples_per_step, "x")
    rng = np.random.default_rng(0) if rng is None else rng
    x_samples = _noisy_standardised(x_steps, "x", noise, rng)
    y_samples = _noisy_standardised(y_steps, "y", noise, rng)
    step_of = np.arange(n_samples) // samples_per_step
    joint = np.hstack([x_samples, y_samples])
    k_each = np.full(n_samples, k)
    epsilon = _kth_other_step_distance(joint, step_of, k_each, samples_per_step)
    strictly_inside = np.nextafter(epsilon, 0.0)
    x_counts = _counts_within(x_samples, samples_per_step, strictly_inside)
    y_counts = _counts_within(y_samples, samples_per_step, strictly_inside)
    return float(
        digamma(k)
        + digamma(n_samples - samples_per_step + 1)
        - np.mean(digamma(x_counts + 1) + digamma(y_counts + 1))
    )


def discrete_continuous_mi(
    labels: ArrayLike,
    y: ArrayLike,
    *,
    k: int = ROSS_NEIGHBOURS,
    noise: float = TIE_BREAKING_NOISE,
    rng: np.random.Generator | None = None,
) -> float:
    """Mutual information between a discrete label and continuous values, Ross (2014) (nats).

    For each sample, d is the max-norm distance to its k-th neighbour among samples with the
    same label, and m counts all samples within d:
    ``I = ψ(N') − ⟨ψ(N_label)⟩ + ⟨ψ(k)⟩ − ⟨ψ(m)⟩``.
    `labels` has the step layout of this module; several label channels (e.g. one bit per
    valve) form one joint label. As in `ksg_mi`, samples of the same step are never neighbours
    and are left out of every count. A label seen in fewer than k other steps uses as many
    neighbours as it has; samples whose label occurs in no other step are left out of the
    average. `y` is standardised and gets `noise`; `rng` draws it (default: seed 0).
    """
    label_steps, y_steps = _paired_steps((labels, "labels"), (y, "y"))
    n_steps, samples_per_step = y_steps.shape[:2]
    n_samples = n_steps * samples_per_step
    _checked_neighbours(k, n_samples - samples_per_step, "y")
    rng = np.random.default_rng(0) if rng is None else rng
    label = _symbols(label_steps)
    y_samples = _noisy_standardised(y_steps, "y", noise, rng)
    step_of = np.arange(n_samples) // samples_per_step

    label_size = np.bincount(label)[label]
    step_label = step_of * (label.max() + 1) + label
    same_label_in_step = np.unique(step_label, return_inverse=True, return_counts=True)
    same_label_others = label_size - same_label_in_step[2][same_label_in_step[1]]
    defined = same_label_others >= 1
    if not np.any(defined):
        raise InformationInputError(
            "every label occurs in a single step only; record more steps per label"
        )
    k_each = np.minimum(k, same_label_others)
    radius = np.zeros(n_samples)
    for value in np.unique(label[defined]):
        members = np.flatnonzero(label == value)
        radius[members] = _kth_other_step_distance(
            y_samples[members], step_of[members], k_each[members], samples_per_step
        )
    neighbours = _counts_within(y_samples, samples_per_step, radius)
    terms = (
        digamma(n_samples - samples_per_step + 1)
        - digamma(same_label_others + 1)
        + digamma(k_each)
        - digamma(np.maximum(neighbours, 1))
    )
    return float(np.mean(terms[defined]))


# --- discrete -------------------------------------------------------------------------------


def _entropy_of_symbols(symbols: NDArray[np.int64], miller_madow: bool) -> float:
    counts = np.bincount(symbols)
    counts = counts[counts > 0]
    probability = counts / symbols.size
    entropy = float(-np.sum(probability * np.log(probability)))
    if miller_madow:
        entropy += (counts.size - 1) / (2 * symbols.size)
    return entropy


def _joint_symbols(*steps: NDArray[np.float64]) -> NDArray[np.int64]:
    return _symbols(np.concatenate(steps, axis=2))


def discrete_entropy(symbols: ArrayLike, *, miller_madow: bool = True) -> float:
    """Plug-in entropy of symbols (nats), plus the Miller–Madow term (m−1)/(2N) by default.

    `symbols` has the step layout of this module; several channels form one joint symbol.
    """
    (steps,) = _paired_steps((symbols, "symbols"))
    return _entropy_of_symbols(_symbols(steps), miller_madow)


def discrete_mi(x: ArrayLike, y: ArrayLike, *, miller_madow: bool = True) -> float:
    """Plug-in mutual information ``H(X) + H(Y) − H(X,Y)`` of symbols (nats).

    With `miller_madow` each entropy gets (m−1)/(2N) for its m occupied symbols, which removes
    most of the upward bias once N ≳ 10 × the number of joint symbols.
    """
    x_steps, y_steps = _paired_steps((x, "x"), (y, "y"))
    return (
        _entropy_of_symbols(_symbols(x_steps), miller_madow)
        + _entropy_of_symbols(_symbols(y_steps), miller_madow)
        - _entropy_of_symbols(_joint_symbols(x_steps, y_steps), miller_madow)
    )


def discrete_conditional_mi(
    x: ArrayLike, y: ArrayLike, z: ArrayLike, *, miller_madow: bool = True
) -> float:
    """Plug-in conditional mutual information ``I(X; Y | Z)`` of symbols (nats).

    ``H(X,Z) + H(Y,Z) − H(X,Y,Z) − H(Z)``, each entropy Miller–Madow corrected by default.
    """
    x_steps, y_steps, z_steps = _paired_steps((x, "x"), (y, "y"), (z, "z"))

    def entropy(*parts: NDArray[np.float64]) -> float:
        return _entropy_of_symbols(_joint_symbols(*parts), miller_madow)

    return (
        entropy(x_steps, z_steps)
        + entropy(y_steps, z_steps)
        - entropy(x_steps, y_steps, z_steps)
        - entropy(z_steps)
    )


# --- significance ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SurrogateTest:
    """An information estimate beside its null distribution from step surrogates.

    Attributes:
        value: the estimate on the real pairing (nats).
        null: (n_surrogates,) estimates with x permuted or shifted by whole steps (nats).
        p_value: (1 + #{null ≥ value}) / (1 + n_surrogates), one-sided.
    """

    value: float
    null: NDArray[np.float64]
    p_value: float

    @property
    def null_mean(self) -> float:
        """Mean of the null distribution (nats): the estimator's bias at this N."""
        return float(np.mean(self.null))

    @property
    def null_sd(self) -> float:
        """Standard deviation of the null distribution (nats)."""
        return float(np.std(self.null, ddof=1)) if self.null.size > 1 else 0.0

    @property
    def excess(self) -> float:
        """``value − null_mean`` (nats): the estimate with its null bias removed."""
        return self.value - self.null_mean


def surrogate_test(
    estimator: Estimator,
    x: ArrayLike,
    y: ArrayLike,
    *,
    rng: np.random.Generator,
    n_surrogates: int = 200,
    method: Literal["permute", "shift"] = "permute",
) -> SurrogateTest:
    """Test an information estimate against surrogates that move x by **whole control steps**.

    ``estimator(x, y)`` is called on the real pairing and on `n_surrogates` surrogates in which
    the steps of x (axis 0) are randomly permuted (`"permute"`: exact when the steps of x are
    exchangeable, e.g. motor commands drawn independently per step) or circularly shifted by
    1 … n_steps−1 steps (`"shift"`: keeps the autocorrelation of x across steps; only
    n_steps−1 distinct surrogates exist, drawn with replacement). The samples
    inside a step stay together, because they are not independent of each other. Use
    `functools.partial` to set an estimator's options.
    """
    x_array, y_array = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    n_steps = len(x_array)
    if n_steps < 3:
        raise InformationInputError(f"{n_steps} steps; a surrogate test needs at least 3")
    if n_surrogates < 1:
        raise InformationInputError(f"n_surrogates = {n_surrogates}; ask for at least 1")
    if method not in ("permute", "shift"):
        raise InformationInputError(f"method {method!r}; use 'permute' or 'shift'")
    value = estimator(x_array, y_array)
    null = np.empty(n_surrogates)
    for i in range(n_surrogates):
        if method == "permute":
            surrogate = x_array[rng.permutation(n_steps)]
        else:
            surrogate = np.roll(x_array, int(rng.integers(1, n_steps)), axis=0)
        null[i] = estimator(surrogate, y_array)
    p_value = (1 + np.count_nonzero(null >= value)) / (1 + n_surrogates)
    return SurrogateTest(value=float(value), null=null, p_value=float(p_value))
