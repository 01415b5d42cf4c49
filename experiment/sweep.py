"""Sweeps: many cells (explorations with their analysis and control) on Ray or a process pool.

    result = run_sweep(read_spec(Path("examples/smoke.toml")), Path("sweep-smoke"),
                       backend="ray", cpus=2)
    result.table                      # one row per cell (also SWEEP_DIR/results.parquet)

The sweep folder::

    SWEEP_DIR/
        spec.toml            the spec it ran (a copy)
        results.parquet      one row per cell (`experiment.sweep_cell`): parameters, seed, robot
                             hash, the `reproduce` per-run fields, status, reason, wall time
        progress.json        cells total / done / diverged / failed / running, ETA (rewritten)
        report.md, *.png     the summary over the sweep's axes (`experiment.sweep_report`)
        robots/              generated robots, as .vxa files named by their hash
        cells/KEY/           each cell's `reproduce` output (runs, report, figures, log.txt)
                             and row.json, its row, written last: a cell with a row.json whose
                             status is done or diverged is finished, and a re-run skips it

Back ends: `ray` (default) runs each cell as a Ray task on a local Ray started here with
`cpus` CPUs (default: all) or on the cluster at `address`; a task whose worker dies is retried
by Ray (`max_retries`) and, past its retries, recorded as failed. `pool` runs cells in a local
process pool (fork: the children reuse the driver's loaded kernels), retrying a cell whose
process died. Either way each worker loads the numba kernels from the on-disk cache once
(`warm_up` compiles them here first, so no worker compiles) and every cell ends with a row.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from experiment.sweep_cell import FINISHED, CellOutcome, execute_cell, failed_row
from experiment.sweep_spec import Cell, SweepSpec, expand

Backend = Literal["ray", "pool"]
BACKENDS: tuple[Backend, ...] = ("ray", "pool")

TABLE_FILE = "results.parquet"
PROGRESS_FILE = "progress.json"
SPEC_FILE = "spec.toml"
CELLS_DIR = "cells"
ROBOTS_DIR = "robots"
ROW_FILE = "row.json"

MAX_RETRIES = 2
"""Times a cell whose worker died is run again before it is recorded as failed."""

TABLE_WRITE_INTERVAL_S = 5.0
"""The table is rewritten at most this often while a sweep runs (and once at its end)."""

WAIT_POLL_S = 0.5
"""How often the driver looks for finished cells and for a stop request."""

UV_RUNTIME_ENV = "RAY_ENABLE_UV_RUN_RUNTIME_ENV"
"""Ray's hook that, under `uv run`, gives workers a copy of the project in a new environment:
a new source path, so numba's cache (keyed by the source file) would miss and every worker
would compile again. Off: the workers import the driver's own files and share its cache."""


@dataclass
class Progress:
    """Where a sweep stands (also `progress.json`).

    Attributes:
        total: cells of the sweep.
        skipped: finished cells found from an earlier run (not run again).
        done, diverged, failed: cells that ended so, this run and earlier ones.
        running: cells handed to workers and not yet back.
        started_at: wall-clock time the sweep started (s since the epoch).
        eta_s: estimated seconds to the end (None until a cell of this run ends).
        state: running, finished or stopped.
    """

    total: int
    skipped: int = 0
    done: int = 0
    diverged: int = 0
    failed: int = 0
    running: int = 0
    started_at: float = field(default_factory=time.time)
    eta_s: float | None = None
    state: str = "running"

    @property
    def ended(self) -> int:
        """Cells with a row."""
        return self.done + self.diverged + self.failed

    def as_dict(self) -> dict[str, Any]:
        """Plain values for `progress.json` and the service."""
        return {
            "total": self.total,
            "skipped": self.skipped,
            "done": self.done,
            "diverged": self.diverged,
            "failed": self.failed,
            "running": self.running,
            "pending": self.total - self.ended - self.running,
            "started_at": self.started_at,
            "eta_s": self.eta_s,
            "state": self.state,
        }


@dataclass(frozen=True)
class SweepResult:
    """A sweep's end: its rows (one per cell of the spec that has one) and its counts.

    Attributes:
        rows: one dict per cell with a row, in the spec's order.
        progress: the final counts.
        executed: cells run by this call (not skipped).
        overhead_s: per executed cell, the driver-measured time of its task minus the cell's
            own wall time (dispatch, transfer, result handling), s.
    """

    rows: list[dict[str, Any]]
    progress: Progress
    executed: int
    overhead_s: list[float]


ProgressCallback = Callable[[Progress], None]


def run_sweep(
    spec: SweepSpec,
    out_dir: Path,
    backend: Backend = "ray",
    cpus: int | None = None,
    address: str | None = None,
    on_progress: ProgressCallback | None = None,
    stop: threading.Event | None = None,
    spec_text: str | None = None,
) -> SweepResult:
    """Run every cell of `spec` not yet finished in `out_dir`; write the table and the report.

    `cpus`: workers of a local Ray or pool (default all cores; with `address`, the cluster's
    CPUs are used and `cpus` bounds the cells in flight). `stop`: set it to end the sweep after
    the cells in flight (their rows are kept; a re-run goes on from there).
    """
    if backend not in BACKENDS:
        raise ValueError(f"unknown back end {backend!r}; choose one of {', '.join(BACKENDS)}")
    if cpus is not None and cpus < 1:
        raise ValueError(f"--cpus must be at least 1, got {cpus}")
    out_dir.mkdir(parents=True, exist_ok=True)
    if spec_text is not None:
        (out_dir / SPEC_FILE).write_text(spec_text)
    cells = expand(spec, out_dir / ROBOTS_DIR)
    progress = Progress(total=len(cells))
    finished = {cell.key: row for cell in cells if (row := finished_row(out_dir, cell))}
    progress.skipped = len(finished)
    for row in finished.values():
        _count(progress, row["status"])
    todo = [cell for cell in cells if cell.key not in finished]
    reporter = _Reporter(out_dir, cells, progress, on_progress)
    reporter.update(force=True)
    overhead: list[float] = []
    stop = stop or threading.Event()
    if todo:
        warm_up()
        runner = _ray_cells if backend == "ray" else _pool_cells
        for cell, outcome, elapsed_s in runner(todo, cpus, address, stop, reporter):
            store_outcome(out_dir, cell, outcome)
            overhead.append(elapsed_s - outcome.row["wall_time_s"])
            _count(progress, outcome.row["status"])
            reporter.cell_ended(elapsed_s)
    progress.running = 0
    progress.state = "stopped" if progress.ended < progress.total else "finished"
    reporter.update(force=True)
    rows = [row for cell in cells if (row := read_row(out_dir, cell))]
    from experiment.sweep_report import write_sweep_report

    write_sweep_report(spec, rows, progress, out_dir)
    return SweepResult(rows, progress, len(overhead), overhead)


def warm_up() -> float:
    """Compile (or load from the on-disk cache) every kernel a cell runs, in this process, by
    running a tiny exploration and replay: workers then load them from the cache instead of
    compiling them at once (a forked pool worker inherits them loaded); wall time (s)."""
    from experiment.explore import ExploreSettings, run_exploration
    from experiment.replay import ReplaySettings, replay_pattern
    from sim.warmup import main as warm_physics

    started = time.perf_counter()
    warm_physics()
    # 25 steps: past TiPI's 20 warm-up calls, so its learning path loads too.
    tiny = ExploreSettings(steps=25, control_interval_s=0.02, calibration_steps=1)
    run_exploration(tiny)
    cycle = np.array([[1.0, -1.0, -1.0], [-1.0, 1.0, -1.0], [-1.0, -1.0, 1.0]])
    quick = ReplaySettings(rest_steps=1, measured_cycles=1, replays=1, control_interval_s=0.02)
    replay_pattern("inchworm", cycle, quick, seed=0)
    return time.perf_counter() - started


def cell_dir(out_dir: Path, cell: Cell) -> Path:
    """The folder of a cell's output."""
    return out_dir / CELLS_DIR / cell.key


def read_row(out_dir: Path, cell: Cell) -> dict[str, Any] | None:
    """A cell's row from an earlier or this run, None if it has none."""
    path = cell_dir(out_dir, cell) / ROW_FILE
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def finished_row(out_dir: Path, cell: Cell) -> dict[str, Any] | None:
    """A cell's row if the cell is finished (done or diverged), else None."""
    row = read_row(out_dir, cell)
    return row if row is not None and row.get("status") in FINISHED else None


def store_outcome(out_dir: Path, cell: Cell, outcome: CellOutcome) -> None:
    """Write a cell's files, then its row (last, atomically: a row means a complete cell)."""
    folder = cell_dir(out_dir, cell)
    if folder.exists():
        shutil.rmtree(folder)  # a failed earlier attempt's files
    for name, data in outcome.files.items():
        path = folder / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
    folder.mkdir(parents=True, exist_ok=True)
    partial = folder / (ROW_FILE + ".partial")
    partial.write_text(json.dumps(outcome.row, sort_keys=True) + "\n")
    partial.replace(folder / ROW_FILE)


def write_table(out_dir: Path, rows: list[dict[str, Any]]) -> Path:
    """The sweep's table: one row per cell, as Parquet."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = out_dir / TABLE_FILE
    columns: dict[str, None] = {}
    for row in rows:
        columns |= dict.fromkeys(row)
    table = pa.Table.from_pylist([{name: row.get(name) for name in columns} for row in rows])
    partial = out_dir / (TABLE_FILE + ".partial")
    pq.write_table(table, partial)
    partial.replace(path)
    return path


def read_table(out_dir: Path) -> list[dict[str, Any]]:
    """The rows of a sweep's table (an empty list before the first is written)."""
    import pyarrow.parquet as pq

    path = out_dir / TABLE_FILE
    return pq.read_table(path).to_pylist() if path.is_file() else []


Ran = tuple[Cell, CellOutcome, float]
"""A cell, what its worker handed back, and the driver-measured time of its task (s)."""


def _ray_cells(
    cells: list[Cell], cpus: int | None, address: str | None, stop: threading.Event, reporter: Any
) -> Iterator[Ran]:
    os.environ.setdefault(UV_RUNTIME_ENV, "0")  # before Ray's first import, which reads it
    import ray

    started_here = not ray.is_initialized()
    if started_here:
        init_ray(cpus, address)
    try:
        slots = cpus or max(1, int(ray.cluster_resources().get("CPU", 1)))
        task = ray.remote(num_cpus=1, max_retries=MAX_RETRIES)(execute_cell)
        pending = list(reversed(cells))
        in_flight: dict[Any, tuple[Cell, float]] = {}
        while pending or in_flight:
            while pending and len(in_flight) < slots and not stop.is_set():
                cell = pending.pop()
                in_flight[task.remote(cell)] = (cell, time.perf_counter())
            reporter.running(len(in_flight))
            if not in_flight:
                break
            ready, _ = ray.wait(list(in_flight), num_returns=1, timeout=WAIT_POLL_S)
            for ref in ready:
                cell, submitted = in_flight.pop(ref)
                elapsed = time.perf_counter() - submitted
                try:
                    outcome = ray.get(ref)
                except Exception as error:  # the task's worker died past its retries, ...
                    reason = f"{type(error).__name__}: {str(error).splitlines()[0]}"
                    outcome = CellOutcome(failed_row(cell, reason, elapsed), {})
                yield cell, outcome, elapsed
    finally:
        if started_here:
            ray.shutdown()


def init_ray(cpus: int | None = None, address: str | None = None) -> None:
    """Start a local Ray with `cpus` CPUs (default all), or join the cluster at `address`,
    with workers that import this process's source files and share its numba cache (its
    NUMBA_CACHE_DIR, if set)."""
    os.environ.setdefault(UV_RUNTIME_ENV, "0")  # before Ray's first import, which reads it
    import ray

    env = {name: os.environ[name] for name in ("NUMBA_CACHE_DIR",) if name in os.environ}
    ray.init(
        address=address,
        num_cpus=None if address else (cpus or os.cpu_count() or 1),
        include_dashboard=False,
        log_to_driver=False,
        runtime_env={"env_vars": env} if env else None,
    )


def _pool_cells(
    cells: list[Cell], cpus: int | None, address: str | None, stop: threading.Event, reporter: Any
) -> Iterator[Ran]:
    import multiprocessing

    if address is not None:
        raise ValueError("--address is for the ray back end; the pool runs on this machine")
    workers = cpus or os.cpu_count() or 1
    pending = list(reversed(cells))
    tries = dict.fromkeys((cell.key for cell in cells), 0)
    # Fork: the children inherit the loaded kernels. A process that has run Ray keeps its
    # gRPC threads and state, which forked children die of: those start from a fresh server.
    method = "forkserver" if "ray" in sys.modules else "fork"
    while pending:
        context = multiprocessing.get_context(method)
        with ProcessPoolExecutor(max_workers=workers, mp_context=context) as pool:
            in_flight: dict[Future[CellOutcome], tuple[Cell, float]] = {}
            broken = False
            while (pending or in_flight) and not broken:
                while pending and len(in_flight) < workers and not stop.is_set():
                    cell = pending.pop()
                    tries[cell.key] += 1
                    in_flight[pool.submit(execute_cell, cell)] = (cell, time.perf_counter())
                reporter.running(len(in_flight))
                if not in_flight:
                    return
                ready, _ = wait(list(in_flight), timeout=WAIT_POLL_S, return_when=FIRST_COMPLETED)
                for future in ready:
                    cell, submitted = in_flight.pop(future)
                    elapsed = time.perf_counter() - submitted
                    try:
                        outcome = future.result()
                    except BrokenProcessPool:
                        broken = True  # a worker died: which cell's is unknown, so retry all
                        if tries[cell.key] <= MAX_RETRIES:
                            pending.append(cell)
                            continue
                        outcome = CellOutcome(
                            failed_row(cell, "its worker process died (tries exhausted)", elapsed),
                            {},
                        )
                    except Exception as error:
                        outcome = CellOutcome(
                            failed_row(cell, f"{type(error).__name__}: {error}", elapsed), {}
                        )
                    yield cell, outcome, elapsed
            for future, (cell, _) in in_flight.items():  # the rest of a broken pool's cells
                future.cancel()
                pending.append(cell)


def _count(progress: Progress, status: str) -> None:
    if status == "done":
        progress.done += 1
    elif status == "diverged":
        progress.diverged += 1
    else:
        progress.failed += 1


class _Reporter:
    """Keeps `progress.json` and the table up to date and tells the caller."""

    def __init__(
        self,
        out_dir: Path,
        cells: list[Cell],
        progress: Progress,
        on_progress: ProgressCallback | None,
    ) -> None:
        self.out_dir = out_dir
        self.cells = cells
        self.progress = progress
        self.on_progress = on_progress
        self.started = time.perf_counter()
        self.ended_here = 0
        self.table_written = -math.inf

    def running(self, count: int) -> None:
        if count != self.progress.running:
            self.progress.running = count
            self.update()

    def cell_ended(self, elapsed_s: float) -> None:
        self.ended_here += 1
        rate = self.ended_here / (time.perf_counter() - self.started)
        left = self.progress.total - self.progress.ended
        self.progress.eta_s = left / rate if rate > 0 else None
        self.update()

    def update(self, force: bool = False) -> None:
        now = time.perf_counter()
        if force or now - self.table_written >= TABLE_WRITE_INTERVAL_S:
            rows = [row for cell in self.cells if (row := read_row(self.out_dir, cell))]
            if rows:
                write_table(self.out_dir, rows)
            self.table_written = now
        partial = self.out_dir / (PROGRESS_FILE + ".partial")
        partial.write_text(json.dumps(self.progress.as_dict()) + "\n")
        partial.replace(self.out_dir / PROGRESS_FILE)
        if self.on_progress is not None:
            self.on_progress(self.progress)


def log(message: str) -> None:
    """A line on stderr."""
    print(message, file=sys.stderr, flush=True)
