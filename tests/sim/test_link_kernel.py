"""The link kernel against the slow NumPy reference, and its conservation properties."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from sim.description import Material, RobotDescription
from sim.kernels.links import (
    LOAD_FORCE_NEG,
    LOAD_MOMENT_NEG,
    LOAD_MOMENT_POS,
    LOAD_STRAIN,
    link_forces,
    link_forces_parallel,
    link_tables,
)
from sim.model import build_model
from sim.state import initial_state
from tests.sim.reference import link_loads


def random_robot(seed: int):
    """A small random two-material robot in a random deformed, moving, actuated state."""
    rng = np.random.default_rng(seed)
    grid = (rng.random((4, 3, 3)) < 0.7).astype(np.int64) * rng.integers(1, 3, (4, 3, 3))
    grid[0, 0, 0] = 1
    soft = Material(youngs_modulus_pa=1e6, density_kg_m3=1000, bond_damping_ratio=0.7)
    stiff = Material(youngs_modulus_pa=5e6, density_kg_m3=1500, bond_damping_ratio=0.3)
    description = RobotDescription("random", 0.01, (soft, stiff), grid)
    model = build_model(description)
    state = initial_state(model)
    n = model.voxel_count
    state.voxel_position[:] += rng.normal(0, 5e-4, (n, 3))
    state.voxel_orientation[:] = np.roll(
        Rotation.from_rotvec(rng.normal(0, 0.1, (n, 3))).as_quat(), 1, axis=1
    )
    state.voxel_linear_momentum[:] = rng.normal(0, 1e-4, (n, 3))
    state.voxel_angular_momentum[:] = rng.normal(0, 1e-9, (n, 3))
    state.voxel_rest_scale[:] = 1.0 + rng.uniform(-0.1, 0.1, n)
    return model, state


def kernel_loads(model, state, parallel=False):
    """(force on neg, moment on neg, moment on pos, strain) from the kernel, in world axes."""
    k = model.link_count
    tables = link_tables(model)
    (link_forces_parallel if parallel else link_forces)(model, state, tables)
    loads = tables.loads
    # The kernel writes each link's loads in its permuted axes (rest axis first).
    row_of_world_axis = (np.arange(3)[None, :] - model.link_axis[:, None]) % 3  # (k, 3)
    links = np.arange(k)[:, None]

    def to_world(first_row):
        return loads[first_row + row_of_world_axis, links]

    return (
        to_world(LOAD_FORCE_NEG),
        to_world(LOAD_MOMENT_NEG),
        to_world(LOAD_MOMENT_POS),
        loads[LOAD_STRAIN, :k],
    )


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("parallel", [False, True])
def test_link_kernel_equals_numpy_reference(seed, parallel):
    model, state = random_robot(seed)
    assert model.link_count > 10
    for got, want in zip(
        kernel_loads(model, state, parallel), link_loads(model, state), strict=True
    ):
        scale = np.max(np.abs(want))
        np.testing.assert_allclose(got, want, rtol=0, atol=1e-9 * scale)


def test_links_conserve_linear_and_angular_momentum():
    """Internal forces sum to zero and so do their moments about the origin."""
    model, state = random_robot(7)
    force, moment_n, moment_p, _ = kernel_loads(model, state)
    x = state.voxel_position
    n, p = model.link_voxel_neg, model.link_voxel_pos
    total_moment = moment_n + moment_p + np.cross(x[n], force) + np.cross(x[p], -force)
    assert np.max(np.abs(total_moment)) < 1e-12 * np.max(np.abs(moment_n))


def test_link_loads_rotate_with_the_robot():
    """A rigid rotation of the whole state rotates every load the same way (objectivity)."""
    model, state = random_robot(3)
    turn = Rotation.from_rotvec([0.3, -1.1, 0.7])
    turned = state.copy()
    turned.voxel_position[:] = turn.apply(state.voxel_position)
    turned.voxel_linear_momentum[:] = turn.apply(state.voxel_linear_momentum)
    turned.voxel_angular_momentum[:] = turn.apply(state.voxel_angular_momentum)
    quats = Rotation.from_quat(np.roll(state.voxel_orientation, -1, axis=1))
    turned.voxel_orientation[:] = np.roll((turn * quats).as_quat(), 1, axis=1)
    before = kernel_loads(model, state)
    after = kernel_loads(model, turned)
    for got, want in zip(after[:3], before[:3], strict=True):
        np.testing.assert_allclose(got, turn.apply(want), atol=1e-9 * np.max(np.abs(want)))
    np.testing.assert_allclose(after[3], before[3], atol=1e-12)
