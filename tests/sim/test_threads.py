"""The thread policy (`sim.threads`): its choices from injected timings, and that no choice
changes a bit of the result."""

from __future__ import annotations

import importlib
import itertools

import numba
import numpy as np
import pytest

import sim.threads as threads
from sim.advance import advance
from sim.model import build_model
from sim.robots import load_robot
from sim.scenes import benchmark_block, benchmark_wave
from sim.state import initial_state
from sim.threads import (
    CHUNK_TARGET_S,
    MAX_PROBE_INTERVAL_S,
    PROBE_INTERVAL_S,
    PROBE_S,
    SERIAL_BELOW_VOXELS,
    SWITCH_MARGIN,
    ThreadChooser,
    thread_policy,
    uses_parallel_kernel,
)


class FakeClock:
    """A wall clock that moves only when told."""

    def __init__(self) -> None:
        self.now = 100.0

    def __call__(self) -> float:
        return self.now


def run_chunk(chooser: ThreadChooser, clock: FakeClock, cost_s: dict[int, float], wanted: int):
    """Plan a chunk, 'run' it at `cost_s[threads]` per substep, record it; return the plan."""
    planned_threads, planned_substeps = chooser.plan(2, wanted)
    clock.now += cost_s[planned_threads] * planned_substeps
    chooser.record(planned_threads, planned_substeps, cost_s[planned_threads] * planned_substeps)
    return planned_threads, planned_substeps


def test_size_rule_runs_small_bodies_serially():
    assert not uses_parallel_kernel(SERIAL_BELOW_VOXELS - 1, parallel=True)
    assert uses_parallel_kernel(SERIAL_BELOW_VOXELS, parallel=True)
    assert not uses_parallel_kernel(10 * SERIAL_BELOW_VOXELS, parallel=False)


def test_first_chunks_time_all_threads_then_one_thread():
    clock = FakeClock()
    chooser = ThreadChooser(guess_seconds_per_substep=1e-4, clock=clock)
    cost = {1: 1e-4, 2: 6e-5}
    # First: all threads, sized for a probe at the guessed cost.
    assert run_chunk(chooser, clock, cost, 10**6) == (2, int(PROBE_S / 1e-4))
    # Then a probe of one thread, sized at the measured cost of the current choice (one thread
    # has no timing yet).
    assert run_chunk(chooser, clock, cost, 10**6) == (1, int(PROBE_S / 6e-5))
    # Two threads were faster: they stay the choice, in chunks that double up to CHUNK_TARGET_S.
    for doubling in range(1, 8):
        chunk_s = min(PROBE_S * 2**doubling, CHUNK_TARGET_S)
        assert run_chunk(chooser, clock, cost, 10**6) == (2, int(chunk_s / 6e-5))
    assert chunk_s == CHUNK_TARGET_S
    assert chooser.best_threads == 2
    # A chunk never exceeds what the caller asked for.
    assert run_chunk(chooser, clock, cost, 7) == (2, 7)


def test_a_busy_core_switches_to_one_thread_within_one_chunk_and_back_when_it_frees():
    clock = FakeClock()
    chooser = ThreadChooser(guess_seconds_per_substep=1e-4, clock=clock)
    idle = {1: 1e-4, 2: 6e-5}
    busy = {1: 1e-4, 2: 3e-3}  # the other core taken: two threads 30x slower than one
    for _ in range(3):
        run_chunk(chooser, clock, idle, 10**6)
    assert chooser.best_threads == 2
    run_chunk(chooser, clock, busy, 10**6)  # one slow chunk on two threads ...
    assert chooser.best_threads == 1  # ... and the next runs on one
    plans = [run_chunk(chooser, clock, busy, 10**6) for _ in range(200)]
    slow = [substeps for used, substeps in plans if used == 2]
    # Probes of two threads are short and back off: their share of the time stays small.
    probe_time = sum(slow) * busy[2]
    total_time = sum(substeps * busy[used] for used, substeps in plans)
    assert probe_time < 0.05 * total_time
    # Each probe is sized at two threads' last (slow) timing: a substep or two.
    assert all(substeps <= PROBE_S / busy[2] + 1 for substeps in slow)
    assert chooser.best_threads == 1
    # The core frees: the next probe of two threads wins and two threads are the choice again.
    deadline = clock.now + MAX_PROBE_INTERVAL_S + 1.0
    while chooser.best_threads == 1 and clock.now < deadline:
        run_chunk(chooser, clock, idle, 10**6)
    assert chooser.best_threads == 2


def test_probe_interval_doubles_while_probes_lose_up_to_the_maximum():
    clock = FakeClock()
    chooser = ThreadChooser(guess_seconds_per_substep=1e-4, clock=clock)
    cost = {1: 1e-4, 2: 1e-3}
    probe_times = []
    while clock.now < 100.0 + 80.0:
        used, _ = run_chunk(chooser, clock, cost, 10**6)
        if used == 2:
            probe_times.append(clock.now)
    # probe_times[0] ends the first chunk (two threads, before a probe of one switched to one);
    # each later probe of two threads loses and doubles the interval to the next.
    gaps = np.diff(probe_times[1:])
    expected = [
        min(PROBE_INTERVAL_S * 2 ** (k + 1), MAX_PROBE_INTERVAL_S) for k in range(len(gaps))
    ]
    # A gap is the interval, then at most one chunk of the choice, then the probe itself.
    slack = CHUNK_TARGET_S + PROBE_S + 1e-9
    assert len(gaps) >= 8
    for gap, interval in zip(gaps, expected, strict=False):
        assert interval <= gap <= interval + slack


def test_a_count_must_be_faster_by_the_margin_to_become_the_choice():
    clock = FakeClock()
    chooser = ThreadChooser(guess_seconds_per_substep=1e-4, clock=clock)
    for _ in range(3):
        run_chunk(chooser, clock, {1: 1e-4, 2: 1e-3}, 10**6)
    assert chooser.best_threads == 1
    close = {1: 1e-4, 2: (1 - SWITCH_MARGIN / 2) * 1e-4}  # two threads a little faster
    deadline = clock.now + 4 * MAX_PROBE_INTERVAL_S
    while clock.now < deadline:
        run_chunk(chooser, clock, close, 10**6)
    assert chooser.best_threads == 1
    far = {1: 1e-4, 2: (1 - 2 * SWITCH_MARGIN) * 1e-4}
    deadline = clock.now + MAX_PROBE_INTERVAL_S + 1.0
    while chooser.best_threads == 1 and clock.now < deadline:
        run_chunk(chooser, clock, far, 10**6)
    assert chooser.best_threads == 2


def test_one_thread_available_or_policy_off():
    chooser = ThreadChooser(guess_seconds_per_substep=1e-4, clock=FakeClock())
    assert chooser.plan(1, 10**6)[0] == 1
    with thread_policy(serial_below_voxels=0, adaptive=False):
        assert chooser.plan(2, 123) == (2, 123)
        assert uses_parallel_kernel(1, parallel=True)
        chooser.record(2, 100, 1.0)  # not planned by the policy: ignored (else it would switch)
    assert chooser.best_threads == 1


def state_after(model, parallel: bool, seconds: float = 0.03):
    state = initial_state(model)
    advance(model, state, benchmark_wave(), seconds, parallel=parallel)
    return state


def assert_identical(first, second) -> None:
    for name, a, b in zip(first._fields, first, second, strict=True):
        assert np.array_equal(a, b), name


def test_parallel_below_the_size_rule_is_the_serial_run_bit_for_bit():
    model = build_model(load_robot("inchworm"))
    assert model.voxel_count < SERIAL_BELOW_VOXELS
    assert_identical(state_after(model, parallel=True), state_after(model, parallel=False))


@pytest.mark.skipif(numba.config.NUMBA_NUM_THREADS < 2, reason="needs two numba threads")
def test_thread_counts_chosen_by_timing_change_no_bit(monkeypatch):
    """Chunks on one thread and on two, switched by erratic timings, give exactly the state of
    a run on two threads throughout and of one on one thread throughout."""
    model = build_model(benchmark_block((20, 10, 5)))
    assert model.voxel_count >= SERIAL_BELOW_VOXELS
    # A clock whose readings jump erratically: the chooser switches thread counts often.
    jumps = itertools.cycle([0.5, 2.0, 0.1, 3.0, 1.0, 0.0, 1.5])
    moments = itertools.accumulate(jumps, initial=0.0)
    chooser = ThreadChooser(guess_seconds_per_substep=1e-5, clock=lambda: next(moments))
    used: list[int] = []
    record = chooser.record

    def noting(threads_used: int, substeps: int, seconds: float) -> None:
        used.append(threads_used)
        record(threads_used, substeps, seconds)

    monkeypatch.setattr(chooser, "record", noting)
    monkeypatch.setitem(threads._choosers, (model.voxel_count, model.link_count), chooser)
    previous = numba.get_num_threads()
    numba.set_num_threads(2)
    try:
        switched = state_after(model, parallel=True)
        with thread_policy(serial_below_voxels=0, adaptive=False):
            two = state_after(model, parallel=True)
            numba.set_num_threads(1)
            one = state_after(model, parallel=True)
    finally:
        numba.set_num_threads(previous)
    assert used.count(1) >= 3 and used.count(2) >= 3, used[:50]
    assert sum(a != b for a, b in itertools.pairwise(used)) >= 4, used[:50]
    assert_identical(switched, two)
    assert_identical(one, two)


def test_warm_up_still_compiles_the_parallel_kernel(monkeypatch):
    """The warm-up's block is far below the size rule; it must reach the parallel kernel anyway,
    or the first big parallel body would compile it mid-run. (A spy, not the kernel's
    signatures: earlier tests in the process may have compiled it already.)"""
    from sim.warmup import warm_up_physics

    module = importlib.import_module("sim.advance")  # `sim.advance` is also the function
    kernel = module._substeps_parallel
    calls = []

    def spy(*args):
        calls.append(len(args))
        return kernel(*args)

    monkeypatch.setattr(module, "_substeps_parallel", spy)
    warm_up_physics((True,))
    assert calls, "the warm-up never ran the parallel kernel"
