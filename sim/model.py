"""The immutable, structure-of-arrays model the kernels read, built once from a description.

Entity-prefixed names: `voxel_*` arrays have one row per voxel, `link_*` arrays one row per link.
A link joins a voxel (its negative end) to the neighbour after it along one lattice axis (its
positive end). Each link is a 3-D Euler–Bernoulli frame element of length a, square section a²
(specs/physics.md §1.3).

Deliberate differences from Voxelyze, and why:
* Poisson's ratio is simulated only when the environment enables volume effects (VoxCAD's
  `VolumeEffectsEnabled`); otherwise ν = 0 and `build_model` warns when a material sets it.
  The constitutive arrays (ν, curves, failure) come from `sim.constitutive`; with none of them
  in use the material stage is off and a substep is today's arithmetic.
* Bond damping acts on the rates of the link's deformation measures (axial stretch rate, the two
  ends' rotation rates relative to the link chord, twist rate) taken from the voxels' momenta,
  rather than on finite differences of link-local positions. It needs no per-link history and
  never damps rigid-body motion.
"""

from __future__ import annotations

import math
import warnings
from typing import NamedTuple

import numpy as np

from sim.constitutive import link_materials
from sim.description import FIX_ALL, RobotDescription
from sim.loads import ProfiledLoad, load_profile_arrays

STANDARD_GRAVITY_M_S2 = 9.80665

# Order of a voxel's six link slots in `voxel_link`: −x, +x, −y, +y, −z, +z.
LINK_SLOTS = 6


class VoxelModel(NamedTuple):
    """Immutable arrays of one robot (the kernels' read-only input). n voxels, k links, c cells.

    Scalars:
        voxel_size_m: lattice pitch a (m).
        dt_s: integration time step (s) = dt_fraction × recommended step.
        gravity_m_s2: gravitational acceleration along −z (m/s²).
        floor_enabled: whether the floor plane z = −a/2 exists.
        self_collision_enabled: whether surface voxels collide with one another
            (`sim.kernels.collision`; the interval kernel skips the pass when False).
        cell_count: c, the number of actuated cells.
        sensor_voxel: index of the voxel nearest the initial centroid (carries the accelerometer).
        total_mass_kg: Σ voxel mass.
    Voxel arrays:
        voxel_grid_index (n, 3) int: lattice coordinates.
        voxel_initial_position (n, 3) m.
        voxel_mass (n,) kg; voxel_inertia (n,) kg·m² (cube about a central axis, m a²/6).
        voxel_inverse_mass (n,) 1/kg; voxel_inverse_inertia (n,) 1/(kg·m²) (the hot loops
            multiply rather than divide).
        voxel_material (n,) int: 0-based palette index.
        voxel_cell (n,) int: actuated cell, -1 for passive.
        voxel_world (n,) int: voxels interact (collide) only with voxels of the same world; a
            batch of independent robots puts each in its own world.
        voxel_cte (n,) 1/°C; voxel_phase_offset (n,) cycles (VoxCAD thermal actuation).
        voxel_temperature_amplitude_c (n,) °C, voxel_temperature_period_s (n,) s (0 = no wave),
            voxel_temperature_offset_c (n,) °C: each voxel's temperature above the base,
            T(t) − base = offset + amplitude·sin(2π(t/period + phase offset)), from
            `temperature_start_s` (s) on, played when the control asks for the robot's own
            thermal actuation (`sim.control.Control.temperature_from_model`).
        voxel_floor_stiffness (n,) N/m: 2·E·a.
        voxel_collision_damping (n,) N·s/m: 2ζ√(m·E·a) (floor and voxel–voxel contact).
        voxel_global_damping (n,) N·s/m; voxel_global_rotational_damping (n,) N·m·s.
        voxel_static_friction (n,), voxel_kinetic_friction (n,): μ_s, μ_k.
        voxel_link (n, 6) int: link in slot (−x, +x, −y, +y, −z, +z), -1 for none.
        voxel_fixed_dof (n,) int: `FIX_*` bitmask.
        voxel_external_force (n, 3) N; voxel_external_moment (n, 3) N·m.
        voxel_prescribed_displacement (n, 3) m.
        voxel_prescribed_orientation (n, 4): unit quaternion (w, x, y, z) of the prescribed
            rotation (identity unless a boundary condition turns the voxel).
        loads_time_varying: whether some boundary load has a `LoadProfile`; then the external
            force and moment above hold the constant loads only, and the `load_*` arrays the
            rest (`sim.loads.LoadProfileArrays`), applied by a separate pass in every substep.
    Link arrays:
        link_voxel_neg (k,), link_voxel_pos (k,) int: end voxels; link_axis (k,) int 0/1/2.
            Links are ordered by negative voxel, then axis.
        link_youngs_modulus (k,) Pa: series combination of the two materials.
        link_area (k,) m²: a².
        link_bending_stiffness (k,) N·m/rad: 2EI/L = E·a³/6 (k_b3).
        link_torsion_stiffness (k,) N·m/rad: GJ/L = E·a³/(12(1+ν)).
        link_axial_damping (k,) N·s/m; link_bending_damping (k,) N·m·s;
        link_torsion_damping (k,) N·m·s.
    Constitutive model (`sim.constitutive.LinkMaterials`, read by `sim.kernels.materials`):
        poisson_enabled, material_stage_enabled: scalar switches of the material stage.
        voxel_poisson_ratio (n,); link_poisson_ratio (k,); link_constrained_modulus (k,) Pa;
        link_curve_points (k,), link_curve_strain (k, P), link_curve_stress (k, P) Pa;
        link_failure_stress (k,) Pa, link_failure_strain (k,).
    """

    voxel_size_m: float
    dt_s: float
    gravity_m_s2: float
    floor_enabled: bool
    self_collision_enabled: bool
    cell_count: int
    sensor_voxel: int
    total_mass_kg: float
    voxel_grid_index: np.ndarray
    voxel_initial_position: np.ndarray
    voxel_mass: np.ndarray
    voxel_inertia: np.ndarray
    voxel_inverse_mass: np.ndarray
    voxel_inverse_inertia: np.ndarray
    voxel_material: np.ndarray
    voxel_cell: np.ndarray
    voxel_world: np.ndarray
    voxel_cte: np.ndarray
    voxel_phase_offset: np.ndarray
    voxel_temperature_amplitude_c: np.ndarray
    voxel_temperature_period_s: np.ndarray
    voxel_temperature_offset_c: np.ndarray
    temperature_start_s: float
    voxel_floor_stiffness: np.ndarray
    voxel_collision_damping: np.ndarray
    voxel_global_damping: np.ndarray
    voxel_global_rotational_damping: np.ndarray
    voxel_static_friction: np.ndarray
    voxel_kinetic_friction: np.ndarray
    voxel_link: np.ndarray
    voxel_fixed_dof: np.ndarray
    voxel_external_force: np.ndarray
    voxel_external_moment: np.ndarray
    voxel_prescribed_displacement: np.ndarray
    voxel_prescribed_orientation: np.ndarray
    loads_time_varying: bool
    load_profile_first_point: np.ndarray
    load_profile_points: np.ndarray
    load_profile_sine: np.ndarray
    load_entry: np.ndarray
    load_entry_share: np.ndarray
    load_constant: np.ndarray
    link_voxel_neg: np.ndarray
    link_voxel_pos: np.ndarray
    link_axis: np.ndarray
    link_youngs_modulus: np.ndarray
    link_area: np.ndarray
    link_bending_stiffness: np.ndarray
    link_torsion_stiffness: np.ndarray
    link_axial_damping: np.ndarray
    link_bending_damping: np.ndarray
    link_torsion_damping: np.ndarray
    poisson_enabled: bool
    material_stage_enabled: bool
    voxel_poisson_ratio: np.ndarray
    link_poisson_ratio: np.ndarray
    link_constrained_modulus: np.ndarray
    link_curve_points: np.ndarray
    link_curve_strain: np.ndarray
    link_curve_stress: np.ndarray
    link_failure_stress: np.ndarray
    link_failure_strain: np.ndarray

    @property
    def voxel_count(self) -> int:
        """Number of voxels n."""
        return int(self.voxel_mass.shape[0])

    @property
    def link_count(self) -> int:
        """Number of links k."""
        return int(self.link_voxel_neg.shape[0])


def rotation_quaternion(rotation_vector_rad: tuple[float, float, float]) -> np.ndarray:
    """The unit quaternion (w, x, y, z) of a rotation vector (axis × angle, rad)."""
    vector = np.asarray(rotation_vector_rad, dtype=np.float64)
    angle = float(np.linalg.norm(vector))
    if angle == 0.0:
        return np.array([1.0, 0.0, 0.0, 0.0])
    return np.concatenate(([math.cos(0.5 * angle)], math.sin(0.5 * angle) * vector / angle))


def series_modulus(youngs_a: np.ndarray, youngs_b: np.ndarray) -> np.ndarray:
    """Young's modulus of two half-links in series, 2E₁E₂/(E₁+E₂) (Pa)."""
    return 2.0 * youngs_a * youngs_b / (youngs_a + youngs_b)


def recommended_time_step(model_or_description: VoxelModel | RobotDescription) -> float:
    """The stability time step 1/(2π ω_max), ω_max² = max over links k_axial / min(m₁, m₂) (s).

    For one material this is (a/2π)·√(ρ/E). A robot without links uses its lightest voxel on
    its own floor spring of E·a, the same bound. With Poisson's ratio the axial stiffness is
    Ê·a, and a stress–strain curve steeper than E somewhere scales it by its steepest slope / E.
    """
    model = (
        model_or_description
        if isinstance(model_or_description, VoxelModel)
        else build_model(model_or_description, dt_fraction=1.0)
    )
    if model.link_count:
        axial = model.link_youngs_modulus * model.voxel_size_m
        if model.material_stage_enabled:
            axial = model.link_constrained_modulus * model.voxel_size_m * _curve_stiffening(model)
        lighter = np.minimum(
            model.voxel_mass[model.link_voxel_neg], model.voxel_mass[model.link_voxel_pos]
        )
        omega_sq = np.max(axial / lighter)
    else:
        omega_sq = np.max(model.voxel_floor_stiffness / 2.0 / model.voxel_mass)
    return float(1.0 / (2.0 * math.pi * math.sqrt(omega_sq)))


def _curve_stiffening(model: VoxelModel) -> np.ndarray:
    """Per link, max(1, steepest slope of its curve / E)."""
    slopes = np.diff(model.link_curve_stress, axis=1) / np.maximum(
        np.diff(model.link_curve_strain, axis=1), 1e-300
    )
    points = model.link_curve_points[:, None]
    valid = np.arange(1, model.link_curve_strain.shape[1])[None, :] < points
    steepest = np.max(np.where(valid, slopes, 0.0), axis=1, initial=0.0)
    return np.maximum(1.0, steepest / model.link_youngs_modulus)


def build_model(description: RobotDescription, dt_fraction: float | None = None) -> VoxelModel:
    """Build the immutable arrays of a robot; `dt_fraction` overrides the description's."""
    grid = np.asarray(description.material_grid)
    cells = description.cells
    a = float(description.voxel_size_m)
    env = description.environment

    occupied = np.argwhere(grid > 0)
    # VoxCAD's scan order: x fastest, then y, then z.
    occupied = occupied[np.lexsort((occupied[:, 0], occupied[:, 1], occupied[:, 2]))]
    n = occupied.shape[0]
    index_of = -np.ones(grid.shape, dtype=np.int64)
    index_of[tuple(occupied.T)] = np.arange(n)

    materials = description.materials
    if not env.volume_effects_enabled and any(m.poisson_ratio != 0.0 for m in materials):
        warnings.warn(
            "Poisson's ratio is simulated as 0 (volume effects are off, as VoxCAD's default)",
            stacklevel=2,
        )
    voxel_material = grid[tuple(occupied.T)].astype(np.int64) - 1

    def per_voxel(attribute: str) -> np.ndarray:
        values = np.array([getattr(m, attribute) for m in materials], dtype=np.float64)
        return values[voxel_material]

    youngs = per_voxel("youngs_modulus_pa")
    mass = per_voxel("density_kg_m3") * a**3
    inertia = mass * a**2 / 6.0
    stiffness_ea = youngs * a

    neg, pos, axis = [], [], []
    for direction in range(3):
        step = np.zeros(3, dtype=np.int64)
        step[direction] = 1
        neighbour = occupied + step
        inside = neighbour[:, direction] < grid.shape[direction]
        has = np.zeros(n, dtype=bool)
        has[inside] = index_of[tuple(neighbour[inside].T)] >= 0
        neg.append(np.flatnonzero(has))
        pos.append(index_of[tuple(neighbour[has].T)])
        axis.append(np.full(neg[-1].size, direction))
    # Links in voxel order (then axis): a block of links touches a compact range of voxels, so
    # the parallel kernels' threads mostly read voxels they integrated themselves.
    order = np.lexsort((np.concatenate(axis), np.concatenate(neg)))
    link_voxel_neg = np.concatenate(neg).astype(np.int64)[order]
    link_voxel_pos = np.concatenate(pos).astype(np.int64)[order]
    link_axis = np.concatenate(axis).astype(np.int64)[order]
    voxel_link = -np.ones((n, LINK_SLOTS), dtype=np.int64)
    links = np.arange(link_voxel_neg.size)
    voxel_link[link_voxel_neg, 2 * link_axis + 1] = links
    voxel_link[link_voxel_pos, 2 * link_axis] = links

    def link_mean(values: np.ndarray) -> np.ndarray:
        return 0.5 * (values[link_voxel_neg] + values[link_voxel_pos])

    link_youngs = series_modulus(youngs[link_voxel_neg], youngs[link_voxel_pos])
    bond_zeta = link_mean(per_voxel("bond_damping_ratio"))
    # The two-body (reduced) mass and inertia: ζ = 1 then critically damps the link's own
    # relative mode, and explicit integration stays stable at the recommended step.
    link_mass = (
        mass[link_voxel_neg] * mass[link_voxel_pos] / (mass[link_voxel_neg] + mass[link_voxel_pos])
    )
    link_inertia = link_mass * a**2 / 6.0
    bending = link_youngs * a**3 / 6.0
    constitutive = link_materials(
        description, voxel_material, link_voxel_neg, link_voxel_pos, link_youngs
    )
    # G = E/(2(1+ν)); with ν = 0 the division is by 12.0 exactly, as before.
    torsion = link_youngs * a**3 / (12.0 * (1.0 + constitutive.link_poisson_ratio))

    voxel_fixed = np.zeros(n, dtype=np.int64)
    force = np.zeros((n, 3))
    moment = np.zeros((n, 3))
    displacement = np.zeros((n, 3))
    orientation = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    profiled: list[ProfiledLoad] = []
    for condition in description.boundary_conditions:
        region = np.asarray(condition.region, dtype=bool)
        if region.shape != grid.shape:
            raise ValueError(
                f"boundary condition region has shape {region.shape}, not {grid.shape}"
            )
        members = index_of[region & (grid > 0)]
        if members.size == 0:
            continue
        voxel_fixed[members] |= condition.fixed_dof & FIX_ALL
        if condition.load_profile is not None:
            load = ProfiledLoad(
                members, condition.load_profile, condition.force_n, condition.moment_nm
            )
            profiled.append(load)
        else:
            force[members] += np.asarray(condition.force_n) / members.size
            moment[members] += np.asarray(condition.moment_nm) / members.size
        displacement[members] = np.asarray(condition.displacement_m)
        orientation[members] = rotation_quaternion(condition.rotation_rad)

    phase = (
        np.zeros(n)
        if description.phase_offset_grid is None
        else np.asarray(description.phase_offset_grid, dtype=np.float64)[tuple(occupied.T)]
    )
    amplitude_factor = (
        np.ones(n)
        if description.temperature_amplitude_grid is None
        else np.asarray(description.temperature_amplitude_grid, dtype=np.float64)[tuple(occupied.T)]
    )
    position = occupied.astype(np.float64) * a
    centroid = np.average(position, axis=0, weights=mass)
    sensor_voxel = int(np.argmin(np.sum((position - centroid) ** 2, axis=1)))

    sqrt_m_ea = np.sqrt(mass * stiffness_ea)
    model = VoxelModel(
        voxel_size_m=a,
        dt_s=1.0,
        gravity_m_s2=float(env.gravity_g) * STANDARD_GRAVITY_M_S2,
        floor_enabled=bool(env.floor_enabled),
        self_collision_enabled=bool(env.self_collision_enabled),
        cell_count=description.cell_count,
        sensor_voxel=sensor_voxel,
        total_mass_kg=float(mass.sum()),
        voxel_grid_index=occupied.astype(np.int64),
        voxel_initial_position=position,
        voxel_mass=mass,
        voxel_inertia=inertia,
        voxel_inverse_mass=1.0 / mass,
        voxel_inverse_inertia=1.0 / inertia,
        voxel_material=voxel_material,
        voxel_cell=cells[tuple(occupied.T)].astype(np.int64),
        voxel_world=np.zeros(n, dtype=np.int64),
        voxel_cte=per_voxel("cte_per_c"),
        voxel_phase_offset=phase,
        voxel_temperature_amplitude_c=(env.temperature_amplitude_c if env.temperature_wave else 0.0)
        * amplitude_factor,
        voxel_temperature_period_s=np.full(
            n, env.temperature_period_s if env.temperature_wave else 0.0
        ),
        voxel_temperature_offset_c=np.full(n, float(env.temperature_offset_c)),
        temperature_start_s=float(env.temperature_start_s),
        voxel_floor_stiffness=2.0 * stiffness_ea,
        voxel_collision_damping=2.0 * per_voxel("collision_damping_ratio") * sqrt_m_ea,
        voxel_global_damping=2.0 * per_voxel("global_damping_ratio") * sqrt_m_ea,
        voxel_global_rotational_damping=2.0
        * per_voxel("global_damping_ratio")
        * np.sqrt(inertia * youngs * a**3),
        voxel_static_friction=per_voxel("static_friction"),
        voxel_kinetic_friction=per_voxel("kinetic_friction"),
        voxel_link=voxel_link,
        voxel_fixed_dof=voxel_fixed,
        voxel_external_force=force,
        voxel_external_moment=moment,
        voxel_prescribed_displacement=displacement,
        voxel_prescribed_orientation=orientation,
        loads_time_varying=bool(profiled),
        **load_profile_arrays(profiled, force, moment)._asdict(),
        link_voxel_neg=link_voxel_neg,
        link_voxel_pos=link_voxel_pos,
        link_axis=link_axis,
        link_youngs_modulus=link_youngs,
        link_area=np.full(link_voxel_neg.size, a * a),
        link_bending_stiffness=bending,
        link_torsion_stiffness=torsion,
        link_axial_damping=2.0 * bond_zeta * np.sqrt(link_mass * link_youngs * a),
        # Proportional to the (2, 1; 1, 2) bending matrix, with each end's diagonal term
        # 2ζ√(I·k_b3/2) (reduced inertia I). The full 2ζ√(I·4EI/L) overdamps the rotation modes
        # of interior voxels beyond what explicit Euler can integrate at the recommended step;
        # with this choice ζ up to about 1.2 stays stable in a 6-connected interior (measured).
        link_bending_damping=bond_zeta * np.sqrt(link_inertia * bending / 2.0),
        link_torsion_damping=2.0 * bond_zeta * np.sqrt(link_inertia * torsion),
        **constitutive._asdict(),
    )
    fraction = env.dt_fraction if dt_fraction is None else dt_fraction
    return model._replace(dt_s=fraction * recommended_time_step(model))
