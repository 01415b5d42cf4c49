"""Seeded random generators whose exact state can be saved as plain integers and restored.

Everything random in :mod:`controller` draws from a ``numpy.random.Generator`` on a PCG64 bit
generator built here from the caller's seed, so a saved state resumes the same stream.
"""

from __future__ import annotations

from collections.abc import Mapping
from numbers import Integral
from typing import Any

import numpy as np

from controller.errors import ParameterError, StateError

_KEYS = ("state", "inc", "has_uint32", "uinteger")


def seeded_generator(seed: int) -> np.random.Generator:
    """A PCG64 generator seeded with the non-negative integer ``seed``."""
    if isinstance(seed, bool) or not isinstance(seed, Integral) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, got {seed!r}")
    return np.random.Generator(np.random.PCG64(int(seed)))


def generator_state(generator: np.random.Generator) -> dict[str, int]:
    """The generator's exact state as four plain ints (128-bit values stay Python ints)."""
    state = generator.bit_generator.state
    return {
        "state": int(state["state"]["state"]),
        "inc": int(state["state"]["inc"]),
        "has_uint32": int(state["has_uint32"]),
        "uinteger": int(state["uinteger"]),
    }


def restore_generator(generator: np.random.Generator, saved: Mapping[str, Any]) -> None:
    """Put ``generator`` back into a state written by :func:`generator_state`."""
    missing = [key for key in _KEYS if key not in saved]
    if missing:
        raise StateError(f"the random generator state lacks {missing}; pass generator_state()")
    try:
        generator.bit_generator.state = {
            "bit_generator": "PCG64",
            "state": {"state": int(saved["state"]), "inc": int(saved["inc"])},
            "has_uint32": int(saved["has_uint32"]),
            "uinteger": int(saved["uinteger"]),
        }
    except (TypeError, ValueError) as error:
        raise StateError(f"invalid random generator state: {error}") from error
