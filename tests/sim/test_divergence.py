"""A diverging simulation is reported as `SimulationDiverged`, never a crash or a silent NaN."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.advance import advance
from sim.control import hold
from sim.description import Environment, Material, RobotDescription
from sim.errors import SimulationDiverged
from sim.model import build_model, recommended_time_step
from sim.scenes import benchmark_block, benchmark_wave
from sim.state import initial_state


def test_time_step_far_above_the_recommended_one_diverges():
    description = benchmark_block((6, 3, 2))
    model = build_model(description, dt_fraction=6.0)
    state = initial_state(model)
    with pytest.raises(SimulationDiverged) as caught:
        advance(model, state, benchmark_wave(), 0.5)
    assert "dt_fraction" in str(caught.value)
    assert 0 < caught.value.time_s <= 0.5


def test_recommended_time_step_matches_the_single_material_formula():
    """dt = (a / 2π)·√(ρ / E) = 5.033e-5 s for 1 cm, 1 MPa, 1000 kg/m³ (specs/physics.md §1.6)."""
    dt = recommended_time_step(benchmark_block((4, 2, 2)))
    assert dt == pytest.approx(0.01 / (2 * np.pi) * np.sqrt(1000 / 1e6), rel=1e-12)
    assert dt == pytest.approx(5.033e-5, rel=1e-3)


def test_non_finite_state_is_reported():
    model = build_model(benchmark_block((4, 2, 2)))
    state = initial_state(model)
    state.voxel_linear_momentum[3, 1] = np.nan
    with pytest.raises(SimulationDiverged):
        advance(model, state, hold(model.cell_count), 0.01)


def test_bad_control_is_a_value_error():
    model = build_model(benchmark_block((4, 2, 2)))
    state = initial_state(model)
    with pytest.raises(ValueError, match="one value per cell"):
        advance(model, state, hold(2), 0.01)
    with pytest.raises(ValueError, match="duration_s"):
        advance(model, state, hold(3), -1.0)


def free_voxel():
    """One voxel with no links, no gravity and no floor: its spin stays as set."""
    weightless = Environment(gravity_g=0.0, floor_enabled=False)
    grid = np.ones((1, 1, 1), dtype=np.int64)
    description = RobotDescription("voxel", 0.01, (Material(),), grid, environment=weightless)
    model = build_model(description)
    return model, initial_state(model)


def test_a_voxel_spinning_beyond_the_series_range_is_reported():
    """More than 1 rad in one time step is outside `from_small_rotation_vector`'s series (and
    far outside what explicit integration resolves): an exploded state, not a wrong turn."""
    model, state = free_voxel()
    state.voxel_angular_momentum[0, 2] = 1.5 * model.voxel_inertia[0] / model.dt_s
    with pytest.raises(SimulationDiverged, match="turned more than 1 rad") as caught:
        advance(model, state, hold(model.cell_count), 0.01)
    assert caught.value.time_s < 2 * model.dt_s


def test_a_fast_but_resolved_spin_turns_the_voxel_by_its_angle():
    """A free voxel spinning at 0.9 rad per step (inside the series range) turns by exactly
    ω·t about its axis: the orientation update against the closed form."""
    model, state = free_voxel()
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    omega_rad_s = 0.9 / model.dt_s
    state.voxel_angular_momentum[0] = axis * omega_rad_s * model.voxel_inertia[0]
    steps = 7
    advance(model, state, hold(model.cell_count), steps * model.dt_s)
    want = Rotation.from_rotvec(axis * omega_rad_s * steps * model.dt_s).as_quat()  # x, y, z, w
    got = np.roll(state.voxel_orientation[0], -1)
    assert abs(np.dot(got, want)) == pytest.approx(1.0, abs=1e-13)


@pytest.mark.parametrize(("gap_voxels", "diverges"), [(150.0, True), (50.0, False)])
def test_a_link_stretched_past_strain_100_is_an_exploded_state(gap_voxels, diverges):
    """specs/physics.md §1.3: divergence when any link strain exceeds 100. Two soft voxels at
    rest, 150 voxel sizes apart (strain 149), stop the run at the first step; 50 apart (strain
    49, still within the bound) they are pulled together without a divergence."""
    weightless = Environment(gravity_g=0.0, floor_enabled=False)
    soft = Material(youngs_modulus_pa=1.0, density_kg_m3=1000.0)
    description = RobotDescription(
        "pair", 0.01, (soft,), np.ones((2, 1, 1), dtype=np.int64), environment=weightless
    )
    model = build_model(description)
    state = initial_state(model)
    state.voxel_position[1, 0] = gap_voxels * model.voxel_size_m
    if diverges:
        with pytest.raises(SimulationDiverged, match="link strain") as caught:
            advance(model, state, hold(0), 10 * model.dt_s)
        assert caught.value.time_s <= 2 * model.dt_s
    else:
        advance(model, state, hold(0), 10 * model.dt_s)
        assert state.voxel_position[1, 0] < gap_voxels * model.voxel_size_m
