"""Sweeps on the plain process pool: the same cells, the same numbers as a direct run."""

from __future__ import annotations

from pathlib import Path

from experiment.sweep import read_table, run_sweep
from experiment.sweep_spec import expand
from tests.experiment.sweep_checks import direct_run, mismatches, quick_spec


def test_the_pool_back_end_gives_reproduce_s_numbers(tmp_path: Path) -> None:
    spec = quick_spec({"seed": [11, 12]}, controls=True)
    result = run_sweep(spec, tmp_path / "pool", backend="pool", cpus=2)
    assert result.progress.state == "finished" and result.executed == 2
    rows = read_table(tmp_path / "pool")
    assert {row["status"] for row in rows} == {"done"}
    cell = expand(spec, tmp_path / "robots")[1]
    row = next(r for r in rows if r["key"] == cell.key)
    assert mismatches(row, direct_run(cell, tmp_path / "direct")) == []
