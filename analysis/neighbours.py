"""Nearest-neighbour mutual information estimators (see `specs/analysis.md` §B), in nats.

* `ksg_mi`: Kraskov–Stögbauer–Grassberger algorithm 1 (max-norm, k neighbours) for non-linear
  dependence between continuous variables.
* `discrete_continuous_mi`: Ross (2014), a discrete label against continuous values.

Inputs have the step layout of `analysis.step_layout`. Samples of one step are strongly
autocorrelated, so a sample's own step-mates are never counted as its neighbours (a Theiler
window of one step).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree
from scipy.special import digamma

from analysis.step_layout import (
    InformationInputError,
    as_symbols,
    flat_samples,
    paired_steps,
    standardised,
)

KSG_NEIGHBOURS = 4
"""Default k of `ksg_mi` (JIDT's default; 3–4 is the usual range)."""

ROSS_NEIGHBOURS = 3
"""Default k of `discrete_continuous_mi` (scikit-learn's default)."""

TIE_BREAKING_NOISE = 1e-8
"""Standard deviation of the noise added to standardised data so that no two distances tie."""


def _noisy_standardised(
    steps: NDArray[np.float64], name: str, noise: float, rng: np.random.Generator
) -> NDArray[np.float64]:
    samples = standardised(flat_samples(steps), name)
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
    x_steps, y_steps = paired_steps((x, "x"), (y, "y"))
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
    `labels` has the step layout (`analysis.step_layout`); several label channels (e.g. one bit
    per valve) form one joint label. As in `ksg_mi`, samples of the same step are never
    neighbours and are left out of every count. A label seen in fewer than k other steps uses as
    many neighbours as it has; samples whose label occurs in no other step are left out of the
    average. `y` is standardised and gets `noise`; `rng` draws it (default: seed 0).
    """
    label_steps, y_steps = paired_steps((labels, "labels"), (y, "y"))
    n_steps, samples_per_step = y_steps.shape[:2]
    n_samples = n_steps * samples_per_step
    _checked_neighbours(k, n_samples - samples_per_step, "y")
    rng = np.random.default_rng(0) if rng is None else rng
    label = as_symbols(label_steps)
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
