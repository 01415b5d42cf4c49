"""`advance(model, state, control, duration)`: all substeps of one control interval in one call.

Each substep reads top to bottom as its stages: actuation (rest sizes) → link forces → per-voxel
loads, contact, friction and integration → sensor samples. The whole interval runs inside one
`@njit(nogil=True)` kernel, so there is no Python per substep and the GIL is released for the
interval. After the call the state is checked; a non-finite or exploding state raises
`SimulationDiverged`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from sim.control import Control
from sim.errors import SimInputError, SimulationDiverged
from sim.kernels import kernel
from sim.kernels.actuation import update_rest_scale
from sim.kernels.links import (
    STRAIN_LIMIT,
    LinkTables,
    link_forces,
    link_forces_parallel,
    link_tables,
)
from sim.kernels.quaternion import MAX_SERIES_ANGLE_RAD
from sim.kernels.sensors import record_sample, total_momentum
from sim.kernels.voxels import advance_voxels, advance_voxels_parallel
from sim.model import VoxelModel
from sim.state import VoxelState

# Kernel status codes.
OK, STRAIN_EXCEEDED, SPIN_EXCEEDED = 0, 1, 2

# Position magnitude (in voxel sizes) beyond which a state counts as exploded.
POSITION_LIMIT_VOXELS = 1e6


class Samples(NamedTuple):
    """Sensor samples taken during one `advance` call. s samples, c cells.

    Attributes:
        time_s (s,): simulated time of each sample.
        com_position_m (s, 3): centre of mass.
        acceleration_m_s2 (s, 3): accelerometer reading (specific force, gravity included, so
            +9.81 along the body's up axis at rest) in the sensor voxel's frame.
        cell_strain (s, c): geometric strain of each cell.
    """

    time_s: np.ndarray
    com_position_m: np.ndarray
    acceleration_m_s2: np.ndarray
    cell_strain: np.ndarray


class _Buffers(NamedTuple):
    links: LinkTables  # see sim.kernels.links
    cell_scale: np.ndarray  # (c,)
    flat_angular_momentum: np.ndarray  # (3n,) view of the state's (n, 3)
    flat_orientation: np.ndarray  # (4n,) view of the state's (n, 4)


def _interval_kernel(link_stage, voxel_stage):
    """The kernel of one interval, built on serial or parallel stage functions (compiled lazily:
    a serial run never pays for compiling the parallel variant)."""

    def substeps(model, state, control, buffers, count, every, samples):
        dt = model.dt_s
        start = state.time_s[0]
        momentum = total_momentum(model, state)
        row = 0
        for step in range(count):
            now = start + step * dt
            update_rest_scale(
                model, control, now - start, now, buffers.cell_scale, state.voxel_rest_scale
            )
            if link_stage(model, state, buffers.links):
                state.time_s[0] = now
                return STRAIN_EXCEEDED
            if voxel_stage(
                model,
                state,
                buffers.links.loads,
                buffers.flat_angular_momentum,
                buffers.flat_orientation,
                dt,
            ):
                state.time_s[0] = now + dt  # the state was integrated over this step
                return SPIN_EXCEEDED
            state.time_s[0] = start + (step + 1) * dt
            if every > 0 and (step + 1) % every == 0 and row < samples[0].shape[0]:
                momentum = record_sample(model, state, row, momentum, every * dt, samples)
                row += 1
        return OK

    return kernel(substeps)


_substeps_serial = _interval_kernel(link_forces, advance_voxels)
_substeps_parallel = _interval_kernel(link_forces_parallel, advance_voxels_parallel)


def flat_view(array: np.ndarray) -> np.ndarray:
    """A 1-D view of a C-contiguous state array (the kernels write through it)."""
    flat = array.reshape(-1)
    if not np.shares_memory(flat, array):
        raise SimInputError("state arrays must be C-contiguous")
    return flat


def kernel_control(control: Control, cell_count: int) -> Control:
    """The control with every optional array filled in and every field typed for the kernel."""
    zeros = np.zeros(cell_count)
    start = np.asarray(control.cell_scale_start, dtype=np.float64)
    target = np.asarray(control.cell_scale_target, dtype=np.float64)
    for name, values in (("cell_scale_start", start), ("cell_scale_target", target)):
        if values.shape != (cell_count,):
            raise SimInputError(f"control.{name} must have one value per cell ({cell_count})")
        if not np.all(np.isfinite(values)) or np.any(values <= 0):
            raise SimInputError(f"control.{name} must hold finite rest scales > 0, got {values}")
    wave = zeros if control.cell_wave_amplitude is None else control.cell_wave_amplitude
    phase = zeros if control.cell_wave_phase_rad is None else control.cell_wave_phase_rad
    return Control(
        start,
        target,
        float(control.ramp_duration_s),
        np.asarray(wave, dtype=np.float64).reshape(cell_count),
        np.asarray(phase, dtype=np.float64).reshape(cell_count),
        float(control.wave_frequency_hz),
        float(control.temperature_amplitude_c),
        float(control.temperature_period_s),
    )


def substep_count(model: VoxelModel, duration_s: float) -> int:
    """Number of time steps that cover `duration_s` (rounded to the nearest, at least 1)."""
    return max(1, round(duration_s / model.dt_s))


def advance(
    model: VoxelModel,
    state: VoxelState,
    control: Control,
    duration_s: float,
    sample_interval_s: float | None = None,
    parallel: bool = False,
) -> Samples:
    """Advance `state` in place by `duration_s` of simulated time under `control`.

    Args:
        model: the robot.
        state: updated in place.
        control: the cells' rest sizes over this interval.
        duration_s: simulated time to advance (s); rounded to whole time steps.
        sample_interval_s: take a sensor sample every this many seconds (rounded to whole time
            steps); None for no samples.
        parallel: run links and voxels on all numba threads (deterministic: each link and each
            voxel writes only its own row).

    Returns:
        The sensor samples of the interval.

    Raises:
        SimInputError: `duration_s` or `sample_interval_s` is not a positive number, or
            `control` does not give one finite rest scale > 0 per cell.
        SimulationDiverged: the state became non-finite or exploded; the state is left as it was
            at detection, for inspection.
    """
    if not (math.isfinite(duration_s) and duration_s > 0):
        raise SimInputError(f"duration_s must be a positive number of seconds, got {duration_s!r}")
    substeps = substep_count(model, duration_s)
    every = 0
    rows = 0
    if sample_interval_s is not None:
        if not (math.isfinite(sample_interval_s) and sample_interval_s > 0):
            raise SimInputError(f"sample_interval_s must be > 0, got {sample_interval_s!r}")
        every = max(1, round(sample_interval_s / model.dt_s))
        rows = substeps // every
    cells = model.cell_count
    samples = Samples(
        np.zeros(rows), np.zeros((rows, 3)), np.zeros((rows, 3)), np.zeros((rows, cells))
    )
    buffers = _Buffers(
        link_tables(model),
        np.zeros(cells),
        flat_view(state.voxel_angular_momentum),
        flat_view(state.voxel_orientation),
    )
    kernel = _substeps_parallel if parallel else _substeps_serial
    status = kernel(
        model, state, kernel_control(control, cells), buffers, substeps, every, tuple(samples)
    )
    check_state(model, state, status)
    return samples


def check_state(model: VoxelModel, state: VoxelState, status: int = OK) -> None:
    """Raise `SimulationDiverged` if the kernel reported trouble or the state is not sane."""
    hint = (
        f"The time step {model.dt_s:.3g} s may be too large for the stiffest material "
        "(lower dt_fraction, below 1), or a load or actuation too violent for the stiffness."
    )
    if status == STRAIN_EXCEEDED:
        raise SimulationDiverged(
            f"a link strain exceeded {STRAIN_LIMIT:g}, a link folded back on itself, or a "
            "value became non-finite",
            state.time,
            hint,
        )
    if status == SPIN_EXCEEDED:
        raise SimulationDiverged(
            f"a voxel turned more than {MAX_SERIES_ANGLE_RAD:g} rad in one time step, or its "
            "spin became non-finite",
            state.time,
            hint,
        )
    for name in (
        "voxel_position",
        "voxel_orientation",
        "voxel_linear_momentum",
        "voxel_angular_momentum",
    ):
        if not np.all(np.isfinite(getattr(state, name))):
            raise SimulationDiverged(f"{name} became non-finite", state.time, hint)
    span = np.max(np.abs(state.voxel_position)) / model.voxel_size_m
    if span > POSITION_LIMIT_VOXELS:
        raise SimulationDiverged(f"a voxel flew {span:.3g} voxel sizes away", state.time, hint)
