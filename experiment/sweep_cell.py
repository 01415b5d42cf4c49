"""One cell of a sweep, as a worker runs it: `voxplore reproduce` on the cell's one seed.

    outcome = execute_cell(cell)   # on a worker: a Ray task or a pool process
    outcome.row                    # its row of the sweep's table
    outcome.files                  # its run folders, report and figures: {relative path: bytes}

A cell runs exactly what `reproduce(settings, [seed], replay, out, workers=1, controls)` runs
(the same function: exploration, learning-off control, analysis, report), in a temporary
folder whose files it returns, so the worker needs no file system shared with the driver. Its
row holds the cell's identity, status (`done`, `diverged`: the physics diverged, `failed`: any
other error, with the reason), wall time, and the per-run fields of the report's `runs[0]`.
Nothing a cell raises escapes: a failure is a row.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import socket
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from experiment.reproduce import reproduce
from experiment.sweep_spec import Cell, code_version
from sim.errors import SimulationDiverged

CELL_LOG = "log.txt"
"""What the cell's pipeline wrote to stderr, kept beside its report."""

NESTED_SUFFIX = "_json"
"""Suffix of the table's columns that hold a nested per-run field as JSON text."""

NESTED_LISTS = ("pattern_table", "period_two_patterns")
"""Per-run fields that are lists of tables (stored as JSON text, like the dicts)."""

STATUSES = ("done", "diverged", "failed")
FINISHED = ("done", "diverged")
"""Statuses a re-run keeps (a failed cell, perhaps a lost machine, runs again)."""


@dataclass(frozen=True)
class CellOutcome:
    """What a worker hands back for one cell.

    Attributes:
        row: the cell's row of the table (plain JSON values).
        files: the cell's output files by path relative to its folder.
    """

    row: dict[str, Any]
    files: dict[str, bytes]


def execute_cell(cell: Cell) -> CellOutcome:
    """Run one cell (exploration, control, analysis, report) and return its row and files."""
    started_at = time.time()
    started = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix=f"voxplore-cell-{cell.key}-") as folder:
        out = Path(folder)
        log = out / CELL_LOG
        status, reason, report = "done", None, None
        try:
            here = code_version()
            if here != cell.code_version:  # a cluster machine on another commit
                raise RuntimeError(
                    f"this worker ({socket.gethostname()}) runs code {here}, the sweep "
                    f"{cell.code_version}: check out the driver's commit on every machine"
                )
            with log.open("w") as stream, contextlib.redirect_stderr(stream):
                report = reproduce(
                    cell.settings,
                    [cell.settings.seed],
                    cell.replay,
                    out,
                    workers=1,
                    controls=cell.controls,
                )
        except SimulationDiverged as error:
            status, reason = "diverged", str(error)
        except Exception as error:  # a cell's failure is recorded, never kills the sweep
            status, reason = "failed", f"{type(error).__name__}: {error}"
        wall_time_s = time.perf_counter() - started
        files = {
            path.relative_to(out).as_posix(): path.read_bytes()
            for path in sorted(out.rglob("*"))
            if path.is_file()
        }
    row = identity_row(cell) | {
        "status": status,
        "reason": reason,
        "wall_time_s": wall_time_s,
        "started_at": started_at,
        "worker_pid": os.getpid(),
        "worker_host": socket.gethostname(),
    }
    if report is not None:
        row |= run_fields(report["runs"][0])
    return CellOutcome(row, files)


def identity_row(cell: Cell) -> dict[str, Any]:
    """The columns that say which cell a row is: key, code version, robot, settings."""
    return {
        "key": cell.key,
        "code_version": cell.code_version,
        "robot_label": cell.robot_label,
        "robot_hash": cell.robot_hash,
        "controls": cell.controls,
        "axes_json": json.dumps(cell.axes, sort_keys=True),
        **cell.settings.as_dict(),
    }


def failed_row(cell: Cell, reason: str, wall_time_s: float = math.nan) -> dict[str, Any]:
    """The row of a cell whose worker never handed one back (lost, killed past its retries)."""
    return identity_row(cell) | {"status": "failed", "reason": reason, "wall_time_s": wall_time_s}


SETTINGS_ECHOES = ("seed", "robot", "steps")
"""Per-run fields that repeat the cell's settings (the row has them as settings)."""


def run_fields(run: dict[str, Any]) -> dict[str, Any]:
    """The per-run fields of a `reproduce` report (its `runs[0]`) as table columns: scalars
    and lists of scalars as they are, nested values as JSON text (`<name>_json`); derived:
    the mean replay MI over the run's patterns and the Spearman ρ of MI against distance."""
    fields: dict[str, Any] = {}
    for name, value in run.items():
        if name in SETTINGS_ECHOES:
            continue
        if isinstance(value, dict) or name in NESTED_LISTS:
            fields[name + NESTED_SUFFIX] = json.dumps(value, sort_keys=True)
        else:
            fields[name] = value
    mi = [p["mi_bits"] for p in run["pattern_table"] if _finite(p.get("mi_bits"))]
    fields["mi_bits_mean"] = sum(mi) / len(mi) if mi else None
    fields["spearman_rho"] = run["information_vs_travel"].get("spearman_rho")
    return fields


def _finite(value: Any) -> bool:
    return isinstance(value, int | float) and math.isfinite(value)
