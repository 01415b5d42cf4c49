"""Cost of each stage of a substep alone, on the benchmark scenes of specs/physics.md §4
(prints µs per call and ns per voxel).

    NUMBA_NUM_THREADS=1 uv run python bench/bench_stages.py [--repeats 5] [--voxels 72 1000]

Each stage kernel (`update_rest_scale`, `link_forces`, `integrate_voxels`, `turn_voxels`) runs
alone in a compiled loop of many calls on the state the block reaches after 50 steps of its
wave, and the whole `advance` for the same number of steps; one thread, CPU time
(`time.process_time`), best of `--repeats`. The voxel passes run with a time step a millionth
of the model's, so that the state hardly moves while they repeat. The stages' sum falls short
of the whole step by the interval kernel's own work (its loop, the status checks).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

from numba import njit

from sim.advance import advance, interval_buffers, kernel_control
from sim.kernels.actuation import update_rest_scale
from sim.kernels.links import link_forces
from sim.kernels.voxels import integrate_voxels, turn_voxels
from sim.model import build_model
from sim.scenes import benchmark_block, benchmark_wave
from sim.state import initial_state

SCENES = {72: (12, 3, 2), 1_000: (20, 10, 5), 10_000: (50, 20, 10)}


@njit(nogil=True)
def repeat_rest_scale(model, control, cell_scale, rest_scale, dt, calls):
    for call in range(calls):
        update_rest_scale(model, control, call * dt, call * dt, cell_scale, rest_scale)


@njit(nogil=True)
def repeat_links(model, state, tables, calls):
    exploded = 0
    for _ in range(calls):
        exploded += link_forces(model, state, tables)
    return exploded


@njit(nogil=True)
def repeat_integrate(model, state, loads, dt, calls):
    for _ in range(calls):
        integrate_voxels(model, state, loads, dt, 0, model.voxel_mass.shape[0])


@njit(nogil=True)
def repeat_turn(inverse_inertia, angular_momentum, orientation, dt, calls):
    too_fast = 0
    for _ in range(calls):
        too_fast += turn_voxels(
            inverse_inertia, angular_momentum, orientation, dt, 0, inverse_inertia.shape[0]
        )
    return too_fast


def best_seconds(run: Callable[[], object], repeats: int) -> float:
    """The least CPU time of `repeats` runs of `run`."""
    best = float("inf")
    for _ in range(repeats):
        started = time.process_time()
        run()
        best = min(best, time.process_time() - started)
    return best


def stage_costs(shape: tuple[int, int, int], repeats: int, cpu_s: float) -> dict[str, float]:
    """µs per call of each stage and of a whole step on the benchmark block of `shape`."""
    model = build_model(benchmark_block(shape))
    state = initial_state(model)
    wave = benchmark_wave()
    advance(model, state, wave, 50 * model.dt_s)
    control = kernel_control(wave, model.cell_count)
    buffers = interval_buffers(model, state)
    tables, cell_scale = buffers.links, buffers.cell_scale
    angular, orientation = buffers.flat_angular_momentum, buffers.flat_orientation
    tiny_dt = model.dt_s * 1e-6
    runs: dict[str, Callable[[int], object]] = {
        "rest scale": lambda calls: repeat_rest_scale(
            model, control, cell_scale, state.voxel_rest_scale, model.dt_s, calls
        ),
        "links": lambda calls: repeat_links(model, state, tables, calls),
        "integrate": lambda calls: repeat_integrate(model, state, tables.loads, tiny_dt, calls),
        "turn": lambda calls: repeat_turn(
            model.voxel_inverse_inertia, angular, orientation, tiny_dt, calls
        ),
        "whole step": lambda calls: advance(model, state, wave, calls * model.dt_s),
    }
    for run in runs.values():
        run(2)  # compile (or load)
    step_s = best_seconds(lambda: runs["whole step"](20), 1) / 20
    calls = max(20, int(cpu_s / step_s))
    return {name: per_call_us(run, calls, repeats) for name, run in runs.items()}


def per_call_us(run: Callable[[int], object], calls: int, repeats: int) -> float:
    """µs per call of `run(calls)`, best of `repeats`."""
    return best_seconds(lambda: run(calls), repeats) / calls * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cpu-s", type=float, default=0.2, help="CPU time per timed run")
    parser.add_argument("--voxels", type=int, nargs="*", default=list(SCENES))
    args = parser.parse_args()
    names = ["rest scale", "links", "integrate", "turn", "whole step"]
    print(f"{'voxels':>7} " + " ".join(f"{name + ' µs':>14}" for name in names) + "  ns/voxel")
    for voxels in args.voxels:
        costs = stage_costs(SCENES[voxels], args.repeats, args.cpu_s)
        per_voxel = " ".join(f"{costs[name] * 1e3 / voxels:.1f}" for name in names)
        figures = " ".join(f"{costs[name]:>14.2f}" for name in names)
        print(f"{voxels:>7} {figures}  {per_voxel}")


if __name__ == "__main__":
    main()
