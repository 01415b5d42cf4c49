"""The 2-thread engine: deterministic, and the same physics as the serial one."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from sim.advance import advance
from sim.model import build_model
from sim.scenes import benchmark_block, benchmark_wave
from sim.state import initial_state
from sim.threads import thread_policy

# 300 voxels, 755 links: several blocks of `PARALLEL_BLOCK` per thread.
SHAPE = (10, 6, 5)


def run(parallel: bool, threads: int = 2):
    model = build_model(benchmark_block(SHAPE))
    state = initial_state(model)
    previous = numba.get_num_threads()
    numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))
    try:
        # The raw parallel kernel, on all threads (the thread policy would run 300 voxels serially).
        with thread_policy(serial_below_voxels=0, adaptive=False):
            advance(model, state, benchmark_wave(), 0.05, parallel=parallel)
    finally:
        numba.set_num_threads(previous)
    return state


def test_parallel_runs_are_bitwise_reproducible():
    first, second = run(parallel=True), run(parallel=True)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)


def test_parallel_run_follows_the_serial_one():
    """Every link and voxel is computed by the same code on its own rows, so the two runs agree
    to rounding (the compiler may contract multiply-adds differently in the two variants)."""
    serial, parallel = run(parallel=False), run(parallel=True)
    start = build_model(benchmark_block(SHAPE)).voxel_initial_position
    moved = np.max(np.abs(serial.voxel_position - start))
    assert moved > 1e-4, "the wave moved the block"
    np.testing.assert_allclose(
        parallel.voxel_position, serial.voxel_position, rtol=0, atol=1e-9 * moved
    )
    np.testing.assert_allclose(
        parallel.voxel_orientation, serial.voxel_orientation, rtol=0, atol=1e-9
    )
    assert parallel.time == pytest.approx(serial.time, abs=1e-12)
