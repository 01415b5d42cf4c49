"""Robots × control steps per second of 64 inchworms: one `sim.batch.Batch` call per control
step (serial, and one body per task on 1 and 2 numba threads) against 64 `advance` calls in
sequence, the way a sweep or a vector env would run them one by one (prints figures).

    uv run python bench/bench_batch.py [--robots 64] [--interval 0.1] [--repeats 5] [--gym]

Every variant advances its own 64 inchworms (the packaged robot, 72 voxels each) through the
same control steps: each robot its own random ramp of its three cells, sampled at 100 Hz as a
`SimBody` samples. The variants run interleaved, one step each in turn, and each figure is the
best of `--repeats` steps, so a change of the machine's load hits all alike. Columns: robots ×
control steps per wall second, robots × substeps per wall second, and robots × substeps per
CPU-second of this process (`time.process_time`: with two threads it counts both). Compilation
is excluded (one step of each variant first). The header says what this machine gives a second
thread right now (`machine_thread_scaling`: a trivially parallel loop, 2 threads against 1).
The batch gives every robot the bits of `advance`
alone (tests/sim/test_batch.py); the last column checks that here too (`advance(parallel=True)`,
timed with `--with-parallel-advance`, agrees with the serial engine to rounding only).

`--gym` adds the same comparison one floor up, end to end: env steps per second of
`gymnasium.vector.SyncVectorEnv` over `--robots` `voxplore/Inchworm-v0` envs against
`experiment.gym_vector.VoxelRobotVectorEnv` (one batch call per step, serial and on 2 threads),
seeded random actions, steps interleaved, best of `--repeats`.
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable

import numba
import numpy as np
from numba import njit, prange

from sim.advance import advance, substep_count
from sim.batch import Batch
from sim.control import Control, step_to
from sim.model import VoxelModel, build_model
from sim.robots import load_robot
from sim.state import VoxelState, initial_state

SAMPLE_INTERVAL_S = 0.01
RAMP_S = 0.05

Step = Callable[[list[VoxelState], list[Control]], None]


def sequential(model: VoxelModel, interval_s: float, parallel: bool) -> Step:
    """One `advance` call per robot, in sequence."""

    def step(states: list[VoxelState], controls: list[Control]) -> None:
        for state, control in zip(states, controls, strict=True):
            advance(model, state, control, interval_s, SAMPLE_INTERVAL_S, parallel=parallel)

    return step


def batched(batch: Batch, interval_s: float, parallel: bool) -> Step:
    """One `Batch.advance` call for all robots."""

    def step(states: list[VoxelState], controls: list[Control]) -> None:
        batch.advance(states, controls, interval_s, SAMPLE_INTERVAL_S, parallel=parallel)

    return step


@njit(parallel=True, nogil=True)
def _busy_loop(iterations: int, out: np.ndarray) -> None:
    """Independent arithmetic per task: a loop that any two free cores run 2× as fast."""
    for task in prange(out.shape[0]):
        total = 0.0
        for i in range(iterations):
            total += (i * 1e-9 + task) ** 0.5
        out[task] = total


def machine_thread_scaling(threads: int, repeats: int) -> float:
    """Wall-time speed-up of `threads` threads over 1 on `_busy_loop` now (best of `repeats`
    each, interleaved): what this machine's scheduler gives a second thread of this process
    (a shared VM whose other sessions keep the cores busy gives about 1×)."""
    out = np.zeros(64)
    _busy_loop(10, out)  # compile
    best = {1: np.inf, threads: np.inf}
    for _ in range(repeats):
        for count in best:
            numba.set_num_threads(count)
            started = time.perf_counter()
            _busy_loop(1_000_000, out)
            best[count] = min(best[count], time.perf_counter() - started)
    return best[1] / best[threads]


def random_controls(
    rng: np.random.Generator, previous: np.ndarray
) -> tuple[list[Control], np.ndarray]:
    """Each robot ramps its cells from their previous rest scales to new random ones."""
    target = 1.0 + 0.2 * rng.uniform(-1.0, 1.0, previous.shape)
    controls = [step_to(start, end, RAMP_S) for start, end in zip(previous, target, strict=True)]
    return controls, target


def gym_comparison(robots: int, interval_s: float, repeats: int, threads: int) -> None:
    """Print env steps per wall second of the sync vector env and of the batched one."""
    import gymnasium

    import experiment.gym_env  # noqa: F401 (registers the ids)
    from experiment.gym_vector import VoxelRobotVectorEnv

    def make() -> gymnasium.Env:
        return gymnasium.make("voxplore/Inchworm-v0", control_interval_s=interval_s)

    envs: list[tuple[str, gymnasium.vector.VectorEnv, int]] = [
        ("SyncVectorEnv of single envs", gymnasium.vector.SyncVectorEnv([make] * robots), 1),
        (
            "VoxelRobotVectorEnv, serial",
            VoxelRobotVectorEnv(robots, "inchworm", parallel=False, control_interval_s=interval_s),
            1,
        ),
        (
            f"VoxelRobotVectorEnv, {threads} threads",
            VoxelRobotVectorEnv(robots, "inchworm", parallel=True, control_interval_s=interval_s),
            threads,
        ),
    ]
    best = {name: np.inf for name, _, _ in envs}
    rng = np.random.default_rng(2)
    for _, env, _ in envs:
        env.reset(seed=0)
    for repeat in range(repeats + 1):
        actions = rng.uniform(-1.0, 1.0, envs[0][1].action_space.shape)
        for name, env, env_threads in envs:
            numba.set_num_threads(env_threads)
            started = time.perf_counter()
            env.step(actions)
            if repeat > 0:
                best[name] = min(best[name], time.perf_counter() - started)
    print(f"\n{robots} voxplore/Inchworm-v0 envs, {interval_s:g} s control step, best of {repeats}")
    print(f"{'vector env':<46} {'env steps/s':>13} {'vs sync':>9}")
    base = best[envs[0][0]]
    for name, env, _ in envs:
        print(f"{name:<46} {robots / best[name]:>13.1f} {base / best[name]:>8.2f}×")
        env.close()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--robots", type=int, default=64, help="robots per step")
    parser.add_argument("--interval", type=float, default=0.1, help="control step (s)")
    parser.add_argument("--repeats", type=int, default=5, help="timed steps per variant")
    parser.add_argument(
        "--with-parallel-advance",
        action="store_true",
        help="also time advance(parallel=True) per robot (slow at 72 voxels: two thread "
        "synchronisations per substep)",
    )
    parser.add_argument("--gym", action="store_true", help="also compare the vector envs")
    args = parser.parse_args()

    model = build_model(load_robot("inchworm"))
    batch = Batch([model] * args.robots)
    threads = min(2, numba.config.NUMBA_NUM_THREADS)
    # (name, step, numba threads)
    variants: list[tuple[str, Step, int]] = [
        ("advance × N in sequence", sequential(model, args.interval, False), 1),
        ("Batch, serial", batched(batch, args.interval, False), 1),
        ("Batch, parallel, 1 thread", batched(batch, args.interval, True), 1),
        (f"Batch, parallel, {threads} threads", batched(batch, args.interval, True), threads),
    ]
    if args.with_parallel_advance:
        name = f"advance(parallel) × N in sequence, {threads} threads"
        variants.append((name, sequential(model, args.interval, True), threads))
    states = {name: [initial_state(model) for _ in range(args.robots)] for name, _, _ in variants}
    wall = {name: np.inf for name, _, _ in variants}
    cpu = {name: np.inf for name, _, _ in variants}
    rng = np.random.default_rng(1)
    scales = np.ones((args.robots, model.cell_count))
    load_before = os.getloadavg()
    for repeat in range(args.repeats + 1):  # the first round compiles (or loads the cache)
        controls, scales = random_controls(rng, scales)
        for name, step, variant_threads in variants:
            numba.set_num_threads(variant_threads)
            started_wall, started_cpu = time.perf_counter(), time.process_time()
            step(states[name], controls)
            if repeat > 0:
                wall[name] = min(wall[name], time.perf_counter() - started_wall)
                cpu[name] = min(cpu[name], time.process_time() - started_cpu)
    load_after = os.getloadavg()

    scaling = machine_thread_scaling(threads, args.repeats)
    substeps = substep_count(model, args.interval)
    reference = states[variants[0][0]]
    print(
        f"{args.robots} inchworms ({model.voxel_count} voxels each), control step "
        f"{args.interval:g} s = {substeps} substeps, best of {args.repeats}; load average "
        f"{load_before[0]:.2f} before, {load_after[0]:.2f} after; {os.cpu_count()} CPUs; a "
        f"trivially parallel numba loop runs {scaling:.2f}× as fast on {threads} threads as on "
        "1 on this machine now"
    )
    print(
        f"{'variant':<46} {'robot-steps/s':>13} {'robot-substeps/s':>17} "
        f"{'per CPU-s':>11} {'vs sequence':>11} {'same bits':>9}"
    )
    base = wall[variants[0][0]]
    for name, _, _ in variants:
        same = all(
            all(a.tobytes() == b.tobytes() for a, b in zip(mine, theirs, strict=True))
            for mine, theirs in zip(states[name], reference, strict=True)
        )
        print(
            f"{name:<46} {args.robots / wall[name]:>13.1f} "
            f"{args.robots * substeps / wall[name]:>17,.0f} "
            f"{args.robots * substeps / cpu[name]:>11,.0f} {base / wall[name]:>10.2f}× "
            f"{'yes' if same else 'no':>9}"
        )
    if args.gym:
        gym_comparison(args.robots, args.interval, args.repeats, threads)


if __name__ == "__main__":
    main()
