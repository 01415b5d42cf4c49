"""The report's figures, print-ready: each as a vector PDF and a 200 dpi PNG (matplotlib, Agg
backend: no display needed).

* `plot_tipi`: TiPI estimate and the COM's horizontal distance from its start over the steps of
  each run.
* `plot_tipi_against_controls`: each seed's TiPI, learning against its learning-off control.
* `plot_patterns`: one run's motor commands with its pattern occurrences, and each pattern's
  cycle (motor prototype), with the colour bar of the command.
* `plot_mi_vs_distance`: replay MI against replay travel per cycle (the magnitude of the mean
  horizontal displacement), error bars = s.d.
* `plot_pattern_counts`: patterns found per run beside the surrogate counts.

Every axis says its quantity and unit (a control step counts steps), every colour that encodes
a value has a colour bar, and no two texts of a figure overlap (tests/experiment/test_figures.py
draws each figure and checks). Each `plot_*` function takes the PNG's path and writes the PDF
beside it (`vector_path`); its `*_figure` function draws the figure without saving it.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from pathlib import Path
from typing import Any, ParamSpec

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.colors import Normalize
from matplotlib.typing import RcKeyType

from experiment.run_analysis import RunAnalysis
from experiment.runs import RunRecord

P = ParamSpec("P")

DPI = 200
"""Resolution of every PNG (print quality)."""

VECTOR_SUFFIX = ".pdf"
"""Each figure's vector version: its PNG's path with this suffix."""

FONT_SIZE = 9
"""Base font size (pt); legends and panel titles use `SMALL_FONT_SIZE`."""

SMALL_FONT_SIZE = 8

PROTOTYPES_PER_ROW = 4
"""Pattern cycles drawn side by side in `plot_patterns` before a new row begins."""

MOTOR_NORM = Normalize(vmin=-1.0, vmax=1.0)
"""Motor commands span [−1, 1]; one colour scale for the run and its cycles."""

MOTOR_COLOURS = "coolwarm"

MOTOR_LABEL = "motor command (1)"

STEP_LABEL = "control step (steps)"

RC: dict[RcKeyType, Any] = {
    "font.size": FONT_SIZE,
    "legend.fontsize": SMALL_FONT_SIZE,
    "pdf.fonttype": 42,  # TrueType in the PDF: text stays text (searchable, editable)
}


def vector_path(path: Path) -> Path:
    """The vector (PDF) version of the figure whose PNG is `path`."""
    return path.with_suffix(VECTOR_SUFFIX)


def _styled(draw: Callable[P, plt.Figure]) -> Callable[P, plt.Figure]:
    """Draw a figure with the report's style (`RC`), whatever the caller's is."""

    @functools.wraps(draw)
    def styled(*args: P.args, **kwargs: P.kwargs) -> plt.Figure:
        with plt.rc_context(RC):
            return draw(*args, **kwargs)

    return styled


def _figure(size_in: tuple[float, float]) -> plt.Figure:
    return plt.figure(figsize=size_in, layout="constrained")


def _save(figure: plt.Figure, path: Path) -> Path:
    """Write the PNG at `path` and the PDF beside it (fixed metadata, so a figure's files do
    not change from one run to the next); close the figure."""
    with plt.rc_context(RC):  # the PDF's font type is read as it is written
        figure.savefig(path, dpi=DPI, metadata={"Software": None})
        figure.savefig(vector_path(path), metadata={"CreationDate": None, "Creator": None})
    plt.close(figure)
    return path


def _label(analysis: RunAnalysis) -> str:
    return f"seed {analysis.run.params.get('seed')}"


def _motor_names(run: RunRecord) -> list[str]:
    return [str(channel[0]) for channel in run.motor_channels]


@_styled
def tipi_figure(analyses: list[RunAnalysis]) -> plt.Figure:
    """TiPI (nats) and the COM's horizontal distance from its start (mm) against the step, one
    line per run (a robot that walks sideways moves too)."""
    figure = _figure((7, 5))
    top, bottom = figure.subplots(2, 1, sharex=True)
    for analysis in analyses:
        run = analysis.run
        top.plot(run.step, run.tipi, label=_label(analysis), linewidth=1)
        moved = run.displacement_m()[:, :2]
        bottom.plot(run.step, 1e3 * np.hypot(moved[:, 0], moved[:, 1]), linewidth=1)
    top.set_ylabel("TiPI estimate (nats)")
    if analyses:
        figure.legend(loc="outside right upper")
    bottom.set_ylabel("COM horizontal distance\nfrom the start (mm)")
    bottom.set_xlabel(STEP_LABEL)
    return figure


@_styled
def tipi_controls_figure(analyses: list[RunAnalysis], controls: list[RunRecord]) -> plt.Figure:
    """Each seed's online TiPI (nats) learning (colour) and in its learning-off control (grey,
    dashed) against the step: what learning adds to the estimate."""
    figure = _figure((7, 3.5))
    axes = figure.subplots()
    for index, analysis in enumerate(analyses):
        run = analysis.run
        axes.plot(run.step, run.tipi, linewidth=1, label="learning" if index == 0 else None)
    for index, control in enumerate(controls):
        axes.plot(
            control.step,
            control.tipi,
            color="0.5",
            linestyle="--",
            linewidth=1,
            label="learning off (control)" if index == 0 else None,
        )
    axes.set_xlabel(STEP_LABEL)
    axes.set_ylabel("TiPI estimate (nats)")
    axes.set_title("online TiPI, every seed: learning vs its control")
    axes.legend()
    return figure


@_styled
def patterns_figure(analysis: RunAnalysis) -> plt.Figure:
    """Motor commands over the run with the pattern occurrences marked below them, each pattern's
    cycle (its motor prototype) under it, one colour bar for the command."""
    run, results = analysis.run, analysis.patterns
    columns = min(max(len(results), 1), PROTOTYPES_PER_ROW)
    rows = max(1, -(-len(results) // PROTOTYPES_PER_ROW))
    figure = _figure((7, 2.8 + 1.9 * rows))
    grid = figure.add_gridspec(1 + rows, columns, height_ratios=[1.5] + [1.0] * rows)
    raster = figure.add_subplot(grid[0, :])
    names = _motor_names(run)
    image = raster.imshow(
        run.motors.T,
        aspect="auto",
        cmap=MOTOR_COLOURS,
        norm=MOTOR_NORM,
        interpolation="nearest",
        extent=(0.5, run.n_steps + 0.5, len(names) - 0.5, -0.5),
    )
    colours = [f"C{index % 10}" for index in range(len(results))]  # the tab10 cycle
    for colour, result in zip(colours, results, strict=True):
        for occurrence in result.pattern.occurrences:  # steps are 1-based on the axis
            raster.axvspan(
                occurrence.start_step + 0.5,
                occurrence.end_step + 0.5,
                ymin=0.0,
                ymax=0.08,
                color=colour,
            )
    raster.set_yticks(range(len(names)), names)
    raster.set_ylabel("cell")
    raster.set_xlabel(STEP_LABEL)
    raster.set_title(
        f"{_label(analysis)}: motor commands (red inflates), pattern occurrences at the bottom"
    )
    figure.colorbar(image, ax=raster, label=MOTOR_LABEL, fraction=0.05, pad=0.02)
    for index, (colour, result) in enumerate(zip(colours, results, strict=True)):
        panel = figure.add_subplot(grid[1 + index // columns, index % columns])
        period = result.pattern.period
        panel.imshow(
            result.pattern.motor_prototype.T,
            aspect="auto",
            cmap=MOTOR_COLOURS,
            norm=MOTOR_NORM,
            interpolation="nearest",
            extent=(0.5, period + 0.5, len(names) - 0.5, -0.5),
        )
        panel.set_title(
            f"P{index + 1}: {period} steps\n"
            f"{1e3 * result.distance_per_cycle_m:.2f} mm/cycle, {result.heading_deg:+.0f}°",
            fontsize=SMALL_FONT_SIZE,
            color=colour,
        )
        panel.set_xticks(range(1, period + 1))
        panel.tick_params(labelsize=SMALL_FONT_SIZE)
        panel.set_xlabel("cycle step (steps)", fontsize=SMALL_FONT_SIZE)
        if index % columns == 0:
            panel.set_yticks(range(len(names)), names)
            panel.set_ylabel("cell", fontsize=SMALL_FONT_SIZE)
        else:
            panel.set_yticks(range(len(names)), [""] * len(names))
    if not results:
        empty = figure.add_subplot(grid[1, 0])
        empty.text(0.5, 0.5, "no patterns", ha="center", va="center")
        empty.set_axis_off()
    return figure


@_styled
def mi_vs_distance_figure(analyses: list[RunAnalysis]) -> plt.Figure:
    """Replay MI (bits) against replay distance per cycle (mm: magnitude of the mean horizontal
    displacement ± s.d. of the replays along it), by run."""
    figure = _figure((6.5, 4.5))
    axes = figure.subplots()
    for analysis in analyses:
        if not analysis.patterns:
            continue
        distance = np.array([1e3 * p.distance_per_cycle_m for p in analysis.patterns])
        spread = np.array([1e3 * p.distance_sd_m for p in analysis.patterns])
        mi = np.array([p.information.mi_bits for p in analysis.patterns])
        mi_sd = np.array([p.information.null_sd_bits for p in analysis.patterns])
        axes.errorbar(
            distance, mi, xerr=spread, yerr=mi_sd, fmt="o", capsize=3, label=_label(analysis)
        )
    axes.set_xlim(left=0.0)
    axes.set_xlabel("travel per cycle by replay (mm; any direction; mean ± s.d. over replays)")
    axes.set_ylabel("sensor-motor MI of the replays\n(bits; bar: s.d. of the null)")
    if any(analysis.patterns for analysis in analyses):
        figure.legend(loc="outside right upper")
    return figure


@_styled
def pattern_counts_figure(analyses: list[RunAnalysis]) -> plt.Figure:
    """Patterns found per run beside shuffled and Markov surrogates (mean ± s.d.)."""
    figure = _figure((6.5, 3.5))
    axes = figure.subplots()
    position = np.arange(len(analyses))
    width = 0.27
    observed = [a.surrogate_patterns.get("observed_patterns", 0) for a in analyses]
    axes.bar(position - width, observed, width, label="TiPI run")
    for offset, kind in ((0.0, "shuffled"), (width, "markov")):
        means = [a.surrogate_patterns.get(f"{kind}_patterns_mean", 0.0) for a in analyses]
        sds = [a.surrogate_patterns.get(f"{kind}_patterns_sd", 0.0) for a in analyses]
        axes.bar(position + offset, means, width, yerr=sds, capsize=3, label=f"{kind} surrogates")
    axes.set_xticks(position, [str(a.run.params.get("seed")) for a in analyses])
    axes.set_xlabel("run (seed)")
    axes.set_ylabel("patterns (distinct cycles)")
    figure.legend(loc="outside right upper")
    return figure


def plot_tipi(analyses: list[RunAnalysis], path: Path) -> Path:
    """`tipi_figure`, saved as the PNG `path` and its PDF; returns `path`."""
    return _save(tipi_figure(analyses), path)


def plot_tipi_against_controls(
    analyses: list[RunAnalysis], controls: list[RunRecord], path: Path
) -> Path:
    """`tipi_controls_figure`, saved as the PNG `path` and its PDF; returns `path`."""
    return _save(tipi_controls_figure(analyses, controls), path)


def plot_patterns(analysis: RunAnalysis, path: Path) -> Path:
    """`patterns_figure`, saved as the PNG `path` and its PDF; returns `path`."""
    return _save(patterns_figure(analysis), path)


def plot_mi_vs_distance(analyses: list[RunAnalysis], path: Path) -> Path:
    """`mi_vs_distance_figure`, saved as the PNG `path` and its PDF; returns `path`."""
    return _save(mi_vs_distance_figure(analyses), path)


def plot_pattern_counts(analyses: list[RunAnalysis], path: Path) -> Path:
    """`pattern_counts_figure`, saved as the PNG `path` and its PDF; returns `path`."""
    return _save(pattern_counts_figure(analyses), path)
