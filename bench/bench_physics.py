"""Physics engine speed on the benchmark scene of specs/physics.md §4, side by side with Voxelyze.

    uv run python bench/bench_physics.py [--seconds 2] [--repeats 3] [--threads 2]
        [--voxelyze-binary PATH | --voxelyze-figures 72=80223,1000=4412,10000=363.6]
        [--hog off|free|pinned] [--crossover]

Figures, each the best of `--repeats` runs of `--seconds`:

- **voxplore 1 core**: steps per CPU-second of `advance` on one thread (`time.process_time()`),
  counting only the stepping (each scene is compiled and warmed up first).
- **threads vs 1 core**: wall-clock steps per second of `advance(..., parallel=True)` on
  `--threads` numba threads (the thread policy of `sim.threads` on), over the same of the serial
  engine, measured interleaved. "raw" is the same with the policy off (every step on all threads).
  `--hog free|pinned` runs a busy process during these figures (pinned: on the last CPU; free:
  wherever the scheduler puts it), as another user of the machine would.
- **Voxelyze**: steps per CPU-second of a Voxelyze benchmark program built outside the
  repository, run in the same process run as voxplore's, interleaved (Voxelyze, voxplore,
  Voxelyze, voxplore, …), best of the repeats of each. Without a binary, `--voxelyze-figures`
  gives the figures (measured elsewhere, say where); without either the table has no ratio.
- `--crossover` prints the raw 2-thread figure over sizes from 72 to 2,000 voxels: where threads
  start to pay (`sim.threads.SERIAL_BELOW_VOXELS`).

**The Voxelyze binary's contract** (any program that keeps it will do):

    PATH steps NX NY NZ CPU_SECONDS
        builds the §4 benchmark block of NX×NY×NZ voxels (the wave as each active voxel's
        temperature with CTE 0.01 /°C, set before every step; dt = Voxelyze's recommended step),
        steps it for at least CPU_SECONDS of its own CPU time after a short warm-up, and prints
        one line of space-separated key=value tokens including `steps_per_cpu_s=<float>`
        (and, for the record, voxels=, links=, dt_s=, steps=, cpu_s=).
    PATH crawl NX NY NZ SIM_SECONDS
        steps the same block for SIM_SECONDS of simulated time from rest and prints one line
        including `dx_m=<float>`: the mean voxel position's travel along x (m).

Both exit 0 on success; anything else is an error. The 72-voxel block's crawl in 5 s is printed
for both engines as a check that they simulate the same scene (Voxelyze: about -1.4 cm).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from functools import partial
from pathlib import Path

import numba

from sim.advance import advance, substep_count
from sim.model import build_model
from sim.scenes import benchmark_block, benchmark_wave
from sim.state import centre_of_mass, initial_state
from sim.threads import SERIAL_BELOW_VOXELS, thread_policy

SCENES = {72: (12, 3, 2), 1_000: (20, 10, 5), 10_000: (50, 20, 10)}
CROSSOVER_SCENES = {
    72: (12, 3, 2),
    150: (10, 5, 3),
    300: (10, 6, 5),
    500: (10, 10, 5),
    750: (15, 10, 5),
    1_000: (20, 10, 5),
    2_000: (20, 10, 10),
}
# Voxel-substeps per `advance` call: long enough calls (~0.2 s) that the per-call set-up
# (dispatch, checks) stays below 1 %, as in SimBody, which advances 2 s per call.
CALL_VOXEL_SUBSTEPS = 2_000_000


class Stepper:
    """One benchmark scene, compiled and warmed up, that can be stepped for a while."""

    def __init__(self, shape: tuple[int, int, int], parallel: bool) -> None:
        self.model = build_model(benchmark_block(shape))
        self.state = initial_state(self.model)
        self.control = benchmark_wave()
        self.parallel = parallel
        self.call_s = max(10, CALL_VOXEL_SUBSTEPS // self.model.voxel_count) * self.model.dt_s
        advance(self.model, self.state, self.control, 20 * self.model.dt_s, parallel=parallel)

    def rate(self, seconds: float, clock: Callable[[], float]) -> float:
        """Steps per second of `clock` while stepping for `seconds` of it."""
        steps = 0
        started = clock()
        while clock() - started < seconds:
            advance(self.model, self.state, self.control, self.call_s, parallel=self.parallel)
            steps += substep_count(self.model, self.call_s)
        return steps / (clock() - started)


def voxelyze_run(binary: Path, mode: str, shape: tuple[int, int, int], seconds: float) -> float:
    """Run the Voxelyze binary (the contract above) and return its figure."""
    key = "steps_per_cpu_s" if mode == "steps" else "dx_m"
    command = [str(binary), mode, *map(str, shape), f"{seconds:g}"]
    result = subprocess.run(command, capture_output=True, text=True, timeout=600, check=False)
    if result.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed ({result.returncode}): {result.stderr}")
    for token in result.stdout.split():
        name, _, value = token.partition("=")
        if name == key:
            return float(value)
    raise SystemExit(f"{' '.join(command)} printed no {key}=: {result.stdout!r}")


def parse_figures(text: str) -> dict[int, float]:
    """'72=80223,1000=4412' → {72: 80223.0, 1000: 4412.0}."""
    figures = {}
    for item in text.split(","):
        voxels, _, value = item.partition("=")
        try:
            figures[int(voxels)] = float(value)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected VOXELS=STEPS_PER_S, got {item!r}") from None
    return figures


def cpu_model() -> str:
    """The CPU's model name from /proc/cpuinfo (and the CPU count)."""
    try:
        lines = Path("/proc/cpuinfo").read_text().splitlines()
    except OSError:
        return "unknown CPU"
    names = [line.split(":", 1)[1].strip() for line in lines if line.startswith("model name")]
    return f"{names[0] if names else 'unknown CPU'} ({os.cpu_count()} CPUs)"


@contextlib.contextmanager
def hog(mode: str) -> Iterator[None]:
    """A busy process for the duration (`mode` "off", "free" or "pinned" to the last CPU)."""
    if mode == "off":
        yield
        return
    busy = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        if mode == "pinned":
            os.sched_setaffinity(busy.pid, {max(os.sched_getaffinity(0))})
        time.sleep(0.2)  # let it start spinning before the first figure
        yield
    finally:
        busy.kill()
        busy.wait()


def best_interleaved(runs: list[Callable[[], float]], repeats: int) -> list[float]:
    """Run each of `runs` in turn, `repeats` rounds (A, B, A, B, …); the best figure of each."""
    best = [0.0] * len(runs)
    for _ in range(repeats):
        for index, run in enumerate(runs):
            best[index] = max(best[index], run())
    return best


def thread_figures(
    shape: tuple[int, int, int], seconds: float, repeats: int, hog_mode: str
) -> tuple[float, float]:
    """(policy, raw): wall steps/s of `parallel=True` with the thread policy on and off, each
    over the serial engine's, interleaved under the same load."""
    serial = Stepper(shape, parallel=False)
    policy = Stepper(shape, parallel=True)
    with thread_policy(serial_below_voxels=0, adaptive=False):
        raw = Stepper(shape, parallel=True)

    def raw_rate() -> float:
        with thread_policy(serial_below_voxels=0, adaptive=False):
            return raw.rate(seconds, time.perf_counter)

    with hog(hog_mode):
        serial_wall, policy_wall, raw_wall = best_interleaved(
            [
                lambda: serial.rate(seconds, time.perf_counter),
                lambda: policy.rate(seconds, time.perf_counter),
                raw_rate,
            ],
            repeats,
        )
    return policy_wall / serial_wall, raw_wall / serial_wall


def crawl_distance(seconds: float = 5.0) -> float:
    """Centre-of-mass travel along x of the 72-voxel block in `seconds` of simulated time (m)."""
    model = build_model(benchmark_block(SCENES[72]))
    state = initial_state(model)
    start = centre_of_mass(model, state)
    advance(model, state, benchmark_wave(), seconds)
    return float(centre_of_mass(model, state)[0] - start[0])


def crossover(seconds: float, repeats: int, threads: int, hog_mode: str) -> None:
    """Print the raw and policy thread figures over sizes (where threads start to pay)."""
    numba.set_num_threads(threads)
    print(f"threads vs 1 core (wall), {threads} threads, hog {hog_mode}:")
    print(f"{'voxels':>7} {'raw':>6} {'policy':>7}")
    for voxels, shape in CROSSOVER_SCENES.items():
        policy, raw = thread_figures(shape, seconds, repeats, hog_mode)
        print(f"{voxels:>7} {raw:>5.2f}x {policy:>6.2f}x", flush=True)
    print(f"(the policy runs bodies below {SERIAL_BELOW_VOXELS} voxels serially)")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=2.0, help="time per figure (s)")
    parser.add_argument("--repeats", type=int, default=3, help="figures per entry (best kept)")
    parser.add_argument("--threads", type=int, default=2, help="threads for the thread figures")
    source = parser.add_mutually_exclusive_group()
    source.add_argument("--voxelyze-binary", type=Path, help="Voxelyze benchmark program")
    source.add_argument(
        "--voxelyze-figures", type=parse_figures, help="72=…,1000=…,10000=… steps/s"
    )
    parser.add_argument("--hog", choices=("off", "free", "pinned"), default="off")
    parser.add_argument("--crossover", action="store_true", help="thread figures over sizes")
    args = parser.parse_args()
    if args.seconds <= 0 or args.repeats < 1 or args.threads < 1:
        parser.error("--seconds must be > 0, --repeats and --threads >= 1")
    if args.voxelyze_binary is not None and not os.access(args.voxelyze_binary, os.X_OK):
        parser.error(f"--voxelyze-binary {args.voxelyze_binary} is not an executable file")
    threads = min(args.threads, numba.config.NUMBA_NUM_THREADS)
    print(f"CPU: {cpu_model()}; load average {os.getloadavg()[0]:.2f}; {threads} threads")
    if args.crossover:
        crossover(args.seconds, args.repeats, threads, args.hog)
        return
    rows = []
    for voxels, shape in SCENES.items():
        numba.set_num_threads(threads)
        serial = Stepper(shape, parallel=False)
        runs = [lambda serial=serial: serial.rate(args.seconds, time.process_time)]
        if args.voxelyze_binary is not None:
            binary: Path = args.voxelyze_binary
            runs.insert(0, partial(voxelyze_run, binary, "steps", shape, args.seconds))
        figures = best_interleaved(runs, args.repeats)
        voxplore = figures[-1]
        if args.voxelyze_binary is not None:
            voxelyze: float | None = figures[0]
        elif args.voxelyze_figures is not None:
            voxelyze = args.voxelyze_figures.get(voxels)
        else:
            voxelyze = None
        policy, raw = thread_figures(shape, args.seconds, args.repeats, args.hog)
        rows.append((voxels, voxelyze, voxplore, policy, raw))
        print(f"  measured {voxels} voxels", file=sys.stderr, flush=True)
    print_table(rows, threads, args.hog)
    crawl_cm = crawl_distance() * 100
    print(f"72-voxel block crawl in 5 s: voxplore {crawl_cm:+.2f} cm along x", end="")
    if args.voxelyze_binary is not None:
        voxelyze_cm = voxelyze_run(args.voxelyze_binary, "crawl", SCENES[72], 5.0) * 100
        print(f", Voxelyze {voxelyze_cm:+.2f} cm")
    else:
        print(" (Voxelyze: about -1.4 cm)")


def print_table(
    rows: list[tuple[int, float | None, float, float, float]], threads: int, hog_mode: str
) -> None:
    """The Voxelyze-relative table, in Markdown."""
    busy = {"off": "no hog", "free": "a busy process", "pinned": "a busy process on the last CPU"}
    print(f"Thread figures (wall clock, over the serial engine's) with {busy[hog_mode]}:")
    print(
        f"| voxels | Voxelyze steps/CPU-s | voxplore 1 core | ratio | {threads} threads vs 1 core "
        f"| raw {threads} threads |"
    )
    print("|---:|---:|---:|---:|---:|---:|")
    for voxels, voxelyze, voxplore, policy, raw in rows:
        vx = f"{voxelyze:,.0f}" if voxelyze is not None else "n/a"
        ratio = f"{voxplore / voxelyze:.2f}×" if voxelyze else "needs Voxelyze"
        print(f"| {voxels:,} | {vx} | {voxplore:,.0f} | {ratio} | {policy:.2f}× | {raw:.2f}× |")
    if all(row[1] is None for row in rows):
        print("The ratio needs Voxelyze: --voxelyze-binary PATH or --voxelyze-figures 72=…,…")


if __name__ == "__main__":
    main()
