"""A/B speed of the physics kernels: this tree's `sim` against an older copy, in one process.

    NUMBA_NUM_THREADS=1 uv run python bench/bench_kernels_ab.py --old /tmp/ab_main [--repeats 5]

`--old` is a folder holding a copy of an older `sim` package renamed `simmain` (its imports
rewritten: `from sim.` → `from simmain.`), e.g. made with
`git archive main sim | tar -x -C /tmp/ab_main && mv /tmp/ab_main/sim /tmp/ab_main/simmain` and a
`sed`. The two are timed interleaved on the benchmark scenes of specs/physics.md §4, one thread,
CPU time (`time.process_time`), best of `--repeats`, so that other load on a shared machine
slows both alike. The old package is imported and compiled first: `sim.kernels` changes the code
generator of the whole process, which must not reach the old kernels.
"""

from __future__ import annotations

import argparse
import hashlib
import importlib
import sys
import time
from types import ModuleType
from typing import Any

SCENES = {72: (12, 3, 2), 1_000: (20, 10, 5), 10_000: (50, 20, 10)}


class Engine:
    """One `sim` package (old or new) with a benchmark scene built by it."""

    def __init__(self, package: str, shape: tuple[int, int, int]) -> None:
        self.advance: ModuleType = importlib.import_module(f"{package}.advance")
        model_module = importlib.import_module(f"{package}.model")
        scenes = importlib.import_module(f"{package}.scenes")
        state_module = importlib.import_module(f"{package}.state")
        self.model = model_module.build_model(scenes.benchmark_block(shape))
        self.state = state_module.initial_state(self.model)
        self.control = scenes.benchmark_wave()
        self.run(20)  # compile (or load) and warm up

    def run(self, steps: int) -> float:
        """CPU seconds to advance `steps` steps."""
        started = time.process_time()
        self.advance.advance(self.model, self.state, self.control, steps * self.model.dt_s)
        return time.process_time() - started

    def digest(self) -> str:
        state: Any = self.state
        return hashlib.sha256(b"".join(field.tobytes() for field in state)).hexdigest()[:16]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--old", required=True, help="folder holding the package simmain")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cpu-s", type=float, default=0.3, help="CPU time per timed run")
    parser.add_argument("--voxels", type=int, nargs="*", default=list(SCENES))
    args = parser.parse_args()
    sys.path.insert(0, args.old)
    print(f"{'voxels':>7} {'old steps/s':>12} {'new steps/s':>12} {'new/old':>8}")
    for voxels in args.voxels:
        old = Engine("simmain", SCENES[voxels])
        new = Engine("sim", SCENES[voxels])
        steps = max(20, int(args.cpu_s / (old.run(20) / 20)))
        new.run(20)
        best_old = best_new = float("inf")
        for _ in range(args.repeats):
            best_old = min(best_old, old.run(steps))
            best_new = min(best_new, new.run(steps))
        rate_old, rate_new = steps / best_old, steps / best_new
        # Both engines have now run the same steps from the same start: same bits or not.
        same = "same bits" if old.digest() == new.digest() else "bits differ"
        print(
            f"{voxels:>7} {rate_old:>12,.0f} {rate_new:>12,.0f} {rate_new / rate_old:>7.2f}x"
            f"  {same}"
        )


if __name__ == "__main__":
    main()
