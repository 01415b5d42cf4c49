"""The time-varying input of one control interval: the rest size of each actuated cell.

During an interval of `advance`, cell c's rest scale (voxel rest size / a) is

    start_c + (target_c − start_c) · min(1, (t − t₀) / ramp) + wave_c · sin(2π f t − phase_c)

and every voxel's rest scale is additionally multiplied by 1 + CTE·T(t) with VoxCAD's thermal
actuation: either one wave given here, T(t) = amplitude · sin(2π (t / period + voxel phase
offset)), or (`temperature_from_model`) the robot's own, each voxel's T(t) − base = offset +
amplitude · sin(2π (t / period + phase offset)) from the model's start time on, as its VoxCAD
file states it (`sim.voxcad.thermal_control`). The ramp turns a step change of the motors into a
smooth one, so the structure is not hit by an impulse.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Control(NamedTuple):
    """Actuation of one interval. c cells.

    Attributes:
        cell_scale_start (c,): rest scale of each cell at the start of the interval.
        cell_scale_target (c,): rest scale reached after the ramp.
        ramp_duration_s: time to go from start to target (s); 0 = a step.
        cell_wave_amplitude (c,): amplitude of an added sinusoid (rest scale units).
        cell_wave_phase_rad (c,): its phase lag (rad).
        wave_frequency_hz: its frequency (Hz).
        temperature_amplitude_c: VoxCAD thermal amplitude (°C).
        temperature_period_s: VoxCAD thermal period (s); 0 = off.
        temperature_from_model: play the model's own per-voxel temperature waveform instead
            (`sim.model.VoxelModel.voxel_temperature_amplitude_c` …).
    """

    cell_scale_start: np.ndarray
    cell_scale_target: np.ndarray
    ramp_duration_s: float = 0.0
    cell_wave_amplitude: np.ndarray | None = None
    cell_wave_phase_rad: np.ndarray | None = None
    wave_frequency_hz: float = 0.0
    temperature_amplitude_c: float = 0.0
    temperature_period_s: float = 0.0
    temperature_from_model: bool = False


def hold(cell_count: int, scale: float = 1.0) -> Control:
    """Every cell held at one rest scale."""
    return step_to(np.full(cell_count, scale), np.full(cell_count, scale))


def step_to(start: np.ndarray, target: np.ndarray, ramp_duration_s: float = 0.0) -> Control:
    """Cells ramped from `start` to `target` rest scales over `ramp_duration_s`."""
    start = np.asarray(start, dtype=np.float64)
    zeros = np.zeros_like(start)
    return Control(start, np.asarray(target, dtype=np.float64), ramp_duration_s, zeros, zeros)


def travelling_wave(
    cell_count: int, amplitude: float, frequency_hz: float, phase_step_rad: float
) -> Control:
    """Cell g oscillates as 1 + amplitude·sin(2π f t − g·phase_step): a travelling wave."""
    ones = np.ones(cell_count)
    return Control(
        ones,
        ones,
        0.0,
        np.full(cell_count, float(amplitude)),
        np.arange(cell_count) * float(phase_step_rad),
        float(frequency_hz),
    )
