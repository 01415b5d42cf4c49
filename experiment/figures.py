"""The report's figures as small PNGs (matplotlib, Agg backend: no display needed).

* `plot_tipi`: TiPI estimate and the COM's horizontal distance from its start over the steps of
  each run.
* `plot_patterns`: one run's motor commands with its pattern occurrences, and each pattern's
  cycle (motor prototype).
* `plot_mi_vs_distance`: replay MI against replay travel per cycle (the magnitude of the mean
  horizontal displacement), error bars = s.d.
* `plot_pattern_counts`: patterns found per run beside the surrogate counts.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np

from experiment.run_analysis import RunAnalysis
from experiment.runs import RunRecord

DPI = 80
"""Resolution of every figure; with the sizes below each PNG stays well under 200 KB."""


def _save(figure: plt.Figure, path: Path) -> Path:
    figure.tight_layout()
    figure.savefig(path, dpi=DPI)
    plt.close(figure)
    return path


def _label(analysis: RunAnalysis) -> str:
    return f"seed {analysis.run.params.get('seed')}"


def plot_tipi(analyses: list[RunAnalysis], path: Path) -> Path:
    """TiPI (nats) and the COM's horizontal distance from its start (mm) against the step, one
    line per run (a robot that walks sideways moves too)."""
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7, 5), sharex=True)
    for analysis in analyses:
        run = analysis.run
        top.plot(run.step, run.tipi, label=_label(analysis), linewidth=1)
        moved = run.displacement_m()[:, :2]
        bottom.plot(run.step, 1e3 * np.hypot(moved[:, 0], moved[:, 1]), linewidth=1)
    top.set_ylabel("TiPI estimate (nats)")
    top.legend(fontsize=7, ncol=3)
    bottom.set_ylabel("COM horizontal distance\nfrom the start (mm)")
    bottom.set_xlabel("control step")
    return _save(figure, path)


def plot_tipi_against_controls(
    analyses: list[RunAnalysis], controls: list[RunRecord], path: Path
) -> Path:
    """Each seed's online TiPI (nats) learning (colour) and in its learning-off control (grey,
    dashed) against the step: what learning adds to the estimate."""
    figure, axes = plt.subplots(figsize=(7, 3.5))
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
    axes.set_xlabel("control step")
    axes.set_ylabel("TiPI estimate (nats)")
    axes.set_title("online TiPI, every seed: learning vs its control", fontsize=9)
    axes.legend(fontsize=8)
    return _save(figure, path)


def plot_patterns(analysis: RunAnalysis, path: Path) -> Path:
    """Motor commands over the run with the pattern occurrences shaded, and each cycle."""
    run, results = analysis.run, analysis.patterns
    columns = max(len(results), 1)
    figure = plt.figure(figsize=(7, 4.5))
    grid = figure.add_gridspec(2, columns, height_ratios=[1.2, 1])
    raster = figure.add_subplot(grid[0, :])
    raster.imshow(
        run.motors.T, aspect="auto", cmap="coolwarm", vmin=-1, vmax=1, interpolation="nearest"
    )
    colours = [f"C{index}" for index in range(10)]  # the tab10 cycle
    for index, result in enumerate(results):
        for occurrence in result.pattern.occurrences:
            raster.axvspan(
                occurrence.start_step - 0.5,
                occurrence.end_step - 0.5,
                ymin=0.0,
                ymax=0.08,
                color=colours[index % 10],
            )
    raster.set_yticks(range(run.motors.shape[1]))
    raster.set_yticklabels(run.params.get("motor_channels", range(run.motors.shape[1])))
    raster.set_xlabel("control step")
    raster.set_title(f"{_label(analysis)}: motor commands (red = inflate), patterns below")
    for index, result in enumerate(results):
        panel = figure.add_subplot(grid[1, index])
        panel.imshow(
            result.pattern.motor_prototype.T, aspect="auto", cmap="coolwarm", vmin=-1, vmax=1
        )
        panel.set_title(
            f"P{index + 1}: {result.pattern.period} steps\n"
            f"{1e3 * result.distance_per_cycle_m:.2f} mm/cycle"
            f" at {result.heading_deg:+.0f}°",
            fontsize=7,
            color=colours[index % 10],
        )
        panel.set_xticks([])
        panel.set_yticks([])
    if not results:
        figure.add_subplot(grid[1, 0]).text(0.5, 0.5, "no patterns", ha="center")
    return _save(figure, path)


def plot_mi_vs_distance(analyses: list[RunAnalysis], path: Path) -> Path:
    """Replay MI (bits) against replay distance per cycle (mm: magnitude of the mean horizontal
    displacement ± s.d. of the replays along it), by run."""
    figure, axes = plt.subplots(figsize=(6, 4.5))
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
    axes.set_xlabel("travel per cycle by replay (mm, any direction; mean ± s.d. over replays)")
    axes.set_ylabel("sensor-motor MI of the replays (bits; bar: null s.d.)")
    if any(analysis.patterns for analysis in analyses):
        axes.legend(fontsize=7)
    return _save(figure, path)


def plot_pattern_counts(analyses: list[RunAnalysis], path: Path) -> Path:
    """Patterns found per run beside shuffled and Markov surrogates (mean ± s.d.)."""
    figure, axes = plt.subplots(figsize=(6, 3.5))
    position = np.arange(len(analyses))
    width = 0.27
    observed = [a.surrogate_patterns.get("observed_patterns", 0) for a in analyses]
    axes.bar(position - width, observed, width, label="TiPI run")
    for offset, kind in ((0.0, "shuffled"), (width, "markov")):
        means = [a.surrogate_patterns.get(f"{kind}_patterns_mean", 0.0) for a in analyses]
        sds = [a.surrogate_patterns.get(f"{kind}_patterns_sd", 0.0) for a in analyses]
        axes.bar(position + offset, means, width, yerr=sds, capsize=3, label=f"{kind} surrogates")
    axes.set_xticks(position)
    axes.set_xticklabels([_label(a) for a in analyses])
    axes.set_ylabel("patterns (distinct cycles)")
    axes.legend(fontsize=7)
    return _save(figure, path)
