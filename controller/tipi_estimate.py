"""Online and windowed estimates of the time-local predictive information (TiPI).

In the Gaussian, linearised picture (tipi.md §6) TiPI over a window is
``½ ln det Σ − ½ ln det D``: ``Σ`` the covariance of the error propagated through the window
(δx, clipped as the controller uses it) and ``D`` the covariance of the one-step prediction error
ξ. The controller keeps both as exponential running means (updated in its kernel) and
evaluates them here; the windowed form serves offline analysis and tests. A ridge inside each
log-determinant keeps tiny or singular covariances finite.
"""

from __future__ import annotations

import numpy as np

LOGDET_RIDGE = 1e-4
"""Added to the diagonal of both covariances before taking log-determinants (tipi.md §6)."""


def gaussian_tipi(
    delta_x_covariance: np.ndarray, error_covariance: np.ndarray, ridge: float = LOGDET_RIDGE
) -> float:
    """``½ ln det(Σ + ridge·I) − ½ ln det(D + ridge·I)`` in nats."""
    identity = np.eye(delta_x_covariance.shape[0])
    _, logdet_delta = np.linalg.slogdet(delta_x_covariance + ridge * identity)
    _, logdet_error = np.linalg.slogdet(error_covariance + ridge * identity)
    return 0.5 * float(logdet_delta - logdet_error)


def windowed_tipi(
    delta_x: np.ndarray, prediction_error: np.ndarray, ridge: float = LOGDET_RIDGE
) -> float:
    """TiPI of a window of samples: T×n rows of δx and of ξ (1-D inputs: one channel)."""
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
