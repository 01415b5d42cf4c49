"""What the sweep tests share: a quick spec and the comparison of a row with a direct run."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

from experiment.reproduce import reproduce
from experiment.sweep_spec import Cell, SweepSpec, parse_spec

QUICK_SETTINGS = {"steps": 20, "control_interval_s": 0.2, "calibration_steps": 4}
QUICK_REPLAY = {
    "rest_steps": 1,
    "warmup_cycles": 1,
    "measured_cycles": 2,
    "replays": 2,
    "control_interval_s": 0.2,
    "mi_steps": 6,
    "mi_surrogates": 20,
}

TIMINGS = ("exploration_wall_time_s",)
"""Per-run fields that are wall times, which no two runs share."""


def quick_spec(grid: dict[str, list[Any]], controls: bool = False, name: str = "t") -> SweepSpec:
    """A sweep of short runs with quick replays over `grid`."""
    return parse_spec(
        {"settings": QUICK_SETTINGS, "replay": QUICK_REPLAY, "grid": grid, "controls": controls},
        name=name,
    )


def direct_run(cell: Cell, out: Path) -> dict[str, Any]:
    """`reproduce` on the cell's seed, called directly: its report's entry of the run, as
    report.json has it."""
    reproduce(
        cell.settings, [cell.settings.seed], cell.replay, out, workers=1, controls=cell.controls
    )
    return json.loads((out / "report.json").read_text())["runs"][0]


def same(value: Any, expected: Any) -> bool:
    """Equal, bit for bit, NaN (the table) and null (JSON) counting as the same."""
    if isinstance(value, float) and math.isnan(value):
        return expected is None
    return value == expected


def mismatches(row: dict[str, Any], run: dict[str, Any]) -> list[str]:
    """The report's per-run fields that the table row does not hold exactly."""
    wrong = []
    for name, expected in run.items():
        if name in TIMINGS:
            continue
        nested = name + "_json"
        value = json.loads(row[nested]) if nested in row else row[name]
        if not same(value, expected):
            wrong.append(f"{name}: table {value!r}, report {expected!r}")
    return wrong
