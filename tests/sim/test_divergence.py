"""A diverging simulation is reported as `SimulationDiverged`, never a crash or a silent NaN."""

from __future__ import annotations

import numpy as np
import pytest

from sim.advance import advance
from sim.control import hold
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
