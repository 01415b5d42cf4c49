"""Physics engine speed on the benchmark scene of specs/physics.md §4 (prints figures).

    uv run python bench/bench_physics.py [--seconds 2] [--threads 2]

Counts only the stepping: each scene is compiled and warmed up first. The reference is Voxelyze
on this machine kind, one core: 45,066 steps/s at 72 voxels, 2,494 at 1,000, 196 at 10,000.
"""

from __future__ import annotations

import argparse
import time

import numba

from sim.advance import advance, substep_count
from sim.model import build_model
from sim.scenes import benchmark_block, benchmark_wave
from sim.state import centre_of_mass, initial_state

SCENES = {72: (12, 3, 2), 1_000: (20, 10, 5), 10_000: (50, 20, 10)}
VOXELYZE_STEPS_PER_S = {72: 45_066, 1_000: 2_494, 10_000: 196}


def measure(shape: tuple[int, int, int], wall_s: float, parallel: bool) -> tuple[float, float]:
    """(steps per wall second, simulated seconds per wall second) for one scene."""
    model = build_model(benchmark_block(shape))
    state = initial_state(model)
    control = benchmark_wave()
    advance(model, state, control, 20 * model.dt_s, parallel=parallel)  # compile + warm up
    # Long enough calls that the per-call set-up (dispatch, checks) stays below 1 %, as in
    # SimBody, which advances 2 s per call.
    chunk_s = 0.1
    steps = 0
    started = time.perf_counter()
    while time.perf_counter() - started < wall_s:
        advance(model, state, control, chunk_s, parallel=parallel)
        steps += substep_count(model, chunk_s)
    elapsed = time.perf_counter() - started
    return steps / elapsed, steps * model.dt_s / elapsed


def crawl_distance(seconds: float = 5.0) -> float:
    """Centre-of-mass travel along x of the 72-voxel block in `seconds` of simulated time (m)."""
    model = build_model(benchmark_block(SCENES[72]))
    state = initial_state(model)
    start = centre_of_mass(model, state)
    advance(model, state, benchmark_wave(), seconds)
    return float(centre_of_mass(model, state)[0] - start[0])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="wall time per figure")
    parser.add_argument("--threads", type=int, default=2, help="threads for the parallel figure")
    args = parser.parse_args()
    print(f"{'voxels':>7} {'mode':>10} {'steps/s':>10} {'sim s/s':>8} {'vs Voxelyze':>11}")
    for voxels, shape in SCENES.items():
        modes = [("1 core", False)]
        if voxels >= 1_000:
            modes.append((f"{args.threads} threads", True))
        for label, parallel in modes:
            if parallel:
                numba.set_num_threads(args.threads)
            rate, sim_rate = measure(shape, args.seconds, parallel)
            ratio = rate / VOXELYZE_STEPS_PER_S[voxels]
            print(f"{voxels:>7} {label:>10} {rate:>10,.0f} {sim_rate:>8.3f} {ratio:>10.2f}x")
    crawl_cm = crawl_distance() * 100
    print(f"72-voxel block crawl in 5 s: {crawl_cm:+.2f} cm along x (Voxelyze: about -1.4 cm)")


if __name__ == "__main__":
    main()
