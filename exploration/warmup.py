"""Compile (or load from numba's disk cache) the kernels an exploration runs, before its first
step, so that the caller can say so while it lasts (`sim.compilation`).

    seconds = warm_up()   # the serial physics kernels and the TiPI controller's
"""

from __future__ import annotations

import time

import numpy as np

from controller.tipi import TipiController
from sim.warmup import warm_up_physics

TIPI_WARM_UP_STEPS = 25
"""Controller steps past its warm-up calls, so that its learning path compiles too."""


def warm_up(parallel: bool = False) -> float:
    """Run the physics kernels (serial; with `parallel`, the parallel variant too) and the TiPI
    controller's once on tiny inputs; return the wall time it took (s)."""
    started = time.perf_counter()
    warm_up_physics((False, True) if parallel else (False,))
    controller = TipiController(2, 1)
    for _ in range(TIPI_WARM_UP_STEPS):
        controller.step(np.array([0.1, -0.1]))
    return time.perf_counter() - started
