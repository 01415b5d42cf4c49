"""Voxel–voxel self-collision (specs/physics.md §1.8, `sim.kernels.collision`), against
conservation laws and bounds derived from the contact stiffness, not against its own output."""

from __future__ import annotations

import gc
import importlib
import math
from collections import deque

import numpy as np
import pytest

from sim.advance import advance, advance_with_poses
from sim.control import hold, step_to
from sim.description import Environment, Material, RobotDescription
from sim.kernels.collision import (
    COLLISION_RADIUS,
    EXCLUDED_LINKS,
    EXCLUSION_OFFSETS,
    collision_scratch,
    release_collision_scratch,
    surface_voxels,
)
from sim.model import STANDARD_GRAVITY_M_S2, VoxelModel, build_model
from sim.scenes import benchmark_block, benchmark_wave
from sim.state import VoxelState, initial_state
from sim.threads import thread_policy, uses_parallel_kernel

COLLISION_MODULE = importlib.import_module("sim.kernels.collision")

A = 0.01  # voxel size (m)
COLLIDING = Environment(gravity_g=0.0, floor_enabled=False, self_collision_enabled=True)


def lattice_graph_distances(model: VoxelModel) -> np.ndarray:
    """(n, n) number of face-adjacent steps between two voxels through occupied positions
    (breadth-first search over the lattice coordinates; -1 when not connected)."""
    index = {tuple(cell): v for v, cell in enumerate(model.voxel_grid_index.tolist())}
    n = model.voxel_count
    distances = -np.ones((n, n), dtype=np.int64)
    steps = [(1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)]
    for origin in range(n):
        distances[origin, origin] = 0
        queue = deque([origin])
        while queue:
            voxel = queue.popleft()
            x, y, z = model.voxel_grid_index[voxel]
            for dx, dy, dz in steps:
                other = index.get((x + dx, y + dy, z + dz))
                if other is not None and distances[origin, other] < 0:
                    distances[origin, other] = distances[origin, voxel] + 1
                    queue.append(other)
    return distances


def colliding_pairs(model: VoxelModel) -> tuple[np.ndarray, np.ndarray]:
    """The voxel pairs (i < j) that may collide: both on the surface (a free face), more than
    `EXCLUDED_LINKS` links apart or not connected at all."""
    grid = {tuple(cell) for cell in model.voxel_grid_index.tolist()}
    surface = [
        any(
            tuple(np.add(cell, step)) not in grid
            for step in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))
        )
        for cell in model.voxel_grid_index.tolist()
    ]
    distances = lattice_graph_distances(model)
    first, second = np.triu_indices(model.voxel_count, 1)
    keep = (
        np.array(surface)[first]
        & np.array(surface)[second]
        & ((distances[first, second] > EXCLUDED_LINKS) | (distances[first, second] < 0))
    )
    return first[keep], second[keep]


def min_pair_distance(frames: np.ndarray, first: np.ndarray, second: np.ndarray) -> float:
    """The smallest centre distance of the given pairs over all frames (f, n, 3) (m)."""
    gaps = frames[:, first, :] - frames[:, second, :]
    return float(np.sqrt(np.min(np.sum(gaps * gaps, axis=2))))


# --- two blocks thrown at each other ------------------------------------------------------------


def two_blocks(environment: Environment, collision_damping: float) -> RobotDescription:
    """Two 3×3×3 blocks 3 empty voxels apart along x."""
    grid = np.zeros((9, 3, 3), dtype=np.int64)
    grid[0:3] = 1
    grid[6:9] = 1
    material = Material(collision_damping_ratio=collision_damping)
    return RobotDescription("two blocks", A, (material,), grid, environment=environment)


def thrown(model: VoxelModel, speed_m_s: float) -> tuple[VoxelState, np.ndarray]:
    """The blocks at rest, the left one moving at +speed, the right one at −speed."""
    state = initial_state(model)
    left = model.voxel_grid_index[:, 0] < 4
    state.voxel_linear_momentum[:, 0] = np.where(left, speed_m_s, -speed_m_s) * model.voxel_mass
    return state, left


@pytest.mark.parametrize("collision_damping", [0.0, 1.0])
def test_two_blocks_thrown_at_each_other_conserve_momentum_and_bounce_back(collision_damping):
    model = build_model(two_blocks(COLLIDING, collision_damping))
    speed = 0.5  # m/s each: the facing surfaces (2·a apart beyond contact) meet after 15 ms
    state, left = thrown(model, speed)
    before = state.voxel_linear_momentum.sum(axis=0)
    scale = np.abs(state.voxel_linear_momentum).sum()
    _, poses = advance_with_poses(model, state, hold(0), 0.1, frame_interval_s=model.dt_s)
    after = state.voxel_linear_momentum.sum(axis=0)
    # Every contact impulse is equal and opposite (and so is every link load): only round-off.
    np.testing.assert_allclose(after, before, rtol=0, atol=1e-13 * scale)
    velocity_left = state.voxel_linear_momentum[left, 0].sum() / model.voxel_mass[left].sum()
    assert velocity_left < 0.0  # bounced back
    gap = state.voxel_position[~left, 0].min() - state.voxel_position[left, 0].max()
    assert gap > 2.0 * COLLISION_RADIUS * A  # separated again
    # Energy bound on the deepest overlap: the kinetic energy of the approach, ½·M·v² per block
    # with reduced mass M/2 overall, can at most all go into one contact spring of stiffness
    # k = 2·E·a (the harmonic mean of two equal k_p): δ ≤ v_rel·√(μ/k).
    mass = model.voxel_mass[left].sum()
    reduced = mass / 2.0
    stiffness = 2.0 * 1e6 * A
    bound = 2.0 * speed * math.sqrt(reduced / stiffness)
    first, second = colliding_pairs(model)
    closest = min_pair_distance(poses.voxel_position_m, first, second)
    assert closest >= 2.0 * COLLISION_RADIUS * A - bound


def test_without_self_collision_the_blocks_pass_through_each_other():
    model = build_model(two_blocks(Environment(gravity_g=0.0, floor_enabled=False), 0.0))
    state, left = thrown(model, 0.5)
    advance(model, state, hold(0), 0.1)
    assert state.voxel_position[left, 0].min() > state.voxel_position[~left, 0].max()


def test_voxels_of_different_worlds_do_not_collide():
    model = build_model(two_blocks(COLLIDING, 0.0))
    state, left = thrown(model, 0.5)
    apart = model._replace(voxel_world=np.where(left, 0, 1).astype(np.int64))
    advance(apart, state, hold(0), 0.1)
    assert state.voxel_position[left, 0].min() > state.voxel_position[~left, 0].max()


# --- a hairpin folding onto itself ----------------------------------------------------------------

ARM = 12  # voxels
SOFT_PA = 1e5  # a 12-voxel cantilever sags far more than the gap under its own weight


def hairpin(self_collision: bool) -> RobotDescription:
    """A U lying on the floor: a bottom arm (z = 0) and a top arm (z = 2·a) of `ARM` voxels,
    joined by one voxel at x = 0; under 1 g the top arm folds down onto the bottom one."""
    grid = np.zeros((ARM, 1, 3), dtype=np.int64)
    grid[:, 0, 0] = 1
    grid[:, 0, 2] = 1
    grid[0, 0, 1] = 1
    material = Material(youngs_modulus_pa=SOFT_PA, collision_damping_ratio=1.0)
    environment = Environment(
        gravity_g=1.0, floor_enabled=True, self_collision_enabled=self_collision
    )
    return RobotDescription("hairpin", A, (material,), grid, environment=environment)


def fold(description: RobotDescription, duration_s: float = 1.0, **options) -> np.ndarray:
    model = build_model(description)
    state = initial_state(model)
    _, poses = advance_with_poses(
        model, state, hold(0), duration_s, frame_interval_s=model.dt_s, **options
    )
    return poses.voxel_position_m


def test_a_hairpin_folded_by_gravity_does_not_interpenetrate():
    model = build_model(hairpin(True))
    first, second = colliding_pairs(model)
    assert first.size > 0
    # Rigorous energy bound: at rest the structure is unstrained; what gravity can release is
    # the top arm's weight M·g over at most its height above the bottom arm, 2·a, and the most
    # of it one contact spring k = 2·E·a can store gives δ ≤ √(2·M·g·2a / k).
    top_mass = ARM * 1000.0 * A**3
    stiffness = 2.0 * SOFT_PA * A
    bound = math.sqrt(2.0 * top_mass * STANDARD_GRAVITY_M_S2 * 2.0 * A / stiffness)
    assert bound < 0.2 * A  # the bound means something
    with_contact = min_pair_distance(fold(hairpin(True)), first, second)
    assert with_contact >= 2.0 * COLLISION_RADIUS * A - bound
    # The same fold without self-collision passes the top arm through the bottom one.
    without = min_pair_distance(fold(hairpin(False)), first, second)
    assert without < 0.5 * A


def test_collision_results_do_not_depend_on_when_the_pair_list_is_rebuilt(monkeypatch):
    """The list only holds candidates; the forces come from the touching pairs in (i, j)
    order. A zero margin rebuilds on every substep, a one-pair initial capacity makes the list
    grow (a new array, rebuilt at every chunk), small chunks split the interval: same bits."""
    reference = fold(hairpin(True), 0.5)
    monkeypatch.setattr(COLLISION_MODULE, "MARGIN_VOXELS", 0.0)
    np.testing.assert_array_equal(fold(hairpin(True), 0.5), reference)
    monkeypatch.setattr(COLLISION_MODULE, "PAIRS_PER_SURFACE_VOXEL", 0)
    np.testing.assert_array_equal(fold(hairpin(True), 0.5, chunk=7), reference)


def test_a_colliding_run_is_the_same_in_parallel():
    """The collision pass is serial in both; the other stages agree to rounding (as in
    tests/sim/test_parallel.py: the compiler may contract multiply-adds differently)."""
    serial = fold(hairpin(True), 0.3)
    # The parallel kernel itself, though the hairpin is below the policy's serial size.
    with thread_policy(serial_below_voxels=0, adaptive=False):
        assert uses_parallel_kernel(build_model(hairpin(True)).voxel_count, True)
        parallel = fold(hairpin(True), 0.3, parallel=True)
    np.testing.assert_allclose(parallel, serial, rtol=0, atol=1e-9 * A)


# --- nothing touching: the same run as without self-collision ------------------------------------


def test_with_nothing_touching_self_collision_changes_no_bit():
    """The benchmark block crawls with its upper layers swelling by 10 %: its surface voxels
    only come near voxels a few links away, which never collide, so there are no forces."""
    states = []
    for enabled in (False, True):
        description = benchmark_block((12, 3, 2))
        environment = Environment(
            gravity_g=1.0, floor_enabled=True, dt_fraction=1.0, self_collision_enabled=enabled
        )
        model = build_model(description.replace(environment=environment))
        state = initial_state(model)
        advance(model, state, benchmark_wave(), 0.5)
        states.append(state)
    for off, on in zip(*states, strict=True):
        np.testing.assert_array_equal(on, off)


# --- surface and exclusion ------------------------------------------------------------------------


def test_surface_voxels_are_those_with_a_free_face():
    model = build_model(
        RobotDescription("cube", A, (Material(),), np.ones((3, 3, 3), dtype=np.int64))
    )
    centre = int(np.flatnonzero((model.voxel_grid_index == 1).all(axis=1))[0])
    assert sorted(surface_voxels(model)) == sorted(set(range(27)) - {centre})


def test_excluded_partners_are_the_surface_voxels_within_five_links():
    description = hairpin(True)
    model = build_model(description)
    scratch = collision_scratch(model)
    distances = lattice_graph_distances(model)
    index = {tuple(cell): v for v, cell in enumerate(model.voxel_grid_index.tolist())}
    surface = scratch.surface
    for s, voxel in enumerate(surface):
        offsets = EXCLUSION_OFFSETS[scratch.excluded[s]]
        listed = [index[tuple(model.voxel_grid_index[voxel] + offset)] for offset in offsets]
        expected = [v for v in surface if v != voxel and 0 < distances[voxel, v] <= EXCLUDED_LINKS]
        assert sorted(listed) == sorted(expected)


def test_the_exclusion_offsets_are_the_lattice_points_within_five_steps():
    # 1 + 6 + 18 + 38 + 66 + 102: the lattice points at 0..5 steps (2·(2d² + 1) on each shell).
    assert len(EXCLUSION_OFFSETS) == 1 + sum(4 * d * d + 2 for d in range(1, 6)) == 231
    assert np.abs(EXCLUSION_OFFSETS).sum(axis=1).max() == EXCLUDED_LINKS


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_hash_grid_lists_exactly_the_pairs_a_brute_force_search_finds(seed):
    """Voxels scattered at random in a 6a × 2a × 2a box (two worlds, swollen and shrunk rest
    sizes, so that many pairs are in reach and many excluded): the candidate
    list is every same-world surface pair closer than r_i + r_j + margin that is more than
    `EXCLUDED_LINKS` links apart, each once, sorted — checked against all pairs one by one."""
    model = build_model(hairpin(True))
    rng = np.random.default_rng(seed)
    world = rng.integers(0, 2, model.voxel_count)
    model = model._replace(voxel_world=world)
    state = initial_state(model)
    state.voxel_position[:] = rng.uniform(0.0, 1.0, (model.voxel_count, 3)) * [6 * A, 2 * A, 2 * A]
    state.voxel_rest_scale[:] = rng.uniform(0.8, 1.3, model.voxel_count)
    scratch = collision_scratch(model)
    pairs = COLLISION_MODULE.build_pairs(model, state, scratch, scratch.pairs)
    listed = pairs[: scratch.pair_count[0]].tolist()

    surface = scratch.surface.tolist()
    distances = lattice_graph_distances(model)
    margin = COLLISION_MODULE.MARGIN_VOXELS * A
    expected = []
    for i, vi in enumerate(surface):
        for j in range(i + 1, len(surface)):
            vj = surface[j]
            reach = COLLISION_RADIUS * A * (state.voxel_rest_scale[vi] + state.voxel_rest_scale[vj])
            close = np.linalg.norm(state.voxel_position[vi] - state.voxel_position[vj])
            linked = 0 <= distances[vi, vj] <= EXCLUDED_LINKS
            if world[vi] == world[vj] and close < reach + margin and not linked:
                expected.append([i, j])
    assert len(expected) > 20
    assert listed == expected


def swelling_pair() -> RobotDescription:
    """Two loose voxels 3·a apart, one cell: beyond the first pair list's reach (1.25·a plus
    the margin a), until they swell."""
    grid = np.zeros((4, 1, 1), dtype=np.int64)
    grid[0] = grid[3] = 1
    cells = np.where(grid > 0, 0, -1)
    return RobotDescription(
        "two voxels", A, (Material(),), grid, cell_grid=cells, environment=COLLIDING
    )


@pytest.mark.parametrize("margin_voxels", [1.0, 0.0])
def test_voxels_that_swell_into_contact_push_each_other_apart(monkeypatch, margin_voxels):
    """Nothing moves until they touch: only the radius growth can trigger the rebuild that
    lists the pair (at rest size 2.4 the spheres reach 2·0.625·2.4·a = 3·a)."""
    monkeypatch.setattr(COLLISION_MODULE, "MARGIN_VOXELS", margin_voxels)
    model = build_model(swelling_pair())
    state = initial_state(model)
    swell = step_to(np.array([1.0]), np.array([2.6]), ramp_duration_s=0.05)
    advance(model, state, swell, 0.1)
    p = state.voxel_linear_momentum[:, 0]
    assert p[0] < 0.0 < p[1]  # pushed apart along x, nothing else
    assert abs(p[0] + p[1]) <= 1e-15 * abs(p[0])
    np.testing.assert_array_equal(state.voxel_linear_momentum[:, 1:], 0.0)


# --- contact forces and floor friction ------------------------------------------------------------

MU_STATIC, MU_KINETIC = 1.0, 0.5
E_PA, RHO_KG_M3 = 1e6, 1000.0


def pressed_pair(push_over_holding: float) -> tuple[VoxelModel, VoxelState, float]:
    """Two loose voxels (no link between them) resting on the floor side by side, pressed
    together along x so that each feels a contact force of `push_over_holding` × μ_s·m·g.

    Both sit at the floor's equilibrium sink m·g/k_p (k_p = 2·E·a), at rest and stuck, with no
    damping: the floor's normal force on each is N = m·g, the contact force k·δ with k the
    harmonic mean of two equal k_p, and the centre line horizontal. Returns the model, the state
    and the contact force (N)."""
    grid = np.zeros((3, 1, 1), dtype=np.int64)
    grid[0] = grid[2] = 1
    material = Material(
        youngs_modulus_pa=E_PA,
        density_kg_m3=RHO_KG_M3,
        static_friction=MU_STATIC,
        kinetic_friction=MU_KINETIC,
        collision_damping_ratio=0.0,
    )
    environment = Environment(gravity_g=1.0, floor_enabled=True, self_collision_enabled=True)
    model = build_model(
        RobotDescription("pressed pair", A, (material,), grid, environment=environment)
    )
    weight = RHO_KG_M3 * A**3 * STANDARD_GRAVITY_M_S2
    floor_stiffness = 2.0 * E_PA * A
    contact_force = push_over_holding * MU_STATIC * weight
    overlap = contact_force / floor_stiffness  # harmonic mean of two equal k_p is k_p
    state = initial_state(model)
    state.voxel_position[:] = 0.0
    state.voxel_position[:, 2] = -weight / floor_stiffness
    state.voxel_position[1, 0] = 2.0 * COLLISION_RADIUS * A - overlap
    return model, state, contact_force


def test_a_contact_push_above_static_friction_makes_a_stuck_voxel_slide():
    """Coulomb: a stuck voxel whose applied horizontal force F exceeds μ_s·N breaks free, and
    over its first step kinetic friction μ_k·N opposes the motion: its momentum after the step
    is (F − μ_k·N)·dt, away from the other voxel. (Added to the momenta as an impulse before
    the friction test, the push was never counted and the voxel stayed put.)"""
    model, state, force = pressed_pair(2.0)
    weight = RHO_KG_M3 * A**3 * STANDARD_GRAVITY_M_S2
    advance(model, state, hold(0), model.dt_s)
    expected = (force - MU_KINETIC * weight) * model.dt_s
    np.testing.assert_allclose(state.voxel_linear_momentum[:, 0], [-expected, expected], rtol=1e-9)
    assert not state.voxel_static_friction.any()
    # Pushed apart for good: both have slid away from their start, symmetrically.
    start = state.voxel_position[:, 0].copy()
    advance(model, state, hold(0), 0.05)
    moved = state.voxel_position[:, 0] - start
    assert moved[0] < 0.0 < moved[1]
    np.testing.assert_allclose(moved[0], -moved[1], rtol=1e-9)


def test_a_contact_push_below_static_friction_is_held():
    """The same pair pressed with half of μ_s·m·g: static friction holds both, exactly."""
    model, state, _ = pressed_pair(0.5)
    start = state.voxel_position.copy()
    advance(model, state, hold(0), 0.05)
    np.testing.assert_array_equal(state.voxel_position[:, :2], start[:, :2])
    np.testing.assert_array_equal(state.voxel_linear_momentum[:, :2], 0.0)
    assert state.voxel_static_friction.all()


# --- the scratch kept between calls -----------------------------------------------------------


def substeps_of(model: VoxelModel, count: int) -> float:
    """A duration of exactly `count` time steps (s)."""
    return count * model.dt_s


def assert_same_physics(first: VoxelState, second: VoxelState) -> None:
    """Every field bit for bit, but the clock (summed over calls in another order)."""
    for name, a, b in zip(VoxelState._fields, first, second, strict=True):
        if name == "time_s":
            np.testing.assert_allclose(a, b, rtol=1e-12)
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)


def test_an_interval_split_into_many_advance_calls_gives_the_same_bits(monkeypatch):
    """The model's pair list, hash grid and capacity go on from one call to the next (with a
    list that outgrows its first array, and a margin that rebuilds it every substep): the fold
    advanced in 60 calls is the fold advanced in one."""
    for margin in (1.0, 0.0):
        monkeypatch.setattr(COLLISION_MODULE, "MARGIN_VOXELS", margin)
        monkeypatch.setattr(COLLISION_MODULE, "PAIRS_PER_SURFACE_VOXEL", 0)
        whole_model = build_model(hairpin(True))
        whole = initial_state(whole_model)
        advance(whole_model, whole, hold(0), substeps_of(whole_model, 600))
        split_model = build_model(hairpin(True))
        split = initial_state(split_model)
        for _ in range(60):
            advance(split_model, split, hold(0), substeps_of(split_model, 10))
        assert_same_physics(split, whole)


def test_two_states_of_one_model_share_its_scratch_without_changing_a_bit():
    """Each call takes over the list the other state's call left: its rebuild test compares the
    state with the positions the list was built at, so the results are each state's alone."""
    lowered = 0.5 * A  # the second hairpin starts with its top arm half a voxel lower
    alone = []
    for drop in (0.0, lowered):
        model = build_model(hairpin(True))
        state = initial_state(model)
        state.voxel_position[model.voxel_grid_index[:, 2] == 2, 2] -= drop
        advance(model, state, hold(0), substeps_of(model, 400))
        alone.append(state)
    model = build_model(hairpin(True))
    states = [initial_state(model), initial_state(model)]
    states[1].voxel_position[model.voxel_grid_index[:, 2] == 2, 2] -= lowered
    for _ in range(20):
        for state in states:
            advance(model, state, hold(0), substeps_of(model, 20))
    for state, reference in zip(states, alone, strict=True):
        assert_same_physics(state, reference)


def test_the_exclusion_table_is_built_once_per_model_and_the_list_keeps_its_capacity(
    monkeypatch,
):
    """The breadth-first exclusion search runs on a model's first call only, and once the pair
    list has outgrown its first array (16 rows) the next call lists it in an array of the grown
    capacity and keeps that array (the hairpin without gravity: nothing moves, the list stays)."""
    monkeypatch.setattr(COLLISION_MODULE, "PAIRS_PER_SURFACE_VOXEL", 0)
    searches = []
    search = COLLISION_MODULE.exclusion_lists
    monkeypatch.setattr(
        COLLISION_MODULE, "exclusion_lists", lambda *args: searches.append(1) or search(*args)
    )
    model = build_model(hairpin(True))._replace(gravity_m_s2=0.0)
    state = initial_state(model)
    advance(model, state, hold(0), 0.01)
    scratch = collision_scratch(model)
    listed = int(scratch.pair_count[0])
    assert scratch.pairs.shape[0] >= listed > 16
    pairs = scratch.pairs
    release_collision_scratch(model, scratch)
    for _ in range(3):
        advance(model, state, hold(0), 0.01)
        scratch = collision_scratch(model)
        assert scratch.pairs is pairs and scratch.pair_count[0] == listed
        release_collision_scratch(model, scratch)
    assert len(searches) == 1


def test_a_models_scratch_is_forgotten_with_the_model():
    scratches = COLLISION_MODULE._SCRATCHES
    before = len(scratches)
    model = build_model(hairpin(True))
    advance(model, initial_state(model), hold(0), 0.01)
    assert len(scratches) == before + 1
    del model
    gc.collect()
    assert len(scratches) == before
