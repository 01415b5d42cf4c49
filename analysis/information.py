"""Mutual information between motor commands and sensors, with step-level significance tests.

Four estimators (see `specs/analysis.md` §B), all importable from here:

* `gaussian_mi`: ½ ln(det Σ_X det Σ_Y / det Σ_XY), minus the exact small-sample bias of iid
  Gaussian data (`gaussian_mi_bias`). The primary estimator for step-level data.
* `ksg_mi` (in `analysis.neighbours`): Kraskov–Stögbauer–Grassberger algorithm 1 (max-norm,
  k neighbours) for non-linear dependence between continuous variables.
* `discrete_mi` (and `discrete_entropy`, `discrete_conditional_mi`): plug-in with the
  Miller–Madow correction, for symbols such as valve patterns.
* `discrete_continuous_mi` (in `analysis.neighbours`): Ross (2014), a discrete label against
  continuous values.

This module holds the Gaussian and the discrete estimators; the significance test
`surrogate_test` is in `analysis.surrogates`, the input layout in `analysis.step_layout`.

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

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import digamma

from analysis.neighbours import (
    KSG_NEIGHBOURS,
    ROSS_NEIGHBOURS,
    TIE_BREAKING_NOISE,
    discrete_continuous_mi,
    ksg_mi,
)
from analysis.step_layout import (
    InformationInputError,
    as_symbols,
    checked_spread,
    flat_samples,
    paired_steps,
)
from analysis.surrogates import Estimator, SurrogateTest, surrogate_test

__all__ = [
    "KSG_NEIGHBOURS",
    "ROSS_NEIGHBOURS",
    "SINGULAR_CORRELATION",
    "TIE_BREAKING_NOISE",
    "Estimator",
    "InformationInputError",
    "SurrogateTest",
    "discrete_conditional_mi",
    "discrete_continuous_mi",
    "discrete_entropy",
    "discrete_mi",
    "gaussian_mi",
    "gaussian_mi_bias",
    "gaussian_predictive_information",
    "ksg_mi",
    "nats_to_bits",
    "surrogate_test",
]

SINGULAR_CORRELATION = 1e-12
"""Smallest eigenvalue of the joint correlation matrix below which `gaussian_mi` refuses."""


def nats_to_bits(value_nats: float | NDArray[np.float64]) -> float | NDArray[np.float64]:
    """Convert an information value (or an array of them) from nats to bits."""
    return value_nats / math.log(2.0)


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
    x_steps, y_steps = paired_steps((x, "x"), (y, "y"))
    x_samples, y_samples = flat_samples(x_steps), flat_samples(y_steps)
    n_samples, x_dims = x_samples.shape
    y_dims = y_samples.shape[1]
    bias = gaussian_mi_bias(n_samples, x_dims, y_dims)
    covariance = np.cov(np.hstack([x_samples, y_samples]), rowvar=False)
    spread = np.sqrt(np.diag(covariance))
    checked_spread(spread[:x_dims], "x")
    checked_spread(spread[x_dims:], "y")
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
    return as_symbols(np.concatenate(steps, axis=2))


def discrete_entropy(symbols: ArrayLike, *, miller_madow: bool = True) -> float:
    """Plug-in entropy of symbols (nats), plus the Miller–Madow term (m−1)/(2N) by default.

    `symbols` has the step layout (`analysis.step_layout`); several channels form one joint
    symbol.
    """
    (steps,) = paired_steps((symbols, "symbols"))
    return _entropy_of_symbols(as_symbols(steps), miller_madow)


def discrete_mi(x: ArrayLike, y: ArrayLike, *, miller_madow: bool = True) -> float:
    """Plug-in mutual information ``H(X) + H(Y) − H(X,Y)`` of symbols (nats).

    With `miller_madow` each entropy gets (m−1)/(2N) for its m occupied symbols, which removes
    most of the upward bias once N ≳ 10 × the number of joint symbols.
    """
    x_steps, y_steps = paired_steps((x, "x"), (y, "y"))
    return (
        _entropy_of_symbols(as_symbols(x_steps), miller_madow)
        + _entropy_of_symbols(as_symbols(y_steps), miller_madow)
        - _entropy_of_symbols(_joint_symbols(x_steps, y_steps), miller_madow)
    )


def discrete_conditional_mi(
    x: ArrayLike, y: ArrayLike, z: ArrayLike, *, miller_madow: bool = True
) -> float:
    """Plug-in conditional mutual information ``I(X; Y | Z)`` of symbols (nats).

    ``H(X,Z) + H(Y,Z) − H(X,Y,Z) − H(Z)``, each entropy Miller–Madow corrected by default.
    """
    x_steps, y_steps, z_steps = paired_steps((x, "x"), (y, "y"), (z, "z"))

    def entropy(*parts: NDArray[np.float64]) -> float:
        return _entropy_of_symbols(_joint_symbols(*parts), miller_madow)

    return (
        entropy(x_steps, z_steps)
        + entropy(y_steps, z_steps)
        - entropy(x_steps, y_steps, z_steps)
        - entropy(z_steps)
    )
