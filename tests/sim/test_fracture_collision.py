"""Self-collision after fracture (`sim.kernels.collision`, "Fracture"): a broken link counts as
absent, so the pieces a break separates collide with each other from the next substep on, and
a voxel it frees is on the surface. Checked against the contact law, energy and momentum
conservation and an independent search through the lattice, not against the code's output."""

from __future__ import annotations

import importlib
import math
from collections import deque

import numpy as np
import pytest

from sim.advance import advance, advance_with_poses
from sim.control import hold
from sim.description import Environment, Material, RobotDescription
from sim.errors import SimulationDiverged, SimulationStopped
from sim.kernels.collision import (
    BROKEN_STRUCTURES_KEPT,
    COLLISION_RADIUS,
    EXCLUDED_LINKS,
    EXCLUSION_OFFSETS,
    collision_scratch,
    release_collision_scratch,
)
from sim.model import VoxelModel, build_model
from sim.state import VoxelState, initial_state
from sim.threads import thread_policy, uses_parallel_kernel

COLLISION_MODULE = importlib.import_module("sim.kernels.collision")

A = 0.01  # voxel size (m)
E = 1e6  # Pa
RHO = 1000.0  # kg/m³
FAILURE_STRAIN = 1e-4
CONTACT_STIFFNESS = 2.0 * E * A  # the harmonic mean of two equal k_p = 2·E·a (N/m)
TOUCH = 2.0 * COLLISION_RADIUS * A  # the contact distance of two voxels at rest size (m)
FREE = Environment(gravity_g=0.0, floor_enabled=False, self_collision_enabled=True)

BAR = 8  # voxels


def breaking_bar(collision_damping: float, self_collision: bool = True) -> VoxelModel:
    """A free bar of `BAR` voxels along x (no gravity, no floor) whose middle link alone breaks
    beyond the strain `FAILURE_STRAIN` (the other links never do)."""
    material = Material(
        youngs_modulus_pa=E, density_kg_m3=RHO, collision_damping_ratio=collision_damping
    )
    environment = Environment(
        gravity_g=0.0, floor_enabled=False, self_collision_enabled=self_collision
    )
    grid = np.ones((BAR, 1, 1), dtype=np.int64)
    model = build_model(RobotDescription("bar", A, (material,), grid, environment=environment))
    limit = np.full(model.link_count, math.inf)
    limit[middle_link(model)] = FAILURE_STRAIN
    return model._replace(link_failure_strain=limit, material_stage_enabled=True)


def middle_link(model: VoxelModel) -> int:
    return int(model.voxel_link[BAR // 2 - 1, 1])  # the +x link of the left half's last voxel


def left_half(model: VoxelModel) -> np.ndarray:
    return model.voxel_grid_index[:, 0] < BAR // 2


def thrown_apart(model: VoxelModel, speed_m_s: float) -> VoxelState:
    """The bar at rest shape, its halves moving apart at ±`speed_m_s`: only the middle link
    stretches at first, and it breaks within a few substeps."""
    state = initial_state(model)
    sign = np.where(left_half(model), -1.0, 1.0)
    state.voxel_linear_momentum[:, 0] = sign * speed_m_s * model.voxel_mass
    return state


def kinetic_energy(model: VoxelModel, state: VoxelState) -> float:
    """Translational kinetic energy Σ p²/2m (J)."""
    p = state.voxel_linear_momentum
    return float(np.sum(np.sum(p * p, axis=1) / (2.0 * model.voxel_mass)))


def substeps_of(model: VoxelModel, count: int) -> float:
    return count * model.dt_s


def assert_same_physics(first: VoxelState, second: VoxelState) -> None:
    """Every field bit for bit, but the clock (summed over calls in another order)."""
    for name, a, b in zip(VoxelState._fields, first, second, strict=True):
        if name == "time_s":
            np.testing.assert_allclose(a, b, rtol=1e-12)
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)


# --- the pieces of a broken bar -------------------------------------------------------------------


def test_the_halves_of_a_broken_bar_collide_instead_of_passing_through_each_other():
    """The middle link breaks while the halves fly apart; then they are thrown back at each
    other at ±V. Before the break their facing voxels were 1 link apart (excluded); after it
    they are not connected at all, so they must collide, the two facing voxels (former face
    neighbours) where their faces meet, a apart: the deepest overlap is bounded by the relative
    kinetic energy going into one contact spring, δ ≤ 2V·√(μ/k) (μ = M/2 the reduced mass of
    the two halves, k = 2·E·a), as for two blocks; and momentum stays zero throughout."""
    model = breaking_bar(collision_damping=1.0)
    left = left_half(model)
    state = thrown_apart(model, 0.05)
    advance(model, state, hold(0), 0.15)  # breaks, and the halves come apart beyond contact
    assert state.link_broken[middle_link(model)] and state.link_broken.sum() == 1
    gaps = np.diff(state.voxel_position[:, 0])
    assert gaps[BAR // 2 - 1] > TOUCH + A
    # Each half is at rest shape (the bond damping has taken out its vibration): throwing the
    # halves at each other gives them no energy but their relative kinetic energy.
    inner = np.delete(gaps, BAR // 2 - 1)
    np.testing.assert_allclose(inner, A, rtol=1e-6)
    speed = 1.0  # m/s each
    state.voxel_linear_momentum[:] = 0.0
    state.voxel_linear_momentum[:, 0] = np.where(left, speed, -speed) * model.voxel_mass
    scale = np.abs(state.voxel_linear_momentum).sum()
    _, poses = advance_with_poses(model, state, hold(0), 0.05, frame_interval_s=model.dt_s)
    np.testing.assert_allclose(state.voxel_linear_momentum.sum(axis=0), 0.0, atol=1e-13 * scale)
    reduced = model.voxel_mass[left].sum() / 2.0
    bound = 2.0 * speed * math.sqrt(reduced / CONTACT_STIFFNESS)
    assert bound < 0.1 * A  # the bound means something
    x = poses.voxel_position_m[:, :, 0]
    closest = np.min(x[:, ~left].min(axis=1) - x[:, left].max(axis=1))
    # The facing voxels were face neighbours: they touch at their faces, a apart.
    assert closest >= A - bound  # (with the intact structure's: about −4·a, right through)
    assert closest < A  # and they did touch
    assert state.voxel_position[~left, 0].min() > state.voxel_position[left, 0].max()


def test_the_freed_voxels_of_a_break_touch_at_their_faces_by_the_contact_law():
    """Two voxels, one link, thrown apart: the link breaks a little beyond a, and neither
    momentum changes, in the break's substep (the link carries nothing) or after it: the two
    are just apart at their faces (as spheres of 1.25·a they would overlap and be kicked
    apart). Thrown back at each other, they touch where their faces meet:
    in a substep that starts with them d < a apart, each momentum changes by exactly
    ∓k·(a − d)·dt along the line of centres (no damping, no gravity, no floor). One `advance`
    call over the break gives the same bits as single substeps."""
    material = Material(
        youngs_modulus_pa=E,
        density_kg_m3=RHO,
        failure_strain=FAILURE_STRAIN,
        collision_damping_ratio=0.0,
    )
    grid = np.ones((2, 1, 1), dtype=np.int64)
    model = build_model(RobotDescription("pair", A, (material,), grid, environment=FREE))
    speed = 0.05
    start = initial_state(model)
    start.voxel_linear_momentum[:, 0] = [-speed * model.voxel_mass[0], speed * model.voxel_mass[1]]
    state = start.copy()
    steps = 0
    while not state.link_broken[0]:
        before = state.voxel_linear_momentum.copy()
        advance(model, state, hold(0), substeps_of(model, 1))
        steps += 1
        assert steps < 100
    np.testing.assert_array_equal(state.voxel_linear_momentum, before)  # the break's substep
    distance = state.voxel_position[1, 0] - state.voxel_position[0, 0]
    assert A < distance < TOUCH  # apart at the faces, overlapping as spheres
    broken = state.voxel_linear_momentum.copy()
    advance(model, state, hold(0), substeps_of(model, 20))
    np.testing.assert_array_equal(state.voxel_linear_momentum, broken)  # free flight apart
    # The same substeps in one call: the kernel returns after the break's substep and goes on.
    whole = start.copy()
    advance(model, whole, hold(0), substeps_of(model, steps + 20))
    assert_same_physics(whole, state)

    state.voxel_linear_momentum[:, 0] *= -1.0  # back at each other
    for _ in range(1000):
        distance = state.voxel_position[1, 0] - state.voxel_position[0, 0]
        before = state.voxel_linear_momentum.copy()
        advance(model, state, hold(0), substeps_of(model, 1))
        if distance < A:
            break
        np.testing.assert_array_equal(state.voxel_linear_momentum, before)  # not yet touching
    assert distance < A
    impulse = CONTACT_STIFFNESS * (A - distance) * model.dt_s
    np.testing.assert_allclose(
        state.voxel_linear_momentum[:, 0] - before[:, 0], [-impulse, impulse], rtol=1e-9
    )
    np.testing.assert_array_equal(state.voxel_linear_momentum[:, 1:], 0.0)


def test_a_fracturing_colliding_run_gives_the_same_bits_however_it_is_split():
    """The break in the middle of a call, of a chunk, at a call's end, between frames: the
    state is the same bit for bit. And the break gives the pieces no energy: the halves fly
    apart with less kinetic energy than they had (the links store or dissipate it, and the
    freed faces, a·(1 + ε) apart, do not touch), but most of it (the middle link broke at a
    strain of 1e-4, holding next to nothing)."""
    model = breaking_bar(collision_damping=1.0)
    total = 300
    start = thrown_apart(model, 0.05)
    initial_energy = kinetic_energy(model, start)

    whole = start.copy()
    advance(model, whole, hold(0), substeps_of(model, total))
    assert whole.link_broken.sum() == 1
    energy = kinetic_energy(model, whole)
    assert 0.5 * initial_energy < energy <= initial_energy

    for chunk in (1, 7):
        chunked = start.copy()
        advance(model, chunked, hold(0), substeps_of(model, total), chunk=chunk)
        assert_same_physics(chunked, whole)
    split = start.copy()
    for _ in range(total // 10):
        advance(model, split, hold(0), substeps_of(model, 10))
    assert_same_physics(split, whole)
    framed = start.copy()
    advance_with_poses(
        model, framed, hold(0), substeps_of(model, total), frame_interval_s=13 * model.dt_s
    )
    assert_same_physics(framed, whole)
    # The parallel kernel (to rounding, as tests/sim/test_collision.py), breaking the same link.
    with thread_policy(serial_below_voxels=0, adaptive=False):
        assert uses_parallel_kernel(model.voxel_count, True)
        parallel = start.copy()
        advance(model, parallel, hold(0), substeps_of(model, total), parallel=True)
    np.testing.assert_array_equal(parallel.link_broken, whole.link_broken)
    np.testing.assert_allclose(parallel.voxel_position, whole.voxel_position, rtol=0, atol=1e-9 * A)


# --- the structure without the broken links ----------------------------------------------------

STEPS = ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1))


def unbroken_graph_distances(cells: list[tuple[int, int, int]], cuts: set) -> np.ndarray:
    """(n, n) face-adjacent steps between occupied cells, not across a cut (a frozenset of
    two cells); -1 when not connected."""
    index = {cell: v for v, cell in enumerate(cells)}
    n = len(cells)
    distances = -np.ones((n, n), dtype=np.int64)
    for origin in range(n):
        distances[origin, origin] = 0
        queue = deque([origin])
        while queue:
            voxel = queue.popleft()
            for step in STEPS:
                cell = tuple(np.add(cells[voxel], step).tolist())
                other = index.get(cell)
                if other is None or frozenset((cells[voxel], cell)) in cuts:
                    continue
                if distances[origin, other] < 0:
                    distances[origin, other] = distances[origin, voxel] + 1
                    queue.append(other)
    return distances


def hairpin_grid() -> np.ndarray:
    grid = np.zeros((8, 1, 3), dtype=np.int64)
    grid[:, 0, 0] = 1
    grid[:, 0, 2] = 1
    grid[0, 0, 1] = 1
    return grid


@pytest.mark.parametrize(
    ("grid", "cut_cells"),
    [
        (np.ones((3, 3, 3), dtype=np.int64), [((1, 1, 1), (2, 1, 1))]),  # frees the centre
        (np.ones((3, 3, 3), dtype=np.int64), [((1, 1, 1), (2, 1, 1)), ((0, 0, 0), (0, 1, 0))]),
        # The hairpin's top arm cut off its joint, and its bottom arm cut in the middle.
        (hairpin_grid(), [((0, 0, 1), (0, 0, 2)), ((3, 0, 0), (4, 0, 0))]),
    ],
    ids=["cube centre", "cube two cuts", "hairpin"],
)
def test_the_surface_and_exclusion_are_those_of_the_structure_without_the_broken_links(
    grid, cut_cells
):
    """Surface: a voxel with a lattice neighbour missing or across a cut; excluded partners:
    the other surface voxels at most `EXCLUDED_LINKS` steps away without crossing a cut (an
    independent search over the lattice coordinates). The intact model's scratch is not
    changed by it."""
    model = build_model(RobotDescription("shape", A, (Material(),), grid, environment=FREE))
    cells = [tuple(cell) for cell in model.voxel_grid_index.tolist()]
    index = {cell: v for v, cell in enumerate(cells)}
    broken = np.zeros(model.link_count, dtype=np.bool_)
    for first, second in cut_cells:
        voxel, other = index[first], index[second]
        links = set(model.voxel_link[voxel]) & set(model.voxel_link[other])
        (link,) = links - {-1}
        broken[link] = True
    cuts = {frozenset(pair) for pair in cut_cells}
    surface = [
        v
        for v, cell in enumerate(cells)
        if any(
            (nxt := tuple(np.add(cell, step).tolist())) not in index
            or frozenset((cell, nxt)) in cuts
            for step in STEPS
        )
    ]
    intact = collision_scratch(model)
    scratch = collision_scratch(model, broken)
    assert sorted(scratch.surface.tolist()) == surface
    assert set(intact.surface.tolist()) <= set(surface)
    distances = unbroken_graph_distances(cells, cuts)
    for s, voxel in enumerate(scratch.surface):
        offsets = EXCLUSION_OFFSETS[scratch.excluded[s]]
        listed = [index[tuple((model.voxel_grid_index[voxel] + o).tolist())] for o in offsets]
        expected = [v for v in surface if v != voxel and 0 < distances[voxel, v] <= EXCLUDED_LINKS]
        assert sorted(listed) == sorted(expected)
    release_collision_scratch(model, scratch)
    release_collision_scratch(model, intact)


def test_a_voxel_freed_by_a_break_during_a_run_is_on_the_surface_of_the_next_call():
    """A 3×3×3 cube whose centre voxel is pulled out along +x: its +x link alone may break
    (strain limit), and once it has, the scratch the model lends for the state is the
    structure's without it: the centre is on the surface."""
    model = build_model(
        RobotDescription(
            "cube", A, (Material(),), np.ones((3, 3, 3), dtype=np.int64), environment=FREE
        )
    )
    centre = int(np.flatnonzero((model.voxel_grid_index == 1).all(axis=1))[0])
    link = int(model.voxel_link[centre, 1])
    limit = np.full(model.link_count, math.inf)
    limit[link] = FAILURE_STRAIN
    model = model._replace(link_failure_strain=limit, material_stage_enabled=True)
    state = initial_state(model)
    state.voxel_linear_momentum[centre, 0] = -1.0 * model.voxel_mass[centre]  # pulls on +x link
    assert centre not in collision_scratch(model, state.link_broken).surface
    advance(model, state, hold(0), substeps_of(model, 50))
    assert state.link_broken.tolist() == [i == link for i in range(model.link_count)]
    scratch = collision_scratch(model, state.link_broken)
    assert centre in scratch.surface and scratch.surface.size == 27
    release_collision_scratch(model, scratch)


def test_a_fracturing_model_keeps_a_bounded_number_of_broken_structures():
    """Every broken set gets its own surface list and exclusion table, built once; a model that
    goes through many keeps the intact one and the last `BROKEN_STRUCTURES_KEPT` only."""
    model = build_model(
        RobotDescription(
            "bar", A, (Material(),), np.ones((20, 1, 1), dtype=np.int64), environment=FREE
        )
    )
    for link in range(BROKEN_STRUCTURES_KEPT + 5):
        broken = np.zeros(model.link_count, dtype=np.bool_)
        broken[link] = True
        release_collision_scratch(model, collision_scratch(model, broken))
    entry = COLLISION_MODULE._shared_scratch(model)
    assert len(entry.broken) == BROKEN_STRUCTURES_KEPT


# --- the scratch is given back however a call ends -----------------------------------------------


def hairpin_model() -> VoxelModel:
    return build_model(
        RobotDescription("hairpin", A, (Material(),), hairpin_grid(), environment=FREE)
    )


def test_a_stopped_advance_gives_its_scratch_back_and_the_next_call_goes_on_with_it(
    monkeypatch,
):
    """Stopped after its first chunk, the call still gives back its scratch: the next call
    gets that very scratch, with the pair list it built (and no second exclusion search)."""
    searches = []
    search = COLLISION_MODULE.exclusion_lists
    monkeypatch.setattr(
        COLLISION_MODULE, "exclusion_lists", lambda *args: searches.append(1) or search(*args)
    )
    model = hairpin_model()
    state = initial_state(model)
    asked = []

    def stop_after_first_chunk() -> bool:
        asked.append(1)
        return len(asked) > 1

    with pytest.raises(SimulationStopped):
        advance(
            model,
            state,
            hold(0),
            substeps_of(model, 20),
            should_stop=stop_after_first_chunk,
            chunk=5,
        )
    scratch = collision_scratch(model)
    assert scratch.pair_count[0] > 0  # the list the stopped call built
    assert scratch.built_capacity[0] == scratch.pairs.shape[0]  # and still valid
    release_collision_scratch(model, scratch)
    advance(model, state, hold(0), substeps_of(model, 5))
    assert collision_scratch(model) is scratch
    assert len(searches) == 1


def test_a_diverged_advance_gives_its_scratch_back_with_its_list_marked_stale():
    """A call that diverges gives its scratch back too, but the list in it need not fit any
    state (positions may not be finite): the next call rebuilds it, and so its run is the one
    a fresh model gives, bit for bit."""
    model = hairpin_model()
    advance(model, initial_state(model), hold(0), substeps_of(model, 10))
    lent = collision_scratch(model)
    assert lent.built_capacity[0] > 0  # a list was built
    release_collision_scratch(model, lent)
    diverging = initial_state(model)
    diverging.voxel_position[3, 0] = math.nan
    with pytest.raises(SimulationDiverged):
        advance(model, diverging, hold(0), substeps_of(model, 10))
    scratch = collision_scratch(model)
    assert scratch is lent and scratch.built_capacity[0] == 0  # given back, to be rebuilt
    release_collision_scratch(model, scratch)
    state = initial_state(model)
    state.voxel_linear_momentum[model.voxel_grid_index[:, 2] == 2, 2] = -0.3 * model.voxel_mass[0]
    start = state.copy()
    advance(model, state, hold(0), substeps_of(model, 200))
    assert collision_scratch(model) is scratch
    fresh = hairpin_model()
    alone = start.copy()
    advance(fresh, alone, hold(0), substeps_of(fresh, 200))
    assert_same_physics(state, alone)
