"""Where the link pass's time goes: its arithmetic against its reads of the voxels (prints ns
per link), on the benchmark blocks of specs/physics.md §4.

    NUMBA_NUM_THREADS=1 uv run python bench/bench_link_floor.py [--repeats 7]

- **whole pass**: `sim.kernels.links.evaluate_links` as the engine runs it (with AVX-512 it
  reads each link's 32 voxel values straight from the state: vector gathers).
- **arithmetic**: the same kernel compiled with `STATE_READING_LINKS` off, timed alone: it reads
  its inputs from `LinkTables.inputs`, one contiguous row per value (vector loads), so this is
  the link physics with reads that cost next to nothing: a floor for any layout of the state.
- **reads only**: the link loop with the arithmetic taken out: the same 32 values a link at the
  same indices, summed (LLVM keeps this loop scalar).

One thread, CPU time (`time.process_time`), best of `--repeats`, on the initial state.
"""

from __future__ import annotations

import argparse
import time
import types

import numpy as np
from numba import njit

import sim.kernels.links
from sim.kernels import KERNEL_OPTIONS, noalias_kernel
from sim.kernels.links import (
    END_AXIS,
    END_NEG,
    END_POS,
    STATE_READING_LINKS,
    evaluate_links,
    gather_link_inputs,
    link_tables,
)
from sim.model import build_model
from sim.scenes import benchmark_block
from sim.state import initial_state

SCENES = {72: (12, 3, 2), 1_000: (20, 10, 5), 10_000: (50, 20, 10)}
ZERO, ONE, TWO = np.uint64(0), np.uint64(1), np.uint64(2)


@noalias_kernel
def reads_only(model, state, tables, start, stop):
    """Read each link's 32 voxel values as `evaluate_links` does and write their sum."""
    ends, loads = tables.ends, tables.loads
    x, q = state.voxel_position, state.voxel_orientation
    mom, ang = state.voxel_linear_momentum, state.voxel_angular_momentum
    for link in range(np.uint64(start), np.uint64(stop)):
        n = np.uint64(ends[END_NEG, link])
        p = np.uint64(ends[END_POS, link])
        i0 = np.uint64(ends[END_AXIS, link])
        i1 = i0 + ONE if i0 < TWO else ZERO
        i2 = i0 - ONE if i0 > ZERO else TWO
        j0, j1, j2 = i0 + ONE, i1 + ONE, i2 + ONE
        total = model.voxel_inverse_mass[n] + model.voxel_inverse_mass[p]
        total += model.voxel_inverse_inertia[n] + model.voxel_inverse_inertia[p]
        total += x[p, i0] + x[p, i1] + x[p, i2] + x[n, i0] + x[n, i1] + x[n, i2]
        total += q[n, ZERO] + q[n, j0] + q[n, j1] + q[n, j2]
        total += q[p, ZERO] + q[p, j0] + q[p, j1] + q[p, j2]
        total += mom[p, i0] + mom[p, i1] + mom[p, i2] + mom[n, i0] + mom[n, i1] + mom[n, i2]
        total += ang[p, i0] + ang[p, i1] + ang[p, i2] + ang[n, i0] + ang[n, i1] + ang[n, i2]
        total += state.voxel_rest_scale[n] + state.voxel_rest_scale[p]
        loads[0, link] = total
    return 0


# `evaluate_links` reading `LinkTables.inputs`: its Python function over the module's globals
# with the constant flipped, compiled apart and not cached (an on-disk entry would carry the
# engine kernel's name).
_inputs_globals = {**vars(sim.kernels.links), "STATE_READING_LINKS": False}
arithmetic_only = njit(**{**KERNEL_OPTIONS, "cache": False, "noalias": True})(
    types.FunctionType(evaluate_links.py_func.__code__, _inputs_globals, "arithmetic_only")
)

WHOLE, ARITHMETIC, READS = "whole pass", "arithmetic", "reads only"


@njit(nogil=True)
def repeat(model, state, tables, calls, variant):
    exploded = 0
    columns = tables.loads.shape[1]
    for _ in range(calls):
        if variant == 0:
            exploded += evaluate_links(model, state, tables, 0, columns)
        elif variant == 1:
            exploded += arithmetic_only(model, state, tables, 0, columns)
        else:
            exploded += reads_only(model, state, tables, 0, columns)
    return exploded


def ns_per_link(shape: tuple[int, int, int], variant: str, repeats: int) -> float:
    """Best CPU time per link (ns) of one variant of the link pass."""
    model = build_model(benchmark_block(shape))
    state = initial_state(model)
    tables = link_tables(model)
    columns = tables.loads.shape[1]
    if variant == ARITHMETIC:
        inputs = np.zeros((tables.inputs.shape[0], columns))
        tables = tables._replace(inputs=inputs)
        gather_link_inputs(model, state, tables, 0, columns)
    code = (WHOLE, ARITHMETIC, READS).index(variant)
    calls = max(20, 20_000_000 // columns)
    repeat(model, state, tables, 2, code)  # compile (or load)
    best = float("inf")
    for _ in range(repeats):
        started = time.process_time()
        repeat(model, state, tables, calls, code)
        best = min(best, time.process_time() - started)
    return best / calls / model.link_count * 1e9


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    if not STATE_READING_LINKS:
        print("(this CPU has no AVX-512: the link pass copies its inputs in a scalar pass)")
    variants = (WHOLE, ARITHMETIC, READS)
    print(f"{'voxels':>7} " + " ".join(f"{name + ' ns/link':>20}" for name in variants))
    for voxels, shape in SCENES.items():
        costs = [ns_per_link(shape, variant, args.repeats) for variant in variants]
        print(f"{voxels:>7} " + " ".join(f"{cost:>20.2f}" for cost in costs))


if __name__ == "__main__":
    main()
