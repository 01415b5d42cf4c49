"""A sweep's summary: report.md and one figure per axis (pattern count, travel, MI vs the axis).

    write_sweep_report(spec, rows, progress, Path("sweep-smoke"))

For each axis other than the seed, the cells that are done are grouped by the axis's value;
each group's mean and s.d. (over its cells: seeds and the other axes' values) of the number of
patterns, the net travel and the mean replay MI of the patterns go into a table and a figure
(`axis_<name>.png`: every cell a dot, the group means joined, ±1 s.d. bars), beside the same for
the learning-off controls where the sweep has them.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from experiment.figures import DPI, RC, vector_path
from experiment.sweep_spec import SweepSpec

REPORT_FILE = "report.md"

MEASURES: tuple[tuple[str, str, str | None], ...] = (
    ("patterns", "patterns", "control_patterns"),
    ("net_travel_mm", "net travel (mm)", "control_net_travel_mm"),
    ("mi_bits_mean", "mean replay MI of the patterns (bits)", None),
)
"""(column, label, its control's column) of what the report shows against each axis."""


def write_sweep_report(
    spec: SweepSpec, rows: list[dict[str, Any]], progress: Any, out_dir: Path
) -> Path:
    """Write report.md and the axis figures into `out_dir`; return the report's path."""
    done = [row for row in rows if row.get("status") == "done"]
    axes = [axis for axis in spec.axes if axis != "seed"]
    lines = [
        f"# Sweep {spec.name}: {len(rows)} of {progress.total} cells",
        "",
        f"{progress.done} done, {progress.diverged} diverged, {progress.failed} failed "
        f"({progress.skipped} from an earlier run). Axes: {', '.join(spec.axes) or 'none'}; "
        f"learning-off controls: {'yes' if spec.controls else 'no'}. Code "
        f"{rows[0]['code_version'] if rows else '–'}.",
        "",
    ]
    for axis in axes:
        groups = _groups(done, axis)
        lines += _axis_table(axis, groups)
        if groups:
            name = f"axis_{axis}.png"
            _axis_figure(axis, groups, out_dir / name)
            lines += [f"![{axis}]({name})", ""]
    lines += _cell_table(rows, spec.axes)
    path = out_dir / REPORT_FILE
    path.write_text("\n".join(lines) + "\n")
    return path


def _label(row: dict[str, Any], axis: str) -> Any:
    return row["robot_label"] if axis == "robot" else row.get(axis)


def _groups(rows: list[dict[str, Any]], axis: str) -> dict[Any, list[dict[str, Any]]]:
    groups: dict[Any, list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault(_label(row, axis), []).append(row)
    try:
        return dict(sorted(groups.items()))
    except TypeError:  # values of mixed kinds: keep the spec's order
        return groups


def _values(rows: list[dict[str, Any]], column: str | None) -> list[float]:
    if column is None:
        return []
    values = [row.get(column) for row in rows]
    return [float(v) for v in values if isinstance(v, int | float) and math.isfinite(v)]


def _mean_sd(values: list[float]) -> tuple[float, float]:
    if not values:
        return math.nan, math.nan
    mean = sum(values) / len(values)
    if len(values) < 2:
        return mean, 0.0
    return mean, math.sqrt(sum((v - mean) ** 2 for v in values) / (len(values) - 1))


def _shown(values: list[float]) -> str:
    mean, sd = _mean_sd(values)
    return "–" if math.isnan(mean) else f"{mean:.2f} ± {sd:.2f}"


def _axis_table(axis: str, groups: dict[Any, list[dict[str, Any]]]) -> list[str]:
    rows = [
        f"## Against {axis} (cells done; mean ± s.d. over cells; control in parentheses)",
        "",
        f"| {axis} | cells | " + " | ".join(label for _, label, _ in MEASURES) + " |",
        "|" + " --- |" * (2 + len(MEASURES)),
    ]
    for value, members in groups.items():
        cells = []
        for column, _, control in MEASURES:
            shown = _shown(_values(members, column))
            if control is not None and _values(members, control):
                shown += f" ({_shown(_values(members, control))})"
            cells.append(shown)
        rows.append(f"| {value} | {len(members)} | " + " | ".join(cells) + " |")
    return [*rows, ""]


def _axis_figure(axis: str, groups: dict[Any, list[dict[str, Any]]], path: Path) -> None:
    """Each measure against the axis, learning and control, as the report's other figures
    (`experiment.figures`: its style, a 200 dpi PNG and a PDF beside it)."""
    numeric = all(isinstance(v, int | float) and not isinstance(v, bool) for v in groups)
    positions = list(groups) if numeric else list(range(len(groups)))
    with plt.rc_context(RC):
        figure, panels = plt.subplots(
            1, len(MEASURES), figsize=(4.6 * len(MEASURES), 4.6), layout="constrained"
        )
        for panel, (column, label, control) in zip(panels, MEASURES, strict=True):
            _draw_measure(panel, positions, groups, column, control)
            panel.set_xlabel(axis)
            panel.set_ylabel(label)
            if not numeric:
                ticks = [_tick_label(value) for value in groups]
                panel.set_xticks(positions, ticks, rotation=90, fontsize=7)
            if panel.get_legend_handles_labels()[0]:
                panel.legend(fontsize=7)
        figure.savefig(path, dpi=DPI, metadata={"Software": None})
        figure.savefig(vector_path(path), metadata={"CreationDate": None, "Creator": None})
    plt.close(figure)


def _draw_measure(
    panel: Any,
    positions: list[Any],
    groups: dict[Any, list[dict[str, Any]]],
    column: str,
    control: str | None,
) -> None:
    for kind, key, colour in (("learning", column, "C0"), ("control", control, "C1")):
        means, sds, xs = [], [], []
        for x, members in zip(positions, groups.values(), strict=True):
            values = _values(members, key)
            if not values:
                continue
            panel.scatter([x] * len(values), values, s=12, color=colour, alpha=0.5)
            mean, sd = _mean_sd(values)
            xs.append(x)
            means.append(mean)
            sds.append(sd)
        if xs:
            panel.errorbar(xs, means, yerr=sds, color=colour, capsize=3, label=kind)


def _tick_label(value: Any) -> str:
    """A robot label such as "inchworm(cell_count=2, length_voxels=8)" on lines of its own."""
    return str(value).replace("(", "\n").replace(", ", "\n").removesuffix(")")


def _cell_table(rows: list[dict[str, Any]], axes: list[str]) -> list[str]:
    lines = [
        "## Cells",
        "",
        "| cell | " + " | ".join(axes) + " | status | patterns (control) | travelling | "
        "net travel mm (control) | mean MI bits | wall s | report |",
        "|" + " --- |" * (len(axes) + 8),
    ]
    for row in rows:
        values = json.loads(row.get("axes_json") or "{}")
        reason = f": {row['reason']}" if row.get("reason") else ""
        report = f"[report](cells/{row['key']}/report.md)" if row.get("status") == "done" else "–"
        lines.append(
            f"| {row['key']} | "
            + " | ".join(str(values.get(axis, _label(row, axis))) for axis in axes)
            + f" | {row['status']}{reason} | {_number(row.get('patterns'))} "
            f"({_number(row.get('control_patterns'))}) | "
            f"{_number(row.get('travelling_patterns'))} | {_number(row.get('net_travel_mm'))} "
            f"({_number(row.get('control_net_travel_mm'))}) | "
            f"{_number(row.get('mi_bits_mean'))} | {_number(row.get('wall_time_s'), 1)} | "
            f"{report} |"
        )
    return lines


def _number(value: Any, digits: int = 2) -> str:
    if isinstance(value, bool) or value is None:
        return "–" if value is None else str(value)
    if isinstance(value, float):
        return f"{value:.{digits}f}" if math.isfinite(value) else "–"
    return str(value)
