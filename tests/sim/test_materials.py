"""The links' constitutive model against the formulas of elasticity: Poisson's ratio (volume
effects), stress–strain curves, yield and failure (specs/physics.md §1.3, §1.10, §1.11)."""

from __future__ import annotations

import math
from contextlib import nullcontext

import numpy as np
import pytest

from sim.advance import advance
from sim.control import Control
from sim.description import (
    FIX_X,
    FIX_Y,
    FIX_Z,
    BoundaryCondition,
    Environment,
    Material,
    RobotDescription,
)
from sim.model import build_model, recommended_time_step
from sim.state import initial_state

A = 0.01  # m
E = 1e6  # Pa
RHO = 1000.0  # kg/m³
STRESS = 200.0  # Pa, as the Voxelyze measurement of specs/physics.md §3.2
NO_GRAVITY = Environment(gravity_g=0.0, floor_enabled=False, volume_effects_enabled=True)


def rest() -> Control:
    return Control(np.ones(0), np.ones(0), 0.0)


def face(shape: tuple[int, int, int], axis: int, index: int) -> np.ndarray:
    region = np.zeros(shape, dtype=bool)
    where: list[slice | int] = [slice(None)] * 3
    where[axis] = index
    region[tuple(where)] = True
    return region


def tensile_bar(
    material: Material,
    shape: tuple[int, int, int],
    stress_pa: float = STRESS,
    environment: Environment = NO_GRAVITY,
    held_sides: bool = False,
) -> RobotDescription:
    """A bar along x: its x = 0 face held in x only, `stress_pa` on the far face (no gravity)."""
    conditions = [
        BoundaryCondition(face(shape, 0, 0), FIX_X),
        BoundaryCondition(
            face(shape, 0, shape[0] - 1), 0, (stress_pa * shape[1] * shape[2] * A * A, 0, 0)
        ),
    ]
    if held_sides:  # the side faces held in their normal directions: no lateral strain
        for axis, bit in ((1, FIX_Y), (2, FIX_Z)):
            for index in (0, shape[axis] - 1):
                conditions.append(BoundaryCondition(face(shape, axis, index), bit))
    return RobotDescription(
        "bar",
        A,
        (material,),
        np.ones(shape, dtype=np.int64),
        boundary_conditions=tuple(conditions),
        environment=environment,
    )


def settled(description: RobotDescription, duration_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Voxel centres (n, 3) and grid indices (n, 3) after `duration_s`."""
    model = build_model(description)
    state = initial_state(model)
    advance(model, state, rest(), duration_s)
    return state.voxel_position, model.voxel_grid_index


def strains(
    position: np.ndarray, grid: np.ndarray, shape: tuple[int, int, int]
) -> tuple[float, float, float]:
    """(axial, lateral y, lateral z) strain from the voxel centres: axial between the sections at
    a quarter and three quarters of the length, lateral across the middle section's outer rows."""
    n, ny, nz = shape
    lo, hi = n // 4, 3 * n // 4
    axial = (position[grid[:, 0] == hi, 0].mean() - position[grid[:, 0] == lo, 0].mean()) / (
        (hi - lo) * A
    ) - 1.0
    middle = grid[:, 0] == n // 2
    width_y = (
        position[middle & (grid[:, 1] == ny - 1), 1].mean()
        - position[middle & (grid[:, 1] == 0), 1].mean()
    )
    width_z = (
        position[middle & (grid[:, 2] == nz - 1), 2].mean()
        - position[middle & (grid[:, 2] == 0), 2].mean()
    )
    return axial, width_y / ((ny - 1) * A) - 1.0, width_z / ((nz - 1) * A) - 1.0


def damped(poisson_ratio: float = 0.0, **changes: float) -> Material:
    # Global damping critically damps the bar's slow axial mode, so it settles in a few periods.
    return Material(
        youngs_modulus_pa=E,
        density_kg_m3=RHO,
        poisson_ratio=poisson_ratio,
        bond_damping_ratio=1.0,
        global_damping_ratio=0.2,
        **changes,
    )


# --- Poisson's ratio ------------------------------------------------------------------------------


@pytest.mark.parametrize("nu", [0.2, 0.35])
def test_a_bar_in_tension_contracts_laterally_by_nu_times_its_strain(nu):
    shape = (20, 5, 5)
    position, grid = settled(tensile_bar(damped(nu), shape), 0.3)
    axial, lateral_y, lateral_z = strains(position, grid, shape)
    # Uniaxial stress: ε = σ/E. The voxel model's surface voxels make it a little stiffer (by
    # 3.5 % at ν = 0.35 in Voxelyze), and contract a little more than ν·ε.
    assert axial == pytest.approx(STRESS / E, rel=0.04)
    assert lateral_y == pytest.approx(lateral_z, rel=1e-9)  # the square section stays square
    assert -lateral_y / axial == pytest.approx(nu, rel=0.06)


def test_the_axial_strain_with_nu_matches_voxelyzes_measurement():
    # specs/physics.md §3.2: 20×5×5 bar, σ = 200 Pa, end face fixed in x only, ν = 0.35:
    # Voxelyze's axial strain 1.9324e-4.
    shape = (20, 5, 5)
    position, grid = settled(tensile_bar(damped(0.35), shape), 0.3)
    assert strains(position, grid, shape)[0] == pytest.approx(1.9324e-4, rel=0.005)


@pytest.mark.parametrize("nu", [0.0, 0.25, 0.35])
def test_a_laterally_held_block_is_stiffer_by_the_3d_hooke_law(nu):
    # With no lateral strain, σ = E(1−ν)/((1+ν)(1−2ν))·ε.
    shape = (6, 3, 3)
    position, grid = settled(tensile_bar(damped(nu), shape, held_sides=True), 0.15)
    axial, lateral_y, _ = strains(position, grid, shape)
    constrained = E * (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))
    assert axial == pytest.approx(STRESS / constrained, rel=1e-6)
    assert lateral_y == pytest.approx(0.0, abs=1e-12)


def test_without_volume_effects_a_poisson_ratio_changes_no_bit():
    shape = (6, 3, 2)
    off = Environment(gravity_g=1.0, floor_enabled=True)
    runs = []
    for nu in (0.0, 0.35):
        description = tensile_bar(damped(nu), shape, stress_pa=2e3, environment=off)
        with pytest.warns(UserWarning, match="simulated as 0") if nu else nullcontext():
            model = build_model(description)
        assert not model.material_stage_enabled
        state = initial_state(model)
        advance(model, state, rest(), 0.02)
        runs.append(state)
    for before, after in zip(*runs, strict=True):
        np.testing.assert_array_equal(before, after)


def test_volume_effects_stiffen_the_time_step_and_soften_torsion():
    nu = 0.35
    description = tensile_bar(damped(nu), (2, 1, 1))
    hat = E / ((1.0 + nu) * (1.0 - 2.0 * nu))
    # dt_rec = (a/2π)·√(ρ/Ê): 3.20e-5 s for 1 cm, 1 MPa, ν = 0.35 (specs/physics.md §1.6).
    assert recommended_time_step(description) == pytest.approx(
        A / (2 * math.pi) * math.sqrt(RHO / hat)
    )
    assert recommended_time_step(description) == pytest.approx(3.20e-5, rel=0.002)
    model = build_model(description)
    # k_t = GJ/L with G = E/(2(1+ν)), J = a⁴/6, L = a.
    assert model.link_torsion_stiffness[0] == pytest.approx(E / (2 * (1 + nu)) * A**3 / 6)


def test_a_free_bar_with_volume_effects_conserves_momentum():
    shape = (8, 3, 3)
    pull = STRESS * 9 * A * A
    conditions = (
        BoundaryCondition(face(shape, 0, 0), 0, (-pull, 0.0, 0.0)),
        BoundaryCondition(face(shape, 0, shape[0] - 1), 0, (pull, 0.0, 0.0)),
    )
    description = RobotDescription(
        "free bar",
        A,
        (damped(0.35),),
        np.ones(shape, dtype=np.int64),
        boundary_conditions=conditions,
        environment=NO_GRAVITY,
    )
    model = build_model(description)
    state = initial_state(model)
    advance(model, state, rest(), 0.05)
    momentum = state.voxel_linear_momentum.sum(axis=0)
    impulse_scale = pull * 0.05  # one end's impulse over the run
    assert np.all(np.abs(momentum) < 1e-12 * impulse_scale)
    axial, lateral, _ = strains(state.voxel_position, model.voxel_grid_index, shape)
    assert axial > 0 and lateral < 0  # it is stretched, and contracts
