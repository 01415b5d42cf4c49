"""Simulated seconds per wall second of the paper's robots through `SimBody.step` (prints figures).

    uv run python bench/bench_body.py [--steps 10]

The whole path a session worker runs per control step: motor validation, the ramped control,
one kernel call for the 2 s interval with 100 Hz sensor samples, the sensor reduction and the
info dict (voxel positions for the viewer). Compilation is excluded (one warm-up step first).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sim.body import SimBody
from sim.robots import ROBOT_NAMES


def measure(name: str, steps: int) -> tuple[int, float, float]:
    """(voxels, simulated s per wall s, wall ms per 2 s control step) of one robot."""
    body = SimBody(name)
    body.reset(seed=0)
    rng = np.random.default_rng(0)
    body.step(rng.uniform(-1, 1, body.n_motors))  # warm-up (compiles on a cold cache)
    started = time.perf_counter()
    for _ in range(steps):
        body.step(rng.uniform(-1, 1, body.n_motors))
    wall = time.perf_counter() - started
    simulated = steps * body.params.control_interval_s
    return body.model.voxel_count, simulated / wall, 1000 * wall / steps


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=10, help="control steps per robot")
    args = parser.parse_args()
    print(f"{'robot':>18} {'voxels':>6} {'sim s / wall s':>15} {'ms per 2 s step':>16}")
    for name in ROBOT_NAMES:
        voxels, rate, per_step = measure(name, args.steps)
        print(f"{name:>18} {voxels:>6} {rate:>15.2f} {per_step:>16.0f}")


if __name__ == "__main__":
    main()
