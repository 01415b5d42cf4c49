"""Rest size of every voxel at a given time: the control's cell ramps and waves plus VoxCAD's
thermal actuation (see `sim.control`)."""

from __future__ import annotations

import math

from sim.kernels import kernel


@kernel
def update_rest_scale(model, control, elapsed_s, time_s, cell_scale, rest_scale):
    """Write each voxel's rest scale (size / a) into `rest_scale`; `cell_scale` is scratch (c,)."""
    ramp = 1.0
    if control.ramp_duration_s > 0.0:
        ramp = min(1.0, elapsed_s / control.ramp_duration_s)
    omega = 2.0 * math.pi * control.wave_frequency_hz
    for cell in range(cell_scale.shape[0]):
        start = control.cell_scale_start[cell]
        scale = start + (control.cell_scale_target[cell] - start) * ramp
        if control.cell_wave_amplitude[cell] != 0.0:
            scale += control.cell_wave_amplitude[cell] * math.sin(
                omega * time_s - control.cell_wave_phase_rad[cell]
            )
        cell_scale[cell] = scale
    thermal = control.temperature_period_s > 0.0 and control.temperature_amplitude_c != 0.0
    own = control.temperature_from_model and time_s >= model.temperature_start_s
    for voxel in range(rest_scale.shape[0]):
        cell = model.voxel_cell[voxel]
        scale = cell_scale[cell] if cell >= 0 else 1.0
        if thermal and model.voxel_cte[voxel] != 0.0:
            phase = time_s / control.temperature_period_s + model.voxel_phase_offset[voxel]
            temperature = control.temperature_amplitude_c * math.sin(2.0 * math.pi * phase)
            scale *= 1.0 + model.voxel_cte[voxel] * temperature
        elif own and model.voxel_cte[voxel] != 0.0:
            scale *= 1.0 + model.voxel_cte[voxel] * voxel_temperature(model, voxel, time_s)
        rest_scale[voxel] = scale


@kernel
def voxel_temperature(model, voxel, time_s):
    """The model's temperature of one voxel above the base at `time_s` (°C)."""
    temperature = model.voxel_temperature_offset_c[voxel]
    period = model.voxel_temperature_period_s[voxel]
    if period > 0.0:
        phase = time_s / period + model.voxel_phase_offset[voxel]
        temperature += model.voxel_temperature_amplitude_c[voxel] * math.sin(2.0 * math.pi * phase)
    return temperature
