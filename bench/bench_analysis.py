"""Timing of the analysis core at the sizes of a paper-like run (200 steps of 2 s).

Run: ``uv run python bench/bench_analysis.py``. Prints one line per measured call.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from functools import partial

import numpy as np

from analysis.information import gaussian_mi
from analysis.neighbours import discrete_continuous_mi, ksg_mi
from analysis.patterns import find_patterns, pattern_surrogates
from analysis.surrogates import surrogate_test

N_STEPS = 200
N_MOTORS = 3
N_SENSORS = 6


def seconds_per_call(call: Callable[[], object], repeats: int) -> float:
    call()  # warm caches
    start = time.perf_counter()
    for _ in range(repeats):
        call()
    return (time.perf_counter() - start) / repeats


def report(name: str, call: Callable[[], object], repeats: int) -> None:
    print(f"{name:<58} {1e3 * seconds_per_call(call, repeats):10.2f} ms")


def main() -> None:
    rng = np.random.default_rng(0)
    motors = np.tanh(rng.standard_normal((N_STEPS, N_MOTORS)))
    valves = (motors > 0).astype(int)
    step_sensors = motors @ rng.standard_normal((N_MOTORS, N_SENSORS))
    step_sensors += rng.standard_normal((N_STEPS, N_SENSORS))
    for samples_per_step in (1, 20, 100):
        sensors = step_sensors[:, None, :] + 0.3 * rng.standard_normal(
            (N_STEPS, samples_per_step, N_SENSORS)
        )
        shape = f"{N_STEPS} steps x {samples_per_step} samples"
        report(f"gaussian_mi 3x6, {shape}", partial(gaussian_mi, motors, sensors), 20)
        report(f"ksg_mi k=4 3x6, {shape}", partial(ksg_mi, motors, sensors), 3)
        report(
            f"discrete_continuous_mi 8 labels x 6, {shape}",
            partial(discrete_continuous_mi, valves, sensors),
            3,
        )
    report(
        "surrogate_test gaussian_mi, 200 step permutations",
        partial(surrogate_test, gaussian_mi, motors, step_sensors, rng=rng),
        3,
    )
    cycle = rng.uniform(-1, 1, (5, N_MOTORS))
    run = np.concatenate([np.tile(cycle, (6, 1)), motors[:170]])
    report("find_patterns, 200 steps", partial(find_patterns, run), 50)
    report(
        "pattern_surrogates, 200 steps, 2 x 200 surrogates",
        partial(pattern_surrogates, run, rng=rng),
        2,
    )


if __name__ == "__main__":
    main()
