"""Compile (and cache on disk) every numba kernel once: `python -m sim.warmup`.

CI runs it before the tests so that no test pays for compilation; a user never needs it (the
first run compiles and caches by itself).
"""

from __future__ import annotations

import time
from dataclasses import replace

from sim.advance import advance
from sim.model import build_model
from sim.scenes import benchmark_block, benchmark_wave
from sim.state import initial_state
from sim.threads import thread_policy


def warm_up_physics(parallel: tuple[bool, ...] = (False, True)) -> float:
    """Run a tiny interval through the serial and (in `parallel`) the parallel kernels, so that
    numba compiles them or loads them from its cache; return the wall time it took (s)."""
    started = time.perf_counter()
    block = benchmark_block((3, 2, 2))
    model = build_model(block)
    # The parallel kernel even on this tiny block (the thread policy would run it serially).
    with thread_policy(serial_below_voxels=0, adaptive=False):
        for variant in parallel:
            advance(
                model,
                initial_state(model),
                benchmark_wave(),
                10 * model.dt_s,
                2 * model.dt_s,
                variant,
            )
    # The serial kernel with the self-collision pass (VoxCAD files that enable it).
    colliding = build_model(
        block.replace(environment=replace(block.environment, self_collision_enabled=True))
    )
    advance(colliding, initial_state(colliding), benchmark_wave(), 10 * colliding.dt_s)
    return time.perf_counter() - started


def main() -> None:
    """Warm both variants and say how long it took."""
    print(f"numba kernels compiled and cached in {warm_up_physics():.1f} s")


if __name__ == "__main__":
    main()
