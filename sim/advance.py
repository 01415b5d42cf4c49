"""`advance(model, state, control, duration)`: all substeps of one control interval in one call.

Each substep reads top to bottom as its stages: actuation (rest sizes) → link forces →
self-collision contact forces (only for a model that enables it) → per-voxel loads with them,
floor contact, friction and integration → sensor samples. The interval runs in `@njit(nogil=True)`
kernel calls of at most `CHUNK_VOXEL_SUBSTEPS` voxel-substeps each (substeps × voxels), so there is
no Python per substep and the GIL is released while a chunk runs. Between chunks, `should_stop` is
asked whether to abandon the interval (`SimulationStopped`): a stop reaches the physics within one
chunk however long the interval is. Chunking changes no result: every chunk continues the
interval's substep count, time origin, sample rows and momentum, so the state and samples are
bit-identical to one call over the whole interval. A self-colliding model's chunk also ends
after a substep in which a link broke (`LINK_BROKEN`): the next goes on with the collision
scratch of the structure without it (sim.kernels.collision, "Fracture"). After the interval
the state is checked; a non-finite or exploding state raises `SimulationDiverged`.

`advance_with_poses` also takes read-only snapshots of the voxel poses at a frame rate: it ends
kernel chunks on the frame times and copies the state between chunks, so the frames are exact
states of the interval and (chunking changing no result) the physics is the same bit for bit.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import NamedTuple

import numpy as np

from sim.control import Control
from sim.errors import SimInputError, SimulationDiverged, SimulationStopped
from sim.kernels import kernel
from sim.kernels.actuation import update_rest_scale
from sim.kernels.collision import (
    CollisionScratch,
    collide,
    collision_scratch,
    keep_pair_capacity,
    release_collision_scratch,
)
from sim.kernels.links import (
    STRAIN_LIMIT,
    LinkTables,
    link_forces,
    link_forces_parallel,
    link_tables,
)
from sim.kernels.loads import apply_load_profiles
from sim.kernels.materials import material_stage, material_stage_parallel
from sim.kernels.quaternion import MAX_SERIES_ANGLE_RAD
from sim.kernels.sensors import record_sample, total_momentum
from sim.kernels.voxels import advance_voxels, advance_voxels_parallel
from sim.model import VoxelModel
from sim.state import VoxelState
from sim.threads import ThreadedKernel, uses_parallel_kernel

# Kernel status codes.
OK, STRAIN_EXCEEDED, SPIN_EXCEEDED = 0, 1, 2
LINK_BROKEN = 3
"""Not a failure: a link broke in the colliding kernel's last substep (the substeps done are in
`CollisionScratch.break_substep`); the shell goes on with the collision scratch of the new
broken set (sim.kernels.collision, "Fracture")."""

# Position magnitude (in voxel sizes) beyond which a state counts as exploded.
POSITION_LIMIT_VOXELS = 1e6

CHUNK_VOXEL_SUBSTEPS = 1_000_000
"""The most voxel-substeps (substeps × voxels) one kernel call runs: about 0.1 s of one core
(≈ 110 ns per voxel-substep), so `should_stop` is asked at least that often."""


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


class PoseSnapshots(NamedTuple):
    """Voxel poses taken during one `advance_with_poses` call. f frames, n voxels.

    Attributes:
        time_s (f,): simulated time of each frame (s); the last is the interval's end.
        voxel_position_m (f, n, 3): voxel centres (m).
        voxel_orientation (f, n, 4): unit quaternions (w, x, y, z), voxel frame → world frame.
    """

    time_s: np.ndarray
    voxel_position_m: np.ndarray
    voxel_orientation: np.ndarray


class _Buffers(NamedTuple):
    links: LinkTables  # see sim.kernels.links
    cell_scale: np.ndarray  # (c,)
    flat_angular_momentum: np.ndarray  # (3n,) view of the state's (n, 3)
    flat_orientation: np.ndarray  # (4n,) view of the state's (n, 4)
    voxel_strain: np.ndarray  # (n, 3) scratch of the material stage (sim.kernels.materials)
    collision: CollisionScratch  # lent by sim.kernels.collision (empty unless the model collides)


def _interval_kernel(link_stage, material_stage, voxel_stage, colliding):
    """The kernel of one interval, built on serial or parallel stage functions, with the
    self-collision pass if `colliding` (a constant of the kernel: numba prunes the other branch)
    (compiled lazily: a serial run never pays for compiling the parallel variant, a robot
    without self-collision runs a kernel without a trace of it). The colliding kernel returns
    `LINK_BROKEN` after a substep in which a link broke."""

    def substeps(model, state, control, buffers, origin, first, count, every, samples, momentum):
        """Substeps `first` .. `first + count - 1` of the interval that began at `origin` (s);
        `momentum` (3,) is the total momentum at the last sample (or the interval's start), read
        and updated so that the next chunk goes on from it."""
        dt = model.dt_s
        rows = samples[0].shape[0]
        row = min(first // every, rows) if every > 0 else 0
        contact = buffers.collision
        pairs = contact.pairs  # the collision pass may grow its pair list
        for step in range(first, first + count):
            now = origin + step * dt
            if model.loads_time_varying:
                apply_load_profiles(model, now)
            update_rest_scale(
                model, control, now - origin, now, buffers.cell_scale, state.voxel_rest_scale
            )
            exploded = link_stage(model, state, buffers.links)
            broke = 0
            if model.material_stage_enabled:
                exploded_broken, broke = material_stage(
                    model, state, buffers.links, buffers.voxel_strain
                )
                exploded -= exploded_broken
            if exploded:
                state.time_s[0] = now
                return STRAIN_EXCEEDED
            loads = buffers.links.loads
            spin, turn = buffers.flat_angular_momentum, buffers.flat_orientation
            if colliding:  # the contact forces go into the voxels' force sums (and friction)
                pairs = collide(model, state, contact, pairs)
                too_fast = voxel_stage(model, state, loads, spin, turn, dt, contact.contact_force)
            else:
                too_fast = voxel_stage(model, state, loads, spin, turn, dt)
            if too_fast:
                state.time_s[0] = now + dt  # the state was integrated over this step
                return SPIN_EXCEEDED
            state.time_s[0] = origin + (step + 1) * dt
            if every > 0 and (step + 1) % every == 0 and row < rows:
                px, py, pz = record_sample(model, state, row, momentum, every * dt, samples)
                momentum[0], momentum[1], momentum[2] = px, py, pz
                row += 1
            if colliding and broke:  # the next substep needs the structure without the link
                contact.break_substep[0] = step + 1
                return LINK_BROKEN
        return OK

    return kernel(substeps)


_SERIAL = (link_forces, material_stage, advance_voxels)
_PARALLEL = (link_forces_parallel, material_stage_parallel, advance_voxels_parallel)
_substeps_serial = _interval_kernel(*_SERIAL, False)
_substeps_parallel = _interval_kernel(*_PARALLEL, False)
# Self-collision (a model with `self_collision_enabled`): the same stages plus the contact pass.
_substeps_colliding = _interval_kernel(*_SERIAL, True)
_substeps_colliding_parallel = _interval_kernel(*_PARALLEL, True)


def flat_view(array: np.ndarray) -> np.ndarray:
    """A 1-D view of a C-contiguous state array (the kernels write through it)."""
    flat = array.reshape(-1)
    if not np.shares_memory(flat, array):
        raise SimInputError("state arrays must be C-contiguous")
    return flat


def interval_buffers(
    model: VoxelModel, state: VoxelState, links: LinkTables | None = None
) -> _Buffers:
    """The interval kernel's scratch for `model` and `state` (new link tables unless given:
    `sim.batch` keeps each body's; the collision scratch is lent: give it back with
    `sim.kernels.collision.release_collision_scratch` for the model's next call to go on
    from)."""
    return _Buffers(
        link_tables(model) if links is None else links,
        np.zeros(model.cell_count),
        flat_view(state.voxel_angular_momentum),
        flat_view(state.voxel_orientation),
        np.zeros((model.voxel_count, 3)),
        collision_scratch(model, state.link_broken),
    )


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
        bool(control.temperature_from_model),
    )


def substep_count(model: VoxelModel, duration_s: float) -> int:
    """Number of time steps that cover `duration_s` (rounded to the nearest, at least 1)."""
    return max(1, round(duration_s / model.dt_s))


def chunk_substeps(model: VoxelModel) -> int:
    """Substeps per kernel call: `CHUNK_VOXEL_SUBSTEPS` shared out over the voxels (at least 1)."""
    return max(1, CHUNK_VOXEL_SUBSTEPS // model.voxel_count)


def advance(
    model: VoxelModel,
    state: VoxelState,
    control: Control,
    duration_s: float,
    sample_interval_s: float | None = None,
    parallel: bool = False,
    should_stop: Callable[[], bool] | None = None,
    chunk: int | None = None,
) -> Samples:
    """Advance `state` in place by `duration_s` of simulated time under `control`.

    Args:
        model: the robot.
        state: updated in place.
        control: the cells' rest sizes over this interval.
        duration_s: simulated time to advance (s); rounded to whole time steps.
        sample_interval_s: take a sensor sample every this many seconds (rounded to whole time
            steps); None for no samples.
        parallel: run links and voxels on numba threads where that is faster, by the policy of
            `sim.threads` (serial below `SERIAL_BELOW_VOXELS` voxels; above, one thread or all,
            whichever is faster now). Deterministic: the thread count changes no bit.
        should_stop: asked before each chunk of substeps; when it answers True the interval is
            abandoned (`SimulationStopped`).
        chunk: substeps per kernel call (default `chunk_substeps(model)`); any value gives the
            same result.

    Returns:
        The sensor samples of the interval.

    Raises:
        SimInputError: `duration_s`, `sample_interval_s` or `chunk` is not a positive number,
            or `control` does not give one finite rest scale > 0 per cell.
        SimulationDiverged: the state became non-finite or exploded; the state is left as it was
            at detection, for inspection.
        SimulationStopped: `should_stop` answered True; the state is left part-way through the
            interval (reset the body, or drop it).
    """
    samples, _ = _advance(
        model, state, control, duration_s, sample_interval_s, None, parallel, should_stop, chunk
    )
    return samples


def advance_with_poses(
    model: VoxelModel,
    state: VoxelState,
    control: Control,
    duration_s: float,
    frame_interval_s: float,
    sample_interval_s: float | None = None,
    parallel: bool = False,
    should_stop: Callable[[], bool] | None = None,
    chunk: int | None = None,
) -> tuple[Samples, PoseSnapshots]:
    """`advance`, with snapshots of every voxel's pose at most `frame_interval_s` apart (rounded
    to whole time steps, `frame_substeps`), the last at the interval's end.

    The state, the samples and every later result are bit-identical to `advance`'s (the
    snapshots only read the state between kernel chunks). Raises what `advance` raises, and
    `SimInputError` for a `frame_interval_s` that is not a positive number.
    """
    if not (math.isfinite(frame_interval_s) and frame_interval_s > 0):
        raise SimInputError(f"frame_interval_s must be > 0, got {frame_interval_s!r}")
    samples, poses = _advance(
        model,
        state,
        control,
        duration_s,
        sample_interval_s,
        frame_interval_s,
        parallel,
        should_stop,
        chunk,
    )
    if poses is None:  # unreachable: a frame interval was given
        raise RuntimeError("no pose snapshots were taken")
    return samples, poses


def frame_substeps(model: VoxelModel, substeps: int, frame_interval_s: float) -> np.ndarray:
    """The substep counts (from the interval's start) after which a frame is taken: as few
    frames as keep them at most `frame_interval_s` apart (rounded to whole time steps), spread
    evenly to the nearest substep, the last at the interval's end."""
    every = max(1, round(frame_interval_s / model.dt_s))
    frames = -(-substeps // every)  # ceil
    return np.arange(1, frames + 1, dtype=np.int64) * substeps // frames


def _advance(
    model: VoxelModel,
    state: VoxelState,
    control: Control,
    duration_s: float,
    sample_interval_s: float | None,
    frame_interval_s: float | None,
    parallel: bool,
    should_stop: Callable[[], bool] | None,
    chunk: int | None,
) -> tuple[Samples, PoseSnapshots | None]:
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
    per_call = chunk_substeps(model) if chunk is None else chunk
    if not (isinstance(per_call, int) and per_call >= 1):
        raise SimInputError(f"chunk must be a whole number of substeps >= 1, got {chunk!r}")
    threaded = uses_parallel_kernel(model.voxel_count, parallel)
    if model.self_collision_enabled:
        serial_kernel, parallel_kernel = _substeps_colliding, _substeps_colliding_parallel
    else:
        serial_kernel, parallel_kernel = _substeps_serial, _substeps_parallel
    kernel = (
        ThreadedKernel(parallel_kernel, model.voxel_count, model.link_count)
        if threaded
        else serial_kernel
    )
    if model.loads_time_varying:  # the profiled loads are written into copies (sim.loads)
        model = model._replace(
            voxel_external_force=model.voxel_external_force.copy(),
            voxel_external_moment=model.voxel_external_moment.copy(),
        )
    typed_control = kernel_control(control, cells)
    origin = float(state.time_s[0])
    momentum = np.array(total_momentum(model, state), dtype=np.float64)
    # Without frames, one boundary at the end: the chunks are those of a plain interval.
    boundaries = (
        np.array([substeps])
        if frame_interval_s is None
        else frame_substeps(model, substeps, frame_interval_s)
    )
    snapshots = _snapshot_buffers(model, len(boundaries)) if frame_interval_s is not None else None
    buffers = interval_buffers(model, state)
    diverged = False
    try:  # the collision scratch is lent from here on
        status = OK
        done = 0
        taken = 0
        while done < substeps and status == OK:
            if should_stop is not None and should_stop():
                raise SimulationStopped(state.time, done, substeps)
            count = min(per_call, substeps - done, int(boundaries[taken]) - done)
            if threaded:  # the policy may shorten the chunk (chunking changes no result)
                count = kernel.plan(count)
            status = kernel(
                model,
                state,
                typed_control,
                buffers,
                origin,
                done,
                count,
                every,
                tuple(samples),
                momentum,
            )
            done += count
            if model.self_collision_enabled:
                collision, resume = collision_after_chunk(model, state, buffers.collision, status)
                buffers = buffers._replace(collision=collision)
                if status == LINK_BROKEN:  # a chunk boundary after the break
                    done, status = resume, OK
            if done == boundaries[taken]:
                if snapshots is not None:
                    _snapshot(state, snapshots, taken)
                taken += 1
        check_state(model, state, status)
    except SimulationDiverged:
        diverged = True  # the list may have been built at non-finite positions
        raise
    finally:  # for the model's next call, however this one ended (stopped, diverged)
        release_collision_scratch(model, buffers.collision, list_stale=diverged)
    return samples, snapshots


def collision_after_chunk(
    model: VoxelModel, state: VoxelState, lent: CollisionScratch, status: int
) -> tuple[CollisionScratch, int]:
    """The collision scratch a self-colliding model's next chunk goes on with, and, after a
    break (`status` `LINK_BROKEN`), the substep it goes on from (else -1): the scratch keeps the
    pair capacity it grew to; after a break it is given back for the one of the state's new
    broken set (`sim.batch` goes on the same way, body by body)."""
    kept = keep_pair_capacity(lent)
    if status != LINK_BROKEN:
        return kept, -1
    resume = int(kept.break_substep[0])
    release_collision_scratch(model, kept)
    return collision_scratch(model, state.link_broken), resume


def _snapshot_buffers(model: VoxelModel, frames: int) -> PoseSnapshots:
    n = model.voxel_count
    return PoseSnapshots(np.zeros(frames), np.zeros((frames, n, 3)), np.zeros((frames, n, 4)))


def _snapshot(state: VoxelState, snapshots: PoseSnapshots, frame: int) -> None:
    """Copy the state's poses into frame `frame` (reads the state only)."""
    snapshots.time_s[frame] = state.time_s[0]
    snapshots.voxel_position_m[frame] = state.voxel_position
    snapshots.voxel_orientation[frame] = state.voxel_orientation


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
