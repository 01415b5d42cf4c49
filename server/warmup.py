"""Compile and cache every numba kernel of voxplore once: `python -m server.warmup`.

CI runs it before the tests, so no test pays for compilation. A user never needs it: the first
session (or `voxplore explore`) compiles the kernels and caches them by itself.
"""

from __future__ import annotations

import time

import numpy as np


def warm_up() -> float:
    """Compile the physics and controller kernels; return the wall time it took (s)."""
    from controller.tipi import TipiController
    from sim.warmup import main as warm_physics

    started = time.perf_counter()
    warm_physics()
    controller = TipiController(2, 1)
    for _ in range(25):  # past the warm-up calls, so the learning path compiles too
        controller.step(np.array([0.1, -0.1]))
    return time.perf_counter() - started


if __name__ == "__main__":
    print(f"voxplore kernels compiled and cached in {warm_up():.1f} s")
