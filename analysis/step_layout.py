"""The step layout of the information estimators' inputs (see `analysis.information`).

`as_steps` brings an input of shape ``(n_steps,)``, ``(n_steps, n_channels)`` or
``(n_steps, samples_per_step, n_channels)`` to the last, a leading axis of **control steps**;
`paired_steps` brings several to equal samples per step, repeating a step-level variable over
the samples of its step. An input of the wrong shape, size or values raises
`InformationInputError`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from analysis.errors import AnalysisError


class InformationInputError(AnalysisError):
    """An input of an information estimator has the wrong shape, size or values."""


def as_steps(values: ArrayLike, name: str) -> NDArray[np.float64]:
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


def paired_steps(*named: tuple[ArrayLike, str]) -> list[NDArray[np.float64]]:
    """Bring several variables to one step layout with equal samples per step."""
    arrays = [as_steps(values, name) for values, name in named]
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


def flat_samples(steps: NDArray[np.float64]) -> NDArray[np.float64]:
    """(n_steps, samples_per_step, n_channels) -> (n_samples, n_channels), step-major."""
    return steps.reshape(-1, steps.shape[2])


def checked_spread(spread: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    if np.any(spread == 0.0):
        raise InformationInputError(
            f"channel(s) {np.flatnonzero(spread == 0.0).tolist()} of {name} are constant and "
            "carry no information; drop them"
        )
    return spread


def standardised(samples: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    spread = checked_spread(samples.std(axis=0), name)
    return (samples - samples.mean(axis=0)) / spread


def as_symbols(steps: NDArray[np.float64]) -> NDArray[np.int64]:
    """One integer symbol 0 … m−1 per sample for the joint value of all channels."""
    code = np.zeros(steps.shape[0] * steps.shape[1], dtype=np.int64)
    for channel in flat_samples(steps).T:
        values, index = np.unique(channel, return_inverse=True)
        # Renumbering after each channel keeps the code below n_samples (no overflow).
        code = np.unique(code * values.size + index, return_inverse=True)[1]
    return code
