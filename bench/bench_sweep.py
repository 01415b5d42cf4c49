"""Sweep throughput: 200-step inchworm explorations on Ray with 1 and 2 workers, and on the
plain process pool; Ray's overhead per task.

Run: ``uv run python bench/bench_sweep.py [--cells 4] [--interval 0.5] [--steps 200]``.

Each configuration runs the same cells (seeds 1..N, no controls, quick replays) into a fresh
folder. Throughput counts from the first cell's start to the last one's end, as the cells' own
rows state them (Ray's start-up and the driver's kernel warm-up are printed apart). The overhead
per task is the driver-measured time of a task minus the cell's own wall time (dispatch,
argument and result transfer, writing its files).
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

from experiment.sweep import run_sweep
from experiment.sweep_spec import parse_spec

QUICK_REPLAY = {"replays": 2, "measured_cycles": 3, "mi_surrogates": 50}


def measure(label: str, spec_data: dict, backend: str, cpus: int) -> float:
    """Run the sweep; print its figures; return its explorations per hour."""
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
    overhead = result.overhead_s
    print(
        f"{label:<22} {len(rows)} cells in {span_s:7.1f} s ({total_s:6.1f} s with start-up): "
        f"{per_hour:6.1f} explorations/h; cell wall median {statistics.median(walls):6.1f} s "
        f"(min {walls[0]:.1f}, max {walls[-1]:.1f}); overhead per task median "
        f"{1e3 * statistics.median(overhead):.0f} ms, max {1e3 * max(overhead):.0f} ms "
        f"({100 * statistics.median(overhead) / statistics.median(walls):.2f} % of a cell)",
        flush=True,
    )
    return per_hour


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, default=4)
    parser.add_argument("--steps", type=int, default=200)
    parser.add_argument("--interval", type=float, default=0.5, help="control interval (s)")
    args = parser.parse_args()
    spec = {
        "controls": False,
        "settings": {"robot": "inchworm", "steps": args.steps, "control_interval_s": args.interval},
        "replay": QUICK_REPLAY | {"control_interval_s": args.interval},
        "grid": {"seed": list(range(1, args.cells + 1))},
    }
    print(f"load average at start: {os.getloadavg()}", flush=True)
    one = measure("ray, 1 worker", spec, "ray", 1)
    two = measure("ray, 2 workers", spec, "ray", 2)
    pool = measure("pool, 2 processes", spec, "pool", 2)
    print(f"scaling 2 vs 1 Ray workers: {two / one:.2f}x; pool / ray (2): {pool / two:.2f}")
    print(f"load average at end: {os.getloadavg()}", flush=True)


if __name__ == "__main__":
    main()
