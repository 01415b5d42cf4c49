"""The paper's three voxel robots, built in code (the packaged VoxCAD files are written from these).

All use 1 cm voxels and two silicone-like materials: a soft active one (cells whose rest size the
motors set) and a stiffer passive one. Floor friction μ_s = 1, μ_k = 0.5; bond ζ = 1, collision
ζ = 0.8, a little global damping so slow body modes settle.

Each robot also actuates in VoxCAD itself, which knows no cells: the active material has a CTE
(`ACTIVE_CTE_PER_C`) and the environment a thermal wave (`VOXCAD_TEMPERATURE_AMPLITUDE_C`,
`VOXCAD_TEMPERATURE_PERIOD_S`) whose size change, CTE × amplitude = ±20 %, is that of the
motors at |m| = 1 (`sim.body.BodyParams.actuation_amplitude`). A per-voxel phase offset of
c / n_cells cycles on cell c makes the wave run from cell 0 to the last one in the engines that
read VoxCAD's `PhaseOffset` layer (evosoro, voxcraft); VoxCAD heats every voxel in phase.
voxplore's motors drive the cells and never this wave (`sim.body.SimBody` gives the kernels no
temperature), so the CTE changes nothing in an exploration; `sim.voxcad.thermal_control` replays
the wave as VoxCAD runs it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from sim.description import PASSIVE, Environment, Material, RobotDescription

VOXEL_SIZE_M = 0.01
ACTIVE_CTE_PER_C = 0.01
VOXCAD_TEMPERATURE_AMPLITUDE_C = 20.0
VOXCAD_TEMPERATURE_PERIOD_S = 1.0

_COMMON: dict[str, Any] = dict(
    density_kg_m3=1000.0,
    static_friction=1.0,
    kinetic_friction=0.5,
    bond_damping_ratio=1.0,
    global_damping_ratio=0.01,
    collision_damping_ratio=0.8,
)
ACTIVE = Material(
    name="active silicone",
    youngs_modulus_pa=1e5,
    cte_per_c=ACTIVE_CTE_PER_C,
    colour_rgba=(0.90, 0.36, 0.30, 1.0),
    **_COMMON,
)
PASSIVE_MATERIAL = Material(
    name="passive silicone", youngs_modulus_pa=2e5, colour_rgba=(0.32, 0.55, 0.85, 1.0), **_COMMON
)
MATERIALS = (PASSIVE_MATERIAL, ACTIVE)
PASSIVE_ID, ACTIVE_ID = 1, 2


def two_material_robot(
    name: str,
    grid: np.ndarray,
    cells: np.ndarray,
    cell_names: tuple[str, ...],
    materials: tuple[Material, ...] = MATERIALS,
) -> RobotDescription:
    """A robot of the paper's two materials (`materials`: passive, active): the voxels of a cell
    (`cells` >= 0) are active, the others passive; VoxCAD's own thermal wave as well, phase
    c / n on cell c (voxplore's motors drive the cells and never this wave)."""
    grid = grid.astype(np.int64)
    active = cells >= 0
    grid[active & (grid > 0)] = ACTIVE_ID
    cell_grid = np.where(grid > 0, cells, PASSIVE).astype(np.int64)
    return RobotDescription(
        name=name,
        voxel_size_m=VOXEL_SIZE_M,
        materials=materials,
        material_grid=grid,
        cell_grid=cell_grid,
        phase_offset_grid=np.where(cell_grid >= 0, cell_grid / len(cell_names), 0.0),
        environment=Environment(
            gravity_g=1.0,
            floor_enabled=True,
            dt_fraction=0.9,
            temperature_amplitude_c=VOXCAD_TEMPERATURE_AMPLITUDE_C,
            temperature_period_s=VOXCAD_TEMPERATURE_PERIOD_S,
        ),
        cell_names=cell_names,
    )


def inchworm() -> RobotDescription:
    """Inchworm: 72 voxels, a 12×3×2 bar.

    Shape: 12 (x, length) × 3 (y) × 2 (z) voxels of 1 cm. The lower layer is passive and
    deformable; the top layer is three 4×3 active cells (rear, middle, front along +x), each an
    independent motor. Swelling a top cell bends that segment down at its ends (bimorph), so a
    wave of cells makes it crawl.
    Sensors: accelerometer x, y, z (g) at the centre voxel; strain of cells 0, 1, 2.
    Motors: cells 0, 1, 2 (rest size 1 + amplitude·m).
    """
    grid = np.full((12, 3, 2), PASSIVE_ID)
    cells = np.full(grid.shape, PASSIVE)
    for cell in range(3):
        cells[4 * cell : 4 * cell + 4, :, 1] = cell
    return two_material_robot("inchworm", grid, cells, ("rear", "middle", "front"))


def legged() -> RobotDescription:
    """Legged robot: 73 voxels, a body on four splayed legs with a head.

    Shape: body 9×3×2 voxels (x = 0–8, y = 1–3, z = 1, 2); four legs of 2×1×2 voxels
    (z = 0, 1) beside the body's corners (x = 0–1 and 7–8, y = 0 and 4), each joined to the
    body's side along its upper voxels; a 1×3×1 head in front of the body (x = 9, z = 2).
    Each leg is an active cell: swelling lengthens and thickens it, pushing that corner up and
    sideways; alternating legs rock and push the body along.
    The legs stand out beside the body, as a lizard's do, rather than under it: the stance is
    5 voxels wide (leg centres 4 cm apart) and the centre of mass 1.8 cm above the floor, so
    one side's legs swollen and the other's shrunk (2 cm ± 20 %) tilt the body by about
    atan(0.8 / 4) ≈ 11°, far from toppling. (Until this design the legs stood under a 3-wide
    body, 2 cm apart, with the body on top of them, COM 2.6 cm up: it tipped onto its side
    within 6–50 steps of an exploration.)
    Sensors: accelerometer x, y, z (g); strain of the four legs.
    Motors: legs rear-left, rear-right, front-left, front-right.
    """
    grid = np.zeros((10, 5, 3), dtype=np.int64)
    cells = np.full(grid.shape, PASSIVE)
    grid[0:9, 1:4, 1:3] = PASSIVE_ID
    grid[9, 1:4, 2] = PASSIVE_ID
    names = []
    for cell, (x0, y) in enumerate(((0, 0), (0, 4), (7, 0), (7, 4))):
        grid[x0 : x0 + 2, y, 0:2] = PASSIVE_ID
        cells[x0 : x0 + 2, y, 0:2] = cell
        names.append(f"{'rear' if x0 == 0 else 'front'}-{'left' if y == 4 else 'right'}")
    return two_material_robot("legged", grid, cells, tuple(names))


def non_bio_inspired() -> RobotDescription:
    """Non-bio-inspired robot: 62 voxels, a shape that resembles no animal.

    Shape: a 5×4×2 base (z = 0, 1; its lower layer passive, its upper layer two active cells,
    the rear 3×4 and the front 2×4 voxels), a 2×2×4 active tower on the base's rear-left
    corner (z = 2–5) and a passive 3×2×1 flap sticking out of the base's front at floor level
    (x = 5–7, y = 0–1, z = 0).
    Sensors: accelerometer x, y, z (g); strain of the three cells.
    Motors: base rear half, base front half, tower.
    """
    grid = np.zeros((8, 4, 6), dtype=np.int64)
    cells = np.full(grid.shape, PASSIVE)
    grid[0:5, :, 0:2] = PASSIVE_ID
    cells[0:3, :, 1] = 0
    cells[3:5, :, 1] = 1
    grid[0:2, 2:4, 2:6] = PASSIVE_ID
    cells[0:2, 2:4, 2:6] = 2
    grid[5:8, 0:2, 0] = PASSIVE_ID
    return two_material_robot("non-bio-inspired", grid, cells, ("base rear", "base front", "tower"))


DESIGNS = {"inchworm": inchworm, "legged": legged, "non-bio-inspired": non_bio_inspired}


def write_files(folder: str | None = None) -> list[str]:
    """(Re)write the packaged VoxCAD files from these designs; returns the paths written.

    Run `python -m sim.robots.designs` after changing a design.
    """
    from pathlib import Path

    from sim.voxcad import save_robot_file

    target = Path(folder) if folder else Path(__file__).parent
    written = []
    for name, design in DESIGNS.items():
        path = target / f"{name}.vxa"
        save_robot_file(design(), path, encoding="ASCII_READABLE")
        written.append(str(path))
    return written


if __name__ == "__main__":
    for written_path in write_files():
        print(written_path)
