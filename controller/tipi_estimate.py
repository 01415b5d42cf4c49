"""Gaussian estimates of the time-local predictive information (TiPI), online and offline.

In the Gaussian, linearised picture (tipi.md §6) TiPI over a window of τ steps is the
conditional mutual information ``½ ln det Σ − ½ ln det D``: ``Σ`` the covariance of the
prediction error propagated through the window, δx_t = Σ_{j<τ} (L_{t−1}⋯L_{t−j}) ξ_{t−j}, and
``D`` the covariance of the one-step prediction error ξ_t of the same calls. For τ = 2 and a
constant loop Jacobian L this is ½ ln det(I + D⁻¹ L D Lᵀ) ≥ 0.

The δx of the statistic is **unclipped**. The controller's learning step clips δx_t to ±0.1 per
entry (tipi.md §3); that clip belongs to learning only. A clipped δx next to an unclipped ξ caps
Σ but not D and drives the estimate negative, the more so the more the robot moves (tipi.md §6,
correction).

The controller's online value ``stats["tipi"]`` is :func:`windowed_tipi` of its last
W = max(50, 4n) samples of (unclipped δx_t, ξ_t) (``controller.tipi_kernel.estimate_window``,
``ESTIMATE_WINDOW_STEPS``), one per call from call 20 + τ − 1 on, with learning on or off: a
sliding window, so the untrained model's large ξ of the first learning calls leaves the
estimate after W calls, and no running mean starts from a made-up prior. It is 0 until the
window holds 4n samples. Both covariances are second moments about zero (⟨δx δxᵀ⟩ and
⟨ξ ξᵀ⟩), as in the definition.

A ridge keeps singular covariances (a constant channel, fewer samples than channels) finite.
It is relative to the data, the same for both matrices, so a channel with no variance
contributes ln(ε/ε) = 0 and the ridge never dominates small signals (strain variances are
about 1e-5).
"""

from __future__ import annotations

import numpy as np

RELATIVE_RIDGE = 1e-6
"""The ridge added to the diagonal of both covariances before their log-determinants, as a
fraction of the larger mean variance: ε = 1e-6 · max(tr Σ, tr D) / n."""


def gaussian_tipi(
    delta_x_covariance: np.ndarray, error_covariance: np.ndarray, ridge: float = RELATIVE_RIDGE
) -> float:
    """``½ ln det(Σ + εI) − ½ ln det(D + εI)`` in nats, with ε = ridge · max(tr Σ, tr D) / n.

    ``ridge`` is relative (0 disables it). Two zero covariances (no excitation) give 0.
    """
    size = delta_x_covariance.shape[0]
    scale = max(float(np.trace(delta_x_covariance)), float(np.trace(error_covariance))) / size
    if scale <= 0.0:
        return 0.0
    identity = ridge * scale * np.eye(size)
    _, logdet_delta = np.linalg.slogdet(delta_x_covariance + identity)
    _, logdet_error = np.linalg.slogdet(error_covariance + identity)
    return 0.5 * float(logdet_delta - logdet_error)


def windowed_tipi(
    delta_x: np.ndarray, prediction_error: np.ndarray, ridge: float = RELATIVE_RIDGE
) -> float:
    """TiPI of a window of samples: T×n rows of (unclipped) δx and of ξ, paired row by row
    (1-D inputs: one channel); second moments about zero, ``ridge`` as in
    :func:`gaussian_tipi`."""
    delta_x = _as_rows(delta_x)
    prediction_error = _as_rows(prediction_error)
    return gaussian_tipi(
        delta_x.T @ delta_x / len(delta_x),
        prediction_error.T @ prediction_error / len(prediction_error),
        ridge,
    )


def _as_rows(samples: np.ndarray) -> np.ndarray:
    """Samples as a T×n array; a 1-D input is T samples of one channel."""
    samples = np.asarray(samples, dtype=np.float64)
    return samples.reshape(len(samples), -1)
