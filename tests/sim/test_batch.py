"""A batch advances every body exactly as `advance` advances it alone (the oracle: the lone
engine, itself checked against the reference traces and the physical oracles)."""

from __future__ import annotations

from dataclasses import replace

import numba
import numpy as np
import pytest

from sim.advance import Samples, advance
from sim.batch import Batch, BatchDiverged, advance_batch
from sim.body import BodyParams, SimBody
from sim.body_batch import BodyBatch
from sim.control import Control, hold, step_to, travelling_wave
from sim.errors import SimInputError, SimulationDiverged, SimulationStopped
from sim.model import build_model
from sim.morphology import generate
from sim.robots import load_robot
from sim.scenes import benchmark_block
from sim.state import VoxelState, initial_state
from tests.sim.test_fracture_collision import breaking_bar, left_half, thrown_apart

DURATION_S = 0.2
SAMPLE_S = 0.01


def inchworm_model():
    return build_model(load_robot("inchworm"))


def robots():
    """Four different robots of one time step (one material family): the paper's three and a
    generated 16-voxel-long inchworm."""
    models = [build_model(load_robot(name)) for name in ("inchworm", "legged", "non-bio-inspired")]
    models.append(build_model(generate("inchworm", length_voxels=16)))
    assert len({model.dt_s for model in models}) == 1
    return models


def controls_for(models, seed: int = 3) -> list[Control]:
    """A different control for each body: ramps to random targets, a wave, a hold."""
    rng = np.random.default_rng(seed)
    controls: list[Control] = []
    for body, model in enumerate(models):
        cells = model.cell_count
        if body % 3 == 0:
            controls.append(travelling_wave(cells, 0.15, 2.0 + body, 0.7))
        elif body % 3 == 1:
            target = 1.0 + 0.2 * rng.uniform(-1.0, 1.0, cells)
            controls.append(step_to(np.ones(cells), target, 0.05 * body))
        else:
            controls.append(hold(cells, 1.1))
    return controls


def settled_states(models, offsets_s) -> list[VoxelState]:
    """A state per body, each advanced alone beforehand by its own offset (so the bodies of a
    batch start at different times, as in a vector env after some resets)."""
    states = []
    for model, offset_s in zip(models, offsets_s, strict=True):
        state = initial_state(model)
        if offset_s > 0:
            advance(model, state, hold(model.cell_count), offset_s)
        states.append(state)
    return states


def assert_same_bits(got: VoxelState | Samples, want: VoxelState | Samples) -> None:
    """Bit for bit (NaN payloads and signed zeros included)."""
    for name, a, b in zip(want._fields, got, want, strict=True):
        assert a.shape == b.shape and a.tobytes() == b.tobytes(), f"{name} differs"


def alone(models, states, controls, **settings) -> tuple[list[VoxelState], list[Samples]]:
    """Each body advanced by itself with `advance` (serial), on copies of its state."""
    copies = [state.copy() for state in states]
    samples = [
        advance(model, state, control, DURATION_S, SAMPLE_S, **settings)
        for model, state, control in zip(models, copies, controls, strict=True)
    ]
    return copies, samples


@pytest.mark.parametrize("parallel", [False, True])
def test_identical_robots_get_the_bits_of_each_advanced_alone(parallel):
    model = inchworm_model()
    models = [model] * 5
    controls = controls_for(models)
    states = settled_states(models, [0.0, 0.0, 0.05, 0.1, 0.0])
    want_states, want_samples = alone(models, states, controls)
    samples = Batch(models).advance(states, controls, DURATION_S, SAMPLE_S, parallel=parallel)
    assert len(samples) == len(models)
    for body in range(len(models)):
        assert_same_bits(states[body], want_states[body])
        assert_same_bits(samples[body], want_samples[body])
    assert samples[0].time_s.size >= 19  # one per 0.01 s, rounded to whole substeps
    # Not a vacuous check: the bodies' controls gave them different motions.
    assert not np.array_equal(samples[0].com_position_m, samples[1].com_position_m)


@pytest.mark.parametrize("parallel", [False, True])
def test_different_robots_get_the_bits_of_each_advanced_alone(parallel):
    models = robots() * 2
    controls = controls_for(models, seed=5)
    states = settled_states(models, [0.0, 0.02, 0.0, 0.07, 0.0, 0.0, 0.03, 0.0])
    want_states, want_samples = alone(models, states, controls)
    previous = numba.get_num_threads()
    numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
    try:
        samples = advance_batch(models, states, controls, DURATION_S, SAMPLE_S, parallel=parallel)
    finally:
        numba.set_num_threads(previous)
    for body in range(len(models)):
        assert_same_bits(states[body], want_states[body])
        assert_same_bits(samples[body], want_samples[body])
        assert samples[body].cell_strain.shape[1] == models[body].cell_count


def test_chunking_changes_no_bit():
    models = robots()
    controls = controls_for(models)
    states = settled_states(models, [0.0] * len(models))
    want_states, want_samples = alone(models, states, controls)
    batch = Batch(models)
    samples = batch.advance(states, controls, DURATION_S, SAMPLE_S, chunk=7)
    for body in range(len(models)):
        assert_same_bits(states[body], want_states[body])
        assert_same_bits(samples[body], want_samples[body])


def test_a_batch_of_free_falling_bodies_falls_as_galileo_says():
    """An independent physical check of the per-body samples: bodies with no floor fall freely.
    The integrator is symplectic Euler (`sim.kernels.voxels.integrate_voxels`: the momentum takes
    the force first, the position moves by the new momentum), so after n steps of dt from rest
    v_n = −g·n·dt and z_n = z₀ − g·dt²·(1 + 2 + … + n) = z₀ − g·dt²·n(n+1)/2 exactly, Galileo's
    z₀ − g·t²/2 plus the integrator's known lead g·dt·t/2. An accelerometer in free fall reads 0."""
    block = benchmark_block((3, 2, 2))
    falling = replace(block, environment=replace(block.environment, floor_enabled=False))
    model = build_model(falling)
    states = [initial_state(model), initial_state(model)]
    z0 = float(np.mean(model.voxel_initial_position[:, 2]))
    duration_s = 0.1
    samples = Batch([model, model]).advance(states, [hold(model.cell_count)] * 2, duration_s, 0.01)
    g, dt, t = model.gravity_m_s2, model.dt_s, samples[0].time_s
    steps = np.rint(t / dt)  # each sample after a whole number of steps
    np.testing.assert_allclose(t, steps * dt, rtol=1e-12, atol=0.0)
    fallen = g * dt**2 * steps * (steps + 1) / 2
    total = round(duration_s / dt)
    for body, state in zip(samples, states, strict=True):
        np.testing.assert_allclose(z0 - body.com_position_m[:, 2], fallen, rtol=1e-9, atol=0.0)
        np.testing.assert_allclose(body.acceleration_m_s2, 0.0, atol=1e-9 * g)
        velocity = state.voxel_linear_momentum[:, 2] / model.voxel_mass
        np.testing.assert_allclose(velocity, -g * total * dt, rtol=1e-9, atol=0.0)


@pytest.mark.parametrize("parallel", [False, True])
def test_a_diverging_body_is_frozen_and_named_while_the_others_finish(parallel):
    model = inchworm_model()
    models = [model] * 4
    controls = controls_for(models)
    states = settled_states(models, [0.0] * 4)
    states[2].voxel_linear_momentum[5, 1] = np.nan  # body 2 is broken from its first step
    lone_broken = states[2].copy()
    with pytest.raises(SimulationDiverged) as lone:
        advance(model, lone_broken, controls[2], DURATION_S, SAMPLE_S)
    healthy = [0, 1, 3]
    want_states, want_samples = alone(
        [model] * 3, [states[b] for b in healthy], [controls[b] for b in healthy]
    )
    with pytest.raises(BatchDiverged) as caught:
        Batch(models).advance(states, controls, DURATION_S, SAMPLE_S, parallel=parallel)
    error = caught.value
    assert set(error.bodies) == {2}
    assert "body 2" in str(error) and "1 of 4 bodies" in str(error)
    assert error.bodies[2].reason == lone.value.reason
    assert error.time_s == lone.value.time_s
    # The broken body stopped where it would alone; the others ran the whole interval.
    assert_same_bits(states[2], lone_broken)
    for got, body in enumerate(healthy):
        assert_same_bits(states[body], want_states[got])
        assert_same_bits(error.samples[body], want_samples[got])


def test_should_stop_abandons_the_interval_between_chunks():
    model = inchworm_model()
    states = settled_states([model] * 2, [0.0, 0.0])
    asked: list[int] = []

    def stop_on_the_second_ask() -> bool:
        asked.append(1)
        return len(asked) > 1

    with pytest.raises(SimulationStopped) as caught:
        Batch([model] * 2).advance(
            states, [hold(3)] * 2, DURATION_S, chunk=10, should_stop=stop_on_the_second_ask
        )
    assert caught.value.substeps_done == 10
    assert states[0].time == pytest.approx(10 * model.dt_s, rel=1e-12)


def test_different_time_steps_are_refused():
    model = inchworm_model()
    finer = build_model(load_robot("inchworm"), dt_fraction=0.5)
    with pytest.raises(SimInputError, match="same time step: body 1"):
        Batch([model, finer])


def test_bad_inputs_are_refused_with_the_body_named():
    model = inchworm_model()
    batch = Batch([model, model])
    states = [initial_state(model), initial_state(model)]
    with pytest.raises(SimInputError, match="2 states and 2 controls"):
        batch.advance(states[:1], [hold(3)] * 2, DURATION_S)
    with pytest.raises(
        SimInputError, match=r"body 1: control\.cell_scale_start must have one value per cell"
    ):
        batch.advance(states, [hold(3), hold(2)], DURATION_S)
    with pytest.raises(SimInputError, match="share their state arrays"):
        batch.advance([states[0], states[0]], [hold(3)] * 2, DURATION_S)
    other = initial_state(build_model(benchmark_block((3, 2, 2))))
    with pytest.raises(SimInputError, match=r"body 1: state\.voxel_position"):
        batch.advance([states[0], other], [hold(3)] * 2, DURATION_S)
    with pytest.raises(SimInputError, match="duration_s"):
        batch.advance(states, [hold(3)] * 2, 0.0)
    with pytest.raises(SimInputError, match="at least one model"):
        Batch([])


@pytest.mark.parametrize("which", [None, [2, 0]])
def test_bodies_stepped_together_give_what_each_body_gives_alone(which):
    """`BodyBatch.step` is `SimBody.step` for each body (sensors, info and the state after),
    the pose frames aside; a subset steps only the bodies named."""
    params = BodyParams(control_interval_s=0.1)
    together = [SimBody("inchworm", params) for _ in range(3)]
    alone_bodies = [SimBody("inchworm", params) for _ in range(3)]
    for seed, (mine, theirs) in enumerate(zip(together, alone_bodies, strict=True)):
        mine.reset(seed)
        theirs.reset(seed)
    batch = BodyBatch(together)
    rng = np.random.default_rng(2)
    chosen = [0, 1, 2] if which is None else which
    for _ in range(2):
        motors = [rng.uniform(-1.0, 1.0, 3) for _ in chosen]
        results = batch.step(motors, which)
        for body, body_motors, (sensors, info) in zip(chosen, motors, results, strict=True):
            want_sensors, want_info = alone_bodies[body].step(body_motors)
            assert sensors.tobytes() == want_sensors.tobytes()
            frames = {key for key in want_info if key.startswith("frame_")}
            assert set(info) == set(want_info) - frames
            for key, value in info.items():
                assert np.asarray(value).tobytes() == np.asarray(want_info[key]).tobytes(), key
    for body in range(3):
        assert_same_bits(together[body].state, alone_bodies[body].state)
    if which is not None:
        assert together[1].state.time == alone_bodies[1].state.time  # never stepped: at reset


def test_bodies_of_different_control_intervals_or_bad_motors_are_refused():
    short, long = BodyParams(control_interval_s=0.1), BodyParams(control_interval_s=0.2)
    bodies = [SimBody("inchworm", short), SimBody("inchworm", long)]
    for body in bodies:
        body.reset(0)
    batch = BodyBatch(bodies)
    with pytest.raises(SimInputError, match="one control interval"):
        batch.step([np.zeros(3), np.zeros(3)])
    with pytest.raises(SimInputError, match="body 1: motors must be in"):
        batch.step([np.zeros(3), np.full(3, 2.0)])


def test_a_body_with_a_load_profile_moves_as_the_ramp_law_says_and_leaves_its_model_alone():
    """A free voxel under the force ramp F₀·t/T, batched twice beside an inchworm: each copy
    moves x = F₀t³/(6mT) to the integrator's 1/N² (tests/sim/test_boundary.py), and the model's
    load arrays are not written (each body works on copies)."""
    from sim.description import (
        BoundaryCondition,
        Environment,
        LoadProfile,
        Material,
        RobotDescription,
    )

    force, ramp, size, density = 1e-3, 0.2, 0.01, 1000.0
    condition = BoundaryCondition(
        np.ones((1, 1, 1), dtype=bool),
        force_n=(force, 0.0, 0.0),
        load_profile=LoadProfile(time_s=(0.0, ramp), factor=(0.0, 1.0)),
    )
    voxel = RobotDescription(
        "voxel",
        size,
        (Material(youngs_modulus_pa=1e6, density_kg_m3=density),),
        np.ones((1, 1, 1), dtype=np.int64),
        boundary_conditions=(condition,),
        environment=Environment(gravity_g=0.0, floor_enabled=False),
    )
    worm = inchworm_model()
    # One time step for the batch: a voxel without links is stable at any step.
    model = build_model(voxel)._replace(dt_s=worm.dt_s)
    before = model.voxel_external_force.copy()
    states = [initial_state(model), initial_state(worm), initial_state(model)]
    controls = [hold(0), hold(worm.cell_count), hold(0)]
    advance_batch([model, worm, model], states, controls, 0.15)
    steps = round(states[0].time / model.dt_s)
    t, mass = states[0].time, density * size**3
    expected = force * t**3 / (6 * mass * ramp)
    dt = model.dt_s
    exact = force * dt**3 * (steps - 1) * steps * (steps + 1) / (6 * mass * ramp)
    for state in (states[0], states[2]):
        assert state.voxel_position[0, 0] == pytest.approx(expected, rel=1.0 / steps**2 + 1e-12)
        assert state.voxel_position[0, 0] == pytest.approx(exact, rel=1e-9)
    np.testing.assert_array_equal(model.voxel_external_force, before)


@pytest.mark.parametrize(("parallel", "chunk"), [(False, None), (False, 7), (True, 11)])
def test_self_colliding_and_fracturing_bodies_get_the_bits_of_each_advanced_alone(parallel, chunk):
    """Bars whose middle link breaks, with self-collision (tests/sim/test_fracture_collision.py
    checks their physics), beside the same bar without it: each body, the colliding ones
    through their breaks (a kernel return mid-chunk, after which only that body goes on with
    its new structure) and their contacts (one pair of halves thrown back at each other after
    the break), gets the bits of advancing it alone."""
    colliding = breaking_bar(collision_damping=1.0)
    plain = breaking_bar(collision_damping=1.0, self_collision=False)
    assert colliding.dt_s == plain.dt_s
    models = [colliding, plain, colliding, colliding]
    speeds = (0.05, 0.05, 0.2, 0.05)  # m/s: the third bar breaks sooner
    states = [thrown_apart(model, speed) for model, speed in zip(models, speeds, strict=True)]
    # Body 3: broken already, its halves thrown back at each other (they collide in the run).
    advance(colliding, states[3], hold(0), 0.15)
    assert states[3].link_broken.sum() == 1
    left = left_half(colliding)
    states[3].voxel_linear_momentum[:, 0] = np.where(left, 1.0, -1.0) * colliding.voxel_mass
    controls = [hold(0)] * len(models)
    duration = 400 * colliding.dt_s
    want = [state.copy() for state in states]
    want_samples = [
        advance(model, state, control, duration, 10 * colliding.dt_s)
        for model, state, control in zip(models, want, controls, strict=True)
    ]
    samples = Batch(models).advance(
        states, controls, duration, 10 * colliding.dt_s, parallel=parallel, chunk=chunk
    )
    for body in range(len(models)):
        assert_same_bits(states[body], want[body])
        assert_same_bits(samples[body], want_samples[body])
    assert all(state.link_broken.sum() == 1 for state in states)  # every bar broke
    # Not vacuous: the colliding bar's halves met (the plain bar's pass through each other).
    gap = states[3].voxel_position[~left, 0].min() - states[3].voxel_position[left, 0].max()
    assert gap > 0.0
