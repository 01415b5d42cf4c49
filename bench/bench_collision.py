"""Cost of self-collision when nothing touches: the 10,000-voxel benchmark block of
specs/physics.md §4 crawling under its travelling wave, self-collision off vs on (prints figures).

    uv run python bench/bench_collision.py [--repeats 7] [--seconds 0.05] [--shape 50 20 10]

One thread, CPU time (`time.process_time`), the two variants interleaved in one process (A, B,
A, B, …) from the same starting state, best of `--repeats` each, so that a busy machine slows
both alike. Each repeat advances `--seconds` of simulated time in one `advance` call, as a
`SimBody` step does; the collision scratch (surface list, exclusion lists) is built on the
model's first call only, as in a `SimBody`'s run (`sim.kernels.collision`). The block's
surface voxels only come near voxels a few links away, which never collide: the "on" run
computes no contact force, and its state stays bit-identical.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from sim.advance import advance, substep_count
from sim.description import Environment
from sim.model import VoxelModel, build_model
from sim.scenes import benchmark_block, benchmark_wave
from sim.state import VoxelState, initial_state


def models(shape: tuple[int, int, int]) -> dict[str, VoxelModel]:
    """The benchmark block without and with self-collision."""
    description = benchmark_block(shape)
    result = {}
    for name, enabled in (("off", False), ("on", True)):
        environment = Environment(
            gravity_g=1.0, floor_enabled=True, dt_fraction=1.0, self_collision_enabled=enabled
        )
        result[name] = build_model(description.replace(environment=environment))
    return result


def timed(model: VoxelModel, start: VoxelState, seconds: float) -> tuple[float, VoxelState]:
    """CPU seconds per substep of one `advance` call from a copy of `start`, and its end state."""
    state = start.copy()
    begin = time.process_time()
    advance(model, state, benchmark_wave(), seconds)
    return (time.process_time() - begin) / substep_count(model, seconds), state


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed calls per variant")
    parser.add_argument("--seconds", type=float, default=0.05, help="simulated s per call")
    parser.add_argument("--shape", type=int, nargs=3, default=(50, 20, 10), help="block shape")
    args = parser.parse_args()
    numba.set_num_threads(1)
    variants = models(tuple(args.shape))
    start = initial_state(variants["off"])
    # Settle and start crawling (no collision pass: the same state for both variants).
    advance(variants["off"], start, benchmark_wave(), 0.05)
    for model in variants.values():  # compile and warm up
        timed(model, start, 5 * model.dt_s)
    best = {name: float("inf") for name in variants}
    ends: dict[str, VoxelState] = {}
    for _ in range(args.repeats):
        for name, model in variants.items():
            cost, ends[name] = timed(model, start, args.seconds)
            best[name] = min(best[name], cost)
    same = all(np.array_equal(a, b) for a, b in zip(ends["off"], ends["on"], strict=True))
    voxels = variants["off"].voxel_count
    print(f"{voxels} voxels, {substep_count(variants['off'], args.seconds)} substeps per call")
    for name in variants:
        print(
            f"self-collision {name:>3}: {best[name] * 1e6:8.1f} µs per step (best of "
            f"{args.repeats}, 1 thread CPU time)"
        )
    print(f"on / off: {best['on'] / best['off']:.3f}; end states bit-identical: {same}")


if __name__ == "__main__":
    main()
