"""Sweep throughput: 200-step inchworm explorations on Ray with 1 and 2 workers, and on the
plain process pool; Ray's overhead per task.

Run: ``uv run python bench/bench_sweep.py [--cells 4] [--interval 0.5] [--steps 200]``.

Each configuration runs the same cells (seeds 1..N, no controls, quick replays) into a fresh
folder, in a process of its own (a fresh Ray each time; a pool never forks a process that ran
Ray). Throughput counts from the first cell's start to the last one's end, as the cells' own rows
state them (Ray's start-up and the driver's kernel warm-up are printed apart). The overhead per
task is the driver-measured time of a task minus the cell's own wall time: dispatch, argument
and result transfer and, for a worker's first task, the worker importing the modules.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from experiment.sweep import run_sweep
from experiment.sweep_spec import parse_spec

QUICK_REPLAY = {"replays": 2, "measured_cycles": 3, "mi_surrogates": 50}
CONFIGURATIONS = {"ray-1": ("ray", 1), "ray-2": ("ray", 2), "pool-2": ("pool", 2)}


def measure(label: str, spec_data: dict, backend: str, cpus: int) -> None:
    """Run the sweep; print its figures (the last field: explorations per hour)."""
    with tempfile.TemporaryDirectory() as folder:
        started = time.perf_counter()
        result = run_sweep(parse_spec(spec_data, "bench"), Path(folder), backend, cpus)  # type: ignore[arg-type]
        total_s = time.perf_counter() - started
    rows = result.rows
    assert all(row["status"] == "done" for row in rows), [row.get("reason") for row in rows]
    first = min(row["started_at"] for row in rows)
    last = max(row["started_at"] + row["wall_time_s"] for row in rows)
    span_s = last - first
    per_hour = 3600 * len(rows) / span_s
    walls = sorted(row["wall_time_s"] for row in rows)
    overhead = sorted(result.overhead_s)
    print(
        f"{label:<8} {len(rows)} cells in {span_s:6.1f} s ({total_s:6.1f} s with start-up); "
        f"cell wall median {statistics.median(walls):6.1f} s (min {walls[0]:.1f}, max "
        f"{walls[-1]:.1f}); overhead per task min {1e3 * overhead[0]:.0f} ms, median "
        f"{1e3 * statistics.median(overhead):.0f} ms, max {1e3 * overhead[-1]:.0f} ms; "
        f"load {os.getloadavg()[0]:.1f}; explorations/h {per_hour:.1f}",
        flush=True,
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=4)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--interval", type=float, default=0.5, help="control interval (s)")
    parser.add_argument("--only", choices=CONFIGURATIONS, help="one configuration, here")
    args = parser.parse_args()
    if args.only:
        spec = {
            "controls": False,
            "settings": {"steps": args.steps, "control_interval_s": args.interval},
            "replay": QUICK_REPLAY | {"control_interval_s": args.interval},
            "grid": {"seed": list(range(1, args.cells + 1))},
        }
        measure(args.only, spec, *CONFIGURATIONS[args.only])
        return
    print(f"load average at start: {os.getloadavg()}", flush=True)
    rates = {}
    for name in CONFIGURATIONS:
        options = ["--cells", str(args.cells), "--steps", str(args.steps)]
        command = [sys.executable, __file__, "--only", name, *options, "--interval"]
        output = subprocess.run(
            [*command, str(args.interval)], capture_output=True, text=True, check=True
        ).stdout
        line = next(line for line in output.splitlines() if line.startswith(name))
        print(line, flush=True)
        rates[name] = float(line.rsplit(" ", 1)[1])
    print(
        f"scaling 2 vs 1 Ray workers: {rates['ray-2'] / rates['ray-1']:.2f}x; "
        f"pool (2) / Ray (2): {rates['pool-2'] / rates['ray-2']:.2f}"
    )
    print(f"load average at end: {os.getloadavg()}", flush=True)


if __name__ == "__main__":
    main()
