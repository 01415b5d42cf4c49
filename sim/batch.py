"""`advance_batch`: many independent robots advanced by one kernel call per chunk of substeps.

    batch = Batch([model] * 64)
    samples = batch.advance(states, controls, 2.0, sample_interval_s=0.01, parallel=True)

A batch is a batch axis, not one model of many bodies: the kernel loops over the bodies (on all
numba threads with `parallel=True`, one body per task) and runs, for each, the very interval
kernel that `sim.advance.advance` runs for it alone, on its own model, state, control, link
tables and sample buffers. So every body gets **the same bits as advancing it alone** with
`advance(parallel=False)`, with or without the batch's threads and whatever the other bodies
are (`advance(parallel=True)` agrees with its serial variant to rounding only). Every stage of
`advance`'s interval kernel is a stage of the batch's; bodies never interact (no contact
between bodies: each is alone in its own world); and the bodies may be at different times (a
vector environment resets some of them while others run on). A self-colliding body runs the
colliding interval kernel, contact pass and all, on its own collision scratch; when a link of it
breaks, its kernel returns after that substep (`sim.advance.LINK_BROKEN`) and the body goes on
from the next with the scratch of its new structure while the others go on as they were, as
`advance` does for it alone. A batch without self-colliding bodies runs kernels without the
contact pass.

Per call: a body needs its own `Control` (any cell targets, waves, ramps or thermal settings).
What the bodies must share is the time step `dt_s`, since the interval's substeps are counted
once for all of them (`SimInputError` otherwise).

With threads the unit of work is a whole body over a whole chunk of substeps: a chunk opens one
parallel region, not two per substep as `advance(parallel=True)` does, so small robots fill the
cores (and a busy core delays a chunk by at most its share of bodies).

Divergence: a body whose state diverges is frozen where it was detected (as `advance` leaves a
lone body) and takes no more substeps; the others finish the interval. The call then raises
`BatchDiverged` (a `SimulationDiverged`) naming each diverged body, with every body's samples:
the healthy bodies' samples and states are complete and exactly what they would be alone.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numba
import numpy as np
from numba import prange
from numba.typed import List

from sim.advance import (
    LINK_BROKEN,
    OK,
    Samples,
    _Buffers,
    _substeps_colliding,
    _substeps_serial,
    check_state,
    collision_after_chunk,
    interval_buffers,
    kernel_control,
    substep_count,
)
from sim.control import Control, hold
from sim.errors import SimInputError, SimulationDiverged, SimulationStopped
from sim.kernels import kernel, parallel_kernel
from sim.kernels.collision import release_collision_scratch
from sim.kernels.links import LinkTables, link_tables
from sim.kernels.sensors import total_momentum
from sim.model import VoxelModel
from sim.state import VoxelState, initial_state

CHUNK_VOXEL_SUBSTEPS = 1_000_000
"""The most voxel-substeps (substeps × voxels of all bodies) one kernel call runs, as
`sim.advance.CHUNK_VOXEL_SUBSTEPS` for one body: `should_stop` is asked about every 0.1 s."""


def _batch_kernels(colliding: bool) -> tuple[Any, Any]:
    """The serial and the parallel batch kernel, with the self-colliding bodies' interval kernel
    if `colliding` (a constant of the kernels: a batch without such bodies compiles no trace of
    the contact pass)."""

    def advance_body(bodies, body, origins, firsts, stop, every, momenta, status):
        """Substeps `firsts[body]` .. `stop - 1` of `body` if its `status` is still OK; its
        status becomes its interval kernel's, and `firsts[body]` `stop` if that is OK."""
        first = firsts[body]
        if status[body] != OK or first >= stop:
            return
        model, state, control, buffers, samples = bodies[body]
        origin, momentum = origins[body], momenta[body]
        if colliding and model.self_collision_enabled:
            result = _substeps_colliding(
                model, state, control, buffers, origin, first, stop - first, every, samples,
                momentum,
            )  # fmt: skip
        else:
            result = _substeps_serial(
                model, state, control, buffers, origin, first, stop - first, every, samples,
                momentum,
            )  # fmt: skip
        status[body] = result
        if result == OK:
            firsts[body] = stop

    body_kernel = kernel(advance_body)

    def batch_substeps(bodies, origins, firsts, stop, every, momenta, status):
        """Each body whose `status` is still OK from `firsts[body]` up to substep `stop`, one
        body after the other. `bodies` holds one (model, state, control, buffers, samples)
        tuple per body."""
        for body in range(status.shape[0]):
            body_kernel(bodies, body, origins, firsts, stop, every, momenta, status)

    def batch_substeps_parallel(bodies, origins, firsts, stop, every, momenta, status):
        """`batch_substeps` with one body per task on all numba threads (every body writes
        only its own state, buffers, samples, status and next substep: deterministic)."""
        for task in prange(status.shape[0]):
            body = np.int64(task)  # prange counts in uint64; the typed list takes an int64 index
            body_kernel(bodies, body, origins, firsts, stop, every, momenta, status)

    return kernel(batch_substeps), parallel_kernel(batch_substeps_parallel)


_batch_substeps, _batch_substeps_parallel = _batch_kernels(False)
_batch_substeps_colliding, _batch_substeps_colliding_parallel = _batch_kernels(True)


class BatchDiverged(SimulationDiverged):
    """Some bodies of a batch diverged; the others finished the interval.

    Attributes:
        bodies: the diverged bodies by index, each with its `SimulationDiverged` (as `advance`
            would have raised it for that body alone); those bodies' states are left as they
            were at detection.
        samples: every body's samples of the interval (a diverged body's rows after the
            detection stay zero).
    """

    def __init__(self, bodies: dict[int, SimulationDiverged], samples: list[Samples]) -> None:
        first = min(bodies.values(), key=lambda error: error.time_s)
        names = ", ".join(str(body) for body in sorted(bodies))
        reasons = "; ".join(
            f"body {body} at t = {error.time_s:.6g} s: {error.reason}"
            for body, error in sorted(bodies.items())
        )
        reason = (
            f"{len(bodies)} of {len(samples)} bodies ({names}) diverged ({reasons}); the other "
            "bodies finished the interval"
        )
        super().__init__(reason, first.time_s, first.hint)
        self.bodies = bodies
        self.samples = samples


class Batch:
    """N robot models advanced together (see the module's docstring). Build once, advance often;
    one `advance` at a time (each body's link tables are the batch's scratch).

    Args:
        models: the bodies' models, all with one time step `dt_s` (the same model may appear
            many times: each body has its own state).

    Raises:
        SimInputError: no models, different time steps, or arrays of other types than the first
            model's (a model not made by `sim.model.build_model`).
    """

    def __init__(self, models: Sequence[VoxelModel]) -> None:
        if len(models) == 0:
            raise SimInputError("a batch needs at least one model")
        dt_s = models[0].dt_s
        for body, model in enumerate(models):
            if model.dt_s != dt_s:
                raise SimInputError(
                    f"every body of a batch needs the same time step: body {body} has dt_s = "
                    f"{model.dt_s!r} s, body 0 has {dt_s!r} s (build them with one dt_fraction "
                    "and materials of one stiffness-to-density ratio, or advance them apart)"
                )
        # A body with load profiles writes its current loads into its model's load arrays
        # (sim.kernels.loads), so it gets copies of its own.
        models = [
            model._replace(
                voxel_external_force=model.voxel_external_force.copy(),
                voxel_external_moment=model.voxel_external_moment.copy(),
            )
            if model.loads_time_varying
            else model
            for model in models
        ]
        self.models: tuple[VoxelModel, ...] = tuple(models)
        self.dt_s = float(dt_s)
        self.voxel_count = sum(model.voxel_count for model in models)
        self._tables = [link_tables(model) for model in models]
        # What each body's state arrays must be (dtype, shape), checked at every `advance`.
        self._state_layouts = [
            tuple((array.dtype, array.shape) for array in initial_state(model)) for model in models
        ]
        model_type = numba.typeof(models[0])
        for body, model in enumerate(models):
            if numba.typeof(model) != model_type:
                raise SimInputError(
                    f"body {body}'s model holds arrays of other types than body 0's "
                    f"({numba.typeof(model)} vs {model_type}): build every body's model with "
                    "sim.model.build_model"
                )
        # The kernel's item type, from a body at rest (every body's item has this type).
        item = _body_item(
            0,
            models[0],
            initial_state(models[0]),
            hold(models[0].cell_count),
            self._tables[0],
            self._state_layouts[0],
            0,
        )
        release_collision_scratch(models[0], item[3].collision)
        self._body_type = numba.typeof(item)

    def __len__(self) -> int:
        return len(self.models)

    def select(self, bodies: Sequence[int]) -> Batch:
        """The batch of some of these bodies, in the order given (sharing their link tables:
        never advance it at the same time as this one)."""
        chosen = [int(body) for body in bodies]
        if not chosen or any(not 0 <= body < len(self.models) for body in chosen):
            raise SimInputError(
                f"select needs body indices in 0..{len(self.models) - 1}, got {list(bodies)}"
            )
        if len(set(chosen)) != len(chosen):
            raise SimInputError(f"select got a body twice: {chosen}")
        subset = object.__new__(Batch)
        subset.models = tuple(self.models[body] for body in chosen)
        subset.dt_s = self.dt_s
        subset.voxel_count = sum(model.voxel_count for model in subset.models)
        subset._tables = [self._tables[body] for body in chosen]
        subset._state_layouts = [self._state_layouts[body] for body in chosen]
        subset._body_type = self._body_type
        return subset

    def advance(
        self,
        states: Sequence[VoxelState],
        controls: Sequence[Control],
        duration_s: float,
        sample_interval_s: float | None = None,
        parallel: bool = False,
        should_stop: Callable[[], bool] | None = None,
        chunk: int | None = None,
    ) -> list[Samples]:
        """Advance every body's state in place by `duration_s` under its control; as
        `sim.advance.advance` for each body (the same arguments, the same bits).

        Args:
            states: one state per body, updated in place; each body goes on from its own time.
            controls: one control per body.
            duration_s: simulated time to advance (s); rounded to whole time steps.
            sample_interval_s: one sensor sample per body every this many seconds; None: none.
            parallel: run the bodies on all numba threads, one body per task.
            should_stop: asked before each chunk of substeps; when it answers True the
                interval is abandoned (`SimulationStopped`, every body part-way through it).
            chunk: substeps per kernel call (default: `CHUNK_VOXEL_SUBSTEPS` shared out over
                all the bodies' voxels); any value gives the same result.

        Returns:
            Each body's samples of the interval.

        Raises:
            SimInputError: not one state and one control per body, or what `advance` refuses.
            BatchDiverged: some bodies diverged (the others finished the interval).
            SimulationStopped: `should_stop` answered True.
        """
        bodies = len(self.models)
        if len(states) != bodies or len(controls) != bodies:
            raise SimInputError(
                f"a batch of {bodies} bodies needs {bodies} states and {bodies} controls, got "
                f"{len(states)} and {len(controls)}"
            )
        if not (math.isfinite(duration_s) and duration_s > 0):
            raise SimInputError(
                f"duration_s must be a positive number of seconds, got {duration_s!r}"
            )
        substeps = substep_count(self.models[0], duration_s)
        every = 0
        rows = 0
        if sample_interval_s is not None:
            if not (math.isfinite(sample_interval_s) and sample_interval_s > 0):
                raise SimInputError(f"sample_interval_s must be > 0, got {sample_interval_s!r}")
            every = max(1, round(sample_interval_s / self.dt_s))
            rows = substeps // every
        per_call = max(1, CHUNK_VOXEL_SUBSTEPS // self.voxel_count) if chunk is None else chunk
        if not (isinstance(per_call, int) and per_call >= 1):
            raise SimInputError(f"chunk must be a whole number of substeps >= 1, got {chunk!r}")
        _check_distinct(states)
        items = [
            _body_item(body, model, state, control, tables, layout, rows)
            for body, (model, state, control, tables, layout) in enumerate(
                zip(self.models, states, controls, self._tables, self._state_layouts, strict=True)
            )
        ]
        kernel_bodies = List.empty_list(self._body_type)
        for item in items:
            kernel_bodies.append(item)
        samples = [Samples(*item[4]) for item in items]
        origins = np.array([float(state.time_s[0]) for state in states])
        momenta = np.array(
            [total_momentum(item[0], item[1]) for item in items], dtype=np.float64
        ).reshape(bodies, 3)
        status = np.full(bodies, OK, dtype=np.int64)
        firsts = np.zeros(bodies, dtype=np.int64)  # each body's next substep
        colliding = [body for body, model in enumerate(self.models) if model.self_collision_enabled]
        if colliding:
            kernel = _batch_substeps_colliding_parallel if parallel else _batch_substeps_colliding
        else:
            kernel = _batch_substeps_parallel if parallel else _batch_substeps
        try:  # the colliding bodies' collision scratches are lent from here on
            while np.any(running := (status == OK) & (firsts < substeps)):
                if should_stop is not None and should_stop():
                    done = int(firsts[running].min())
                    raise SimulationStopped(min(state.time for state in states), done, substeps)
                stop = min(substeps, int(firsts[running].min()) + per_call)
                kernel(kernel_bodies, origins, firsts, stop, every, momenta, status)
                for body in colliding:  # chunking changes no result: go on as `advance` does
                    items[body] = _went_on(self.models[body], items[body], body, status, firsts)
                    kernel_bodies[body] = items[body]
        finally:  # for each model's next call, however this one ended
            for body in colliding:
                stale = status[body] != OK  # diverged: its list may be built at non-finite places
                release_collision_scratch(self.models[body], items[body][3].collision, stale)
        diverged = {}
        for body, (model, state) in enumerate(zip(self.models, states, strict=True)):
            try:
                check_state(model, state, int(status[body]))
            except SimulationDiverged as error:
                diverged[body] = error
        if diverged:
            raise BatchDiverged(diverged, samples)
        return samples


def _went_on(
    model: VoxelModel, item: _BodyItem, body: int, status: np.ndarray, firsts: np.ndarray
) -> _BodyItem:
    """A self-colliding body's kernel item after a chunk, as `sim.advance` goes on between
    chunks: its collision scratch keeps the pair capacity it grew to, and after a break
    (`LINK_BROKEN`) the body goes on from the substep after it (`firsts`, `status` updated)
    with the scratch of its new structure."""
    _, state, control, buffers, samples = item
    collision, resume = collision_after_chunk(model, state, buffers.collision, int(status[body]))
    if status[body] == LINK_BROKEN:
        firsts[body], status[body] = resume, OK
    return model, state, control, buffers._replace(collision=collision), samples


def advance_batch(
    models: Sequence[VoxelModel],
    states: Sequence[VoxelState],
    controls: Sequence[Control],
    duration_s: float,
    sample_interval_s: float | None = None,
    parallel: bool = False,
    should_stop: Callable[[], bool] | None = None,
    chunk: int | None = None,
) -> list[Samples]:
    """`Batch(models).advance(states, controls, ...)` in one call (a `Batch` kept across calls
    spares rebuilding the bodies' link tables)."""
    return Batch(models).advance(
        states, controls, duration_s, sample_interval_s, parallel, should_stop, chunk
    )


def _check_distinct(states: Sequence[VoxelState]) -> None:
    """`SimInputError` if two bodies share a state array (they would overwrite each other)."""
    owners: dict[int, int] = {}
    for body, state in enumerate(states):
        for array in state:
            address = array.__array_interface__["data"][0]
            if owners.setdefault(address, body) != body:
                raise SimInputError(
                    f"bodies {owners[address]} and {body} share their state arrays: give each "
                    "body its own state (sim.state.initial_state(model) for each, or state.copy())"
                )


_BodyItem = tuple[VoxelModel, VoxelState, Control, _Buffers, tuple[np.ndarray, ...]]
"""What the batch kernel takes for one body: the arguments of `advance`'s interval kernel."""


def _body_item(
    body: int,
    model: VoxelModel,
    state: VoxelState,
    control: Control,
    tables: LinkTables,
    layout: tuple[tuple[np.dtype, tuple[int, ...]], ...],
    rows: int,
) -> _BodyItem:
    """What the batch kernel takes for one body: its model, state, kernel control, buffers and
    new sample buffers of `rows` rows (the arguments of `advance`'s interval kernel)."""
    for name, array, (dtype, shape) in zip(state._fields, state, layout, strict=True):
        if array.dtype != dtype or array.shape != shape or not array.flags.c_contiguous:
            raise SimInputError(
                f"body {body}: state.{name} ({array.dtype}, shape {array.shape}) does not fit its "
                f"model ({dtype}, shape {shape}): make the state with "
                "sim.state.initial_state(model)"
            )
    try:
        typed_control = kernel_control(control, model.cell_count)
    except SimInputError as error:
        raise SimInputError(f"body {body}: {error}") from None
    cells = model.cell_count
    buffers = interval_buffers(model, state, tables)
    samples = (np.zeros(rows), np.zeros((rows, 3)), np.zeros((rows, 3)), np.zeros((rows, cells)))
    return model, state, typed_control, buffers, samples
