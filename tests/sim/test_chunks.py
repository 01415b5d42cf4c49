"""An interval advanced in chunks of substeps: bit-identical to one call, and stoppable between."""

from __future__ import annotations

import importlib

import numpy as np
import pytest

from sim.advance import CHUNK_VOXEL_SUBSTEPS, advance, chunk_substeps, substep_count
from sim.body import BodyParams, SimBody
from sim.control import step_to, travelling_wave
from sim.errors import SimulationStopped
from sim.model import build_model
from sim.robots import load_robot
from sim.state import VoxelState, initial_state
from sim.threads import thread_policy

ADVANCE_MODULE = importlib.import_module("sim.advance")  # `sim.advance` names the function

INTERVAL_S = 0.3  # 2,962 substeps of the inchworm
SAMPLE_S = 0.01  # a sample every 99 substeps


def jittered_state(model) -> VoxelState:
    state = initial_state(model)
    state.voxel_position[:] += np.random.default_rng(4).normal(0.0, 1e-4, (model.voxel_count, 3))
    return state


def run(chunk: int | None, parallel: bool = False, control=None):
    model = build_model(load_robot("inchworm"))
    state = jittered_state(model)
    ramp = step_to(np.ones(3), np.array([1.2, 0.8, 1.1]), 0.25)
    samples = []
    # The raw parallel kernel even on this small robot (the thread policy would run it serially).
    with thread_policy(serial_below_voxels=0, adaptive=False):
        for interval in range(2):  # a second interval starts from where the first left off
            samples.append(
                advance(
                    model,
                    state,
                    control or ramp,
                    INTERVAL_S + 0.0037 * interval,
                    SAMPLE_S,
                    parallel=parallel,
                    chunk=chunk,
                )
            )
    return state, samples


def assert_identical(first, second) -> None:
    (state_a, samples_a), (state_b, samples_b) = first, second
    for name, a, b in zip(VoxelState._fields, state_a, state_b, strict=True):
        assert np.array_equal(a, b), name
    for interval_a, interval_b in zip(samples_a, samples_b, strict=True):
        for name, a, b in zip(interval_a._fields, interval_a, interval_b, strict=True):
            assert a.shape == b.shape and np.array_equal(a, b), name


ONE_CALL = 10**9  # more substeps than an interval has


@pytest.mark.parametrize("chunk", [1, 7, 98, 99, 100, 1000, 2961, None])
def test_chunked_advance_gives_exactly_the_state_and_samples_of_one_call(chunk):
    """Chunks that split sample intervals (7, 98, 100), end on one (99), or leave a last
    substep (2961) change no bit of the state or of the samples."""
    assert_identical(run(chunk), run(ONE_CALL))


def test_chunked_parallel_advance_gives_exactly_the_state_of_one_parallel_call():
    assert_identical(run(97, parallel=True), run(ONE_CALL, parallel=True))


def test_a_travelling_wave_stays_exact_across_chunks():
    """The wave's phase reads the absolute time of each substep: the chunks keep it."""
    wave = travelling_wave(3, amplitude=0.15, frequency_hz=3.0, phase_step_rad=2.0)
    assert_identical(run(113, control=wave), run(ONE_CALL, control=wave))


def test_a_body_stepping_in_chunks_records_what_one_call_per_step_records(monkeypatch):
    def steps() -> list[np.ndarray]:
        body = SimBody("legged", BodyParams(control_interval_s=0.2, initial_jitter_m=1e-5))
        body.reset(seed=3)
        rng = np.random.default_rng(8)
        out = []
        for _ in range(3):
            sensors, info = body.step(rng.uniform(-1, 1, body.n_motors))
            out += [sensors, info["voxel_position_m"], info["sensor_samples"]]
        return out

    monkeypatch.setattr(ADVANCE_MODULE, "CHUNK_VOXEL_SUBSTEPS", 10**12)
    whole = steps()
    monkeypatch.setattr(ADVANCE_MODULE, "CHUNK_VOXEL_SUBSTEPS", 73 * 5)  # 5 substeps a call
    chunked = steps()
    assert all(np.array_equal(a, b) for a, b in zip(whole, chunked, strict=True))


def test_the_default_chunk_is_a_bounded_share_of_voxel_substeps():
    model = build_model(load_robot("inchworm"))
    assert chunk_substeps(model) == CHUNK_VOXEL_SUBSTEPS // 72
    assert chunk_substeps(model) < substep_count(model, 2.0)


def test_should_stop_is_asked_between_chunks_and_abandons_the_interval():
    model = build_model(load_robot("inchworm"))
    state = initial_state(model)
    asked = []

    def stop_on_third_ask() -> bool:
        asked.append(state.time)
        return len(asked) == 3

    with pytest.raises(SimulationStopped) as stopped:
        hold = step_to(np.ones(3), np.ones(3))
        advance(model, state, hold, 1.0, chunk=100, should_stop=stop_on_third_ask)

    assert stopped.value.substeps_done == 200
    assert stopped.value.substeps == substep_count(model, 1.0)
    assert asked[0] == 0.0 and asked[1] == pytest.approx(100 * model.dt_s)
    assert state.time == pytest.approx(200 * model.dt_s)  # two chunks ran, no more


def test_a_stop_asked_before_the_first_chunk_runs_no_substep():
    model = build_model(load_robot("inchworm"))
    state = initial_state(model)
    before = state.copy()

    with pytest.raises(SimulationStopped):
        advance(model, state, step_to(np.ones(3), np.ones(3)), 1.0, should_stop=lambda: True)

    for name, a, b in zip(VoxelState._fields, before, state, strict=True):
        assert np.array_equal(a, b), name


def test_a_body_with_should_stop_set_abandons_its_step():
    flag = {"stop": False}
    body = SimBody("inchworm", BodyParams(control_interval_s=0.2), lambda: flag["stop"])
    body.reset(seed=1)
    body.step(np.zeros(3))
    flag["stop"] = True

    with pytest.raises(SimulationStopped):
        body.step(np.ones(3))


@pytest.mark.parametrize("chunk", [0, -3, 2.5])
def test_a_chunk_that_is_no_positive_whole_number_is_refused(chunk):
    model = build_model(load_robot("inchworm"))
    with pytest.raises(ValueError, match="chunk"):
        advance(model, initial_state(model), step_to(np.ones(3), np.ones(3)), 0.01, chunk=chunk)
