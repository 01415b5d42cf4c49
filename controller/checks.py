"""Input checks shared by the controllers: parameter values, vector sizes, finite numbers.

Each check returns the value in its canonical type (float, int, bool, float64 array) or raises a
:class:`~controller.errors.ControllerError` whose message says what to pass instead.
"""

from __future__ import annotations

import math
from numbers import Integral, Real
from typing import SupportsInt, cast

import numpy as np

from controller.errors import ParameterError, SensorError, StateError


def real_in_range(
    name: str, value: object, low: float = -math.inf, high: float = math.inf
) -> float:
    """``value`` as a finite float within ``[low, high]``."""
    if isinstance(value, bool | np.bool_) or not isinstance(value, Real):
        raise ParameterError(f"{name} must be a real number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ParameterError(f"{name} must be finite, got {number}")
    if not low <= number <= high:
        raise ParameterError(f"{name} must lie in [{low}, {high}], got {number}")
    return number


def positive_real(name: str, value: object, high: float = math.inf) -> float:
    """``value`` as a finite float in ``(0, high]``."""
    number = real_in_range(name, value, 0.0, high)
    if number == 0.0:
        raise ParameterError(f"{name} must be greater than 0, got 0")
    return number


def integer_in_range(name: str, value: object, low: int, high: int) -> int:
    """``value`` as an int within ``[low, high]`` (integral floats such as 2.0 are accepted)."""
    if isinstance(value, bool | np.bool_):
        raise ParameterError(f"{name} must be an integer, got {value!r}")
    if isinstance(value, Real) and not isinstance(value, Integral) and float(value).is_integer():
        # typeshed's `Real` declares no `__int__`, but the Reals met here (float, NumPy floating,
        # Fraction) all have it; `math.trunc` would not do: NumPy's float32 has no `__trunc__`.
        value = int(cast(SupportsInt, value))
    if not isinstance(value, Integral):
        raise ParameterError(f"{name} must be an integer, got {value!r}")
    number = int(value)
    if not low <= number <= high:
        raise ParameterError(f"{name} must lie in {low}..{high}, got {number}")
    return number


def flag(name: str, value: object) -> bool:
    """``value`` as a bool (True/False, or the integers 1/0 that JSON round trips may produce)."""
    if isinstance(value, bool | np.bool_):
        return bool(value)
    if isinstance(value, Integral) and int(value) in (0, 1):
        return bool(value)
    raise ParameterError(f"{name} must be True or False, got {value!r}")


def channel_count(name: str, value: object) -> int:
    """A number of sensor or motor channels: an int of at least 1."""
    return integer_in_range(name, value, 1, 1_000_000)


def sensor_vector(values: object, size: int) -> np.ndarray:
    """The sensor reading as a fresh float64 vector of ``size`` finite values."""
    try:
        vector = np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise SensorError(f"sensors must be {size} numbers, got {values!r}") from error
    if vector.ndim != 1 or vector.size != size:
        raise SensorError(
            f"expected a 1-D vector of {size} sensor values, got shape {vector.shape}; "
            "pass one value per sensor channel"
        )
    if not np.isfinite(vector).all():
        bad = np.flatnonzero(~np.isfinite(vector))
        raise SensorError(
            f"sensor channels {bad.tolist()} are NaN or infinite; nothing was learned. "
            "Replace or drop invalid readings before calling step()"
        )
    return vector


def finite_array(name: str, values: object, shape: tuple[int, ...]) -> np.ndarray:
    """``values`` as a fresh float64 array of exactly ``shape``, all finite."""
    try:
        array = np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as error:
        raise StateError(f"{name} must be a numeric array of shape {shape}") from error
    if array.shape != shape:
        raise StateError(f"{name} must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise StateError(f"{name} contains NaN or infinite values; pass finite numbers")
    return array
