"""The material stage (sim/kernels/materials.py) on one thread and on all, on a block with
Poisson's ratio (volume effects), the stage's full per-voxel and per-link work (prints µs of
wall time a call, best of `--repeats`).

    NUMBA_NUM_THREADS=2 uv run python bench/bench_material_stage.py [--shape 50 20 10] [--repeats 7]

Each variant runs 300 calls in a compiled loop on the same state (the block at rest, its link
loads from one link pass), the variants alternated, so a change of the machine's load hits both.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np
from numba import njit

from sim.description import Environment, Material, RobotDescription
from sim.kernels.links import link_forces, link_tables
from sim.kernels.materials import material_stage, material_stage_parallel
from sim.model import build_model
from sim.state import initial_state

CALLS = 300


@njit(nogil=True)
def repeat(model, state, tables, voxel_strain, calls, threaded):
    total = 0
    for _ in range(calls):
        if threaded:
            total += material_stage_parallel(model, state, tables, voxel_strain)[0]
        else:
            total += material_stage(model, state, tables, voxel_strain)[0]
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--shape", type=int, nargs=3, default=[50, 20, 10])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    material = Material(youngs_modulus_pa=1e6, density_kg_m3=1000.0, poisson_ratio=0.35)
    grid = np.ones(tuple(args.shape), dtype=np.int64)
    environment = Environment(volume_effects_enabled=True)
    model = build_model(RobotDescription("block", 0.01, (material,), grid, environment=environment))
    state = initial_state(model)
    tables = link_tables(model)
    link_forces(model, state, tables)
    voxel_strain = np.zeros((model.voxel_count, 3))
    variants = {"1 thread": False, f"{numba.get_num_threads()} threads": True}
    best = dict.fromkeys(variants, float("inf"))
    for threaded in variants.values():
        repeat(model, state, tables, voxel_strain, 2, threaded)  # compile (or load)
    for _ in range(args.repeats):
        for name, threaded in variants.items():
            started = time.perf_counter()
            repeat(model, state, tables, voxel_strain, CALLS, threaded)
            best[name] = min(best[name], (time.perf_counter() - started) / CALLS)
    print(f"{model.voxel_count} voxels, {model.link_count} links, Poisson's ratio 0.35:")
    for name, seconds in best.items():
        print(f"  {name:>10}: {seconds * 1e6:8.1f} µs a call")


if __name__ == "__main__":
    main()
