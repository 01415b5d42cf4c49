"""Reference scenes: the benchmark block of specs/physics.md §4."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from sim.control import Control, travelling_wave
from sim.description import Environment, Material, RobotDescription

BENCHMARK_WAVE_AMPLITUDE = 0.1
BENCHMARK_WAVE_FREQUENCY_HZ = 5.0
BENCHMARK_GROUPS = 3


def benchmark_block(shape: tuple[int, int, int]) -> RobotDescription:
    """An NX×NY×NZ block of 1 cm voxels, its upper half of layers active in three groups along x.

    Both materials: E = 1 MPa, ρ = 1000 kg/m³, ν = 0, μ_s = 1, μ_k = 0.5, ζ_bond = 1,
    ζ_global = 0, ζ_collision = 0.8; gravity 1 g, floor on, time step = the recommended one.
    """
    nx, ny, nz = shape
    common: dict[str, Any] = dict(
        youngs_modulus_pa=1e6,
        density_kg_m3=1000.0,
        static_friction=1.0,
        kinetic_friction=0.5,
        bond_damping_ratio=1.0,
        global_damping_ratio=0.0,
        collision_damping_ratio=0.8,
    )
    passive = Material(name="passive", colour_rgba=(0.35, 0.55, 0.85, 1.0), **common)
    active = Material(name="active", cte_per_c=0.01, colour_rgba=(0.9, 0.35, 0.3, 1.0), **common)
    grid = np.ones(shape, dtype=np.int64)
    cells = np.full(shape, -1, dtype=np.int64)
    top = nz - max(1, nz // 2)
    grid[:, :, top:] = 2
    group = np.minimum(np.arange(nx) * BENCHMARK_GROUPS // nx, BENCHMARK_GROUPS - 1)
    cells[:, :, top:] = group[:, None, None]
    return RobotDescription(
        name=f"benchmark block {nx}x{ny}x{nz}",
        voxel_size_m=0.01,
        materials=(passive, active),
        material_grid=grid,
        cell_grid=cells,
        environment=Environment(gravity_g=1.0, floor_enabled=True, dt_fraction=1.0),
        cell_names=tuple(f"group {g}" for g in range(BENCHMARK_GROUPS)),
    )


def benchmark_wave() -> Control:
    """Group g's rest size: 1 + 0.1·sin(2π·5 Hz·t − g·2π/3), a travelling wave."""
    return travelling_wave(
        BENCHMARK_GROUPS,
        BENCHMARK_WAVE_AMPLITUDE,
        BENCHMARK_WAVE_FREQUENCY_HZ,
        2.0 * math.pi / BENCHMARK_GROUPS,
    )
