"""Time per controller step (TiPI and the baselines) for 6 sensors × 3 motors and 20 × 10.

Run: ``uv run python bench/bench_controller.py [--steps N]``. Prints microseconds per call, the
median of several repeats, after a warm-up that also fills TiPI's 20-call buffers so every timed
TiPI step learns.
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable

import numpy as np

from controller.baselines import PatternParams, PatternPlayer, RandomBabbling, SineController
from controller.noise import ColouredUniformNoise
from controller.tipi import TipiController, TipiParams

SIZES = ((6, 3), (20, 10))
REPEATS = 5
WARM_UP_STEPS = 50


def microseconds_per_call(call: Callable[[np.ndarray], object], inputs: np.ndarray) -> float:
    """Median over repeats of the mean time of ``call(row)`` over the rows of ``inputs``."""
    for row in inputs[:WARM_UP_STEPS]:
        call(row)
    timings = []
    for _ in range(REPEATS):
        start = time.perf_counter()
        for row in inputs:
            call(row)
        timings.append((time.perf_counter() - start) / len(inputs))
    return 1e6 * float(np.median(timings))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=2000, help="timed steps per repeat")
    steps = parser.parse_args().steps
    machine = platform.processor() or platform.machine()
    print(f"controller step times, {machine}, numpy {np.__version__}")
    print(f"{'what':<40} {'6x3 [us]':>10} {'20x10 [us]':>11}")
    rng = np.random.default_rng(0)
    cases: dict[str, Callable[[int, int], Callable[[np.ndarray], object]]] = {
        "TiPI step (defaults, tau 2)": lambda n, m: TipiController(n, m).step,
        "TiPI step (tau 5)": lambda n, m: TipiController(n, m, TipiParams(tau=5)).step,
        "TiPI step + stats": lambda n, m: _with_stats(TipiController(n, m)),
        "sensor noise apply": lambda n, m: ColouredUniformNoise(n, seed=0).apply,
        "sine baseline step": lambda n, m: SineController(n, m).step,
        "babbling baseline step": lambda n, m: RandomBabbling(n, m, seed=0).step,
        "pattern player step": lambda n, m: (
            PatternPlayer(n, m, PatternParams(pattern=rng.uniform(-1, 1, (5, m)))).step
        ),
    }
    for name, build in cases.items():
        figures = []
        for n, m in SIZES:
            inputs = rng.uniform(-0.5, 0.5, (steps, n))
            figures.append(microseconds_per_call(build(n, m), inputs))
        print(f"{name:<40} {figures[0]:>10.1f} {figures[1]:>11.1f}")


def _with_stats(ctrl: TipiController) -> Callable[[np.ndarray], object]:
    def step(sensors: np.ndarray) -> object:
        ctrl.step(sensors)
        return ctrl.stats

    return step


if __name__ == "__main__":
    main()
