"""The mutable state of a simulated robot: the only thing the kernels change."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from sim.model import VoxelModel


class VoxelState(NamedTuple):
    """Mutable arrays, updated in place by `sim.advance.advance`. n voxels.

    Attributes:
        voxel_position (n, 3) m: centre in the world frame.
        voxel_orientation (n, 4): unit quaternion (w, x, y, z), voxel frame → world frame.
        voxel_linear_momentum (n, 3) kg·m/s.
        voxel_angular_momentum (n, 3) kg·m²/s (world frame).
        voxel_static_friction (n,) bool: True while the voxel is stuck to the floor.
        voxel_rest_scale (n,): current rest size of each voxel relative to the pitch a.
        time_s (1,) s: simulated time.
        link_max_strain (k,): the largest axial strain each link has reached (0 at rest).
        link_strain_offset (k,): its plastic set, where unloading meets zero stress.
        link_broken (k,) bool: the link has failed and carries nothing from then on.
    (The link fields change only for materials with a curve or a failure limit.)
    """

    voxel_position: np.ndarray
    voxel_orientation: np.ndarray
    voxel_linear_momentum: np.ndarray
    voxel_angular_momentum: np.ndarray
    voxel_static_friction: np.ndarray
    voxel_rest_scale: np.ndarray
    time_s: np.ndarray
    link_max_strain: np.ndarray
    link_strain_offset: np.ndarray
    link_broken: np.ndarray

    @property
    def time(self) -> float:
        """Simulated time (s)."""
        return float(self.time_s[0])

    def copy(self) -> VoxelState:
        """A deep copy (for snapshots and frames)."""
        return VoxelState(*(np.array(field, copy=True) for field in self))


def initial_state(model: VoxelModel) -> VoxelState:
    """The robot at rest on its lattice positions (voxels turned by a boundary condition's
    prescribed rotation), all voxels at rest size 1."""
    n = model.voxel_count
    orientation = model.voxel_prescribed_orientation.copy()  # identity unless turned by a BC
    return VoxelState(
        voxel_position=model.voxel_initial_position.copy(),
        voxel_orientation=orientation,
        voxel_linear_momentum=np.zeros((n, 3)),
        voxel_angular_momentum=np.zeros((n, 3)),
        voxel_static_friction=np.ones(n, dtype=np.bool_),
        voxel_rest_scale=np.ones(n),
        time_s=np.zeros(1),
        link_max_strain=np.zeros(model.link_count),
        link_strain_offset=np.zeros(model.link_count),
        link_broken=np.zeros(model.link_count, dtype=np.bool_),
    )


def broken_link_count(state: VoxelState) -> int:
    """How many links have failed (`Material.failure_stress_pa` / `failure_strain`)."""
    return int(np.count_nonzero(state.link_broken))


def centre_of_mass(model: VoxelModel, state: VoxelState) -> np.ndarray:
    """Mass-weighted mean voxel position (3,) m."""
    return model.voxel_mass @ state.voxel_position / model.total_mass_kg


def kinetic_energy(model: VoxelModel, state: VoxelState) -> float:
    """Translational plus rotational kinetic energy (J)."""
    linear = np.sum(state.voxel_linear_momentum**2, axis=1) / model.voxel_mass
    angular = np.sum(state.voxel_angular_momentum**2, axis=1) / model.voxel_inertia
    return float(0.5 * (linear.sum() + angular.sum()))
