"""Sweeps on a local Ray with 2 CPUs (one Ray for the module): the smoke example end to end,
a worker killed mid-sweep, a half-finished sweep resumed."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest

from experiment.sweep import (
    CELLS_DIR,
    ROW_FILE,
    Progress,
    init_ray,
    read_table,
    run_sweep,
)
from experiment.sweep_spec import expand, read_spec
from server.cli import main
from tests.experiment.sweep_checks import direct_run, mismatches, quick_spec

ROOT = Path(__file__).resolve().parents[2]
TASK_TITLE = b"ray::execute_cell"
"""The process title Ray gives a worker while it runs a cell."""
KILL_DEADLINE_S = 300.0


@pytest.fixture(scope="module", autouse=True)
def local_ray() -> Iterator[None]:
    import ray

    init_ray(cpus=2)
    yield
    ray.shutdown()


def test_the_smoke_sweep_runs_end_to_end_and_its_table_is_reproduce_s_numbers(
    tmp_path: Path,
) -> None:
    out = tmp_path / "smoke"
    spec_path = ROOT / "examples" / "smoke.toml"
    assert main(["sweep", str(spec_path), "--out", str(out), "--cpus", "2", "--quiet"]) == 0
    rows = read_table(out)
    cells = expand(read_spec(spec_path), tmp_path / "robots")
    assert sorted(row["key"] for row in rows) == sorted(cell.key for cell in cells)
    assert {row["status"] for row in rows} == {"done"}
    assert {(row["seed"], row["eps_c"]) for row in rows} == {(1, 2.0), (1, 5.0), (2, 2.0), (2, 5.0)}
    assert (out / "report.md").is_file() and (out / "axis_eps_c.png").is_file()
    assert json.loads((out / "progress.json").read_text())["state"] == "finished"
    cell = next(c for c in cells if c.settings.seed == 2 and c.settings.eps_c == 5.0)
    row = next(r for r in rows if r["key"] == cell.key)
    assert (out / CELLS_DIR / cell.key / "run-seed2" / "steps.parquet").is_file()
    assert (out / CELLS_DIR / cell.key / "run-seed2-control" / "steps.parquet").is_file()
    run = direct_run(cell, tmp_path / "direct")
    assert mismatches(row, run) == []
    assert row["control_net_travel_mm"] == run["control_net_travel_mm"] is not None


def _running_cell_pids() -> list[int]:
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if (entry / "cmdline").read_bytes().startswith(TASK_TITLE):
                pids.append(int(entry.name))
        except OSError:
            continue
    return pids


def test_a_worker_killed_mid_sweep_leaves_every_cell_accounted_for(tmp_path: Path) -> None:
    killed: list[int] = []
    ended = threading.Event()

    def kill_one() -> None:
        deadline = time.monotonic() + KILL_DEADLINE_S
        while not ended.is_set() and time.monotonic() < deadline:
            pids = _running_cell_pids()
            if pids:
                os.kill(pids[0], signal.SIGKILL)
                killed.append(pids[0])
                return
            ended.wait(0.05)

    killer = threading.Thread(target=kill_one)
    killer.start()
    try:
        result = run_sweep(quick_spec({"seed": [3, 4, 5]}), tmp_path / "killed", cpus=2)
    finally:
        ended.set()
        killer.join()
    assert len(killed) == 1, "no cell was seen running"
    rows = read_table(tmp_path / "killed")
    assert len(rows) == 3 == result.progress.total
    assert {row["seed"] for row in rows} == {3, 4, 5}
    # Ray ran the killed worker's cell again on another worker: no row comes from it.
    assert {row["status"] for row in rows} == {"done"}
    assert killed[0] not in {row["worker_pid"] for row in rows}


def test_a_half_finished_sweep_resumes_without_repeating_cells(tmp_path: Path) -> None:
    spec = quick_spec({"seed": [6, 7, 8, 9]})
    out = tmp_path / "resumed"
    stop = threading.Event()

    def stop_after_first(progress: Progress) -> None:
        if progress.ended >= 1:
            stop.set()  # the cells in flight end; the others are left for the next run

    first = run_sweep(spec, out, cpus=2, on_progress=stop_after_first, stop=stop)
    assert first.progress.state == "stopped"
    assert 1 <= first.executed < 4
    rows_before = {p.parent.name: p.read_bytes() for p in (out / CELLS_DIR).glob(f"*/{ROW_FILE}")}
    assert len(rows_before) == first.executed

    second = run_sweep(spec, out, cpus=2)
    assert second.progress.state == "finished"
    assert second.executed == 4 - first.executed
    assert second.progress.skipped == first.executed
    rows_after = {p.parent.name: p.read_bytes() for p in (out / CELLS_DIR).glob(f"*/{ROW_FILE}")}
    assert len(rows_after) == 4
    for key, row in rows_before.items():
        assert rows_after[key] == row  # not run again: the same row, the same start time
    assert len(read_table(out)) == 4

    third = run_sweep(spec, out, cpus=2)
    assert third.executed == 0 and third.progress.skipped == 4
