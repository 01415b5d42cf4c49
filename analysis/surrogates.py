"""Step-level significance of an information estimate: a null from surrogates of whole steps.

`surrogate_test` permutes or circularly shifts the control steps of x, never the samples inside
a step, which are strongly autocorrelated (the step layout of `analysis.step_layout`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from analysis.step_layout import InformationInputError

Estimator = Callable[[NDArray[np.float64], NDArray[np.float64]], float]
"""An MI estimator ``f(x, y) -> nats`` on arrays in the step layout (`analysis.step_layout`)."""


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
