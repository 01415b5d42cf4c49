"""One cell as a worker runs it: whatever goes wrong becomes its row, never an exception."""

from __future__ import annotations

import dataclasses
import shutil
from pathlib import Path

import pytest

from experiment import sweep_cell
from experiment.sweep import read_table, run_sweep
from experiment.sweep_cell import execute_cell
from experiment.sweep_spec import expand, parse_spec
from sim.errors import SimulationDiverged
from tests.experiment.sweep_checks import QUICK_REPLAY, QUICK_SETTINGS, quick_spec

ROOT = Path(__file__).resolve().parents[2]


def test_a_worker_on_other_code_refuses_the_cell_and_says_why(tmp_path: Path) -> None:
    (cell,) = expand(quick_spec({"seed": [1]}), tmp_path)
    outcome = execute_cell(dataclasses.replace(cell, code_version="0.0.1+src.other"))
    assert outcome.row["status"] == "failed"
    assert "runs code" in outcome.row["reason"] and "0.0.1+src.other" in outcome.row["reason"]
    assert outcome.row["key"] == cell.key


def test_a_diverged_run_is_recorded_as_diverged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def diverges(*args: object, **kwargs: object) -> dict:
        raise SimulationDiverged("voxel 3 left the world", 17.0, "try a shorter control interval")

    monkeypatch.setattr(sweep_cell, "reproduce", diverges)
    (cell,) = expand(quick_spec({"seed": [1]}), tmp_path)
    row = execute_cell(cell).row
    assert row["status"] == "diverged" and "voxel 3 left the world" in row["reason"]


def test_a_failing_cell_is_recorded_and_the_sweep_goes_on(tmp_path: Path) -> None:
    robot = tmp_path / "robot.vxa"
    shutil.copy(ROOT / "sim" / "robots" / "inchworm.vxa", robot)
    spec = parse_spec(
        {
            "settings": QUICK_SETTINGS,
            "replay": QUICK_REPLAY,
            "controls": False,
            "cells": [{"seed": 1, "robot": str(robot)}, {"seed": 2}],
        },
        "failing",
    )
    original = sweep_cell.reproduce

    def robot_gone(settings, *args, **kwargs):  # type: ignore[no-untyped-def]
        robot.unlink(missing_ok=True)  # the file the spec named vanishes before the cell reads it
        return original(settings, *args, **kwargs)

    sweep_cell.reproduce = robot_gone  # the pool forks: its workers see this one
    try:
        result = run_sweep(spec, tmp_path / "out", backend="pool", cpus=1)
    finally:
        sweep_cell.reproduce = original
    rows = {row["seed"]: row for row in read_table(tmp_path / "out")}
    assert result.progress.state == "finished" and len(rows) == 2
    assert rows[1]["status"] == "failed" and "cannot read the robot file" in rows[1]["reason"]
    assert rows[2]["status"] == "done"
