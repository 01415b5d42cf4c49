"""The analyses of a stored report (docs/reproduce-*/): each run read from its run directory,
its patterns (found again in its motors, as the pipeline does) with the replay results the
report recorded for them, so that its figures can be drawn again without replaying anything.

    analyses = stored_analyses(REPO / "docs" / "reproduce-inchworm")
"""

from __future__ import annotations

import json
from pathlib import Path
from types import SimpleNamespace
from typing import Any

from analysis.patterns import find_patterns
from experiment.run_analysis import RunAnalysis
from experiment.runs import RunRecord, read_run

REPO = Path(__file__).resolve().parents[2]


def stored_analyses(report_dir: Path) -> list[RunAnalysis]:
    """Every run of the report in `report_dir` as an analysis the figure functions take."""
    report = json.loads((report_dir / "report.json").read_text())
    return [
        _analysis(read_run(report_dir / f"run-seed{entry['seed']}"), entry)
        for entry in report["runs"]
    ]


def stored_controls(report_dir: Path) -> list[RunRecord]:
    """The learning-off control runs of the report in `report_dir`."""
    report = json.loads((report_dir / "report.json").read_text())
    return [read_run(report_dir / f"run-seed{entry['seed']}-control") for entry in report["runs"]]


def _analysis(run: RunRecord, entry: dict[str, Any]) -> RunAnalysis:
    rows = {tuple(row["key"]): row for row in entry["pattern_table"]}
    patterns = tuple(
        _pattern_result(pattern, rows[pattern.key])
        for pattern in find_patterns(run.motors)
        if pattern.key in rows
    )
    assert len(patterns) == len(rows), "the stored run's patterns are found again"
    return RunAnalysis(run=run, patterns=patterns, surrogate_patterns=entry["surrogates"])  # type: ignore[arg-type]


def _pattern_result(pattern: Any, row: dict[str, Any]) -> SimpleNamespace:
    """What the figures read of a `PatternResult`, from the report's row."""
    return SimpleNamespace(
        pattern=pattern,
        distance_per_cycle_m=1e-3 * row["distance_per_cycle_mm"],
        distance_sd_m=1e-3 * row["distance_per_cycle_sd_mm"],
        heading_deg=row["heading_deg"],
        travels=row["travels"],
        information=SimpleNamespace(mi_bits=row["mi_bits"], null_sd_bits=row["mi_null_sd_bits"]),
    )
